// Where a completion's descents start: z = 0, the candidates, the observations' own encoding
// and random draws, ranked by the objective.
#include "completion_problem.h"

#include <algorithm>

#include "motionspace/complete/static_fit.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/motion/motion.h"

namespace motionspace::completion_detail {
namespace {

/// Whether every observed frame has scan points or an observed marker (what a per-frame fit needs).
bool every_frame_observed(const CompletionInput& in) {
  for (size_t f = 0; f < in.frames.size(); ++f) {
    const bool points = !in.scans.empty() && in.scans[f].size(0) > 0;
    const bool marker = in.markers.defined() && in.markers.size(1) > 0 &&
                        (!in.marker_observed.defined() || in.marker_observed[static_cast<int64_t>(f)].any().item<bool>());
    if (!points && !marker) return false;
  }
  return true;
}

/// The start from the observations (`CompletionOptions::observed_start`): the motion decoded at
/// `z_guess`, placed on the data, refined frame by frame at the observed anchors; the refinement
/// (a rotation per joint, a translation, a time offset) is interpolated over the anchors in
/// between and held beyond the first and last, then the motion is brought to the canonical frame
/// (with `rigid`: its heading becomes the start's yaw) and encoded.
StartGuess observed_start(const CompletionProblem& pb, const CompletionInput& in, const StartGuess& from, const torch::Tensor& beta0) {
  const auto& o = pb.options;
  // 1. The guess in the input's frame (centred), χ̂ [N,…].
  auto trans = pb.centred_translation(from.z, beta0, from.yaw);
  DecodedMotion guess;
  {
    torch::NoGradGuard ng;
    guess = apply_rigid(pb.body, pb.decoder.decode(from.z, beta0), beta0, from.yaw, trans);
  }
  auto R_hat = rotation_6d_to_matrix(guess.theta[0]), gamma_hat = guess.gamma[0], tau_hat = guess.tau[0];  // [N,J,3,3], [N,3], [N]
  // 2. Refine each observed frame on its own, from the guess.
  StaticFitOptions so;
  so.iterations = o.observed_start_iterations;
  so.num_betas = beta0.size(1);
  StaticFitStart start{guess.theta[0].index_select(0, pb.I), gamma_hat.index_select(0, pb.I), beta0.expand({pb.I.size(0), beta0.size(1)})};
  auto fit = fit_static_frames(pb.body, subsampled_input(in, coarse_frame_selection(in.num_observed(), 0), o.observed_start_points, o.seed, /*keep_times=*/false), so, start);
  // 3. The refinement at the observed anchors: ΔR = R·R̂ᵀ per joint, Δγ, and Δτ where times are given.
  const auto I = pb.I;
  auto dR = torch::matmul(rotation_6d_to_matrix(fit.theta.to(pb.fopt)), R_hat.index_select(0, I).transpose(-1, -2));  // [F,J,3,3]
  auto dgamma = fit.gamma.to(pb.fopt) - gamma_hat.index_select(0, I);                                                   // [F,3]
  auto dtau = torch::zeros({I.size(0), 1}, pb.fopt);
  if (pb.obs.has_time()) {
    auto observed = torch::tensor(in.times, torch::kDouble).to(pb.fopt);
    auto decoded = tau_hat.index_select(0, I);
    dtau = ((observed - observed[0]) - (decoded - decoded[0])).unsqueeze(1);
  }
  // 4. Interpolated over the anchor index and applied to the guess.
  const int64_t N = tau_hat.size(0);
  auto [dR_all, d_all] = interpolate_anchors(dR, torch::cat({dgamma, dtau}, 1), I.to(torch::kFloat), torch::arange(N, pb.fopt));
  auto R = torch::matmul(dR_all, R_hat);
  auto gamma = gamma_hat + d_all.narrow(1, 0, 3);
  // 5. Back to the model's frame: without `rigid` the input is in it; with it, canonicalised
  //    (first heading +Z, first pelvis above the origin) and its heading kept as the yaw.
  StartGuess out{torch::Tensor(), torch::zeros({1}, pb.fopt)};
  if (o.rigid) {
    torch::NoGradGuard ng;
    out.yaw = heading_angle(R[0][0]).reshape({1});
    std::tie(R, gamma) = canonicalise(R, gamma, pb.body.rest_joints(beta0)[0][0]);
  }
  DecodedMotion chi{matrix_to_rotation_6d(R).unsqueeze(0), gamma.unsqueeze(0), (tau_hat + d_all.select(1, 3)).unsqueeze(0)};
  torch::NoGradGuard ng;
  out.z = pb.decoder.encode(chi, beta0).to(pb.fopt).reshape({1, -1});
  return out;
}

/// The objective at a start, its translation centred on the observations: the unweighted data
/// terms and the prior (which keeps an encoder's far extrapolations from winning).
double start_score(const CompletionProblem& pb, const StartGuess& g, const torch::Tensor& beta0) {
  torch::NoGradGuard ng;
  auto [m, M] = pb.meshes_at(g.z, beta0, g.yaw, pb.centred_translation(g.z, beta0, g.yaw));
  return (sum_of(pb.data_terms(m, M)) + pb.prior(g.z, beta0)).item<double>();
}

}  // namespace

std::vector<StartGuess> choose_starts(const CompletionProblem& pb, const CompletionInput& in, const torch::Tensor& beta0) {
  const auto& o = pb.options;
  const int64_t Z = pb.decoder.latent_dim;
  auto guess = [&](const torch::Tensor& z) { return StartGuess{z, torch::zeros({1}, pb.fopt)}; };
  std::vector<std::pair<double, StartGuess>> scored;  // (data loss, start)
  auto add = [&](const StartGuess& g) { scored.emplace_back(start_score(pb, g, beta0), g); };
  add(guess(torch::zeros({1, Z}, pb.fopt)));
  if (in.candidates.defined() && in.candidates.size(0) > 0) {
    TORCH_CHECK(in.candidates.dim() == 2 && in.candidates.size(1) == Z, "complete_motion: expected candidates [C,", Z, "], got ", in.candidates.sizes());
    auto C = in.candidates.to(pb.fopt);
    for (int64_t c = 0; c < C.size(0); ++c) add(guess(C.narrow(0, c, 1).clone()));
  }
  auto by_score = [](const auto& a, const auto& b) { return a.first < b.first; };
  std::stable_sort(scored.begin(), scored.end(), by_score);
  if (o.observed_start && !in.at_times && pb.decoder.encode && in.frames.size() >= 2 && every_frame_observed(in)) {
    // The encoder's step from the best start is a good direction whose length an off-data χ can
    // exaggerate: the best of four fractions of it competes.
    const auto from = scored.front().second, observed = observed_start(pb, in, from, beta0);
    for (double alpha : {0.25, 0.5, 0.75, 1.0}) add({from.z + alpha * (observed.z - from.z), from.yaw + alpha * (observed.yaw - from.yaw)});
    std::stable_sort(scored.begin(), scored.end(), by_score);
  }
  // With candidates the restarts + 1 lowest; without, z = 0 and the observed start, then random draws.
  const bool sampled = !in.candidates.defined() || in.candidates.size(0) == 0;
  const size_t keep = sampled ? 2 : static_cast<size_t>(o.restarts) + 1;
  std::vector<StartGuess> starts;
  for (size_t s = 0; s < keep && s < scored.size(); ++s) starts.push_back(scored[s].second);
  if (sampled) {
    auto gen = at::detail::createCPUGenerator(o.seed);
    for (int s = 0; s < o.restarts; ++s) starts.push_back(guess((torch::randn({1, Z}, gen) * o.restart_std).to(pb.fopt)));
  }
  return starts;
}

}  // namespace motionspace::completion_detail
