#include "motionspace/analysis/generation.h"

#include <fmt/format.h>
#include <torch/linalg.h>

#include <stdexcept>

#include "motionspace/geometry/rotation.h"

namespace motionspace {

const OptionTable<GenerationOptions>& GenerationOptions::table() {
  static const OptionTable<GenerationOptions> t = [] {
    OptionTable<GenerationOptions> t;
    t.add("feature_dims", &GenerationOptions::feature_dims, "principal directions of the training motions the features keep").at_least(1);
    t.add("neighbours", &GenerationOptions::neighbours, "k of the precision/recall manifolds").at_least(1);
    return t;
  }();
  return t;
}

void GenerationOptions::validate() const { table().check_all(*this, "generation"); }

namespace {

/// χ flattened per block: {Θ [S,N·J·6], Γ [S,N·3], 𝒯 [S,N]} as float64 on the CPU. Θ is taken
/// through its rotations (Gram–Schmidt) back to 6D: a decoder's raw 6D output has a free scale
/// and skew per joint that no pose shows.
torch::Tensor raw_chi(const DecodedMotion& m) {
  TORCH_CHECK(m.theta.dim() == 4 && m.gamma.dim() == 3 && m.tau.dim() == 2 && m.theta.size(0) == m.gamma.size(0) && m.theta.size(0) == m.tau.size(0),
              "generation: expected theta [S,N,J,6], gamma [S,N,3], tau [S,N], got ", m.theta.sizes(), ", ", m.gamma.sizes(), ", ", m.tau.sizes());
  const int64_t S = m.theta.size(0);
  auto theta = matrix_to_rotation_6d(rotation_6d_to_matrix(m.theta.to(torch::kCPU, torch::kFloat)));
  return torch::cat({theta.reshape({S, -1}), m.gamma.reshape({S, -1}).cpu(), m.tau.reshape({S, -1}).cpu()}, 1).to(torch::kDouble);
}

/// Symmetric positive semi-definite square root by eigendecomposition.
torch::Tensor psd_sqrt(const torch::Tensor& A) {
  auto [w, V] = torch::linalg_eigh(A);
  return V.mm(torch::diag(w.clamp_min(0).sqrt())).mm(V.t());
}

}  // namespace

GenerationFeatures::GenerationFeatures(const DecodedMotion& train, const GenerationOptions& o) {
  o.validate();
  theta_size_ = train.theta[0].numel();
  gamma_size_ = train.gamma[0].numel();
  auto x = raw_chi(train);
  const int64_t S = x.size(0), D = x.size(1);
  TORCH_CHECK(S >= 3, "GenerationFeatures: expected at least 3 training motions, got ", S);
  mean_ = x.mean(0);
  auto sd = x.std(0);
  // Each coordinate in units of its spread over the training motions, but never of less than a
  // tenth of its block's root-mean-square spread: coordinates the data barely moves (the
  // canonicalised start γ₁, τ₁ = 0) must not turn a millimetre into many units. Then each block
  // is scaled to one unit of total variance.
  scale_ = torch::empty_like(sd);
  const int64_t blocks[3][2] = {{0, theta_size_}, {theta_size_, gamma_size_}, {theta_size_ + gamma_size_, D - theta_size_ - gamma_size_}};
  for (const auto& b : blocks) {
    auto spread = sd.narrow(0, b[0], b[1]);
    const double rms = std::max(spread.pow(2).mean().sqrt().item<double>(), 1e-12);
    auto unit = spread.clamp_min(0.1 * rms);
    const double total = (spread / unit).pow(2).sum().item<double>();
    scale_.narrow(0, b[0], b[1]).copy_(1.0 / (unit * std::sqrt(std::max(total, 1e-12))));
  }
  // Principal directions from the Gram matrix (S ≪ D): X = U s Vᵀ, V = Xᵀ U / s.
  auto X = (x - mean_) * scale_;
  auto [lambda, U] = torch::linalg_eigh(X.mm(X.t()));  // ascending
  const int64_t K = std::min(o.feature_dims, S - 1);  // a small training set spans fewer directions
  auto top = U.narrow(1, S - K, K).flip(1);
  auto s = lambda.narrow(0, S - K, K).flip(0).clamp_min(1e-12).sqrt();
  basis_ = X.t().mm(top) / s;  // [D,K] orthonormal columns
}

torch::Tensor GenerationFeatures::flatten(const DecodedMotion& m) const {
  auto x = raw_chi(m);
  TORCH_CHECK(x.size(1) == mean_.size(0), "GenerationFeatures: expected motions of ", mean_.size(0), " values (the training motions' shape), got ", x.size(1));
  return (x - mean_) * scale_;
}

torch::Tensor GenerationFeatures::operator()(const DecodedMotion& m) const { return flatten(m).mm(basis_); }

Percentiles Percentiles::of(const torch::Tensor& values) {
  auto v = values.to(torch::kCPU, torch::kDouble).flatten();
  TORCH_CHECK(v.numel() > 0, "Percentiles::of: no values");
  auto q = torch::quantile(v, torch::tensor({0.1, 0.5, 0.9}, torch::kDouble));
  return {q[0].item<double>(), q[1].item<double>(), q[2].item<double>()};
}

MotionStatistics motion_statistics(const DecodedMotion& m) {
  auto gamma = m.gamma.to(torch::kCPU, torch::kDouble);
  auto travel = gamma.select(1, -1) - gamma.select(1, 0);  // [S,3]
  auto horizontal = torch::stack({travel.select(1, 0), travel.select(1, 2)}, 1).norm(2, 1);
  auto height = gamma.select(2, 1);
  MotionStatistics s;
  s.duration_s = Percentiles::of(m.tau.select(1, -1));
  s.displacement_m = Percentiles::of(horizontal);
  s.pelvis_range_m = Percentiles::of(std::get<0>(height.max(1)) - std::get<0>(height.min(1)));
  return s;
}

double frechet_distance(const torch::Tensor& a, const torch::Tensor& b) {
  TORCH_CHECK(a.dim() == 2 && b.dim() == 2 && a.size(1) == b.size(1) && a.size(0) >= 2 && b.size(0) >= 2,
              "frechet_distance: expected [S,K] sets of at least 2 rows with one K, got ", a.sizes(), " and ", b.sizes());
  auto x = a.to(torch::kDouble), y = b.to(torch::kDouble);
  auto m1 = x.mean(0), m2 = y.mean(0);
  auto c1 = torch::cov(x.t()), c2 = torch::cov(y.t());
  // tr (Σ₁Σ₂)^½ = tr (Σ₁^½ Σ₂ Σ₁^½)^½, whose argument is symmetric.
  auto r = psd_sqrt(c1);
  auto cross = torch::linalg_eigvalsh(r.mm(c2).mm(r)).clamp_min(0).sqrt().sum();
  return ((m1 - m2).pow(2).sum() + c1.trace() + c2.trace() - 2.0 * cross).item<double>();
}

std::pair<double, double> precision_recall(const torch::Tensor& real, const torch::Tensor& fake, int64_t k) {
  TORCH_CHECK(real.dim() == 2 && fake.dim() == 2 && real.size(1) == fake.size(1) && real.size(0) > k && fake.size(0) > k,
              "precision_recall: expected [S,K] sets of more than k = ", k, " rows, got ", real.sizes(), " and ", fake.sizes());
  auto x = real.to(torch::kDouble), y = fake.to(torch::kDouble);
  // The k-th neighbour of a point within its own set: the (k+1)-th smallest distance, itself first.
  auto radius = [k](const torch::Tensor& p) { return std::get<0>(torch::cdist(p, p).topk(k + 1, 1, /*largest=*/false)).select(1, k); };
  auto real_radius = radius(x), fake_radius = radius(y);
  auto d = torch::cdist(y, x);  // [fake, real]
  const double precision = (d <= real_radius.unsqueeze(0)).any(1).to(torch::kDouble).mean().item<double>();
  const double recall = (d <= fake_radius.unsqueeze(1)).any(0).to(torch::kDouble).mean().item<double>();
  return {precision, recall};
}

double mean_pairwise_distance(const torch::Tensor& x) {
  TORCH_CHECK(x.dim() == 2 && x.size(0) >= 2, "mean_pairwise_distance: expected [S,K] with S >= 2, got ", x.sizes());
  const double S = static_cast<double>(x.size(0));
  return (torch::cdist(x.to(torch::kDouble), x.to(torch::kDouble)).sum() / (S * (S - 1))).item<double>();
}

double median_nearest_distance(const torch::Tensor& x, const torch::Tensor& reference) {
  TORCH_CHECK(x.dim() == 2 && reference.dim() == 2 && x.size(1) == reference.size(1) && x.size(0) >= 1 && reference.size(0) >= 1,
              "median_nearest_distance: expected [S,K] and [R,K], got ", x.sizes(), " and ", reference.sizes());
  // Exact differences (no matrix-product shortcut), so that a motion of the reference is at distance 0.
  constexpr int64_t kNoMatrixProduct = 2;
  auto distances = torch::cdist(x.to(torch::kDouble), reference.to(torch::kDouble), 2.0, kNoMatrixProduct);
  return std::get<0>(distances.min(1)).median().item<double>();
}

GenerationScore generation_score(const DecodedMotion& train, const DecodedMotion& real, const DecodedMotion& samples, const GenerationOptions& o) {
  const GenerationFeatures features(train, o);
  auto f_train = features(train), f_real = features(real), f_samples = features(samples);
  GenerationScore g;
  g.fid = frechet_distance(f_samples, f_real);
  g.reference_fid = frechet_distance(f_train, f_real);
  std::tie(g.precision, g.recall) = precision_recall(f_real, f_samples, o.neighbours);
  std::tie(g.reference_precision, g.reference_recall) = precision_recall(f_real, f_train, o.neighbours);
  g.diversity = mean_pairwise_distance(f_samples);
  g.data_diversity = mean_pairwise_distance(f_real);
  g.nearest_train = median_nearest_distance(f_samples, f_train);
  g.data_nearest_train = median_nearest_distance(f_real, f_train);
  g.samples = motion_statistics(samples);
  g.data = motion_statistics(real);
  g.sample_count = f_samples.size(0);
  g.data_count = f_real.size(0);
  g.train_count = f_train.size(0);
  g.feature_dims = features.dims();
  return g;
}

std::string GenerationScore::brief_report() const {
  std::string r = fmt::format("generation ({} samples vs {} held-out motions, {} feature dims fitted on {} training motions):\n", sample_count,
                              data_count, feature_dims, train_count);
  r += fmt::format("  FID {:.3f} (training vs held-out data: {:.3f}, ratio {:.2f}); precision {:.3f}, recall {:.3f} (training data: {:.3f}, {:.3f})\n",
                   fid, reference_fid, fid / std::max(reference_fid, 1e-12), precision, recall, reference_precision, reference_recall);
  r += fmt::format("  diversity {:.2f} (data {:.2f}); distance to the nearest training motion {:.2f} (held-out data {:.2f}, ratio {:.2f})\n",
                   diversity, data_diversity, nearest_train, data_nearest_train, nearest_train / std::max(data_nearest_train, 1e-12));
  auto row = [](const char* name, const Percentiles& s, const Percentiles& d) {
    return fmt::format("  {:<24} samples {:.3f} / {:.3f} / {:.3f}   data {:.3f} / {:.3f} / {:.3f} (p10 / p50 / p90)\n", name, s.p10, s.p50, s.p90,
                       d.p10, d.p50, d.p90);
  };
  r += row("duration (s)", samples.duration_s, data.duration_s);
  r += row("root displacement (m)", samples.displacement_m, data.displacement_m);
  r += row("pelvis height range (m)", samples.pelvis_range_m, data.pelvis_range_m);
  return r;
}

}  // namespace motionspace
