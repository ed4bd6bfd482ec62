// `motionspace demo`: the README's main job on the embedded default (procedural body, synthetic data).
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>

#include "cli.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/body/smpl_npz.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/mesh_io.h"
#include "motionspace/io/render.h"
#include "motionspace/motion/rotation.h"

namespace motionspace::cli {
namespace {

struct DemoArgs {
  CommonOptions common;
  std::string out = "motionspace-demo";
  int count = 90;
  uint64_t seed = 0;
};

/// A few frames of one motion, colour-coded by time, as one picture.
void render_motion(const std::string& path, BodyModel& body, const RawMotion& m, int frames) {
  std::vector<RenderMesh> meshes;
  const int64_t T = m.num_frames();
  auto dev = body->device();
  for (int k = 0; k < frames; ++k) {
    const int64_t f = k * (T - 1) / std::max(frames - 1, 1);
    auto out = body->forward(m.betas.to(dev).unsqueeze(0), axis_angle_to_matrix(m.poses[f].to(dev)).unsqueeze(0),
                             m.trans[f].to(dev).unsqueeze(0));
    RenderMesh rm{out.vertices[0], body->faces()};
    const float g = static_cast<float>(k) / static_cast<float>(std::max(frames - 1, 1));
    rm.color = {0.25f + 0.7f * g, 0.35f, 0.95f - 0.7f * g};
    meshes.push_back(rm);
  }
  RenderOptions o;
  o.azimuth_deg = 70;
  o.width = 960;
  o.height = 640;
  render_png(path, meshes, o);
}

void run_demo(const DemoArgs& a) {
  namespace fs = std::filesystem;
  const auto t0 = std::chrono::steady_clock::now();
  const auto dev = apply_common_options(a.common);
  fs::create_directories(a.out);
  std::vector<std::string> wrote;
  auto path = [&](const std::string& name) { wrote.push_back((fs::path(a.out) / name).string()); return wrote.back(); };
  torch::NoGradGuard no_grad;
  // 1. The built-in body, saved in the SMPL layout and exported at three shapes.
  BodyModel body = load_body("procedural", dev);
  save_body_model_npz(body->data(), path("procedural_body.npz"));
  auto identity = torch::eye(3, torch::TensorOptions().device(dev)).expand({3, 24, 3, 3});
  auto betas = torch::zeros({3, body->num_betas()}, torch::TensorOptions().device(dev));
  betas[1][0] = -3.0;
  betas[2][0] = 3.0;
  auto shapes = body->forward(betas, identity, torch::zeros({3, 3}, torch::TensorOptions().device(dev))).vertices;
  write_mesh(path("body_beta0.obj"), shapes[0], body->faces());
  write_mesh(path("body_beta1_minus3.obj"), shapes[1], body->faces());
  write_mesh(path("body_beta1_plus3.obj"), shapes[2], body->faces());
  auto st = stature(body, betas).to(torch::kCPU);
  // 2. Synthetic dataset, raw and anchored.
  SyntheticOptions so;
  so.count = a.count;
  so.seed = a.seed;
  auto raw = synthesize_locomotion(*body, so);
  raw.save(path("synthetic_raw.npz"));
  auto anchored = anchor_dataset(raw, *body);
  anchored.save(path("synthetic_anchored.npz"));
  // 3. Pictures.
  if (render_available()) {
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
    render_png(path("bodies.png"), trio, ro);
    for (const std::string action : {"walk", "run", "jumping_jacks"})
      for (size_t i = 0; i < raw.size(); ++i)
        if (raw.motions[i].label == action) {
          render_motion(path("motion_" + action + ".png"), body, raw.motions[i], 5);
          break;
        }
  }
  // 4. Summary.
  nlohmann::json j;
  j["body"] = {{"vertices", body->num_vertices()}, {"joints", body->num_joints()}, {"shape_dims", body->num_betas()},
               {"stature_m", {st[0].item<double>(), st[1].item<double>(), st[2].item<double>()}}};
  std::map<std::string, int> counts;
  for (const auto& m : raw.motions) counts[m.label]++;
  j["dataset"] = {{"motions", raw.size()}, {"labels", counts}, {"anchors", anchored.theta.size(1)}};
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  write_file_atomically(path("metrics.json"), j.dump(2) + "\n");
  std::printf("motionspace demo: procedural body (%lld vertices, %lld shape dims, stature %.2f m; %.2f..%.2f m at beta1=-3..+3)\n",
              static_cast<long long>(body->num_vertices()), static_cast<long long>(body->num_betas()), st[0].item<double>(),
              st[1].item<double>(), st[2].item<double>());
  std::printf("  %zu synthetic motions over %zu actions, anchored to %lld frames, in %.1f s\n", raw.size(), counts.size(),
              static_cast<long long>(anchored.theta.size(1)), j["seconds"].get<double>());
  std::cout << "  wrote:\n";
  for (const auto& w : wrote) std::cout << "    " << w << "\n";
}

}  // namespace

void add_demo_command(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  auto* demo = app.add_subcommand("demo", "run the main job on the built-in body and synthetic motions");
  demo->add_option("--out", args->out, "output folder")->capture_default_str();
  demo->add_option("--count", args->count, "synthetic motions")->capture_default_str();
  demo->add_option("--seed", args->seed, "random seed")->capture_default_str();
  add_common_options(*demo, args->common);
  demo->callback([args] { run_demo(*args); });
}

}  // namespace motionspace::cli
