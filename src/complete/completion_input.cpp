// The options of a completion and its input: the option table, the input's checks, and the
// input from what a user observed (files or tensors).
#include "motionspace/complete/completion.h"
#include "motionspace/io/parse_error.h"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

namespace motionspace {

const OptionTable<CompletionOptions>& CompletionOptions::table() {
  static const OptionTable<CompletionOptions> t = [] {
    OptionTable<CompletionOptions> t;
    using O = CompletionOptions;
    t.add_choice("optimizer", &O::optimizer, {{"adam", CompletionOptimizer::kAdam}, {"lbfgs", CompletionOptimizer::kLbfgs}},
                 "adam (GradNorm weights) | lbfgs (strong-Wolfe line search, terms scaled by 1/L(0))");
    t.add("iterations", &O::iterations, "steps per start (L-BFGS: objective evaluations)").at_least(1);
    t.add("lr", &O::lr, "Adam's learning rate").above(0);
    t.add("lr_final_fraction", &O::lr_final_fraction, "cosine decay of the learning rate to lr times this (1 = constant)")
        .range(0, 1, "(]")
        .cli("lr-final")
        .python("lr_final");
    t.add("restarts", &O::restarts, "starts besides z = 0").at_least(0);
    t.add("restart_std", &O::restart_std, "standard deviation of the random restarts' z").at_least(0);
    t.add("rigid", &O::rigid, "optimise a rotation about +Y and a translation (off: the input is in the model's canonical frame)").cli("no-rigid");
    t.add("fit_betas", &O::fit_betas, "fit the body shape (off: the mean body)").cli("no-fit-betas");
    t.add("adaptive_weights", &O::adaptive_weights, "GradNorm weights over the terms (off: weights 1)").cli("fixed-weights");
    t.add("prior_z", &O::prior_z, "weight of the prior mean(z^2)").range(0, 1e3);
    t.add("prior_beta", &O::prior_beta, "weight of the prior mean(beta^2)").range(0, 1e3);
    t.add("seed", &O::seed, "seed of the restarts");
    t.add("observed_start", &O::observed_start, "also start from the observations: per-frame fit, interpolated, encoded");
    t.add("observed_start_iterations", &O::observed_start_iterations, "Adam steps of the observed start's per-frame fit").at_least(1);
    t.add("observed_start_points", &O::observed_start_points, "scan points per frame the observed start uses").at_least(1);
    t.add("coverage_weighted", &O::coverage_weighted, "mesh-to-scan Chamfer term weighted by min(1, P/V) per frame").cli("no-coverage-weight");
    t.add("coarse_points", &O::coarse_points, "coarse to fine: denser scans are first matched through this many points per frame (0: off)").at_least(0);
    t.add("coarse_frames", &O::coarse_frames, "coarse to fine in time: with more observed anchors, the coarse stage sees this many, spread evenly (0: all; else >= 2)")
        .at_least(0);
    t.add("coarse_fraction", &O::coarse_fraction, "share of the iterations matched through the coarse subset").range(0, 1, "[)");
    t.add("tolerance", &O::tolerance, "stop once the data loss fell by less than this fraction over 10 steps (0: run every iteration)").range(0, 1, "[)");
    return t;
  }();
  return t;
}

void CompletionOptions::validate() const {
  table().check_all(*this, "completion");
  if (coarse_frames == 1) throw std::invalid_argument("completion: coarse_frames must be 0 or >= 2");
}

void CompletionInput::validate(int64_t num_anchors, int64_t num_vertices) const {
  const int64_t F = num_observed();
  if (F == 0) throw std::invalid_argument(at_times ? "completion: no observation times" : "completion: no observed frames");
  if (at_times && !frames.empty()) throw std::invalid_argument("completion: observations at times take no anchor indices");
  for (int64_t f = 0; f < static_cast<int64_t>(frames.size()); ++f) {
    const auto i = frames[static_cast<size_t>(f)];
    if (i < 0 || i >= num_anchors) throw std::invalid_argument(fmt::format("completion: frame index {} out of range [0, {})", i, num_anchors));
    if (f > 0 && i <= frames[static_cast<size_t>(f - 1)]) throw std::invalid_argument("completion: frame indices must increase strictly");
  }
  if (!scans.empty() && static_cast<int64_t>(scans.size()) != F)
    throw std::invalid_argument(fmt::format("completion: {} scans for {} observed frames", scans.size(), F));
  for (size_t f = 0; f < scans.size(); ++f) {
    TORCH_CHECK(scans[f].dim() == 2 && scans[f].size(1) == 3, "completion: scan ", f, ": expected [P,3], got ", scans[f].sizes());
    if (!torch::isfinite(scans[f]).all().item<bool>()) throw std::invalid_argument(fmt::format("completion: scan {} has NaN or Inf", f));
  }
  if (markers.defined()) {
    if (markers.dim() != 3 || markers.size(0) != F || markers.size(2) != 3)
      throw std::invalid_argument(fmt::format("completion: markers: expected [{},K,3], got {}", F, c10::str(markers.sizes())));
    if (!marker_vertices.defined() || marker_vertices.dim() != 1 || marker_vertices.size(0) != markers.size(1))
      throw std::invalid_argument("completion: markers: expected one vertex index per marker");
    if (marker_vertices.numel() > 0 && (marker_vertices.min().item<int64_t>() < 0 || marker_vertices.max().item<int64_t>() >= num_vertices))
      throw std::invalid_argument(fmt::format("completion: marker vertex indices must be in [0, {})", num_vertices));
    if (marker_observed.defined() && marker_observed.sizes() != markers.sizes().slice(0, 2))
      throw std::invalid_argument("completion: marker_observed must be [F,K]");
    auto seen = marker_observed.defined() ? marker_observed.unsqueeze(-1).expand_as(markers) : torch::ones_like(markers, torch::kBool);
    if (!torch::isfinite(markers.masked_select(seen)).all().item<bool>()) throw std::invalid_argument("completion: markers have NaN or Inf");
  }
  if (!(recording_duration >= 0 && std::isfinite(recording_duration)))
    throw std::invalid_argument(fmt::format("completion: recording_duration must be finite and >= 0, got {}", recording_duration));
  if (!times.empty()) {
    if (static_cast<int64_t>(times.size()) != F)
      throw std::invalid_argument(fmt::format("completion: {} timestamps for {} observed frames", times.size(), F));
    for (size_t f = 0; f < times.size(); ++f)
      if (!std::isfinite(times[f]) || (f > 0 && !(times[f] > times[f - 1])))
        throw std::invalid_argument("completion: timestamps must be finite and increase strictly");
  }
  const bool dense = !scans.empty(), mocap = markers.defined() && markers.size(1) > 0;
  if (!dense && !mocap && times.empty()) throw std::invalid_argument("completion: nothing observed (no scans, markers or timestamps)");
}

CompletionInput observed_input(Observations obs, int64_t N) {
  CompletionInput in;
  int64_t T = -1;
  std::string counted_by;
  auto count = [&](int64_t n, const std::string& what) {
    if (T >= 0 && n != T)
      throw ParseError("", what, fmt::format("{} frames, but {} gives {}: every input must cover the same observed frames", n, counted_by, T));
    if (T < 0) T = n, counted_by = what;
  };
  if (!obs.scans.empty()) count(static_cast<int64_t>(obs.scans.size()), obs.scans_name);
  if (obs.markers.positions.defined()) count(obs.markers.num_frames(), obs.markers_name);
  if (!obs.times.empty()) count(static_cast<int64_t>(obs.times.size()), obs.times_name);
  if (T < 0) throw ParseError("", obs.scans_name, fmt::format("nothing to complete from: give {}, {} or {}", obs.scans_name, obs.markers_name, obs.times_name));
  in.scans = std::move(obs.scans);
  in.markers = obs.markers.positions;
  in.marker_observed = obs.markers.observed;
  in.marker_vertices = obs.markers.vertex_ids;
  in.times = obs.times.empty() ? std::move(obs.scan_times) : std::move(obs.times);
  // A recording (times, no anchor indices): each frame is compared with the motion at its time.
  // Else the observed anchors I: given, or spread evenly over the motion.
  in.at_times = obs.frames.empty() && !in.times.empty() && (!in.scans.empty() || in.markers.defined());
  if (!in.at_times && T > N) throw ParseError("", counted_by, fmt::format("{} frames given, but the model has {} anchors", T, N));
  if (!obs.frames.empty()) {
    in.frames = std::move(obs.frames);
    if (static_cast<int64_t>(in.frames.size()) != T)
      throw ParseError("", obs.frames_name, fmt::format("{} anchor indices for {} observed frames ({})", in.frames.size(), T, counted_by));
  } else if (!in.at_times) {
    for (int64_t f = 0; f < T; ++f) in.frames.push_back(T == 1 ? 0 : static_cast<int64_t>(std::llround(static_cast<double>(f) * (N - 1) / (T - 1))));
  }
  for (size_t f = 0; f < in.frames.size(); ++f)
    if (in.frames[f] < 0 || in.frames[f] >= N || (f > 0 && in.frames[f] <= in.frames[f - 1]))
      throw ParseError("", obs.frames_name, fmt::format("anchor indices must increase strictly within [0, {}), got {} at position {}", N, in.frames[f], f));
  bool any_point = false;
  for (const auto& s : in.scans) any_point = any_point || s.size(0) > 0;
  if (!in.scans.empty() && !any_point && !in.markers.defined() && in.times.empty())
    throw ParseError("", obs.scans_name, "every scan is empty and nothing else is observed");
  return in;
}

}  // namespace motionspace
