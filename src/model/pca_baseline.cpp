#include "motionspace/model/pca_baseline.h"

#include <algorithm>
#include <cmath>

#include <ATen/ATen.h>

namespace motionspace {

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

}  // namespace motionspace
