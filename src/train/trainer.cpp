// A training run (Section 3.3): the two phases' epochs over the training motions, validation,
// checkpoints and the summary.
#include "motionspace/train/trainer.h"

#include <ATen/core/Generator.h>
#include <ATen/CPUGeneratorImpl.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <torch/optim/adam.h>
#include <torch/serialize.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include "checkpoint.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/motion.h"
#include "motionspace/motion/vertex_error.h"
#include "motionspace/train/distributed.h"
#include "motionspace/train/train_step.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

}  // namespace

std::string TrainSummary::brief_report() const {
  std::ostringstream s;
  s.precision(3);
  s << "train: " << train_motions << " motions, validation: " << val_motions << "\n"
    << "phase 1: " << epochs_phase1 << " epochs, best validation error " << best_val_mm_phase1 << " mm, step " << step_ms_phase1
    << " ms (GradNorm " << gradnorm_ms_phase1 << " ms)\n"
    << "phase 2: " << epochs_phase2 << " epochs, best validation error " << best_val_mm_phase2 << " mm, step " << step_ms_phase2
    << " ms (GradNorm " << gradnorm_ms_phase2 << " ms)\n"
    << "time: " << seconds << " s" << (interrupted ? " (interrupted; resume with --resume)" : "");
  if (!prior.empty()) s << "\nsample prior: " << prior;
  if (world_size > 1)
    s << "\ndata-parallel: rank " << rank << " of " << world_size << ", all-reduce " << communication_ms_phase1 << " ms per phase-1 step, "
      << communication_ms_phase2 << " ms per phase-2 step, parameters fingerprint " << fmt::format("{:#018x}", parameters_fingerprint);
  return s.str();
}

std::pair<Cvae, MotionStats> initial_model(const AnchoredDataset& train_part, const TrainConfig& config) {
  Cvae model(config.model);
  // The linear start of the residual model is conditional on the βs the decoder sees.
  const int64_t conditioned_betas = config.morphology_init ? std::min<int64_t>(config.model.beta_dim(), train_part.betas.size(1)) : 0;
  const int64_t components = config.model.architecture() != "residual" ? 0
                             : config.init_components > 0       ? std::min(config.init_components, config.model.latent_dim())
                                                                : config.model.latent_dim();
  MotionStats stats = MotionStats::from_data(train_part.theta.cpu(), train_part.gamma.cpu(), train_part.tau.cpu(), components,
                                             train_part.betas.cpu().narrow(1, 0, conditioned_betas));
  model->set_stats(stats);
  return {model, stats};
}

namespace {

using namespace checkpoint;

/// The training and validation motions of a run, on its device for the whole run.
struct RunData {
  AnchoredDataset train_part, val_part;
  torch::Tensor tr_theta, tr_gamma, tr_tau, tr_betas;  ///< [S,N,J,6], [S,N,3], [S,N], [S,NB]
  torch::Tensor va_theta, va_gamma, va_tau, va_betas;
  int64_t num_train() const { return tr_theta.size(0); }
};

/// Step 1 of a run: split by source (never by frames) and record the split in split.json.
RunData split_run_data(const AnchoredDataset& data, const TrainConfig& config, BodyModelImpl& body, const TrainRunOptions& run) {
  const bool writes = !run.communicator || run.communicator->rank() == 0;
  RunData d;
  std::tie(d.train_part, d.val_part) = split_by_source(data, config, body);
  const auto dev = run.device;
  d.tr_theta = d.train_part.theta.to(dev), d.tr_gamma = d.train_part.gamma.to(dev), d.tr_tau = d.train_part.tau.to(dev);
  d.tr_betas = d.train_part.betas.to(dev);
  d.va_theta = d.val_part.theta.to(dev), d.va_gamma = d.val_part.gamma.to(dev), d.va_tau = d.val_part.tau.to(dev);
  d.va_betas = d.val_part.betas.to(dev);
  json split = {{"validation_sources", json::array()}, {"train_motions", d.num_train()}, {"validation_motions", d.val_part.size()}};
  const std::set<std::string> sources(d.val_part.sources.begin(), d.val_part.sources.end());
  for (const auto& s : sources) split["validation_sources"].push_back(s);
  if (writes) write_file_atomically((fs::path(run.run_dir) / "split.json").string(), split.dump(2) + "\n");
  return d;
}

/// One call of `train`: the model, its optimiser and GradNorm, and where the run is (RunState).
class TrainingRun {
 public:
  TrainingRun(const AnchoredDataset& data, BodyModelImpl& body, const TrainConfig& config, const TrainRunOptions& run)
      : config_(config),
        run_(run),
        body_(body),
        data_(split_run_data(data, config, body, run)),
        last_path_((fs::path(run.run_dir) / "last.pt").string()),
        shuffle_gen_(at::detail::createCPUGenerator(config.seed + 1)),
        comm_(run.communicator.get()) {
    torch::manual_seed(config.seed);
    auto [model, stats] = initial_model(data_.train_part, config);
    model_ = model;
    model_->to(run.device);
    trainer_ = std::make_unique<TrainStep>(model_, body, config, stats, run.device, run.communicator);
    steps_per_epoch_ = (data_.num_train() + config.batch_size - 1) / config.batch_size;
    if (comm_) join_ranks();
  }

  /// Step 2 (with --resume): model, optimiser, GradNorm, RNG states and the position in the epoch from last.pt.
  void resume();
  /// Step 3: the loops over both phases. @return false when stopped (last.pt saved)
  bool run_phases();
  /// Step 4: best.pt and config.json of a finished run; the summary.
  TrainSummary finish(bool completed, Clock::time_point start);

 private:
  /// Moves on to the next phase (fresh optimiser and GradNorm; phase 2 starts from the best phase-1 model).
  void next_phase();
  /// Data-parallel start: every rank has the same training data and rank 0's initial parameters.
  void join_ranks();
  /// Ranks compare their parameters bit for bit (a fingerprint); throws DistributedError when they diverged.
  /// @return the fingerprint
  uint64_t check_ranks_agree(const std::string& when);
  /// Whether this process writes the run folder: rank 0 (or the only process).
  bool writes() const { return !comm_ || comm_->rank() == 0; }
  /// One epoch's steps from st_.step on. @return false when stopped
  bool run_epoch(int epochs, double& seen, std::map<std::string, torch::Tensor>& sums);
  /// After an epoch: validation, best checkpoints, last.pt, log.jsonl, the callback's end-of-epoch report.
  /// @return false when the callback asks to stop
  bool end_epoch(int epochs, double lr, double seconds, double seen, const std::map<std::string, torch::Tensor>& sums);
  double validation_error_mm();
  bool stop_requested(const TrainProgress& progress) const;
  void save(const std::string& path) {
    if (writes()) save_checkpoint(path, *model_, trainer_->optimizer(), trainer_->gradnorm(), st_, config_, shuffle_gen_);
  }

  const TrainConfig& config_;
  const TrainRunOptions& run_;
  BodyModelImpl& body_;
  RunData data_;
  std::string last_path_;
  at::Generator shuffle_gen_;
  Cvae model_{nullptr};
  std::unique_ptr<TrainStep> trainer_;
  RunState st_;
  int64_t steps_per_epoch_ = 0;
  Clock::time_point last_loss_read_ = Clock::now();
  Communicator* comm_ = nullptr;  ///< the data-parallel job (null: one process)
  int64_t skipped_in_epoch_ = 0;  ///< steps skipped for a NaN/Inf loss or gradient this epoch
  int consecutive_skips_ = 0;
  /// Steps skipped in a row after which training stops: the run has diverged (or its data is bad).
  static constexpr int kMaxConsecutiveSkippedSteps = 20;
};

void TrainingRun::join_ranks() {
  // Ranks that differ in configuration or --resume would call different collectives and hang.
  const std::string settings = config_.to_json().dump() + (run_.resume ? " resume" : " fresh");
  comm_->check_same_on_all_ranks(static_cast<int64_t>(tensor_fingerprint({torch::from_blob(const_cast<char*>(settings.data()),
                                                                                           {static_cast<int64_t>(settings.size())}, torch::kByte)})),
                                 "the training configuration or --resume");
  const auto& d = data_;
  comm_->check_same_on_all_ranks(static_cast<int64_t>(tensor_fingerprint({d.tr_theta, d.tr_gamma, d.tr_tau, d.tr_betas, d.va_theta})),
                                 "the training data (same --data and --anchors on every rank?)");
  std::vector<torch::Tensor> state = model_->parameters();
  for (const auto& b : model_->buffers()) state.push_back(b);
  comm_->broadcast(state);
}

uint64_t TrainingRun::check_ranks_agree(const std::string& when) {
  std::vector<torch::Tensor> state = model_->parameters();
  state.push_back(trainer_->gradnorm().weights());  // GradNorm's ω too: the next step's loss depends on them
  const uint64_t fingerprint = tensor_fingerprint(state);
  if (comm_) comm_->check_same_on_all_ranks(static_cast<int64_t>(fingerprint), "the parameters " + when);
  return fingerprint;
}

void TrainingRun::resume() {
  torch::serialize::InputArchive a;
  if (!load_shared_archive(a, last_path_, comm_)) throw ParseError(last_path_, "", "checkpoint not found");
  const json meta = read_meta(a, last_path_);
  // Compared through from_json, so keys added since the checkpoint was written take their defaults.
  const auto differences = config_differences(TrainConfig::from_json(meta["config"]), config_);
  if (!differences.empty()) throw ParseError(last_path_, "config", "the run was trained with another configuration: " + differences);
  load_model_from(a, *model_, last_path_);
  st_.phase = meta["phase"];
  st_.epoch = meta["epoch"];
  st_.step = meta["step"];
  st_.best_phase1 = meta["best_phase1"];
  st_.best_phase2 = meta["best_phase2"];
  st_.log = meta["log"];
  for (int p = 0; p < 3; ++p) {
    st_.step_time[p] = meta["step_time"][p];
    st_.gradnorm_time[p] = meta["gradnorm_time"][p];
    st_.communication_time[p] = meta.contains("communication_time") ? meta["communication_time"][p].get<double>() : 0.0;
    st_.steps[p] = meta["steps"][p];
  }
  if (st_.phase == 2) trainer_->start_phase(2);
  try {
    torch::serialize::InputArchive o;
    a.read("optimizer", o);
    trainer_->optimizer().load(o);
    trainer_->gradnorm().load(a);
    torch::Tensor global_state, shuffle_state;
    a.read("rng_global", global_state);
    a.read("rng_shuffle", shuffle_state);
    auto global = at::detail::getDefaultCPUGenerator();
    global.set_state(global_state);
    shuffle_gen_.set_state(shuffle_state);
    a.read("permutation", st_.permutation);
    st_.permutation = st_.permutation.numel() ? st_.permutation.to(run_.device) : torch::Tensor();
  } catch (const c10::Error& e) {
    std::string what = e.what_without_backtrace();
    throw ParseError(last_path_, "optimizer", "corrupt checkpoint: " + what.substr(0, what.find('\n')));
  }
}

void TrainingRun::next_phase() {
  st_.phase += 1;
  st_.epoch = 0;
  st_.step = 0;
  st_.permutation = torch::Tensor();
  if (st_.phase != 2) return;
  trainer_->start_phase(2);
  const std::string phase1_best = (fs::path(run_.run_dir) / "phase1_best.pt").string();
  torch::serialize::InputArchive a;
  if (config_.epochs_phase2 > 0 && load_shared_archive(a, phase1_best, comm_)) load_model_from(a, *model_, phase1_best);
}

double TrainingRun::validation_error_mm() {
  // Sharded over the ranks: each measures its rows, and the motion-weighted means are summed.
  const int64_t motions = data_.va_theta.size(0);
  const BatchShard shard = comm_ ? BatchShard::of(motions, comm_->rank(), comm_->world_size()) : BatchShard{0, motions};
  double mean_mm = 0;
  if (shard.count > 0) {
    model_->eval();
    torch::NoGradGuard no_grad;
    auto rows = [&](const torch::Tensor& t) { return comm_ ? t.narrow(0, shard.begin, shard.count) : t; };
    auto out = model_->forward(rows(data_.va_theta), rows(data_.va_gamma), rows(data_.va_tau), rows(data_.va_betas));
    // A model blown up by a bad step decodes to NaN/Inf: infinitely wrong, never the best.
    const bool finite = torch::stack({out.motion.theta.isfinite().all(), out.motion.gamma.isfinite().all()}).all().item<bool>();
    mean_mm = finite ? vertex_error(body_, rows(data_.va_theta), rows(data_.va_gamma), out.motion.theta, out.motion.gamma, rows(data_.va_betas),
                                    16, trainer_->spatial_vertex_ids())
                           .mean_mm
                     : std::numeric_limits<double>::infinity();
    model_->train();
  }
  if (!comm_) return mean_mm;
  auto weighted = torch::full({1}, mean_mm * static_cast<double>(shard.count) / static_cast<double>(motions),
                              torch::TensorOptions().dtype(torch::kDouble).device(run_.device));
  comm_->all_reduce_sum({weighted});
  return weighted.item<double>();
}

bool TrainingRun::stop_requested(const TrainProgress& progress) const {
  const bool callback_stop = run_.callback && run_.callback(progress) == CallbackReturn::kStop;
  const bool stop = callback_stop || (run_.stop && run_.stop->load());
  // A stop seen by one rank stops every rank after the same step.
  return comm_ ? comm_->any(stop) : stop;
}

bool TrainingRun::run_epoch(int epochs, double& seen, std::map<std::string, torch::Tensor>& sums) {
  const int phase = st_.phase;
  const int64_t n_train = data_.num_train();
  for (; st_.step < steps_per_epoch_; ++st_.step) {
    const auto step_start = Clock::now();
    auto idx = st_.permutation.narrow(0, st_.step * config_.batch_size, std::min<int64_t>(config_.batch_size, n_train - st_.step * config_.batch_size));
    const MotionBatch batch{data_.tr_theta.index_select(0, idx), data_.tr_gamma.index_select(0, idx), data_.tr_tau.index_select(0, idx),
                            data_.tr_betas.index_select(0, idx)};
    StepLosses losses = trainer_->run(batch);
    const double n = static_cast<double>(idx.size(0));
    if (losses.skipped) {
      skipped_in_epoch_ += 1;
      if (++consecutive_skips_ >= kMaxConsecutiveSkippedSteps)
        throw std::runtime_error(fmt::format("training diverged: {} steps in a row had a NaN/Inf loss or gradient (phase {}, epoch {}, step {}) "
                                             "and were skipped; {} holds the last epoch's state (lower lr, or check the data)",
                                             consecutive_skips_, phase, st_.epoch + 1, st_.step + 1, last_path_));
    } else {
      consecutive_skips_ = 0;
      losses.parts["loss"] = losses.total;
      for (auto& [k, v] : losses.parts) sums[k] = sums.count(k) ? sums[k] + v.detach() * n : v.detach() * n;
      seen += n;
    }
    st_.step_time[phase] += seconds_since(step_start);
    st_.gradnorm_time[phase] += trainer_->last_gradnorm_seconds();
    st_.communication_time[phase] += trainer_->last_communication_seconds();
    st_.steps[phase] += 1;

    TrainProgress progress{phase, st_.epoch, epochs, st_.step + 1, steps_per_epoch_};
    progress.step_skipped = losses.skipped;
    progress.skipped_steps = skipped_in_epoch_;
    const double per_step = st_.step_time[phase] / static_cast<double>(st_.steps[phase]);
    progress.seconds_remaining = per_step * static_cast<double>((epochs - st_.epoch - 1) * steps_per_epoch_ + (steps_per_epoch_ - st_.step - 1));
    if (run_.callback && seen > 0 && seconds_since(last_loss_read_) >= run_.loss_interval_s) {  // the loss's host sync, rarely
      last_loss_read_ = Clock::now();
      progress.loss = sums["loss"].item<double>() / seen;
    }
    if (stop_requested(progress)) {
      st_.step += 1;
      save(last_path_);
      return false;
    }
  }
  return true;
}

bool TrainingRun::end_epoch(int epochs, double lr, double seconds, double seen, const std::map<std::string, torch::Tensor>& sums) {
  const int phase = st_.phase;
  const double val_mm = validation_error_mm();
  st_.epoch += 1;
  st_.step = 0;
  json record = {{"phase", phase}, {"epoch", st_.epoch}, {"lr", lr}, {"val_vertex_mm", val_mm}, {"seconds", seconds}};
  if (skipped_in_epoch_ > 0) record["skipped_steps"] = skipped_in_epoch_;
  skipped_in_epoch_ = 0;
  if (comm_) {
    record["world_size"] = comm_->world_size();
    record["parameters_fingerprint"] = fmt::format("{:#018x}", check_ranks_agree(fmt::format("after phase {} epoch {}", phase, st_.epoch)));
  }
  // An epoch resumed after its last step has no steps of its own left to average.
  if (seen > 0)
    for (auto& [k, v] : sums) record["train"][k] = v.item<double>() / seen;
  const auto weights = trainer_->gradnorm().weights().cpu();
  const std::vector<std::string> names = trainer_->weighted_terms();
  for (size_t i = 0; i < names.size(); ++i) record["weights"][names[i]] = weights[static_cast<int64_t>(i)].item<double>();
  st_.log.push_back(record);
  double& best = phase == 1 ? st_.best_phase1 : st_.best_phase2;
  if (val_mm < best) {
    best = val_mm;
    save((fs::path(run_.run_dir) / (phase == 1 ? "phase1_best.pt" : "best.pt")).string());
  }
  save(last_path_);
  std::string lines;
  for (const auto& r : st_.log) lines += r.dump() + "\n";
  if (writes()) write_file_atomically((fs::path(run_.run_dir) / "log.jsonl").string(), lines);

  TrainProgress progress{phase, st_.epoch, epochs, steps_per_epoch_, steps_per_epoch_};
  progress.loss = seen > 0 ? record["train"]["loss"].get<double>() : std::numeric_limits<double>::quiet_NaN();
  progress.end_of_epoch = true;
  progress.val_mm = val_mm;
  progress.best_mm = best;
  progress.epoch_seconds = seconds;
  return !stop_requested(progress);
}

bool TrainingRun::run_phases() {
  model_->train();
  while (st_.phase <= 2) {
    const int epochs = st_.phase == 1 ? config_.epochs_phase1 : config_.epochs_phase2;
    if (st_.epoch >= epochs) {
      next_phase();
      continue;
    }
    // Cosine learning-rate schedule over the phase.
    const double progress_fraction = epochs > 1 ? static_cast<double>(st_.epoch) / (epochs - 1) : 0.0;
    const double lr0 = st_.phase == 1 ? config_.lr : config_.lr_phase2;
    const double lr = lr0 * (config_.lr_final_fraction + (1 - config_.lr_final_fraction) * 0.5 * (1 + std::cos(M_PI * progress_fraction)));
    trainer_->set_learning_rate(lr);
    if (!st_.permutation.defined() || st_.step == 0)
      st_.permutation = torch::randperm(data_.num_train(), shuffle_gen_, torch::kLong).to(run_.device);
    const auto epoch_start = Clock::now();
    double seen = 0;
    std::map<std::string, torch::Tensor> sums;  // Σ over the epoch's motions, on the device
    if (!run_epoch(epochs, seen, sums)) return false;
    if (!end_epoch(epochs, lr, seconds_since(epoch_start), seen, sums)) {
      save(last_path_);
      return false;
    }
  }
  return true;
}

TrainSummary TrainingRun::finish(bool completed, Clock::time_point start) {
  TrainSummary summary;
  summary.train_motions = data_.num_train();
  summary.val_motions = data_.val_part.size();
  summary.interrupted = !completed;
  summary.world_size = comm_ ? comm_->world_size() : 1;
  summary.rank = comm_ ? comm_->rank() : 0;
  summary.parameters_fingerprint = check_ranks_agree("at the end");
  if (completed) {
    // Without phase 2 the phase-1 best is the best model.
    if (config_.epochs_phase2 == 0 && writes())
      fs::copy_file(fs::path(run_.run_dir) / "phase1_best.pt", fs::path(run_.run_dir) / "best.pt", fs::copy_options::overwrite_existing);
    if (writes()) write_file_atomically((fs::path(run_.run_dir) / "config.json").string(), config_.to_json().dump(2) + "\n");
    if (writes()) {
      try {
        summary.prior = fit_run_prior(run_.run_dir, data_.train_part, run_.device).description();
      } catch (const std::exception& e) {  // the training is done: sample falls back to N(0, I)
        summary.prior = std::string("not fitted (") + e.what() + "): z ~ N(0, I)";
      }
    }
    summary.epochs_phase1 = config_.epochs_phase1;
    summary.epochs_phase2 = config_.epochs_phase2;
    summary.best_val_mm_phase1 = st_.best_phase1;
    summary.best_val_mm_phase2 = config_.epochs_phase2 > 0 ? st_.best_phase2 : st_.best_phase1;
    for (int p = 1; p <= 2; ++p) {
      const double n = std::max<double>(1, static_cast<double>(st_.steps[p]));
      (p == 1 ? summary.step_ms_phase1 : summary.step_ms_phase2) = 1000 * st_.step_time[p] / n;
      (p == 1 ? summary.gradnorm_ms_phase1 : summary.gradnorm_ms_phase2) = 1000 * st_.gradnorm_time[p] / n;
      (p == 1 ? summary.communication_ms_phase1 : summary.communication_ms_phase2) = 1000 * st_.communication_time[p] / n;
    }
  }
  summary.seconds = seconds_since(start);
  return summary;
}

}  // namespace

TrainSummary train(const AnchoredDataset& data, BodyModelImpl& body, const TrainConfig& config_in, const TrainRunOptions& run) {
  const auto start = Clock::now();
  TrainConfig config = config_in;
  data.validate("training data");
  config.model.num_anchors(data.theta.size(1)).num_joints(data.theta.size(2));
  config.validate();
  // The square of each shard's mean KL does not sum to the square of the batch's.
  if (run.communicator && run.communicator->world_size() > 1 && config.kl_squared)
    throw std::invalid_argument("train config: kl_squared is not supported in data-parallel training");
  if (!run.communicator || run.communicator->rank() == 0) {  // only rank 0 writes
    fs::create_directories(run.run_dir);
    remove_stale_temporaries(run.run_dir);  // a killed run's half-written checkpoint
    if (!run.resume) fs::remove(fs::path(run.run_dir) / "prior.npz");  // an earlier run's
  }
  TrainingRun training(data, body, config, run);
  if (run.resume) training.resume();
  const bool completed = training.run_phases();
  return training.finish(completed, start);
}

}  // namespace motionspace
