#pragma once
/// @file synthetic_locomotion.h
/// The embedded default dataset: procedurally animated cyclic hip motions with ground truth.
///
/// Each sample is one (or more) gait cycle(s) of an action, driven by periodic joint-angle curves
/// of the phase φ ∈ [0, 1) (hip/knee/ankle flexion, hip abduction, pelvis and spine rotation, arm
/// swing, elbow flexion). The horizontal root path follows the stance foot (the lower foot is kept
/// fixed on the ground, so feet do not skate and the speed follows from stride and duration), the
/// vertical root path puts the lowest vertex on the ground (y = 0) plus a flight arc for running,
/// skipping and jumping. Every sample draws duration, stride (as a hip amplitude), arm swing and
/// body shape β, and carries its action label.
///
/// Morphology → motion coupling (documented ground truth, see docs/synthetic-data.md):
///  * stride grows with leg length: for a fixed hip amplitude the step length is the leg length
///    times a geometric factor, and the amplitude itself is scaled by (leg_length / mean)^0.5;
///  * arm abduction grows with girth: abduction = 0.10 rad + 1.5 · (girth/girth₀ − 1), girth being
///    the mean radius of the waist band of the shaped body.
#include <cstdint>
#include <string>
#include <vector>

#include "motionspace/data/motion_dataset.h"

namespace motionspace {

/// All actions of the generator, in label order.
const std::vector<std::string>& synthetic_actions();

/// Options of the generator.
struct SyntheticOptions {
  int count = 200;                   ///< number of motions
  uint64_t seed = 0;                 ///< RNG seed (results are identical for equal seeds)
  double fps = 30.0;                 ///< frame rate of the raw motions
  int cycles = 1;                    ///< gait cycles per motion (cycle boundaries every duration)
  std::vector<std::string> actions;  ///< subset of synthetic_actions(); empty = all, drawn uniformly
  double beta_std = 1.0;             ///< β ~ N(0, beta_std²), clamped to ±2.5·beta_std
  int num_betas = 0;                 ///< coefficients drawn (0 = all of the body model)
  bool coupling = true;              ///< apply the morphology → motion coupling
  double phase_jitter = 0.06;        ///< start phase drawn in ±jitter cycles (segmentation is never exact)
  double time_warp = 0.05;           ///< within-cycle tempo variation: φ(t) = t/d + w·sin(2πt/d + ψ)/2π, |w| ≤ this
  /// Throws std::invalid_argument on bad values (unknown action, count < 1, …).
  void validate() const;
};

/// Generates the dataset on the body's device. Attributes recorded per motion: `duration`,
/// `stride` (m per cycle, measured), `speed` (m/s), `arm_swing` and `arm_abduction` (rad),
/// `hip_amplitude` (rad), `leg_length` and `girth` (m), `cycles`, `phase_offset` (cycles).
RawDataset synthesize_locomotion(BodyModelImpl& body, const SyntheticOptions& options = {});

}  // namespace motionspace
