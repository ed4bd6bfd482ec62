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

#include <string>
#include <utility>
#include <vector>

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
/// @param[in] x [B,N,P,3] @param[in] tau [B,N] increasing, N ≥ 4
/// @param[in] valid optional [B,N] bool: frames past a motion's end (padding) are left out
/// @return [B] mean ‖jerk‖ (units/s³) over the differences whose four frames are valid
torch::Tensor mean_jerk(const torch::Tensor& x, const torch::Tensor& tau, const torch::Tensor& valid = {});

/// Contact slip of the lowest foot vertex (see the file comment) on frames at any times.
/// @param[in] feet [B,T,K,3] foot vertices @param[in] times [B,T] @param[in] valid [B,T] bool
/// @param[in] top contact when below this height (m)
/// @return {mean slip in contact (cm/s) [B], share of valid steps in contact [B]} (float64, CPU)
std::pair<torch::Tensor, torch::Tensor> contact_slip(const torch::Tensor& feet, const torch::Tensor& times, const torch::Tensor& valid, double top);

/// Options of `plausibility`: the thresholds of the measures' sources (docs/plausibility.md).
struct PlausibilityOptions {
  double fps = 30.0;                ///< playback rate of the per-frame measures
  double floor_y = 0.0;             ///< ground height (m); `estimate_floor` from real motions
  double gmd_contact_height = 0.05; ///< GMD: a foot joint within this of the motion's lowest joint is in contact (m)
  double gmd_speed = 0.5;           ///< GMD: a contact foot faster than this skates (m/s)
  int gmd_window = 5;               ///< GMD: frames of the centred moving average of the speed
  double nemf_ankle_height = 0.08;  ///< NeMF: contact height H of the ankle joints (m)
  double nemf_toe_height = 0.04;    ///< NeMF: contact height H of the foot (toe) joints (m)
  double penetration_tolerance = 0.01;  ///< a foot below the floor by more than this penetrates (m)
  double stance_speed = 0.15;       ///< stance: a foot joint slower than this in 3D (m/s)
  double contact_height = 0.03;     ///< contact slip: the lowest foot vertex within this of the floor (m)
  int64_t batch = 64;               ///< motions evaluated at once
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// GMD's skating ratio (`calculate_skating_ratio`) of joints at any times, on the foot joints
/// 10/11: the share of valid frame steps in which a foot within `gmd_contact_height` of the
/// motion's lowest joint (in both frames) moves horizontally faster than `gmd_speed`, as does the
/// centred `gmd_window`-step moving average of its speed. @param[in] joints [B,T,J,3]
/// @param[in] times [B,T] seconds @param[in] valid [B,T] bool @return [B] float64
torch::Tensor gmd_skating_ratio(const torch::Tensor& joints, const torch::Tensor& times, const torch::Tensor& valid, const PlausibilityOptions& options);

/// Per-motion plausibility, all [B] float64 on the CPU.
struct Plausibility {
  torch::Tensor skating_ratio;            ///< GMD: share of frame steps where a contact foot skates
  torch::Tensor foot_skate_cm_per_frame;  ///< NeMF: height-weighted horizontal foot speed (cm per 1/fps frame)
  torch::Tensor penetration_freq;         ///< share of frames with the lowest foot vertex below the floor by > tolerance
  torch::Tensor penetration_mm;           ///< mean depth of the lowest foot vertex below the floor (0 above it)
  torch::Tensor float_mm;                 ///< mean height of the lowest foot vertex above the floor in stance frames
  torch::Tensor jerk;                     ///< mean ‖d³x/dt³‖ of the joints (m/s³)
  torch::Tensor slip_cm_s;                ///< contact slip of the lowest foot vertex (`contact_slip`)
  torch::Tensor contact_fraction;         ///< share of steps whose lowest foot vertex is in contact
  /// Every measure with its metrics.json key, in the order above.
  static const std::vector<std::pair<std::string, torch::Tensor Plausibility::*>>& fields();
  /// Means over motions, by the metrics.json keys above.
  std::vector<std::pair<std::string, double>> means() const;
};

/// Both samplings of the same motions.
struct PlausibilityReport {
  Plausibility playback;  ///< on the motions played back at `fps` (what a viewer shows)
  Plausibility anchors;   ///< on the anchors at their timestamps τ (what the model outputs)
};

/// The plausibility measures of motions (docs/plausibility.md has each definition and its source).
/// @param[in] m theta [B,N,J,6], gamma [B,N,3], tau [B,N] @param[in] betas [B,NB]
PlausibilityReport plausibility(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const PlausibilityOptions& options = {});

/// Floor of real motions for `plausibility`: the 10th percentile over anchors of the lowest foot vertex.
/// @param[in] m theta [B,N,J,6], gamma [B,N,3] @param[in] betas [B,NB] @return metres
double estimate_floor(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas);

}  // namespace motionspace
