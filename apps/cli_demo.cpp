// `motionspace demo`: the README's main job on the embedded default (procedural body, synthetic data).
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>

#include "cli.h"
#include "motionspace/process.h"
#include "cli_eval.h"
#include "motionspace/analysis/reconstruction.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/body/smpl_npz.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/mesh_io.h"
#include "motionspace/io/render.h"
#include "motionspace/motion/foot_planting.h"
#include "motionspace/train/trainer.h"

namespace motionspace::cli {
namespace {

struct DemoArgs {
  CommonOptions common;
  std::string out = "motionspace-demo";
  std::string body = "procedural";  // or makehuman:ASSETS_DIR, smpl:PATH, MODEL.npz
  int count = 600;        // training + validation motions
  int test_count = 90;    // held-out motions (another seed)
  uint64_t seed = 0;
  int epochs_phase1 = 20;
  int epochs_phase2 = 30;
  bool train = true;
};

/// A few frames of one motion, colour-coded by time, as one picture.
void render_motion(const std::string& path, BodyModel& body, const RawMotion& m, int frames) {
  const int64_t T = m.num_frames();
  auto dev = body->device();
  auto out = body->forward(m.betas.to(dev).unsqueeze(0).expand({T, m.betas.size(0)}), axis_angle_to_matrix(m.poses.to(dev)), m.trans.to(dev));
  auto times = torch::arange(T, torch::kFloat) / static_cast<float>(m.fps);
  RenderOptions o;
  o.azimuth_deg = 70;
  o.width = 960;
  o.height = 640;
  render_png(path, time_coded_meshes(out.vertices, times, body->faces(), frames), o);
}

/// Generation and plausibility of the trained demo space on the held-out motions, by the
/// protocols of `eval generation` and `eval plausibility` (their folders under OUT/).
void add_sample_analyses(nlohmann::json& j, const DemoArgs& a, const std::string& run_dir, const std::string& test_path) {
  namespace fs = std::filesystem;
  EvalArgs e;
  e.common = a.common;
  e.model = run_dir;
  e.data = test_path;
  e.generation.seed = a.seed;
  e.out = (fs::path(a.out) / "generation").string();
  j["generation"] = run_generation(e)["generation"];
  e.out = (fs::path(a.out) / "plausibility").string();
  const auto p = run_plausibility(e);
  j["plausibility"] = p["plausibility"];
  j["plausibility_floor_y"] = p["floor_y"];
}

/// The files a demo writes, listed at the end.
struct DemoFiles {
  std::string out;
  std::vector<std::string> wrote;
  const std::string& add(const std::string& name) {
    wrote.push_back((std::filesystem::path(out) / name).string());
    return wrote.back();
  }
};

/// The bodies of step 1: β = 0 and β₁ = ∓3, posed at rest. @return vertices [3,V,3], betas [3,NB]
std::pair<torch::Tensor, torch::Tensor> demo_shapes(BodyModel& body) {
  const auto dev = body->device();
  auto identity = torch::eye(3, torch::TensorOptions().device(dev)).expand({3, 24, 3, 3});
  auto betas = torch::zeros({3, body->num_betas()}, torch::TensorOptions().device(dev));
  betas[1][0] = -3.0;
  betas[2][0] = 3.0;
  return {body->forward(betas, identity, torch::zeros({3, 3}, torch::TensorOptions().device(dev))).vertices, betas};
}

/// Step 1: the body in the SMPL layout and at three shapes (OBJ). @return the statures [3] (m)
torch::Tensor export_body(BodyModel& body, const torch::Tensor& shapes, const torch::Tensor& betas, DemoFiles& files) {
  save_body_model_npz(body->data(), files.add(body->kind() == "procedural" ? "procedural_body.npz" : "body.npz"));
  write_mesh(files.add("body_beta0.obj"), shapes[0], body->faces());
  write_mesh(files.add("body_beta1_minus3.obj"), shapes[1], body->faces());
  write_mesh(files.add("body_beta1_plus3.obj"), shapes[2], body->faces());
  return stature(*body, betas).to(torch::kCPU);
}

/// Step 2's data: the training motions (raw and anchored) and the held-out ones (another seed).
struct DemoData {
  RawDataset raw;
  AnchoredDataset anchored, test;
};

DemoData synthesize_demo_data(const DemoArgs& a, BodyModel& body, DemoFiles& files) {
  DemoData d;
  SyntheticOptions options;
  options.count = a.count;
  options.seed = a.seed;
  d.raw = synthesize_locomotion(*body, options);
  d.raw.save(files.add("synthetic_raw.npz"));
  d.anchored = anchor_dataset(d.raw, *body);
  d.anchored.save(files.add("synthetic_anchored.npz"));
  options.count = a.test_count;
  options.seed = a.seed + 1000;
  d.test = anchor_dataset(synthesize_locomotion(*body, options), *body);
  d.test.save(files.add("synthetic_test_anchored.npz"));
  return d;
}

/// Step 3: the three bodies side by side, and one walk, run and jumping jack.
void render_demo_pictures(BodyModel& body, const torch::Tensor& shapes, const RawDataset& raw, DemoFiles& files) {
  RenderOptions ro;
  ro.width = 1200;
  ro.height = 700;
  ro.azimuth_deg = 15;
  std::vector<RenderMesh> trio;
  const float dx[3] = {0.0f, -1.7f, 1.9f};
  for (int i = 0; i < 3; ++i) {
    auto v = shapes[i].clone();
    v.select(1, 0).add_(dx[i]);
    v.select(1, 1).sub_(v.select(1, 1).min());  // stand on the ground
    trio.push_back(RenderMesh{v, body->faces()});
  }
  render_png(files.add("bodies.png"), trio, ro);
  for (const std::string action : {"walk", "run", "jumping_jacks"})
    for (size_t i = 0; i < raw.size(); ++i)
      if (raw.motions[i].label == action) {
        render_motion(files.add("motion_" + action + ".png"), body, raw.motions[i], 5);
        break;
      }
}

/// The library's default training configuration with the demo's schedule and seed, and the
/// phase-2 foot-skate term on mixed decodes, so that the demo's interpolations lift their feet
/// (docs/plausibility.md, "The foot-skate term").
TrainConfig demo_config(const DemoArgs& a) {
  TrainConfig cfg;
  cfg.epochs_phase1 = a.epochs_phase1;
  cfg.epochs_phase2 = a.epochs_phase2;
  cfg.seed = a.seed;
  cfg.skate_weight = 10;
  return cfg;
}

/// Step 4: both phases trained on the training motions, as `train` runs them (run folder, its data
/// record). @return the run folder
std::string train_demo_space(const DemoArgs& a, BodyModel& body, const DemoData& d, torch::Device dev, DemoFiles& files, nlohmann::json& j) {
  const TrainConfig cfg = demo_config(a);
  TrainRunOptions run;
  run.run_dir = (std::filesystem::path(a.out) / "run").string();
  run.device = dev;
  run.callback = training_progress_printer();
  std::cout << "training (phase 1: " << cfg.epochs_phase1 << " epochs, phase 2: " << cfg.epochs_phase2 << " epochs) …" << std::endl;
  torch::AutoGradMode grad(true);
  StopOnSignals stop;
  run.stop = &stop.requested();
  auto summary = train(d.anchored, *body, cfg, run);
  std::cout << summary.brief_report() << "\n";
  if (summary.interrupted) throw std::runtime_error("interrupted");
  j["training"] = {{"seconds", summary.seconds}, {"step_ms_phase1", summary.step_ms_phase1}, {"step_ms_phase2", summary.step_ms_phase2},
                   {"gradnorm_ms_phase1", summary.gradnorm_ms_phase1}, {"gradnorm_ms_phase2", summary.gradnorm_ms_phase2}};
  // As `train` does: the run records its training data (for the PCA baseline, completion starts).
  write_training_data_record(run.run_dir, (std::filesystem::path(a.out) / "synthetic_anchored.npz").string(), d.anchored.theta.size(1));
  files.wrote.push_back(run.run_dir + "/");
  return run.run_dir;
}

/// The held-out protocol of `train` and `eval recon` (PCA and the linear start fitted on the run's
/// training split), under the demo's keys. @return mean per-vertex errors by row (mm)
nlohmann::json demo_reconstruction(BodyModel& body, const std::string& run_dir, const DemoData& d, const TrainConfig& cfg, torch::Device dev,
                                   nlohmann::json& j) {
  const auto comparison = compare_reconstruction(*body, run_dir, split_by_source(d.anchored, cfg, *body).first, d.test, dev);
  std::cout << comparison.brief_report();
  const std::map<std::string, std::string> demo_key = {{"pca", "pca"}, {"linear_start", "linear_start"}, {"ours_phase1", "phase1"}, {"ours", "phase2"}};
  nlohmann::json recon;
  for (const auto& r : comparison.rows) {
    recon[demo_key.at(r.key)] = r.error.mean_mm;
    j["recon_median_mm"][demo_key.at(r.key)] = r.error.median_mm;
    j["recon_squared_m2"][demo_key.at(r.key)] = r.error.squared_m2;
  }
  j["recon_mm"] = recon;
  return recon;
}

/// Four samples of the prior (with training bodies as `sample` draws them) and a walk → run interpolation in 7
/// steps, written as motions. @return the interpolation's durations (s), empty without a walk and a run
std::vector<double> write_demo_motions(const DemoArgs& a, BodyModel& body, TrainedModel& space, const AnchoredDataset& test, torch::Device dev,
                                       DemoFiles& files) {
  namespace fs = std::filesystem;
  torch::NoGradGuard no_grad;
  MotionOutputOptions mo;
  auto gen = at::detail::createCPUGenerator(a.seed + 5), body_gen = at::detail::createCPUGenerator(a.seed + 12);
  auto [z, sample_betas] = space.prior.sample_with_betas(4, gen, body_gen);
  sample_betas = sample_betas.defined() ? fit_beta_width(sample_betas, body->num_betas()) : test.betas.narrow(0, 0, 4);
  // Written with their feet planted (as `sample --plant-feet`): what the viewer shows first is
  // whether the feet slide; `sample` and `decode` without the flag give the raw decode.
  auto samples = plant_feet(*body, space.model->decode(z.to(dev), sample_betas.to(dev)), sample_betas.to(dev));
  for (const auto& w : write_motions((fs::path(a.out) / "samples").string(), "sample", samples, sample_betas, {}, *body, mo)) files.wrote.push_back(w);
  int64_t walk = -1, run = -1;
  for (int64_t i = 0; i < test.size(); ++i) {
    if (walk < 0 && test.labels[static_cast<size_t>(i)] == "walk") walk = i;
    if (run < 0 && test.labels[static_cast<size_t>(i)] == "run") run = i;
  }
  std::vector<double> durations;
  if (walk < 0 || run < 0) return durations;
  auto idx = torch::tensor({walk, run}, torch::kLong);
  auto [m, betas] = interpolate_motions(*space.model, test.theta.index_select(0, idx).to(dev), test.gamma.index_select(0, idx).to(dev),
                                        test.tau.index_select(0, idx).to(dev), test.betas.index_select(0, idx).to(dev), 7);
  m = plant_feet(*body, m, betas);
  std::vector<std::string> labels(7, "walk->run");
  for (const auto& w : write_motions((fs::path(a.out) / "walk_to_run").string(), "interp", m, betas.cpu(), labels, *body, mo)) files.wrote.push_back(w);
  auto d = m.tau.select(1, -1).cpu();
  for (int i = 0; i < 7; ++i) durations.push_back(d[i].item<double>());
  return durations;
}

/// Step 5's lines on the console.
void print_demo_summary(const DemoArgs& a, BodyModel& body, const torch::Tensor& st, const DemoData& d, size_t actions, const nlohmann::json& j,
                        const nlohmann::json& recon, const std::vector<double>& durations, const DemoFiles& files) {
  std::printf("motionspace demo: %s body (%lld vertices, %lld shape dims, stature %.2f m; %.2f..%.2f m at beta1=-3..+3)\n",
              body->kind().c_str(), static_cast<long long>(body->num_vertices()), static_cast<long long>(body->num_betas()), st[0].item<double>(),
              st[1].item<double>(), st[2].item<double>());
  std::printf("  %zu synthetic motions over %zu actions, anchored to %lld frames, in %.1f s\n", d.raw.size(), actions,
              static_cast<long long>(d.anchored.theta.size(1)), j["seconds"].get<double>());
  if (!recon.is_null()) {
    std::printf("  held-out reconstruction, mean per-vertex error (%d motions): PCA %.1f mm, linear start %.1f mm, phase 1 %.1f mm, phase 2 %.1f mm\n",
                a.test_count, recon["pca"].get<double>(), recon["linear_start"].get<double>(), recon["phase1"].get<double>(), recon["phase2"].get<double>());
    std::printf("  walk->run interpolation durations (s):");
    for (double x : durations) std::printf(" %.2f", x);
    std::printf("\n");
  }
  std::cout << "  wrote:\n";
  for (const auto& w : files.wrote) std::cout << "    " << w << "\n";
}

void run_demo(const DemoArgs& a) {
  namespace fs = std::filesystem;
  const auto t0 = std::chrono::steady_clock::now();
  const auto dev = apply_common_options(a.common);
  fs::create_directories(a.out);
  DemoFiles files{a.out, {}};
  nlohmann::json j;
  torch::NoGradGuard no_grad;
  // 1. The built-in body, saved in the SMPL layout and exported at three shapes; 2. synthetic data; 3. pictures.
  BodyModel body = load_body(a.body, dev);
  const auto [shapes, shape_betas] = demo_shapes(body);
  const auto st = export_body(body, shapes, shape_betas, files);
  const DemoData d = synthesize_demo_data(a, body, files);
  if (render_available()) render_demo_pictures(body, shapes, d.raw, files);
  // 4. Train both phases; reconstruction on held-out motions (Section 4.2); samples, an interpolation, their analyses.
  nlohmann::json recon;
  std::vector<double> durations;
  if (a.train) {
    const std::string run_dir = train_demo_space(a, body, d, dev, files, j);
    auto space = load_trained_model(run_dir, "best", dev);
    recon = demo_reconstruction(body, run_dir, d, demo_config(a), dev, j);
    durations = write_demo_motions(a, body, space, d.test, dev, files);
    if (!durations.empty()) j["walk_to_run_durations_s"] = durations;
    add_sample_analyses(j, a, run_dir, (fs::path(a.out) / "synthetic_test_anchored.npz").string());
    files.wrote.push_back((fs::path(a.out) / "generation").string() + "/");
    files.wrote.push_back((fs::path(a.out) / "plausibility").string() + "/");
  }
  // 5. Summary.
  j["body"] = {{"spec", a.body}, {"kind", body->kind()}, {"vertices", body->num_vertices()}, {"joints", body->num_joints()}, {"shape_dims", body->num_betas()},
               {"stature_m", {st[0].item<double>(), st[1].item<double>(), st[2].item<double>()}}};
  std::map<std::string, int> counts;
  for (const auto& m : d.raw.motions) counts[m.label]++;
  j["dataset"] = {{"motions", d.raw.size()}, {"labels", counts}, {"anchors", d.anchored.theta.size(1)}};
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  write_file_atomically(files.add("metrics.json"), j.dump(2) + "\n");
  print_demo_summary(a, body, st, d, counts.size(), j, recon, durations, files);
}

}  // namespace

void add_demo_command(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  auto* demo = app.add_subcommand("demo", "run the main job on the built-in body and synthetic motions");
  demo->add_option("--out", args->out, "output folder")->capture_default_str();
  demo->add_option("--body", args->body, "body SPEC: procedural (built in) | makehuman:ASSETS_DIR (e.g. ../shared/data/mpfb2) | smpl:PATH.npz")->capture_default_str();
  demo->add_option("--count", args->count, "synthetic motions")->capture_default_str();
  demo->add_option("--seed", args->seed, "random seed")->capture_default_str();
  demo->add_option("--test-count", args->test_count, "held-out synthetic motions")->capture_default_str();
  demo->add_option("--epochs1", args->epochs_phase1, "phase-1 epochs")->capture_default_str();
  demo->add_option("--epochs2", args->epochs_phase2, "phase-2 epochs")->capture_default_str();
  demo->add_flag("!--no-train", args->train, "only synthesise and export (no training)");
  add_common_options(*demo, args->common);
  demo->callback([args] { run_demo(*args); });
}

}  // namespace motionspace::cli
