// `motionspace bench completion`: the Table 1 protocol (Section 5.3) on simulated scans of held-out motions.
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <set>
#include <sstream>

#include <fmt/format.h>

#include "cli.h"
#include "cli_eval.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/complete/completion_benchmark.h"
#include "motionspace/model/latent_prior.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/io/point_cloud.h"

namespace motionspace::cli {
namespace {

namespace fs = std::filesystem;

struct BenchArgs {
  EvalArgs eval;                    // --data, --split, --train, --out, device
  std::vector<std::string> models;  // one row per run
  std::string which = "best", points = "0,50,100,1000,10000", frames = "5,20,100", methods = "ours,pca,static";
  double noise_mm = 2.0;
  int64_t pca_components = 0;  // 0: dim z + dim β of the first run
  int64_t candidates = 32;     // prototypes of the training motions tried as starts
  bool quick = false;          // 2 motions, p ∈ {0, 100, 10 000}, f ∈ {5, N}
  CompletionBenchmarkOptions options;
};

std::vector<int64_t> parse_counts(const std::string& text, const std::string& option) {
  std::vector<int64_t> out;
  for (double v : parse_numbers(text, option)) {
    if (v != std::floor(v) || v < 0) throw ParseError("", option, fmt::format("expected non-negative integers, got {}", v));
    out.push_back(static_cast<int64_t>(v));
  }
  if (out.empty()) throw ParseError("", option, "expected at least one value");
  return out;
}

/// The protocol a run of the benchmark is resumed under: its own settings, and every completion
/// option by the option table's names (a rerun that changes any of them starts afresh).
nlohmann::json options_json(const BenchArgs& a, const std::string& data) {
  const auto& o = a.options;
  return {{"models", a.models}, {"checkpoint", a.which}, {"data", fs::absolute(data).string()}, {"split", a.eval.split},
          {"methods", a.methods}, {"points", o.points}, {"frames", o.frames}, {"grid", o.grid}, {"markers", o.markers},
          {"noise_m", o.noise_std}, {"timestamps", o.timestamps}, {"motions", o.motions}, {"seed", o.seed},
          {"pca_components", a.pca_components}, {"candidates", a.candidates}, {"static_iterations", o.static_fit.iterations},
          {"completion", CompletionOptions::table().to_json(o.completion)}};
}

/// --methods as a set of ours, pca, static.
std::set<std::string> parse_methods(const std::string& text) {
  std::set<std::string> methods;
  std::stringstream list(text);
  for (std::string method; std::getline(list, method, ',');) {
    if (method != "ours" && method != "pca" && method != "static") throw ParseError("", "--methods", "expected ours, pca or static, got '" + method + "'");
    methods.insert(method);
  }
  return methods;
}

/// The runs of --model, one row each; they must share the first run's body and anchor count.
std::vector<TrainedModel> load_runs(const BenchArgs& a, torch::Device dev) {
  std::vector<TrainedModel> runs;
  for (const auto& m : a.models) runs.push_back(load_trained_model(m, a.which, dev));
  const auto& cfg = runs[0].config;
  for (size_t r = 1; r < runs.size(); ++r)
    if (runs[r].config.body != cfg.body || runs[r].config.model.num_anchors() != cfg.model.num_anchors())
      throw ParseError(a.models[r], "config", fmt::format("body '{}' with {} anchors, but {} has '{}' with {}", runs[r].config.body,
                                                          runs[r].config.model.num_anchors(), a.models[0], cfg.body, cfg.model.num_anchors()));
  return runs;
}

/// The table's rows, with the PCA baseline they decode through (kept alive beside them).
struct BenchRows {
  std::vector<BenchmarkMethod> rows;
  std::unique_ptr<PcaBaseline> pca;
};

/// The methods: ours per run, PCA on the first run's training data, the static fit. The motion
/// spaces start from the best of z = 0 and prototypes of their training motions.
BenchRows benchmark_rows(const BenchArgs& a, const std::set<std::string>& methods, std::vector<TrainedModel>& runs, BodyModelImpl& body,
                         const AnchoredDataset& train, torch::Device dev) {
  const auto& cfg = runs[0].config;
  BenchRows out;
  if (methods.count("ours"))
    for (size_t r = 0; r < runs.size(); ++r) {
      std::string name = fmt::format("ours (dim z = {})", runs[r].config.model.latent_dim());
      for (const auto& row : out.rows) if (row.name == name) name += " " + fs::path(a.models[r]).filename().string();
      runs[r].model->eval();
      for (auto& p : runs[r].model->parameters()) p.set_requires_grad(false);
      auto& model = *runs[r].model;
      out.rows.push_back({name, MotionDecoder::from_cvae(model, body.num_betas()), latent_prototypes(encode_dataset(model, train, dev).first, a.candidates),
                          train.betas.mean(0)});
    }
  if (methods.count("pca")) {
    const int64_t k = a.pca_components > 0 ? a.pca_components : cfg.model.latent_dim() + cfg.model.beta_dim();
    out.pca = std::make_unique<PcaBaseline>(train, k);
    auto codes = out.pca->project(train) / out.pca->coefficient_std().to(torch::kCPU);  // whitened, as the decoder takes them
    out.pca->to(dev);
    out.rows.push_back({fmt::format("PCA ({} components)", out.pca->components()), MotionDecoder::from_pca(*out.pca, cfg.model.beta_dim()),
                        latent_prototypes(codes, a.candidates), train.betas.mean(0)});
  }
  if (methods.count("static")) out.rows.push_back({"static per-frame fit (scans only)", {}});
  return out;
}

/// OUT/trials.json: the trials of an interrupted run of the same protocol, reused, and every new
/// one saved as soon as it is scored (atomically).
class TrialLog {
 public:
  TrialLog(const std::string& out, const nlohmann::json& protocol) : path_((fs::path(out) / "trials.json").string()) {
    saved_ = {{"protocol", protocol}, {"trials", nlohmann::json::object()}};
    if (!fs::exists(path_)) return;
    auto j = nlohmann::json::parse(read_file(path_), nullptr, false);
    if (j.is_discarded() || j.value("protocol", nlohmann::json()) != protocol) {
      std::cout << "a different protocol's trials.json is in " << out << ": starting over\n";
      return;
    }
    saved_ = j;
    for (const auto& [key, t] : j["trials"].items())
      if (t.contains("chamfer_mm") && t.contains("v2v_mm") && t.contains("seconds"))  // else scored before v2v: run again
        done_[key] = {t["chamfer_mm"].get<double>(), t["v2v_mm"].get<double>(), t["seconds"].get<double>()};
    std::cout << fmt::format("resuming from {}\n", path_);
  }
  const std::map<std::string, BenchmarkTrial>& done() const { return done_; }
  void record(const std::string& key, const BenchmarkTrial& t) {
    saved_["trials"][key] = {{"chamfer_mm", t.chamfer_mm}, {"v2v_mm", t.v2v_mm}, {"seconds", t.seconds}};
    write_file_atomically(path_, saved_.dump(1) + "\n");
  }

 private:
  std::string path_;
  nlohmann::json saved_;
  std::map<std::string, BenchmarkTrial> done_;
};

/// metrics.json of the benchmark: the protocol, the tables, every cell with its trials, the motions.
nlohmann::json benchmark_json(const CompletionBenchmarkResult& r, const std::vector<BenchmarkMotion>& motions, const nlohmann::json& protocol) {
  nlohmann::json j{{"command", "bench completion"}, {"protocol", protocol}, {"table_markdown", r.table()}};
  nlohmann::json cells = nlohmann::json::array();
  for (const auto& c : r.cells) {
    nlohmann::json per_motion = nlohmann::json::array();
    for (const auto& t : c.trials) per_motion.push_back({{"chamfer_mm", t.chamfer_mm}, {"v2v_mm", t.v2v_mm}, {"seconds", t.seconds}});
    cells.push_back({{"method", c.method}, {"points", c.points}, {"frames", c.frames}, {"chamfer_mm", c.chamfer_mm}, {"chamfer_std_mm", c.chamfer_std_mm},
                     {"v2v_mm", c.v2v_mm}, {"v2v_std_mm", c.v2v_std_mm}, {"seconds", c.seconds}, {"per_motion", per_motion}});
  }
  j["cells"] = cells;
  nlohmann::json listed = nlohmann::json::array();
  for (const auto& m : motions) listed.push_back({{"index", m.index}, {"label", m.label}, {"betas", to_doubles(m.betas)}});
  j["motions"] = listed;
  j["figures"] = nlohmann::json::array();
  return j;
}

void run_bench_completion(BenchArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto dev = apply_common_options(a.eval.common);
  auto& o = a.options;
  o.points = parse_counts(a.points, "--points");
  o.frames = parse_counts(a.frames, "--frames");
  o.noise_std = a.noise_mm / 1000.0;
  const auto methods = parse_methods(a.methods);
  // 1. The runs (one row each), their body, the test motions.
  std::vector<TrainedModel> runs = load_runs(a, dev);
  const auto& cfg = runs[0].config;
  if (a.quick) {  // the short protocol: spatial completion at three densities, temporal at f = 5
    o.points = {0, 100, 10000};
    o.frames = {std::min<int64_t>(5, cfg.model.num_anchors()), cfg.model.num_anchors()};
    o.motions = 2;
  }
  BodyModel body = load_body(a.eval.body.empty() ? cfg.body : a.eval.body, dev);
  a.eval.model = a.models[0];
  if (a.eval.data.empty()) {  // the sources the first run held out of its own training data
    a.eval.data = training_data_path(a.eval);
    a.eval.split = "validation";
  }
  const auto data = load_eval_data(a.eval, *body, runs[0]);
  o.validate(cfg.model.num_anchors());
  const auto motions = benchmark_motions(*body, data, o);
  // 2. The methods.
  const auto train = split_by_source(load_anchored_or_raw(training_data_path(a.eval), *body, static_cast<int>(cfg.model.num_anchors())), cfg, *body).first;
  const BenchRows bench = benchmark_rows(a, methods, runs, *body, train, dev);
  // 3. Resume the trials of an interrupted run of the same protocol; save after each new one.
  fs::create_directories(a.eval.out);
  remove_stale_temporaries(a.eval.out);  // a killed run's half-written trials.json
  const auto protocol = options_json(a, a.eval.data);
  TrialLog log(a.eval.out, protocol);
  size_t total = 0, reused = 0;
  for (const auto& [p, f] : o.cells())
    for (const auto& row : bench.rows)
      if (row.applies(p, f, cfg.model.num_anchors()))
        for (const auto& m : motions) ++total, reused += log.done().count(trial_key(row.name, p, f, m.index));
  size_t count = 0;
  auto on_trial = [&](const std::string& key, const BenchmarkTrial& t) {
    log.record(key, t);
    std::cout << fmt::format("  [{}/{}] {}: Chamfer {:.1f} mm, per vertex {:.1f} mm, in {:.1f} s\n", reused + ++count, total, key, t.chamfer_mm,
                             t.v2v_mm, t.seconds)
              << std::flush;
  };
  std::cout << fmt::format("completion benchmark: {} methods x {} cells x {} motions of {} ({} trials, {} already done)\n", bench.rows.size(),
                           o.cells().size(), motions.size(), a.eval.data, total, reused);
  const auto r = run_completion_benchmark(*body, bench.rows, motions, o, log.done(), on_trial);
  // 4. The table and the cells.
  std::cout << r.brief_report();
  write_file_atomically((fs::path(a.eval.out) / "table.md").string(), r.table());
  nlohmann::json metrics = benchmark_json(r, motions, protocol);
  write_metrics(metrics, a.eval.out, t0);
}

struct ScansArgs {
  EvalArgs eval;
  std::string motion = "0";
  int64_t points = 10000, frames = 100;
  double noise_mm = 2.0;
  CompletionBenchmarkOptions options;
  MotionOutputOptions output;
};

/// Writes the benchmark's observations of one motion at one (p, f) as `complete` reads them.
void run_bench_scans(ScansArgs& a) {
  const auto dev = apply_common_options(a.eval.common);
  auto tm = load_trained_model(a.eval.model, "best", dev);
  BodyModel body = load_body(a.eval.body.empty() ? tm.config.body : a.eval.body, dev);
  const auto data = load_eval_data(a.eval, *body, tm);
  auto& o = a.options;
  o.points = {a.points};
  o.frames = {a.frames};
  o.noise_std = a.noise_mm / 1000.0;
  o.motions = 1;
  o.validate(tm.config.model.num_anchors());
  const int64_t index = select_motion(data, a.motion, "--motion");
  auto motion = benchmark_motions(*body, data.subset({index}), o).at(0);
  motion.index = index;  // the seeds of the benchmark's draws for this motion
  const auto in = benchmark_input(*body, motion, a.points, a.frames, benchmark_marker_vertices(*body, o.markers), o);
  fs::create_directories(fs::path(a.eval.out) / "scans");
  for (size_t f = 0; f < in.scans.size(); ++f)
    save_point_cloud((fs::path(a.eval.out) / "scans" / fmt::format("scan_{:03d}.ply", in.frames[f])).string(), in.scans[f]);
  // I_f is evenly spaced: start:stop:step, as `complete --frames` reads it.
  const int64_t step = in.frames.size() > 1 ? in.frames[1] - in.frames[0] : 1;
  std::string args = fmt::format("--frames {}:{}:{}", in.frames.front(), in.frames.back() + 1, step);
  if (in.markers.defined()) {
    NpzWriter w;
    w.add("markers", in.markers);
    w.add("vids", in.marker_vertices);
    w.save((fs::path(a.eval.out) / "markers.npz").string());
    args += fmt::format(" --markers {}/markers.npz", a.eval.out);
  }
  if (!in.times.empty()) {
    std::string t;
    for (double v : in.times) t += fmt::format("{:.9g}\n", v);
    write_file_atomically((fs::path(a.eval.out) / "times.txt").string(), t);
    args += fmt::format(" --times {}/times.txt", a.eval.out);
  }
  if (!in.scans.empty()) args += fmt::format(" --scans {}/scans", a.eval.out);
  // The ground truth: the motion on its own body, and its anchor meshes as in the benchmark.
  const auto m = data.get(index);
  auto files = write_motions(a.eval.out, "truth", {m.theta.unsqueeze(0), m.gamma.unsqueeze(0), m.tau.unsqueeze(0)}, motion.betas.unsqueeze(0),
                             {data.labels.empty() ? "truth" : data.labels[static_cast<size_t>(index)]}, *body, a.output);
  std::cout << fmt::format("wrote motion {} ({}) at p = {}, f = {}: {} scans, {} markers, {} timestamps, and the truth ({})\n", index, motion.label,
                           a.points, a.frames, in.scans.size(), in.markers.defined() ? in.markers.size(1) : 0, in.times.size(), files.at(0))
            << "complete it with: motionspace complete --model " << a.eval.model << " " << args << " --no-rigid --out OUT\n";
}

}  // namespace

void add_bench_commands(CLI::App& app) {
  auto* bench = app.add_subcommand("bench", "benchmarks of a trained motion space");
  bench->require_subcommand(1);
  auto a = std::make_shared<BenchArgs>();
  auto* c = bench->add_subcommand("completion", "Table 1 protocol (Section 5.3): complete simulated scans of held-out motions; Chamfer and per-vertex error (mm) per method, p and f, with each space's oracle");
  c->add_option("--model", a->models, "run folder; repeat for one row per run (e.g. dim z = 256 and 64)")->required();
  c->add_option("--checkpoint", a->which, "best | last | phase1_best")->capture_default_str();
  c->add_option("--data", a->eval.data, "test motions FILE.npz (default: the validation sources of the first run's training data)");
  c->add_option("--split", a->eval.split, "all | validation (of --data)")->check(CLI::IsMember({"all", "validation"}))->capture_default_str();
  c->add_option("--train", a->eval.train, "training data of the PCA baseline (default: the first run's, from RUN/data.json)");
  c->add_option("--out", a->eval.out, "output folder: metrics.json, table.md, trials.json (resumed when rerun)")->required();
  c->add_option("--methods", a->methods, "rows: ours (each --model), pca, static")->capture_default_str();
  auto* points = c->add_option("--points", a->points, "points per scan p (0: markers and timestamps only)")->capture_default_str();
  auto* frames = c->add_option("--frames", a->frames, "observed anchors f (each divides N): I_f = {N/f, 2N/f, ..., N}")->capture_default_str();
  c->add_flag("--grid", a->options.grid, "every (p, f) pair instead of Table 1's two sweeps");
  c->add_option("--markers", a->options.markers, "markers on fixed vertices")->capture_default_str();
  c->add_option("--noise-mm", a->noise_mm, "Gaussian noise of points and markers (mm)")->capture_default_str();
  c->add_flag("!--no-timestamps", a->options.timestamps, "do not give the anchors' timestamps");
  auto* motions = c->add_option("--motions", a->options.motions, "test motions, spread evenly over the data")->capture_default_str();
  c->add_flag("--quick", a->quick, "short protocol: 2 motions, p = 0, 100, 10000 at f = N, and f = 5 at p = 10000")
      ->excludes(points)
      ->excludes(frames)
      ->excludes(motions);
  add_completion_flags(c, a->options.completion, {"seed"});  // --seed below seeds the shapes and scans too
  c->add_option("--pca-components", a->pca_components, "components of the PCA baseline (0: dim z + dim beta of the first run)")->capture_default_str();
  c->add_option("--candidates", a->candidates, "prototypes of the training motions tried as starts (farthest-point in z)")->check(CLI::PositiveNumber)->capture_default_str();
  c->add_option("--seed", a->options.seed, "shapes, scans, restarts")->capture_default_str();
  c->add_option("--body", a->eval.body, "body SPEC (default: the run's)");
  add_common_options(*c, a->eval.common);
  c->callback([a] {
    a->options.completion.seed = a->options.seed;
    run_bench_completion(*a);
  });
  auto sa = std::make_shared<ScansArgs>();
  auto* sc = bench->add_subcommand("scans", "write the completion benchmark's simulated observations of one motion (scans, markers, times, truth) for `complete`");
  sc->add_option("--model", sa->eval.model, "run folder (its body and anchor count)")->required();
  sc->add_option("--data", sa->eval.data, "test motions FILE.npz")->required();
  sc->add_option("--split", sa->eval.split, "all | validation (of --data)")->check(CLI::IsMember({"all", "validation"}))->capture_default_str();
  sc->add_option("--motion", sa->motion, "INDEX, LABEL or LABEL:ATTRIBUTE (the most typical match)")->capture_default_str();
  sc->add_option("--points", sa->points, "points per scan p")->capture_default_str();
  sc->add_option("--frames", sa->frames, "observed anchors f (divides N)")->capture_default_str();
  sc->add_option("--markers", sa->options.markers, "markers on fixed vertices")->capture_default_str();
  sc->add_option("--noise-mm", sa->noise_mm, "Gaussian noise of points and markers (mm)")->capture_default_str();
  sc->add_option("--seed", sa->options.seed, "shape and scan draws (as bench completion --seed)")->capture_default_str();
  sc->add_option("--body", sa->eval.body, "body SPEC (default: the run's)");
  sc->add_option("--out", sa->eval.out, "output folder")->required();
  add_output_options(sc, sa->output);
  add_common_options(*sc, sa->eval.common);
  sc->callback([sa] { run_bench_scans(*sa); });
}

}  // namespace motionspace::cli
