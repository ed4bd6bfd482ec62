#include "motionspace/analysis/interpolation.h"

#include "motionspace/geometry/rotation.h"
#include "motionspace/motion/motion.h"

#include <stdexcept>

namespace motionspace {

std::pair<DecodedMotion, torch::Tensor> slerp_interpolation(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau,
                                                            const torch::Tensor& betas, int64_t steps) {
  TORCH_CHECK(theta.dim() == 4 && theta.size(0) == 2 && gamma.size(0) == 2 && tau.size(0) == 2 && betas.size(0) == 2 && steps >= 2,
              "slerp_interpolation: expected two motions (theta [2,N,J,6]) and steps >= 2, got ", theta.sizes(), ", steps ", steps);
  torch::NoGradGuard no_grad;
  const int64_t N = theta.size(1), J = theta.size(2);
  auto k = torch::linspace(0, 1, steps, gamma.options());  // [K]
  auto R = rotation_6d_to_matrix(theta);                    // [2,N,J,3,3]
  // [K,N,J,3,3]: every anchor and joint slerped with the same k.
  auto R0 = R[0].unsqueeze(0).expand({steps, N, J, 3, 3}), R1 = R[1].unsqueeze(0).expand({steps, N, J, 3, 3});
  auto Rk = matrix_slerp(R0.reshape({-1, 3, 3}), R1.reshape({-1, 3, 3}), k.view({steps, 1, 1}).expand({steps, N, J}).reshape({-1}))
                .view({steps, N, J, 3, 3});
  auto lerp = [&](const torch::Tensor& a) {
    auto kk = k.view({steps}).to(a.dtype());
    std::vector<int64_t> shape(static_cast<size_t>(a.dim()), 1);  // [K,1,…]
    shape[0] = steps;
    return (1 - kk.view(shape)) * a[0].unsqueeze(0) + kk.view(shape) * a[1].unsqueeze(0);
  };
  DecodedMotion m{matrix_to_rotation_6d(Rk), lerp(gamma), lerp(tau)};
  return {m, lerp(betas)};
}

std::pair<DecodedMotion, torch::Tensor> pca_interpolation(const PcaBaseline& pca, const AnchoredDataset& pair, int64_t steps) {
  TORCH_CHECK(pair.size() == 2 && steps >= 2, "pca_interpolation: expected two motions and steps >= 2, got ", pair.size(), " and ", steps);
  auto c = pca.project(pair);  // [2,K] (float64)
  auto k = torch::linspace(0, 1, steps, c.options()).unsqueeze(1);
  auto b = pair.betas.to(torch::kDouble);
  return {pca.decode((1 - k) * c[0] + k * c[1]), ((1 - k) * b[0] + k * b[1]).to(torch::kFloat)};
}

const InterpolatedPair& InterpolationComparison::get(const std::string& method) const {
  for (const auto& m : methods)
    if (m.method == method) return m;
  throw std::out_of_range("no interpolation method '" + method + "'");
}

InterpolationComparison compare_interpolations(CvaeImpl& model, const PcaBaseline& pca, BodyModelImpl& body, const AnchoredDataset& pair,
                                               int64_t steps) {
  const auto dev = body.device();
  InterpolationComparison c;
  auto [ours, ours_b] = interpolate_motions(model, pair.theta.to(dev), pair.gamma.to(dev), pair.tau.to(dev), pair.betas.to(dev), steps);
  auto [lin, lin_b] = pca_interpolation(pca, pair, steps);
  auto [slerp, slerp_b] = slerp_interpolation(pair.theta, pair.gamma, pair.tau, pair.betas, steps);
  MotionQualityOptions qo;
  {
    torch::NoGradGuard no_grad;
    qo.ground_y = estimate_ground(anchor_meshes(body, pair.theta.to(dev), pair.gamma.to(dev), pair.betas.to(dev)));
  }
  c.ground_y = qo.ground_y;
  c.reference = motion_quality(body, DecodedMotion{pair.theta, pair.gamma, pair.tau}, pair.betas, qo);
  c.methods = {{"ours", ours, ours_b, motion_quality(body, ours, ours_b, qo)},
               {"pca", lin, lin_b, motion_quality(body, lin, lin_b, qo)},
               {"slerp", slerp, slerp_b, motion_quality(body, slerp, slerp_b, qo)}};
  return c;
}

double interior_mean(const torch::Tensor& t) {
  return t.numel() > 2 ? t.narrow(0, 1, t.numel() - 2).mean().item<double>() : t.mean().item<double>();
}

bool changes_monotonically(const torch::Tensor& d) {
  auto diff = d.narrow(0, 1, d.numel() - 1) - d.narrow(0, 0, d.numel() - 1);
  const double sign = (d[-1] - d[0]).item<double>() >= 0 ? 1.0 : -1.0;
  return ((diff * sign) > -1e-3).all().item<bool>();
}

}  // namespace motionspace
