#include "motionspace/motion/vertex_error.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "motionspace/motion/motion.h"

namespace motionspace {
namespace {

/// The median of the finite values (the middle two averaged for an even count), as a Tukey box
/// draws it. @param[in] values [S] @return NaN when none is finite
double median_of_finite(const torch::Tensor& values) {
  auto v = values.to(torch::kCPU, torch::kDouble).contiguous();
  std::vector<double> finite;
  for (int64_t i = 0; i < v.numel(); ++i)
    if (std::isfinite(v.data_ptr<double>()[i])) finite.push_back(v.data_ptr<double>()[i]);
  if (finite.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(finite.begin(), finite.end());
  const size_t n = finite.size();
  return n % 2 ? finite[n / 2] : 0.5 * finite[n / 2 - 1] + 0.5 * finite[n / 2];
}

}  // namespace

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
  e.median_mm = median_of_finite(e.per_motion_mm);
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

}  // namespace motionspace
