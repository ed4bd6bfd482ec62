#pragma once
/// @file completion.h
/// Motion completion from sparse 4D input (Section 5.1, Eq. 5–6): find the latent motion z and the
/// body shape β whose decoded anchor meshes F(D(z, β), β) best explain the observations at the
/// observed anchors i ∈ I,
///
///   L = ω_dense·Σᵢ Chamfer(Mᵢ, Sᵢ) + ω_mocap·Σᵢ Σₖ ‖Mᵢ[vₖ] − mᵢₖ‖² + ω_time·Σᵢ (τ̂ᵢ − τᵢ)²,
///
/// with zero weight for a missing term. The paper adapts the weights by GradNorm on z as in
/// training (`train/gradnorm.h`), descending with Adam (`CompletionOptimizer::kAdam`); the
/// default here is L-BFGS on the terms scaled by their values at the start, which reaches lower
/// error in the same number of evaluations. Beyond the paper, one global rigid transform (rotation
/// about the vertical, as the model's motions are canonicalised, plus a translation) is optimised
/// too, so the input need not be pre-aligned; a weak prior keeps z and β where the decoder has
/// seen data. Starts from the lowest by data loss + prior of z = 0, the given candidates and
/// (optionally) the observations' own encoding, or from z = 0 and random restarts; the lowest
/// final data loss wins.
#include <torch/types.h>

#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/callback.h"
#include "motionspace/complete/chamfer.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/io/point_cloud.h"
#include "motionspace/model/cvae.h"
#include "motionspace/model/pca_baseline.h"
#include "motionspace/option_table.h"

namespace motionspace {

/// How `complete_motion` descends.
enum class CompletionOptimizer {
  kAdam,   ///< Adam with GradNorm's adaptive term weights (Section 5.1)
  kLbfgs,  ///< L-BFGS with a strong-Wolfe line search; the terms weighted by 1 / L(0) and fixed (a line search needs one objective)
};

/// The data terms of Eq. 6, the index of each in `CompletionResult::weights`.
enum class CompletionTerm : int64_t {
  kDense = 0,    ///< Chamfer distance to the scans
  kMarkers = 1,  ///< squared marker distances
  kTime = 2,     ///< squared timestamp errors
};
constexpr int kCompletionTerms = 3;

/// What `complete_motion` tells its callback after each start's descent.
struct CompletionProgress {
  int start = 0;                ///< the start just finished (0-based)
  int starts = 0;               ///< starts in all
  double start_loss = 0;        ///< its data loss (the sum of the present terms)
  double best_loss = 0;         ///< the lowest so far, which the result will hold
  double seconds = 0;           ///< since the completion began
};
using CompletionCallback = std::function<CallbackReturn(const CompletionProgress&)>;

/// Options of `complete_motion`.
struct CompletionOptions {
  CompletionOptimizer optimizer = CompletionOptimizer::kLbfgs;  ///< L-BFGS: lower error for both spaces in the same evaluations (docs/completion.md)
  int iterations = 400;          ///< steps per start (L-BFGS: objective evaluations, line search included)
  double lr = 0.1;               ///< Adam: initial learning rate of z, β and the rigid transform
  double lr_final_fraction = 1;  ///< cosine decay of the learning rate to lr·this at the last step (1 = constant)
  int restarts = 0;              ///< further starts: the next-best candidates, else z ~ N(0, restart_std² I)
  double restart_std = 0.7;
  bool rigid = true;             ///< optimise the global rotation about +Y and translation
  bool fit_betas = true;         ///< false: β stays at `initial_betas` (or 0)
  bool adaptive_weights = true;  ///< GradNorm over the present terms; false: ω = 1
  double prior_z = 1e-4;         ///< weight of ‖z‖² / dim z
  double prior_beta = 1e-4;      ///< weight of ‖β‖² / dim β
  uint64_t seed = 0;             ///< restarts
  /// Also start from the observations (when the decoder can encode and ≥ 2 frames are observed):
  /// the best candidate's poses refined frame by frame on the data (`fit_static_frames` on at most
  /// `observed_start_points` points per scan and the markers), filled in between by interpolation
  /// in time, and encoded; four fractions of its step from that candidate compete with the other
  /// starts by data loss + prior. Off by default: it wins at the start and loses at the end
  /// (docs/completion.md).
  bool observed_start = false;
  int observed_start_iterations = 50;      ///< Adam steps of the per-frame refinement
  int64_t observed_start_points = 500;     ///< scan points per frame it uses (a random subset)
  bool coverage_weighted = true; ///< mesh → scan Chamfer term weighted by min(1, P/V) per frame (`chamfer_frames`)
  /// Coarse to fine: scans denser than this are first matched through a random subset of this
  /// many points per frame, for `coarse_fraction` of the iterations (and to rank the starts);
  /// the rest see every point. 0: always every point.
  int64_t coarse_points = 1000;
  /// Coarse to fine in time: with more observed anchors than this, the coarse stage sees this
  /// many of them, spread evenly (the first and last kept). A smooth motion is pinned down by a
  /// fifth of its anchors almost as well as by all, at a fifth of the cost of an evaluation.
  /// 0: every frame; else ≥ 2. Recordings (`at_times`) are subsampled alike. An input whose
  /// subset would lose a term (e.g. scans at only a few of the frames) keeps every frame.
  int64_t coarse_frames = 20;
  double coarse_fraction = 0.8;
  /// Stop a start once its data loss fell by less than this fraction over the last
  /// `kConvergenceWindow` steps (0: always run `iterations`).
  double tolerance = 0;
  static constexpr int kConvergenceWindow = 10;
  /// Called after each start (none: silent); kStop returns the best completion so far.
  CompletionCallback callback;
  /// Polled between starts as the callback's kStop (e.g. `StopOnSignals::requested()`). Null: never.
  const std::atomic<bool>* stop = nullptr;
  /// Throws std::invalid_argument on bad values.
  void validate() const;
  /// Every option with its type, range and help: the CLI's flags, Python's keywords and the stub.
  static const OptionTable<CompletionOptions>& table();
};

/// The observations, one entry per observed frame f: at anchor frames[f], or (`at_times`) at
/// time times[f] of a recording at any frame rate.
struct CompletionInput {
  std::vector<int64_t> frames;           ///< I, strictly increasing anchor indices in [0, N) (empty with `at_times`)
  /// true: frame f is compared with the decoded motion at time times[f] − times[0] of its clock
  /// (the recording covers the motion from its start; anchors interpolated by the decoded τ̂ as in
  /// `interpolate_anchors`), so a recording need not be resampled to the anchors. The time term
  /// then compares the durations.
  bool at_times = false;
  std::vector<torch::Tensor> scans;      ///< [P_f,3] per frame (P_f = 0 allowed), or empty: no dense term
  torch::Tensor markers;                 ///< [F,K,3] or undefined: no marker term
  torch::Tensor marker_observed;         ///< [F,K] bool (undefined = all observed)
  torch::Tensor marker_vertices;         ///< [K] int64 body vertex of each marker
  std::vector<double> times;             ///< τ per frame (s), or empty: no time term
  /// With `at_times`: the motion's duration the time term compares with (s); 0: the recording's
  /// span plus one mean frame interval (it covers the motion). A subset of a recording's frames
  /// keeps the whole recording's.
  double recording_duration = 0;
  torch::Tensor initial_betas;           ///< optional [k]
  /// Optional candidate starts [C,Z] (e.g. the latent codes of training motions,
  /// `latent_prototypes`): the data terms are evaluated at z = 0 and at each candidate, and the
  /// completion starts from the restarts + 1 lowest. Without them, starts are z = 0 and random.
  torch::Tensor candidates;
  /// The number of observed frames F.
  int64_t num_observed() const { return static_cast<int64_t>(at_times ? times.size() : frames.size()); }
  /// Checks counts, indices and finiteness; throws std::invalid_argument naming what is wrong.
  void validate(int64_t num_anchors, int64_t num_vertices) const;
};

/// The motion space a completion searches: χ = decode(z, β) for z [1,Z] and β [1,k] on the body's
/// device, differentiable in both. `from_cvae` wraps D(z, β) of a trained model; the PCA baseline
/// gives another (`model/pca_baseline.h`), so both are optimised by the same code.
struct MotionDecoder {
  int64_t latent_dim = 0;  ///< dim z
  int64_t beta_dim = 0;    ///< k, the shape components β fed to the body model
  std::function<DecodedMotion(const torch::Tensor& z, const torch::Tensor& betas)> decode;
  /// Optional: the code of a motion, z [1,Z] as `decode` takes it, for χ [1,N,…] (theta, gamma,
  /// tau) and β [1,≤k]: μ = E(χ) for the CVAE, the whitened projection for PCA. Gives the start
  /// from the observations and the benchmark's oracle.
  std::function<torch::Tensor(const DecodedMotion& chi, const torch::Tensor& betas)> encode;
  /// D(z, β) of `model` (which must outlive the decoder; `complete_motion` puts it in eval mode).
  static MotionDecoder from_cvae(CvaeImpl& model, int64_t num_betas);
  /// The PCA baseline's space in whitened coefficients, χ = PCA⁻¹(z ⊙ σ_c); β is not decoded from
  /// it but optimised as a separate variable, exactly as with the CVAE. `pca` must outlive the
  /// decoder and sit on the body's device.
  static MotionDecoder from_pca(const PcaBaseline& pca, int64_t beta_dim);
};

/// The data terms of Eq. 6 for meshes at the observed frames, shared by the completion and the
/// per-frame static fit: the observations on the device, one search index per scan built once.
class ObservationTerms {
 public:
  /// @param[in] coverage_weighted see `chamfer_frames`
  ObservationTerms(const CompletionInput& input, torch::Device device, bool coverage_weighted = false);
  bool has_dense() const { return dense_frames_ > 0; }
  bool has_mocap() const { return markers_.defined(); }
  bool has_time() const { return times_.defined(); }
  /// Mean over the frames with points of the bidirectional Chamfer (m²). Coverage weighted, the
  /// mesh → scan term of scans sparser than the mesh is taken over a fixed random subset of
  /// max(kMinMeshToScanVertices, 2·P_max) vertices (see `chamfer_frames`). @param[in] M [F,V,3]
  torch::Tensor dense(const torch::Tensor& M);
  static constexpr int64_t kMinMeshToScanVertices = 1024;
  /// Mean squared marker distance over the observed markers (m²). @param[in] M [F,V,3]
  torch::Tensor mocap(const torch::Tensor& M) const;
  /// Mean squared error of the anchor times, both counted from the first observed frame (s²);
  /// for a recording (`at_times`), the squared error of the motion's duration against the
  /// recording's (its span plus one mean frame interval: it covers the motion).
  /// @param[in] tau [F] decoded times at the observed anchors, or [N] at every anchor for a recording
  torch::Tensor time(const torch::Tensor& tau) const;
  /// Centroid of the observed points (scans, else markers) [3], undefined when there are none.
  const torch::Tensor& centroid() const { return centroid_; }
  /// Per frame: the mean scan→mesh distance and the mean marker error, averaged (mm; NaN where nothing is observed). @param[in] M [F,V,3]
  std::vector<double> residual_mm(const torch::Tensor& M) const;
  double search_seconds = 0;  ///< accumulated nearest-neighbour time of `dense`

 private:
  std::vector<PointIndex> scans_;
  bool coverage_weighted_ = false;
  int64_t dense_frames_ = 0, max_points_ = 0;
  torch::Tensor mesh_subset_;  // [S] vertices of the mesh → scan term, chosen at the first `dense` (undefined: all)
  bool subset_chosen_ = false;
  torch::Tensor markers_, seen_, vids_, times_, centroid_;
  bool recording_ = false;
};

/// Result of a completion (tensors on the CPU).
struct CompletionResult {
  torch::Tensor z;            ///< [Z]
  torch::Tensor betas;        ///< [k]
  double yaw = 0;             ///< rigid rotation about +Y (rad)
  torch::Tensor translation;  ///< [3]
  DecodedMotion motion;       ///< [1,N,…] in the input's frame (the rigid transform folded into the root)
  torch::Tensor vertices;     ///< [N,V,3] completed anchor meshes in the input's frame
  torch::Tensor weights;      ///< [3] final ω_dense, ω_mocap, ω_time by `CompletionTerm` (0 for a missing term)
  double loss_dense = 0, loss_mocap = 0, loss_time = 0, loss_total = 0;
  std::vector<double> residual_mm;  ///< per observed frame: mean scan→mesh distance and marker error (mm)
  torch::Tensor observed_vertices;  ///< [F,V,3] the completed meshes at the observed frames (anchors, or times with `at_times`)
  int iterations = 0, starts = 0, best_start = 0;
  bool stopped = false;       ///< a stop request ended it before every start was descended
  double seconds = 0, search_seconds = 0;  ///< total, and the part spent in nearest-neighbour search
  double step_seconds = 0;                 ///< mean time of one optimisation step
  /// The final weight of `term` (0 when absent).
  double weight(CompletionTerm term) const { return weights[static_cast<int64_t>(term)].item<double>(); }
  std::string brief_report() const;
};

/// What a user observed, as files or tensors give it; `observed_input` turns it into a
/// `CompletionInput`. Names label each input in errors ("--scans" in the CLI, "scans" in Python).
struct Observations {
  std::vector<torch::Tensor> scans;      ///< [P_f,3] per observed frame, or none
  std::vector<double> scan_times;        ///< times of the scans when their file gives a frame rate, else empty
  Markers markers;                       ///< positions [F,K,3], vertex ids [K], observed [F,K] (undefined: none)
  std::vector<double> times;             ///< τ per observed frame (s), or empty (then `scan_times`)
  std::vector<int64_t> frames;           ///< anchor index per observed frame; empty: spread evenly, or a recording (below)
  std::string scans_name = "scans", markers_name = "markers", times_name = "times", frames_name = "frames";
};

/// The completion input of `observations` for a model with `num_anchors` anchors: every input
/// must cover the same observed frames; with times and no anchor indices the observations are a
/// recording, each frame compared with the motion at its time (`CompletionInput::at_times`);
/// else the anchors are the given ones or spread evenly over the motion.
/// @throws ParseError naming the input that is inconsistent, out of range or empty
CompletionInput observed_input(Observations observations, int64_t num_anchors);

/// Starts from a run's training motions: the `count` prototypes of their latent codes as
/// candidates, and β starting at their mean (a decoder trained on one body, e.g. retargeted
/// mocap, has never seen β = 0). @param[in] train the run's training motions (`split_by_source`)
void add_training_starts(CvaeImpl& model, const AnchoredDataset& train, int64_t count, torch::Device device, CompletionInput& input);

/// Mean of the finite entries (0 when none): the summary of per-frame residuals, NaN where unobserved.
double mean_finite(const std::vector<double>& values);

/// Completes a motion. @param[in] model the trained motion space @param[in] body its body model
CompletionResult complete_motion(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& input, const CompletionOptions& options = {});
/// The same in any motion space (e.g. the PCA baseline's).
CompletionResult complete_motion(const MotionDecoder& decoder, BodyModelImpl& body, const CompletionInput& input,
                                 const CompletionOptions& options = {});

/// Folds a rigid transform (yaw about +Y through the origin, then translation) into a motion: the
/// root rotations turn and Γ moves so that F(χ', β) = R·F(χ, β) + t. theta [B,N,J,6], gamma [B,N,3], betas [B,k].
DecodedMotion apply_rigid(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const torch::Tensor& yaw,
                          const torch::Tensor& translation);

}  // namespace motionspace
