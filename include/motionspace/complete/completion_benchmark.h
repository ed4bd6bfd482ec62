#pragma once
/// @file completion_benchmark.h
/// A completion benchmark in the spirit of Table 1 (Section 5.3). The paper's CHUM scans are not
/// public, so the observations are simulated from held-out motions: each test motion χ is posed
/// on its own body β, giving the ground-truth anchor meshes M₁…M_N; an anchor's scan is p points drawn uniformly over M_i's surface area
/// with Gaussian noise, not in correspondence over time; 16 markers sit on fixed, well-spread
/// vertices (with the same noise); the timestamps τ_i are given. The observed anchors are
/// I_f = {N/f, 2N/f, …, N} (1-based; I₅ = {20, 40, …, 100}, I₂₀ = {5, 10, …, 100} for N = 100).
/// Each method completes the motion, scored over all N anchors against the ground-truth anchor
/// meshes by the symmetric Chamfer distance (the paper's metric) and by the mean per-vertex
/// error (the meshes correspond). A space's oracle row is its own reconstruction of the ground
/// truth, the floor of a completion in it.
///
/// Methods: a motion space searched by `complete_motion` (ours at any dim z, the PCA baseline),
/// which gets the scans, markers and timestamps; or the per-frame static fit (`static_fit.h`),
/// which, like the point-cloud method [44] it stands in for, gets the scans only and applies only
/// when every anchor is observed and p > 0.
#include <torch/types.h>

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/complete/completion.h"
#include "motionspace/complete/static_fit.h"
#include "motionspace/data/motion_dataset.h"

namespace motionspace {

/// Options of the benchmark protocol.
struct CompletionBenchmarkOptions {
  std::vector<int64_t> points = {0, 50, 100, 1000, 10000};  ///< p per observed scan (0: markers and timestamps only)
  std::vector<int64_t> frames = {5, 20, 100};               ///< f, the sizes of I_f (each must divide N)
  /// false: Table 1's layout — every p at f = max(frames) (spatial), every f at p = max(points)
  /// (temporal); true: every (p, f) pair.
  bool grid = false;
  int64_t markers = 16;       ///< markers on fixed vertices (0: none)
  double noise_std = 0.002;   ///< Gaussian noise of scan points and markers (m)
  bool timestamps = true;     ///< τ given at the observed anchors (a static fit cannot use them)
  int64_t motions = 4;        ///< test motions, spread evenly over the data
  uint64_t seed = 0;          ///< shapes, scans and restarts
  /// Completion in a motion space: the command's defaults, inputs already aligned with the
  /// canonical frame as in the paper.
  CompletionOptions completion = [] {
    CompletionOptions o;
    o.restarts = 0;
    o.rigid = false;
    return o;
  }();
  StaticFitOptions static_fit = [] {
    StaticFitOptions o;
    o.iterations = 150;
    return o;
  }();
  /// Throws std::invalid_argument on bad values (e.g. f not dividing N).
  void validate(int64_t num_anchors) const;
  /// The (p, f) cells measured, in table order.
  std::vector<std::pair<int64_t, int64_t>> cells() const;
};

/// A held-out motion with its ground truth.
struct BenchmarkMotion {
  int64_t index = 0;       ///< in the test data
  std::string label;
  torch::Tensor betas;     ///< [NB] the motion's own shape
  torch::Tensor theta;     ///< [N,J,6] (body device)
  torch::Tensor gamma;     ///< [N,3]
  torch::Tensor vertices;  ///< [N,V,3] ground-truth anchor meshes (body device)
  torch::Tensor tau;       ///< [N]
};

/// One row of the table: a motion space, or the static fit (empty decoder).
struct BenchmarkMethod {
  std::string name;       ///< e.g. "ours (dim z = 256)", "PCA", "static per-frame fit"
  MotionDecoder decoder;  ///< empty `decode`: the per-frame static fit
  torch::Tensor candidates;     ///< optional [C,Z] candidate starts (`CompletionInput::candidates`)
  torch::Tensor initial_betas;  ///< optional [k] start of β (`CompletionInput::initial_betas`), e.g. the training mean
  // A decoder that can encode gives the row's oracle, "oracle: NAME": D(E(χ), β) with the true β,
  // the floor a completion in the space reaches.
  bool is_static() const { return !decoder.decode; }
  /// Whether the method has a cell at (p, f): a static fit needs every anchor observed and p > 0.
  bool applies(int64_t points, int64_t frames, int64_t num_anchors) const { return !is_static() || (frames == num_anchors && points > 0); }
};

/// The name of a space's oracle row.
inline std::string oracle_name(const std::string& method) { return "oracle: " + method; }

/// One completion: method × (p, f) × motion, scored against the ground-truth anchor meshes.
struct BenchmarkTrial {
  double chamfer_mm = 0;  ///< symmetric Chamfer distance, mean over the anchors (the paper's metric)
  double v2v_mm = 0;      ///< mean per-vertex distance over anchors and vertices (the meshes correspond)
  double seconds = 0;
};

/// A cell of the table: one method at one (p, f), over the motions.
struct BenchmarkCell {
  std::string method;
  int64_t points = 0, frames = 0;
  std::vector<BenchmarkTrial> trials;         ///< per motion
  double chamfer_mm = 0, chamfer_std_mm = 0;  ///< over motions (std: sample standard deviation; 0 for one motion)
  double v2v_mm = 0, v2v_std_mm = 0;
  double seconds = 0;  ///< mean per trial
};

/// The benchmark's tables.
struct CompletionBenchmarkResult {
  std::vector<std::string> methods;  ///< table rows: the methods, then their oracles
  std::vector<BenchmarkCell> cells;  ///< measured cells only (a static fit has none at f < N)
  int64_t num_anchors = 0;
  /// Markdown, one table per metric (Chamfer, per-vertex, seconds per trial): Table 1's layout
  /// (methods × [p at f = N | f at p = max]), N.A. where a method does not apply.
  std::string table() const;
  std::string brief_report() const;
};

/// The test motions: `options.motions` spread evenly over `data`, each on its own body β (the
/// body it was made or retargeted for: a motion and a shape drawn apart would be a pair no
/// β-conditioned space, nor the data, contains).
std::vector<BenchmarkMotion> benchmark_motions(BodyModelImpl& body, const AnchoredDataset& data, const CompletionBenchmarkOptions& options);

/// The benchmark's fixed marker vertices: `count` spread over the rest body by farthest-point
/// sampling. @return [count] int64 (undefined for count = 0)
torch::Tensor benchmark_marker_vertices(BodyModelImpl& body, int64_t count);

/// The simulated observations of `motion` at (p, f). @param[in] marker_vertices [K] int64
CompletionInput benchmark_input(BodyModelImpl& body, const BenchmarkMotion& motion, int64_t points, int64_t frames,
                                const torch::Tensor& marker_vertices, const CompletionBenchmarkOptions& options);

/// Runs every method on every cell and motion. `done` holds trials of an earlier, interrupted
/// run of the same protocol (key: `trial_key`), which are reused; `on_trial` is called after
/// each new one (to save progress).
CompletionBenchmarkResult run_completion_benchmark(
    BodyModelImpl& body, const std::vector<BenchmarkMethod>& methods, const std::vector<BenchmarkMotion>& motions,
    const CompletionBenchmarkOptions& options, const std::map<std::string, BenchmarkTrial>& done = {},
    const std::function<void(const std::string& key, const BenchmarkTrial& trial)>& on_trial = {});

/// "METHOD|p=P|f=F|motion=I".
std::string trial_key(const std::string& method, int64_t points, int64_t frames, int64_t motion);

}  // namespace motionspace
