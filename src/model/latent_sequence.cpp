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

namespace motionspace {
namespace {

constexpr const char* kFormat = "motionspace.sequence.v1";

/// J₀(β): the rest location of the pelvis [3] (float, CPU).
torch::Tensor root_offset(BodyModelImpl& body, const torch::Tensor& betas) {
  auto b = betas.to(body.device(), torch::kFloat).reshape({1, -1});
  b = b.narrow(1, 0, std::min<int64_t>(b.size(1), body.num_betas()));
  return body.rest_joints(b)[0][0].to(torch::kCPU);
}

/// β of width `nb`: the first nb values, zero-padded. @param[in] betas [k] @return [nb]
torch::Tensor fit_betas(const torch::Tensor& betas, int64_t nb) {
  auto b = betas.to(torch::kCPU, torch::kFloat).reshape({-1});
  if (b.size(0) >= nb) return b.narrow(0, 0, nb).contiguous();
  return torch::cat({b, torch::zeros({nb - b.size(0)})});
}

/// Pieces covering frames [from, to] that lie before (`leading`) or after a cycle of `cycle_frames`
/// frames: whole cycle lengths next to the cycle, the rest a partial cycle at the recording's end
/// (or added to the last whole piece when at most `tolerance` frames).
std::vector<SequencePiece> cover_end(int64_t from, int64_t to, int64_t cycle_frames, int64_t tolerance, bool leading) {
  std::vector<SequencePiece> pieces;
  int64_t left = to - from;
  int64_t cursor = leading ? to : from;
  while (left >= cycle_frames) {
    pieces.push_back(leading ? SequencePiece{cursor - cycle_frames, cursor, CycleKind::kFull} : SequencePiece{cursor, cursor + cycle_frames, CycleKind::kFull});
    cursor += leading ? -cycle_frames : cycle_frames;
    left -= cycle_frames;
  }
  if (left > tolerance) {
    pieces.push_back(leading ? SequencePiece{from, cursor, CycleKind::kLeading} : SequencePiece{cursor, to, CycleKind::kStart});
  } else if (left > 0 && !pieces.empty()) {
    (leading ? pieces.back().start : pieces.back().end) = leading ? from : to;
  }
  if (leading) std::reverse(pieces.begin(), pieces.end());
  return pieces;
}

/// The pieces of a gap of `gap` frames after frame `from`, behind a cycle of `cycle_frames` (`cover_recording`).
std::vector<SequencePiece> cover_gap(int64_t from, int64_t gap, int64_t cycle_frames) {
  const double ratio = static_cast<double>(gap) / static_cast<double>(std::max<int64_t>(1, cycle_frames));
  const auto whole = static_cast<int64_t>(std::floor(ratio + 0.2));
  const int64_t rest = gap - whole * cycle_frames;
  const bool rest_is_start = rest > cycle_frames / 5;
  const int64_t spanned = rest_is_start ? whole * cycle_frames : gap;
  std::vector<SequencePiece> pieces;
  for (int64_t k = 0; k < whole; ++k) pieces.push_back({from + spanned * k / whole, from + spanned * (k + 1) / whole, CycleKind::kFull});
  if (rest_is_start || whole == 0) pieces.push_back({from + whole * cycle_frames, from + gap, CycleKind::kStart});
  return pieces;
}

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

/// Fits the z of a partial cycle to its frames: the decoded window, canonicalised at its first
/// frame as the recorded frames are, against them (rotations chordal², pelvis path m²).
/// @param[in] z0 [Z] start @return [Z]
torch::Tensor fit_partial(CvaeImpl& model, const RawMotion& recording, const SequencePiece& piece, const torch::Tensor& z0, const torch::Tensor& betas,
                          const torch::Tensor& J0, const SequenceEncodingOptions& options, torch::Device device) {
  const int64_t F = piece.end - piece.start + 1;
  auto R_rec = axis_angle_to_matrix(recording.poses.narrow(0, piece.start, F).reshape({F, -1, 3}).to(torch::kFloat));
  auto [R_target, t_target] = canonicalise(R_rec, recording.trans.narrow(0, piece.start, F).to(torch::kFloat), J0);
  R_target = R_target.to(device);
  t_target = t_target.to(device);
  auto J0d = J0.to(device);
  auto z = z0.to(device).reshape({1, -1}).clone().set_requires_grad(true);
  auto b = betas.to(device).reshape({1, -1});
  torch::optim::Adam adam({z}, torch::optim::AdamOptions(options.partial_lr));
  auto k = torch::arange(F, torch::TensorOptions().dtype(torch::kFloat).device(device)) / static_cast<float>(recording.fps);
  for (int it = 0; it < options.partial_iterations; ++it) {
    auto m = model.decode(z, b);
    auto tau_end = m.tau.select(1, -1);
    auto times = piece.kind == CycleKind::kLeading ? tau_end - (k.select(0, F - 1) - k) : k;
    auto [R, t] = interpolate_anchor_batch(rotation_6d_to_matrix(m.theta), m.gamma, m.tau, times.unsqueeze(0).clamp_min(0.0));
    auto [R_c, t_c] = canonicalise(R[0], t[0], J0d);
    auto loss = (R_c - R_target).pow(2).sum({-1, -2}).mean() + options.path_weight * (t_c - t_target).pow(2).sum(-1).mean();
    adam.zero_grad();
    z.mutable_grad() = torch::autograd::grad({loss}, {z})[0];
    adam.step();
  }
  return z.detach().reshape({-1}).to(torch::kCPU);
}

}  // namespace

std::vector<SequencePiece> cover_recording(std::vector<Cycle> cycles, int64_t T, int64_t min_frames, int64_t tolerance) {
  std::vector<SequencePiece> middle;
  for (size_t i = 0; i < cycles.size(); ++i) {
    if (i + 1 < cycles.size()) {
      auto& next = cycles[i + 1];
      const int64_t gap = next.start - cycles[i].end;
      if (gap > 0 && gap < min_frames) {
        const int64_t mid = cycles[i].end + gap / 2;
        cycles[i].end = mid;
        next.start = mid;
      }
    }
    middle.push_back({cycles[i].start, cycles[i].end, CycleKind::kFull});
    if (i + 1 < cycles.size() && cycles[i + 1].start > cycles[i].end) {
      const auto gap_pieces = cover_gap(cycles[i].end, cycles[i + 1].start - cycles[i].end, cycles[i].end - cycles[i].start);
      middle.insert(middle.end(), gap_pieces.begin(), gap_pieces.end());
    }
  }
  auto head = cover_end(0, middle.front().start, middle.front().end - middle.front().start, tolerance, true);
  auto tail = cover_end(middle.back().end, T - 1, middle.back().end - middle.back().start, tolerance, false);
  if (head.empty()) middle.front().start = 0;
  if (tail.empty()) middle.back().end = T - 1;
  std::vector<SequencePiece> all = head;
  all.insert(all.end(), middle.begin(), middle.end());
  all.insert(all.end(), tail.begin(), tail.end());
  return all;
}

int64_t LatentSequence::num_frames() const { return boundaries.defined() && boundaries.numel() > 0 ? boundaries[-1].item<int64_t>() + 1 : 0; }

void LatentSequence::validate(const std::string& where) const {
  auto fail = [&](const std::string& field, const std::string& message) { throw ParseError(where, field, message); };
  if (!z.defined() || z.dim() != 2 || z.size(0) < 1) fail("z", "expected [C,Z] with C >= 1");
  const int64_t C = z.size(0);
  if (!torch::isfinite(z).all().item<bool>()) fail("z", "expected finite values, got NaN or Inf");
  if (!betas.defined() || betas.dim() != 1 || !torch::isfinite(betas).all().item<bool>()) fail("betas", "expected finite [NB]");
  if (!boundaries.defined() || boundaries.dim() != 1 || boundaries.size(0) != C + 1)
    fail("boundaries", "expected [C+1] = [" + std::to_string(C + 1) + "] frames, got " + (boundaries.defined() ? std::to_string(boundaries.numel()) : "none"));
  if (boundaries[0].item<int64_t>() != 0 || !(boundaries.diff() > 0).all().item<bool>()) fail("boundaries", "expected increasing frames from 0");
  if (!offsets.defined() || offsets.sizes() != torch::IntArrayRef({C, 3}) || !torch::isfinite(offsets).all().item<bool>())
    fail("offsets", "expected finite [C,3] = [" + std::to_string(C) + ",3] (heading, x, z)");
  if (!kind.defined() || kind.dim() != 1 || kind.size(0) != C) fail("kind", "expected [C] = [" + std::to_string(C) + "]");
  for (int64_t c = 0; c < C; ++c) {
    const int64_t k = kind[c].item<int64_t>();
    const bool ok = k == 0 || (k == 1 && c == 0) || (k == 2 && c > 0);
    if (!ok) fail("kind", "expected 0 (full), 1 (leading, first only) or 2 (start of a cycle, not first) at cycle " + std::to_string(c) + ", got " + std::to_string(k));
  }
  if (!labels.empty() && static_cast<int64_t>(labels.size()) != C) fail("labels", "expected " + std::to_string(C) + " labels, got " + std::to_string(labels.size()));
  if (!(fps > 0) || !std::isfinite(fps)) fail("fps", "expected a positive frame rate");
}

NpzWriter LatentSequence::to_npz() const {
  NpzWriter w;
  w.add_string("format", kFormat);
  w.add("z", z.to(torch::kFloat));
  w.add("betas", betas.to(torch::kFloat));
  w.add("boundaries", boundaries.to(torch::kLong));
  w.add("offsets", offsets.to(torch::kDouble));
  w.add("kind", kind.to(torch::kLong));
  w.add_strings("labels", labels.empty() ? std::vector<std::string>(static_cast<size_t>(num_cycles())) : labels);
  w.add("fps", torch::tensor(fps, torch::kDouble));
  w.add_string("placement", chained ? "chained" : "recorded");
  w.add_string("source", source);
  if (!cut.empty()) w.add_string("cut", cut);
  return w;
}

LatentSequence LatentSequence::from_npz(const NpzFile& f) {
  const std::string& where = f.path();
  if (!f.has("format") || f.string("format") != kFormat) throw ParseError(where, "format", std::string("expected '") + kFormat + "'");
  for (const char* key : {"z", "betas", "boundaries", "offsets", "kind", "fps"})
    if (!f.has(key)) throw ParseError(where, key, "missing");
  LatentSequence s;
  s.z = f.tensor("z", torch::kFloat, {-1, -1});
  s.betas = f.tensor("betas", torch::kFloat, {-1});
  s.boundaries = f.tensor("boundaries", torch::kLong, {-1});
  s.offsets = f.tensor("offsets", torch::kDouble, {-1, -1});
  s.kind = f.tensor("kind", torch::kLong, {-1});
  if (f.has("labels")) s.labels = f.strings("labels");
  s.fps = f.scalar("fps");
  if (f.has("placement")) {
    const auto placement = f.string("placement");
    if (placement != "chained" && placement != "recorded") throw ParseError(where, "placement", "expected 'recorded' or 'chained', got '" + placement + "'");
    s.chained = placement == "chained";
  }
  if (f.has("source")) s.source = f.string("source");
  if (f.has("cut")) s.cut = f.string("cut");
  s.validate(where);
  return s;
}

void LatentSequence::save(const std::string& path) const {
  validate(path);
  to_npz().save(path);
}

LatentSequence LatentSequence::load(const std::string& path) { return from_npz(NpzFile::load(path)); }

std::pair<torch::Tensor, torch::Tensor> cut_fit_cost(CvaeImpl& model, const AnchoredDataset& cycles, const torch::Tensor& betas,
                                                     double path_weight, torch::Device device) {
  torch::NoGradGuard no_grad;
  auto mu = encode_dataset(model, cycles, device).first;  // [S,Z]
  const int64_t S = mu.size(0);
  auto decoded = model.decode(mu.to(device), betas.to(device, torch::kFloat).reshape({1, -1}).expand({S, -1}));
  auto R_hat = rotation_6d_to_matrix(decoded.theta), R = rotation_6d_to_matrix(cycles.theta.to(device, torch::kFloat));
  auto rotation_cost = (R_hat - R).pow(2).sum({-1, -2}).mean({1, 2});                                         // [S]
  auto path_cost = (decoded.gamma - cycles.gamma.to(device, torch::kFloat)).pow(2).sum(-1).mean(1);          // [S]
  return {(rotation_cost + path_weight * path_cost).to(torch::kCPU), mu};
}

const OptionTable<SequenceEncodingOptions>& SequenceEncodingOptions::table() {
  static const OptionTable<SequenceEncodingOptions> t = [] {
    OptionTable<SequenceEncodingOptions> t;
    using O = SequenceEncodingOptions;
    t.add_accessor<double>("threshold", [](const O& o) { return o.cycles.threshold; }, [](O& o, double v) { o.cycles.threshold = v; },
                           "DTW distance below which a subsequence is a cycle")
        .above(0);
    t.add("partial_iterations", &O::partial_iterations, "Adam steps fitting each partial cycle's z").at_least(0);
    t.add("partial_lr", &O::partial_lr, "their step size").above(0);
    t.add("path_weight", &O::path_weight, "weight of the pelvis path against the rotations in that fit and in the choice of cut").at_least(0);
    t.add("cut", &O::cut,
          "templates that cut the recording: best (of left-foot-first, right-foot-first, both and the space's own, by how well the space "
          "reconstructs the cycles), both, left, right or space")
        .one_of({"best", "both", "left", "right", "space"});
    return t;
  }();
  return t;
}

void SequenceEncodingOptions::validate() const {
  table().check_all(*this, "encode-sequence");
  cycles.validate();
  if (cut == "space" && space_templates.empty()) throw std::invalid_argument("encode-sequence: the cut 'space' needs the space's templates");
}

const OptionTable<SequenceDecodingOptions>& SequenceDecodingOptions::table() {
  static const OptionTable<SequenceDecodingOptions> t = [] {
    OptionTable<SequenceDecodingOptions> t;
    using O = SequenceDecodingOptions;
    t.add("blend_seconds", &O::blend_seconds, "seconds either side of a boundary over which the poses are blended").at_least(0).cli("blend").python("blend");
    t.add("plant_feet", &O::plant_feet, "plant the feet of the whole motion: root and legs re-fitted so stance feet do not slide (docs/plausibility.md)");
    t.add("plant_boundaries", &O::plant_boundaries, "plant the feet within the blend window of each boundary, faded out beyond it")
        .cli("no-plant-boundaries");
    t.add("plant_recordings", &O::plant_recordings,
          "also plant a recording's sequence where it blends, its path kept (less skating there; more whole-recording error, docs/long-motions.md)");
    t.add("plant_fade_seconds", &O::plant_fade_seconds, "seconds over which the boundaries' planting fades out").at_least(0);
    t.add("follow_seconds", &O::follow_seconds, "planted, a recording's sequence keeps its path beyond this time scale").at_least(0);
    t.add("batch", &O::batch, "cycles decoded at once").at_least(1);
    return t;
  }();
  return t;
}

void SequenceDecodingOptions::validate() const { table().check_all(*this, "decode-sequence"); }

const OptionTable<SequenceGenerationOptions>& SequenceGenerationOptions::table() {
  static const OptionTable<SequenceGenerationOptions> t = [] {
    OptionTable<SequenceGenerationOptions> t;
    using O = SequenceGenerationOptions;
    t.add("transition_cycles", &O::transition_cycles, "cycles between two contents, z interpolated").at_least(0);
    t.add("fps", &O::fps, "frame rate of the motion").above(0);
    t.add("seed", &O::seed, "which latent of each content");
    return t;
  }();
  return t;
}

void SequenceGenerationOptions::validate() const { table().check_all(*this, "generate"); }

namespace {

/// The templates of one cut (`SequenceEncodingOptions::cut`): among the built-in `templates` those
/// whose name ends in "/left" or "/right", or all of them for "both"; the space's for "space".
std::vector<CycleTemplate> cut_templates(std::vector<CycleTemplate> templates, const std::string& cut, const SequenceEncodingOptions& options) {
  if (cut == "space") return options.space_templates;
  if (cut == "both") return templates;
  const std::string suffix = "/" + cut;
  templates.erase(std::remove_if(templates.begin(), templates.end(),
                                 [&](const CycleTemplate& t) {
                                   return t.name.size() < suffix.size() || t.name.compare(t.name.size() - suffix.size(), suffix.size(), suffix) != 0;
                                 }),
                  templates.end());
  return templates;
}

/// The pieces covering every frame of a recording (the DTW cycles of `templates`,
/// `cover_recording`); empty when the recording holds none of their cycles.
std::vector<SequencePiece> recording_pieces(const RawMotion& recording, BodyModelImpl& body, const std::vector<CycleTemplate>& templates,
                                            const CycleExtractionOptions& options) {
  RawDataset raw;
  raw.motions = {recording};
  const auto found = find_cycles(raw, body, templates, options);
  if (found.empty()) return {};
  const double ratio = recording.fps / options.analysis_fps;
  const int64_t tolerance = std::max<int64_t>(1, std::llround(options.overlap_frames * ratio));
  const int64_t min_frames = std::max<int64_t>(2, std::llround(options.min_duration * recording.fps));
  return cover_recording(found, recording.num_frames(), min_frames, tolerance);
}

/// One way of cutting a recording, with the μ of its full pieces and how well they reconstruct.
struct RecordingCut {
  std::string templates;  ///< "left", "right", "both" or "space"
  std::vector<SequencePiece> pieces;
  torch::Tensor mu;  ///< [F,Z] of the full pieces, in order
  double cost = std::numeric_limits<double>::infinity();  ///< `cut_fit_cost` of the full pieces, weighted by their frames
};

/// The full pieces of `pieces` anchored as cycles, encoded, and their cost.
RecordingCut encoded_cut(CvaeImpl& model, const RawMotion& recording, std::vector<SequencePiece> pieces, const torch::Tensor& betas,
                         const torch::Tensor& J0, const SequenceEncodingOptions& options, torch::Device device) {
  RecordingCut cut;
  cut.pieces = std::move(pieces);
  std::vector<AnchoredMotion> anchored;
  std::vector<double> frames;
  for (const auto& p : cut.pieces)
    if (p.kind == CycleKind::kFull) {
      anchored.push_back(anchor_motion(recording, p.start, p.end, J0, options.cycles.anchoring));
      frames.push_back(static_cast<double>(p.end - p.start));
    }
  if (anchored.empty()) return cut;
  auto [cost, mu] = cut_fit_cost(model, AnchoredDataset::from_motions(anchored), betas, options.path_weight, device);
  const auto weights = torch::tensor(frames, torch::kDouble);
  cut.cost = ((cost.to(torch::kDouble) * weights).sum() / weights.sum()).item<double>();
  cut.mu = mu;
  return cut;
}

/// The cut of `options.cut`: one template set, or the best of them (`SequenceEncodingOptions::cut`).
/// @throws ParseError (field "frames") when the recording holds no cycle
RecordingCut choose_cut(CvaeImpl& model, BodyModelImpl& body, const RawMotion& recording, const torch::Tensor& betas, const torch::Tensor& J0,
                        const SequenceEncodingOptions& options) {
  std::vector<std::string> candidates = {options.cut};
  if (options.cut == "best") candidates = {"both", "left", "right"};
  if (options.cut == "best" && !options.space_templates.empty()) candidates.push_back("space");
  const auto templates = default_cycle_templates(body, options.cycles.analysis_fps);
  RecordingCut best;
  for (const auto& name : candidates) {
    auto pieces = recording_pieces(recording, body, cut_templates(templates, name, options), options.cycles);
    if (pieces.empty()) continue;
    auto cut = encoded_cut(model, recording, std::move(pieces), betas, J0, options, body.device());
    cut.templates = name;
    if (best.pieces.empty() || cut.cost < best.cost) best = std::move(cut);
  }
  if (best.pieces.empty())
    throw ParseError(recording.source, "frames",
                     fmt::format("expected at least one gait cycle ({:.1f}–{:.1f} s matching a template), got {} frames ({:.2f} s) without one",
                                 options.cycles.min_duration, options.cycles.max_duration, recording.num_frames(), recording.duration()));
  return best;
}

/// Boundaries, placement (the recording's heading and pelvis at each piece's first frame), kinds
/// and labels (`label_by_motion`) of the pieces, into `s`. @param[in] J0 [3] the pelvis rest offset
void describe_pieces(LatentSequence& s, const std::vector<SequencePiece>& pieces, const RawMotion& recording, BodyModelImpl& body, const torch::Tensor& J0,
                     const CycleExtractionOptions& options) {
  const int64_t C = static_cast<int64_t>(pieces.size()), T = recording.num_frames();
  const auto feet = foot_heights(recording, body);
  auto heading = heading_angle(axis_angle_to_matrix(recording.poses.reshape({T, -1, 3}).select(1, 0).to(torch::kCPU, torch::kDouble)));  // [T]
  auto pelvis = recording.trans.to(torch::kCPU, torch::kDouble) + J0.to(torch::kDouble).view({1, 3});
  s.boundaries = torch::empty({C + 1}, torch::kLong);
  s.offsets = torch::empty({C, 3}, torch::kDouble);
  s.kind = torch::empty({C}, torch::kLong);
  for (int64_t c = 0; c < C; ++c) {
    const auto& p = pieces[static_cast<size_t>(c)];
    s.boundaries[c] = p.start;
    s.offsets[c][0] = heading[p.start];
    s.offsets[c][1] = pelvis[p.start][0];
    s.offsets[c][2] = pelvis[p.start][2];
    s.kind[c] = static_cast<int64_t>(p.kind);
    s.labels.push_back(label_by_motion(describe_cycle(recording, feet, p.start, p.end, options.flight_clearance), options));
  }
  s.boundaries[C] = pieces.back().end;
}

/// z [C,Z] of the pieces: the cut's μ for each full piece; each partial starts from its
/// neighbour's μ and is fitted to its frames (`fit_partial`).
torch::Tensor piece_latents(CvaeImpl& model, const RawMotion& recording, const RecordingCut& cut, const torch::Tensor& betas,
                            const torch::Tensor& J0, const SequenceEncodingOptions& options, torch::Device device) {
  const auto& pieces = cut.pieces;
  const size_t C = pieces.size();
  std::vector<torch::Tensor> z(C);
  for (size_t c = 0, next = 0; c < C; ++c)
    if (pieces[c].kind == CycleKind::kFull) z[c] = cut.mu[static_cast<int64_t>(next++)];
  for (size_t c = 0; c < C; ++c) {
    if (pieces[c].kind == CycleKind::kFull) continue;
    const auto& neighbour = z[pieces[c].kind == CycleKind::kLeading ? c + 1 : c - 1];
    torch::AutoGradMode grad(true);
    z[c] = fit_partial(model, recording, pieces[c], neighbour, betas, J0, options, device);
  }
  return torch::stack(z);
}

}  // namespace

std::vector<CycleTemplate> space_cycle_templates(CvaeImpl& model, const LatentPrior& prior, int64_t count, double fps) {
  TORCH_CHECK(count >= 1 && fps > 0, "space_cycle_templates: expected count >= 1 and fps > 0, got ", count, " and ", fps);
  if (prior.is_standard_normal() || (!prior.has_posteriors() && prior.components() == 0)) return {};
  torch::NoGradGuard no_grad;
  model.eval();
  const auto device = model.parameters().front().device();
  const auto& codes = prior.has_posteriors() ? prior.posterior_mu() : prior.means();
  const auto z = latent_prototypes(codes.to(torch::kFloat), count).to(device);  // [K,Z]
  const auto betas = (prior.has_betas() ? prior.mean_betas() : torch::zeros({model.options().beta_dim()})).to(device, torch::kFloat);
  const auto decoded = model.decode(z, betas.unsqueeze(0).expand({z.size(0), -1}));
  std::vector<CycleTemplate> templates;
  for (int64_t k = 0; k < z.size(0); ++k) {
    AnchoredMotion cycle;
    cycle.theta = decoded.theta[k].to(torch::kCPU);
    cycle.gamma = decoded.gamma[k].to(torch::kCPU);
    cycle.tau = decoded.tau[k].to(torch::kCPU);
    cycle.betas = betas.to(torch::kCPU);
    cycle.source = "the space's prototype " + std::to_string(k + 1);
    CycleTemplate t;
    t.name = "space/" + std::to_string(k + 1);
    t.motion = playback(cycle, fps);
    templates.push_back(std::move(t));
  }
  return templates;
}

LatentSequence encode_sequence(CvaeImpl& model, BodyModelImpl& body, const RawMotion& recording, const SequenceEncodingOptions& options) {
  options.validate();
  recording.validate(recording.source);
  torch::NoGradGuard no_grad;
  model.eval();
  const auto J0 = root_offset(body, recording.betas);
  LatentSequence s;
  s.betas = fit_betas(recording.betas, body.num_betas());
  const RecordingCut cut = choose_cut(model, body, recording, s.betas, J0, options);
  describe_pieces(s, cut.pieces, recording, body, J0, options.cycles);
  s.z = piece_latents(model, recording, cut, s.betas, J0, options, body.device());
  s.cut = cut.templates;
  s.fps = recording.fps;
  s.source = recording.source;
  s.validate(recording.source);
  return s;
}

SequenceFrames sequence_frames(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& s, const SequenceDecodingOptions& options) {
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
  // 2. Placed in the world, 3. blended across the boundaries.
  torch::Tensor psi = s.offsets.select(1, 0), origin = s.offsets.narrow(1, 1, 2);  // recorded: differentiable in the offsets
  if (s.chained) {
    torch::NoGradGuard from_decoded_ends;
    auto first = torch::zeros({C}, torch::kLong);
    std::tie(psi, origin) = placements(s, R.select(2, 0).to(torch::kCPU), (trans + J0.view({1, 1, 3})).to(torch::kCPU), first, lengths);
  }
  place_cycles(R, trans, psi.to(device, torch::kFloat), origin.to(device, torch::kFloat), J0, 0);
  auto lengths_d = lengths.to(device);
  if (!s.chained) remove_drift(R, trans, lengths_d);
  SequenceFrames f;
  if (C > 1) {
    auto jumps = boundary_jumps(R, trans, lengths_d, s.kind, s.fps);
    blend_boundaries(R, trans, jumps, lengths_d, std::llround(options.blend_seconds * s.fps), s.fps);
    f.jumps = jumps;
  }
  // 4. Frames b_c … b_{c+1} − 1 of each cycle, and the last frame.
  auto i = torch::arange(R.size(1), lengths_d.options()).unsqueeze(0);
  auto keep = (i < lengths_d.unsqueeze(1)) | ((i == lengths_d.unsqueeze(1)) & (torch::arange(C, lengths_d.options()) == C - 1).unsqueeze(1));
  f.rotations = R.index({keep});
  f.trans = trans.index({keep});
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
/// planted path follows the recorded one (`follow_seconds`), so the positions are crossfaded and
/// every frame away from the boundaries stays where the recording put it.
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

}  // namespace

RawMotion decode_sequence(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& s, const SequenceDecodingOptions& options) {
  options.validate();
  s.validate(s.source);
  torch::NoGradGuard no_grad;
  model.eval();
  const auto f = sequence_frames(model, body, s, options);
  RawMotion out;
  out.fps = s.fps;
  out.poses = matrix_to_axis_angle(f.rotations).to(torch::kCPU).contiguous();  // [T,J,3]
  out.trans = f.trans.to(torch::kCPU).contiguous();
  out.betas = s.betas.to(torch::kCPU);
  out.source = s.source;
  out.label = "sequence";
  if (!options.plant_feet)
    return options.plant_boundaries && (s.chained || options.plant_recordings) && s.num_cycles() > 1 && options.blend_seconds > 0
               ? plant_boundaries(body, out, s.boundaries, s.chained, options)
               : out;
  FootPlantingOptions planting;
  planting.follow_seconds = s.chained ? 0.0 : options.follow_seconds;
  return plant_feet(body, out, planting);
}

SequencePlan SequencePlan::parse(const std::string& text) {
  SequencePlan plan;
  std::stringstream items(text);
  std::string item;
  auto trim = [](std::string x) {
    const auto a = x.find_first_not_of(" \t"), b = x.find_last_not_of(" \t");
    return a == std::string::npos ? std::string() : x.substr(a, b - a + 1);
  };
  while (std::getline(items, item, ',')) {
    item = trim(item);
    const auto colon = item.rfind(':');
    if (colon == std::string::npos || colon == 0) throw ParseError("", "--plan", "expected 'content:count,…' (e.g. walk:3,run:2), got '" + item + "'");
    const std::string name = trim(item.substr(0, colon)), count_text = trim(item.substr(colon + 1));
    size_t used = 0;
    long long count = 0;
    try {
      count = std::stoll(count_text, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != count_text.size()) throw ParseError("", "--plan", "expected a whole number of cycles after '" + name + ":', got '" + count_text + "'");
    if (count <= 0) throw ParseError("", "--plan", "expected a positive cycle count for '" + name + "', got " + std::to_string(count));
    plan.steps.emplace_back(name, count);
  }
  if (plan.steps.empty()) throw ParseError("", "--plan", "expected 'content:count,…' (e.g. walk:3,run:2), got an empty plan");
  return plan;
}

std::string SequencePlan::to_string() const {
  std::string text;
  for (const auto& [name, count] : steps) text += (text.empty() ? "" : ",") + name + ":" + std::to_string(count);
  return text;
}

ContentLatents group_latents(const torch::Tensor& mu, const std::vector<std::string>& labels) {
  TORCH_CHECK(mu.dim() == 2 && mu.size(0) == static_cast<int64_t>(labels.size()), "group_latents: expected mu [S,Z] and S labels, got ", mu.sizes(), ", ", labels.size());
  std::map<std::string, std::vector<int64_t>> rows;
  for (size_t i = 0; i < labels.size(); ++i) rows[labels[i]].push_back(static_cast<int64_t>(i));
  ContentLatents out;
  for (const auto& [label, r] : rows) out[label] = mu.index_select(0, torch::tensor(r, torch::kLong).to(mu.device()));
  return out;
}

LatentSequence plan_sequence(CvaeImpl& model, const SequencePlan& plan, const ContentLatents& contents, const torch::Tensor& betas,
                             const SequenceGenerationOptions& options) {
  options.validate();
  std::string known;
  for (const auto& [label, z] : contents) known += (known.empty() ? "" : ", ") + label;
  std::mt19937_64 rng(options.seed);
  // 1. One latent per step, drawn among its content's.
  std::vector<torch::Tensor> step_z;
  for (const auto& [name, count] : plan.steps) {
    const auto it = contents.find(name);
    if (it == contents.end() || it->second.size(0) == 0) throw ParseError("", "--plan", "unknown content '" + name + "'; known: " + known);
    // A typical cycle of the content: one of the tenth of its latents nearest their mean.
    const auto& latents = it->second;
    auto nearest = torch::argsort((latents - latents.mean(0, true)).norm(2, 1));
    const int64_t typical = std::max<int64_t>(1, latents.size(0) / 10);
    std::uniform_int_distribution<int64_t> pick(0, typical - 1);
    step_z.push_back(latents[nearest[pick(rng)].item<int64_t>()].to(torch::kCPU, torch::kFloat));
  }
  // 2. Cycles: each step's, with transitions interpolated in z between steps.
  LatentSequence s;
  std::vector<torch::Tensor> z;
  for (size_t k = 0; k < plan.steps.size(); ++k) {
    if (k > 0)
      for (int64_t t = 1; t <= options.transition_cycles; ++t) {
        const double a = static_cast<double>(t) / static_cast<double>(options.transition_cycles + 1);
        z.push_back((1.0 - a) * step_z[k - 1] + a * step_z[k]);
        s.labels.push_back(plan.steps[k - 1].first + ">" + plan.steps[k].first);
      }
    for (int64_t c = 0; c < plan.steps[k].second; ++c) {
      z.push_back(step_z[k]);
      s.labels.push_back(plan.steps[k].first);
    }
  }
  s.z = torch::stack(z);
  const int64_t C = s.z.size(0);
  s.betas = betas.to(torch::kCPU, torch::kFloat).reshape({-1});
  // 3. Boundaries from the decoded durations.
  torch::NoGradGuard no_grad;
  model.eval();
  const auto device = model.parameters().empty() ? torch::Device(torch::kCPU) : model.parameters().front().device();
  auto tau_end = model.decode(s.z.to(device), s.betas.to(device).unsqueeze(0).expand({C, -1})).tau.select(1, -1).to(torch::kCPU, torch::kDouble);
  auto frames = torch::round(tau_end * options.fps).clamp_min(1).to(torch::kLong);
  s.boundaries = torch::cat({torch::zeros({1}, torch::kLong), frames.cumsum(0)});
  s.offsets = torch::zeros({C, 3}, torch::kDouble);
  s.kind = torch::zeros({C}, torch::kLong);
  s.fps = options.fps;
  s.chained = true;
  s.source = "plan: " + plan.to_string();
  s.validate(s.source);
  return s;
}

}  // namespace motionspace
