#include "motionspace/complete/sequence_completion.h"

#include <fmt/format.h>
#include <torch/optim/adam.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/motion.h"

namespace motionspace {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

/// The frame rate of a recording's evenly spaced times. @throws ParseError ("times") otherwise
double recording_fps(const std::vector<double>& times) {
  const int64_t T = static_cast<int64_t>(times.size());
  if (T < 2) throw ParseError("", "times", fmt::format("expected a recording of at least 2 frames, got {}", T));
  const double step = (times.back() - times.front()) / static_cast<double>(T - 1);
  if (!(step > 0)) throw ParseError("", "times", "expected increasing frame times");
  for (int64_t f = 1; f < T; ++f) {
    const double d = times[static_cast<size_t>(f)] - times[static_cast<size_t>(f - 1)];
    if (std::abs(d - step) > 0.01 * step)
      throw ParseError("", "times", fmt::format("expected evenly spaced frames ({:.5f} s apart), got {:.5f} s between frames {} and {}", step, d, f - 1, f));
  }
  return 1.0 / step;
}

/// Heading of each frame from its markers: the rotation about +Y that best maps the rest body's
/// markers (centred) onto the observed ones (centred), in closed form (Procrustes in the ground
/// plane). Why: the per-frame fit starts from it, so a recording that turns around is not fitted
/// from a body facing the wrong way. @return [F] rad, or undefined without markers
torch::Tensor marker_headings(BodyModelImpl& body, const CompletionInput& in) {
  if (!in.markers.defined() || in.markers.size(1) < 3) return {};
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  auto rest = body.shaped_vertices(torch::zeros({1, body.num_betas()}, torch::TensorOptions().device(dev)))[0].index_select(0, in.marker_vertices.to(dev));
  auto seen = (in.marker_observed.defined() ? in.marker_observed : torch::ones(in.markers.sizes().slice(0, 2), torch::kBool)).to(dev, torch::kFloat).unsqueeze(-1);
  auto b = torch::nan_to_num(in.markers.to(dev, torch::kFloat)) * seen;                                   // [F,K,3]
  auto count = seen.sum(1, true).clamp_min(1.0);
  auto a = rest.unsqueeze(0) * seen;
  a = (a - a.sum(1, true) / count) * seen;
  b = (b - b.sum(1, true) / count) * seen;
  auto ax = a.select(2, 0), az = a.select(2, 2), bx = b.select(2, 0), bz = b.select(2, 2);
  return torch::atan2((az * bx - ax * bz).sum(1), (ax * bx + az * bz).sum(1)).to(torch::kCPU);
}

/// Where a piece of a recording is completed: x_world = R_y(yaw)·x + origin, with the markers'
/// heading and centroid at its first frame, so that the completion starts facing the model's
/// canonical direction (its rigid transform only refines; from yaw 0 a cycle that runs the other
/// way ends in a local minimum). Without markers: the identity.
struct PieceFrame {
  double yaw = 0;
  torch::Tensor origin = torch::zeros({3});
};

PieceFrame canonical_frame(BodyModelImpl& body, const CompletionInput& piece) {
  PieceFrame frame;
  const auto heading = marker_headings(body, piece);
  if (!heading.defined()) return frame;
  frame.yaw = heading[0].item<double>();
  auto first = piece.markers[0].to(torch::kCPU, torch::kFloat);
  auto seen = torch::isfinite(first).all(-1);
  if (piece.marker_observed.defined()) seen = seen & piece.marker_observed[0].to(torch::kCPU);
  if (seen.any().item<bool>()) frame.origin = first.index({seen}).mean(0);
  return frame;
}

/// The observations in `frame`: rotated by −yaw about +Y around its origin.
CompletionInput in_frame(CompletionInput piece, const PieceFrame& frame) {
  auto R = rotation_about_y(torch::tensor(frame.yaw, torch::kFloat));  // [3,3]
  auto to_frame = [&](const torch::Tensor& x) { return torch::matmul(x - frame.origin.to(x.device()), R.to(x.device())); };  // row vectors: Rᵀ(x − o)
  if (piece.markers.defined()) piece.markers = to_frame(piece.markers.to(torch::kFloat));
  for (auto& scan : piece.scans) scan = to_frame(scan.to(torch::kFloat));
  return piece;
}

/// A completion in `frame` brought back to the recording's coordinates.
CompletionResult out_of_frame(BodyModelImpl& body, CompletionResult done, const PieceFrame& frame) {
  auto R = rotation_about_y(torch::tensor(frame.yaw, torch::kFloat));
  const auto dev = body.device();
  done.motion = apply_rigid(body, done.motion, done.betas.to(dev).reshape({1, -1}), torch::tensor(frame.yaw, torch::TensorOptions().device(dev)),
                            frame.origin.to(dev));
  auto back = [&](const torch::Tensor& x) { return torch::matmul(x, R.t().to(x.device())) + frame.origin.to(x.device()); };
  if (done.vertices.defined()) done.vertices = back(done.vertices);
  if (done.observed_vertices.defined()) done.observed_vertices = back(done.observed_vertices);
  done.yaw += frame.yaw;
  return done;
}

/// Step 1: every frame fitted on its own, from the marker headings; the poses as a recording.
RawMotion fit_frames(BodyModelImpl& body, const CompletionInput& in, double fps, const StaticFitOptions& options) {
  CompletionInput frames = in;
  frames.at_times = false;
  frames.times.clear();
  const int64_t F = in.num_observed();
  for (int64_t f = 0; f < F; ++f) frames.frames.push_back(f);
  StaticFitStart start;
  if (auto heading = marker_headings(body, in); heading.defined()) {
    auto R = torch::eye(3).expand({F, kSmplJoints, 3, 3}).clone();
    R.select(1, 0).copy_(rotation_about_y(heading));
    start.theta = matrix_to_rotation_6d(R).to(body.device());
  }
  const auto fit = fit_static_frames(body, frames, options, start);
  RawMotion m;
  m.fps = fps;
  m.poses = matrix_to_axis_angle(rotation_6d_to_matrix(fit.theta)).contiguous();  // [F,J,3]
  m.trans = fit.gamma.contiguous();
  auto betas = fit.betas.size(1) > 0 ? fit.betas.mean(0) : torch::zeros({0});
  m.betas = torch::cat({betas, torch::zeros({std::max<int64_t>(0, body.num_betas() - betas.size(0))})});
  m.source = "per-frame fit";
  return m;
}

/// The observation terms a decoded sequence is scored by: markers on their vertices only (cheap),
/// scans through the whole mesh and the completion's Chamfer.
class SequenceObservations {
 public:
  SequenceObservations(const CompletionInput& in, BodyModelImpl& body) : body_(body), terms_(in, body.device(), true) {
    const auto dev = body.device();
    if (in.markers.defined() && in.markers.size(1) > 0) {
      vertex_ids_ = in.marker_vertices.to(dev);
      auto seen = in.marker_observed.defined() ? in.marker_observed : torch::ones(in.markers.sizes().slice(0, 2), torch::kBool);
      seen_ = seen.to(dev, torch::kFloat);
      markers_ = torch::nan_to_num(in.markers.to(dev, torch::kFloat));
    }
  }
  /// m², the mean squared marker distance plus the Chamfer term. @param[in] R [T,J,3,3] @param[in] trans [T,3] @param[in] betas [NB]
  torch::Tensor loss(const torch::Tensor& R, const torch::Tensor& trans, const torch::Tensor& betas) {
    auto b = betas.reshape({1, -1});
    auto total = torch::zeros({}, trans.options());
    if (markers_.defined()) {
      auto M = body_.forward_sequences(b, R.unsqueeze(0), trans.unsqueeze(0), vertex_ids_).vertices[0];  // [T,K,3]
      total = total + ((M - markers_).pow(2).sum(-1) * seen_).sum() / seen_.sum().clamp_min(1.0);
    }
    if (terms_.has_dense()) total = total + terms_.dense(body_.forward_sequences(b, R.unsqueeze(0), trans.unsqueeze(0)).vertices[0]);
    return total;
  }
  /// Per frame, as `CompletionResult::residual_mm` (mm). @param[in] meshes [T,V,3]
  std::vector<double> residual_mm(const torch::Tensor& meshes) const { return terms_.residual_mm(meshes.to(body_.device())); }

 private:
  BodyModelImpl& body_;
  ObservationTerms terms_;
  torch::Tensor vertex_ids_, seen_, markers_;
};

/// m²: what the blend has to remove at the boundaries (`sequence_completion.h`), mean over boundaries.
torch::Tensor continuity_loss(const BoundaryJumps& j, double window_seconds, const torch::TensorOptions& options) {
  if (!j.pose.defined() || j.pose.size(0) == 0) return torch::zeros({}, options);
  const double l2 = SequenceCompletionOptions::kLimbLength * SequenceCompletionOptions::kLimbLength, w2 = window_seconds * window_seconds;
  auto per_boundary = l2 * j.pose.pow(2).sum(-1).mean(-1) + j.trans.pow(2).sum(-1) +
                      w2 * (l2 * j.angular_velocity.pow(2).sum(-1).mean(-1) + j.velocity.pow(2).sum(-1));
  return per_boundary.mean();
}

/// Step 3: every z, β and the placements of `s` fitted jointly (Adam); `s` holds the result.
void fit_jointly(CvaeImpl& model, BodyModelImpl& body, SequenceObservations& observed, LatentSequence& s, const SequenceCompletionOptions& o,
                 SequenceCompletionResult& r, Clock::time_point t0) {
  const auto dev = body.device();
  const auto fopt = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  LatentSequence v = s;
  v.z = s.z.to(fopt).clone().requires_grad_(true);
  v.betas = s.betas.to(fopt).clone().requires_grad_(o.fit_betas);
  v.offsets = s.offsets.to(fopt).clone().requires_grad_(o.fit_placement);
  std::vector<torch::Tensor> params{v.z};
  if (o.fit_betas) params.push_back(v.betas);
  if (o.fit_placement) params.push_back(v.offsets);
  torch::optim::Adam adam(params, torch::optim::AdamOptions(o.lr));
  const double window = o.decoding.blend_seconds > 0 ? o.decoding.blend_seconds : 1.0 / s.fps;
  auto evaluate = [&](torch::Tensor& data, torch::Tensor& continuity) {
    const auto frames = sequence_frames(model, body, v, o.decoding);
    data = observed.loss(frames.rotations, frames.trans, v.betas);
    continuity = continuity_loss(frames.jumps, window, fopt);
    return data + o.continuity_weight * continuity + o.prior_z * v.z.pow(2).mean() + o.prior_beta * v.betas.pow(2).mean();
  };
  torch::Tensor data, continuity;
  for (int it = 0; it < o.iterations; ++it) {
    auto loss = evaluate(data, continuity);
    if (it == 0) {
      r.data_loss_start = data.item<double>();
      r.continuity_start = continuity.item<double>();
    }
    adam.zero_grad();
    loss.backward();
    adam.step();
    r.iterations = it + 1;
    const bool report = o.callback && ((it + 1) % std::max(1, o.report_every) == 0 || it + 1 == o.iterations);
    if (report && o.callback({it + 1, o.iterations, data.item<double>(), continuity.item<double>(), seconds_since(t0)}) == CallbackReturn::kStop) r.stopped = true;
    if (o.stop && o.stop->load()) r.stopped = true;
    if (r.stopped) break;
  }
  torch::NoGradGuard no_grad;
  evaluate(data, continuity);
  r.data_loss = data.item<double>();
  r.continuity = continuity.item<double>();
  if (o.iterations == 0) {
    r.data_loss_start = r.data_loss;
    r.continuity_start = r.continuity;
  }
  s.z = v.z.detach().to(torch::kCPU);
  s.betas = v.betas.detach().to(torch::kCPU);
  s.offsets = v.offsets.detach().to(torch::kCPU, torch::kDouble);
}

/// Step 2's latents, placements and β from each full cycle completed alone (`complete_each_cycle`):
/// its z, the heading and pelvis of its first anchor, the mean of the cycles' β; a partial cycle
/// starts from its neighbour's z. Why not the encoding of the per-frame fit: sparse markers leave
/// joints (wrists, spine, toes) free, and the encoder has never seen such poses.
void start_from_cycles(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& input, const CompletionOptions& options, LatentSequence& s) {
  const int64_t C = s.num_cycles();
  std::vector<torch::Tensor> betas;
  complete_each_cycle(model, body, input, s, options, [&](int64_t c, const CompletionResult& done) {
    s.z[c].copy_(done.z);
    betas.push_back(done.betas);
    const auto& m = done.motion;
    auto root = rotation_6d_to_matrix(m.theta[0][0][0].to(torch::kCPU));
    auto pelvis = m.gamma[0][0].to(torch::kCPU) + body.rest_joints(done.betas.to(body.device()).reshape({1, -1}))[0][0].to(torch::kCPU);
    s.offsets[c][0] = heading_angle(root).item<double>();
    s.offsets[c][1] = pelvis[0].item<double>();
    s.offsets[c][2] = pelvis[2].item<double>();
  });
  if (betas.empty()) return;
  auto mean = torch::stack(betas).mean(0).to(torch::kFloat);
  s.betas.zero_();
  s.betas.narrow(0, 0, std::min(mean.size(0), s.betas.size(0))).copy_(mean.narrow(0, 0, std::min(mean.size(0), s.betas.size(0))));
  for (int64_t c = 0; c < C; ++c) {
    const auto kind = static_cast<CycleKind>(s.kind[c].item<int64_t>());
    if (kind == CycleKind::kLeading && c + 1 < C) s.z[c].copy_(s.z[c + 1]);
    if (kind == CycleKind::kStart && c > 0) s.z[c].copy_(s.z[c - 1]);
  }
}

}  // namespace

const OptionTable<SequenceCompletionOptions>& SequenceCompletionOptions::table() {
  static const OptionTable<SequenceCompletionOptions> t = [] {
    OptionTable<SequenceCompletionOptions> t;
    using O = SequenceCompletionOptions;
    t.add("iterations", &O::iterations, "Adam steps of the joint fit (0: the cycles' own completions, as they are)").at_least(0);
    t.add("lr", &O::lr, "step size of the joint fit (z; beta and the placements the same in their units)").above(0);
    t.add("continuity_weight", &O::continuity_weight, "weight of the boundary continuity term (the data term's is 1)").at_least(0);
    t.add("prior_z", &O::prior_z, "weight of |z|^2 / dim z per cycle").at_least(0);
    t.add("prior_beta", &O::prior_beta, "weight of |beta|^2 / dim beta").at_least(0);
    t.add("fit_betas", &O::fit_betas, "fit the body shape jointly (off: the per-frame fit's)").cli("no-fit-betas");
    t.add("fit_placement", &O::fit_placement, "fit each cycle's heading and position jointly (off: the cut's)").cli("no-fit-placement");
    t.add_accessor<int>("frame_iterations", [](const O& o) { return o.frame_fit.iterations; }, [](O& o, int v) { o.frame_fit.iterations = v; },
                        "Adam steps of the per-frame fit")
        .at_least(1);
    t.add_accessor<double>("threshold", [](const O& o) { return o.encoding.cycles.threshold; }, [](O& o, double v) { o.encoding.cycles.threshold = v; },
                           "DTW distance below which a stretch of the per-frame fit is a cycle")
        .above(0);
    t.add_accessor<int>("cycle_iterations", [](const O& o) { return o.cycle_completion.iterations; },
                        [](O& o, int v) { o.cycle_completion.iterations = v; }, "evaluations of each cycle's completion that starts the joint fit")
        .at_least(1);
    t.add_accessor<double>("blend", [](const O& o) { return o.decoding.blend_seconds; }, [](O& o, double v) { o.decoding.blend_seconds = v; },
                           "seconds either side of a boundary over which poses are blended")
        .at_least(0);
    t.add_accessor<bool>("plant_boundaries", [](const O& o) { return o.decoding.plant_boundaries; }, [](O& o, bool v) { o.decoding.plant_boundaries = v; },
                         "the output's stance feet held where the cycles are blended, by the legs")
        .cli("no-plant-boundaries");
    return t;
  }();
  return t;
}

void SequenceCompletionOptions::validate() const {
  table().check_all(*this, "sequence completion");
  frame_fit.validate();
  cycle_completion.validate();
  encoding.validate();
  decoding.validate();
}

std::string SequenceCompletionResult::brief_report() const {
  const double marker_mm = 1e3 * std::sqrt(data_loss), start_mm = 1e3 * std::sqrt(data_loss_start);
  return fmt::format("{} frames as {} latent cycles: data term {:.1f} → {:.1f} mm (rms), continuity {:.2e} → {:.2e} m² in {} steps{}; "
                     "per-frame fit {:.1f} s, cut + encoding {:.1f} s, joint fit {:.1f} s, total {:.1f} s",
                     motion.num_frames(), sequence.num_cycles(), start_mm, marker_mm, continuity_start, continuity, iterations,
                     stopped ? " (stopped)" : "", frame_fit_seconds, encoding_seconds, fit_seconds, seconds);
}

SequenceCompletionResult complete_sequence(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& input, const SequenceCompletionOptions& options) {
  const auto t0 = Clock::now();
  options.validate();
  if (!input.at_times) throw ParseError("", "times", "expected a recording: observations at times, one per frame");
  input.validate(std::numeric_limits<int64_t>::max(), body.num_vertices());
  const double fps = recording_fps(input.times);
  torch::AutoGradMode grad(true);  // the per-frame and the joint fit descend; the other steps guard themselves
  model.eval();
  SequenceCompletionResult r;
  // 1. Per-frame poses; 2. cut into cycles and encoded.
  r.frame_fit = fit_frames(body, input, fps, options.frame_fit);
  r.frame_fit_seconds = seconds_since(t0);
  const auto t1 = Clock::now();
  SequenceEncodingOptions cut = options.encoding;
  cut.partial_iterations = 0;  // every z comes from the cycles' completions
  r.sequence = encode_sequence(model, body, r.frame_fit, cut);
  r.sequence.source = "completion";
  start_from_cycles(model, body, input, options.cycle_completion, r.sequence);
  r.encoding_seconds = seconds_since(t1);
  // 3. The joint fit.
  const auto t2 = Clock::now();
  SequenceObservations observed(input, body);
  fit_jointly(model, body, observed, r.sequence, options, r, t0);
  r.fit_seconds = seconds_since(t2);
  r.motion = decode_sequence(model, body, r.sequence, options.decoding);
  r.residual_mm = observed.residual_mm(frame_meshes(body, r.motion));
  r.seconds = seconds_since(t0);
  return r;
}

void complete_each_cycle(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& input, const LatentSequence& sequence,
                         const CompletionOptions& options, const std::function<void(int64_t, const CompletionResult&)>& on_cycle) {
  for (int64_t c = 0; c < sequence.num_cycles(); ++c) {
    if (sequence.kind[c].item<int64_t>() != static_cast<int64_t>(CycleKind::kFull)) continue;
    const int64_t b0 = sequence.boundaries[c].item<int64_t>(), b1 = sequence.boundaries[c + 1].item<int64_t>(), F = b1 - b0 + 1;
    CompletionInput piece = input;
    piece.times.assign(input.times.begin() + b0, input.times.begin() + b1 + 1);
    piece.recording_duration = piece.times.back() - piece.times.front();  // a cycle: its first and last frames share the phase
    if (input.markers.defined()) piece.markers = input.markers.narrow(0, b0, F);
    if (input.marker_observed.defined()) piece.marker_observed = input.marker_observed.narrow(0, b0, F);
    if (!input.scans.empty()) piece.scans.assign(input.scans.begin() + b0, input.scans.begin() + b1 + 1);
    const auto frame = canonical_frame(body, piece);
    auto done = complete_motion(model, body, in_frame(piece, frame), options);
    on_cycle(c, out_of_frame(body, std::move(done), frame));
  }
}

torch::Tensor frame_meshes(BodyModelImpl& body, const RawMotion& motion) {
  torch::NoGradGuard no_grad;
  constexpr int64_t kFramesPerPass = 256;
  const auto dev = body.device();
  const int64_t T = motion.num_frames();
  auto betas = motion.betas.to(dev, torch::kFloat).reshape({1, -1});
  betas = betas.narrow(1, 0, std::min<int64_t>(betas.size(1), body.num_betas()));
  std::vector<torch::Tensor> parts;
  for (int64_t t0 = 0; t0 < T; t0 += kFramesPerPass) {
    const int64_t n = std::min(kFramesPerPass, T - t0);
    auto R = axis_angle_to_matrix(motion.poses.narrow(0, t0, n).reshape({n, -1, 3}).to(dev, torch::kFloat));
    parts.push_back(body.forward_sequences(betas, R.unsqueeze(0), motion.trans.narrow(0, t0, n).to(dev, torch::kFloat).unsqueeze(0)).vertices[0].to(torch::kCPU));
  }
  return torch::cat(parts);
}

}  // namespace motionspace
