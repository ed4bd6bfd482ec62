#pragma once
/// @file static_fit.h
/// The per-frame static baseline of the completion benchmark (the role [44] plays in Table 1):
/// the body model is fitted to each observed frame on its own — pose θᵢ, translation γᵢ and shape
/// βᵢ per frame, no motion prior — by minimising the same data terms as the completion (Eq. 6
/// without the time term, which a static fit cannot use). It needs an observation at every frame
/// it returns, so it applies to spatial completion only.
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/complete/completion.h"

namespace motionspace {

/// Options of `fit_static_frames`.
struct StaticFitOptions {
  int iterations = 300;      ///< Adam steps (all frames at once; they do not interact)
  double lr = 0.03;          ///< learning rate of θ, γ, β
  int64_t num_betas = 8;     ///< k shape components fitted per frame (at most the body's)
  double prior_pose = 1e-3;  ///< weight of the mean squared 6D deviation from the start pose
  double prior_beta = 1e-4;  ///< weight of ‖β‖² / k
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// Result of a static fit (tensors on the CPU), one entry per observed frame.
struct StaticFitResult {
  torch::Tensor theta;     ///< [F,J,6]
  torch::Tensor gamma;     ///< [F,3]
  torch::Tensor betas;     ///< [F,k]
  torch::Tensor vertices;  ///< [F,V,3] the fitted meshes
  double loss_dense = 0, loss_mocap = 0;  ///< final data terms (m²)
  std::vector<double> residual_mm;        ///< per frame, as `CompletionResult::residual_mm`
  int iterations = 0;
  double seconds = 0, search_seconds = 0;
  std::string brief_report() const;
};

/// Where a static fit starts, per observed frame (all on the body's device).
struct StaticFitStart {
  torch::Tensor theta;  ///< [F,J,6]
  torch::Tensor gamma;  ///< [F,3]
  torch::Tensor betas;  ///< [F,k'] (k' ≤ the fit's k, zero-padded), or undefined: the mean shape
};

/// Fits the body to every observed frame of `input` independently (batched over frames). Starts
/// from `start` when given (e.g. a motion space's guess, refined frame by frame), else from the
/// rest pose facing the model's canonical direction, translated onto each frame's observations.
/// @throws std::invalid_argument when a frame has neither points nor a marker
StaticFitResult fit_static_frames(BodyModelImpl& body, const CompletionInput& input, const StaticFitOptions& options = {},
                                  const StaticFitStart& start = {});

}  // namespace motionspace
