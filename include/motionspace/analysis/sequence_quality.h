#pragma once
/// @file sequence_quality.h
/// How well a long motion made of latent cycles (latent_sequence.h) holds: its per-vertex error
/// against the recording it encodes, next to the per-cycle error of the cycle space; and its
/// continuity across the cycle boundaries against the motion within cycles.
#include <torch/types.h>

#include <limits>
#include <string>

#include "motionspace/analysis/motion_quality.h"
#include "motionspace/model/latent_sequence.h"

namespace motionspace {

class BodyModelImpl;

/// Mean per-vertex distance (mm) between two motions of the same frames on one body (β of `a`):
/// `vertex_error` with every frame one anchor. @param[in] a, b same frame count
double frame_vertex_error_mm(BodyModelImpl& body, const RawMotion& a, const RawMotion& b);

/// Reconstruction of a whole recording by its latent sequence.
struct SequenceError {
  double whole_mm = 0;      ///< every frame of the decoded sequence against the recording (world frame)
  double per_cycle_mm = 0;  ///< each full cycle's D(μ, β) against its anchored χ at the anchors (Section 4.2's error)
  int64_t frames = 0, cycles = 0, partial = 0;
  double ratio() const { return per_cycle_mm > 0 ? whole_mm / per_cycle_mm : 0.0; }
  std::string brief_report() const;
};

/// The error of `decoded` (= decode_sequence of `sequence`) against `recording`, and the per-cycle
/// error of the same full cycles anchored as `encode_sequence` anchored them.
SequenceError sequence_error(CvaeImpl& model, BodyModelImpl& body, const RawMotion& recording, const LatentSequence& sequence,
                             const RawMotion& decoded, const AnchoringOptions& anchoring = {});

/// Options of `sequence_continuity`.
struct ContinuityOptions {
  double window_seconds = 0.3;       ///< a boundary's region: frames within this (the blend window) plus one frame
  double skate_seconds = 0.25;       ///< half-length of the skating windows, around a boundary and around a cycle's middle
  PlausibilityOptions plausibility;  ///< the skating measure (GMD's ratio) on those windows; floor_y as the data's
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// Continuity across cycle boundaries. A jump at frame t is the largest over the joints of
/// ‖v_t − v_{t−1}‖ (velocity, m/s) or ‖a_t − a_{t−1}‖ (acceleration, m/s²) with finite differences
/// at the motion's rate; "boundary" is the largest jump in any boundary region, "within" the 99th
/// percentile over the frames outside them. Skating: GMD's skating ratio of windows of
/// 2·skate_seconds centred on the boundaries, against windows of the same length centred on the
/// cycles' middles (same protocol, so a short window's floor bias cancels); and, given the same
/// sequence decoded without a blend, against the cycles' own skating at the boundaries' phase.
/// Cycles are cut at heel strikes, where a landing foot may still move, so a boundary's phase
/// skates differently from a cycle's middle in the data themselves: only the own rate tells what
/// the seam adds.
struct SequenceContinuity {
  double velocity_jump_boundary = 0, velocity_jump_within = 0;
  double acceleration_jump_boundary = 0, acceleration_jump_within = 0;
  double root_velocity_jump_boundary = 0, root_velocity_jump_within = 0;  ///< the pelvis alone
  double skating_boundary = 0, skating_within = 0;
  /// The cycles' own skating where they meet: the same boundary windows of the sequence decoded
  /// without a blend or planting, the step across each seam made to stand still (it counts, as a
  /// step that cannot skate); NaN when not measured.
  double skating_own = std::numeric_limits<double>::quiet_NaN();
  int64_t boundaries = 0;  ///< interior boundaries measured
  double velocity_ratio() const { return velocity_jump_within > 0 ? velocity_jump_boundary / velocity_jump_within : 0.0; }
  double acceleration_ratio() const { return acceleration_jump_within > 0 ? acceleration_jump_boundary / acceleration_jump_within : 0.0; }
  double root_velocity_ratio() const { return root_velocity_jump_within > 0 ? root_velocity_jump_boundary / root_velocity_jump_within : 0.0; }
  /// Boundary skating over within-cycle skating; 1 when both are 0.
  double skating_ratio() const;
  /// Boundary skating over the cycles' own there; 1 when both are 0, NaN when not measured.
  double skating_own_ratio() const;
  std::string brief_report() const;
};

/// @param[in] motion a continuous motion (e.g. `decode_sequence`) @param[in] boundaries [C+1] frames of its cycles
/// @param[in] unblended optional: the same sequence decoded with `blend_seconds` = 0 and no planting, for `skating_own`
SequenceContinuity sequence_continuity(BodyModelImpl& body, const RawMotion& motion, const torch::Tensor& boundaries,
                                       const ContinuityOptions& options = {}, const RawMotion& unblended = {});

/// The continuity of a decoded sequence, its skating also against the cycles' own: `decoded` is
/// decode_sequence(model, body, sequence, decoding); the reference decodes `sequence` again
/// without a blend or planting (the cycles as the space decodes them).
/// @param[in] model eval mode
SequenceContinuity decoded_sequence_continuity(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& sequence, const RawMotion& decoded,
                                               const SequenceDecodingOptions& decoding, const ContinuityOptions& options = {});

}  // namespace motionspace
