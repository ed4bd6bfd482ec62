// `motionspace body …`: inspect, pose, export, save and render body models.
#include <nlohmann/json.hpp>

#include <iostream>
#include <memory>

#include "cli.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/body/makehuman.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/body/smpl_npz.h"
#include "motionspace/io/mesh_io.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/io/render.h"

namespace motionspace::cli {
namespace {

struct BodyArgs {
  CommonOptions common;
  std::string body = "procedural";
  std::string betas, pose = "tpose", trans, out;
  int64_t motion = 0, frame = -1;
  bool json = false;
  RenderOptions render;
  std::string assets, report;
  MakeHumanOptions makehuman;
};

void add_body_spec(CLI::App* c, BodyArgs& a) {
  c->add_option("--body", a.body, "body SPEC: procedural | smpl:PATH.npz | makehuman:ASSETS_DIR | MODEL.npz")->capture_default_str();
}
void add_posing(CLI::App* c, BodyArgs& a) {
  c->add_option("--betas", a.betas, "shape coefficients, comma-separated (missing ones are 0)");
  c->add_option("--pose", a.pose, "tpose | apose | walk | run | FILE.npz (motionspace raw dataset or AMASS-style poses)")
      ->capture_default_str();
  c->add_option("--motion", a.motion, "motion index in a dataset given to --pose")->capture_default_str();
  c->add_option("--frame", a.frame, "frame of the pose sequence (default: first; a quarter cycle for walk/run)");
  c->add_option("--trans", a.trans, "global translation x,y,z (overrides the pose's)");
}

/// Vertices [V,3] of the body posed as the arguments say.
torch::Tensor posed_vertices(BodyModel& body, const BodyArgs& a) {
  torch::NoGradGuard no_grad;
  const auto dev = body->device();
  auto betas = torch::zeros({1, body->num_betas()}, torch::TensorOptions().device(dev));
  if (!a.betas.empty()) {
    const auto b = parse_numbers(a.betas, "--betas");
    if (static_cast<int64_t>(b.size()) > body->num_betas())
      throw ParseError("", "--betas", "the body has " + std::to_string(body->num_betas()) + " shape coefficients, got " + std::to_string(b.size()));
    for (size_t i = 0; i < b.size(); ++i) betas[0][static_cast<int64_t>(i)] = b[i];
  }
  auto [R, t] = load_pose(a.pose, *body, a.motion, a.frame);
  if (!a.trans.empty()) {
    const auto v = parse_numbers(a.trans, "--trans");
    if (v.size() != 3) throw ParseError("", "--trans", "expected 3 numbers, got " + std::to_string(v.size()));
    t = torch::tensor({v[0], v[1], v[2]}, torch::TensorOptions().dtype(torch::kFloat).device(dev)).view({1, 3});
  }
  return body->forward(betas, R, t).vertices[0];
}

void run_info(const BodyArgs& a) {
  const auto dev = apply_common_options(a.common);
  BodyModel body = load_body(a.body, dev);
  torch::NoGradGuard no_grad;
  auto b = torch::zeros({3, body->num_betas()}, torch::TensorOptions().device(dev));
  b[1][0] = -3.0;
  b[2][0] = 3.0;
  auto st = stature(*body, b).to(torch::kCPU);
  nlohmann::json j;
  j["body"] = a.body;
  j["kind"] = body->kind();
  j["vertices"] = body->num_vertices();
  j["faces"] = body->faces().size(0);
  j["joints"] = body->num_joints();
  j["shape_dims"] = body->num_betas();
  j["pose_correctives"] = body->data().posedirs.defined();
  j["stature_m"] = {{"beta0", st[0].item<double>()}, {"beta1_minus3", st[1].item<double>()}, {"beta1_plus3", st[2].item<double>()}};
  j["shape_names"] = body->data().shape_names;
  j["joint_names"] = body->joint_names();
  if (a.json) {
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::cout << "body:        " << a.body << " (" << body->kind() << ")\n"
            << "vertices:    " << body->num_vertices() << "  faces: " << body->faces().size(0) << "\n"
            << "joints:      " << body->num_joints() << "  shape dims: " << body->num_betas()
            << "  pose correctives: " << (body->data().posedirs.defined() ? "yes" : "no") << "\n";
  std::printf("stature:     %.3f m at beta=0, %.3f m at beta1=-3, %.3f m at beta1=+3\n", st[0].item<double>(),
              st[1].item<double>(), st[2].item<double>());
  const auto& names = body->data().shape_names;
  for (size_t i = 0; i < names.size(); ++i) std::cout << "  beta" << i + 1 << ": " << names[i] << "\n";
}

void run_export(const BodyArgs& a) {
  const auto dev = apply_common_options(a.common);
  BodyModel body = load_body(a.body, dev);
  write_mesh(a.out, posed_vertices(body, a), body->faces());
  std::cout << "wrote " << a.out << "\n";
}

void run_save(const BodyArgs& a) {
  save_body_model_npz(load_body_data(a.body), a.out);
  std::cout << "wrote " << a.out << "\n";
}

void run_render(const BodyArgs& a) {
  const auto dev = apply_common_options(a.common);
  BodyModel body = load_body(a.body, dev);
  render_png(a.out, {RenderMesh{posed_vertices(body, a), body->faces()}}, a.render);
  std::cout << "wrote " << a.out << "\n";
}

void run_build_makehuman(const BodyArgs& a) {
  MakeHumanReport report;
  auto data = build_makehuman_body(a.assets, a.makehuman, &report);
  save_body_model_npz(data, a.out);
  std::cout << report.brief_report() << "\n";
  if (!a.report.empty()) {
    nlohmann::json j = {{"vertices", report.vertices}, {"faces", report.faces}, {"boundary_edges", report.boundary_edges},
                        {"boundary_loops", report.boundary_loops}, {"explained_variance", report.explained_variance},
                        {"heldout_pca_mm", report.heldout_pca_mm}, {"heldout_pca_max_mm", report.heldout_pca_max_mm},
                        {"regressor_mm", report.regressor_mm}, {"seconds", report.seconds}};
    write_file_atomically(a.report, j.dump(2) + "\n");
  }
  std::cout << "wrote " << a.out << "\n";
}

}  // namespace

void add_body_commands(CLI::App& app) {
  auto args = std::make_shared<BodyArgs>();
  auto* body = app.add_subcommand("body", "inspect, pose, export, save and render body models");
  body->require_subcommand(1);

  auto* info = body->add_subcommand("info", "vertices, joints, shape dims, stature at beta=0 and +-3 along beta1");
  add_body_spec(info, *args);
  add_common_options(*info, args->common);
  info->add_flag("--json", args->json, "print JSON");
  info->callback([args] { run_info(*args); });

  auto* exp = body->add_subcommand("export", "write a shaped and posed body as OBJ or PLY");
  add_body_spec(exp, *args);
  add_posing(exp, *args);
  add_common_options(*exp, args->common);
  exp->add_option("--out", args->out, "output FILE.obj or FILE.ply")->required();
  exp->callback([args] { run_export(*args); });

  auto* save = body->add_subcommand("save", "write the body model in the SMPL model.npz layout");
  add_body_spec(save, *args);
  save->add_option("--out", args->out, "output model.npz")->required();
  save->callback([args] { run_save(*args); });

  auto* mh = body->add_subcommand("build-makehuman", "build an SMPL-layout body model from MakeHuman/MPFB2 assets (CC0)");
  mh->add_option("--assets", args->assets, "MPFB2 asset folder (3dobjs/, targets/, rigs/)")->required();
  mh->add_option("--out", args->out, "output model.npz")->required();
  mh->add_option("--shape-dims", args->makehuman.shape_dims, "shape components K")->capture_default_str();
  mh->add_option("--samples", args->makehuman.samples, "bodies sampled over the macro modifiers")->capture_default_str();
  mh->add_option("--seed", args->makehuman.seed, "sampling seed")->capture_default_str();
  mh->add_option("--report", args->report, "write the build measurements as JSON here");
  mh->callback([args] { run_build_makehuman(*args); });

  auto* render = body->add_subcommand("render", "render a shaped and posed body to PNG (headless, OSMesa)");
  add_body_spec(render, *args);
  add_posing(render, *args);
  add_common_options(*render, args->common);
  render->add_option("--out", args->out, "output FILE.png")->required();
  render->add_option("--azimuth", args->render.azimuth_deg, "camera azimuth in degrees (0 = front)")->capture_default_str();
  render->add_option("--elevation", args->render.elevation_deg, "camera elevation in degrees")->capture_default_str();
  render->add_option("--width", args->render.width, "pixels")->capture_default_str();
  render->add_option("--height", args->render.height, "pixels")->capture_default_str();
  render->callback([args] { run_render(*args); });
}

}  // namespace motionspace::cli
