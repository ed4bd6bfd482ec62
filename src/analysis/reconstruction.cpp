#include "motionspace/analysis/reconstruction.h"

#include <algorithm>
#include <cmath>

#include <ATen/ATen.h>
#include <fmt/format.h>

#include <stdexcept>

#include "motionspace/analysis/plot.h"
#include "motionspace/motion/motion.h"
#include "motionspace/train/trainer.h"

namespace motionspace {

ReconstructionError vertex_error(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma,
                                 const torch::Tensor& theta_hat, const torch::Tensor& gamma_hat, const torch::Tensor& betas,
                                 int64_t batch, const torch::Tensor& vertex_ids) {
  torch::NoGradGuard no_grad;
  const int64_t S = theta.size(0);
  const auto dev = body.device();
  std::vector<torch::Tensor> dist, sq;
  torch::Tensor sum_nv;  // [N,V] Σ over motions of the distances
  for (int64_t s = 0; s < S; s += batch) {
    const int64_t n = std::min(batch, S - s);
    auto b = betas.narrow(0, s, n).to(dev);
    auto M = anchor_meshes(body, theta.narrow(0, s, n).to(dev), gamma.narrow(0, s, n).to(dev), b, vertex_ids);
    auto Mh = anchor_meshes(body, theta_hat.narrow(0, s, n).to(dev), gamma_hat.narrow(0, s, n).to(dev), b, vertex_ids);
    auto d2 = (M - Mh).pow(2).sum(-1);  // [n,N,V]
    auto d = d2.sqrt();
    dist.push_back(d.mean({1, 2}).to(torch::kCPU));
    sq.push_back(d2.mean({1, 2}).to(torch::kCPU));
    sum_nv = sum_nv.defined() ? sum_nv + d.sum(0) : d.sum(0);
  }
  ReconstructionError e;
  e.per_motion_mm = torch::cat(dist) * 1000.0;
  e.mean_mm = e.per_motion_mm.mean().item<double>();
  {
    auto v = e.per_motion_mm.to(torch::kDouble).contiguous();
    e.median_mm = tukey_box(std::vector<double>(v.data_ptr<double>(), v.data_ptr<double>() + v.numel())).median;
  }
  e.squared_m2 = torch::cat(sq).mean().item<double>();
  auto mean_nv = (sum_nv / static_cast<double>(S)).to(torch::kCPU) * 1000.0;
  e.per_anchor_mm = mean_nv.mean(1);
  e.per_vertex_mm = mean_nv.mean(0);
  return e;
}

torch::Tensor per_joint_mm(const torch::Tensor& per_vertex_mm, const torch::Tensor& weights) {
  TORCH_CHECK(per_vertex_mm.dim() == 1 && weights.dim() == 2 && weights.size(0) == per_vertex_mm.size(0),
              "per_joint_mm: expected per_vertex_mm [V] and weights [V,J], got ", per_vertex_mm.sizes(), " and ", weights.sizes());
  const int64_t J = weights.size(1);
  auto owner = std::get<1>(weights.to(torch::kCPU).max(1));  // [V]
  auto v = per_vertex_mm.to(torch::kCPU, torch::kDouble);
  auto sum = torch::zeros({J}, torch::kDouble).index_add_(0, owner, v);
  auto count = torch::zeros({J}, torch::kDouble).index_add_(0, owner, torch::ones_like(v));
  return sum / count;  // 0/0 = NaN for joints that own no vertex
}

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

PcaBaseline::PcaBaseline(const AnchoredDataset& train, int64_t components) {
  N_ = train.theta.size(1);
  J_ = train.theta.size(2);
  NB_ = train.betas.size(1);
  auto raw = torch::cat({train.theta.flatten(1), train.gamma.flatten(1), train.tau, train.betas}, 1).to(torch::kDouble);
  mean_ = raw.mean(0);
  std_ = raw.std(0).clamp_min(1e-6);
  auto X = (raw - mean_) / std_;  // [S,D]
  auto svd = at::linalg_svd(X, false);
  auto Vh = std::get<2>(svd);  // [min(S,D),D]
  const int64_t K = std::min<int64_t>(components, Vh.size(0));
  basis_ = Vh.narrow(0, 0, K).t().contiguous();  // [D,K]
  coefficient_std_ = (std::get<1>(svd).narrow(0, 0, K) / std::sqrt(std::max<double>(1.0, static_cast<double>(X.size(0) - 1)))).to(torch::kFloat);
}

void PcaBaseline::to(torch::Device device) {
  mean_ = mean_.to(device);
  std_ = std_.to(device);
  basis_ = basis_.to(device);
  coefficient_std_ = coefficient_std_.to(device);
}

torch::Tensor PcaBaseline::project(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau, const torch::Tensor& betas) const {
  const int64_t S = theta.size(0);
  TORCH_CHECK(theta.dim() == 4 && theta.size(1) == N_ && theta.size(2) == J_ && gamma.sizes() == torch::IntArrayRef({S, N_, 3}) &&
                  tau.sizes() == torch::IntArrayRef({S, N_}) && betas.dim() == 2 && betas.size(0) == S && betas.size(1) <= NB_,
              "PcaBaseline::project: expected theta [S,", N_, ",", J_, ",6], gamma [S,", N_, ",3], tau [S,", N_, "], betas [S,<=", NB_, "], got ",
              theta.sizes(), ", ", gamma.sizes(), ", ", tau.sizes(), ", ", betas.sizes());
  const auto dev = mean_.device();
  auto b = torch::zeros({S, NB_}, torch::TensorOptions().dtype(torch::kDouble).device(dev));
  b.narrow(1, 0, betas.size(1)).copy_(betas);
  auto raw = torch::cat({theta.flatten(1).to(dev, torch::kDouble), gamma.flatten(1).to(dev, torch::kDouble), tau.to(dev, torch::kDouble), b}, 1);
  return torch::matmul((raw - mean_) / std_, basis_);
}

torch::Tensor PcaBaseline::project(const AnchoredDataset& data) const { return project(data.theta, data.gamma, data.tau, data.betas).to(torch::kCPU); }

DecodedMotion PcaBaseline::decode(const torch::Tensor& c) const {
  auto x = (torch::matmul(c.to(basis_.device(), torch::kDouble), basis_.t()) * std_ + mean_).to(torch::kFloat);
  const int64_t S = x.size(0);
  int64_t o = 0;
  auto take = [&](int64_t n) { auto t = x.narrow(1, o, n); o += n; return t; };
  DecodedMotion m;
  m.theta = take(N_ * J_ * 6).reshape({S, N_, J_, 6});
  m.gamma = take(N_ * 3).reshape({S, N_, 3});
  m.tau = take(N_).contiguous();
  return m;
}

DecodedMotion PcaBaseline::reconstruct(const AnchoredDataset& data) const { return decode(project(data)); }

DecodedMotion PcaBaseline::sample(int64_t count, at::Generator& generator) const {
  auto c = torch::randn({count, components()}, generator, torch::kFloat) * coefficient_std_.to(torch::kCPU);
  DecodedMotion m = decode(c.to(basis_.device()));
  // From τ₁ = 0 by the decoded steps, each at least 1 ms: a linear model does not keep them positive.
  const int64_t N = m.tau.size(1);
  auto steps = (m.tau.narrow(1, 1, N - 1) - m.tau.narrow(1, 0, N - 1)).clamp_min(1e-3);
  m.tau = torch::cat({torch::zeros_like(m.tau.narrow(1, 0, 1)), steps.cumsum(1)}, 1).contiguous();
  return m;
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

}  // namespace motionspace
