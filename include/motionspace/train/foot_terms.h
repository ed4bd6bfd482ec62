#pragma once
/// @file foot_terms.h
/// The optional phase-2 terms on the feet of decoded motions (`TrainConfig::contact_weight`,
/// `skate_weight`), beyond the paper's loss: both act on decodes of latents mixed between training
/// motions, where samples and interpolations are decoded (docs/plausibility.md).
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
