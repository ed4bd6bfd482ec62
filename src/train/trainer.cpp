#include "motionspace/train/trainer.h"

#include <ATen/core/Generator.h>
#include <ATen/CPUGeneratorImpl.h>
#include <nlohmann/json.hpp>
#include <torch/optim/adam.h>
#include <torch/serialize.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <set>
#include <sstream>

#include "motionspace/analysis/reconstruction.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/motion.h"
#include "motionspace/train/train_step.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

std::atomic<int> g_stop_signal{0};
extern "C" void on_stop_signal(int sig) { g_stop_signal = sig; }

/// Installs SIGINT/SIGTERM handlers for the lifetime of a training run.
struct SignalScope {
  using Handler = void (*)(int);
  Handler old_int, old_term;
  SignalScope() {
    g_stop_signal = 0;
    old_int = std::signal(SIGINT, on_stop_signal);
    old_term = std::signal(SIGTERM, on_stop_signal);
  }
  ~SignalScope() {
    std::signal(SIGINT, old_int);
    std::signal(SIGTERM, old_term);
  }
};

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

torch::Tensor string_to_tensor(const std::string& s) {
  return torch::from_blob(const_cast<char*>(s.data()), {static_cast<int64_t>(s.size())}, torch::kByte).clone();
}
std::string tensor_to_string(const torch::Tensor& t) {
  auto c = t.contiguous();
  return std::string(reinterpret_cast<const char*>(c.data_ptr<uint8_t>()), static_cast<size_t>(c.numel()));
}

std::string format_duration(double s) {
  char buf[32];
  if (s >= 3600) std::snprintf(buf, sizeof buf, "%dh%02dm", static_cast<int>(s / 3600), static_cast<int>(s / 60) % 60);
  else if (s >= 60) std::snprintf(buf, sizeof buf, "%dm%02ds", static_cast<int>(s / 60), static_cast<int>(s) % 60);
  else std::snprintf(buf, sizeof buf, "%.0fs", s);
  return buf;
}

/// Everything that defines where a run is: written to last.pt.
struct RunState {
  int phase = 1;           // 1 or 2; 3 = done
  int epoch = 0;           // completed epochs in the current phase
  int64_t step = 0;        // completed steps in the current epoch (resume mid-epoch)
  torch::Tensor permutation;  // of the current epoch
  double best_phase1 = 1e30, best_phase2 = 1e30;
  json log = json::array();
  double step_time[3] = {0, 0, 0}, gradnorm_time[3] = {0, 0, 0};
  int64_t steps[3] = {0, 0, 0};
};

void save_checkpoint(const std::string& path, CvaeImpl& model, torch::optim::Adam& optimizer, const GradNorm& gradnorm,
                     const RunState& st, const TrainConfig& config, at::Generator& shuffle_gen) {
  torch::serialize::OutputArchive a;
  torch::serialize::OutputArchive m;
  model.save(m);
  a.write("model", m);
  torch::serialize::OutputArchive o;
  optimizer.save(o);
  a.write("optimizer", o);
  gradnorm.save(a);
  json meta = {{"format", "motionspace.checkpoint.v1"}, {"phase", st.phase}, {"epoch", st.epoch}, {"step", st.step},
               {"best_phase1", st.best_phase1}, {"best_phase2", st.best_phase2}, {"log", st.log}, {"config", config.to_json()},
               {"step_time", st.step_time}, {"gradnorm_time", st.gradnorm_time}, {"steps", st.steps}};
  a.write("meta", string_to_tensor(meta.dump()));
  a.write("rng_global", at::detail::getDefaultCPUGenerator().get_state());
  a.write("rng_shuffle", shuffle_gen.get_state());
  a.write("permutation", st.permutation.defined() ? st.permutation.to(torch::kCPU) : torch::empty({0}, torch::kLong));
  write_atomically(path, [&](const std::string& tmp) { a.save_to(tmp); });
}

json read_meta(torch::serialize::InputArchive& a, const std::string& path) {
  torch::Tensor t;
  a.read("meta", t);
  json meta;
  try {
    meta = json::parse(tensor_to_string(t));
  } catch (const std::exception& e) {
    throw ParseError(path, "meta", std::string("corrupt checkpoint metadata: ") + e.what());
  }
  if (meta.value("format", "") != "motionspace.checkpoint.v1") throw ParseError(path, "meta", "not a motionspace checkpoint");
  return meta;
}

void load_archive(torch::serialize::InputArchive& a, const std::string& path) {
  if (!fs::exists(path)) throw ParseError(path, "", "checkpoint not found");
  try {
    a.load_from(path);
  } catch (const c10::Error& e) {
    throw ParseError(path, "", "corrupt checkpoint (cannot be read as a LibTorch archive)");
  }
}

void load_model_from(torch::serialize::InputArchive& a, CvaeImpl& model, const std::string& path) {
  try {
    torch::serialize::InputArchive m;
    a.read("model", m);
    model.load(m);
  } catch (const c10::Error& e) {
    std::string what = e.what_without_backtrace();
    throw ParseError(path, "model", "checkpoint does not match the configured model: " + what.substr(0, what.find('\n')));
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
void TrainConfig::validate() const {
  model.validate();
  auto fail = [](const std::string& m) { throw std::invalid_argument("train config: " + m); };
  if (epochs_phase1 < 0 || epochs_phase2 < 0 || epochs_phase1 + epochs_phase2 == 0) fail("epochs_phase1/epochs_phase2 must be >= 0, not both 0");
  if (batch_size < 1) fail("batch_size must be >= 1");
  if (!(lr > 0) || !(lr_phase2 > 0) || !(lr_final_fraction > 0 && lr_final_fraction <= 1)) fail("lr, lr_phase2 > 0 and lr_final_fraction in (0, 1] required");
  if (!(kl_weight >= 0)) fail("kl_weight must be >= 0");
  if (!(val_fraction > 0 && val_fraction < 1)) fail("val_fraction must be in (0, 1)");
  if (spatial_vertices < 0) fail("spatial_vertices must be >= 0");
  if (!(grad_clip >= 0)) fail("grad_clip must be >= 0");
  if (init_components < 0) fail("init_components must be >= 0");
  gradnorm.validate();
}

json TrainConfig::to_json() const {
  return {{"model", {{"latent_dim", model.latent_dim()}, {"beta_dim", model.beta_dim()}, {"hidden", model.hidden()},
                     {"architecture", model.architecture()}, {"num_anchors", model.num_anchors()}, {"num_joints", model.num_joints()}}},
          {"epochs_phase1", epochs_phase1}, {"epochs_phase2", epochs_phase2}, {"batch_size", batch_size}, {"lr", lr}, {"lr_phase2", lr_phase2},
          {"lr_final_fraction", lr_final_fraction}, {"kl_weight", kl_weight}, {"kl_squared", kl_squared},
          {"gradnorm", {{"alpha", gradnorm.alpha}, {"lr", gradnorm.lr}, {"enabled", gradnorm.enabled}, {"min_weight", gradnorm.min_weight}}},
          {"val_fraction", val_fraction}, {"seed", seed}, {"spatial_vertices", spatial_vertices}, {"grad_clip", grad_clip},
          {"morphology_init", morphology_init}, {"init_components", init_components}, {"augment_mirror", augment_mirror}, {"body", body}};
}

TrainConfig TrainConfig::from_json(const json& j) {
  TrainConfig c;
  static const std::set<std::string> top = {"model", "epochs_phase1", "epochs_phase2", "batch_size", "lr", "lr_phase2", "lr_final_fraction",
                                            "kl_weight", "kl_squared", "gradnorm", "val_fraction", "seed", "spatial_vertices",
                                            "grad_clip", "morphology_init", "init_components", "augment_mirror", "body"};
  if (!j.is_object()) throw std::invalid_argument("train config: expected a JSON object");
  for (const auto& [k, v] : j.items())
    if (!top.count(k)) throw std::invalid_argument("train config: unknown key '" + k + "'");
  try {
    if (j.contains("model")) {
      const auto& m = j["model"];
      for (const auto& [k, v] : m.items())
        if (k != "latent_dim" && k != "beta_dim" && k != "hidden" && k != "architecture" && k != "num_anchors" && k != "num_joints")
          throw std::invalid_argument("train config: unknown key 'model." + k + "'");
      if (m.contains("latent_dim")) c.model.latent_dim(m["latent_dim"].get<int64_t>());
      if (m.contains("beta_dim")) c.model.beta_dim(m["beta_dim"].get<int64_t>());
      if (m.contains("hidden")) c.model.hidden(m["hidden"].get<int64_t>());
      if (m.contains("architecture")) c.model.architecture(m["architecture"].get<std::string>());
      if (m.contains("num_anchors")) c.model.num_anchors(m["num_anchors"].get<int64_t>());
      if (m.contains("num_joints")) c.model.num_joints(m["num_joints"].get<int64_t>());
    }
    c.epochs_phase1 = j.value("epochs_phase1", c.epochs_phase1);
    c.epochs_phase2 = j.value("epochs_phase2", c.epochs_phase2);
    c.batch_size = j.value("batch_size", c.batch_size);
    c.lr = j.value("lr", c.lr);
    c.lr_phase2 = j.value("lr_phase2", c.lr_phase2);
    c.lr_final_fraction = j.value("lr_final_fraction", c.lr_final_fraction);
    c.kl_weight = j.value("kl_weight", c.kl_weight);
    c.kl_squared = j.value("kl_squared", c.kl_squared);
    if (j.contains("gradnorm")) {
      const auto& g = j["gradnorm"];
      for (const auto& [k, v] : g.items())
        if (k != "alpha" && k != "lr" && k != "enabled" && k != "min_weight") throw std::invalid_argument("train config: unknown key 'gradnorm." + k + "'");
      c.gradnorm.alpha = g.value("alpha", c.gradnorm.alpha);
      c.gradnorm.lr = g.value("lr", c.gradnorm.lr);
      c.gradnorm.enabled = g.value("enabled", c.gradnorm.enabled);
      c.gradnorm.min_weight = g.value("min_weight", c.gradnorm.min_weight);
    }
    c.val_fraction = j.value("val_fraction", c.val_fraction);
    c.seed = j.value("seed", c.seed);
    c.spatial_vertices = j.value("spatial_vertices", c.spatial_vertices);
    c.morphology_init = j.value("morphology_init", c.morphology_init);
    c.init_components = j.value("init_components", c.init_components);
    c.grad_clip = j.value("grad_clip", c.grad_clip);
    c.augment_mirror = j.value("augment_mirror", c.augment_mirror);
    c.body = j.value("body", c.body);
  } catch (const json::exception& e) {
    throw std::invalid_argument(std::string("train config: ") + e.what());
  }
  c.validate();
  return c;
}

std::string TrainSummary::brief_report() const {
  std::ostringstream s;
  s.precision(3);
  s << "train: " << train_motions << " motions, validation: " << val_motions << "\n"
    << "phase 1: " << epochs_phase1 << " epochs, best validation error " << best_val_mm_phase1 << " mm, step " << step_ms_phase1
    << " ms (GradNorm " << gradnorm_ms_phase1 << " ms)\n"
    << "phase 2: " << epochs_phase2 << " epochs, best validation error " << best_val_mm_phase2 << " mm, step " << step_ms_phase2
    << " ms (GradNorm " << gradnorm_ms_phase2 << " ms)\n"
    << "time: " << seconds << " s" << (interrupted ? " (interrupted; resume with --resume)" : "");
  return s.str();
}

std::vector<int64_t> validation_split(const std::vector<std::string>& sources, double fraction, uint64_t seed) {
  std::vector<std::string> unique(sources.begin(), sources.end());
  std::sort(unique.begin(), unique.end());
  unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
  auto gen = at::detail::createCPUGenerator(seed ^ 0x5eed5ULL);
  auto perm = torch::randperm(static_cast<int64_t>(unique.size()), gen, torch::kLong);
  const int64_t n_val = std::max<int64_t>(1, static_cast<int64_t>(std::llround(fraction * static_cast<double>(unique.size()))));
  std::set<std::string> val;
  for (int64_t i = 0; i < n_val && i < static_cast<int64_t>(unique.size()) - 1; ++i) val.insert(unique[static_cast<size_t>(perm[i].item<int64_t>())]);
  std::vector<int64_t> idx;
  for (size_t i = 0; i < sources.size(); ++i)
    if (val.count(sources[i])) idx.push_back(static_cast<int64_t>(i));
  return idx;
}

std::pair<AnchoredDataset, AnchoredDataset> split_by_source(const AnchoredDataset& data, const TrainConfig& config, BodyModelImpl& body) {
  const auto val = validation_split(data.sources, config.val_fraction, config.seed);
  std::vector<bool> is_val(static_cast<size_t>(data.size()), false);
  for (int64_t i : val) is_val[static_cast<size_t>(i)] = true;
  std::vector<int64_t> tr;
  for (int64_t i = 0; i < data.size(); ++i)
    if (!is_val[static_cast<size_t>(i)]) tr.push_back(i);
  if (tr.empty()) throw std::invalid_argument("train: no training motions left after the validation split");
  AnchoredDataset train_part = data.subset(tr);
  if (config.augment_mirror) train_part = concatenate(train_part, mirror_dataset(train_part, body));
  return {train_part, data.subset(val)};
}

std::pair<Cvae, MotionStats> initial_model(const AnchoredDataset& train_part, const TrainConfig& config) {
  Cvae model(config.model);
  // The linear start of the residual model is conditional on the βs the decoder sees.
  const int64_t kb = config.morphology_init ? std::min<int64_t>(config.model.beta_dim(), train_part.betas.size(1)) : 0;
  const int64_t components = config.model.architecture() != "residual" ? 0
                             : config.init_components > 0       ? std::min(config.init_components, config.model.latent_dim())
                                                                : config.model.latent_dim();
  MotionStats stats = MotionStats::from_data(train_part.theta.cpu(), train_part.gamma.cpu(), train_part.tau.cpu(), components,
                                             train_part.betas.cpu().narrow(1, 0, kb));
  model->set_stats(stats);
  return {model, stats};
}

// ---------------------------------------------------------------------------------------------
TrainSummary train(const AnchoredDataset& data, BodyModel& body, const TrainConfig& config_in, const TrainRunOptions& run) {
  const auto t_start = Clock::now();
  TrainConfig config = config_in;
  data.validate("training data");
  config.model.num_anchors(data.theta.size(1)).num_joints(data.theta.size(2));
  config.validate();
  const auto dev = run.device;
  fs::create_directories(run.run_dir);
  const std::string last_path = (fs::path(run.run_dir) / "last.pt").string();

  // 1. Split by source; training tensors live on the device for the whole run.
  const auto [train_part, val_part] = split_by_source(data, config, *body);
  const auto tr_theta = train_part.theta.to(dev), tr_gamma = train_part.gamma.to(dev), tr_tau = train_part.tau.to(dev),
             tr_betas = train_part.betas.to(dev);
  const auto va_theta = val_part.theta.to(dev), va_gamma = val_part.gamma.to(dev), va_betas = val_part.betas.to(dev),
             va_tau = val_part.tau.to(dev);
  const int64_t n_train = tr_theta.size(0);
  {
    json split = {{"validation_sources", json::array()}, {"train_motions", n_train}, {"validation_motions", val_part.size()}};
    std::set<std::string> vs(val_part.sources.begin(), val_part.sources.end());
    for (const auto& s : vs) split["validation_sources"].push_back(s);
    write_file_atomically((fs::path(run.run_dir) / "split.json").string(), split.dump(2) + "\n");
  }

  // 2. Model, optimiser, GradNorm, RNG.
  torch::manual_seed(config.seed);
  auto initial = initial_model(train_part, config);
  Cvae model = initial.first;
  const MotionStats stats = initial.second;
  model->to(dev);
  auto shuffle_gen = at::detail::createCPUGenerator(config.seed + 1);
  TrainStep trainer(model, body, config, stats, dev);
  RunState st;

  // 3. Resume.
  if (run.resume) {
    torch::serialize::InputArchive a;
    load_archive(a, last_path);
    const json meta = read_meta(a, last_path);
    // Compared through from_json, so keys added since the checkpoint was written take their defaults.
    if (TrainConfig::from_json(meta["config"]).to_json() != config.to_json())
      throw ParseError(last_path, "config", "the checkpoint was trained with another configuration: " + meta["config"].dump() +
                                                " (now " + config.to_json().dump() + ")");
    load_model_from(a, *model, last_path);
    st.phase = meta["phase"];
    st.epoch = meta["epoch"];
    st.step = meta["step"];
    st.best_phase1 = meta["best_phase1"];
    st.best_phase2 = meta["best_phase2"];
    st.log = meta["log"];
    for (int p = 0; p < 3; ++p) {
      st.step_time[p] = meta["step_time"][p];
      st.gradnorm_time[p] = meta["gradnorm_time"][p];
      st.steps[p] = meta["steps"][p];
    }
    if (st.phase == 2) trainer.start_phase(2);
    try {
      torch::serialize::InputArchive o;
      a.read("optimizer", o);
      trainer.optimizer().load(o);
      trainer.gradnorm().load(a);
      torch::Tensor g, s;
      a.read("rng_global", g);
      a.read("rng_shuffle", s);
      {
        auto global = at::detail::getDefaultCPUGenerator();
        global.set_state(g);
      }
      shuffle_gen.set_state(s);
      a.read("permutation", st.permutation);
      st.permutation = st.permutation.numel() ? st.permutation.to(dev) : torch::Tensor();
    } catch (const c10::Error& e) {
      std::string what = e.what_without_backtrace();
      throw ParseError(last_path, "optimizer", "corrupt checkpoint: " + what.substr(0, what.find('\n')));
    }
  }

  // 4. The loops.
  SignalScope signals;
  TrainSummary summary;
  summary.train_motions = n_train;
  summary.val_motions = val_part.size();
  const bool tty = run.progress && ::isatty(STDERR_FILENO);
  auto last_progress = Clock::now();
  const int64_t steps_per_epoch = (n_train + config.batch_size - 1) / config.batch_size;
  auto validate = [&]() {
    model->eval();
    torch::NoGradGuard no_grad;
    auto out = model->forward(va_theta, va_gamma, va_tau, va_betas);
    auto err = vertex_error(*body, va_theta, va_gamma, out.motion.theta, out.motion.gamma, va_betas, 16, trainer.spatial_vertex_ids());
    model->train();
    return err.mean_mm;
  };
  model->train();
  while (st.phase <= 2) {
    const int phase = st.phase;
    const int epochs = phase == 1 ? config.epochs_phase1 : config.epochs_phase2;
    if (st.epoch >= epochs) {
      // Phase finished: move on (fresh optimiser and GradNorm for the new loss).
      st.phase += 1;
      st.epoch = 0;
      st.step = 0;
      st.permutation = torch::Tensor();
      if (st.phase == 2) {
        trainer.start_phase(2);
        if (config.epochs_phase2 > 0 && fs::exists(fs::path(run.run_dir) / "phase1_best.pt")) {
          // Phase 2 starts from the best phase-1 model.
          torch::serialize::InputArchive a;
          load_archive(a, (fs::path(run.run_dir) / "phase1_best.pt").string());
          load_model_from(a, *model, (fs::path(run.run_dir) / "phase1_best.pt").string());
        }
      }
      continue;
    }
    // Cosine learning-rate schedule over the phase.
    const double progress_frac = epochs > 1 ? static_cast<double>(st.epoch) / (epochs - 1) : 0.0;
    const double lr0 = phase == 1 ? config.lr : config.lr_phase2;
    const double lr = lr0 * (config.lr_final_fraction + (1 - config.lr_final_fraction) * 0.5 * (1 + std::cos(M_PI * progress_frac)));
    trainer.set_learning_rate(lr);
    if (!st.permutation.defined() || st.step == 0) st.permutation = torch::randperm(n_train, shuffle_gen, torch::kLong).to(dev);
    const auto t_epoch = Clock::now();
    double seen = 0;
    std::map<std::string, torch::Tensor> acc;  // Σ over the epoch's motions, on the device
    for (; st.step < steps_per_epoch; ++st.step) {
      const auto t_step = Clock::now();
      auto idx = st.permutation.narrow(0, st.step * config.batch_size, std::min<int64_t>(config.batch_size, n_train - st.step * config.batch_size));
      const MotionBatch batch{tr_theta.index_select(0, idx), tr_gamma.index_select(0, idx), tr_tau.index_select(0, idx),
                              tr_betas.index_select(0, idx)};
      StepLosses losses = trainer.run(batch);
      const double n = static_cast<double>(idx.size(0));
      losses.parts["loss"] = losses.total;
      for (auto& [k, v] : losses.parts) acc[k] = acc.count(k) ? acc[k] + v.detach() * n : v.detach() * n;
      seen += n;
      st.step_time[phase] += seconds_since(t_step);
      st.gradnorm_time[phase] += trainer.last_gradnorm_seconds();
      st.steps[phase] += 1;
      if (tty && seconds_since(last_progress) > 0.5) {  // the display's host sync, at most twice a second
        last_progress = Clock::now();
        const double frac = static_cast<double>(st.step + 1) / steps_per_epoch;
        const double per_step = st.step_time[phase] / static_cast<double>(st.steps[phase]);
        const double remaining = per_step * static_cast<double>((epochs - st.epoch - 1) * steps_per_epoch + (steps_per_epoch - st.step - 1));
        const int bar = static_cast<int>(frac * 24);
        std::fprintf(stderr, "\r[phase %d] epoch %d/%d [%s%s] %3.0f%% ETA %s loss %.4g   ", phase, st.epoch + 1, epochs,
                     std::string(static_cast<size_t>(bar), '#').c_str(), std::string(static_cast<size_t>(24 - bar), '.').c_str(), 100 * frac,
                     format_duration(remaining).c_str(), acc["loss"].item<double>() / seen);
        std::fflush(stderr);
      }
      if (g_stop_signal || (run.stop_after_steps >= 0 && st.steps[1] + st.steps[2] >= run.stop_after_steps)) {
        st.step += 1;
        save_checkpoint(last_path, *model, trainer.optimizer(), trainer.gradnorm(), st, config, shuffle_gen);
        if (tty) std::fprintf(stderr, "\n");
        summary.interrupted = true;
        summary.seconds = seconds_since(t_start);
        return summary;
      }
    }
    // End of epoch: validation, best checkpoints, last.pt, log.
    const double val_mm = validate();
    st.epoch += 1;
    st.step = 0;
    json rec = {{"phase", phase}, {"epoch", st.epoch}, {"lr", lr}, {"val_vertex_mm", val_mm}, {"seconds", seconds_since(t_epoch)}};
    for (auto& [k, v] : acc) rec["train"][k] = v.item<double>() / seen;
    auto w = trainer.gradnorm().weights().cpu();
    const std::vector<std::string> names = trainer.weighted_terms();
    for (size_t i = 0; i < names.size(); ++i) rec["weights"][names[i]] = w[static_cast<int64_t>(i)].item<double>();
    st.log.push_back(rec);
    double& best = phase == 1 ? st.best_phase1 : st.best_phase2;
    if (val_mm < best) {
      best = val_mm;
      save_checkpoint((fs::path(run.run_dir) / (phase == 1 ? "phase1_best.pt" : "best.pt")).string(), *model, trainer.optimizer(),
                      trainer.gradnorm(), st, config, shuffle_gen);
    }
    save_checkpoint(last_path, *model, trainer.optimizer(), trainer.gradnorm(), st, config, shuffle_gen);
    std::string lines;
    for (const auto& r : st.log) lines += r.dump() + "\n";
    write_file_atomically((fs::path(run.run_dir) / "log.jsonl").string(), lines);
    if (run.progress) {
      if (tty) std::fprintf(stderr, "\r");
      std::fprintf(stderr, "[phase %d] epoch %d/%d loss %.4g val %.1f mm (best %.1f) %.1fs%s\n", phase, st.epoch, epochs, acc["loss"].item<double>() / seen,
                   val_mm, best, seconds_since(t_epoch), tty ? "                    " : "");
    }
  }
  // 5. Without phase 2 the phase-1 best is the best model.
  if (config.epochs_phase2 == 0) fs::copy_file(fs::path(run.run_dir) / "phase1_best.pt", fs::path(run.run_dir) / "best.pt", fs::copy_options::overwrite_existing);
  write_file_atomically((fs::path(run.run_dir) / "config.json").string(), config.to_json().dump(2) + "\n");
  summary.epochs_phase1 = config.epochs_phase1;
  summary.epochs_phase2 = config.epochs_phase2;
  summary.best_val_mm_phase1 = st.best_phase1;
  summary.best_val_mm_phase2 = config.epochs_phase2 > 0 ? st.best_phase2 : st.best_phase1;
  for (int p = 1; p <= 2; ++p) {
    const double n = std::max<double>(1, static_cast<double>(st.steps[p]));
    (p == 1 ? summary.step_ms_phase1 : summary.step_ms_phase2) = 1000 * st.step_time[p] / n;
    (p == 1 ? summary.gradnorm_ms_phase1 : summary.gradnorm_ms_phase2) = 1000 * st.gradnorm_time[p] / n;
  }
  summary.seconds = seconds_since(t_start);
  return summary;
}

TrainedModel load_trained_model(const std::string& run_dir, const std::string& which, torch::Device device) {
  const std::string path = (fs::path(run_dir) / (which + ".pt")).string();
  torch::serialize::InputArchive a;
  load_archive(a, path);
  const json meta = read_meta(a, path);
  TrainedModel t;
  try {
    t.config = TrainConfig::from_json(meta["config"]);
  } catch (const std::invalid_argument& e) {
    throw ParseError(path, "config", e.what());
  }
  t.model = Cvae(t.config.model);
  load_model_from(a, *t.model, path);
  t.model->to(device);
  t.model->eval();
  return t;
}

}  // namespace motionspace
