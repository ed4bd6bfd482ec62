#pragma once
/// @file completion.h
/// Motion completion from sparse 4D input (Section 5.1, Eq. 5–6): find the latent motion z and the
/// body shape β whose decoded anchor meshes F(D(z, β), β) best explain the observations at the
/// observed anchors i ∈ I,
///
///   L = ω_dense·Σᵢ Chamfer(Mᵢ, Sᵢ) + ω_mocap·Σᵢ Σₖ ‖Mᵢ[vₖ] − mᵢₖ‖² + ω_time·Σᵢ (τ̂ᵢ − τᵢ)²,
///
/// with the weights adapted by GradNorm on z as in training (`train/gradnorm.h`) and zero for a
/// missing term. Beyond the paper, one global rigid transform (rotation about the vertical,
/// as the model's motions are canonicalised, plus a translation) is optimised too, so the input
/// need not be pre-aligned; a weak prior keeps z and β where the decoder has seen data. Starts
/// from z = 0 and from a few random restarts; the lowest final loss wins.
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/model/cvae.h"

namespace motionspace {

/// Options of `complete_motion`.
struct CompletionOptions {
  int iterations = 300;          ///< Adam steps per start
  double lr = 0.03;              ///< learning rate of z, β and the rigid transform
  int restarts = 2;              ///< starts besides z = 0, from z ~ N(0, restart_std² I)
  double restart_std = 0.7;
  bool rigid = true;             ///< optimise the global rotation about +Y and translation
  bool fit_betas = true;         ///< false: β stays at `initial_betas` (or 0)
  bool adaptive_weights = true;  ///< GradNorm over the present terms; false: ω = 1
  double prior_z = 1e-4;         ///< weight of ‖z‖² / dim z
  double prior_beta = 1e-4;      ///< weight of ‖β‖² / dim β
  uint64_t seed = 0;             ///< restarts
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// The observations, one entry per observed frame f (anchor index frames[f]).
struct CompletionInput {
  std::vector<int64_t> frames;           ///< I, strictly increasing anchor indices in [0, N)
  std::vector<torch::Tensor> scans;      ///< [P_f,3] per frame (P_f = 0 allowed), or empty: no dense term
  torch::Tensor markers;                 ///< [F,K,3] or undefined: no marker term
  torch::Tensor marker_observed;         ///< [F,K] bool (undefined = all observed)
  torch::Tensor marker_vertices;         ///< [K] int64 body vertex of each marker
  std::vector<double> times;             ///< τ per frame (s), or empty: no time term
  torch::Tensor initial_betas;           ///< optional [k]
  /// Checks counts, indices and finiteness; throws std::invalid_argument naming what is wrong.
  void validate(int64_t num_anchors, int64_t num_vertices) const;
};

/// Result of a completion (tensors on the CPU).
struct CompletionResult {
  torch::Tensor z;            ///< [Z]
  torch::Tensor betas;        ///< [k]
  double yaw = 0;             ///< rigid rotation about +Y (rad)
  torch::Tensor translation;  ///< [3]
  DecodedMotion motion;       ///< [1,N,…] in the input's frame (the rigid transform folded into the root)
  torch::Tensor vertices;     ///< [N,V,3] completed anchor meshes in the input's frame
  torch::Tensor weights;      ///< [3] final ω_dense, ω_mocap, ω_time (0 for a missing term)
  double loss_dense = 0, loss_mocap = 0, loss_time = 0, loss_total = 0;
  std::vector<double> residual_mm;  ///< per observed frame: mean scan→mesh distance and marker error (mm)
  int iterations = 0, starts = 0, best_start = 0;
  double seconds = 0, search_seconds = 0;  ///< total, and the part spent in nearest-neighbour search
  double step_seconds = 0;                 ///< mean time of one optimisation step
  std::string brief_report() const;
};

/// Completes a motion. @param[in] model the trained motion space @param[in] body its body model
CompletionResult complete_motion(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& input, const CompletionOptions& options = {});

/// Folds a rigid transform (yaw about +Y through the origin, then translation) into a motion: the
/// root rotations turn and Γ moves so that F(χ', β) = R·F(χ, β) + t. theta [B,N,J,6], gamma [B,N,3], betas [B,k].
DecodedMotion apply_rigid(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const torch::Tensor& yaw,
                          const torch::Tensor& translation);

}  // namespace motionspace
