#pragma once
/// @file foot_planting.h
/// Foot planting: a decoded motion's root translation and legs re-fitted so that the feet that
/// carry the body do not slide, applied after decoding. The timestamps and all joints but the
/// hips, knees and ankles are kept.
///
/// Two stages, each the least-squares solution of a banded problem per motion (LAPACK's dpbsv),
/// written as integrals over time so that their time scales mean the same at any spacing of the
/// anchors (100 per cycle, or a recording's frames). A correction that changes its rate at once,
/// when a foot lands or lifts, is a hitch a viewer sees: each stage weighs T² ∫ ẍ² dt of its
/// correction x (T⁴ for the heights) against holding the feet.
///  1. The root. At every anchor the lowest foot vertex (`foot_vertex_ids`) is the contact point
///     when it is within `contact_height` of the motion's floor (the given one, or its own: the
///     10th percentile of that vertex's height over the anchors). Vertically the contact point is
///     put on the floor where it touches, the decode kept elsewhere (`free_weight`); horizontally,
///     over a step whose two anchors touch after that correction, the contact vertex keeps its
///     ground position (rolling contact: the next anchor's contact vertex takes over), over other
///     steps (flight, a foot leaving or landing) the decoded step is kept (with the same weight);
///     the first anchor is held, or with `follow_seconds` > 0 the whole decoded path with weight
///     1/follow² (a motion whose path is known, such as a recording's, then keeps it, and the legs
///     take what the root may not). T = `height_seconds` for the height, `root_seconds` for the
///     ground plane.
///  2. The legs (`legs`). What the smooth root leaves of each foot's horizontal sliding: over the
///     foot's own stance steps (both anchors within `contact_height` of the floor, slower than
///     `stance_speed`) its contact vertex held in place, elsewhere the correction released to zero
///     within about `foot_release_seconds`, T = `foot_seconds`; then two-bone inverse kinematics
///     moves the ankle by that correction (hip, knee and ankle rotations; the foot keeps its world
///     orientation, the knee its bending plane). Heights stay the root's: a leg that also pulled
///     its foot down to the floor would pop at every landing.
/// `root_seconds` = `height_seconds` = 0 and `legs` = false is the hard rule the synthetic
/// generator builds its root path with (synthetic_locomotion.h): held steps, decoded steps,
/// nothing in between.
///
/// A post-process, not part of the paper's model: it removes most stance-foot sliding and floating
/// or sinking at contact whatever the latent; it leaves the swing foot and the upper body to the
/// decode, and a decode whose legs never touch the ground as it is. docs/plausibility.md measures it.
#include <torch/types.h>

#include <limits>

#include "motionspace/motion/motion.h"

namespace motionspace {

class BodyModelImpl;

/// Options of `plant_feet`.
struct FootPlantingOptions {
  double contact_height = 0.03;  ///< m: a lowest foot vertex this close to the motion's floor carries the body
  double floor_y = std::numeric_limits<double>::quiet_NaN();  ///< m: where contact vertices are put; NaN = each motion's own floor
  double root_seconds = 0.1;           ///< s: time scale T of the root's horizontal correction (0: it may change its rate at once)
  double height_seconds = 0.05;        ///< s: the same for its height (longer lets feet sink between contacts)
  double follow_seconds = 0.0;         ///< s: > 0 ties the root to the decoded path beyond this time scale; 0: only its start
  double free_weight = 0.01;           ///< weight of the decode where nothing is held (heights off contact, a foot within its stance), against a contact's 1
  bool legs = true;                    ///< stage 2: the residual sliding taken up by the legs; false: the root alone
  double foot_seconds = 0.005;         ///< s: time scale T of each foot's correction
  double foot_release_seconds = 0.1;   ///< s: off its stance a foot's correction returns to zero within about this
  double stance_speed = 1.0;           ///< m/s: a foot sliding faster than this swings and is not held
  /// Throws std::invalid_argument on a non-positive contact height, an infinite floor, a negative
  /// or infinite time scale, a non-positive free weight, release time or stance speed.
  void validate() const;
};

/// The planted root translation from root-relative foot vertices: stage 1 of `plant_feet`.
/// @param[in] feet  [B,N,K,3] foot vertices posed with zero root translation
/// @param[in] gamma [B,N,3] decoded root translation
/// @param[in] tau   [B,N] anchor timestamps (s), increasing
/// @return gamma' [B,N,3], γ'₁ = γ₁ horizontally (without `follow_seconds`)
torch::Tensor planted_translation(const torch::Tensor& feet, const torch::Tensor& gamma, const torch::Tensor& tau,
                                  const FootPlantingOptions& options = {});

/// Plants the feet of B decoded motions (see the file comment).
/// @param[in] m theta [B,N,J,6], gamma [B,N,3], tau [B,N] @param[in] betas [B,NB]
/// @return the same motions with their legs' rotations (when `legs`) and root translation planted
DecodedMotion plant_feet(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const FootPlantingOptions& options = {});

/// Plants the feet of a motion frame by frame (a whole recording or a decoded sequence: its frames
/// are the anchors, at t/fps); the legs' rotations and the translation change, nothing else.
RawMotion plant_feet(BodyModelImpl& body, const RawMotion& m, const FootPlantingOptions& options = {});

/// Stage 2 of `plant_feet` alone, within a window of steps: over each step of `window` on which
/// a foot stands (both anchors within `contact_height` of the floor, slower than `stance_speed`)
/// its contact vertex is held in place. Over the rest of a stance that reaches into the window the
/// correction stays constant (the foot moves as decoded, shifted), at the level its releases need
/// least, and while the foot swings it is released (`foot_release_seconds`); the legs take it
/// (two-bone IK), smoothed over `foot_seconds`. The root, its path and every other joint are kept,
/// and a leg keeps its rotations exactly wherever its correction stays under a micrometre. The
/// root's options (`root_seconds`, `height_seconds`, `follow_seconds`, `free_weight` but for the
/// stance, `legs`) do not apply. For a change made to part of a motion, such as a latent
/// sequence's blend across its cycle boundaries (latent_sequence.h), whose feet slide only there.
/// @param[in] m any number T of frames (fewer than two are returned as they are)
/// @param[in] window [T−1] bool, one per step @return `m` with its hips, knees and ankles re-bent
RawMotion hold_stance_feet(BodyModelImpl& body, const RawMotion& m, const torch::Tensor& window, const FootPlantingOptions& options = {});

}  // namespace motionspace
