#pragma once
/// @file foot_terms.h
/// The optional phase-2 terms on the feet of decoded motions (`TrainConfig::contact_weight`,
/// `skate_weight`, `stance_weight`), beyond the paper's loss: the first two act on decodes of
/// latents mixed between training motions, where samples and interpolations are decoded, the
/// third on the reconstructions of the training motions, with the contacts of their data
/// (docs/plausibility.md).
#include <torch/types.h>

namespace motionspace {

/// The foot-contact term of decoded motions (`TrainConfig::contact_weight`): Σ over the ankle and
/// foot joints (SMPL 7, 8, 10, 11) of ∫ w·‖v_xz‖² dt over the anchors, averaged over the batch, with
/// v a joint's horizontal velocity between anchors and w = exp(−(h_ankle + h_foot) / 1 cm) of its
/// foot, h a joint's height above its lowest in the motion: a foot is down when its ankle and toe
/// both are (a swing foot's toe passes within a centimetre or two of the floor, its ankle does not).
/// w and dt are held fixed, so the term makes feet that are down stand still and never lifts them.
/// @param[in] joints [B,N,J,3] @param[in] tau [B,N] @param[in] foot_joints [4] (left/right ankle, left/right foot)
torch::Tensor foot_contact_loss(const torch::Tensor& joints, const torch::Tensor& tau, const torch::Tensor& foot_joints);

/// The stance term of reconstructions (`TrainConfig::stance_weight`): their foot surface held
/// still where the training motion's is on the floor. Σ over anchor steps of the mean over foot
/// vertices of w·‖Δx_xz‖²/Δτ, averaged over the batch, with Δx a reconstructed vertex's horizontal
/// step and w = exp(−h/1 cm), h the higher of the step's two heights of the *data's* vertex above
/// the data motion's lowest foot vertex: contact comes from the data (no gradient), so a stance
/// foot that slides is pulled still and a swing foot is left alone.
/// @param[in] feet [B,N,K,3] reconstructed foot vertices @param[in] data_feet [B,N,K,3] the training motions'
/// @param[in] tau [B,N]
torch::Tensor foot_stance_loss(const torch::Tensor& feet, const torch::Tensor& data_feet, const torch::Tensor& tau);

/// The foot-skate term of decoded motions (`TrainConfig::skate_weight`), GMD's skating ratio made
/// smooth: Σ over the foot joints (SMPL 10, 11) of ∫ s·relu(v − 0.5 m/s)² dt over the anchors,
/// averaged over the batch, with v a foot's horizontal speed between anchors and
/// s = sigmoid((5 cm − h) / 1 cm), h the higher of the step's two heights of the foot above the
/// motion's lowest joint (GMD's contact test and speed threshold, docs/plausibility.md). Unlike the
/// contact term, h keeps its gradient: a fast foot near the floor may lift as well as slow down,
/// which is what a swing foot that shuffles between two gaits should do.
/// @param[in] joints [B,N,J,3] @param[in] tau [B,N] @param[in] foot_joints [4] (left/right ankle, left/right foot)
torch::Tensor foot_skate_loss(const torch::Tensor& joints, const torch::Tensor& tau, const torch::Tensor& foot_joints);

}  // namespace motionspace
