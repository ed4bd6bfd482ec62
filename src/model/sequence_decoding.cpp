// Decoding a latent sequence into one continuous motion: each cycle played over its frames, placed,
// blended across the boundaries, and its feet planted where the blend works.
#include "motionspace/model/latent_sequence.h"

#include <algorithm>
#include <fmt/format.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/optim/adam.h>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "motionspace/body/body_model.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/foot_planting.h"

#include "sequence_parts.h"

namespace motionspace {
namespace {

using sequence_detail::root_offset;

/// Decoded times [C,E] of each cycle's frames i = −W … L_c + W (E = max L + 2W + 1; L_c = b_{c+1} − b_c):
/// a full cycle spans [0, τ_N] over i = 0 … L_c, a leading partial the last L_c/fps seconds, the
/// start of a cycle the first; beyond those, times run on (outside [0, τ_N] they are wrapped by `extend_periodically`).
torch::Tensor cycle_frame_times(const torch::Tensor& tau_end, const torch::Tensor& lengths, const torch::Tensor& kind, double fps, int64_t W) {
  const int64_t C = lengths.size(0), E = lengths.max().item<int64_t>() + 2 * W + 1;
  auto i = (torch::arange(E, torch::kDouble) - static_cast<double>(W)).unsqueeze(0).expand({C, E});
  auto L = lengths.to(torch::kDouble).unsqueeze(1), T_end = tau_end.to(torch::kDouble).unsqueeze(1);
  auto k = torch::minimum(i, L + W);
  auto full = k / L * T_end, leading = T_end - (L - k) / fps, start = k / fps;
  auto kd = kind.unsqueeze(1);
  return torch::where(kd == static_cast<int64_t>(CycleKind::kLeading), leading, torch::where(kd == static_cast<int64_t>(CycleKind::kStart), start, full));
}

/// Placement of each cycle of a chained sequence: heading ψ [C] and pelvis (x, z) [C,2] of its first
/// frame; cycle c + 1 starts at the heading and pelvis that cycle c ends with.
/// @param[in] R_root [C,E,3,3] decoded root rotations @param[in] pelvis [C,E,3] decoded pelvis positions
/// @param[in] first [C] index of each cycle's first frame in E, @param[in] last [C] of its last
std::pair<torch::Tensor, torch::Tensor> placements(const LatentSequence& s, const torch::Tensor& R_root, const torch::Tensor& pelvis,
                                                   const torch::Tensor& first, const torch::Tensor& last) {
  auto psi = s.offsets.select(1, 0).to(torch::kDouble).clone();
  auto origin = s.offsets.narrow(1, 1, 2).to(torch::kDouble).clone();
  const int64_t C = s.num_cycles();
  auto at = [&](const torch::Tensor& x, const torch::Tensor& index) {
    std::vector<int64_t> shape = {C, 1};
    for (int64_t d = 2; d < x.dim(); ++d) shape.push_back(1);
    std::vector<int64_t> expanded = {C, 1};
    for (int64_t d = 2; d < x.dim(); ++d) expanded.push_back(x.size(d));
    return x.gather(1, index.view(shape).expand(expanded)).squeeze(1).to(torch::kDouble);
  };
  auto h0 = heading_angle(at(R_root, first)), h1 = heading_angle(at(R_root, last));
  auto p0 = at(pelvis, first), p1 = at(pelvis, last);
  auto h0a = h0.accessor<double, 1>(), h1a = h1.accessor<double, 1>();
  auto p0a = p0.accessor<double, 2>(), p1a = p1.accessor<double, 2>();
  auto psia = psi.accessor<double, 1>();
  auto oa = origin.accessor<double, 2>();
  for (int64_t c = 0; c + 1 < C; ++c) {
    const double a = psia[c] - h0a[c], ca = std::cos(a), sa = std::sin(a);  // world = Ry(a)·(p − p0) + o
    const double dx = p1a[c][0] - p0a[c][0], dz = p1a[c][2] - p0a[c][2];
    psia[c + 1] = a + h1a[c];
    oa[c + 1][0] = oa[c][0] + ca * dx + sa * dz;
    oa[c + 1][1] = oa[c][1] - sa * dx + ca * dz;
  }
  return {psi, origin};
}

/// R [C,E,J,3,3] with its root rotations (joint 0) replaced by `root` [C,E,3,3], out of place so
/// that autograd keeps the values it saved (`sequence_frames` is differentiable).
torch::Tensor with_root(const torch::Tensor& R, const torch::Tensor& root) {
  return torch::cat({root.unsqueeze(2), R.narrow(2, 1, R.size(2) - 1)}, 2);
}

/// Brings decoded cycles into the world: root rotation Ry(ψ − h₀)·R, pelvis Ry(ψ − h₀)·(p − p₀ₕ) + o,
/// with h₀, p₀ those of frame `first` of each cycle.
/// @param[in,out] R [C,E,J,3,3] @param[in,out] trans [C,E,3] @param[in] J0 [3]
void place_cycles(torch::Tensor& R, torch::Tensor& trans, const torch::Tensor& psi, const torch::Tensor& origin, const torch::Tensor& J0, int64_t first) {
  const int64_t C = R.size(0);
  auto pelvis = trans + J0.view({1, 1, 3});
  auto h0 = heading_angle(R.select(2, 0).select(1, first));                             // [C]
  auto Ry = rotation_about_y(psi.to(R.options().dtype()) - h0);                         // [C,3,3]
  R = with_root(R, torch::matmul(Ry.unsqueeze(1), R.select(2, 0)));
  auto p0 = pelvis.select(1, first).clone();
  p0.select(1, 1).zero_();
  auto o = torch::zeros({C, 3}, trans.options());
  o.select(1, 0).copy_(origin.select(1, 0));
  o.select(1, 2).copy_(origin.select(1, 1));
  auto world = torch::matmul(pelvis - p0.unsqueeze(1), Ry.transpose(1, 2)) + o.unsqueeze(1);
  trans = world - J0.view({1, 1, 3});
}

/// Pins each cycle's end to the next cycle's start (recorded placement): the pelvis offset and the
/// heading difference between the start of cycle c + 1 and the end of cycle c are added to cycle c
/// progressively, i/L_c of them at its frame i, so the drift a decoded root path gathers over a cycle
/// goes into a constant small velocity rather than a step at the boundary.
/// @param[in,out] R [C,E,J,3,3] world-placed @param[in,out] trans [C,E,3] @param[in] lengths [C] L_c ≥ 1
void remove_drift(torch::Tensor& R, torch::Tensor& trans, const torch::Tensor& lengths) {
  const int64_t C = R.size(0), E = R.size(1);
  if (C < 2) return;
  const auto dtype = R.options().dtype();
  auto end_trans = trans.gather(1, lengths.view({C, 1, 1}).expand({C, 1, 3})).squeeze(1);                 // [C,3]
  auto end_root = R.select(2, 0).gather(1, lengths.view({C, 1, 1, 1}).expand({C, 1, 3, 3})).squeeze(1);   // [C,3,3]
  auto zero = torch::zeros({1}, R.options());
  auto offset = torch::cat({trans.select(1, 0).narrow(0, 1, C - 1) - end_trans.narrow(0, 0, C - 1), torch::zeros({1, 3}, trans.options())});  // [C,3]
  auto turn = heading_angle(R.select(2, 0).select(1, 0).narrow(0, 1, C - 1)) - heading_angle(end_root.narrow(0, 0, C - 1));
  turn = torch::cat({torch::remainder(turn + M_PI, 2 * M_PI) - M_PI, zero});                                 // [C]
  auto ramp = (torch::arange(E, R.options()).unsqueeze(0) / lengths.to(dtype).unsqueeze(1)).clamp_max(1.0);  // [C,E]
  trans = trans + ramp.unsqueeze(-1) * offset.unsqueeze(1);
  R = with_root(R, torch::matmul(rotation_about_y(ramp * turn.unsqueeze(1)), R.select(2, 0)));
}

/// Quintic Hermite weights of the boundary correction on one side of a boundary, u ∈ [0, 1] from
/// the far end of the window (0, where all vanish to second order) to the boundary (1): the offset
/// h (h = 1, h' = h'' = 0 at 1), the velocity g (g' = 1, g = g'' = 0 at 1) and the acceleration
/// k (k'' = 1, k = k' = 0 at 1). @return {h, g, k}
std::tuple<torch::Tensor, torch::Tensor, torch::Tensor> hermite_weights(const torch::Tensor& u) {
  auto x = u.clamp(0.0, 1.0);
  auto x3 = x * x * x;
  return {x3 * (10.0 - 15.0 * x + 6.0 * x * x), x3 * (-4.0 + 7.0 * x - 3.0 * x * x), 0.5 * x3 * (1.0 - x) * (1.0 - x)};
}

/// One-sided rates at both ends of every cycle (`SequenceFrames` layout, frames 0 … L_c): at the
/// start forwards, at the end backwards (so the end's first-order rates are negated), of second
/// order at the end frame itself: first differences would be rates half a frame inside, and
/// matching those forces the acceleration at the boundary to zero. (A least-squares quadratic over
/// four frames on each side instead made the jumps larger, on the Bandai and the demo runs alike;
/// docs/long-motions.md.)
struct CycleEndRates {
  torch::Tensor R_start, R_end, t_start, t_end;    ///< [C,J,3,3], [C,3] the end frames themselves
  torch::Tensor w_start, w_end, dw_start, dw_end;  ///< [C,J,3] rotation rates (rad/s) and second differences (rad/s²)
  torch::Tensor v_start, v_end, a_start, a_end;    ///< [C,3] translation rates (m/s) and second differences (m/s²)
};

/// The rotation vector of `to`·`from`ᵀ (pre-multiplied: to = exp(ω)·from). @param[in] to, from [...,3,3] @return [...,3]
torch::Tensor log_between(const torch::Tensor& to, const torch::Tensor& from) { return matrix_to_axis_angle(torch::matmul(to, from.transpose(-1, -2))); }

/// @param[in] R [C,E,J,3,3] world-placed @param[in] trans [C,E,3] @param[in] lengths [C] L_c ≥ 1
CycleEndRates cycle_end_rates(const torch::Tensor& R, const torch::Tensor& trans, const torch::Tensor& lengths, double fps) {
  const int64_t C = R.size(0);
  auto at = [&](const torch::Tensor& x, const torch::Tensor& index) {  // x [C,E,…] at one frame per cycle
    std::vector<int64_t> shape(static_cast<size_t>(x.dim()), 1), expanded = x.sizes().vec();
    shape[0] = C;
    expanded[1] = 1;
    return x.gather(1, index.view(shape).expand(expanded)).squeeze(1);
  };
  auto end_frame = [&](int64_t k) { return (lengths - k).clamp_min(0); };  // k frames before a cycle's end
  auto start_frame = [&](int64_t k) { return torch::full_like(lengths, k).clamp_max(lengths); };
  // d1 the step from the end frame to the next one inwards, d2 from that to the one after:
  // rate (away from the end) = (3·d1 − d2)/2 · fps, second difference = (d2 − d1) · fps².
  auto rate = [&](const torch::Tensor& d1, const torch::Tensor& d2) { return 0.5 * (3.0 * d1 - d2) * fps; };
  auto second = [&](const torch::Tensor& d1, const torch::Tensor& d2) { return (d2 - d1) * fps * fps; };
  CycleEndRates e;
  e.R_end = at(R, end_frame(0));
  e.R_start = R.select(1, 0);
  auto R_A1 = at(R, end_frame(1)), R_A2 = at(R, end_frame(2)), R_B1 = at(R, start_frame(1)), R_B2 = at(R, start_frame(2));
  e.t_end = at(trans, end_frame(0));
  e.t_start = trans.select(1, 0);
  auto t_A1 = at(trans, end_frame(1)), t_A2 = at(trans, end_frame(2)), t_B1 = at(trans, start_frame(1)), t_B2 = at(trans, start_frame(2));
  auto rA1 = log_between(R_A1, e.R_end), rA2 = log_between(R_A2, R_A1), rB1 = log_between(R_B1, e.R_start), rB2 = log_between(R_B2, R_B1);
  auto tA1 = t_A1 - e.t_end, tA2 = t_A2 - t_A1, tB1 = t_B1 - e.t_start, tB2 = t_B2 - t_B1;
  e.w_start = rate(rB1, rB2);
  e.w_end = -rate(rA1, rA2);
  e.dw_start = second(rB1, rB2);
  e.dw_end = second(rA1, rA2);
  e.v_start = rate(tB1, tB2);
  e.v_end = -rate(tA1, tA2);
  e.a_start = second(tB1, tB2);
  e.a_end = second(tA1, tA2);
  return e;
}

/// Changes of the rates from a cycle's end to its start (`own_changes`), named as in BoundaryJumps.
struct RateChanges {
  torch::Tensor angular_velocity, angular_acceleration;  ///< [C,J,3]
  torch::Tensor velocity, acceleration;                  ///< [C,3]
};

/// What a full cycle's rates change by from its end to its start: the change a motion has at that
/// phase itself (a pelvis that falls before heel strike rises after it), seen at the cycle's end
/// (`at_end`: its start's vectors turned by its heading change about the vertical; for the
/// boundary after it) or at its start (its end's turned back; for the boundary before it). The
/// root joint's rates (joint 0, in the world) turn likewise; the others are local to their parents.
/// @return per cycle, zero for partial pieces
RateChanges own_changes(const CycleEndRates& e, const torch::Tensor& kind, bool at_end) {
  auto turn = heading_angle(e.R_end.select(1, 0)) - heading_angle(e.R_start.select(1, 0));
  auto Ry = rotation_about_y(at_end ? turn : -turn);                                          // [C,3,3]
  auto turned = [&](const torch::Tensor& x) { return torch::matmul(Ry, x.unsqueeze(-1)).squeeze(-1); };
  auto turned_root = [&](const torch::Tensor& x) { return torch::cat({turned(x.select(1, 0)).unsqueeze(1), x.narrow(1, 1, x.size(1) - 1)}, 1); };
  auto full = (kind.to(e.v_start.device()) == static_cast<int64_t>(CycleKind::kFull)).to(e.v_start.dtype());
  auto only_full = [&](const torch::Tensor& x) { return x * (x.dim() == 3 ? full.view({-1, 1, 1}) : full.view({-1, 1})); };
  auto change = [&](const torch::Tensor& start, const torch::Tensor& end, bool per_joint) {
    auto turn_one = [&](const torch::Tensor& x) { return per_joint ? turned_root(x) : turned(x); };
    return only_full(at_end ? turn_one(start) - end : start - turn_one(end));
  };
  RateChanges own;
  own.angular_velocity = change(e.w_start, e.w_end, true);
  own.angular_acceleration = change(e.dw_start, e.dw_end, true);
  own.velocity = change(e.v_start, e.v_end, false);
  own.acceleration = change(e.a_start, e.a_end, false);
  return own;
}

/// The differences at each interior boundary c | c + 1 between the later cycle's first frames and
/// the earlier one's last (`SequenceFrames`), from played cycles before the blend. The jumps of
/// rate and second difference leave out the change the cycles themselves have at that phase
/// (`own_changes`, as far as both neighbours agree on it): with cycles cut at heel strikes, the
/// blend would otherwise smooth away the landing itself and move the pelvis by centimetres over
/// its window (docs/long-motions.md). One cycle's own change alone is too noisy to trust.
/// @param[in] R [C,E,J,3,3] world-placed @param[in] trans [C,E,3] @param[in] lengths [C] L_c ≥ 1 @param[in] kind [C] CycleKind
BoundaryJumps boundary_jumps(const torch::Tensor& R, const torch::Tensor& trans, const torch::Tensor& lengths, const torch::Tensor& kind, double fps) {
  const int64_t C = R.size(0);
  auto early = [&](const torch::Tensor& x) { return x.narrow(0, 0, C - 1); };
  auto late = [&](const torch::Tensor& x) { return x.narrow(0, 1, C - 1); };
  const auto e = cycle_end_rates(R, trans, lengths, fps);
  // Each neighbour's own change at the boundary's heading (the earlier cycle's seen at its end, the
  // later one's at its start), and what both agree on per component (minmod: the smaller of the
  // two where they have the same sign, else zero; zero next to a partial piece, whose own is zero).
  const auto own_before = own_changes(e, kind, true), own_after = own_changes(e, kind, false);
  auto minmod = [](const torch::Tensor& a, const torch::Tensor& b) {
    return torch::where(a * b > 0, torch::sign(a) * torch::minimum(a.abs(), b.abs()), torch::zeros_like(a));
  };
  auto agreed = [&](torch::Tensor RateChanges::*field) { return minmod(early(own_before.*field), late(own_after.*field)); };
  BoundaryJumps j;
  j.pose = log_between(late(e.R_start), early(e.R_end));                                             // [C−1,J,3]
  j.angular_velocity = late(e.w_start) - early(e.w_end) - agreed(&RateChanges::angular_velocity);              // rad/s
  j.angular_acceleration = late(e.dw_start) - early(e.dw_end) - agreed(&RateChanges::angular_acceleration);    // rad/s²
  j.trans = late(e.t_start) - early(e.t_end);                                                        // [C−1,3]
  j.velocity = late(e.v_start) - early(e.v_end) - agreed(&RateChanges::velocity);                              // m/s
  j.acceleration = late(e.a_start) - early(e.a_end) - agreed(&RateChanges::acceleration);                      // m/s²
  return j;
}

/// Blends across the interior boundaries (`latent_sequence.h`): the differences of pose Δ,
/// velocity Δv and acceleration Δa (`boundary_jumps`) are shared, half each, over the w frames on
/// either side by `hermite_weights`: the earlier side moves by +½(Δ·h + Δv·w·g + Δa·w²·k)(u), the
/// later by −½Δ·h(u') + ½Δv·w·g(u') − ½Δa·w²·k(u'), so both meet at the boundary with the same
/// pose, and with rates that differ by what the cycles change themselves there (`boundary_jumps`
/// leaves it out of Δv and Δa). Rotations take the same combination of rotation vectors
/// (relative rotations between frames), pre-multiplied.
/// @param[in,out] R [C,E,J,3,3] world-placed @param[in,out] trans [C,E,3] @param[in] lengths [C] L_c ≥ 1
void blend_boundaries(torch::Tensor& R, torch::Tensor& trans, const BoundaryJumps& jumps, const torch::Tensor& lengths, int64_t blend_frames,
                      double fps) {
  const int64_t C = R.size(0), E = R.size(1);
  if (C < 2 || blend_frames <= 0) return;
  // Window per cycle side: blend_frames, at most half the cycle.
  const auto dtype = R.options().dtype();
  auto w = torch::clamp_max(torch::div(lengths, 2, "floor"), blend_frames).clamp_min(1).to(dtype).unsqueeze(1);  // [C,1] frames
  auto i = torch::arange(E, R.options().dtype()).unsqueeze(0);
  auto L = lengths.to(dtype).unsqueeze(1);
  auto inside = (i <= L).to(dtype);
  auto [h_end, g_end, k_end] = hermite_weights((i - (L - w)) / w);   // towards the end of cycle c (u = 1 at i = L)
  auto [h_start, g_start, k_start] = hermite_weights((w - i) / w);   // towards its start (u = 1 at i = 0)
  auto ws = w / fps;                                                  // [C,1] seconds
  auto to_next = [&](const torch::Tensor& x) { return torch::cat({x, torch::zeros_like(x.narrow(0, 0, 1))}); };  // boundary after cycle c
  auto from_prev = [&](const torch::Tensor& x) { return torch::cat({torch::zeros_like(x.narrow(0, 0, 1)), x}); };
  // correction(weights [C,E], differences [C−1,…]) → [C,E,…]
  auto spread = [&](const torch::Tensor& weight, const torch::Tensor& diff, bool next) {
    auto d = (next ? to_next(diff) : from_prev(diff)).unsqueeze(1);
    auto wgt = weight;
    for (int64_t k = 2; k < d.dim(); ++k) wgt = wgt.unsqueeze(-1);
    return wgt * d;
  };
  auto correction = [&](const torch::Tensor& offset, const torch::Tensor& velocity, const torch::Tensor& acceleration) {
    auto earlier = spread(h_end * inside, offset, true) + spread(g_end * inside * ws, velocity, true) + spread(k_end * inside * ws * ws, acceleration, true);
    auto later = -spread(h_start, offset, false) + spread(g_start * ws, velocity, false) - spread(k_start * ws * ws, acceleration, false);
    return 0.5 * (earlier + later);
  };
  R = torch::matmul(axis_angle_to_matrix(correction(jumps.pose, jumps.angular_velocity, jumps.angular_acceleration)), R);
  trans = trans + correction(jumps.trans, jumps.velocity, jumps.acceleration);
}

}  // namespace

const OptionTable<SequenceDecodingOptions>& SequenceDecodingOptions::table() {
  static const OptionTable<SequenceDecodingOptions> t = [] {
    OptionTable<SequenceDecodingOptions> t;
    using O = SequenceDecodingOptions;
    t.add("blend_seconds", &O::blend_seconds, "seconds either side of a boundary over which the poses are blended").at_least(0).cli("blend").python("blend");
    t.add("plant_feet", &O::plant_feet, "plant the feet of the whole motion: root and legs re-fitted so stance feet do not slide (docs/plausibility.md)");
    t.add("plant_boundaries", &O::plant_boundaries,
          "plant the feet where the cycles are blended (a plan's within each blend window, faded out beyond; a recording's stance feet held there by its legs)")
        .cli("no-plant-boundaries");
    t.add("plant_recordings", &O::plant_recordings,
          "plant a recording's sequence where it blends as a plan's is, its path kept (instead of holding its stance feet by the legs; docs/long-motions.md)");
    t.add("hold_seconds", &O::hold_seconds, "seconds over which a recording's held feet may change their correction's rate").at_least(0);
    t.add("plant_fade_seconds", &O::plant_fade_seconds, "seconds over which the boundaries' planting fades out").at_least(0);
    t.add("follow_seconds", &O::follow_seconds, "planted, a recording's sequence keeps its path beyond this time scale").at_least(0);
    t.add("batch", &O::batch, "cycles decoded at once").at_least(1);
    return t;
  }();
  return t;
}

void SequenceDecodingOptions::validate() const { table().check_all(*this, "decode-sequence"); }

namespace {

/// The cycles of a sequence decoded, played over their frames and placed in the world, before the
/// blend (steps 1–3 of `decode_sequence`).
struct PlacedCycles {
  torch::Tensor R;        ///< [C,E,J,3,3] local rotations, the root's in the world
  torch::Tensor trans;    ///< [C,E,3]
  torch::Tensor lengths;  ///< [C] L_c on the body's device

  /// Frames b_c … b_{c+1} − 1 of each cycle, and the last one: {[T,J,3,3], [T,3]}.
  std::pair<torch::Tensor, torch::Tensor> frames() const {
    const int64_t C = R.size(0);
    auto i = torch::arange(R.size(1), lengths.options()).unsqueeze(0);
    auto keep = (i < lengths.unsqueeze(1)) | ((i == lengths.unsqueeze(1)) & (torch::arange(C, lengths.options()) == C - 1).unsqueeze(1));
    return {R.index({keep}), trans.index({keep})};
  }
};

PlacedCycles placed_cycles(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& s, const SequenceDecodingOptions& options) {
  const auto device = body.device();
  const int64_t C = s.num_cycles();
  // 1. Every cycle decoded, then played over its frames.
  std::vector<DecodedMotion> parts;
  for (int64_t c0 = 0; c0 < C; c0 += options.batch) {
    const int64_t n = std::min(options.batch, C - c0);
    parts.push_back(model.decode(s.z.narrow(0, c0, n).to(device), s.betas.to(device).unsqueeze(0).expand({n, -1})));
  }
  auto cat = [&](torch::Tensor DecodedMotion::*field) {
    std::vector<torch::Tensor> v;
    for (const auto& p : parts) v.push_back(p.*field);
    return torch::cat(v);
  };
  auto theta = cat(&DecodedMotion::theta), gamma = cat(&DecodedMotion::gamma), tau = cat(&DecodedMotion::tau);
  auto lengths = s.boundaries.diff();                                                               // [C] L_c
  const auto J0 = root_offset(body, s.betas).to(device);
  auto times = cycle_frame_times(tau.select(1, -1).to(torch::kCPU), lengths, s.kind, s.fps, 0).clamp_min(0.0).to(device, torch::kFloat);
  auto [R, trans] = interpolate_anchor_batch(rotation_6d_to_matrix(theta), gamma, tau, times);     // [C,E,J,3,3], [C,E,3]
  // 2. Placed in the world, 3. a recording's drift pinned.
  torch::Tensor psi = s.offsets.select(1, 0), origin = s.offsets.narrow(1, 1, 2);  // recorded: differentiable in the offsets
  if (s.chained) {
    torch::NoGradGuard from_decoded_ends;
    auto first = torch::zeros({C}, torch::kLong);
    std::tie(psi, origin) = placements(s, R.select(2, 0).to(torch::kCPU), (trans + J0.view({1, 1, 3})).to(torch::kCPU), first, lengths);
  }
  place_cycles(R, trans, psi.to(device, torch::kFloat), origin.to(device, torch::kFloat), J0, 0);
  auto lengths_d = lengths.to(device);
  if (!s.chained) remove_drift(R, trans, lengths_d);
  return {R, trans, lengths_d};
}

}  // namespace

SequenceFrames sequence_frames(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& s, const SequenceDecodingOptions& options) {
  auto cycles = placed_cycles(model, body, s, options);
  SequenceFrames f;
  if (s.num_cycles() > 1) {
    f.jumps = boundary_jumps(cycles.R, cycles.trans, cycles.lengths, s.kind, s.fps);
    blend_boundaries(cycles.R, cycles.trans, f.jumps, cycles.lengths, std::llround(options.blend_seconds * s.fps), s.fps);
  }
  // 4. Frames b_c … b_{c+1} − 1 of each cycle, and the last frame.
  std::tie(f.rotations, f.trans) = cycles.frames();
  return f;
}

namespace {

/// Per frame, how much of the planted motion the boundaries take: 1 within `reach` frames of an
/// interior boundary, falling to 0 over the next `fade` frames, 0 elsewhere. The fall is quintic
/// (6x⁵ − 15x⁴ + 10x³: no jump in the second derivative at its ends, which a smoothstep would
/// put into every joint's acceleration where planted and decoded feet differ). @return [T]
torch::Tensor boundary_weights(const torch::Tensor& boundaries, int64_t T, int64_t reach, int64_t fade) {
  auto t = torch::arange(T, torch::kDouble);
  auto w = torch::zeros({T}, torch::kDouble);
  for (int64_t c = 1; c + 1 < boundaries.size(0); ++c) {
    auto beyond = ((t - boundaries[c].item<double>()).abs() - static_cast<double>(reach)) / static_cast<double>(std::max<int64_t>(fade, 1));
    auto x = (1.0 - beyond).clamp(0.0, 1.0);
    w = torch::maximum(w, x * x * x * (10.0 - 15.0 * x + 6.0 * x * x));
  }
  return w;
}

/// The root path of `motion` taken towards `planted`'s by w [T]. A generated sequence (`chained`)
/// is moved by the planted *steps* (the decoded ones where w = 0): crossfading positions would
/// slide the feet wherever the two paths have drifted apart. A recording's path is pinned: its
/// planted path follows the decoded one (`follow_seconds`), so the positions are crossfaded and
/// every frame away from the boundaries keeps the position it is decoded at (the recording's
/// placement).
torch::Tensor planted_path(const RawMotion& motion, const RawMotion& planted, const torch::Tensor& w, bool chained) {
  const int64_t T = motion.num_frames();
  // Summed in double: a float sum over minutes of frames would drift by more than a step's rounding.
  auto trans = motion.trans.to(torch::kDouble), planted_trans = planted.trans.to(torch::kDouble);
  if (!chained) return (trans + w.to(torch::kDouble).view({T, 1}) * (planted_trans - trans)).to(motion.trans.scalar_type()).contiguous();
  auto step = trans.narrow(0, 1, T - 1) - trans.narrow(0, 0, T - 1), planted_step = planted_trans.narrow(0, 1, T - 1) - planted_trans.narrow(0, 0, T - 1);
  auto w_step = (0.5 * (w.narrow(0, 1, T - 1) + w.narrow(0, 0, T - 1))).to(torch::kDouble).view({T - 1, 1});
  auto path = torch::cat({trans.narrow(0, 0, 1), trans.narrow(0, 0, 1) + torch::cumsum(step + w_step * (planted_step - step), 0)});
  return path.to(motion.trans.scalar_type()).contiguous();
}

/// `motion` with its feet planted where the blend works (SequenceDecodingOptions::plant_boundaries):
/// the whole motion planted (a generated sequence's feet leading its path, a recording's path kept
/// beyond `follow_seconds`), taken in near the boundaries only by the weight w of
/// `boundary_weights`: each joint rotated towards the planted one, the root by `planted_path`.
RawMotion plant_boundaries(BodyModelImpl& body, const RawMotion& motion, const torch::Tensor& boundaries, bool chained,
                           const SequenceDecodingOptions& options) {
  FootPlantingOptions planting;
  planting.follow_seconds = chained ? 0.0 : options.follow_seconds;
  const RawMotion planted = plant_feet(body, motion, planting);
  const int64_t T = motion.num_frames();
  const auto w = boundary_weights(boundaries.to(torch::kCPU), T, std::llround(options.blend_seconds * motion.fps),
                                  std::llround(options.plant_fade_seconds * motion.fps)).to(torch::kFloat);
  RawMotion out = motion;
  auto R = axis_angle_to_matrix(motion.poses.reshape({T, -1, 3}).to(torch::kFloat));
  auto P = axis_angle_to_matrix(planted.poses.reshape({T, -1, 3}).to(torch::kFloat));
  auto blended = matrix_to_axis_angle(matrix_slerp(R, P, w.view({T, 1})));                                            // [T,J,3]
  auto poses = torch::where((w > 0).view({T, 1, 1}), blended, motion.poses.reshape({T, -1, 3}).to(torch::kFloat));  // away from every boundary as they were
  out.poses = poses.reshape(motion.poses.sizes()).contiguous();
  out.trans = planted_path(motion, planted, w, chained);
  return out;
}

/// A sequence's frames [T,J,3,3], [T,3] as a motion on the CPU.
RawMotion as_motion(const LatentSequence& s, const torch::Tensor& rotations, const torch::Tensor& trans) {
  RawMotion m;
  m.fps = s.fps;
  m.poses = matrix_to_axis_angle(rotations).to(torch::kCPU).contiguous();  // [T,J,3]
  m.trans = trans.to(torch::kCPU).contiguous();
  m.betas = s.betas.to(torch::kCPU);
  m.source = s.source;
  m.label = "sequence";
  return m;
}

/// The steps of a motion of T frames whose two frames both lie within `reach` frames of an interior
/// boundary (the blend's window): [T−1] bool.
torch::Tensor blend_window_steps(const torch::Tensor& boundaries, int64_t T, int64_t reach) {
  const auto near = boundary_weights(boundaries.to(torch::kCPU), T, reach, 0) > 0;  // [T]
  return near.narrow(0, 1, T - 1) & near.narrow(0, 0, T - 1);
}

}  // namespace

RawMotion decode_sequence(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& s, const SequenceDecodingOptions& options) {
  options.validate();
  s.validate(s.source);
  torch::NoGradGuard no_grad;
  model.eval();
  const auto f = sequence_frames(model, body, s, options);
  const RawMotion out = as_motion(s, f.rotations, f.trans);
  if (options.plant_feet) {
    FootPlantingOptions planting;
    planting.follow_seconds = s.chained ? 0.0 : options.follow_seconds;
    return plant_feet(body, out, planting);
  }
  const int64_t blend_frames = std::llround(options.blend_seconds * s.fps);
  if (s.num_cycles() < 2 || blend_frames <= 0 || !options.plant_boundaries) return out;
  if (s.chained || options.plant_recordings) return plant_boundaries(body, out, s.boundaries, s.chained, options);
  FootPlantingOptions holding;
  holding.foot_seconds = options.hold_seconds;
  return hold_stance_feet(body, out, blend_window_steps(s.boundaries, out.num_frames(), blend_frames), holding);
}

}  // namespace motionspace
