// `motionspace train | encode | decode | sample | prior | interpolate`: learning and using the motion space.
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <set>

#include <fmt/format.h>

#include "cli.h"
#include "cli_options.h"
#include "motionspace/process.h"
#include "cli_eval.h"
#include "motionspace/analysis/reconstruction.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/mesh_io.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/foot_planting.h"
#include "motionspace/motion/motion_export.h"
#include "motionspace/train/distributed.h"
#include "motionspace/train/trainer.h"

namespace motionspace::cli {
namespace fs = std::filesystem;

void add_output_options(CLI::App* c, MotionOutputOptions& o) {
  c->add_option("--fps", o.fps, "frame rate of the AMASS-style npz playback")->capture_default_str();
  c->add_flag("!--no-glb", o.glb, "do not write animated .glb files");
  c->add_flag("--bvh", o.bvh, "also write each motion as .bvh (SMPL joint names, ZXY Euler angles, played back at --fps)");
  c->add_option("--bvh-unit", o.bvh_format.unit, "length unit of the .bvh files: m or cm")->capture_default_str()->check(CLI::IsMember({"m", "cm"}));
  c->add_option("--meshes", o.meshes, "also write every anchor mesh: obj or ply")->check(CLI::IsMember({"obj", "ply"}));
}

namespace {

struct ModelArgs {
  CommonOptions common;
  std::string data, body = "procedural", out, config, model, z, betas, betas_from, which = "best", prior = "fitted";
  int64_t prior_components = 0;
  std::string prior_kind = "posterior";
  bool resume = false, body_given = false;
  bool plant_feet = false;  // sample, decode: re-derive the root translation so stance feet do not slide
  int anchors = 100, count = 8, steps = 7;
  uint64_t seed = 0;
  int64_t from = 0, to = 1;
  std::string from_label, to_label;
  MotionOutputOptions output;
  // Data-parallel training: flags over the torchrun environment (unset: -1 / empty).
  int world_size = -1, rank = -1, local_rank = -1, master_port = -1;
  std::string master_addr, dist_backend;
  double dist_timeout = 300, dist_rendezvous_timeout = 300;
  nlohmann::json config_overrides = nlohmann::json::object();  // train: the TrainConfig flags given, over --config
};

TrainConfig read_config_file(const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw ParseError(path, "", std::string("invalid JSON: ") + e.what());
  }
  try {
    return TrainConfig::from_json(j);
  } catch (const std::invalid_argument& e) {
    throw ParseError(path, "", e.what());
  }
}

/// This process's place in a data-parallel job: MASTER_ADDR, MASTER_PORT, WORLD_SIZE, RANK and
/// LOCAL_RANK as torchrun sets them, each overridden by its flag.
DistributedOptions distributed_options(const ModelArgs& a) {
  const char* env_world = std::getenv("WORLD_SIZE");
  const bool requested = a.world_size > 1 || (env_world && *env_world && std::string(env_world) != "1");
  if (!requested) return DistributedOptions{};  // a plain run ignores stray launcher variables
  DistributedOptions d = DistributedOptions::from_environment();
  if (a.world_size >= 0) d.world_size = a.world_size;
  if (a.rank >= 0) d.rank = a.rank;
  if (a.local_rank >= 0) d.local_rank = a.local_rank;
  if (a.master_port >= 0) d.master_port = a.master_port;
  if (!a.master_addr.empty()) d.master_addr = a.master_addr;
  if (!a.dist_backend.empty()) d.backend = a.dist_backend;
  d.timeout_s = a.dist_timeout;
  d.rendezvous_timeout_s = a.dist_rendezvous_timeout;
  d.validate();
  return d;
}

/// --config, or with --resume and no --config the run's own configuration (and body), which in a
/// data-parallel job rank 0 reads and sends to the ranks that may not see the run folder.
TrainConfig train_configuration(const ModelArgs& a, Communicator* comm) {
  TrainConfig config;
  if (!a.config.empty()) {
    config = read_config_file(a.config);
  } else if (a.resume) {
    const bool reads = !comm || comm->rank() == 0;
    std::string text = reads ? read_run_config(a.out).to_json().dump() : "";
    if (comm) text = comm->broadcast_bytes(text);
    config = TrainConfig::from_json(nlohmann::json::parse(text));
  }
  if (a.body_given || !a.resume) config.body = a.body;
  TrainConfig::table().read_json(a.config_overrides, config, "train");
  config.validate();
  return config;
}

void run_train(const ModelArgs& a) {
  TrainRunOptions run;
  run.device = apply_common_options(a.common);
  run.run_dir = a.out;
  run.resume = a.resume;
  const DistributedOptions dist = distributed_options(a);
  // One GPU per rank of a machine: a plain `--device cuda` becomes cuda:LOCAL_RANK.
  if (dist.enabled() && run.device.is_cuda() && !run.device.has_index()) run.device = torch::Device(torch::kCUDA, dist.local_rank);
  const bool writer = dist.rank == 0;  // rank 0 prints progress and writes the run folder
  if (writer) run.callback = training_progress_printer();
  StopOnSignals stop;  // Ctrl-C or SIGTERM: last.pt is saved, --resume continues
  run.stop = &stop.requested();
  if (dist.enabled()) run.communicator = std::make_shared<Communicator>(dist, run.device);
  TrainConfig config = train_configuration(a, run.communicator.get());
  BodyModel body = load_body(config.body, run.device);
  auto data = load_anchored_or_raw(a.data, *body, a.anchors);
  auto summary = train(data, *body, config, run);
  run.communicator.reset();
  std::cout << summary.brief_report() << "\n";
  // Where the training data came from, for `eval` (its PCA baseline is fitted on the same split).
  if (writer) write_training_data_record(a.out, a.data, a.anchors);
  if (summary.interrupted) throw std::runtime_error("training interrupted; checkpoint saved in " + a.out + "/last.pt, continue with --resume");
  if (!writer) return;
  // Held-out reconstruction (the validation split, whole sources held out) against the PCA
  // baseline of Section 4.2 fitted on the training split.
  auto [train_part, test] = split_by_source(data, config, *body);
  if (test.size() > 0) {
    const auto comparison = compare_reconstruction(*body, a.out, train_part, test, run.device);
    std::set<std::string> sources(test.sources.begin(), test.sources.end());
    std::cout << comparison.brief_report();
    nlohmann::json j = {{"motions", test.size()}, {"sources", sources.size()}, {"pca_components", comparison.pca_components},
                        {"training_motions", comparison.training_motions}};
    for (const auto& r : comparison.rows) {
      j["mean_mm"][r.key] = r.error.mean_mm;
      j["median_mm"][r.key] = r.error.median_mm;
      j["squared_m2"][r.key] = r.error.squared_m2;
      j["per_frame_mm"][r.key] = to_doubles(r.error.per_anchor_mm);
    }
    write_file_atomically(a.out + "/heldout.json", j.dump(2) + "\n");
  }
}

void run_encode(const ModelArgs& a) {
  const auto dev = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, dev);
  BodyModel body = load_body(tm.config.body, dev);
  auto data = load_anchored_or_raw(a.data, *body, static_cast<int>(tm.config.model.num_anchors()));
  auto [mu, sigma] = encode_dataset(*tm.model, data, dev);
  NpzWriter w;
  w.add_string("format", "motionspace.encoding.v1");
  w.add("mu", mu);
  w.add("sigma", sigma);
  w.add("betas", data.betas);
  w.add("duration", data.tau.select(1, -1).contiguous());
  w.add_strings("labels", data.labels);
  w.add_strings("sources", data.sources);
  w.save(a.out);
  std::cout << "wrote " << a.out << " (" << data.size() << " motions, dim(z) = " << tm.config.model.latent_dim() << ")\n";
}

/// β for S motions: from a list, from a dataset (drawn with the seed), else the run's training
/// bodies (`draw`: drawn with the seed, as samples; otherwise their mean), else zeros.
torch::Tensor choose_betas(const ModelArgs& a, int64_t S, int64_t nb, const LatentPrior& prior, bool draw) {
  if (!a.betas.empty()) {
    const auto b = parse_numbers(a.betas, "--betas");
    if (static_cast<int64_t>(b.size()) > nb) throw ParseError("", "--betas", "at most " + std::to_string(nb) + " values, got " + std::to_string(b.size()));
    auto t = torch::zeros({nb});
    for (size_t i = 0; i < b.size(); ++i) t[static_cast<int64_t>(i)] = b[i];
    return t.unsqueeze(0).expand({S, nb}).clone();
  }
  auto gen = at::detail::createCPUGenerator(a.seed + 7);
  if (!a.betas_from.empty()) {
    const NpzFile f = NpzFile::load(a.betas_from);
    auto all = f.tensor("betas", torch::kFloat, {-1, -1});
    return fit_beta_width(all.index_select(0, torch::randint(all.size(0), {S}, gen, torch::kLong)), nb);
  }
  if (prior.has_betas()) return fit_beta_width(draw ? prior.sample_betas(S, gen) : prior.mean_betas().unsqueeze(0).expand({S, -1}), nb);
  std::cerr << "note: " << a.model << " keeps no training bodies (prior.npz): beta = 0 (`motionspace prior --model RUN` keeps them)\n";
  return torch::zeros({S, nb});
}

void print_wrote(const std::vector<std::string>& wrote) {
  std::cout << "wrote " << wrote.size() << " files";
  if (!wrote.empty()) std::cout << " (" << wrote.front() << " …)";
  std::cout << "\n";
}

void run_decode(const ModelArgs& a) {
  const auto dev = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, dev);
  BodyModel body = load_body(tm.config.body, dev);
  const int64_t Z = tm.config.model.latent_dim();
  torch::Tensor z;
  std::vector<std::string> labels;
  if (fs::exists(a.z)) {
    const NpzFile f = NpzFile::load(a.z);
    z = f.tensor(f.has("z") ? "z" : "mu", torch::kFloat, {-1, Z});
    if (f.has("labels")) labels = f.strings("labels");
  } else {
    const auto v = parse_numbers(a.z, "--z");
    if (static_cast<int64_t>(v.size()) != Z) throw ParseError("", "--z", "expected " + std::to_string(Z) + " values or an npz with 'z', got " + std::to_string(v.size()));
    z = torch::tensor(std::vector<float>(v.begin(), v.end())).unsqueeze(0);
  }
  auto betas = choose_betas(a, z.size(0), body->num_betas(), tm.prior, false);
  torch::NoGradGuard no_grad;
  auto m = tm.model->decode(z.to(dev), betas.to(dev));
  if (a.plant_feet) m = plant_feet(*body, m, betas);
  print_wrote(write_motions(a.out, "decoded", m, betas, labels, *body, a.output));
}

void run_sample(const ModelArgs& a) {
  const auto dev = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, dev);
  BodyModel body = load_body(tm.config.body, dev);
  auto gen = at::detail::createCPUGenerator(a.seed);
  if (a.prior == "fitted" && tm.prior.is_standard_normal())
    std::cerr << "note: " << a.model << " has no prior.npz for this checkpoint: z ~ N(0, I) (`motionspace prior --model RUN` fits one)\n";
  const LatentPrior prior = choose_prior(tm.prior, a.prior);
  torch::Tensor z, betas;
  if (a.betas.empty() && a.betas_from.empty() && prior.has_betas()) {
    auto body_gen = at::detail::createCPUGenerator(a.seed + 7);  // the same bodies as choose_betas draws
    std::tie(z, betas) = prior.sample_with_betas(a.count, gen, body_gen);
    betas = fit_beta_width(betas, body->num_betas());
  } else {
    z = prior.sample(a.count, gen);
    betas = choose_betas(a, a.count, body->num_betas(), tm.prior, true);
  }
  torch::NoGradGuard no_grad;
  auto m = tm.model->decode(z.to(dev), betas.to(dev));
  if (a.plant_feet) m = plant_feet(*body, m, betas);
  print_wrote(write_motions(a.out, "sample", m, betas, {}, *body, a.output));
}

/// Fits RUN/prior.npz on the run's training split (for runs trained before the prior existed).
void run_prior(const ModelArgs& a) {
  const auto dev = apply_common_options(a.common);
  const TrainConfig config = load_trained_model(a.model, "best", dev).config;
  BodyModel body = load_body(config.body, dev);
  const std::string data_path = a.data.empty() ? read_training_data_record(a.model) : a.data;
  auto data = load_anchored_or_raw(data_path, *body, static_cast<int>(config.model.num_anchors()));
  LatentPriorOptions options;
  options.components = a.prior_components;
  options.kind = latent_prior_kind_from_string(a.prior_kind);
  const LatentPrior prior = fit_run_prior(a.model, split_by_source(data, config, *body).first, dev, options);
  std::cout << "wrote " << (fs::path(a.model) / "prior.npz").string() << ": " << prior.description();
  if (prior.kind() == LatentPriorKind::kPosterior) std::cout << "; beside it (--prior mixture): " << prior.with_kind(LatentPriorKind::kMixture).description();
  std::cout << "\n";
}

int64_t pick(const AnchoredDataset& d, int64_t index, const std::string& label, const std::string& option) {
  if (!label.empty()) {
    for (int64_t i = 0; i < d.size(); ++i)
      if (d.labels[static_cast<size_t>(i)] == label) return i;
    throw ParseError("", option, "no motion labelled '" + label + "' in the dataset");
  }
  if (index < 0 || index >= d.size()) throw ParseError("", option, "expected an index in [0," + std::to_string(d.size()) + "), got " + std::to_string(index));
  return index;
}

void run_interpolate(const ModelArgs& a) {
  const auto dev = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, dev);
  BodyModel body = load_body(tm.config.body, dev);
  auto data = load_anchored_or_raw(a.data, *body, static_cast<int>(tm.config.model.num_anchors()));
  const int64_t s = pick(data, a.from, a.from_label, "--from"), t = pick(data, a.to, a.to_label, "--to");
  if (a.steps < 2) throw ParseError("", "--steps", "expected at least 2, got " + std::to_string(a.steps));
  auto idx = torch::tensor({s, t}, torch::kLong);
  auto [m, betas] = interpolate_motions(*tm.model, data.theta.index_select(0, idx).to(dev), data.gamma.index_select(0, idx).to(dev),
                                        data.tau.index_select(0, idx).to(dev), data.betas.index_select(0, idx).to(dev), a.steps);
  std::vector<std::string> labels;
  for (int i = 0; i < a.steps; ++i) labels.push_back(data.labels[static_cast<size_t>(s)] + "->" + data.labels[static_cast<size_t>(t)]);
  print_wrote(write_motions(a.out, "interp", m, betas.cpu(), labels, *body, a.output));
  auto d = m.tau.select(1, -1).cpu();
  std::cout << "durations (s):";
  for (int i = 0; i < a.steps; ++i) std::printf(" %.3f", d[i].item<double>());
  std::cout << "\n";
}

/// --model, --checkpoint and the common options of the commands that use a trained model.
void add_model_options(CLI::App* c, ModelArgs& args) {
  c->add_option("--model", args.model, "run folder of a trained model")->required();
  c->add_option("--checkpoint", args.which, "best | phase1_best | last")->capture_default_str();
  add_common_options(*c, args.common);
}

/// `train`, with every configuration key as a flag and the data-parallel launch options.
void add_train_command(CLI::App& app, const std::shared_ptr<ModelArgs>& args) {
  auto* tr = app.add_subcommand("train", "train the motion space (phase 1 on chi, phase 2 on vertices)");
  tr->add_option("--data", args->data, "anchored (or raw) dataset FILE.npz")->required();
  auto* train_body = tr->add_option("--body", args->body, "body SPEC (with --resume: the run's unless given)")->capture_default_str();
  tr->add_option("--out", args->out, "run folder")->required();
  tr->add_option("--config", args->config, "training configuration JSON (see docs/training.md; with --resume: the run's unless given)");
  add_table_overrides(tr, TrainConfig::table(), args->config_overrides, {"body"});  // every key also as a flag, over --config
  tr->add_option("--anchors", args->anchors, "anchors when --data is a raw dataset")->capture_default_str();
  tr->add_flag("--resume", args->resume, "continue from RUN_DIR/last.pt (from any world size)");
  // Data-parallel ranks, launched the torchrun way (scripts/launch-local.sh, docs/distributed.md).
  tr->add_option("--world-size", args->world_size, "processes in a data-parallel job (default: WORLD_SIZE, else 1)")->check(CLI::PositiveNumber);
  tr->add_option("--rank", args->rank, "this process's rank (default: RANK, else 0)")->check(CLI::NonNegativeNumber);
  tr->add_option("--local-rank", args->local_rank, "its rank on this machine, picks cuda:N (default: LOCAL_RANK, else 0)")->check(CLI::NonNegativeNumber);
  tr->add_option("--master-addr", args->master_addr, "host of rank 0 (default: MASTER_ADDR, else 127.0.0.1)");
  tr->add_option("--master-port", args->master_port, "port of rank 0's TCPStore (default: MASTER_PORT, else 29500)")->check(CLI::Range(1, 65535));
  tr->add_option("--dist-backend", args->dist_backend, "gloo | nccl (default: nccl for CUDA when built with it, else gloo)")
      ->check(CLI::IsMember({"gloo", "nccl"}));
  tr->add_option("--dist-timeout", args->dist_timeout, "seconds a collective waits for a peer before failing")->check(CLI::PositiveNumber)->capture_default_str();
  tr->add_option("--dist-rendezvous-timeout", args->dist_rendezvous_timeout, "seconds the ranks wait for each other to join")
      ->check(CLI::PositiveNumber)->capture_default_str();
  add_common_options(*tr, args->common);
  tr->callback([args, train_body] {
    args->body_given = train_body->count() > 0;
    run_train(*args);
  });
}

/// `encode` and `decode`.
void add_code_commands(CLI::App& app, const std::shared_ptr<ModelArgs>& args) {
  auto* enc = app.add_subcommand("encode", "encode a dataset: mu and sigma per motion, with labels (npz)");
  add_model_options(enc, *args);
  enc->add_option("--data", args->data, "dataset FILE.npz")->required();
  enc->add_option("--out", args->out, "output FILE.npz")->required();
  enc->callback([args] { run_encode(*args); });

  auto* dec = app.add_subcommand("decode", "decode latent vectors with a body shape into motions");
  add_model_options(dec, *args);
  dec->add_option("--z", args->z, "npz with 'z' or 'mu' [S,Z], or comma-separated values")->required();
  dec->add_option("--betas", args->betas, "shape coefficients (default: the mean of the run's training bodies)");
  dec->add_option("--betas-from", args->betas_from, "draw betas from this dataset instead");
  dec->add_option("--out", args->out, "output folder")->required();
  dec->add_flag("--plant-feet", args->plant_feet, "re-fit the root translation and the legs so that stance feet do not slide (docs/plausibility.md)");
  add_output_options(dec, args->output);
  dec->callback([args] { run_decode(*args); });
}

/// `sample` and `prior`: drawing from the space, and fitting what it draws from.
void add_sampling_commands(CLI::App& app, const std::shared_ptr<ModelArgs>& args) {
  auto* smp = app.add_subcommand("sample", "sample motions: z from the run's prior (its aggregate posterior, the mixture or N(0, I)); beta given, drawn from a dataset or from the training bodies");
  add_model_options(smp, *args);
  smp->add_option("--prior", args->prior,
                  "fitted: RUN/prior.npz as fitted (new runs: posterior); posterior: one training motion's N(mu, sigma^2) with its body; "
                  "mixture: the Gaussian mixture over the training mu; standard: N(0, I) as in the paper")
      ->check(CLI::IsMember({"fitted", "posterior", "mixture", "standard"}))
      ->capture_default_str();
  smp->add_option("--count", args->count, "motions")->capture_default_str();
  smp->add_flag("--plant-feet", args->plant_feet, "re-fit the root translation and the legs so that stance feet do not slide (docs/plausibility.md)");
  smp->add_option("--seed", args->seed, "random seed")->capture_default_str();
  smp->add_option("--betas", args->betas, "shape coefficients (default: bodies drawn from the run's training motions)");
  smp->add_option("--betas-from", args->betas_from, "draw betas from this dataset");
  smp->add_option("--out", args->out, "output folder")->required();
  add_output_options(smp, args->output);
  smp->callback([args] { run_sample(*args); });

  auto* pri = app.add_subcommand("prior", "fit RUN/prior.npz, the latent distribution sample draws from, on the run's training split");
  pri->add_option("--model", args->model, "run folder of a trained model")->required();
  pri->add_option("--data", args->data, "the run's training data (default: RUN/data.json's record)");
  pri->add_option("--components", args->prior_components, "mixture components (0: chosen by BIC)")->check(CLI::NonNegativeNumber)->capture_default_str();
  pri->add_option("--kind", args->prior_kind, "what `sample --prior fitted` draws from: posterior (the aggregate posterior) or mixture")
      ->check(CLI::IsMember({"posterior", "mixture"}))
      ->capture_default_str();
  add_common_options(*pri, args->common);
  pri->callback([args] { run_prior(*args); });
}

/// `interpolate`.
void add_interpolate_command(CLI::App& app, const std::shared_ptr<ModelArgs>& args) {
  auto* itp = app.add_subcommand("interpolate", "decode ((1-k) z_s + k z_t, (1-k) beta_s + k beta_t) for k in [0, 1]");
  add_model_options(itp, *args);
  itp->add_option("--data", args->data, "dataset FILE.npz")->required();
  itp->add_option("--from", args->from, "index of the start motion")->capture_default_str();
  itp->add_option("--to", args->to, "index of the target motion")->capture_default_str();
  itp->add_option("--from-label", args->from_label, "first motion with this label instead of --from");
  itp->add_option("--to-label", args->to_label, "first motion with this label instead of --to");
  itp->add_option("--steps", args->steps, "K interpolation steps (k = 0 … 1)")->capture_default_str();
  itp->add_option("--out", args->out, "output folder")->required();
  add_output_options(itp, args->output);
  itp->callback([args] { run_interpolate(*args); });
}

}  // namespace

void add_model_commands(CLI::App& app) {
  auto args = std::make_shared<ModelArgs>();
  add_train_command(app, args);
  add_code_commands(app, args);
  add_sampling_commands(app, args);
  add_interpolate_command(app, args);
}

}  // namespace motionspace::cli
