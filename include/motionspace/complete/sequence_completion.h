#pragma once
/// @file sequence_completion.h
/// Completion of a long recording (markers or points over many gait cycles) by a latent sequence
/// (`model/latent_sequence.h`), beyond the paper's one-cycle completion (Section 5.1):
///
///  1. every frame is fitted on its own (`fit_static_frames`), which gives poses without a motion
///     prior;
///  2. those poses are cut into cycles by the DTW search (`encode_sequence`): the boundaries and
///     kinds; each full cycle is then completed alone on its frames (`complete_motion`), which
///     gives the first latents, placements and β;
///  3. every z, the one β and the placements (heading, pelvis x, z per cycle) are then fitted
///     jointly to the observations through the decoded sequence itself (`sequence_frames`: played,
///     placed, drift pinned, blended), with a continuity term on what the blend has to remove at
///     each boundary,
///
///   L = ω_data·(mean marker distance² + Chamfer) + ω_cont·Σ_b (ℓ²·‖Δθ_b‖² + ‖Δγ_b‖² + w²·(ℓ²·‖Δω_b‖² + ‖Δv_b‖²)) / B
///       + prior on z and β,
///
/// with Δθ, Δω the per-joint pose and rate differences (mean over joints), Δγ, Δv the root's,
/// ℓ = `kLimbLength` (a rotation counts as the displacement of a limb's end) and w the blend's
/// half-width (a velocity difference counts as the displacement the blend spreads). Adam descends
/// it; the result is the decoded sequence, at the recording's rate.
#include <torch/types.h>

#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/callback.h"
#include "motionspace/complete/completion.h"
#include "motionspace/complete/static_fit.h"
#include "motionspace/model/cvae.h"
#include "motionspace/model/latent_sequence.h"
#include "motionspace/option_table.h"

namespace motionspace {

/// What `complete_sequence` tells its callback every `report_every` steps of the joint fit.
struct SequenceCompletionProgress {
  int iteration = 0, iterations = 0;
  double data_loss = 0;        ///< m², the observation terms
  double continuity_loss = 0;  ///< m², the boundary term (unweighted)
  double seconds = 0;          ///< since the completion began
};
using SequenceCompletionCallback = std::function<CallbackReturn(const SequenceCompletionProgress&)>;

/// Options of `complete_sequence`.
struct SequenceCompletionOptions {
  StaticFitOptions frame_fit;          ///< step 1, the per-frame fit
  /// Step 2, the cut (the DTW search on the per-frame poses). Its threshold is 1.2, not 0.8: the
  /// hips and knees of poses fitted to sparse markers are noisier than a recording's, and at 0.8
  /// the search misses the cycles of short runs (measured in docs/long-motions.md). Its
  /// templates are both feet's: the per-frame poses are nothing the encoder has seen, so their μ
  /// cannot tell which cut the space reconstructs best.
  SequenceEncodingOptions encoding = [] {
    SequenceEncodingOptions o;
    o.cycles.threshold = 1.2;
    o.cut = "both";
    return o;
  }();
  /// Step 2, each full cycle completed alone: the first latents. 100 evaluations: the joint fit
  /// goes on from there (400 against 100: docs/long-motions.md).
  CompletionOptions cycle_completion = [] {
    CompletionOptions o;
    o.iterations = 100;
    return o;
  }();
  SequenceDecodingOptions decoding;    ///< the decoded sequence that step 3 fits (its blend); the output is decoded with it, its stance feet held where it blends
  int iterations = 500;                ///< Adam steps of the joint fit (0: step 2's start as it is)
  double lr = 0.01;                    ///< step size of z (β and the placements: the same, in their units)
  double continuity_weight = 1e-3;     ///< ω_cont (ω_data = 1; docs/long-motions.md)
  double prior_z = 1e-4;               ///< weight of ‖z‖² / dim z per cycle
  double prior_beta = 1e-4;            ///< weight of ‖β‖² / dim β
  bool fit_betas = true;               ///< false: β stays that of the per-frame fit
  bool fit_placement = true;           ///< false: the placements stay those of step 2
  int report_every = 10;               ///< callback period (steps)
  SequenceCompletionCallback callback; ///< none: silent; kStop ends the joint fit with the current values
  const std::atomic<bool>* stop = nullptr;  ///< polled as the callback's kStop (null: never)
  static constexpr double kLimbLength = 0.5;  ///< m, ℓ above
  /// The fields users set (`complete --sequence-*`, `eval sequence-completion`, Python's
  /// `complete_sequence` keywords): the joint fit's, and one of each step's (`frame_iterations`,
  /// `threshold`, `cycle_iterations`, `blend`).
  static const OptionTable<SequenceCompletionOptions>& table();
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// Result of `complete_sequence` (CPU).
struct SequenceCompletionResult {
  LatentSequence sequence;          ///< the fitted latent sequence (recorded placement, the recording's rate)
  RawMotion motion;                 ///< it decoded: one frame per observed frame
  RawMotion frame_fit;              ///< step 1's per-frame poses (no motion prior), the same frames
  std::vector<double> residual_mm;  ///< per frame: mean marker error and scan→mesh distance, averaged (`CompletionResult::residual_mm`)
  double data_loss_start = 0, data_loss = 0;  ///< m², after step 2 and at the end
  double continuity_start = 0, continuity = 0;
  int iterations = 0;
  bool stopped = false;
  double frame_fit_seconds = 0, encoding_seconds = 0, fit_seconds = 0, seconds = 0;
  std::string brief_report() const;
};

/// Completes a recording of many cycles. @param[in] input a recording (`at_times`: one entry per
/// frame, evenly spaced times, markers and/or scans at every frame) @param[in] model eval mode
/// @throws ParseError ("times") when the frames are not evenly spaced, ("frames") when the
/// per-frame fit holds no gait cycle
SequenceCompletionResult complete_sequence(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& input,
                                           const SequenceCompletionOptions& options = {});

/// Each full cycle b_c … b_{c+1} of `sequence` completed alone (`complete_motion` on its frames as
/// a recording): step 2's start, and the baseline a sequence completion is compared with.
/// @param[in] on_cycle called with c and its completion, in order
void complete_each_cycle(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& input, const LatentSequence& sequence,
                         const CompletionOptions& options, const std::function<void(int64_t, const CompletionResult&)>& on_cycle);

/// The meshes of a motion's frames on its own β. @return [T,V,3] CPU
torch::Tensor frame_meshes(BodyModelImpl& body, const RawMotion& motion);

}  // namespace motionspace
