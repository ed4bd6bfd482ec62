#pragma once
/// @file completion_problem.h
/// Private to `complete_motion` (src/complete/): the objective of one completion, the state of one
/// start's descent, and the steps that `completion.cpp` chains — the descents
/// (completion_descent.cpp), the starts (completion_starts.cpp) and the coarse stage's input
/// (coarse_to_fine.cpp).
#include <torch/types.h>

#include <array>
#include <chrono>
#include <optional>
#include <vector>

#include "motionspace/complete/completion.h"

namespace motionspace::completion_detail {

using Clock = std::chrono::steady_clock;
/// Seconds since `t0`.
double since(Clock::time_point t0);

/// A recording's duration (s, `CompletionInput::recording_duration`): given, or its span plus
/// one mean frame interval, since it covers the motion. Needs two or more times.
double recording_duration_of(const CompletionInput& input);

/// The objective of one completion (Eq. 5–6): the decoder, the body, and the observations at
/// the observed anchors I.
struct CompletionProblem {
  const MotionDecoder& decoder;
  BodyModelImpl& body;
  ObservationTerms& obs;
  const CompletionOptions& options;
  torch::Tensor I;                   ///< [F] observed anchors (empty with `at_times`)
  std::vector<CompletionTerm> terms; ///< the present terms, in the order `data_terms` returns them
  torch::TensorOptions fopt;
  torch::Tensor sample_times;  ///< [F] with `at_times`: the observations' times from the first (s); else undefined

  /// The body posed at the observed frames [F,V,3] for a decoded motion χ [1,N,…].
  torch::Tensor observed_meshes(const DecodedMotion& m, const torch::Tensor& beta) const;
  /// The decoded motion in the input's frame and its meshes at the observed frames [F,V,3].
  std::pair<DecodedMotion, torch::Tensor> meshes_at(const torch::Tensor& z, const torch::Tensor& beta, const torch::Tensor& yaw,
                                                   const torch::Tensor& trans) const;
  /// The present terms of Eq. 6, in the order of `terms`.
  std::vector<torch::Tensor> data_terms(const DecodedMotion& m, const torch::Tensor& M) const;
  /// The weak prior that keeps z and β where the decoder has seen data.
  torch::Tensor prior(const torch::Tensor& z, const torch::Tensor& beta) const;
  /// The translation that puts the decoded meshes' centroid (turned by `yaw` [1]) on the observations' (zero without rigid).
  torch::Tensor centred_translation(const torch::Tensor& z, const torch::Tensor& beta, const torch::Tensor& yaw) const;
};

/// The present terms of `obs`, in the order `CompletionProblem::data_terms` returns them.
std::vector<CompletionTerm> present_terms(const ObservationTerms& obs);

/// Σ of the terms (at least one).
torch::Tensor sum_of(const std::vector<torch::Tensor>& terms);

/// The variables of one start and what its descent ended with.
struct StartState {
  torch::Tensor z, beta, yaw, trans;                ///< [1,Z], [1,k], [1], [3]
  std::array<double, kCompletionTerms> terms = {};  ///< final data terms by `CompletionTerm`, 0 where absent
  torch::Tensor weights;                            ///< [present terms] final weights
  int steps = 0;
  double step_seconds = 0;  ///< summed
  /// L-BFGS' fixed scaling, from the data terms where the start's descent began (kept across the
  /// coarse and fine stages, so the prior's share does not grow as the data terms shrink).
  std::vector<torch::Tensor> term_scale;  ///< 1 / L_q(0)
  torch::Tensor prior_scale;              ///< (number of terms) / Σ_q L_q(0)
};

/// Where a descent starts: a code and a rotation about +Y (the translation is centred on the data).
struct StartGuess {
  torch::Tensor z;    ///< [1,Z]
  torch::Tensor yaw;  ///< [1]
};

/// Adam on z, β and the rigid transform, the terms weighted by GradNorm on z (Section 5.1):
/// steps [first, first + count) of the `iterations` of the learning-rate schedule.
void descend_adam(const CompletionProblem& pb, StartState& s, int first, int count);

/// L-BFGS with a strong-Wolfe line search on the terms scaled by their values at the start (so
/// that every present term starts at 1 and their units do not matter), weights then fixed.
void descend_lbfgs(const CompletionProblem& pb, StartState& s, int evaluations);

/// The starts: the restarts + 1 lowest by their data terms of z = 0, the candidates and the start
/// from the observations; without candidates z = 0, the start from the observations and random draws.
/// @param[in] input the observations `pb` was made from @param[in] beta0 [1,k] the starting shape
std::vector<StartGuess> choose_starts(const CompletionProblem& pb, const CompletionInput& input, const torch::Tensor& beta0);

/// Which observed frames a subset keeps: all, or `max_frames` (≥ 2) spread evenly over them, the
/// first and last included.
std::vector<int64_t> coarse_frame_selection(int64_t observed, int64_t max_frames);

/// The observations at the observed frames `keep` (indices into them), through at most
/// `max_points` random points per scan, with the markers (and the times if asked).
CompletionInput subsampled_input(const CompletionInput& input, const std::vector<int64_t>& keep, int64_t max_points, uint64_t seed,
                                 bool keep_times);

/// The coarse stage's observations (`CompletionOptions::coarse_frames`, `coarse_points`), or
/// none where they would be the input itself.
std::optional<CompletionInput> coarse_input_of(const CompletionInput& input, const CompletionOptions& options);

/// Times from the first [F] (s), computed in double.
torch::Tensor offsets_from_first(const std::vector<double>& times, const torch::TensorOptions& fopt);

}  // namespace motionspace::completion_detail
