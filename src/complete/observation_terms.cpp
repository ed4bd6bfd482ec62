// The data terms of Eq. 6 on the device: Chamfer to the scans, marker distances, timestamps.
#include "motionspace/complete/completion.h"

#include <algorithm>
#include <limits>

#include "completion_problem.h"
#include "motionspace/complete/chamfer.h"

namespace motionspace {

ObservationTerms::ObservationTerms(const CompletionInput& in, torch::Device dev, bool coverage_weighted) : coverage_weighted_(coverage_weighted) {
  const auto fopt = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  const int64_t F = in.num_observed();
  std::vector<torch::Tensor> pts;
  for (const auto& s : in.scans) {
    scans_.emplace_back(s.to(fopt));  // on the device: no copies in the loop
    if (s.size(0) > 0) ++dense_frames_, pts.push_back(scans_.back().points());
    max_points_ = std::max(max_points_, s.size(0));
  }
  if (in.markers.defined() && in.markers.size(1) > 0) {
    auto seen = (in.marker_observed.defined() ? in.marker_observed : torch::ones({F, in.markers.size(1)}, torch::kBool)).to(dev);
    if (seen.any().item<bool>()) {
      // Missing markers may hold NaN: zero them so that 0·NaN cannot reach the gradient.
      markers_ = torch::where(seen.unsqueeze(-1), in.markers.to(fopt), torch::zeros({}, fopt));
      seen_ = seen.to(torch::kFloat);
      vids_ = in.marker_vertices.to(dev);
      if (pts.empty()) pts.push_back(markers_.reshape({-1, 3}).index({seen.reshape({-1})}));
    }
  }
  if (F >= 2 && !in.times.empty()) {
    times_ = torch::tensor(in.times, torch::kDouble).to(fopt);
    times_ = times_ - times_[0];  // offsets from the first observed frame (the clock's origin is unknown)
    // A recording spans the motion: its duration is the last offset plus one mean frame interval.
    if (in.at_times) times_ = torch::full({1}, completion_detail::recording_duration_of(in), fopt), recording_ = true;
  }
  if (!pts.empty()) centroid_ = torch::cat(pts).mean(0);
}

torch::Tensor ObservationTerms::dense(const torch::Tensor& M) {
  TORCH_CHECK(M.dim() == 3 && M.size(0) == static_cast<int64_t>(scans_.size()), "ObservationTerms::dense: expected [", scans_.size(),
              ",V,3], got ", M.sizes());
  if (!subset_chosen_) {
    subset_chosen_ = true;
    const int64_t V = M.size(1), count = std::max(kMinMeshToScanVertices, 2 * max_points_);
    if (coverage_weighted_ && count < V) {
      auto gen = at::detail::createCPUGenerator(0);
      mesh_subset_ = std::get<0>(torch::randperm(V, gen, torch::TensorOptions().dtype(torch::kLong)).narrow(0, 0, count).sort()).to(M.device());
    }
  }
  return chamfer_frames(M, scans_, &search_seconds, coverage_weighted_, mesh_subset_).sum() / static_cast<double>(std::max<int64_t>(dense_frames_, 1));
}

torch::Tensor ObservationTerms::mocap(const torch::Tensor& M) const {
  auto Mv = M.index_select(1, vids_);  // [F,K,3]
  return ((Mv - markers_).pow(2).sum(-1) * seen_).sum() / seen_.sum();
}

torch::Tensor ObservationTerms::time(const torch::Tensor& tau) const {
  if (recording_) return (tau[-1] - tau[0] - times_[0]).pow(2);
  return (tau - tau[0] - times_).pow(2).mean();
}

std::vector<double> ObservationTerms::residual_mm(const torch::Tensor& M) const {
  torch::NoGradGuard no_grad;
  std::vector<double> out;
  for (int64_t f = 0; f < M.size(0); ++f) {
    double sum = 0;
    int n = 0;
    if (!scans_.empty() && scans_[static_cast<size_t>(f)].size() > 0) {
      const auto& P = scans_[static_cast<size_t>(f)].points();
      const auto Mi = M[f].to(P.device());
      sum += (P - Mi.index_select(0, nearest_neighbors(Mi, P))).norm(2, 1).mean().item<double>();
      ++n;
    }
    if (has_mocap() && seen_[f].sum().item<double>() > 0) {
      auto d = (M[f].to(markers_.device()).index_select(0, vids_) - markers_[f]).norm(2, 1);
      sum += (d * seen_[f]).sum().item<double>() / seen_[f].sum().item<double>();
      ++n;
    }
    out.push_back(n > 0 ? 1000.0 * sum / n : std::numeric_limits<double>::quiet_NaN());
  }
  return out;
}

}  // namespace motionspace
