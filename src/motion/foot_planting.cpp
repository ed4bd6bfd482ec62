#include "motionspace/motion/foot_planting.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/geometry/rotation.h"

// LAPACK's banded Cholesky solver (the liblapack.so.3 LibTorch itself links).
extern "C" void dpbsv_(const char* uplo, const int* n, const int* kd, const int* nrhs, double* ab, const int* ldab, double* b, const int* ldb, int* info);

namespace motionspace {
namespace {

/// Normal equations of B least-squares problems Σ_r w_r (c_r·x − t_r)² whose rows each touch at
/// most three consecutive unknowns x_i ∈ R^K: a symmetric matrix of bandwidth 2 and its right-hand side.
struct BandedSystem {
  torch::Tensor diagonal;  ///< [B,N] A(i, i)
  torch::Tensor below1;    ///< [B,N−1] A(i + 1, i)
  torch::Tensor below2;    ///< [B,N−2] A(i + 2, i)
  torch::Tensor rhs;       ///< [B,N,K]

  BandedSystem(int64_t B, int64_t N, int64_t K, const torch::TensorOptions& options)
      : diagonal(torch::zeros({B, N}, options)), below1(torch::zeros({B, N - 1}, options)), below2(torch::zeros({B, std::max<int64_t>(N - 2, 0)}, options)),
        rhs(torch::zeros({B, N, K}, options)) {}
};

/// x [...,M] with `before` zeros in front of its last dimension and `after` behind.
torch::Tensor shifted(const torch::Tensor& x, int64_t before, int64_t after) { return torch::constant_pad_nd(x, {before, after}); }

/// Rows w_i (x_i − t_i)². @param[in] w [B,N] @param[in] t [B,N,K]
void add_value_rows(BandedSystem& s, const torch::Tensor& w, const torch::Tensor& t) {
  s.diagonal += w;
  s.rhs += w.unsqueeze(-1) * t;
}

/// Rows w_i (x_{i+1} − x_i − t_i)². @param[in] w [B,N−1] @param[in] t [B,N−1,K]
void add_step_rows(BandedSystem& s, const torch::Tensor& w, const torch::Tensor& t) {
  s.diagonal += shifted(w, 0, 1) + shifted(w, 1, 0);
  s.below1 -= w;
  auto wt = (w.unsqueeze(-1) * t).transpose(1, 2);  // [B,K,N−1]
  s.rhs += (shifted(wt, 1, 0) - shifted(wt, 0, 1)).transpose(1, 2);
}

/// Rows w_i (a_i x_i − (a_i + b_i) x_{i+1} + b_i x_{i+2})²: a change of rate between two steps.
/// @param[in] w [B,N−2] @param[in] a [B,N−2] @param[in] b [B,N−2]
void add_rate_change_rows(BandedSystem& s, const torch::Tensor& w, const torch::Tensor& a, const torch::Tensor& b) {
  const auto c = -(a + b);
  s.diagonal += shifted(w * a * a, 0, 2) + shifted(w * c * c, 1, 1) + shifted(w * b * b, 2, 0);
  s.below1 += shifted(w * a * c, 0, 1) + shifted(w * c * b, 1, 0);
  s.below2 += w * a * b;
}

/// x [B,N,K] of the normal equations (symmetric positive definite), by LAPACK's dpbsv on the CPU.
torch::Tensor solve(const BandedSystem& s) {
  const int64_t B = s.diagonal.size(0), N = s.diagonal.size(1), K = s.rhs.size(2);
  const auto cpu = torch::TensorOptions().dtype(torch::kDouble);
  // Lower band storage, column-major: column j holds A(j, j), A(j + 1, j), A(j + 2, j).
  auto ab = torch::zeros({B, N, 3}, cpu);
  ab.select(2, 0).copy_(s.diagonal);
  ab.select(2, 1).narrow(1, 0, N - 1).copy_(s.below1);
  if (N > 2) ab.select(2, 2).narrow(1, 0, N - 2).copy_(s.below2);
  auto x = s.rhs.to(torch::kCPU, torch::kDouble).transpose(1, 2).contiguous();  // [B,K,N]: column-major N × K
  const int n = static_cast<int>(N), kd = 2, nrhs = static_cast<int>(K), ldab = 3, ldb = n;
  for (int64_t m = 0; m < B; ++m) {
    int info = 0;
    dpbsv_("L", &n, &kd, &nrhs, ab[m].data_ptr<double>(), &ldab, x[m].data_ptr<double>(), &ldb, &info);
    if (info != 0) throw std::runtime_error("foot planting: the least-squares system is singular (dpbsv info " + std::to_string(info) + ")");
  }
  return x.transpose(1, 2).to(s.rhs.options());
}

/// Time steps Δτ_i [B,N−1] of anchors at times τ [B,N].
torch::Tensor time_steps(const torch::Tensor& tau) {
  const int64_t N = tau.size(1);
  return (tau.narrow(1, 1, N - 1) - tau.narrow(1, 0, N - 1)).clamp_min(1e-6);
}

/// Rows of one correction x [B,N,K], each an integral over time so that weights and time scales
/// mean the same at any spacing of the anchors (100 per cycle, or a recording's frames):
/// values ∫ w_v (x − t_v)² dt, steps ∫ w_s (ẋ − t_s/Δτ)² dt = w_s (Δx − t_s)²/Δτ, and a smoothing
/// term T^p ∫ ẍ² dt with p = 2 for a correction fitted by its steps (rates), 4 by its values.
struct CorrectionRows {
  torch::Tensor value_weight, value;  ///< [B,N], [B,N,K]
  torch::Tensor step_weight, step;    ///< [B,N−1], [B,N−1,K] (undefined: no step rows)
};

/// The least-squares correction x [B,N,K] of `rows` at anchors τ [B,N], smoothed over `seconds` (T).
torch::Tensor smooth_correction(const CorrectionRows& rows, const torch::Tensor& tau, double seconds) {
  const int64_t B = rows.value.size(0), N = rows.value.size(1);
  const auto f64 = [](const torch::Tensor& x) { return x.to(torch::kDouble); };  // the normal equations square the rows' scales
  BandedSystem s(B, N, rows.value.size(2), rows.value.options().dtype(torch::kDouble));
  auto dt = time_steps(f64(tau));
  add_value_rows(s, f64(rows.value_weight) * 0.5 * (shifted(dt, 0, 1) + shifted(dt, 1, 0)), f64(rows.value));
  if (rows.step.defined()) add_step_rows(s, f64(rows.step_weight) / dt, f64(rows.step));
  if (N > 2 && seconds > 0) {
    auto before = dt.narrow(1, 0, N - 2), after = dt.narrow(1, 1, N - 2);
    const double scale = std::pow(seconds, rows.step.defined() ? 2 : 4);
    add_rate_change_rows(s, scale / (0.5 * (before + after)), 1.0 / before, 1.0 / after);  // ∫ ẍ² dt ≈ Σ (Δrate)² / Δτ̄
  }
  return solve(s).to(rows.value.scalar_type());
}

/// The vertical correction η [B,N] that puts a contact point on the floor at the anchors where it
/// touches (weight 1) and keeps the decode elsewhere (`free_weight`).
/// @param[in] lowest [B,N] height of the contact point @param[in] floor [B,1]
torch::Tensor onto_floor(const torch::Tensor& lowest, const torch::Tensor& floor, const torch::Tensor& tau, double seconds, const FootPlantingOptions& o) {
  auto on = (lowest < floor + o.contact_height).to(lowest.dtype());
  CorrectionRows rows;
  rows.value_weight = on + (1.0 - on) * o.free_weight;
  rows.value = (on * (floor - lowest)).unsqueeze(-1);
  return smooth_correction(rows, tau, seconds).squeeze(-1);
}

/// What planting needs of a set of foot vertices: at each anchor the height of the lowest one, and
/// how far that vertex slides horizontally (x, z) to the next anchor.
struct FootTrack {
  torch::Tensor lowest;  ///< [B,N]
  torch::Tensor slide;   ///< [B,N−1,2]
};

/// The track of foot vertices [B,N,K,3].
FootTrack track(const torch::Tensor& feet) {
  const int64_t N = feet.size(1);
  auto [lowest, vertex] = feet.select(3, 1).min(2);                                        // [B,N]
  auto k = vertex.narrow(1, 0, N - 1).unsqueeze(-1).unsqueeze(-1).expand({-1, -1, 1, 3});
  auto slide = (feet.narrow(1, 1, N - 1).gather(2, k) - feet.narrow(1, 0, N - 1).gather(2, k)).squeeze(2);  // [B,N−1,3]
  return {lowest, torch::stack({slide.select(2, 0), slide.select(2, 2)}, 2)};
}

/// A root-relative track moved by the root translation γ [B,N,3].
FootTrack in_world(const FootTrack& rel, const torch::Tensor& gamma) {
  const int64_t N = gamma.size(1);
  auto step = gamma.narrow(1, 1, N - 1) - gamma.narrow(1, 0, N - 1);
  return {rel.lowest + gamma.select(2, 1), rel.slide + torch::stack({step.select(2, 0), step.select(2, 2)}, 2)};
}

/// The track of two feet together: at each anchor, the lower one's.
FootTrack lower_of(const FootTrack& a, const FootTrack& b) {
  const int64_t N = a.lowest.size(1);
  auto a_lower = a.lowest <= b.lowest;
  return {torch::where(a_lower, a.lowest, b.lowest), torch::where(a_lower.narrow(1, 0, N - 1).unsqueeze(-1), a.slide, b.slide)};
}

/// Steps whose two anchors touch: the lowest of `feet` within `contact_height` of the floor at both.
/// @param[in] lowest [B,N] @param[in] floor [B,1] @return [B,N−1] bool
torch::Tensor touching_steps(const torch::Tensor& lowest, const torch::Tensor& floor, const FootPlantingOptions& o) {
  const int64_t N = lowest.size(1);
  auto touching = lowest < floor + o.contact_height;
  return touching.narrow(1, 0, N - 1) & touching.narrow(1, 1, N - 1);
}

/// Puts the x and z of `horizontal` [B,N,2] and `vertical` [B,N] together as [B,N,3].
torch::Tensor xyz(const torch::Tensor& horizontal, const torch::Tensor& vertical) {
  return torch::stack({horizontal.select(2, 0), vertical, horizontal.select(2, 1)}, 2);
}

/// The root's correction [B,N,3] (stage 1) from the track of both feet in the world.
torch::Tensor root_correction(const FootTrack& feet, const torch::Tensor& floor, const torch::Tensor& tau, const FootPlantingOptions& o) {
  const int64_t B = feet.lowest.size(0), N = feet.lowest.size(1);
  auto eta = onto_floor(feet.lowest, floor, tau, o.height_seconds, o);                     // [B,N]
  auto planted = touching_steps(feet.lowest + eta, floor, o).to(eta.dtype());            // [B,N−1]
  CorrectionRows rows;
  rows.step_weight = torch::ones_like(planted);  // held or decoded, every step counts alike
  rows.step = -planted.unsqueeze(-1) * feet.slide;
  const double follow = o.follow_seconds;
  rows.value_weight = torch::full({B, N}, follow > 0 ? 1.0 / (follow * follow) : 0.0, eta.options());  // the decoded path, beyond `follow_seconds`
  if (follow <= 0) rows.value_weight.select(1, 0).fill_(1.0);                                        // or only its first anchor
  rows.value = torch::zeros({B, N, 2}, eta.options());
  return xyz(smooth_correction(rows, tau, o.root_seconds), eta);
}

/// Steps of a foot's stance: both anchors within `contact_height` of the floor and slower than
/// `stance_speed`, so that a swing passing low is not stopped. @return [B,N−1] bool
torch::Tensor stance_steps(const FootTrack& foot, const torch::Tensor& floor, const torch::Tensor& tau, const FootPlantingOptions& o) {
  return touching_steps(foot.lowest, floor, o) & (foot.slide.norm(2, -1) < o.stance_speed * time_steps(tau));
}

/// One foot's horizontal correction [B,N,3] (stage 2; y = 0: heights are the root's, and a foot
/// pulled to the floor by its leg pops at every landing): over the `held` steps [B,N−1] its
/// contact vertex moved by `step` [B,N−1,2] more than it does, elsewhere the correction released
/// to zero (`foot_release_seconds`).
torch::Tensor foot_correction(const torch::Tensor& held, const torch::Tensor& step, const torch::Tensor& tau, const FootPlantingOptions& o) {
  const int64_t B = held.size(0), N = held.size(1) + 1;
  auto planted = held.to(step.dtype());
  auto on = (shifted(planted, 0, 1) + shifted(planted, 1, 0)).clamp_max(1.0);            // [B,N] anchors of held steps
  CorrectionRows rows;
  rows.step_weight = planted;
  rows.step = planted.unsqueeze(-1) * step;
  rows.value_weight = on * o.free_weight + (1.0 - on) / (o.foot_release_seconds * o.foot_release_seconds);
  rows.value = torch::zeros({B, N, 2}, planted.options());
  return xyz(smooth_correction(rows, tau, o.foot_seconds), torch::zeros({B, N}, planted.options()));
}

/// The correction that holds a foot's contact vertex in place over its own stance steps.
/// @param[in] foot the foot's track in the world
torch::Tensor stance_correction(const FootTrack& foot, const torch::Tensor& floor, const torch::Tensor& tau, const FootPlantingOptions& o) {
  return foot_correction(stance_steps(foot, floor, tau, o), -foot.slide, tau, o);
}

/// SMPL joints of one leg; the hip's parent is the pelvis (joint 0).
struct Leg {
  int64_t hip, knee, ankle;
  FootSide side;
};
constexpr Leg kLegs[] = {{1, 4, 7, FootSide::kLeft}, {2, 5, 8, FootSide::kRight}};

/// Two-bone inverse kinematics: new local rotations of a leg's hip, knee and ankle so that the
/// ankle moves by `offset` (as far as the leg reaches), the knee stays in the plane of the hip, the
/// target and its old position, and the foot keeps its world orientation.
/// @param[in,out] R [B,N,J,3,3] local rotations @param[in] G [B,N,J,3,3] global rotations
/// @param[in] P [B,N,J,3] joint positions @param[in] offset [B,N,3]
void reach(torch::Tensor& R, const torch::Tensor& G, const torch::Tensor& P, const torch::Tensor& offset, const Leg& leg) {
  auto joint = [](const torch::Tensor& x, int64_t j) { return x.select(2, j); };
  auto dot = [](const torch::Tensor& a, const torch::Tensor& b) { return (a * b).sum(-1, true); };
  auto H = joint(P, leg.hip), K = joint(P, leg.knee), A = joint(P, leg.ankle);
  auto l1 = (K - H).norm(2, -1, true), l2 = (A - K).norm(2, -1, true);
  auto v = A + offset - H;
  auto u = v / v.norm(2, -1, true).clamp_min(1e-9);
  auto d = torch::max(torch::min(v.norm(2, -1, true), 0.9999 * (l1 + l2)), (l1 - l2).abs() + 1e-4);
  // The knee's new place in the plane of u and the old knee's direction away from u; a leg held
  // straight has none, and takes the thigh's forward axis (SMPL: z) instead of numerical noise.
  auto forward = joint(G, leg.hip).select(-1, 2);
  auto across = (K - H) - dot(K - H, u) * u + 1e-3 * (forward - dot(forward, u) * u);
  auto w = across / across.norm(2, -1, true).clamp_min(1e-9);
  auto along = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d);
  auto K_new = H + along * u + torch::sqrt((l1 * l1 - along * along).clamp_min(0.0)) * w;
  auto A_new = H + d * u;
  auto thigh = rotation_between(K - H, K_new - H);                                                         // [B,N,3,3]
  auto shin = rotation_between(torch::matmul(thigh, (A - K).unsqueeze(-1)).squeeze(-1), A_new - K_new);
  auto G_hip = torch::matmul(thigh, joint(G, leg.hip));
  auto G_knee = torch::matmul(shin, torch::matmul(thigh, joint(G, leg.knee)));
  joint(R, leg.hip).copy_(torch::matmul(joint(G, 0).transpose(-1, -2), G_hip));
  joint(R, leg.knee).copy_(torch::matmul(G_hip.transpose(-1, -2), G_knee));
  joint(R, leg.ankle).copy_(torch::matmul(G_knee.transpose(-1, -2), joint(G, leg.ankle)));
}

/// Whether `parents` chain pelvis → hip → knee → ankle as SMPL does (legs can be bent by `reach`).
bool has_smpl_legs(const std::vector<int64_t>& parents) {
  for (const auto& leg : kLegs)
    if (static_cast<int64_t>(parents.size()) <= leg.ankle || parents[leg.hip] != 0 || parents[leg.knee] != leg.hip || parents[leg.ankle] != leg.knee) return false;
  return true;
}

constexpr int64_t kAnchorsPerChunk = 4096;  // anchors posed at once: a long recording's foot vertices need not be held all at once

/// The root-relative tracks of the left and right foot of B bodies in N poses, posed in chunks of
/// anchors that overlap by one (the slide of a chunk's last anchor needs the next chunk's first).
/// @param[in] betas [B,NB] @param[in] R [B,N,J,3,3]
std::pair<FootTrack, FootTrack> foot_tracks(BodyModelImpl& body, const torch::Tensor& betas, const torch::Tensor& R) {
  const int64_t B = R.size(0), N = R.size(1);
  const auto left = foot_vertex_ids(body, FootSide::kLeft), right = foot_vertex_ids(body, FootSide::kRight);
  const auto ids = torch::cat({left, right});
  std::vector<torch::Tensor> lowest[2], slide[2];
  for (int64_t from = 0;; from += kAnchorsPerChunk) {  // N ≥ 2: the last chunk holds at least two anchors
    const int64_t n = std::min(kAnchorsPerChunk + 1, N - from);
    auto feet = body.forward_sequences(betas, R.narrow(1, from, n), torch::zeros({B, n, 3}, R.options()), ids).vertices;  // [B,n,K,3]
    const FootTrack side[2] = {track(feet.narrow(2, 0, left.size(0))), track(feet.narrow(2, left.size(0), right.size(0)))};
    const bool last = from + n == N;
    for (int s = 0; s < 2; ++s) {
      lowest[s].push_back(last ? side[s].lowest : side[s].lowest.narrow(1, 0, n - 1));
      slide[s].push_back(side[s].slide);
    }
    if (last) break;
  }
  return {{torch::cat(lowest[0], 1), torch::cat(slide[0], 1)}, {torch::cat(lowest[1], 1), torch::cat(slide[1], 1)}};
}

/// The motion's floor [B,1]: the given one, or its own (10th percentile of the lowest foot vertex).
torch::Tensor motion_floor(const torch::Tensor& lowest, const FootPlantingOptions& o) {
  auto own = torch::quantile(lowest, 0.1, 1, /*keepdim=*/true);
  return std::isnan(o.floor_y) ? own : torch::full_like(own, o.floor_y);
}

/// A foot's correction below this (m) moves nothing: its leg keeps its rotations exactly (`reach`
/// with no offset is not exactly the identity).
constexpr double kLeastCorrection = 1e-6;

/// Whether a correction [B,N,3] moves its foot at each anchor: [B,N] bool.
torch::Tensor moves(const torch::Tensor& correction) { return correction.norm(2, -1) >= kLeastCorrection; }

/// R [B,N,J,3,3] with each leg bent (`reach`) so that its ankle moves by its foot's correction
/// [B,N,3] (left, right); a leg keeps its rotations exactly wherever its correction moves nothing.
torch::Tensor bend_legs(BodyModelImpl& body, const torch::Tensor& betas, const torch::Tensor& R, const std::array<torch::Tensor, 2>& corrections) {
  auto A = body.joint_transforms(betas, R);                                                // [B,N,J,4,4]
  auto G = A.narrow(-2, 0, 3).narrow(-1, 0, 3);
  auto J = body.rest_joints(betas).unsqueeze(1);                                           // [B,1,J,3]
  auto P = torch::matmul(G, J.unsqueeze(-1)).squeeze(-1) + A.narrow(-2, 0, 3).select(-1, 3);  // [B,N,J,3] root-relative
  auto bent = R.clone();
  for (const auto& leg : kLegs) {
    const auto& correction = corrections[leg.side == FootSide::kLeft ? 0 : 1];
    reach(bent, G, P, correction.to(R.dtype()), leg);
    const auto kept = (~moves(correction)).view({R.size(0), R.size(1), 1, 1});
    for (const int64_t j : {leg.hip, leg.knee, leg.ankle}) bent.select(2, j).copy_(torch::where(kept, R.select(2, j), bent.select(2, j)));
  }
  return bent;
}

/// The joints `bend_legs` turns (hips, knees, ankles): [6].
torch::Tensor leg_joints() { return torch::tensor({kLegs[0].hip, kLegs[1].hip, kLegs[0].knee, kLegs[1].knee, kLegs[0].ankle, kLegs[1].ankle}, torch::kLong); }

}  // namespace

void FootPlantingOptions::validate() const {
  if (!(contact_height > 0 && contact_height < 1)) throw std::invalid_argument("foot planting: contact_height must be in (0, 1) m");
  if (std::isinf(floor_y)) throw std::invalid_argument("foot planting: floor_y must be finite (or NaN for each motion's own floor)");
  for (const double seconds : {root_seconds, height_seconds, foot_seconds, follow_seconds})
    if (!(seconds >= 0 && std::isfinite(seconds)))
      throw std::invalid_argument("foot planting: root_seconds, height_seconds, foot_seconds and follow_seconds must be finite and >= 0");
  if (!(foot_release_seconds > 0 && std::isfinite(foot_release_seconds))) throw std::invalid_argument("foot planting: foot_release_seconds must be positive");
  if (!(stance_speed > 0)) throw std::invalid_argument("foot planting: stance_speed must be positive");
  if (!(free_weight > 0 && std::isfinite(free_weight))) throw std::invalid_argument("foot planting: free_weight must be positive");
}

torch::Tensor planted_translation(const torch::Tensor& feet, const torch::Tensor& gamma, const torch::Tensor& tau,
                                  const FootPlantingOptions& o) {
  o.validate();
  TORCH_CHECK(feet.dim() == 4 && feet.size(3) == 3 && gamma.dim() == 3 && gamma.size(2) == 3 && feet.size(0) == gamma.size(0) &&
                  feet.size(1) == gamma.size(1) && tau.sizes() == gamma.sizes().slice(0, 2) && feet.size(1) >= 2,
              "planted_translation: expected feet [B,N,K,3], gamma [B,N,3], tau [B,N] with N >= 2, got ", feet.sizes(), ", ", gamma.sizes(),
              ", ", tau.sizes());
  const auto feet_world = in_world(track(feet), gamma);
  return gamma + root_correction(feet_world, motion_floor(feet_world.lowest, o), tau.to(gamma.dtype()), o);
}

DecodedMotion plant_feet(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const FootPlantingOptions& o) {
  const auto &theta = m.theta, &gamma = m.gamma, &tau = m.tau;
  TORCH_CHECK(theta.dim() == 4 && theta.size(3) == 6 && theta.size(1) >= 2 && gamma.dim() == 3 && betas.dim() == 2 && betas.size(0) == theta.size(0),
              "plant_feet: expected theta [B,N,J,6] with N >= 2, gamma [B,N,3], betas [B,NB], got ", theta.sizes(), ", ", gamma.sizes(), ", ", betas.sizes());
  o.validate();
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  auto R = rotation_6d_to_matrix(theta.to(dev, torch::kFloat));                           // [B,N,J,3,3]
  auto b = betas.to(dev, torch::kFloat);
  auto t = tau.to(dev, torch::kFloat);
  // 1. The root: the decode's own feet, the contact point of each anchor held.
  const auto [left, right] = foot_tracks(body, b, R);
  auto g = gamma.to(dev, torch::kFloat);
  const auto both = in_world(lower_of(left, right), g);
  const auto floor = motion_floor(both.lowest, o);
  g = g + root_correction(both, floor, t, o);
  DecodedMotion out{theta, g.to(gamma.device(), gamma.scalar_type()), tau};
  if (!o.legs || !has_smpl_legs(body.parents())) return out;
  // 2. Each leg: its foot's residual sliding taken up by the hip, knee and ankle.
  const auto R_planted = bend_legs(body, b, R, {stance_correction(in_world(left, g), floor, t, o), stance_correction(in_world(right, g), floor, t, o)});
  out.theta = theta.clone();
  for (const auto& leg : kLegs)
    for (const int64_t j : {leg.hip, leg.knee, leg.ankle}) out.theta.select(2, j).copy_(matrix_to_rotation_6d(R_planted.select(2, j)));
  return out;
}

namespace {

/// `m` with the legs' rotations of `R` [T,J,3,3] (hips, knees, ankles) and the translation `trans` [T,3].
RawMotion with_legs(const RawMotion& m, const torch::Tensor& R, const torch::Tensor& trans) {
  RawMotion out = m;
  out.trans = trans.to(torch::kCPU, m.trans.scalar_type());
  out.poses = m.poses.clone();
  const auto legs = leg_joints();
  out.poses.index_copy_(1, legs, matrix_to_axis_angle(R.index_select(1, legs.to(R.device()))).to(torch::kCPU, m.poses.scalar_type()));
  return out;
}

}  // namespace

RawMotion plant_feet(BodyModelImpl& body, const RawMotion& m, const FootPlantingOptions& o) {
  m.validate("plant_feet");
  const auto frames = frames_as_anchors(m);
  const auto planted = plant_feet(body, {frames.theta.unsqueeze(0), frames.gamma.unsqueeze(0), frames.tau.unsqueeze(0)}, frames.betas.reshape({1, -1}), o);
  return with_legs(m, rotation_6d_to_matrix(planted.theta[0]), planted.gamma[0]);
}

namespace {

/// The corrections [1,T,3] (left, right) of `hold_stance_feet`: within the window a standing foot
/// held in place; over the rest of a stance that reaches into the window the correction kept
/// constant (its level the one the releases on either side need least), and released while the
/// foot swings.
/// @param[in] R [1,T,J,3,3] @param[in] g [1,T,3] @param[in] t [1,T] @param[in] window [T−1] bool
std::array<torch::Tensor, 2> held_corrections(BodyModelImpl& body, const torch::Tensor& betas, const torch::Tensor& R, const torch::Tensor& g,
                                              const torch::Tensor& t, const torch::Tensor& window, const FootPlantingOptions& o) {
  const int64_t T = R.size(1);
  const auto [left, right] = foot_tracks(body, betas, R);
  const auto floor = motion_floor(in_world(lower_of(left, right), g).lowest, o);
  const auto inside = window.to(R.device(), torch::kBool).view({1, T - 1, 1});
  auto correction = [&](const FootTrack& foot_rel) {
    const auto foot = in_world(foot_rel, g);
    return foot_correction(stance_steps(foot, floor, t, o), torch::where(inside, -foot.slide, torch::zeros_like(foot.slide)), t, o);
  };
  return {correction(left), correction(right)};
}

}  // namespace

RawMotion hold_stance_feet(BodyModelImpl& body, const RawMotion& m, const torch::Tensor& window, const FootPlantingOptions& o) {
  m.validate("hold_stance_feet");
  const int64_t T = m.num_frames();
  TORCH_CHECK(window.dim() == 1 && window.size(0) == T - 1, "hold_stance_feet: expected window [", T - 1, "] (one per step), got ", window.sizes());
  o.validate();
  torch::NoGradGuard no_grad;
  if (T < 2 || !has_smpl_legs(body.parents())) return m;
  const auto dev = body.device();
  const auto frames = frames_as_anchors(m);
  auto R = rotation_6d_to_matrix(frames.theta.to(dev, torch::kFloat)).unsqueeze(0);  // [1,T,J,3,3]
  auto b = frames.betas.to(dev, torch::kFloat).reshape({1, -1});
  const auto corrections = held_corrections(body, b, R, frames.gamma.to(dev, torch::kFloat).unsqueeze(0), frames.tau.to(dev, torch::kFloat).unsqueeze(0), window, o);
  // Only the frames a correction reaches are bent, in chunks (a long recording's legs need not be
  // held all at once); the others keep their poses exactly.
  const auto moved = (moves(corrections[0]) | moves(corrections[1]))[0].nonzero().squeeze(1);  // [M]
  const auto legs = leg_joints();
  RawMotion out = m;
  out.poses = m.poses.clone();
  for (int64_t from = 0; from < moved.size(0); from += kAnchorsPerChunk) {
    const auto bent_frames = moved.narrow(0, from, std::min(kAnchorsPerChunk, moved.size(0) - from));
    const auto bent = bend_legs(body, b, R.index_select(1, bent_frames), {corrections[0].index_select(1, bent_frames), corrections[1].index_select(1, bent_frames)});
    out.poses.index_put_({bent_frames.to(torch::kCPU).unsqueeze(1), legs.unsqueeze(0)},
                         matrix_to_axis_angle(bent[0].index_select(1, legs.to(dev))).to(torch::kCPU, m.poses.scalar_type()));  // [n,6,3]
  }
  return out;
}

}  // namespace motionspace
