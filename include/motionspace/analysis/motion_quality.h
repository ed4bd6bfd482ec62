#pragma once
/// @file motion_quality.h
/// Physical plausibility of anchored motions, the measures the interpolation study of Section 4.3
/// reports per k (the paper judges its Fig. 4 by eye; these put numbers on "foot skating",
/// "duration", and on what a viewer also sees: feet through the floor and jitter).
///
/// All measures work on the anchor meshes with their timestamps τ, so they compare motions of
/// different durations fairly:
///  * duration τₙ (s);
///  * foot skating: at each anchor the lowest vertex of the feet (skinned mostly by the ankles and
///    toes) is the contact point of the supporting foot; where it is within `contact_height` of
///    the ground at this anchor and the next, its horizontal speed between them is slip. Mean over
///    such steps (cm/s): 0 for a planted or rolling foot; the swing foot never counts;
///  * ground penetration: per anchor the depth of the lowest vertex below the ground, mean over
///    anchors and maximum (mm);
///  * jerk: ‖d³x/dt³‖ of the posed joints by divided differences on the non-uniform τ, mean over
///    joints and anchors (m/s³).
#include <torch/types.h>

#include "motionspace/body/body_model.h"
#include "motionspace/model/cvae.h"

namespace motionspace {

/// Options of `motion_quality`.
struct MotionQualityOptions {
  double ground_y = 0.0;         ///< ground height (m); see `estimate_ground`
  double contact_height = 0.03;  ///< a foot vertex touches the ground within this height above it (m)
  /// Throws std::invalid_argument on a non-finite ground or a non-positive contact height.
  void validate() const;
};

/// Per-motion measures, all [B] on the CPU (float64).
struct MotionQuality {
  torch::Tensor duration_s;
  torch::Tensor skating_cm_s;       ///< mean horizontal foot speed in contact (0 when nothing touches)
  torch::Tensor contact_fraction;   ///< share of anchor steps with ground contact
  torch::Tensor penetration_mm;     ///< mean over anchors
  torch::Tensor penetration_max_mm; ///< worst anchor
  torch::Tensor jerk_m_s3;
};

/// Ground height of real motions: the 10th percentile over anchors of the lowest vertex, so the
/// few frames a fit puts a little low do not move the floor. @param[in] vertices [B,N,V,3] @return metres
double estimate_ground(const torch::Tensor& vertices);

/// Measures of motions. @param[in] m theta [B,N,J,6], gamma [B,N,3], tau [B,N] @param[in] betas [B,NB]
MotionQuality motion_quality(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const MotionQualityOptions& options = {});

/// Jerk of point trajectories sampled at non-uniform times: third divided differences.
/// @param[in] x [B,N,P,3] @param[in] tau [B,N] increasing, N ≥ 4 @return [B] mean ‖jerk‖ (units/s³)
torch::Tensor mean_jerk(const torch::Tensor& x, const torch::Tensor& tau);

}  // namespace motionspace
