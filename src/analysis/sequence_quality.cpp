#include "motionspace/analysis/sequence_quality.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "motionspace/analysis/reconstruction.h"
#include "motionspace/body/body_model.h"
#include "motionspace/geometry/rotation.h"

namespace motionspace {
namespace {

constexpr int64_t kFramesPerRow = 64;     // frames per "motion" of `vertex_error` (its batches skin rows × frames at once)
constexpr int64_t kFramesPerChunk = 4096; // frames posed at once for the joints
constexpr double kSeamSeconds = 1e6;       // the time step given to a seam that must not count as motion

/// Frames of a raw motion as anchors: theta [T,J,6], gamma [T,3] (float).
std::pair<torch::Tensor, torch::Tensor> frame_parameters(const RawMotion& m) {
  const auto frames = frames_as_anchors(m);
  return {frames.theta, frames.gamma};
}

/// Joints [T,J,3] of a motion posed frame by frame (CPU, double).
torch::Tensor frame_joints(BodyModelImpl& body, const RawMotion& m) {
  torch::NoGradGuard no_grad;
  const auto device = body.device();
  const int64_t T = m.num_frames();
  auto betas = m.betas.to(device, torch::kFloat).reshape({1, -1});
  betas = betas.narrow(1, 0, std::min<int64_t>(betas.size(1), body.num_betas()));
  auto poses = m.poses.reshape({T, -1, 3});
  std::vector<torch::Tensor> joints;
  const auto one_vertex = torch::zeros({1}, torch::TensorOptions().dtype(torch::kLong).device(device));
  for (int64_t t0 = 0; t0 < T; t0 += kFramesPerChunk) {
    const int64_t n = std::min(kFramesPerChunk, T - t0);
    auto R = axis_angle_to_matrix(poses.narrow(0, t0, n).to(device, torch::kFloat)).unsqueeze(0);
    joints.push_back(body.forward_sequences(betas, R, m.trans.narrow(0, t0, n).to(device, torch::kFloat).unsqueeze(0), one_vertex).joints[0].to(torch::kCPU, torch::kDouble));
  }
  return torch::cat(joints);
}

/// The largest jump per frame over the joints: ‖x_t − x_{t−1}‖ of per-frame vectors x [T,J,3] → [T] (0 at t = 0).
torch::Tensor jump_per_frame(const torch::Tensor& x) {
  auto d = (x.narrow(0, 1, x.size(0) - 1) - x.narrow(0, 0, x.size(0) - 1)).norm(2, -1).amax(-1);
  return torch::cat({torch::zeros({1}, d.options()), d});
}

/// {largest in region, 99th percentile outside it} of per-frame jumps j [F] placed at frames `at` [F].
std::pair<double, double> boundary_and_within(const torch::Tensor& j, const torch::Tensor& region) {
  auto inside = j.masked_select(region), outside = j.masked_select(~region);
  return {inside.numel() ? inside.max().item<double>() : 0.0, outside.numel() ? torch::quantile(outside, 0.99).item<double>() : 0.0};
}

/// GMD's skating ratio over windows of 2·`half` + 1 frames centred on `centres`, averaged.
/// @param[in] joints [T,J,3] the motion's joints frame by frame @param[in] seam_step true: the
/// step from each window's frame half − 1 to frame half (the boundary's) does not count as
/// motion (its time step is made long, so its speed is about 0): what the two cycles do on
/// either side of a boundary, without the seam between them.
double window_skating(const torch::Tensor& joints, const std::vector<int64_t>& centres, int64_t half, double fps, bool seam_step,
                      const ContinuityOptions& options) {
  if (centres.empty()) return 0.0;
  const int64_t W = static_cast<int64_t>(centres.size()), L = 2 * half + 1;
  std::vector<torch::Tensor> windows;
  for (const int64_t c : centres) windows.push_back(joints.narrow(0, c - half, L));
  auto times = (torch::arange(L, torch::kDouble) / fps).unsqueeze(0).expand({W, L}).clone();
  if (seam_step) times.narrow(1, half, L - half).add_(kSeamSeconds);
  auto valid = torch::ones({W, L}, torch::kBool);
  return gmd_skating_ratio(torch::stack(windows), times, valid, options.plausibility).mean().item<double>();
}

}  // namespace

double frame_vertex_error_mm(BodyModelImpl& body, const RawMotion& a, const RawMotion& b) {
  const int64_t T = a.num_frames();
  TORCH_CHECK(b.num_frames() == T && T > 0, "frame_vertex_error_mm: expected motions of the same frames, got ", T, " and ", b.num_frames());
  auto [theta_a, gamma_a] = frame_parameters(a);
  auto [theta_b, gamma_b] = frame_parameters(b);
  auto betas = a.betas.to(torch::kFloat).reshape({1, -1});
  double sum = 0;
  // Rows of kFramesPerRow frames, then the rest: the mean over all frames and vertices.
  const int64_t rows = T / kFramesPerRow, rest = T - rows * kFramesPerRow;
  auto part = [&](int64_t from, int64_t S, int64_t F) {
    auto shape = [&](const torch::Tensor& x) {
      std::vector<int64_t> s = {S, F};
      for (int64_t d = 1; d < x.dim(); ++d) s.push_back(x.size(d));
      return x.narrow(0, from, S * F).reshape(s);
    };
    const auto e = vertex_error(body, shape(theta_a), shape(gamma_a), shape(theta_b), shape(gamma_b), betas.expand({S, -1}).contiguous(), 8);
    sum += e.mean_mm * static_cast<double>(S * F);
  };
  if (rows > 0) part(0, rows, kFramesPerRow);
  if (rest > 0) part(rows * kFramesPerRow, 1, rest);
  return sum / static_cast<double>(T);
}

std::string SequenceError::brief_report() const {
  return fmt::format("whole recording {:.1f} mm per vertex over {} frames, per cycle {:.1f} mm ({} cycles, {} partial): {:.2f}×", whole_mm, frames,
                     per_cycle_mm, cycles, partial, ratio());
}

SequenceError sequence_error(CvaeImpl& model, BodyModelImpl& body, const RawMotion& recording, const LatentSequence& sequence,
                             const RawMotion& decoded, const AnchoringOptions& anchoring) {
  SequenceError e;
  e.frames = recording.num_frames();
  e.whole_mm = frame_vertex_error_mm(body, recording, decoded);
  // The full cycles, anchored as encode_sequence anchors them, through the cycle space alone.
  auto betas = recording.betas.to(body.device(), torch::kFloat).reshape({1, -1});
  auto J0 = body.rest_joints(betas.narrow(1, 0, std::min<int64_t>(betas.size(1), body.num_betas())))[0][0].to(torch::kCPU);
  std::vector<AnchoredMotion> cycles;
  for (int64_t c = 0; c < sequence.num_cycles(); ++c) {
    if (sequence.kind[c].item<int64_t>() != static_cast<int64_t>(CycleKind::kFull)) {
      ++e.partial;
      continue;
    }
    cycles.push_back(anchor_motion(recording, sequence.boundaries[c].item<int64_t>(), sequence.boundaries[c + 1].item<int64_t>(), J0, anchoring));
  }
  e.cycles = static_cast<int64_t>(cycles.size());
  if (cycles.empty()) return e;
  const auto data = AnchoredDataset::from_motions(cycles);
  const auto r = reconstruct(model, data, body.device());
  e.per_cycle_mm = vertex_error(body, data.theta, data.gamma, r.theta, r.gamma, data.betas).mean_mm;
  return e;
}

void ContinuityOptions::validate() const {
  if (!(window_seconds >= 0) || !(skate_seconds > 0)) throw std::invalid_argument("continuity: window_seconds must be >= 0 and skate_seconds positive");
  plausibility.validate();
}

double SequenceContinuity::skating_own_ratio() const {
  if (std::isnan(skating_own)) return skating_own;
  if (skating_own > 0) return skating_boundary / skating_own;
  return skating_boundary > 0 ? std::numeric_limits<double>::infinity() : 1.0;
}

double SequenceContinuity::skating_ratio() const {
  if (skating_within > 0) return skating_boundary / skating_within;
  return skating_boundary > 0 ? std::numeric_limits<double>::infinity() : 1.0;
}

std::string SequenceContinuity::brief_report() const {
  return fmt::format("{} boundaries: velocity jump {:.2f} m/s vs within-cycle p99 {:.2f} ({:.2f}×), acceleration jump {:.0f} vs {:.0f} m/s² ({:.2f}×), "
                     "root velocity jump {:.3f} vs {:.3f} m/s ({:.2f}×), skating {:.3f} at boundaries vs {:.3f} mid-cycle ({:.2f}×)",
                     boundaries, velocity_jump_boundary, velocity_jump_within, velocity_ratio(), acceleration_jump_boundary, acceleration_jump_within,
                     acceleration_ratio(), root_velocity_jump_boundary, root_velocity_jump_within, root_velocity_ratio(), skating_boundary,
                     skating_within, skating_ratio()) +
         (std::isnan(skating_own) ? std::string() : fmt::format(", the cycles' own there {:.3f} ({:.2f}×)", skating_own, skating_own_ratio()));
}

SequenceContinuity sequence_continuity(BodyModelImpl& body, const RawMotion& motion, const torch::Tensor& boundaries, const ContinuityOptions& options,
                                       const RawMotion& unblended) {
  options.validate();
  const int64_t T = motion.num_frames();
  auto b = boundaries.to(torch::kCPU, torch::kLong);
  TORCH_CHECK(b.dim() == 1 && b.size(0) >= 2 && b[-1].item<int64_t>() == T - 1, "sequence_continuity: expected boundaries [C+1] ending at frame ", T - 1,
              ", got ", b.sizes());
  SequenceContinuity s;
  const double fps = motion.fps;
  // 1. Velocity and acceleration jumps per frame (v_t at frame t: x_t − x_{t−1}).
  auto X = frame_joints(body, motion);                                              // [T,J,3]
  auto v = (X.narrow(0, 1, T - 1) - X.narrow(0, 0, T - 1)) * fps;                   // [T−1,J,3]
  auto a = (v.narrow(0, 1, T - 2) - v.narrow(0, 0, T - 2)) * fps;                   // [T−2,J,3]
  auto zero = torch::zeros({1}, v.options());
  auto jump_v = torch::cat({jump_per_frame(v), zero});                 // [T]: ‖v_t − v_{t−1}‖ centred on frame t
  auto jump_a = torch::cat({zero, jump_per_frame(a), zero});           // [T]: ‖a_t − a_{t−1}‖ between frames t − 1 and t
  auto jump_root = torch::cat({jump_per_frame(v.narrow(1, 0, 1)), zero});
  // 2. Boundary regions: within window + 1 frame of an interior boundary (the first and last
  //    frames, where the differences are not defined, belong to neither).
  const int64_t reach = std::llround(options.window_seconds * fps) + 1;
  auto t = torch::arange(T, torch::kLong);
  auto region = torch::zeros({T}, torch::kBool), defined = (t >= 2) & (t <= T - 2);
  std::vector<int64_t> interior, middles;
  for (int64_t c = 1; c + 1 < b.size(0); ++c) interior.push_back(b[c].item<int64_t>());
  for (const int64_t f : interior) region |= (t - f).abs() <= reach;
  s.boundaries = static_cast<int64_t>(interior.size());
  if (interior.empty()) return s;
  std::tie(s.velocity_jump_boundary, s.velocity_jump_within) = boundary_and_within(jump_v.masked_select(defined), region.masked_select(defined));
  std::tie(s.acceleration_jump_boundary, s.acceleration_jump_within) = boundary_and_within(jump_a.masked_select(defined), region.masked_select(defined));
  std::tie(s.root_velocity_jump_boundary, s.root_velocity_jump_within) = boundary_and_within(jump_root.masked_select(defined), region.masked_select(defined));
  // 3. Skating in windows around boundaries and around cycle middles.
  const int64_t half = std::max<int64_t>(2, std::llround(options.skate_seconds * fps));
  std::vector<int64_t> at_boundary;
  for (const int64_t f : interior)
    if (f - half >= 0 && f + half < T) at_boundary.push_back(f);
  for (int64_t c = 0; c + 1 < b.size(0); ++c) {
    const int64_t m = (b[c].item<int64_t>() + b[c + 1].item<int64_t>()) / 2;
    if (m - half >= 0 && m + half < T) middles.push_back(m);
  }
  s.skating_boundary = window_skating(X, at_boundary, half, fps, false, options);
  s.skating_within = window_skating(X, middles, half, fps, false, options);
  // 4. The cycles' own skating at the boundaries' phase: the same windows of the unblended
  //    decode, its seam step standing still.
  if (unblended.poses.defined() && !at_boundary.empty()) {
    TORCH_CHECK(unblended.num_frames() == T, "sequence_continuity: expected the unblended motion of ", T, " frames, got ", unblended.num_frames());
    s.skating_own = window_skating(frame_joints(body, unblended), at_boundary, half, fps, true, options);
  }
  return s;
}

SequenceContinuity decoded_sequence_continuity(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& sequence, const RawMotion& decoded,
                                               const SequenceDecodingOptions& decoding, const ContinuityOptions& options) {
  SequenceDecodingOptions cycles_alone = decoding;
  cycles_alone.blend_seconds = 0.0;
  cycles_alone.plant_feet = false;
  cycles_alone.plant_boundaries = false;
  return sequence_continuity(body, decoded, sequence.boundaries, options, decode_sequence(model, body, sequence, cycles_alone));
}

}  // namespace motionspace
