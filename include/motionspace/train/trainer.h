#pragma once
/// @file trainer.h
/// Two-phase training of the motion space (Section 3.3).
///
/// Phase 1 minimises L_init = ω_pose L_pose + ω_trans L_trans + ω_time L_time + ω_KL L_KL on χ,
/// phase 2 L = ω_spatial L_spatial + ω_time L_time + ω_KL L_KL with L_spatial the squared vertex
/// error of the anchor meshes through the body model. The ω (except ω_KL = 0.01) are adapted by
/// GradNorm. Every squared error is summed over a motion's elements, (χ − χ̂)² as the paper writes
/// it, and averaged over the batch; Θ, Γ and 𝒯 are measured in units of each feature's standard
/// deviation over the training set (so ω_KL = 0.01 means the same whatever the units of χ),
/// vertices in metres. The paper writes "squared KL"; the standard KL is the default here and the squared
/// form is `kl_squared`.
///
/// A run folder holds `config.json`, `split.json` (validation sources), `log.jsonl` (one line per
/// epoch), `last.pt` (written atomically after every epoch and on a stop request: model, optimiser,
/// GradNorm state, RNG states, position in the epoch), `phase1_best.pt`, `best.pt` and
/// `prior.npz`, the latent distribution `sample` draws from (`LatentPrior`, fitted on the
/// training split's posteriors under best.pt when the run finishes).
#include <nlohmann/json_fwd.hpp>

#include <atomic>
#include <functional>
#include <limits>
#include <memory>
#include <string>

#include "motionspace/body/body_model.h"
#include "motionspace/callback.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/model/cvae.h"
#include "motionspace/model/latent_prior.h"
#include "motionspace/train/distributed.h"
#include "motionspace/train/gradnorm.h"

namespace motionspace {

/// Training configuration (JSON: `train --config`; every key optional).
struct TrainConfig {
  CvaeOptions model = CvaeOptions().hidden(256);  ///< latent_dim 64, beta_dim 8, hidden 256, architecture "residual"
  int epochs_phase1 = 30;          ///< epochs on the parameter loss
  int epochs_phase2 = 30;          ///< epochs on the vertex loss
  int batch_size = 32;             ///< motions per step
  double lr = 2e-4;                ///< Adam learning rate at the start of phase 1
  double lr_phase2 = 3e-4;         ///< at the start of phase 2 (it fine-tunes the phase-1 model)
  double lr_final_fraction = 0.1;  ///< cosine decay to lr·fraction at the end of each phase
  double kl_weight = 0.01;         ///< ω_KL (fixed, Section 3.3)
  bool kl_squared = false;         ///< the paper's "squared KL" instead of the standard KL
  GradNormOptions gradnorm;        ///< α = 1.5, lr = 0.025
  double val_fraction = 0.15;      ///< share of source files held out for validation
  uint64_t seed = 0;               ///< initialisation, split, shuffling and ε
  int spatial_vertices = 0;        ///< vertices in L_spatial (0 = all; K = every (V/K)-th vertex)
  double grad_clip = 10.0;         ///< global gradient-norm clip (0 = off)
  /// "residual" architecture: start from the linear *conditional* autoencoder (the decoder knows
  /// the least-squares effect of β on χ, `MotionStats::from_data`), so D(z, β) responds to
  /// morphology (Section 4.4). false: start from plain PCA; z then carries the body's effect too,
  /// reconstruction is closer but D barely depends on β (measured in docs/analysis.md).
  bool morphology_init = true;
  /// Principal directions the linear start uses, at most dim z (0 = dim z). The other latent
  /// dimensions start unused and are left to the non-linear part: whitening trailing,
  /// barely-sampled directions amplifies noise on held-out motions (measured in docs/model.md).
  int64_t init_components = 64;
  /// Train on every training motion and its left–right mirror image (`mirror_dataset`): twice
  /// the motions, left and right turns balanced. Validation motions are never mirrored.
  bool augment_mirror = false;
  /// Phase 2: weight of the foot-contact term (train_step.cpp, docs/plausibility.md): the
  /// horizontal speed² of ankle and foot joints near their lowest height, on decodes of latents
  /// mixed between two training motions of a batch. 0 = off (the paper's loss).
  double contact_weight = 0.0;
  /// Phase 2: weight of the foot-skate term (train_step.cpp, docs/plausibility.md): GMD's
  /// skating (a toe within 5 cm of the floor moving faster than 0.5 m/s) made smooth, on the same
  /// mixed decodes; a low fast toe may lift or slow down. 0 = off (the paper's loss).
  double skate_weight = 0.0;
  /// Phase 2: weight of the stance term (train_step.cpp, docs/plausibility.md): the horizontal
  /// speed² of the reconstructed ankle and foot joints where the training motion's own foot is
  /// down (contact taken from the data), so that a reconstruction's stance foot stands still. 0 =
  /// off (the paper's loss).
  double stance_weight = 0.0;
  std::string body = "procedural"; ///< body SPEC the run was trained with

  void validate() const;  ///< throws std::invalid_argument
  /// Every key with its type, range and help: the JSON reader and writer and `train`'s flags.
  static const OptionTable<TrainConfig>& table();
  nlohmann::json to_json() const;
  /// Reads the keys present in `j` over the defaults; unknown keys are an error.
  static TrainConfig from_json(const nlohmann::json& j);
};

/// What a training run reports.
struct TrainSummary {
  int epochs_phase1 = 0, epochs_phase2 = 0;     ///< epochs completed
  double best_val_mm_phase1 = 0, best_val_mm_phase2 = 0;  ///< mean per-vertex error on validation (mm)
  double seconds = 0;
  double step_ms_phase1 = 0, step_ms_phase2 = 0;          ///< mean training step time
  double gradnorm_ms_phase1 = 0, gradnorm_ms_phase2 = 0;  ///< GradNorm's share of a step
  int64_t train_motions = 0, val_motions = 0;
  bool interrupted = false;
  int world_size = 1, rank = 0;                           ///< the data-parallel job (1: one process)
  double communication_ms_phase1 = 0, communication_ms_phase2 = 0;  ///< a step's wait for the all-reduce
  /// `tensor_fingerprint` of the final parameters, which every rank of a job checked to be equal.
  uint64_t parameters_fingerprint = 0;
  std::string prior;  ///< the latent prior written to prior.npz (`LatentPrior::description`), or why none was
  std::string brief_report() const;
};

/// What `train` tells its callback after every step (as ceres' `IterationSummary`).
struct TrainProgress {
  int phase = 1;                 ///< 1 (parameter loss) or 2 (vertex loss)
  int epoch = 0;                 ///< epochs of this phase completed
  int epochs = 0;                ///< epochs of this phase
  int64_t step = 0;              ///< steps of the current epoch completed (steps_per_epoch at its end)
  int64_t steps_per_epoch = 0;
  /// Mean training loss of the epoch so far. Reading it waits for the device, so it is set at
  /// most every `TrainRunOptions::loss_interval_s` and at the end of every epoch; NaN otherwise.
  double loss = std::numeric_limits<double>::quiet_NaN();
  double seconds_remaining = 0;  ///< estimate for the rest of this phase
  /// Once per epoch, after validation: then `val_mm` (mean per-vertex error on the validation
  /// motions), `best_mm` (best of this phase so far) and `epoch_seconds` are set.
  bool end_of_epoch = false;
  double val_mm = 0, best_mm = 0, epoch_seconds = 0;
  /// This step had a NaN/Inf loss or gradient and changed nothing (`StepLosses::skipped`); 20 in
  /// a row end `train` with an error. `skipped_steps` counts this epoch's.
  bool step_skipped = false;
  int64_t skipped_steps = 0;
};

/// kStop saves last.pt; `train` returns with `interrupted = true` and `resume` continues exactly.
using TrainCallback = std::function<CallbackReturn(const TrainProgress&)>;

/// Options of one call of `train`.
struct TrainRunOptions {
  std::string run_dir;          ///< output folder
  bool resume = false;          ///< continue from run_dir/last.pt
  torch::Device device = torch::kCPU;
  TrainCallback callback;       ///< called after every step (none: silent)
  double loss_interval_s = 0.5; ///< how often `TrainProgress::loss` is read within an epoch
  /// Stop request polled after every step, e.g. `StopOnSignals::requested()` (process.h); the
  /// library installs no signal handler itself. Null: never.
  const std::atomic<bool>* stop = nullptr;
  /// Data-parallel training (distributed.h): this process is one rank of the job and computes its
  /// share of every global batch of `batch_size`; only rank 0 writes the run folder, and a run
  /// resumes from any world size. Null: one process.
  std::shared_ptr<Communicator> communicator;
};

/// Trains on `data` (anchored), writing the run folder. Throws ParseError for a corrupt or
/// mismatched checkpoint on resume. A stop request (`options.stop` or the callback) saves last.pt
/// and returns with `interrupted = true`.
TrainSummary train(const AnchoredDataset& data, BodyModelImpl& body, const TrainConfig& config, const TrainRunOptions& options);

/// The configuration a run folder trains with, from its `last.pt` (what `--resume` continues).
TrainConfig read_run_config(const std::string& run_dir);
/// The keys where two configurations differ, "model.hidden 256 vs 128, lr …" ("" when equal).
std::string config_differences(const TrainConfig& run, const TrainConfig& given);

/// A trained model loaded from a run folder.
struct TrainedModel {
  Cvae model{nullptr};
  TrainConfig config;
  /// What `sample` draws z from: `run_dir/prior.npz` for best.pt when the run has one (runs
  /// before it existed, and the other checkpoints, get N(0, I); `fit_run_prior` adds one).
  LatentPrior prior;
};
/// Loads `run_dir/<which>.pt` (which: best, phase1_best, last) in eval mode on `device`.
TrainedModel load_trained_model(const std::string& run_dir, const std::string& which = "best", torch::Device device = torch::kCPU);

/// Fits the latent prior of a run's best model on its training split (the training part of
/// `data`, as `split_by_source` makes it) and writes `run_dir/prior.npz`. @return the prior
LatentPrior fit_run_prior(const std::string& run_dir, const AnchoredDataset& train_part, torch::Device device,
                          const LatentPriorOptions& options = {});

/// Records where a run's training data came from (RUN/data.json: the file's absolute path and the
/// anchor count), so that `eval`, `bench` and the completion's candidate starts find it.
void write_training_data_record(const std::string& run_dir, const std::string& data_path, int64_t anchors);
/// The training data file a run recorded; ParseError when the run records none.
std::string read_training_data_record(const std::string& run_dir);

/// Indices of the motions whose source is held out for validation (by source, never by frames).
std::vector<int64_t> validation_split(const std::vector<std::string>& sources, double fraction, uint64_t seed);

/// {training set, validation part} of `data` as a run with `config` splits it (`validation_split`):
/// the training set is what the run trained on, with the mirror images when `augment_mirror`
/// (their root offsets from `body`), so baselines fitted on it see the same motions.
std::pair<AnchoredDataset, AnchoredDataset> split_by_source(const AnchoredDataset& data, const TrainConfig& config, BodyModelImpl& body);

/// The model a run starts from, before any step: normalisation from `train_part` and, for the
/// "residual" architecture, the linear conditional autoencoder fitted on it (`MotionStats::from_data`
/// with `init_components` directions and the decoder's βs). Parameters the linear start leaves
/// free are drawn from LibTorch's global generator. @return the model (CPU, training mode) and its statistics
std::pair<Cvae, MotionStats> initial_model(const AnchoredDataset& train_part, const TrainConfig& config);

}  // namespace motionspace
