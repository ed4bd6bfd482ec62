#include "motionspace/motion/motion.h"

#include <cmath>
#include <stdexcept>

#include "motionspace/body/body_model.h"
#include "motionspace/body/lbs.h"
#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
using torch::indexing::Slice;

void RawMotion::validate(const std::string& where) const {
  if (!(fps > 0) || !std::isfinite(fps)) throw ParseError(where, "fps", "expected a positive frame rate, got " + std::to_string(fps));
  if (!poses.defined() || poses.dim() != 3 || poses.size(2) != 3 || poses.size(0) < 1)
    throw ParseError(where, "poses", "expected shape [T,J,3] with T >= 1, got " + (poses.defined() ? shape_to_string(poses.sizes()) : std::string("nothing")));
  require_shape(trans, {poses.size(0), 3}, where, "trans");
  if (!betas.defined() || betas.dim() != 1) throw ParseError(where, "betas", "expected shape [NB]");
  require_finite(poses, where, "poses");
  require_finite(trans, where, "trans");
  require_finite(betas, where, "betas");
}

void AnchoringOptions::validate() const {
  if (num_anchors < 2) throw std::invalid_argument("anchoring: num_anchors must be >= 2, got " + std::to_string(num_anchors));
}

torch::Tensor heading_angle(const torch::Tensor& root_rotations) {
  // Forward direction R·(0,0,1) = third column; heading = atan2(f_x, f_z).
  auto f = root_rotations.index({"...", Slice(), 2});
  return torch::atan2(f.select(-1, 0), f.select(-1, 2));
}

std::pair<torch::Tensor, torch::Tensor> canonicalise(const torch::Tensor& rotations, const torch::Tensor& trans,
                                                     const torch::Tensor& root_offset) {
  TORCH_CHECK(rotations.dim() == 4 && trans.dim() == 2 && root_offset.numel() == 3,
              "canonicalise: expected rotations [T,J,3,3], trans [T,3], root_offset [3], got ", rotations.sizes(), ", ",
              trans.sizes(), ", ", root_offset.sizes());
  // 1. Rotation that brings the initial heading to +Z.
  auto Ry = rotation_about_y(-heading_angle(rotations.select(1, 0).select(0, 0)));  // [3,3]
  auto R = rotations.clone();
  R.select(1, 0).copy_(torch::matmul(Ry, rotations.select(1, 0)));
  // 2. Rotate the pelvis path about the vertical through the origin: p' = Ry (J0 + t).
  auto off = root_offset.to(trans.options()).view({1, 3});
  auto p = torch::matmul(trans + off, Ry.t());
  // 3. Put the first pelvis position above the origin (keep its height).
  auto shift = p.index({Slice(0, 1)}).clone();
  shift.select(1, 1).zero_();
  return {R, p - shift - off};
}

std::pair<torch::Tensor, torch::Tensor> mirror_motions(const torch::Tensor& theta, const torch::Tensor& gamma,
                                                       const torch::Tensor& root_offset) {
  TORCH_CHECK(theta.dim() >= 3 && theta.size(-2) == kSmplJoints && theta.size(-1) == 6 && gamma.size(-1) == 3 && root_offset.size(-1) == 3,
              "mirror_motions: expected theta [...,N,24,6], gamma [...,N,3], root_offset [...,3], got ", theta.sizes(), ", ",
              gamma.sizes(), ", ", root_offset.sizes());
  // 1. The mirrored joint of each joint: left_* <-> right_*.
  std::vector<int64_t> mirrored_joint(kSmplJoints);
  for (int j = 0; j < kSmplJoints; ++j) {
    std::string name = kSmplJointNames[static_cast<size_t>(j)];
    if (name.rfind("left_", 0) == 0) name = "right_" + name.substr(5);
    else if (name.rfind("right_", 0) == 0) name = "left_" + name.substr(6);
    mirrored_joint[static_cast<size_t>(j)] = smpl_joint_index(name);
  }
  auto S = torch::diag(torch::tensor({-1.0f, 1.0f, 1.0f}, theta.options()));
  // 2. S·R·S on every joint, then the permutation.
  auto R = rotation_6d_to_matrix(theta);
  auto R_mirrored = torch::matmul(torch::matmul(S, R), S).index_select(-3, torch::tensor(mirrored_joint, torch::kLong).to(theta.device()));
  // 3. The pelvis path p = γ + J₀ reflected.
  auto J0 = root_offset.to(gamma.options()).unsqueeze(-2);  // [...,1,3]
  auto gamma_mirrored = torch::matmul(gamma + J0, S.to(gamma.options())) - J0;
  return {matrix_to_rotation_6d(R_mirrored).contiguous(), gamma_mirrored.contiguous()};
}

AnchoredMotion anchor_motion(const RawMotion& motion, int64_t start, int64_t end, const torch::Tensor& root_offset,
                             const AnchoringOptions& options) {
  options.validate();
  const int64_t T = motion.num_frames();
  TORCH_CHECK(start >= 0 && end < T && end > start, "anchor_motion: segment [", start, ",", end, "] outside [0,", T - 1, "]");
  const int64_t n = options.num_anchors;
  auto opts = motion.trans.options().dtype(torch::kFloat);
  // 1. Anchor times and the frames around them.
  const double duration = static_cast<double>(end - start) / motion.fps;
  auto tau = torch::linspace(0.0, duration, n, opts.dtype(torch::kDouble));
  auto frame = static_cast<double>(start) + tau * motion.fps;
  auto i0 = frame.floor().clamp(static_cast<double>(start), static_cast<double>(end - 1)).to(torch::kLong);
  auto alpha = (frame - i0.to(torch::kDouble)).clamp(0.0, 1.0).to(torch::kFloat);
  auto i1 = i0 + 1;
  // 2. Interpolate: SLERP per joint on quaternions [n,J,4], linear on translation.
  auto q = axis_angle_to_quaternion(motion.poses.to(torch::kFloat));
  auto qa = q.index_select(0, i0), qb = q.index_select(0, i1);
  auto R = quaternion_to_matrix(quaternion_slerp(qa, qb, alpha.view({n, 1}).expand({n, q.size(1)})));
  auto tr = motion.trans.to(torch::kFloat);
  auto a = alpha.view({n, 1});
  auto trans = (1 - a) * tr.index_select(0, i0) + a * tr.index_select(0, i1);
  // 3. Canonical frame.
  if (options.canonicalise) std::tie(R, trans) = canonicalise(R, trans, root_offset.to(torch::kFloat));
  AnchoredMotion out;
  out.theta = matrix_to_rotation_6d(R).contiguous();
  out.gamma = trans.contiguous();
  out.tau = tau.to(torch::kFloat);
  out.betas = motion.betas.to(torch::kFloat);
  out.label = motion.label;
  out.source = motion.source;
  out.source_start = motion.source_start + start;
  out.source_end = motion.source_start + end;
  return out;
}

std::pair<torch::Tensor, torch::Tensor> interpolate_anchors(const torch::Tensor& rotations, const torch::Tensor& trans,
                                                            const torch::Tensor& tau, const torch::Tensor& times) {
  const int64_t N = tau.size(0), J = rotations.size(1), T = times.size(0);
  TORCH_CHECK(N >= 2 && rotations.size(0) == N && trans.size(0) == N, "interpolate_anchors: expected N >= 2 anchors, got ",
              rotations.sizes(), ", ", trans.sizes(), ", ", tau.sizes());
  auto t = times.to(tau.options()).clamp(tau[0].item<double>(), tau[-1].item<double>());
  // Segment i with τ_i ≤ t < τ_{i+1}.
  auto i1 = torch::searchsorted(tau.contiguous(), t.contiguous(), false, true).clamp(1, N - 1);
  auto i0 = i1 - 1;
  auto t0 = tau.index_select(0, i0), t1 = tau.index_select(0, i1);
  auto alpha = ((t - t0) / (t1 - t0).clamp_min(1e-9)).clamp(0, 1);
  auto q = matrix_to_quaternion(rotations);
  auto R = quaternion_to_matrix(quaternion_slerp(q.index_select(0, i0), q.index_select(0, i1), alpha.view({T, 1}).expand({T, J})));
  auto a = alpha.view({T, 1}).to(trans.options());
  return {R, (1 - a) * trans.index_select(0, i0) + a * trans.index_select(0, i1)};
}

std::pair<torch::Tensor, torch::Tensor> interpolate_anchor_batch(const torch::Tensor& rotations, const torch::Tensor& trans,
                                                                 const torch::Tensor& tau, const torch::Tensor& times) {
  TORCH_CHECK(rotations.dim() == 5 && trans.dim() == 3 && tau.dim() == 2 && times.dim() == 2 && rotations.size(0) == tau.size(0) &&
                  trans.size(0) == tau.size(0) && times.size(0) == tau.size(0) && rotations.size(1) == tau.size(1) &&
                  trans.size(1) == tau.size(1) && tau.size(1) >= 2,
              "interpolate_anchor_batch: expected rotations [B,N,J,3,3], trans [B,N,3], tau [B,N] (N >= 2), times [B,T], got ",
              rotations.sizes(), ", ", trans.sizes(), ", ", tau.sizes(), ", ", times.sizes());
  const int64_t B = tau.size(0), N = tau.size(1), J = rotations.size(2), T = times.size(1);
  auto t = torch::minimum(torch::maximum(times.to(tau.options()), tau.narrow(1, 0, 1)), tau.narrow(1, N - 1, 1));
  auto i1 = torch::searchsorted(tau.contiguous(), t.contiguous(), false, true).clamp(1, N - 1);  // [B,T]
  auto i0 = i1 - 1;
  auto t0 = tau.gather(1, i0), t1 = tau.gather(1, i1);
  auto alpha = ((t - t0) / (t1 - t0).clamp_min(1e-9)).clamp(0, 1);
  auto q = matrix_to_quaternion(rotations);  // [B,N,J,4]
  auto at_frames = [&](const torch::Tensor& x, const torch::Tensor& idx) {  // x [B,N,…] at idx [B,T] → [B,T,…]
    std::vector<int64_t> view = {B, T}, shape = {B, T};
    for (int64_t d = 2; d < x.dim(); ++d) view.push_back(1), shape.push_back(x.size(d));
    return x.gather(1, idx.view(view).expand(shape));
  };
  auto R = quaternion_to_matrix(quaternion_slerp(at_frames(q, i0), at_frames(q, i1), alpha.unsqueeze(-1).expand({B, T, J})));
  auto a = alpha.unsqueeze(-1).to(trans.options());
  return {R, (1 - a) * at_frames(trans, i0) + a * at_frames(trans, i1)};
}

std::pair<torch::Tensor, torch::Tensor> playback_times(const torch::Tensor& tau, double fps) {
  TORCH_CHECK(fps > 0 && std::isfinite(fps), "playback_times: fps must be positive, got ", fps);
  TORCH_CHECK(tau.dim() == 2 && tau.size(1) >= 2, "playback_times: expected tau [B,N], got ", tau.sizes());
  TORCH_CHECK(torch::isfinite(tau).all().item<bool>(), "playback_times: expected finite timestamps");
  auto duration = tau.select(1, -1).to(torch::kDouble).clamp_min(0.0);
  // The frames `playback` gives each motion: ⌊τₙ·fps + 10⁻³⌋ + 1.
  auto frames = (duration * fps + 1e-3).floor() + 1;
  const int64_t T = std::max<int64_t>(frames.max().item<int64_t>(), 4);  // third differences need 4
  auto index = torch::arange(T, duration.options()).unsqueeze(0);
  return {(index / fps).to(tau.options()).expand({tau.size(0), T}).contiguous(), index < frames.unsqueeze(1)};
}

RawMotion resample(const RawMotion& m, double fps) {
  TORCH_CHECK(fps > 0 && std::isfinite(fps), "resample: fps must be positive, got ", fps);
  if (std::abs(fps - m.fps) < 1e-9 || m.num_frames() < 2) return m;
  const int64_t T = static_cast<int64_t>(std::floor(m.duration() * fps + 1e-6)) + 1;
  auto opts = m.trans.options().dtype(torch::kFloat);
  auto frame_times = torch::arange(m.num_frames(), opts) / m.fps;
  auto times = torch::arange(T, opts) / fps;
  auto [R, trans] = interpolate_anchors(axis_angle_to_matrix(m.poses.to(torch::kFloat)), m.trans.to(torch::kFloat), frame_times, times);
  RawMotion out = m;
  out.fps = fps;
  out.poses = matrix_to_axis_angle(R);
  out.trans = trans;
  out.source_start = static_cast<int64_t>(std::llround(static_cast<double>(m.source_start) * fps / m.fps));
  out.source_end = out.source_start + T - 1;
  return out;
}

RawMotion playback(const AnchoredMotion& m, double fps) {
  TORCH_CHECK(fps > 0, "playback: fps must be positive, got ", fps);
  const double duration = m.duration();
  const int64_t T = static_cast<int64_t>(std::floor(duration * fps + 1e-3)) + 1;
  auto times = torch::arange(T, m.tau.options()) / fps;
  auto [R, trans] = interpolate_anchors(rotation_6d_to_matrix(m.theta), m.gamma, m.tau, times);
  RawMotion out;
  out.fps = fps;
  out.poses = matrix_to_axis_angle(R);
  out.trans = trans;
  out.betas = m.betas;
  out.label = m.label;
  out.source = m.source;
  return out;
}

AnchoredMotion frames_as_anchors(const RawMotion& motion) {
  const int64_t T = motion.num_frames();
  AnchoredMotion a;
  a.theta = matrix_to_rotation_6d(axis_angle_to_matrix(motion.poses.reshape({T, -1, 3}).to(torch::kFloat))).contiguous();
  a.gamma = motion.trans.to(torch::kFloat).contiguous();
  a.tau = torch::arange(T, torch::kFloat) / static_cast<float>(motion.fps);
  a.betas = motion.betas.to(torch::kFloat);
  a.label = motion.label;
  a.source = motion.source;
  a.source_start = motion.source_start;
  a.source_end = motion.source_start + T - 1;
  return a;
}

torch::Tensor anchor_meshes(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& betas,
                            const torch::Tensor& vertex_ids) {
  TORCH_CHECK(theta.dim() == 4 && theta.size(3) == 6 && gamma.dim() == 3 && betas.dim() == 2 && theta.size(0) == gamma.size(0) &&
                  theta.size(0) == betas.size(0) && theta.size(1) == gamma.size(1),
              "anchor_meshes: expected theta [B,N,J,6], gamma [B,N,3], betas [B,NB], got ", theta.sizes(), ", ", gamma.sizes(),
              ", ", betas.sizes());
  // Shape once per motion, pose per anchor.
  return body.forward_sequences(betas, rotation_6d_to_matrix(theta), gamma, vertex_ids).vertices;
}

torch::Tensor anchor_mesh_squared_error(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& theta_hat,
                                        const torch::Tensor& gamma_hat, const torch::Tensor& betas, const torch::Tensor& vertex_ids) {
  TORCH_CHECK(theta.sizes() == theta_hat.sizes() && gamma.sizes() == gamma_hat.sizes(), "anchor_mesh_squared_error: expected motions of equal shape, got ",
              theta.sizes(), " and ", theta_hat.sizes());
  if (body.has_pose_correctives()) {
    auto M = anchor_meshes(body, theta, gamma, betas, vertex_ids), M_hat = anchor_meshes(body, theta_hat, gamma_hat, betas, vertex_ids);
    return (M_hat - M).square().sum({1, 2, 3});
  }
  // ΔÃ [B,J·4+1,N·3]; Σ_(t,r) ΔÃ[:,t,r]ᵀ G ΔÃ[:,t,r].
  auto stacked = [&](const torch::Tensor& th, const torch::Tensor& ga) {
    return stacked_transforms(body.joint_transforms(betas, rotation_6d_to_matrix(th)), ga);
  };
  auto dA = stacked(theta_hat, gamma_hat) - stacked(theta, gamma);
  auto G = body.skinning_gram(betas, vertex_ids);
  return (dA * torch::bmm(G, dA)).sum({1, 2});
}

}  // namespace motionspace
