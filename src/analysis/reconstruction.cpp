#include "motionspace/analysis/reconstruction.h"

#include <algorithm>
#include <cmath>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <stdexcept>

#include "motionspace/analysis/metrics_json.h"
#include "motionspace/analysis/plot.h"
#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/motion/motion.h"
#include "motionspace/train/trainer.h"

namespace motionspace {

DecodedMotion reconstruct(CvaeImpl& model, const AnchoredDataset& data, torch::Device device, int64_t batch) {
  torch::NoGradGuard no_grad;
  const bool was_training = model.is_training();
  model.eval();
  std::vector<torch::Tensor> th, ga, ta;
  for (int64_t s = 0; s < data.size(); s += batch) {
    const int64_t n = std::min(batch, data.size() - s);
    auto out = model.forward(data.theta.narrow(0, s, n).to(device), data.gamma.narrow(0, s, n).to(device),
                             data.tau.narrow(0, s, n).to(device), data.betas.narrow(0, s, n).to(device));
    th.push_back(out.motion.theta.to(torch::kCPU));
    ga.push_back(out.motion.gamma.to(torch::kCPU));
    ta.push_back(out.motion.tau.to(torch::kCPU));
  }
  model.train(was_training);
  return {torch::cat(th), torch::cat(ga), torch::cat(ta)};
}

const ReconstructionError& ReconstructionComparison::at(const std::string& key) const {
  for (const auto& r : rows)
    if (r.key == key) return r.error;
  throw std::out_of_range("ReconstructionComparison: no row '" + key + "'");
}

std::string ReconstructionComparison::brief_report() const {
  std::string s = fmt::format("held-out reconstruction of {} motions, per-vertex error (PCA and linear start fitted on {} training motions):\n",
                              heldout_motions, training_motions);
  s += fmt::format("  {:<26} {:>9} {:>9} {:>9} {:>13}\n", "model", "mean mm", "median", "vs PCA", "vs lin. start");
  const double pca = at("pca").mean_mm;
  const bool has_linear = std::any_of(rows.begin(), rows.end(), [](const ReconstructionRow& r) { return r.key == "linear_start"; });
  for (const auto& r : rows) {
    const double m = r.error.mean_mm;
    s += fmt::format("  {:<26} {:>9.1f} {:>9.1f} {:>+8.0f}% {:>12}\n", r.name, m, r.error.median_mm, 100 * (m / pca - 1),
                     has_linear ? fmt::format("{:+.0f}%", 100 * (m / at("linear_start").mean_mm - 1)) : "-");
  }
  return s;
}

ReconstructionComparison compare_reconstruction(BodyModelImpl& body, const std::string& run_dir, const AnchoredDataset& train_part,
                                                const AnchoredDataset& heldout, torch::Device device) {
  TORCH_CHECK(heldout.size() > 0 && train_part.size() > 0, "compare_reconstruction: empty training split or held-out set");
  auto phase2 = load_trained_model(run_dir, "best", device);
  const auto& config = phase2.config;
  torch::NoGradGuard no_grad;
  auto error_of = [&](const DecodedMotion& m) {
    return vertex_error(body, heldout.theta, heldout.gamma, m.theta, m.gamma, heldout.betas);
  };
  ReconstructionComparison c;
  c.pca_components = config.model.latent_dim() + config.model.beta_dim();
  c.training_motions = train_part.size();
  c.heldout_motions = heldout.size();
  c.rows.push_back({"pca", fmt::format("PCA ({} dims)", c.pca_components), error_of(PcaBaseline(train_part, c.pca_components).reconstruct(heldout))});
  if (config.model.architecture() == "residual") {
    auto start = initial_model(train_part, config).first;
    start->to(device);
    c.rows.push_back({"linear_start", "linear start (untrained)", error_of(reconstruct(*start, heldout, device))});
  }
  if (config.epochs_phase1 > 0) {  // a run may skip phase 1 (fine-tuning on vertices only)
    auto phase1 = load_trained_model(run_dir, "phase1_best", device);
    c.rows.push_back({"ours_phase1", "ours, phase 1", error_of(reconstruct(*phase1.model, heldout, device))});
  }
  c.rows.push_back({"ours", "ours", error_of(reconstruct(*phase2.model, heldout, device))});
  return c;
}

nlohmann::json reconstruction_error_json(const ReconstructionError& e, const torch::Tensor& weights) {
  auto pj = per_joint_mm(e.per_vertex_mm, weights);
  nlohmann::json joints;
  for (int64_t j = 0; j < pj.size(0); ++j)
    if (std::isfinite(pj[j].item<double>())) joints[j < kSmplJoints ? kSmplJointNames[static_cast<size_t>(j)] : std::to_string(j)] = pj[j].item<double>();
  const auto per_motion = to_doubles(e.per_motion_mm);
  const auto box = tukey_box(per_motion);
  return {{"mean_mm", e.mean_mm},
          {"median_mm", e.median_mm},
          {"squared_m2", e.squared_m2},
          {"box_mm", {{"q1", box.q1}, {"median", box.median}, {"q3", box.q3}, {"whisker_low", box.whisker_low}, {"whisker_high", box.whisker_high},
                      {"outliers", box.outliers.size()}}},
          {"per_motion_mm", per_motion},
          {"per_frame_mm", to_doubles(e.per_anchor_mm)},
          {"per_joint_mm", joints}};
}

nlohmann::json ReconstructionComparison::to_json(const torch::Tensor& weights) const {
  nlohmann::json j;
  j["motions"] = heldout_motions;
  j["pca_components"] = pca_components;
  j["pca_training_motions"] = training_motions;
  for (const auto& r : rows) j["models"][r.key] = reconstruction_error_json(r.error, weights);
  return j;
}

}  // namespace motionspace
