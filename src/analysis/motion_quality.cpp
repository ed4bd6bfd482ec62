#include "motionspace/analysis/motion_quality.h"

#include <ATen/ATen.h>

#include <cmath>
#include <stdexcept>

#include "motionspace/motion/motion.h"
#include "motionspace/motion/rotation.h"

namespace motionspace {

void MotionQualityOptions::validate() const {
  if (!std::isfinite(ground_y)) throw std::invalid_argument("motion quality: ground_y must be finite");
  if (!(contact_height > 0 && contact_height < 1)) throw std::invalid_argument("motion quality: contact_height must be in (0, 1) m");
}

double estimate_ground(const torch::Tensor& vertices) {
  TORCH_CHECK(vertices.dim() == 4 && vertices.size(3) == 3, "estimate_ground: expected vertices [B,N,V,3], got ", vertices.sizes());
  auto lowest = std::get<0>(vertices.select(3, 1).min(2)).flatten().to(torch::kCPU, torch::kDouble);  // [B·N]
  return torch::quantile(lowest, 0.1).item<double>();
}

torch::Tensor mean_jerk(const torch::Tensor& x, const torch::Tensor& tau) {
  TORCH_CHECK(x.dim() == 4 && x.size(3) == 3 && tau.dim() == 2 && tau.size(0) == x.size(0) && tau.size(1) == x.size(1) && x.size(1) >= 4,
              "mean_jerk: expected x [B,N,P,3] and tau [B,N] with N >= 4, got ", x.sizes(), " and ", tau.sizes());
  auto X = x.to(torch::kDouble);
  auto t = tau.to(torch::kDouble).unsqueeze(-1).unsqueeze(-1);  // [B,N,1,1]
  auto diff = [](const torch::Tensor& a) { return a.narrow(1, 1, a.size(1) - 1) - a.narrow(1, 0, a.size(1) - 1); };
  auto mid = [](const torch::Tensor& a) { return 0.5 * (a.narrow(1, 1, a.size(1) - 1) + a.narrow(1, 0, a.size(1) - 1)); };
  // Velocity at the midpoints of the steps, acceleration at the midpoints of those, and so on.
  auto t1 = mid(t), t2 = mid(t1);
  auto v = diff(X) / diff(t).clamp_min(1e-6);    // [B,N-1,P,3]
  auto a = diff(v) / diff(t1).clamp_min(1e-6);   // [B,N-2,P,3]
  auto j = diff(a) / diff(t2).clamp_min(1e-6);   // [B,N-3,P,3]
  return j.norm(2, -1).mean({1, 2}).to(torch::kCPU);
}

MotionQuality motion_quality(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const MotionQualityOptions& o) {
  o.validate();
  TORCH_CHECK(m.theta.dim() == 4 && m.gamma.dim() == 3 && m.tau.dim() == 2 && betas.dim() == 2 && betas.size(0) == m.theta.size(0),
              "motion_quality: expected theta [B,N,J,6], gamma [B,N,3], tau [B,N], betas [B,NB], got ", m.theta.sizes(), ", ",
              m.gamma.sizes(), ", ", m.tau.sizes(), ", ", betas.sizes());
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  const int64_t B = m.theta.size(0), N = m.theta.size(1);
  MotionQuality q;
  q.duration_s = m.tau.select(1, -1).to(torch::kCPU, torch::kDouble);
  // 1. Anchor meshes [B,N,V,3] and posed joints [B,N,J,3].
  auto theta = m.theta.to(dev), gamma = m.gamma.to(dev), b = betas.to(dev), tau = m.tau.to(dev);
  auto verts = anchor_meshes(body, theta, gamma, b);
  auto R = rotation_6d_to_matrix(theta).flatten(0, 1);  // [B·N,J,3,3]
  auto joints = body.posed_joints(b.unsqueeze(1).expand({B, N, b.size(1)}).flatten(0, 1), R, gamma.flatten(0, 1)).view({B, N, -1, 3});
  // 2. Penetration: depth of the lowest vertex below the ground, per anchor.
  auto depth = (o.ground_y - std::get<0>(verts.select(3, 1).min(2))).clamp_min(0.0) * 1000.0;  // [B,N] mm
  q.penetration_mm = depth.mean(1).to(torch::kCPU, torch::kDouble);
  q.penetration_max_mm = std::get<0>(depth.max(1)).to(torch::kCPU, torch::kDouble);
  // 3. Skating: at each anchor the lowest vertex of the feet is the contact point (the supporting
  //    foot, as in the generator); while it is in contact at this anchor and the next, its
  //    horizontal speed is slip. A planted or rolling foot keeps it at zero: the next contact point
  //    takes over without sliding. The swing foot never counts, however low it passes.
  auto owner = std::get<1>(body.data().weights.max(1));
  auto ids = torch::nonzero((owner == 7) | (owner == 8) | (owner == 10) | (owner == 11)).squeeze(1).to(dev);
  TORCH_CHECK(ids.numel() > 0, "motion_quality: the body has no vertices skinned mostly by the ankles or feet (SMPL joints 7, 8, 10, 11)");
  auto feet = verts.index_select(2, ids);                          // [B,N,K,3]
  auto lowest = std::get<1>(feet.select(3, 1).min(2));             // [B,N] contact vertex per anchor
  auto idx = lowest.narrow(1, 0, N - 1).unsqueeze(-1).unsqueeze(-1).expand({B, N - 1, 1, 3});
  auto now = feet.narrow(1, 0, N - 1).gather(2, idx).squeeze(2);   // [B,N-1,3] the contact vertex at i …
  auto next = feet.narrow(1, 1, N - 1).gather(2, idx).squeeze(2);  // … and the same vertex at i+1
  const double top = o.ground_y + o.contact_height;
  auto contact = ((now.select(2, 1) < top) & (next.select(2, 1) < top)).to(torch::kDouble);  // [B,N-1]
  auto horizontal = torch::stack({next.select(2, 0) - now.select(2, 0), next.select(2, 2) - now.select(2, 2)}, -1).norm(2, -1).to(torch::kDouble);
  auto dt = (tau.narrow(1, 1, N - 1) - tau.narrow(1, 0, N - 1)).clamp_min(1e-6).to(torch::kDouble);
  auto steps = contact.sum(1);
  q.skating_cm_s = ((horizontal / dt * contact).sum(1) / steps.clamp_min(1.0) * 100.0).to(torch::kCPU);
  q.contact_fraction = (steps / static_cast<double>(N - 1)).to(torch::kCPU);
  // 4. Jerk of the joints.
  q.jerk_m_s3 = mean_jerk(joints, tau);
  return q;
}

}  // namespace motionspace
