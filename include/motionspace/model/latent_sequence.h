#pragma once
/// @file latent_sequence.h
/// A long motion as a sequence of latent cycles, the step the paper's authors took next (Marsot,
/// Wuhrer, Franco, Olivier, "Representing motion as a sequence of latent primitives", 2022): a
/// recording is cut into consecutive cycles that cover every frame (the DTW search of Section 4.1),
/// each cycle is one latent z of the cycle space, and decoding places the per-cycle decodes end to
/// end and blends the poses across each boundary.
///
/// Placement. Every decoded cycle lives in its canonical frame (pelvis above the origin, facing +Z
/// at its first anchor, `canonicalise`). Cycle c is placed by a rotation about the vertical and a
/// horizontal shift that bring its decoded frame at the start of its window to the heading ψ_c and
/// pelvis position (x_c, z_c) of `offsets[c]`: those of the recording at frame b_c ("recorded"), or
/// those the previous decoded cycle ends with ("chained", for generated sequences).
///
/// Partial cycles. The frames before the first and after the last cycle found are kept: a
/// leading partial is the end of a cycle (its window is the last d seconds of the decoded cycle),
/// a trailing partial the start of one (the first d seconds); so is a gap between two cycles that
/// holds less than a cycle (where the search changes from one foot's template to the other's).
/// Their z start from the neighbouring cycle's (gait is periodic) and are fitted to their frames.
///
/// Blend. First the drift: with recorded placement, each cycle's end is pinned to the next cycle's
/// start (the pelvis offset and heading difference added progressively over the cycle). Then at
/// each interior boundary the two cycles' poses at the shared frame differ by an offset Δ (per
/// joint a rotation, and the root translation), their velocities by Δv and their accelerations by
/// Δa; each side takes half of each, spread over the `blend_seconds` before (after) the boundary by
/// quintic Hermite weights, so both meet there with the same pose, and with the same velocity and
/// acceleration but for the change that both neighbouring cycles have themselves at that phase
/// (`BoundaryJumps`); nothing outside the window changes.
#include <torch/types.h>

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "motionspace/data/cycle_extraction.h"
#include "motionspace/io/npz.h"
#include "motionspace/model/cvae.h"
#include "motionspace/model/latent_prior.h"
#include "motionspace/option_table.h"

namespace motionspace {

class BodyModelImpl;

/// What one entry of a latent sequence covers.
enum class CycleKind : int64_t {
  kFull = 0,      ///< a whole cycle (or a stretch between cycles), time-scaled onto its frames
  kLeading = 1,   ///< the end of a cycle: frames before the first full cycle
  kStart = 2,     ///< the start of a cycle: frames after the last full cycle, or a gap between two cycles shorter than one
};

/// A motion of many cycles in the cycle space (`SEQ.npz`, format "motionspace.sequence.v1").
struct LatentSequence {
  torch::Tensor z;           ///< [C,Z] one latent per cycle (μ of its encoding)
  torch::Tensor betas;       ///< [NB] one body for the whole motion
  torch::Tensor boundaries;  ///< [C+1] int64 frames: cycle c covers frames b_c … b_{c+1} (neighbours share b_{c+1})
  torch::Tensor offsets;     ///< [C,3] f8 placement of each cycle: heading ψ (rad about +Y), pelvis x, z (m) at frame b_c
  torch::Tensor kind;        ///< [C] int64 `CycleKind`
  std::vector<std::string> labels;  ///< [C] what each cycle does (`label_by_motion`, or the plan's content)
  double fps = 30.0;         ///< frame rate of the boundaries (the recording's)
  bool chained = false;      ///< place cycle c > 0 where cycle c − 1 ends (`offsets` rows c > 0 unused)
  std::string source;        ///< the recording it was encoded from, or "plan: …"
  std::string cut;           ///< the templates that cut the recording ("left", "right", "both" or "space"; empty for a plan)

  int64_t num_cycles() const { return z.defined() ? z.size(0) : 0; }
  int64_t num_frames() const;
  /// Checks that the arrays agree (C, Z, increasing boundaries from 0, kinds, finiteness, fps);
  /// throws ParseError naming `where` and the field.
  void validate(const std::string& where = "") const;
  NpzWriter to_npz() const;
  static LatentSequence from_npz(const NpzFile& file);
  void save(const std::string& path) const;  ///< atomically
  static LatentSequence load(const std::string& path);
};

/// One stretch of frames [start, end] of a recording and how it is represented.
struct SequencePiece {
  int64_t start = 0, end = 0;
  CycleKind kind = CycleKind::kFull;
};

/// Consecutive pieces that cover frames 0 … T−1 from the cycles a search found (sorted, disjoint
/// but for shared boundary frames). A gap between two cycles shorter than `min_frames` goes half to
/// each neighbour; a longer one continues the earlier cycle with whole cycles while its length fits
/// (within ±20 %, shared equally), and what is left, when more than a fifth of a cycle, is the
/// start of a cycle (`kStart`): a gap of half a cycle lies where the search changes from one foot's
/// template to the other's, and a decoded cycle squeezed into it would double the stride rate.
/// Frames before the first cycle and after the last become whole cycles while they last and then a
/// partial one; at most `tolerance` of them join the cycle next to them.
std::vector<SequencePiece> cover_recording(std::vector<Cycle> cycles, int64_t T, int64_t min_frames, int64_t tolerance);

/// Options of `encode_sequence`.
struct SequenceEncodingOptions {
  CycleExtractionOptions cycles;  ///< the DTW cycle search (threshold, durations, anchors n)
  int partial_iterations = 150;   ///< Adam steps fitting a partial cycle's z to its frames
  double partial_lr = 0.05;       ///< their step size
  double path_weight = 10.0;      ///< weight of the pelvis path (m²) against the rotations (chordal²) in that fit and in the choice of cut
  /// Which templates cut the recording: "best" cuts it three times, with the left-foot-first
  /// templates, the right-foot-first ones and both (and a fourth time with `space_templates`
  /// when given), and keeps the cut whose full cycles the space reconstructs best (`cut_fit_cost`): a space trained on cycles that all start with one foot,
  /// as the demo's, has no latent for a cycle that starts with the other. "both", "left",
  /// "right" or "space" take that set alone.
  std::string cut = "best";
  /// The space's own cycles (`space_cycle_templates`), the cut "space": "best" tries it as a fourth
  /// when given. The built-in templates are walks; a content the space knows that walks do not
  /// match at its phase (jumping jacks) is cut by these.
  std::vector<CycleTemplate> space_templates;
  /// Whether `cut` uses `space_templates` ("best" tries them, "space" is them): the templates are
  /// worth making only then.
  bool uses_space_templates() const { return cut == "best" || cut == "space"; }
  /// Its fields, for the command line, Python and JSON (option_table.h).
  static const OptionTable<SequenceEncodingOptions>& table();
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// Templates of the DTW cycle search from the space itself: `count` latent prototypes
/// (`latent_prototypes`) of the prior's training posteriors μ (its mixture's means when it keeps
/// none), decoded with the training bodies' mean β (0 when unknown) and played back at `fps`, named
/// "space/1", …. Each starts at the phase the space's training cycles start at, so a cut with them
/// gives cycles the space encodes; none for N(0, I), which knows no cycle.
/// @param[in] model eval mode @param[in] prior the run's (`TrainedModel::prior`) @param[in] count ≥ 1
/// @param[in] fps the cycle search's `analysis_fps`
std::vector<CycleTemplate> space_cycle_templates(CvaeImpl& model, const LatentPrior& prior, int64_t count, double fps = 30.0);
/// The count of `space_cycle_templates` that encode-sequence (CLI and Python) cuts with unless told.
constexpr int64_t kSpaceTemplates = 12;

/// How well the space reconstructs anchored cycles through its own code, the cost `encode_sequence`
/// chooses its cut by: per cycle, the mean over anchors and joints of ‖R̂ − R‖²_F plus
/// `path_weight` × the mean squared root displacement ‖γ̂ − γ‖² (m²) of D(μ, β) against the cycle
/// (the terms of the partial-cycle fit). @param[in] model eval mode @param[in] cycles [S,…]
/// @param[in] betas [NB] the recording's body @return {[S] costs on the CPU, μ [S,Z] on the CPU}
std::pair<torch::Tensor, torch::Tensor> cut_fit_cost(CvaeImpl& model, const AnchoredDataset& cycles, const torch::Tensor& betas,
                                                     double path_weight, torch::Device device);

/// Encodes a whole recording as consecutive latent cycles: the DTW search finds the cycles; the
/// frames between two cycles go to the neighbours (gaps shorter than `cycles.min_duration`) or
/// become cycles of their own and, for what is left of less than a cycle, the start of one; the frames before the first and after the last become partial
/// cycles (or whole ones and a partial, when longer than a cycle). Each full cycle is anchored and
/// encoded to μ; β is the recording's. The templates that cut it: `options.cut`.
/// @param[in] model  eval mode  @param[in] recording any length ≥ one cycle, any frame rate
/// @throws ParseError (field "frames") when the recording holds no cycle
LatentSequence encode_sequence(CvaeImpl& model, BodyModelImpl& body, const RawMotion& recording,
                               const SequenceEncodingOptions& options = {});

/// Options of `decode_sequence`.
struct SequenceDecodingOptions {
  double blend_seconds = 0.3;   ///< half-width of the blend at each boundary (at most half of each cycle is used)
  bool plant_feet = false;      ///< plant the feet of the whole motion after the blend (`plant_feet`, motion/foot_planting.h)
  /// Without `plant_feet`, the feet where the blend works. A generated sequence (chained placement)
  /// is planted there, within `blend_seconds` of each boundary, fading out over
  /// `plant_fade_seconds` beyond: between two contents the blend spreads a large difference in
  /// pose over the window, and a stance foot slides with it. A recording's sequence has the feet
  /// that stand within the blend's window held there by its legs alone (`hold_stance_feet`,
  /// motion/foot_planting.h; smoothed over `hold_seconds`): its path and upper body stay as
  /// blended, and its legs change over the stances that reach into a window and the swings that
  /// release them. Elsewhere the decode is kept as it is.
  bool plant_boundaries = true;
  /// With `plant_boundaries`, a recording's sequence planted as a generated one is, instead of its
  /// feet held: its planted path follows the decoded one (`follow_seconds`, which keeps the
  /// recording's placement) and is crossfaded in, so every frame away from the boundaries keeps
  /// the position it is decoded at. Off by default: on real recordings it costs more
  /// whole-recording error than the skating it removes (docs/long-motions.md).
  bool plant_recordings = false;
  /// s: a recording's held feet (`plant_boundaries`): time scale over which the legs' correction
  /// may change its rate (FootPlantingOptions::foot_seconds); shorter holds harder and jerks more.
  double hold_seconds = 0.05;
  double plant_fade_seconds = 0.2;  ///< s: beyond the blend window a generated sequence's planting falls to nothing over this
  /// Planted, a sequence with recorded placements (encode-sequence's) keeps its path beyond this
  /// time scale and the legs take the rest (`FootPlantingOptions::follow_seconds`); a chained one
  /// (a plan's) lets the feet lead its path.
  double follow_seconds = 0.2;
  int64_t batch = 256;          ///< cycles decoded at once
  /// Its fields, for the command line, Python and JSON (option_table.h).
  static const OptionTable<SequenceDecodingOptions>& table();
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// The differences at each interior boundary c | c + 1 that the blend removes, of the later cycle's
/// first frames against the earlier one's last, measured before the blend (all [C−1,…]). Rates and
/// second differences count beyond the change that both neighbouring full cycles have from their
/// own end to their own start: the landing at a heel strike is the motion's, not a seam.
struct BoundaryJumps {
  torch::Tensor pose;              ///< [C−1,J,3] rotation vectors of R_{c+1}(first)·R_c(last)ᵀ per joint
  torch::Tensor angular_velocity;      ///< [C−1,J,3] rad/s, difference of the joint rates across the boundary (beyond the cycles' own)
  torch::Tensor angular_acceleration;  ///< [C−1,J,3] rad/s², of their second differences
  torch::Tensor trans;                 ///< [C−1,3] m, root translation
  torch::Tensor velocity;              ///< [C−1,3] m/s, root velocity
  torch::Tensor acceleration;          ///< [C−1,3] m/s², root acceleration
};

/// A decoded sequence's frames on the body's device, before they become a RawMotion: what
/// `decode_sequence` returns, differentiable (with grad mode on) in z, β and, for recorded
/// placement, the offsets, so that a sequence can be fitted to observations (`complete_sequence`).
struct SequenceFrames {
  torch::Tensor rotations;  ///< [T,J,3,3] local joint rotations
  torch::Tensor trans;      ///< [T,3]
  BoundaryJumps jumps;      ///< undefined tensors for a single cycle
};

/// The frames of `sequence` (see `decode_sequence`), as tensors. @param[in] model eval mode
SequenceFrames sequence_frames(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& sequence,
                               const SequenceDecodingOptions& options = {});

/// Decodes a latent sequence into one continuous motion at the sequence's frame rate, with
/// `num_frames()` frames: each cycle decoded with the sequence's β, played over its frames
/// (a full cycle time-scaled onto b_c … b_{c+1}, a partial one at its own rate), placed, blended.
/// @return poses [T,24,3] axis-angle, trans [T,3], betas, fps (CPU)
RawMotion decode_sequence(CvaeImpl& model, BodyModelImpl& body, const LatentSequence& sequence,
                          const SequenceDecodingOptions& options = {});

/// A plan "walk:3,walk-turn-left:1,run:4": contents and cycle counts, in order.
struct SequencePlan {
  std::vector<std::pair<std::string, int64_t>> steps;
  /// Parses "name:count,…" (count > 0; spaces around items ignored); ParseError naming "--plan".
  static SequencePlan parse(const std::string& text);
  std::string to_string() const;
};

/// The latents of each content, e.g. the training μ grouped by their per-cycle label.
using ContentLatents = std::map<std::string, torch::Tensor>;  ///< label → [K,Z]
/// Groups μ [S,Z] by `labels` [S]. @return label → [K,Z]
ContentLatents group_latents(const torch::Tensor& mu, const std::vector<std::string>& labels);

/// Options of `plan_sequence`.
struct SequenceGenerationOptions {
  int64_t transition_cycles = 1;  ///< cycles inserted between two contents, z interpolated linearly (Section 4.3)
  double fps = 30.0;              ///< frame rate of the boundaries
  uint64_t seed = 0;              ///< which latent of each content
  /// Its fields, for the command line, Python and JSON (option_table.h).
  static const OptionTable<SequenceGenerationOptions>& table();
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// A latent sequence for a plan: each step's cycles repeat one latent of its content, drawn at
/// random among the tenth of the content's latents nearest their mean (a real, typical cycle's μ,
/// so the gait is one the data holds); between two steps
/// `transition_cycles` cycles move z linearly from one to the next so that speed and stride
/// change gradually. Boundaries follow the decoded durations; placement is chained.
/// @throws ParseError (field "--plan") naming the known contents when a step names another
LatentSequence plan_sequence(CvaeImpl& model, const SequencePlan& plan, const ContentLatents& contents, const torch::Tensor& betas,
                             const SequenceGenerationOptions& options = {});

}  // namespace motionspace
