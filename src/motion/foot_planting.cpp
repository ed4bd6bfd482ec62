#include "motionspace/motion/foot_planting.h"

#include <cmath>
#include <stdexcept>

#include "motionspace/body/body_model.h"
#include "motionspace/geometry/rotation.h"

namespace motionspace {
namespace {

/// Values given at the marked anchors, linearly interpolated in time to the others (held constant
/// before the first and after the last mark; zero for a motion without marks).
/// @param[in] value [B,N] @param[in] marked [B,N] bool @param[in] tau [B,N] @return [B,N]
torch::Tensor interpolate_from_marks(const torch::Tensor& value, const torch::Tensor& marked, const torch::Tensor& tau) {
  const int64_t N = value.size(1);
  auto index = torch::arange(N, torch::TensorOptions().dtype(torch::kLong).device(value.device())).unsqueeze(0).expand_as(marked);
  // The nearest marked anchor at or before each anchor, and at or after it (−1 / N when none).
  auto before = std::get<0>(torch::where(marked, index, torch::full_like(index, -1)).cummax(1));
  auto after = std::get<0>(torch::where(marked, index, torch::full_like(index, N)).flip({1}).cummin(1)).flip({1});
  auto has_before = before >= 0, has_after = after < N;
  auto b = torch::where(has_before, before, torch::where(has_after, after, torch::zeros_like(after)));
  auto a = torch::where(has_after, after, b);
  auto v_b = value.gather(1, b), v_a = value.gather(1, a), t_b = tau.gather(1, b), t_a = tau.gather(1, a);
  auto w = ((tau - t_b) / (t_a - t_b).clamp_min(1e-9)).clamp(0.0, 1.0);
  auto out = v_b + (v_a - v_b) * w;
  return torch::where(has_before | has_after, out, torch::zeros_like(out));
}

}  // namespace

void FootPlantingOptions::validate() const {
  if (!(contact_height > 0 && contact_height < 1)) throw std::invalid_argument("foot planting: contact_height must be in (0, 1) m");
  if (std::isinf(floor_y)) throw std::invalid_argument("foot planting: floor_y must be finite (or NaN for each motion's own floor)");
}

torch::Tensor planted_translation(const torch::Tensor& feet, const torch::Tensor& gamma, const torch::Tensor& tau,
                                  const FootPlantingOptions& o) {
  o.validate();
  TORCH_CHECK(feet.dim() == 4 && feet.size(3) == 3 && gamma.dim() == 3 && gamma.size(2) == 3 && feet.size(0) == gamma.size(0) &&
                  feet.size(1) == gamma.size(1) && tau.sizes() == gamma.sizes().slice(0, 2) && feet.size(1) >= 2,
              "planted_translation: expected feet [B,N,K,3], gamma [B,N,3], tau [B,N] with N >= 2, got ", feet.sizes(), ", ", gamma.sizes(),
              ", ", tau.sizes());
  const int64_t N = feet.size(1);
  // 1. The contact vertex of every anchor and whether it touches the motion's floor.
  auto [lowest_rel, contact_vertex] = feet.select(3, 1).min(2);                           // [B,N] root-relative
  auto lowest = lowest_rel + gamma.select(2, 1);                                           // [B,N] world
  auto own_floor = torch::quantile(lowest, 0.1, 1, /*keepdim=*/true);                      // [B,1]
  auto contact = lowest < own_floor + o.contact_height;                                    // [B,N]
  // 2. Vertical: the contact vertex on the floor where it touches, the offset interpolated between.
  auto floor = std::isnan(o.floor_y) ? own_floor : torch::full_like(own_floor, o.floor_y);
  auto height = gamma.select(2, 1) + interpolate_from_marks(floor - lowest, contact, tau.to(gamma.dtype()));  // [B,N]
  // 3. Horizontal: over a step in contact at both ends — on the corrected heights, so that a foot
  //    brought down to the floor is also held there — the contact vertex stays put.
  auto touching = lowest_rel + height < floor + o.contact_height;
  auto k = contact_vertex.narrow(1, 0, N - 1).unsqueeze(-1).unsqueeze(-1).expand({-1, -1, 1, 3});
  auto now = feet.narrow(1, 0, N - 1).gather(2, k).squeeze(2), next = feet.narrow(1, 1, N - 1).gather(2, k).squeeze(2);  // [B,N-1,3]
  auto decoded_step = gamma.narrow(1, 1, N - 1) - gamma.narrow(1, 0, N - 1);
  auto planted = (touching.narrow(1, 0, N - 1) & touching.narrow(1, 1, N - 1)).unsqueeze(-1);
  auto step = torch::where(planted, now - next, decoded_step);
  auto out = torch::cat({gamma.narrow(1, 0, 1), gamma.narrow(1, 0, 1) + step.cumsum(1)}, 1);
  out.select(2, 1).copy_(height);
  return out;
}

torch::Tensor plant_feet(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau,
                         const torch::Tensor& betas, const FootPlantingOptions& o) {
  TORCH_CHECK(theta.dim() == 4 && theta.size(3) == 6 && gamma.dim() == 3 && betas.dim() == 2 && betas.size(0) == theta.size(0),
              "plant_feet: expected theta [B,N,J,6], gamma [B,N,3], betas [B,NB], got ", theta.sizes(), ", ", gamma.sizes(), ", ", betas.sizes());
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  auto R = rotation_6d_to_matrix(theta.to(dev, torch::kFloat));                           // [B,N,J,3,3]
  auto zero = torch::zeros({theta.size(0), theta.size(1), 3}, R.options());
  auto feet = body.forward_sequences(betas.to(dev, torch::kFloat), R, zero, foot_vertex_ids(body)).vertices;  // [B,N,K,3]
  return planted_translation(feet, gamma.to(dev, torch::kFloat), tau.to(dev, torch::kFloat), o).to(gamma.device(), gamma.scalar_type());
}

}  // namespace motionspace
