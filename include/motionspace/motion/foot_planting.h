#pragma once
/// @file foot_planting.h
/// Foot planting: a decoded motion's root translation re-derived so that the foot carrying the
/// body does not slide — the rule the synthetic generator builds its root path with
/// (synthetic_locomotion.h), applied after decoding. The poses and timestamps are kept.
///
/// At every anchor the lowest foot vertex (`foot_vertex_ids`) is the contact point when it is
/// within `contact_height` of the motion's own floor (the 10th percentile of that vertex's height
/// over the anchors). Vertically the contact vertex is put on the floor at those anchors; the
/// offset this needs is interpolated in time across the anchors between them, so the height stays
/// continuous and flight arcs keep their shape. Horizontally, over a step whose two anchors both
/// touch the floor after that correction, the root moves so that the same vertex keeps its ground
/// position (rolling contact: the next anchor's contact vertex takes over without sliding); over
/// any other step (flight, a foot leaving or landing) the decoded step is kept.
///
/// A post-process, not part of the paper's model: it removes stance-foot sliding and floating or
/// sinking at contact by construction, whatever the latent; it does not move the swing foot, and a
/// decode whose legs never touch the ground is left as it is. docs/plausibility.md measures it.
#include <torch/types.h>

#include <limits>

namespace motionspace {

class BodyModelImpl;

/// Options of `plant_feet`.
struct FootPlantingOptions {
  double contact_height = 0.03;  ///< m: a lowest foot vertex this close to the motion's floor carries the body
  double floor_y = std::numeric_limits<double>::quiet_NaN();  ///< m: where contact vertices are put; NaN = each motion's own floor
  /// Throws std::invalid_argument on a non-positive contact height or an infinite floor.
  void validate() const;
};

/// The planted root translation from root-relative foot vertices (the pure part of `plant_feet`).
/// @param[in] feet  [B,N,K,3] foot vertices posed with zero root translation
/// @param[in] gamma [B,N,3] decoded root translation
/// @param[in] tau   [B,N] anchor timestamps (s), increasing
/// @return gamma' [B,N,3], γ'₁ = γ₁ horizontally
torch::Tensor planted_translation(const torch::Tensor& feet, const torch::Tensor& gamma, const torch::Tensor& tau,
                                  const FootPlantingOptions& options = {});

/// Plants the feet of B decoded motions (see the file comment).
/// @param[in] theta [B,N,J,6] @param[in] gamma [B,N,3] @param[in] tau [B,N] @param[in] betas [B,NB]
/// @return gamma' [B,N,3] on gamma's device
torch::Tensor plant_feet(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau,
                         const torch::Tensor& betas, const FootPlantingOptions& options = {});

}  // namespace motionspace
