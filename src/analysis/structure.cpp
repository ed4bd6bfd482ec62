#include "motionspace/analysis/structure.h"

#include <fmt/format.h>
#include <torch/linalg.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <random>

#include "motionspace/io/parse_error.h"

namespace motionspace {

torch::Tensor posterior_scaled(const torch::Tensor& mu, const torch::Tensor& sigma) {
  TORCH_CHECK(mu.dim() == 2 && mu.sizes() == sigma.sizes(), "posterior_scaled: expected mu and sigma [S,Z], got ", mu.sizes(), " and ", sigma.sizes());
  return mu / sigma.mean(0, true).clamp_min(1e-8);
}

torch::Tensor raw_chi_features(const AnchoredDataset& data) {
  const int64_t S = data.size();
  auto x = torch::cat({data.theta.reshape({S, -1}), data.gamma.reshape({S, -1}), data.tau.reshape({S, -1})}, 1).to(torch::kCPU, torch::kDouble);
  auto sd = x.std(0);
  auto keep = torch::nonzero(sd > 1e-9).flatten();
  x = x.index_select(1, keep);
  return ((x - x.mean(0)) / sd.index_select(0, keep)).to(torch::kFloat);
}

std::vector<int64_t> label_classes(const std::vector<std::string>& labels, std::vector<std::string>* names) {
  std::map<std::string, int64_t> index;
  for (const auto& l : labels) index.emplace(l, 0);
  int64_t k = 0;
  for (auto& [name, i] : index) {
    i = k++;
    if (names) names->push_back(name);
  }
  std::vector<int64_t> out;
  for (const auto& l : labels) out.push_back(index.at(l));
  return out;
}

double silhouette_score(const torch::Tensor& X, const std::vector<int64_t>& classes) {
  const int64_t S = X.size(0);
  TORCH_CHECK(static_cast<int64_t>(classes.size()) == S, "silhouette_score: expected ", S, " classes, got ", classes.size());
  auto c = torch::tensor(classes, torch::kLong);
  const int64_t C = c.max().item<int64_t>() + 1;
  if (C < 2) return 0.0;
  auto Xd = X.to(torch::kCPU, torch::kDouble);
  auto D = torch::cdist(Xd.unsqueeze(0), Xd.unsqueeze(0)).squeeze(0);          // [S,S]
  auto onehot = torch::one_hot(c, C).to(torch::kDouble);                       // [S,C]
  auto sums = torch::matmul(D, onehot);                                         // [S,C] Σ distances to each class
  auto counts = onehot.sum(0);                                                  // [C]
  auto own = onehot.to(torch::kBool);
  auto own_count = (counts.unsqueeze(0).expand({S, C}) - onehot);              // own class excludes the point itself
  auto mean_to = sums / own_count.clamp_min(1.0);
  auto a = (mean_to * onehot).sum(1);                                           // [S]
  auto b = std::get<0>(mean_to.masked_fill(own | (counts.unsqueeze(0).expand({S, C}) == 0), INFINITY).min(1));
  auto s = (b - a) / torch::max(a, b).clamp_min(1e-12);
  auto valid = counts.index_select(0, c) > 1;
  return valid.any().item<bool>() ? s.masked_select(valid).mean().item<double>() : 0.0;
}

namespace {

/// Class of each query point by the k nearest reference points: one vote each, plus a tie-break
/// that favours nearer neighbours. @param[in] query [Q,D] @param[in] reference [R,D] @param[in] reference_classes [R] @return [Q]
torch::Tensor knn_predict(const torch::Tensor& query, const torch::Tensor& reference, const torch::Tensor& reference_classes, int64_t C, int k) {
  auto D = torch::cdist(query.unsqueeze(0), reference.unsqueeze(0)).squeeze(0);  // [Q,R]
  const int64_t kk = std::min<int64_t>(k, reference.size(0));
  auto nn = std::get<1>(D.topk(kk, 1, /*largest=*/false));  // [Q,kk], nearest first
  auto votes_for = reference_classes.index_select(0, nn.flatten()).view({-1, kk});
  auto weight = 1.0 + 1e-3 * (kk - torch::arange(kk, torch::kDouble)).unsqueeze(0).expand({nn.size(0), kk});
  return torch::zeros({nn.size(0), C}, torch::kDouble).scatter_add_(1, votes_for, weight).argmax(1);
}

}  // namespace

torch::Tensor knn_cross_validated_predictions(const torch::Tensor& X, const std::vector<int64_t>& classes, int k, int folds, uint64_t seed,
                                              const std::vector<int64_t>& groups) {
  const int64_t S = X.size(0);
  TORCH_CHECK(static_cast<int64_t>(classes.size()) == S && S >= 2 && k >= 1 && folds >= 2, "knn_cross_validated_predictions: bad arguments");
  TORCH_CHECK(groups.empty() || static_cast<int64_t>(groups.size()) == S, "knn_cross_validated_predictions: expected ", S, " groups, got ",
              groups.size());
  // Fold of every sample: groups (or samples) in random order, dealt out round robin.
  std::vector<int64_t> group(static_cast<size_t>(S));
  for (int64_t i = 0; i < S; ++i) group[static_cast<size_t>(i)] = groups.empty() ? i : groups[static_cast<size_t>(i)];
  std::vector<int64_t> ids(group);
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  std::mt19937_64 rng(seed);
  std::shuffle(ids.begin(), ids.end(), rng);
  std::map<int64_t, int> fold_of;
  for (size_t r = 0; r < ids.size(); ++r) fold_of[ids[r]] = static_cast<int>(r % static_cast<size_t>(folds));
  auto c = torch::tensor(classes, torch::kLong);
  const int64_t C = c.max().item<int64_t>() + 1;
  auto Xd = X.to(torch::kCPU, torch::kDouble);
  auto predicted = torch::full({S}, -1, torch::kLong);  // -1: in a fold with nothing to train on
  for (int f = 0; f < folds; ++f) {
    std::vector<int64_t> test, train;
    for (int64_t i = 0; i < S; ++i) (fold_of[group[static_cast<size_t>(i)]] == f ? test : train).push_back(i);
    if (test.empty() || train.empty()) continue;
    auto ti = torch::tensor(test, torch::kLong), tr = torch::tensor(train, torch::kLong);
    predicted.index_put_({ti}, knn_predict(Xd.index_select(0, ti), Xd.index_select(0, tr), c.index_select(0, tr), C, k));
  }
  return predicted;
}

double knn_accuracy(const torch::Tensor& X, const std::vector<int64_t>& classes, int k, int folds, uint64_t seed,
                    const std::vector<int64_t>& groups) {
  return prediction_accuracy(classes, knn_cross_validated_predictions(X, classes, k, folds, seed, groups));
}

double prediction_accuracy(const std::vector<int64_t>& classes, const torch::Tensor& predicted) {
  TORCH_CHECK(predicted.dim() == 1 && predicted.size(0) == static_cast<int64_t>(classes.size()) && !classes.empty(),
              "prediction_accuracy: expected one prediction per class label");
  return (predicted.to(torch::kCPU, torch::kLong) == torch::tensor(classes, torch::kLong)).to(torch::kDouble).mean().item<double>();
}

std::vector<double> accuracy_by_class(const std::vector<int64_t>& classes, const torch::Tensor& predicted) {
  TORCH_CHECK(predicted.dim() == 1 && predicted.size(0) == static_cast<int64_t>(classes.size()) && !classes.empty(),
              "accuracy_by_class: expected one prediction per class label");
  const int64_t C = *std::max_element(classes.begin(), classes.end()) + 1;
  std::vector<double> correct(static_cast<size_t>(C), 0.0), count(static_cast<size_t>(C), 0.0);
  const auto p = predicted.to(torch::kCPU, torch::kLong).contiguous();
  for (size_t i = 0; i < classes.size(); ++i) {
    count[static_cast<size_t>(classes[i])] += 1;
    correct[static_cast<size_t>(classes[i])] += p.data_ptr<int64_t>()[i] == classes[i] ? 1 : 0;
  }
  for (size_t c = 0; c < correct.size(); ++c) correct[c] = count[c] > 0 ? correct[c] / count[c] : 0.0;
  return correct;
}

double knn_accuracy_against(const torch::Tensor& query, const std::vector<int64_t>& query_classes, const torch::Tensor& reference,
                            const std::vector<int64_t>& reference_classes, int k) {
  TORCH_CHECK(query.dim() == 2 && reference.dim() == 2 && query.size(1) == reference.size(1) && query.size(0) > 0 && reference.size(0) > 0 &&
                  static_cast<int64_t>(query_classes.size()) == query.size(0) &&
                  static_cast<int64_t>(reference_classes.size()) == reference.size(0) && k >= 1,
              "knn_accuracy_against: expected query [Q,D], reference [R,D] with one class each, got ", query.sizes(), ", ", reference.sizes());
  auto qc = torch::tensor(query_classes, torch::kLong);
  const int64_t C = std::max(qc.max().item<int64_t>(), *std::max_element(reference_classes.begin(), reference_classes.end())) + 1;
  return (knn_predict_against(query, reference, reference_classes, C, k) == qc).to(torch::kDouble).mean().item<double>();
}

torch::Tensor knn_predict_against(const torch::Tensor& query, const torch::Tensor& reference, const std::vector<int64_t>& reference_classes,
                                  int64_t num_classes, int k) {
  TORCH_CHECK(query.dim() == 2 && reference.dim() == 2 && query.size(1) == reference.size(1) &&
                  static_cast<int64_t>(reference_classes.size()) == reference.size(0) && reference.size(0) > 0 && k >= 1,
              "knn_predict_against: expected query [Q,D], reference [R,D] with R classes, got ", query.sizes(), ", ", reference.sizes(), ", ",
              reference_classes.size());
  auto rc = torch::tensor(reference_classes, torch::kLong);
  return knn_predict(query.to(torch::kCPU, torch::kDouble), reference.to(torch::kCPU, torch::kDouble), rc, num_classes, k);
}

torch::Tensor confusion_matrix(const std::vector<int64_t>& truth, const torch::Tensor& predicted, int64_t num_classes) {
  TORCH_CHECK(predicted.dim() == 1 && predicted.size(0) == static_cast<int64_t>(truth.size()) && num_classes > 0,
              "confusion_matrix: expected predicted [S] for S truths, got ", predicted.sizes(), " for ", truth.size());
  auto t = torch::tensor(truth, torch::kLong), p = predicted.to(torch::kCPU, torch::kLong);
  TORCH_CHECK(t.min().item<int64_t>() >= 0 && t.max().item<int64_t>() < num_classes && p.min().item<int64_t>() >= 0 &&
                  p.max().item<int64_t>() < num_classes,
              "confusion_matrix: classes must be in [0, ", num_classes, ")");
  return torch::bincount(t * num_classes + p, {}, num_classes * num_classes).view({num_classes, num_classes});
}

torch::Tensor pca_2d(const torch::Tensor& X) {
  auto Xc = X.to(torch::kCPU, torch::kDouble);
  Xc = Xc - Xc.mean(0);
  auto [U, Sv, Vh] = torch::linalg::svd(Xc, /*full_matrices=*/false, c10::nullopt);
  return torch::matmul(Xc, Vh.narrow(0, 0, std::min<int64_t>(2, Vh.size(0))).t()).to(torch::kFloat);
}

torch::Tensor lda_2d(const torch::Tensor& fit, const std::vector<int64_t>& fit_classes, const torch::Tensor& X, double shrinkage) {
  TORCH_CHECK(fit.dim() == 2 && X.dim() == 2 && fit.size(1) == X.size(1) && static_cast<int64_t>(fit_classes.size()) == fit.size(0),
              "lda_2d: expected fit [R,D] with one class each and X [S,D], got ", fit.sizes(), " and ", X.sizes());
  TORCH_CHECK(shrinkage > 0 && shrinkage < 1, "lda_2d: shrinkage must be in (0, 1), got ", shrinkage);
  TORCH_CHECK(fit.size(1) >= 2, "lda_2d: expected at least 2 dimensions, got ", fit.size(1));
  auto F = fit.to(torch::kCPU, torch::kDouble);
  auto c = torch::tensor(fit_classes, torch::kLong);
  const int64_t C = c.max().item<int64_t>() + 1, D = F.size(1);
  auto one_hot = torch::one_hot(c, C).to(torch::kDouble);                      // [R,C]
  auto counts = one_hot.sum(0);                                                // [C]
  auto present = counts > 0;
  TORCH_CHECK(present.sum().item<int64_t>() >= 2, "lda_2d: need at least two classes");
  auto m = F.mean(0);
  auto class_means = one_hot.t().mm(F) / counts.clamp_min(1).unsqueeze(1);     // [C,D]
  auto within = F - one_hot.mm(class_means);                                   // x − m_c
  auto S_W = within.t().mm(within);
  auto between = (class_means - m) * counts.sqrt().unsqueeze(1);               // √n_c (m_c − m)
  auto S_B = between.t().mm(between);
  // Classes of one point each scatter nothing: shrink towards the identity then.
  double mean_eigenvalue = S_W.trace().item<double>() / static_cast<double>(D);
  if (!(mean_eigenvalue > 1e-12)) mean_eigenvalue = 1.0;
  S_W = (1 - shrinkage) * S_W + shrinkage * mean_eigenvalue * torch::eye(D, torch::kDouble);
  // S_B w = λ S_W w through the Cholesky factor S_W = L Lᵀ: (L⁻¹ S_B L⁻ᵀ) u = λ u, w = L⁻ᵀ u.
  auto L = torch::linalg_cholesky(S_W);
  auto Linv_SB = torch::linalg_solve_triangular(L, S_B, /*upper=*/false);
  auto M = torch::linalg_solve_triangular(L, Linv_SB.t(), /*upper=*/false);
  auto [eigenvalues, U] = torch::linalg_eigh(0.5 * (M + M.t()), "L");           // ascending
  auto top = U.narrow(1, D - 2, 2).flip({1});
  // wᵀ S_W w = 1 for w = L⁻ᵀ u: scaled to unit pooled within-class variance, so that a second
  // direction without class information does not outweigh the first in the picture.
  const double dof = std::max<double>(1.0, static_cast<double>(F.size(0) - present.sum().item<int64_t>()));
  auto W = torch::linalg_solve_triangular(L.t(), top, /*upper=*/true) * std::sqrt(dof);  // [D,2]
  // Two classes give one discriminant; the second axis is then the direction of largest variance
  // of the fitted points Euclidean-orthogonal to it, at the same within-class unit.
  if (present.sum().item<int64_t>() == 2) {
    auto w1 = W.select(1, 0) / W.select(1, 0).norm();
    auto centred = F - m;
    auto residual = centred - centred.mv(w1).unsqueeze(1) * w1.unsqueeze(0);
    auto Vh = std::get<2>(torch::linalg::svd(residual, /*full_matrices=*/false, c10::nullopt));
    auto v = Vh[0];
    const double within_variance = v.dot(S_W.mv(v)).item<double>() / dof;
    W.select(1, 1).copy_(v / std::sqrt(std::max(within_variance, 1e-300)));
  }
  return ((X.to(torch::kCPU, torch::kDouble) - m).mm(W)).to(torch::kFloat);
}

int64_t select_motion(const AnchoredDataset& data, const std::string& selector, const std::string& option) {
  if (selector.empty()) throw ParseError("", option, "empty motion selector");
  if (std::all_of(selector.begin(), selector.end(), [](unsigned char c) { return std::isdigit(c); })) {
    const long long i = std::stoll(selector);
    if (i >= data.size()) throw ParseError("", option, fmt::format("motion index {} out of range: the data has {} motions", i, data.size()));
    return i;
  }
  const auto colon = selector.find(':');
  const std::string label = selector.substr(0, colon), value = colon == std::string::npos ? "" : selector.substr(colon + 1);
  std::vector<int64_t> match;
  for (int64_t i = 0; i < data.size(); ++i) {
    if (data.labels[static_cast<size_t>(i)] != label) continue;
    bool ok = value.empty();
    for (const auto& [name, values] : data.text_attributes) ok = ok || values[static_cast<size_t>(i)] == value;
    if (ok) match.push_back(i);
  }
  if (match.empty()) throw ParseError("", option, "no motion matches '" + selector + "' (expected an index, LABEL or LABEL:ATTRIBUTE_VALUE)");
  // Medoid in raw χ: the motion with the least summed distance to the others that match.
  auto X = raw_chi_features(data).index_select(0, torch::tensor(match, torch::kLong));
  const int64_t best = torch::cdist(X, X).sum(1).argmin().item<int64_t>();
  return match[static_cast<size_t>(best)];
}

}  // namespace motionspace
