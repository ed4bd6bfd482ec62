#include "motionspace/analysis/motion_quality.h"

#include <ATen/ATen.h>

#include <cmath>
#include <stdexcept>

#include "motionspace/geometry/rotation.h"
#include "motionspace/motion/motion.h"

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

torch::Tensor mean_jerk(const torch::Tensor& x, const torch::Tensor& tau, const torch::Tensor& valid) {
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
  auto per_step = j.norm(2, -1).mean(2);         // [B,N-3]
  if (!valid.defined()) return per_step.mean(1).to(torch::kCPU);
  const int64_t M = per_step.size(1);
  auto ok = (valid.narrow(1, 0, M) & valid.narrow(1, 1, M) & valid.narrow(1, 2, M) & valid.narrow(1, 3, M)).to(per_step.device()).to(torch::kDouble);
  return ((per_step * ok).sum(1) / ok.sum(1).clamp_min(1.0)).to(torch::kCPU);
}

std::pair<torch::Tensor, torch::Tensor> contact_slip(const torch::Tensor& feet, const torch::Tensor& times, const torch::Tensor& valid, double top) {
  const int64_t B = feet.size(0), N = feet.size(1);
  // At each frame the lowest vertex of the feet is the contact point (the supporting foot, as in
  // the generator); while it is in contact at this frame and the next, its horizontal speed is
  // slip. A planted or rolling foot keeps it at zero: the next contact point takes over without
  // sliding. The swing foot never counts, however low it passes.
  auto lowest = std::get<1>(feet.select(3, 1).min(2));             // [B,N] contact vertex per frame
  auto idx = lowest.narrow(1, 0, N - 1).unsqueeze(-1).unsqueeze(-1).expand({B, N - 1, 1, 3});
  auto now = feet.narrow(1, 0, N - 1).gather(2, idx).squeeze(2);   // [B,N-1,3] the contact vertex at i …
  auto next = feet.narrow(1, 1, N - 1).gather(2, idx).squeeze(2);  // … and the same vertex at i+1
  auto steps_valid = (valid.narrow(1, 0, N - 1) & valid.narrow(1, 1, N - 1)).to(feet.device()).to(torch::kDouble);
  auto contact = ((now.select(2, 1) < top) & (next.select(2, 1) < top)).to(torch::kDouble) * steps_valid;  // [B,N-1]
  auto horizontal = torch::stack({next.select(2, 0) - now.select(2, 0), next.select(2, 2) - now.select(2, 2)}, -1).norm(2, -1).to(torch::kDouble);
  auto dt = (times.narrow(1, 1, N - 1) - times.narrow(1, 0, N - 1)).clamp_min(1e-6).to(torch::kDouble);
  auto steps = contact.sum(1);
  return {((horizontal / dt * contact).sum(1) / steps.clamp_min(1.0) * 100.0).to(torch::kCPU),
          (steps / steps_valid.sum(1).clamp_min(1.0)).to(torch::kCPU)};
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
  // 3. Skating: the contact slip of the lowest foot vertex.
  auto feet = verts.index_select(2, foot_vertex_ids(body));  // [B,N,K,3]
  auto all = torch::ones({B, N}, torch::TensorOptions().dtype(torch::kBool).device(dev));
  std::tie(q.skating_cm_s, q.contact_fraction) = contact_slip(feet, tau, all, o.ground_y + o.contact_height);
  // 4. Jerk of the joints.
  q.jerk_m_s3 = mean_jerk(joints, tau);
  return q;
}

void PlausibilityOptions::validate() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0 && std::isfinite(v))) throw std::invalid_argument(std::string("plausibility: ") + name + " must be positive and finite");
  };
  positive(fps, "fps");
  positive(gmd_contact_height, "gmd_contact_height");
  positive(gmd_speed, "gmd_speed");
  positive(nemf_ankle_height, "nemf_ankle_height");
  positive(nemf_toe_height, "nemf_toe_height");
  positive(penetration_tolerance, "penetration_tolerance");
  positive(stance_speed, "stance_speed");
  positive(contact_height, "contact_height");
  if (!std::isfinite(floor_y)) throw std::invalid_argument("plausibility: floor_y must be finite");
  if (gmd_window < 1 || gmd_window % 2 == 0) throw std::invalid_argument("plausibility: gmd_window must be odd and >= 1");
  if (batch < 1) throw std::invalid_argument("plausibility: batch must be >= 1");
}

const std::vector<std::pair<std::string, torch::Tensor Plausibility::*>>& Plausibility::fields() {
  static const std::vector<std::pair<std::string, torch::Tensor Plausibility::*>> f = {
      {"skating_ratio", &Plausibility::skating_ratio}, {"foot_skate_cm_per_frame", &Plausibility::foot_skate_cm_per_frame},
      {"penetration_freq", &Plausibility::penetration_freq}, {"penetration_mm", &Plausibility::penetration_mm},
      {"float_mm", &Plausibility::float_mm}, {"jerk", &Plausibility::jerk},
      {"slip_cm_s", &Plausibility::slip_cm_s}, {"contact_fraction", &Plausibility::contact_fraction}};
  return f;
}

std::vector<std::pair<std::string, double>> Plausibility::means() const {
  std::vector<std::pair<std::string, double>> m;
  for (const auto& [key, field] : fields()) m.emplace_back(key, (this->*field).mean().item<double>());
  return m;
}

namespace {

constexpr int64_t kLeftAnkle = 7, kRightAnkle = 8, kLeftFoot = 10, kRightFoot = 11;

/// Mean of x [B,T] over the frames where w [B,T] (0/1) is set, per motion; 0 where none is.
torch::Tensor masked_mean(const torch::Tensor& x, const torch::Tensor& w) { return (x * w).sum(1) / w.sum(1).clamp_min(1.0); }

/// Velocities [B,T,P,3] of points x [B,T,P,3] at frames `times` [B,T]: central differences where
/// both neighbours are valid, one-sided at a motion's ends.
torch::Tensor frame_velocities(const torch::Tensor& x, const torch::Tensor& times, const torch::Tensor& valid) {
  const int64_t T = x.size(1);
  auto t = times.unsqueeze(-1).unsqueeze(-1);
  auto length = (t.narrow(1, 1, T - 1) - t.narrow(1, 0, T - 1)).clamp_min(1e-9);                       // [B,T-1,1,1]
  auto step_ok = (valid.narrow(1, 1, T - 1) & valid.narrow(1, 0, T - 1)).unsqueeze(-1).unsqueeze(-1).to(x.dtype());
  auto moved = (x.narrow(1, 1, T - 1) - x.narrow(1, 0, T - 1)) * step_ok;                             // [B,T-1,…]
  auto used = length * step_ok;
  // (x_{t+1} − x_{t−1}) / (t_{t+1} − t_{t−1}) where both neighbours are valid, one-sided at a motion's ends.
  auto pad = [](const torch::Tensor& a, bool front) {
    auto zero = torch::zeros_like(a.narrow(1, 0, 1));
    return front ? torch::cat({zero, a}, 1) : torch::cat({a, zero}, 1);
  };
  return (pad(moved, false) + pad(moved, true)) / (pad(used, false) + pad(used, true)).clamp_min(1e-9);
}

}  // namespace

torch::Tensor gmd_skating_ratio(const torch::Tensor& joints, const torch::Tensor& times, const torch::Tensor& valid, const PlausibilityOptions& o) {
  const int64_t B = joints.size(0), T = joints.size(1);
  // HumanML3D puts the floor at the motion's lowest joint; GMD's heights are above it.
  auto big = torch::full_like(joints.select(3, 1), 1e9);
  auto lowest = std::get<0>(torch::where(valid.unsqueeze(-1), joints.select(3, 1), big).flatten(1).min(1));  // [B]
  auto feet = joints.index_select(2, torch::tensor({kLeftFoot, kRightFoot}, torch::kLong).to(joints.device()));  // [B,T,2,3]
  auto height = feet.select(3, 1) - lowest.view({B, 1, 1});
  auto step_ok = (valid.narrow(1, 1, T - 1) & valid.narrow(1, 0, T - 1)).unsqueeze(-1);  // [B,T-1,1]
  auto dxz = torch::stack({feet.select(3, 0), feet.select(3, 2)}, -1);
  auto dt = (times.narrow(1, 1, T - 1) - times.narrow(1, 0, T - 1)).clamp_min(1e-9).unsqueeze(-1);
  auto speed = (dxz.narrow(1, 1, T - 1) - dxz.narrow(1, 0, T - 1)).norm(2, -1) / dt * step_ok.to(dxz.dtype());  // [B,T-1,2]
  // scipy's uniform_filter1d(size=w, mode='constant'): a centred mean with zeros outside.
  auto average = torch::avg_pool1d(speed.permute({0, 2, 1}), o.gmd_window, 1, o.gmd_window / 2, false, true).permute({0, 2, 1});
  auto contact = (height.narrow(1, 0, T - 1) < o.gmd_contact_height) & (height.narrow(1, 1, T - 1) < o.gmd_contact_height);
  auto skating = (contact & (speed > o.gmd_speed) & (average > o.gmd_speed)).any(2) & step_ok.squeeze(-1);  // either foot
  return skating.to(torch::kDouble).sum(1) / step_ok.squeeze(-1).to(torch::kDouble).sum(1).clamp_min(1.0);
}

namespace {

/// NeMF's height-weighted foot skating: v·(2 − 2^{h/H}) on ankles and feet in contact (h < H), cm per frame.
torch::Tensor nemf_foot_skate(const torch::Tensor& joints, const torch::Tensor& velocity, const torch::Tensor& valid, const PlausibilityOptions& o) {
  auto ids = torch::tensor({kLeftAnkle, kRightAnkle, kLeftFoot, kRightFoot}, torch::kLong).to(joints.device());
  auto H = torch::tensor({o.nemf_ankle_height, o.nemf_ankle_height, o.nemf_toe_height, o.nemf_toe_height}, joints.options());
  auto h = joints.index_select(2, ids).select(3, 1) - o.floor_y;  // [B,T,4]
  auto v = velocity.index_select(2, ids);
  auto per_frame = torch::stack({v.select(3, 0), v.select(3, 2)}, -1).norm(2, -1) / o.fps;  // metres per frame
  auto contact = (h < H).to(joints.dtype());
  auto weight = 2.0 - torch::pow(2.0, (h / H).clamp(0, 1));
  auto skate = (per_frame * weight * contact * 100.0).mean(2);  // [B,T]
  return masked_mean(skate, valid.to(skate.dtype()));
}

/// Every measure on frames at `times` (padding where `valid` is false).
Plausibility measure_frames(const torch::Tensor& joints, const torch::Tensor& feet, const torch::Tensor& times, const torch::Tensor& valid,
                            const PlausibilityOptions& o) {
  Plausibility p;
  auto w = valid.to(torch::kDouble);
  auto J = joints.to(torch::kDouble), tt = times.to(torch::kDouble);
  auto velocity = frame_velocities(J, tt, valid);
  p.skating_ratio = gmd_skating_ratio(J, tt, valid, o).cpu();
  p.foot_skate_cm_per_frame = nemf_foot_skate(J, velocity, valid, o).cpu();
  auto lowest = std::get<0>(feet.select(3, 1).min(2)).to(torch::kDouble);  // [B,T] lowest foot vertex
  auto depth = (o.floor_y - lowest).clamp_min(0.0);
  p.penetration_freq = masked_mean((depth > o.penetration_tolerance).to(torch::kDouble), w).cpu();
  p.penetration_mm = masked_mean(depth * 1000.0, w).cpu();
  auto toes = velocity.index_select(2, torch::tensor({kLeftFoot, kRightFoot}, torch::kLong).to(J.device())).norm(2, -1);  // [B,T,2]
  auto stance = (std::get<0>(toes.min(2)) < o.stance_speed).to(torch::kDouble) * w;
  p.float_mm = masked_mean((lowest - o.floor_y).clamp_min(0.0) * 1000.0, stance).cpu();
  p.jerk = mean_jerk(J, tt, valid);
  std::tie(p.slip_cm_s, p.contact_fraction) = contact_slip(feet, times, valid, o.floor_y + o.contact_height);
  return p;
}

/// Joints [B,T,J,3] and foot vertices [B,T,K,3] of motions posed at frames of rotations [B,T,J,3,3], trans [B,T,3].
std::pair<torch::Tensor, torch::Tensor> pose_frames(BodyModelImpl& body, const torch::Tensor& betas, const torch::Tensor& R,
                                                    const torch::Tensor& trans, const torch::Tensor& foot_ids) {
  auto out = body.forward_sequences(betas, R, trans, foot_ids);
  return {out.joints, out.vertices};
}

Plausibility concatenate(const std::vector<Plausibility>& parts) {
  auto cat = [&](torch::Tensor Plausibility::*field) {
    std::vector<torch::Tensor> v;
    for (const auto& p : parts) v.push_back(p.*field);
    return torch::cat(v);
  };
  Plausibility p;
  for (const auto& [key, field] : Plausibility::fields()) p.*field = cat(field);
  return p;
}

}  // namespace

PlausibilityReport plausibility(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const PlausibilityOptions& o) {
  o.validate();
  TORCH_CHECK(m.theta.dim() == 4 && m.gamma.dim() == 3 && m.tau.dim() == 2 && betas.dim() == 2 && betas.size(0) == m.theta.size(0) &&
                  m.theta.size(1) >= 4,
              "plausibility: expected theta [B,N,J,6] (N >= 4), gamma [B,N,3], tau [B,N], betas [B,NB], got ", m.theta.sizes(), ", ",
              m.gamma.sizes(), ", ", m.tau.sizes(), ", ", betas.sizes());
  TORCH_CHECK(torch::isfinite(m.tau).all().item<bool>() && torch::isfinite(m.gamma).all().item<bool>() && torch::isfinite(m.theta).all().item<bool>(),
              "plausibility: expected finite motions, got NaN or Inf");
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  const auto foot_ids = foot_vertex_ids(body);
  std::vector<Plausibility> playback, anchors;
  for (int64_t s = 0; s < m.theta.size(0); s += o.batch) {
    const int64_t n = std::min(o.batch, m.theta.size(0) - s);
    auto theta = m.theta.narrow(0, s, n).to(dev), gamma = m.gamma.narrow(0, s, n).to(dev), tau = m.tau.narrow(0, s, n).to(dev);
    auto b = betas.narrow(0, s, n).to(dev);
    auto R = rotation_6d_to_matrix(theta);  // [n,N,J,3,3]
    // At the anchors.
    auto [joints, feet] = pose_frames(body, b, R, gamma, foot_ids);
    anchors.push_back(measure_frames(joints, feet, tau, torch::ones_like(tau, torch::kBool), o));
    // Played back at fps, as `playback` and the exporters do (SLERP between anchors).
    auto [times, valid] = playback_times(tau, o.fps);
    auto [R_frames, trans_frames] = interpolate_anchor_batch(R, gamma, tau, times);
    std::tie(joints, feet) = pose_frames(body, b, R_frames, trans_frames, foot_ids);
    playback.push_back(measure_frames(joints, feet, times, valid, o));
  }
  return {concatenate(playback), concatenate(anchors)};
}

double estimate_floor(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas) {
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  const auto foot_ids = foot_vertex_ids(body);
  std::vector<torch::Tensor> lowest;
  for (int64_t s = 0; s < m.theta.size(0); s += 64) {
    const int64_t n = std::min<int64_t>(64, m.theta.size(0) - s);
    auto feet = anchor_meshes(body, m.theta.narrow(0, s, n).to(dev), m.gamma.narrow(0, s, n).to(dev), betas.narrow(0, s, n).to(dev), foot_ids);
    lowest.push_back(std::get<0>(feet.select(3, 1).min(2)).flatten().to(torch::kCPU, torch::kDouble));
  }
  return torch::quantile(torch::cat(lowest), 0.1).item<double>();
}

}  // namespace motionspace
