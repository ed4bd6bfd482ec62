// `motionspace eval interpolate` (Section 4.3, Fig. 4) and `eval morphology` (Section 4.4, Fig. 5).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <functional>
#include <map>
#include <filesystem>
#include <iostream>

#include <fmt/format.h>

#include "cli_eval.h"
#include "motionspace/analysis/interpolation.h"
#include "motionspace/analysis/interpolation_study.h"
#include "motionspace/analysis/morphology.h"
#include "motionspace/analysis/morphology_study.h"
#include "motionspace/analysis/motion_quality.h"
#include "motionspace/analysis/plot.h"
#include "motionspace/analysis/reconstruction.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/io/render.h"
#include "motionspace/motion/motion.h"
#include "motionspace/motion/motion_export.h"

namespace motionspace::cli {
namespace {

namespace fs = std::filesystem;

/// The 8 corners of the bounding box of point sets [...,3]: frame points shared by several panels.
torch::Tensor box_corners(const std::vector<torch::Tensor>& sets) {
  std::vector<torch::Tensor> flat;
  for (const auto& t : sets) flat.push_back(t.detach().to(torch::kCPU, torch::kFloat).reshape({-1, 3}));
  auto all = torch::cat(flat, 0);
  auto lo = std::get<0>(all.min(0)), hi = std::get<0>(all.max(0));
  std::vector<torch::Tensor> corners;
  for (int c = 0; c < 8; ++c)
    corners.push_back(torch::stack({(c & 1 ? hi : lo)[0], (c & 2 ? hi : lo)[1], (c & 4 ? hi : lo)[2]}));
  return torch::stack(corners);
}

DecodedMotion select(const DecodedMotion& m, int64_t i) {
  return {m.theta.narrow(0, i, 1), m.gamma.narrow(0, i, 1), m.tau.narrow(0, i, 1)};
}

/// One panel of a figure: the anchor meshes of one motion overlaid, coloured by frame time.
Image motion_panel(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const RenderOptions& o) {
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  auto v = anchor_meshes(body, m.theta.to(dev), m.gamma.to(dev), betas.to(dev))[0];
  return render_image(time_coded_meshes(v, m.tau[0], body.faces(), 6), o);
}

std::vector<int64_t> parse_components(const std::string& text, int64_t available) {
  std::vector<int64_t> out;
  for (double c : parse_numbers(text, "--components")) {
    if (c != std::floor(c) || c < 1 || c > static_cast<double>(available))
      throw ParseError("", "--components", fmt::format("expected 1-based component numbers in [1, {}] (the decoder's betas), got {}", available, c));
    out.push_back(static_cast<int64_t>(c) - 1);
  }
  return out;
}

/// The curves of each measure over k (PNG + SVG). @return the files written
std::vector<std::string> write_pair_curves(const std::string& out, const std::string& name, const InterpolationComparison& c, int64_t K) {
  const std::vector<std::tuple<std::string, std::string, std::function<torch::Tensor(const MotionQuality&)>>> curves = {
      {"duration", "duration (s)", [](const MotionQuality& x) { return x.duration_s; }},
      {"skating", "foot skating (cm/s)", [](const MotionQuality& x) { return x.skating_cm_s; }},
      {"penetration", "ground penetration (mm)", [](const MotionQuality& x) { return x.penetration_mm; }},
      {"jerk", "joint jerk (m/s^3)", [](const MotionQuality& x) { return x.jerk_m_s3; }}};
  const std::map<std::string, std::string> legend = {{"ours", "ours"}, {"pca", "PCA"}, {"slerp", "SLERP"}};
  std::vector<std::string> files;
  for (const auto& [metric, ylabel, get] : curves) {
    std::vector<Series> lines;
    for (const auto& m : c.methods) lines.push_back({legend.at(m.method), to_doubles(get(m.quality))});
    const std::string stem = (fs::path(out) / ("interp_" + name + "_" + metric)).string();
    write_line_plot(stem, lines, fmt::format("{}: {} over k", name, metric), "k", ylabel, 0.0, 1.0 / static_cast<double>(K - 1));
    files.push_back(stem + ".png");
    files.push_back(stem + ".svg");
  }
  return files;
}

/// The Fig. 4 row: start | PCA | SLERP | ours | target at step `mid`, one camera for the row so
/// step lengths and turns compare across panels.
Image pair_figure_row(BodyModelImpl& body, const AnchoredDataset& pair, const InterpolationComparison& c, int64_t mid, const RenderOptions& ro) {
  const DecodedMotion real{pair.theta, pair.gamma, pair.tau};
  auto at_mid = [&](const std::string& method) {
    const auto& m = c.get(method);
    return std::pair{select(m.motion, mid), m.betas.narrow(0, mid, 1)};
  };
  const std::vector<std::pair<DecodedMotion, torch::Tensor>> shown = {
      {select(real, 0), pair.betas.narrow(0, 0, 1)}, at_mid("pca"), at_mid("slerp"), at_mid("ours"), {select(real, 1), pair.betas.narrow(0, 1, 1)}};
  std::vector<torch::Tensor> roots;
  for (const auto& [m, b] : shown) roots.push_back(m.gamma);
  // Frame: the root paths, widened by the body's extent about its root (β of the start).
  const auto dev = body.device();
  auto rest = body.shaped_vertices(pair.betas.narrow(0, 0, 1).to(dev))[0].to(torch::kCPU);
  auto root0 = body.rest_joints(pair.betas.narrow(0, 0, 1).to(dev))[0][0].to(torch::kCPU);
  auto ext = std::get<0>((rest - root0).abs().max(0));           // [3]
  auto paths = torch::cat(roots, 1)[0].to(torch::kCPU) + root0;  // [5N,3]
  RenderOptions row = ro;
  row.frame_points = box_corners({paths - ext, paths + ext});
  std::vector<Image> panels;
  for (const auto& [m, b] : shown) panels.push_back(motion_panel(body, m, b, row));
  return tile_images(panels, 5, 6);
}

/// The pair's motions as .glb (start, target, and every step of each method) and a viewer site
/// playing start | PCA | SLERP | ours | target with a slider over k. @return the site's index.html
std::string write_pair_viewer(const std::string& out, const std::string& name, BodyModelImpl& body, const AnchoredDataset& pair,
                              const InterpolationComparison& c) {
  const fs::path motions = fs::path(out) / ("interp_" + name + "_motions");
  const DecodedMotion real{pair.theta, pair.gamma, pair.tau};
  MotionOutputOptions o;
  const auto start = write_motions(motions.string(), "start", select(real, 0), pair.betas.narrow(0, 0, 1), {pair.labels[0]}, body, o);
  const auto target = write_motions(motions.string(), "target", select(real, 1), pair.betas.narrow(0, 1, 1), {pair.labels[1]}, body, o);
  auto glbs = [](const std::vector<std::string>& files) {
    std::vector<std::string> out;
    for (const auto& f : files)
      if (fs::path(f).extension() == ".glb") out.push_back(f);
    return out;
  };
  std::vector<ViewerColumn> columns = {{"start", glbs(start)[0], {}, {}}};
  const std::map<std::string, std::string> title = {{"pca", "PCA"}, {"slerp", "SLERP"}, {"ours", "ours"}};
  for (const char* method : {"pca", "slerp", "ours"}) {
    const auto& m = c.get(method);
    columns.push_back({title.at(method), "", glbs(write_motions((motions / method).string(), "interp", m.motion, m.betas.cpu(), {}, body, o)), {}});
  }
  columns.push_back({"target", glbs(target)[0], {}, {}});
  const fs::path site = fs::path(out) / ("interp_" + name + "_viewer");
  write_viewer_site(columns, site.string());
  return (site / "index.html").string();
}

}  // namespace

nlohmann::json run_interpolation(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto dev = apply_common_options(a.common);
  if (a.steps < 3) throw ParseError("", "--steps", "expected at least 3 values of k, got " + std::to_string(a.steps));
  if (a.from.empty() != a.to.empty()) throw ParseError("", a.from.empty() ? "--from" : "--to", "give both --from and --to, or neither");
  // 1. Model, body, data, and the PCA baseline fitted on the run's training split.
  auto tm = load_trained_model(a.model, "best", dev);
  BodyModel body = load_body(a.body.empty() ? tm.config.body : a.body, dev);
  const int anchors = static_cast<int>(tm.config.model.num_anchors());
  auto data = load_eval_data(a, *body, tm);
  const int64_t kdim = tm.config.model.latent_dim() + tm.config.model.beta_dim();
  const PcaBaseline pca(split_by_source(load_anchored_or_raw(training_data_path(a), *body, anchors), tm.config, *body).first, kdim);
  // 2. The pairs, interpolated and measured; 3. curves, figure rows and viewer sites.
  const auto study = study_interpolation(*tm.model, pca, *body, data, interpolation_pairs(data, a.from, a.to, a.data), a.steps);
  std::cout << study.brief_report();
  fs::create_directories(a.out);
  RenderOptions ro;
  ro.width = 380;
  ro.height = 420;
  ro.azimuth_deg = 65;
  ro.elevation_deg = 22;
  const bool figures_on = render_available();
  const bool viewer_on = viewer_available();  // the browser viewer per pair (web/ and its npm packages)
  const int64_t K = a.steps, mid = (K - 1) / 2;
  nlohmann::json j = study.to_json(), figures = nlohmann::json::array();
  std::vector<Image> rows;
  for (size_t i = 0; i < study.pairs.size(); ++i) {
    const auto& p = study.pairs[i];
    const std::string name = p.spec.name();
    auto& e = j["pairs"][i];
    for (const auto& f : write_pair_curves(a.out, name, p.comparison, K)) figures.push_back(f);
    if (viewer_on) e["viewer"] = write_pair_viewer(a.out, name, *body, p.motions, p.comparison);
    if (figures_on) {
      rows.push_back(pair_figure_row(*body, p.motions, p.comparison, mid, ro));
      const std::string png = (fs::path(a.out) / ("interp_" + name + ".png")).string();
      write_png(png, rows.back());
      e["figure"] = png;
      figures.push_back(png);
    }
  }
  if (!rows.empty()) {
    const std::string png = (fs::path(a.out) / "interpolation.png").string();
    write_png(png, tile_images(rows, 1, 16));
    figures.push_back(png);
  }
  j["command"] = "eval interpolate";
  j["model"] = a.model;
  j["data"] = a.data;
  j["figure_k"] = static_cast<double>(mid) / static_cast<double>(K - 1);
  j["figure_layout"] = "start | PCA | SLERP | ours | target, anchor meshes coloured by frame time (viridis: dark = start, yellow = end)";
  j["figures"] = figures;
  if (!figures_on) j["note"] = "this build has no OSMesa: the mesh figures were skipped";
  if (!viewer_on) j["viewer_note"] = "web/ or its npm packages (npm ci in web/) not found: no browser viewer per pair";
  write_metrics(j, a.out, t0);
  return j;
}

namespace {

/// Fig. 5: the articulation gradient on the β = 0 motion; ours at ∓σ; the body swap coloured by its
/// distance to ours; one camera for every panel. Appends the files to `figures`. @return the colour scales
nlohmann::json write_morphology_figures(const MorphologyStudy& study, BodyModelImpl& body, const std::string& out, nlohmann::json& figures) {
  const auto& e = study.effect;
  RenderOptions ro;
  ro.width = 380;
  ro.height = 420;
  ro.azimuth_deg = 65;
  ro.elevation_deg = 18;
  const auto faces = body.faces().to(torch::kCPU);
  const int64_t N = e.mesh0.size(0);
  const int frames = 5;
  auto coloured = [&](const torch::Tensor& verts, const torch::Tensor& value, double vmax) {  // [N,V,3], [N,V]
    std::vector<RenderMesh> meshes;
    for (int f = 0; f < frames; ++f) {
      const int64_t i = f * (N - 1) / (frames - 1);
      RenderMesh m;
      m.vertices = verts[i];
      m.faces = faces;
      m.colors = colormap(value[i] / std::max(vmax, 1e-12));
      meshes.push_back(m);
    }
    return render_image(meshes, ro);
  };
  double gmax = 0, dmax = 0;
  for (const auto& c : e.components) {
    gmax = std::max(gmax, c.gradient_local.max().item<double>());
    for (int s = 0; s < 2; ++s) dmax = std::max(dmax, c.distance[s].max().item<double>());
  }
  std::vector<torch::Tensor> drawn = {e.mesh0};
  for (const auto& c : e.components)
    for (int s = 0; s < 2; ++s) drawn.insert(drawn.end(), {c.ours[s], c.swap[s]});
  ro.frame_points = box_corners(drawn);  // one camera for every panel: body sizes and strides compare
  std::vector<Image> grad, ours, swap;
  for (const auto& c : e.components) {
    grad.push_back(coloured(e.mesh0, c.gradient_local, gmax));
    for (int s = 0; s < 2; ++s) {
      ours.push_back(render_image(time_coded_meshes(c.ours[s], c.tau[s], faces, frames), ro));
      swap.push_back(coloured(c.swap[s], c.distance[s], dmax));
    }
  }
  const std::vector<std::pair<std::string, Image>> rows = {
      {"morphology_gradient", tile_images(grad, static_cast<int>(grad.size()), 6)},
      {"morphology_ours", tile_images(ours, static_cast<int>(ours.size()), 6)},
      {"morphology_swap", tile_images(swap, static_cast<int>(swap.size()), 6)}};
  std::vector<Image> all;
  for (const auto& [stem, im] : rows) {
    const std::string png = (fs::path(out) / (stem + ".png")).string();
    write_png(png, im);
    figures.push_back(png);
    all.push_back(im);
  }
  const std::string png = (fs::path(out) / "morphology.png").string();
  write_png(png, tile_images(all, 1, 16));
  figures.push_back(png);
  return {{"gradient_max_mm_per_unit", gmax * 1000.0}, {"distance_max_mm", dmax * 1000.0}};
}

}  // namespace

nlohmann::json run_morphology(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto dev = apply_common_options(a.common);
  // 1. Model, body, data; 2. the protocol (z*, gradient, ±σ motions, swap baseline, body parts).
  auto tm = load_trained_model(a.model, "best", dev);
  BodyModel body = load_body(a.body.empty() ? tm.config.body : a.body, dev);
  auto data = load_eval_data(a, *body, tm);
  MorphologyStudyOptions options = a.morphology;
  options.components = parse_components(a.components, std::min<int64_t>(tm.config.model.beta_dim(), body->num_betas()));
  const auto study = study_morphology(*tm.model, *body, data, tm.config.model.beta_dim(), options);
  std::cout << study.brief_report();
  // 3. Figures (Fig. 5) and metrics.
  fs::create_directories(a.out);
  nlohmann::json figures = nlohmann::json::array(), colour_scale;
  if (render_available()) colour_scale = write_morphology_figures(study, *body, a.out, figures);
  nlohmann::json j = study.to_json();
  j["command"] = "eval morphology";
  j["model"] = a.model;
  j["data"] = a.data;
  j["figures"] = figures;
  j["colour_scale"] = colour_scale;
  j["figure_layout"] = "rows: articulation gradient norm on the beta = 0 motion (viridis, normalised by the largest); ours at -sigma, +sigma per component "
                       "(coloured by frame time); body-swap baseline at -sigma, +sigma coloured by distance to ours (normalised by the largest)";
  write_metrics(j, a.out, t0);
  return j;
}

}  // namespace motionspace::cli
