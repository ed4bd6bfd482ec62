#pragma once
/// @file cycle_extraction.h
/// Cycle extraction of Section 4.1: every motion is compared with 4D template motions (gait cycles
/// starting with the left and with the right foot) by subsequence dynamic time warping (Berndt &
/// Clifford 1994; the subsequence form with a free start and end in the motion); subsequences whose
/// distance is below a threshold are kept, best first and non-overlapping, and those shorter than
/// 0.3 s or longer than 3 s are pruned. Consecutive cycles may share their boundary frame; a
/// candidate that runs into a kept cycle by at most `overlap_frames` is trimmed to that boundary.
/// Each kept cycle is anchored (motion.h).
///
/// Feature space. DTW compares, per frame, the local rotations of the hip and knee joints
/// (left_hip, right_hip, left_knee, right_knee) as rotation matrices (9 values each, 36 in all),
/// with the Euclidean (chordal) distance. Why: the hip cycle is what defines a gait cycle; local
/// joint rotations do not depend on where the person is or which way they face (no
/// canonicalisation needed, turns still match), on the body's size (β changes bone lengths, not
/// the angles) or on units; left and right stay apart, so a cycle that starts with the left foot
/// matches the left template and not the right one; and the chordal distance between rotation
/// matrices is smooth and has no angle wrap-around, unlike Euler angles.
///
/// Step pattern. Each DTW step advances the template by one frame and the motion by one or two
/// frames, or the template by two frames and the motion by one; a path therefore has a local
/// slope in [1/2, 2] (a template of M frames matches M/2 … 2M frames) and visits every template
/// frame once, so the distance is the mean chordal distance per template frame. The recursion runs
/// over the template frames, vectorised over all motions and all end frames at once.
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/data/motion_dataset.h"

namespace motionspace {

class BodyModelImpl;

/// A 4D template motion: one cycle, first and last frames at the same phase.
struct CycleTemplate {
  std::string name;  ///< e.g. "left" (starts with the left foot) or "right"
  RawMotion motion;  ///< SMPL-layout poses (only the hips and knees are used)
};

/// Templates from the synthetic generator (synthetic_locomotion.h, β = 0, no phase jitter or tempo
/// warp): one cycle of `action` starting at the left heel strike (phase 0), and the same motion
/// starting half a cycle later at the right heel strike, at `fps`.
std::vector<CycleTemplate> synthetic_cycle_templates(BodyModelImpl& body, const std::string& action, double fps = 30.0);

/// The built-in templates: synthetic_cycle_templates(body, action, fps) for walk, walk_backward and
/// run, named "<action>/left" and "<action>/right".
std::vector<CycleTemplate> default_cycle_templates(BodyModelImpl& body, double fps = 30.0);

/// Per-frame DTW features. @param[in] poses [T,J,3] axis-angle, SMPL layout @return [T,36]
torch::Tensor cycle_features(const torch::Tensor& poses);

/// Subsequence DTW of a batch of feature sequences against one template.
/// @param[in] X        [B,T,F] motion features (padding beyond `lengths` ignored)
/// @param[in] lengths  [B] int64 valid frames per motion
/// @param[in] Y        [M,F] template features
/// @param[in] gaps     optional [B,T] bool: true where frame t does not follow frame t−1 (no path crosses it)
/// @return {cost [B,T]: mean distance of the best path ending at frame t (inf when none),
///          start [B,T] int64: its first frame}
std::pair<torch::Tensor, torch::Tensor> subsequence_dtw(const torch::Tensor& X, const torch::Tensor& lengths, const torch::Tensor& Y,
                                                        const torch::Tensor& gaps = {});

/// Options of `extract_cycles`.
struct CycleExtractionOptions {
  double threshold = 0.8;       ///< keep subsequences with DTW distance (mean chordal distance per template frame, features centred per motion) below this
  double min_duration = 0.3;    ///< seconds (Section 4.1)
  double max_duration = 3.0;    ///< seconds (Section 4.1)
  double analysis_fps = 30.0;   ///< motions and templates are compared at this rate
  int overlap_frames = 2;       ///< a candidate may be trimmed by this many frames (analysis rate) where it runs into a kept cycle
  double gap_speed = 10.0;      ///< m/s: a root jump faster than this between frames is a gap
  double gap_rotation = 1.5;    ///< rad: a hip/knee rotation jump larger than this between frames is a gap
  double turn_threshold_deg = 30.0;  ///< a cycle whose heading changes by at least this much is labelled a turn (`label_by_motion`)
  double in_place_speed = 0.25;      ///< m/s: a cycle travelling slower than this is labelled in place
  double flight_clearance = 0.03;    ///< m: a foot is off the ground this far above the motion's floor
  double run_flight_fraction = 0.1;  ///< a cycle with both feet off the ground in at least this share of its frames is a run
  double dash_speed = 3.0;           ///< m/s: a run at least this fast is a dash
  AnchoringOptions anchoring;   ///< n anchors, canonicalisation
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// One extracted cycle.
struct Cycle {
  int64_t motion = 0;      ///< index in the raw dataset
  int64_t start = 0, end = 0;  ///< first and last frame (inclusive) in the motion's frames
  int template_index = 0;  ///< which template matched
  double distance = 0.0;   ///< DTW distance
  double duration = 0.0;   ///< seconds
};

/// Result of `extract_cycles`.
struct CycleExtractionResult {
  AnchoredDataset dataset;       ///< the anchored cycles, with provenance, labels and attributes
  std::vector<Cycle> cycles;     ///< in dataset order
  std::vector<int64_t> per_motion;  ///< cycles found in each motion
  int64_t frames = 0;            ///< input frames processed
  double dtw_seconds = 0.0;      ///< time in feature extraction + DTW + selection
  double seconds = 0.0;          ///< total, anchoring included
  std::string brief_report() const;
};

/// Heading change of the root over frames [start, end]: the unwrapped yaw of the body's forward
/// axis (+Z, Y up), in degrees, positive to the left (counter-clockwise seen from above).
/// @param[in] poses [T,J,3] or [T,J·3] axis-angle, SMPL layout (joint 0 = global orientation)
double heading_change_deg(const torch::Tensor& poses, int64_t start, int64_t end);

/// What a cycle does, measured on its frames; `label_by_motion` names it.
struct CycleMotion {
  double speed = 0.0;               ///< m/s: horizontal root displacement over the cycle / its duration
  double direction_deg = 0.0;       ///< travel direction relative to the mean facing, (−180, 180]: 0 forward, +90 to the body's left, ±180 backward
  double heading_change_deg = 0.0;  ///< `heading_change_deg` over the cycle
  double flight_fraction = 0.0;     ///< share of frames with both feet off the ground (a run's flight phase)
  double double_support = 0.0;      ///< share of frames with both feet on the ground (a walk's double support)
};

/// Height of each foot above the ground: its lowest vertex (`foot_vertex_ids`: the sole, heel to
/// toe tips), above the motion's floor, the 5th percentile over all frames of the lower foot's
/// height (robust to a few frames of noise). Why the surface and not a joint: a foot rolling onto
/// its toes lifts the ankle and the ball joint while it still carries the body, so a joint-height
/// test finds flight in walking (the synthetic walks) or misses it in slow runs.
/// @param[in] motion SMPL-layout poses @param[in] body its body (β from the motion) @return [T,2] (left, right) m, CPU
torch::Tensor foot_heights(const RawMotion& motion, BodyModelImpl& body);

/// Measures frames [start, end] of a motion: speed and travel direction of the root relative to
/// the mean facing (+Z of the root, Y up; the body's left is +X), heading change, flight phase.
/// @param[in] feet [T,2] `foot_heights` of the motion @param[in] flight_clearance m
CycleMotion describe_cycle(const RawMotion& motion, const torch::Tensor& feet, int64_t start, int64_t end, double flight_clearance);

/// The label of what a cycle does: gait, then travel direction, then turn, joined by '-':
/// gait "walk", "run" (flight in ≥ run_flight_fraction of the frames) or "dash" (a run ≥ dash_speed);
/// direction "" (forward, within 45° of facing), "backward" (within 45° of behind), "sideways-left" /
/// "sideways-right", or "in-place" (slower than in_place_speed); turn "-turn-left" / "-turn-right"
/// when |heading change| ≥ turn_threshold_deg. E.g. "walk", "walk-backward-turn-left", "dash".
std::string label_by_motion(const CycleMotion& cycle, const CycleExtractionOptions& options);


/// The cycles of every motion of `raw` (the search of `extract_cycles`: features, DTW against
/// every template, the best non-overlapping subsequences), on the motions' own frames, in order of
/// motion and start, without anchoring or describing them.
/// @param[in] templates empty = default_cycle_templates(body)
std::vector<Cycle> find_cycles(const RawDataset& raw, BodyModelImpl& body, const std::vector<CycleTemplate>& templates = {},
                               const CycleExtractionOptions& options = {});

/// Extracts the cycles of every motion of `raw` (Section 4.1). Attributes (numeric and text) are
/// carried over from each motion; `cycle_template` (index), `dtw_distance`, the `CycleMotion`
/// measures (`speed_m_s`, `direction_deg`, `heading_change_deg`, `flight_fraction`, `double_support`) and the text
/// attribute `file_label` are added, and each cycle is labelled by `label_by_motion`.
/// @param[in] templates empty = default_cycle_templates(body)
CycleExtractionResult extract_cycles(const RawDataset& raw, BodyModelImpl& body, const std::vector<CycleTemplate>& templates = {},
                                     const CycleExtractionOptions& options = {});

}  // namespace motionspace
