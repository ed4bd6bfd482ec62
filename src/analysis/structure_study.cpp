#include "motionspace/analysis/structure_study.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <map>
#include <set>
#include <stdexcept>
#include <utility>

#include "motionspace/analysis/metrics_json.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/model/pca_baseline.h"

namespace motionspace {
namespace {

/// The four feature spaces of one set of motions, in report order.
using Spaces = std::vector<std::pair<std::string, torch::Tensor>>;

/// Query and reference features in each space for the held-out protocol: `data` (encoded as μ, σ)
/// against the run's training split. The posterior units and the standardisation of raw χ are
/// taken over both sets together, so both share one geometry. Empty when a motion of `data` shares
/// a source with the training split.
std::map<std::string, std::pair<torch::Tensor, torch::Tensor>> heldout_reference_spaces(
    CvaeImpl& model, const PcaBaseline& pca, const AnchoredDataset& data, const AnchoredDataset& train_part, const torch::Tensor& mu,
    const torch::Tensor& sigma, torch::Device device) {
  const std::set<std::string> train_sources(train_part.sources.begin(), train_part.sources.end());
  for (const auto& s : data.sources)
    if (train_sources.count(s)) return {};
  const int64_t Q = data.size(), R = train_part.size();
  auto [mu_ref, sigma_ref] = encode_dataset(model, train_part, device);
  auto split = [&](const torch::Tensor& both) { return std::pair{both.narrow(0, 0, Q), both.narrow(0, Q, R)}; };
  return {{"latent", {mu, mu_ref}},
          {"latent_scaled", split(posterior_scaled(torch::cat({mu, mu_ref}), torch::cat({sigma, sigma_ref})))},
          {"pca", {pca.project(data).to(torch::kCPU), pca.project(train_part).to(torch::kCPU)}},
          {"raw_chi", split(raw_chi_features(concatenate(data, train_part)))}};
}

/// Every labelling the data carries: its labels and text attributes but the take number (no class).
std::vector<std::pair<std::string, std::vector<std::string>>> labellings_of(const AnchoredDataset& data) {
  std::vector<std::pair<std::string, std::vector<std::string>>> labellings = {{"label", data.labels}};
  for (const auto& [name, values] : data.text_attributes)
    if (name != "take") labellings.emplace_back(name, values);
  return labellings;
}

/// The held-out k-NN accuracy of one labelling in every space, and its confusion in μ, into `l`.
/// Classes are taken over both sets, so a class only the training split has still counts.
void score_against_reference(LabellingStructure& l, const std::vector<std::string>& labels, const std::vector<std::string>& reference_labels,
                             const std::map<std::string, std::pair<torch::Tensor, torch::Tensor>>& reference, int k) {
  std::vector<std::string> both = labels;
  both.insert(both.end(), reference_labels.begin(), reference_labels.end());
  const auto all_classes = label_classes(both, &l.confusion_classes);
  const std::vector<int64_t> query_classes(all_classes.begin(), all_classes.begin() + static_cast<int64_t>(labels.size()));
  const std::vector<int64_t> reference_classes(all_classes.begin() + static_cast<int64_t>(labels.size()), all_classes.end());
  const auto num_classes = static_cast<int64_t>(l.confusion_classes.size());
  for (auto& scores : l.spaces) {
    const auto& [query_X, reference_X] = reference.at(scores.space);
    const auto predicted = knn_predict_against(query_X, reference_X, reference_classes, num_classes, k);
    scores.knn_heldout_accuracy = (predicted == torch::tensor(query_classes, torch::kLong)).to(torch::kDouble).mean().item<double>();
    if (scores.space == "latent") l.confusion = confusion_matrix(query_classes, predicted, num_classes);
  }
}

/// Each class's share of correct held-out predictions in μ, from the confusion counts, in `l.classes` order.
std::vector<double> heldout_accuracy_by_class(const LabellingStructure& l) {
  std::vector<double> accuracy;
  for (const auto& name : l.classes) {
    const auto at = std::find(l.confusion_classes.begin(), l.confusion_classes.end(), name) - l.confusion_classes.begin();
    const auto row = l.confusion[at];
    const auto total = row.sum().item<int64_t>();
    accuracy.push_back(total > 0 ? static_cast<double>(row[at].item<int64_t>()) / static_cast<double>(total) : 0.0);
  }
  return accuracy;
}

/// The held-out confusion matrix of one labelling as text: rows the true classes held out, columns
/// every class by its row number ([k]; a class only the training split has gets a column alone).
std::string format_confusion(const LabellingStructure& l, int k) {
  const auto& names = l.confusion_classes;
  std::string out = fmt::format("held-out {}-NN confusion in mu by {} (rows: true class, columns: predicted [k]):\n  {:<30}", k, l.name, "");
  for (size_t c = 0; c < names.size(); ++c) out += fmt::format(" {:>4}", fmt::format("[{}]", c));
  out += "\n";
  for (size_t r = 0; r < names.size(); ++r) {
    const auto row = l.confusion[static_cast<int64_t>(r)];
    const bool held_out = row.sum().item<int64_t>() > 0;
    out += fmt::format("  {:<30}", fmt::format("[{}] {}", r, names[r]));
    for (size_t c = 0; c < names.size() && held_out; ++c) out += fmt::format(" {:>4}", row[static_cast<int64_t>(c)].item<int64_t>());
    out += held_out ? "\n" : " (training split only)\n";
  }
  return out;
}

}  // namespace

const OptionTable<StructureStudyOptions>& StructureStudyOptions::table() {
  static const OptionTable<StructureStudyOptions> t = [] {
    OptionTable<StructureStudyOptions> t;
    using O = StructureStudyOptions;
    t.add("neighbours", &O::neighbours, "k of the k-NN accuracies").at_least(1);
    t.add("folds", &O::folds, "cross-validation folds (whole sources per fold)").at_least(2);
    t.add("seed", &O::seed, "seed of the folds");
    return t;
  }();
  return t;
}

void StructureStudyOptions::validate() const { table().check_all(*this, "structure"); }

StructureStudy study_structure(CvaeImpl& model, const AnchoredDataset& data, const AnchoredDataset& train_part, int64_t pca_components,
                               torch::Device device, const StructureStudyOptions& options) {
  options.validate();
  if (data.size() < 4) throw std::invalid_argument("structure: need at least 4 motions, got " + std::to_string(data.size()));
  StructureStudy study;
  study.options = options;
  study.motions = data.size();
  study.pca_components = pca_components;
  // 1. The four spaces: latent μ (and in posterior units), the PCA baseline fitted on the training split, raw χ.
  auto [mu, sigma] = encode_dataset(model, data, device);
  const PcaBaseline pca(train_part, pca_components);
  const auto scaled = posterior_scaled(mu, sigma);
  const auto chi = raw_chi_features(data);
  study.raw_chi_features = chi.size(1);
  const Spaces spaces = {{"latent", mu}, {"latent_scaled", scaled}, {"pca", pca.project(data).to(torch::kCPU)}, {"raw_chi", chi}};
  study.mu_2d = pca_2d(mu);
  study.scaled_2d = pca_2d(scaled);
  // 2. The held-out reference, when no motion shares a source with the training split.
  const auto reference = heldout_reference_spaces(model, pca, data, train_part, mu, sigma, device);
  if (!reference.empty()) study.heldout_reference_motions = train_part.size();
  std::map<std::string, std::vector<std::string>> reference_labels = {{"label", train_part.labels}};
  for (const auto& [name, values] : train_part.text_attributes) reference_labels[name] = values;
  // 3. Every labelling with two classes or more; folds keep every source (recording) whole.
  const auto groups = label_classes(data.sources);
  for (const auto& [name, labels] : labellings_of(data)) {
    LabellingStructure l;
    l.name = name;
    l.motion_class = label_classes(labels, &l.classes);
    if (l.classes.size() < 2) continue;
    for (const auto& [space, X] : spaces) {
      const auto predicted = knn_cross_validated_predictions(X, l.motion_class, options.neighbours, options.folds, options.seed, groups);
      l.spaces.push_back({space, silhouette_score(X, l.motion_class), prediction_accuracy(l.motion_class, predicted)});
      if (space == "latent") l.latent_knn_accuracy_by_class = accuracy_by_class(l.motion_class, predicted);
    }
    const bool held_out = !reference.empty() && reference_labels.count(name);
    if (held_out) {
      score_against_reference(l, labels, reference_labels.at(name), reference, options.neighbours);
      l.latent_knn_heldout_accuracy_by_class = heldout_accuracy_by_class(l);
    }
    // Fig. 1's discriminant view: fitted on the training split when these motions are held out from
    // it (so the picture does not fit the very points it shows), else on them.
    const auto reference_classes = held_out ? label_classes(reference_labels.at(name)) : std::vector<int64_t>{};
    l.lda_fitted_on_training = held_out && *std::max_element(reference_classes.begin(), reference_classes.end()) >= 1;
    l.lda_2d = l.lda_fitted_on_training ? lda_2d(reference.at("latent").second, reference_classes, mu) : lda_2d(mu, l.motion_class, mu);
    study.labellings.push_back(std::move(l));
  }
  return study;
}

nlohmann::json StructureStudy::to_json() const {
  const std::string knn = fmt::format("knn{}_", options.neighbours);
  nlohmann::json j;
  for (const auto& l : labellings) {
    nlohmann::json m;
    for (const auto& s : l.spaces) {
      m[s.space] = {{"silhouette", s.silhouette}, {knn + "accuracy", s.knn_accuracy}};
      if (s.knn_heldout_accuracy >= 0) m[s.space][knn + "heldout_accuracy"] = s.knn_heldout_accuracy;
      if (s.space == "latent" && l.confusion.defined())
        m[s.space][knn + "heldout_confusion"] = {{"classes", l.confusion_classes}, {"counts", to_integer_rows(l.confusion)}};
    }
    nlohmann::json counts;
    for (size_t c = 0; c < l.classes.size(); ++c)
      counts[l.classes[c].empty() ? "(none)" : l.classes[c]] = std::count(l.motion_class.begin(), l.motion_class.end(), static_cast<int64_t>(c));
    m["classes"] = counts;
    nlohmann::json by_class;
    for (size_t c = 0; c < l.classes.size() && c < l.latent_knn_accuracy_by_class.size(); ++c)
      by_class[l.classes[c].empty() ? "(none)" : l.classes[c]] = l.latent_knn_accuracy_by_class[c];
    m["latent"][knn + "accuracy_by_class"] = by_class;
    if (!l.latent_knn_heldout_accuracy_by_class.empty()) {
      nlohmann::json heldout;
      for (size_t c = 0; c < l.classes.size(); ++c) heldout[l.classes[c].empty() ? "(none)" : l.classes[c]] = l.latent_knn_heldout_accuracy_by_class[c];
      m["latent"][knn + "heldout_accuracy_by_class"] = heldout;
    }
    m["lda_fitted_on"] = l.lda_fitted_on_training ? "training split" : "these motions";
    j["labellings"][l.name] = m;
  }
  j["heldout_reference_motions"] = heldout_reference_motions;
  j["motions"] = motions;
  j["pca_components"] = pca_components;
  j["raw_chi_features"] = raw_chi_features;
  return j;
}

std::string StructureStudy::brief_report() const {
  const int k = options.neighbours;
  std::string out = fmt::format("structure of {} motions (silhouette / {}-NN accuracy, {}-fold cross-validated by source):\n", motions, k, options.folds);
  out += fmt::format("  {:<12} {:>8} {:>22} {:>22} {:>22} {:>22}\n", "labels", "classes", "latent mu", "latent mu/sigma",
                     fmt::format("PCA ({} dims)", pca_components), "raw chi");
  std::string heldout_lines, confusion_lines;
  for (const auto& l : labellings) {
    out += fmt::format("  {:<12} {:>8}", l.name, l.classes.size());
    for (const auto& s : l.spaces) out += fmt::format(" {:>10.3f} / {:>8.1f} %", s.silhouette, 100 * s.knn_accuracy);
    out += "\n";
    if (l.spaces.empty() || l.spaces.front().knn_heldout_accuracy < 0) continue;
    heldout_lines += fmt::format("  {:<12} {:>8}", l.name, "held out");
    for (const auto& s : l.spaces) heldout_lines += fmt::format(" {:>10} / {:>8.1f} %", "", 100 * s.knn_heldout_accuracy);
    heldout_lines += "\n";
    confusion_lines += format_confusion(l, k);
  }
  if (heldout_lines.empty())
    return out + fmt::format("(no held-out {}-NN accuracy: the data shares sources with the run's training split; use --split validation)\n", k);
  return out +
         fmt::format("held-out {}-NN accuracy: each motion classified by its nearest motions of the run's training split ({}):\n", k,
                     heldout_reference_motions) +
         heldout_lines + confusion_lines;
}

}  // namespace motionspace
