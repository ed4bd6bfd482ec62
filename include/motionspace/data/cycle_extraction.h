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

/// The built-in templates: synthetic_cycle_templates(body, "walk", fps).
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
  double turn_threshold_deg = 30.0;  ///< a cycle whose heading changes by at least this much is labelled a turn (`label_by_heading`)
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

/// What a cycle does, from the label of its file and its measured heading change: the file's
/// locomotion without a turn suffix ("walk-turn-left" → "walk"), plus "-turn-left" or
/// "-turn-right" ("_turn_left" … for labels written with underscores) when |Δ| ≥ threshold.
/// File names say what a take was meant to be; most cycles of Bandai's turn takes are straight.
std::string label_by_heading(const std::string& file_label, double heading_change_deg, double threshold_deg);

/// Extracts the cycles of every motion of `raw` (Section 4.1). Attributes (numeric and text) are
/// carried over from each motion; `cycle_template` (index), `dtw_distance`, `heading_change_deg`
/// and the text attribute `file_label` are added, and each cycle is labelled by `label_by_heading`.
/// @param[in] templates empty = default_cycle_templates(body)
CycleExtractionResult extract_cycles(const RawDataset& raw, BodyModelImpl& body, const std::vector<CycleTemplate>& templates = {},
                                     const CycleExtractionOptions& options = {});

}  // namespace motionspace
