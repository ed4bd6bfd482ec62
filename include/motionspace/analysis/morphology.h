#pragma once
/// @file morphology.h
/// Interaction between morphology and motion (Section 4.4, Fig. 5): for a fixed latent motion z*,
/// how the decoded motion D(z*, β) changes with β, shown on the body's vertices.
///
/// Two views. (1) The spatio-temporal gradient ∂M/∂β_c at the mean shape β̄ (0 for SMPL-style
/// spaces), where M = F(D(z*, β), β̄) are the anchor meshes of the decoded motion on a *fixed* body:
/// only the motion's response to morphology, not the body's change of shape. (2) The decoded
/// motion at β̄ ± 3σ along a component against the body-swap baseline F(D(z*, β̄), β), which keeps the mean body's decoded
/// poses and translations and only swaps the body (per-frame SMPL motion transfer); the per-vertex
/// distance between the two is what the decoder learnt about morphology and motion.
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/model/cvae.h"

namespace motionspace {

/// Options of `morphology_effect`.
struct MorphologyOptions {
  std::vector<int64_t> components = {0, 1};  ///< shape components c (0-based), the paper's first two
  double sigmas = 3.0;                       ///< β = β̄ ± sigmas·σ_c·e_c
  torch::Tensor beta_mean;                   ///< [k] β̄, the mean shape (default zeros: SMPL's convention)
  std::vector<double> beta_std;              ///< σ_c per entry of `components` (default 1: β ~ N(0, I));
                                             ///< for fitted data (e.g. one actor's βs) use the data's spread
                                             ///< so ±3σ stays where the decoder has seen bodies
  double epsilon = 1e-2;                     ///< step of the central difference for ∂M/∂β_c
  /// Throws std::invalid_argument on an empty or negative component list or non-positive steps.
  void validate() const;
};

/// Results for one shape component c.
struct MorphologyComponent {
  int64_t component = 0;
  double sigma = 1.0;           ///< σ_c used
  torch::Tensor gradient;       ///< [N,V] ‖∂M_{i,v}/∂β_c‖ at β = 0 (m per unit β)
  torch::Tensor gradient_local; ///< [N,V] the same without each anchor's mean displacement (the
                                ///< whole body moving, e.g. a longer stride): where the articulation responds
  torch::Tensor gradient_vertex;///< [V] RMS of `gradient_local` over the anchors (the heat map on the body)
  torch::Tensor ours[2];        ///< [N,V,3] F(D(z*, β̄ ∓ 3σ e_c), β̄ ∓ 3σ e_c), index 0 = −, 1 = +
  torch::Tensor tau[2];         ///< [N] their timestamps
  torch::Tensor swap[2];        ///< [N,V,3] body-swap baseline F(D(z*, β̄), β̄ ∓ 3σ e_c)
  torch::Tensor distance[2];    ///< [N,V] ‖ours − swap‖ (m)
  double distance_max_mm[2] = {0, 0}, distance_mean_mm[2] = {0, 0};
};

/// Result of `morphology_effect` (tensors on the CPU).
struct MorphologyEffect {
  torch::Tensor tau0;           ///< [N] timestamps of D(z*, β̄)
  torch::Tensor mesh0;          ///< [N,V,3] F(D(z*, β̄), β̄)
  std::vector<MorphologyComponent> components;
  std::string brief_report() const;
};

/// Evaluates both views for every component. @param[in] z [Z] the fixed latent motion z*
MorphologyEffect morphology_effect(CvaeImpl& model, BodyModelImpl& body, const torch::Tensor& z, const MorphologyOptions& options = {});

/// Mean of a per-vertex quantity over the vertices of body parts (by the joint that skins each
/// vertex most), e.g. to say where the gradient is largest. @param[in] per_vertex [V]
/// @param[in] weights [V,J] @param[in] joints the part's joints @return the mean (NaN if no vertex)
double part_mean(const torch::Tensor& per_vertex, const torch::Tensor& weights, const std::vector<int64_t>& joints);

}  // namespace motionspace
