// Coarse to fine: a completion first matched through a subset of the observed frames and of the
// points of dense scans.
#include "completion_problem.h"

#include <algorithm>
#include <limits>
#include <type_traits>

namespace motionspace::completion_detail {
namespace {

/// Which of the terms (dense, markers, time) the observations hold.
std::array<bool, kCompletionTerms> observed_terms(const CompletionInput& in) {
  const bool dense = std::any_of(in.scans.begin(), in.scans.end(), [](const torch::Tensor& scan) { return scan.size(0) > 0; });
  const bool mocap = in.markers.defined() && in.markers.size(1) > 0 && (!in.marker_observed.defined() || in.marker_observed.any().item<bool>());
  return {dense, mocap, in.num_observed() >= 2 && !in.times.empty()};
}

}  // namespace

std::vector<int64_t> coarse_frame_selection(int64_t observed, int64_t max_frames) {
  std::vector<int64_t> keep;
  const int64_t count = max_frames >= 2 && observed > max_frames ? max_frames : observed;
  for (int64_t q = 0; q < count; ++q) keep.push_back(count == observed ? q : (q * (observed - 1) + (count - 1) / 2) / (count - 1));
  return keep;
}

CompletionInput subsampled_input(const CompletionInput& in, const std::vector<int64_t>& keep, int64_t max_points, uint64_t seed, bool keep_times) {
  auto pick = [&](const auto& all) {
    std::remove_const_t<std::remove_reference_t<decltype(all)>> out;
    if (!all.empty())
      for (auto f : keep) out.push_back(all[static_cast<size_t>(f)]);
    return out;
  };
  const auto rows = torch::tensor(keep, torch::kLong);
  CompletionInput sub;
  sub.frames = pick(in.frames);
  sub.at_times = in.at_times;
  if (keep_times || in.at_times) sub.times = pick(in.times);
  if (in.at_times && in.times.size() >= 2) sub.recording_duration = recording_duration_of(in);
  if (in.markers.defined()) sub.markers = in.markers.index_select(0, rows.to(in.markers.device()));
  if (in.marker_observed.defined()) sub.marker_observed = in.marker_observed.index_select(0, rows.to(in.marker_observed.device()));
  sub.marker_vertices = in.marker_vertices;
  sub.initial_betas = in.initial_betas;
  sub.candidates = in.candidates;
  auto gen = at::detail::createCPUGenerator(seed);
  for (const auto& scan : pick(in.scans)) {
    if (scan.size(0) <= max_points) {
      sub.scans.push_back(scan);
      continue;
    }
    auto keep = torch::randperm(scan.size(0), gen, torch::TensorOptions().dtype(torch::kLong)).narrow(0, 0, max_points);
    sub.scans.push_back(scan.index_select(0, keep.to(scan.device())));
  }
  return sub;
}

torch::Tensor offsets_from_first(const std::vector<double>& times, const torch::TensorOptions& fopt) {
  auto t = torch::tensor(times, torch::kDouble);
  return (t - t[0]).to(fopt);
}

// A frame subset that would lose a term (e.g. the few frames with scan points) gives way to every
// frame: both stages must have the same terms.
std::optional<CompletionInput> coarse_input_of(const CompletionInput& in, const CompletionOptions& o) {
  const int64_t max_points = o.coarse_points > 0 ? o.coarse_points : std::numeric_limits<int64_t>::max();
  const bool fewer_points = std::any_of(in.scans.begin(), in.scans.end(), [&](const torch::Tensor& scan) { return scan.size(0) > max_points; });
  const auto every_frame = coarse_frame_selection(in.num_observed(), 0);
  const auto frames = coarse_frame_selection(in.num_observed(), o.coarse_frames);
  if (frames.size() < every_frame.size()) {
    auto sub = subsampled_input(in, frames, max_points, o.seed, /*keep_times=*/true);
    if (observed_terms(sub) == observed_terms(in)) return sub;
  }
  if (!fewer_points) return std::nullopt;
  return subsampled_input(in, every_frame, max_points, o.seed, /*keep_times=*/true);
}

}  // namespace motionspace::completion_detail
