// The objective of one completion (Eq. 5–6), shared by its descents and its starts.
#include "completion_problem.h"

#include "motionspace/geometry/rotation.h"
#include "motionspace/motion/motion.h"

namespace motionspace::completion_detail {

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

double recording_duration_of(const CompletionInput& in) {
  if (in.recording_duration > 0) return in.recording_duration;
  const auto F = static_cast<double>(in.times.size());
  return (in.times.back() - in.times.front()) * F / (F - 1);
}

torch::Tensor CompletionProblem::observed_meshes(const DecodedMotion& m, const torch::Tensor& beta) const {
  if (!sample_times.defined()) return anchor_meshes(body, m.theta.index_select(1, I), m.gamma.index_select(1, I), beta)[0];
  // A recording: the motion between its anchors at the decoded times τ̂ (differentiable in τ̂),
  // its clock starting at the first anchor.
  auto [R, gamma] = interpolate_anchors(rotation_6d_to_matrix(m.theta[0]), m.gamma[0], m.tau[0], sample_times + m.tau[0][0]);
  return anchor_meshes(body, matrix_to_rotation_6d(R).unsqueeze(0), gamma.unsqueeze(0), beta)[0];
}

std::pair<DecodedMotion, torch::Tensor> CompletionProblem::meshes_at(const torch::Tensor& z, const torch::Tensor& beta, const torch::Tensor& yaw,
                                                                     const torch::Tensor& trans) const {
  auto m = apply_rigid(body, decoder.decode(z, beta), beta, yaw, trans);
  return {m, observed_meshes(m, beta)};
}

std::vector<torch::Tensor> CompletionProblem::data_terms(const DecodedMotion& m, const torch::Tensor& M) const {
  std::vector<torch::Tensor> losses;
  if (obs.has_dense()) losses.push_back(obs.dense(M));
  if (obs.has_mocap()) losses.push_back(obs.mocap(M));
  if (obs.has_time()) losses.push_back(obs.time(sample_times.defined() ? m.tau[0] : m.tau[0].index_select(0, I)));
  return losses;
}

torch::Tensor CompletionProblem::prior(const torch::Tensor& z, const torch::Tensor& beta) const {
  auto p = options.prior_z * z.pow(2).mean();
  return options.fit_betas ? p + options.prior_beta * beta.pow(2).mean() : p;
}

torch::Tensor CompletionProblem::centred_translation(const torch::Tensor& z, const torch::Tensor& beta, const torch::Tensor& yaw) const {
  auto trans = torch::zeros({3}, fopt);
  if (!options.rigid || !obs.centroid().defined()) return trans;
  torch::NoGradGuard ng;
  return obs.centroid() - meshes_at(z, beta, yaw, trans).second.reshape({-1, 3}).mean(0);
}

std::vector<CompletionTerm> present_terms(const ObservationTerms& obs) {
  std::vector<CompletionTerm> terms;
  if (obs.has_dense()) terms.push_back(CompletionTerm::kDense);
  if (obs.has_mocap()) terms.push_back(CompletionTerm::kMarkers);
  if (obs.has_time()) terms.push_back(CompletionTerm::kTime);
  return terms;
}

torch::Tensor sum_of(const std::vector<torch::Tensor>& terms) {
  auto s = terms[0];
  for (size_t q = 1; q < terms.size(); ++q) s = s + terms[q];
  return s;
}

}  // namespace motionspace::completion_detail
