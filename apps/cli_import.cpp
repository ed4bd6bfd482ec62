// `motionspace import amass|bvh` and `motionspace cycles`: real motion data in.
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>

#include <fmt/format.h>

#include "cli.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/data/amass_import.h"
#include "motionspace/data/bvh_retarget.h"
#include "motionspace/data/cycle_extraction.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"

namespace motionspace::cli {
namespace {

struct ImportArgs {
  CommonOptions common;
  std::vector<std::string> files;
  std::string out, body = "procedural", map, report, betas;
  AmassImportOptions amass;
  RetargetOptions retarget;
  int jobs = 0;
};

/// Expands directories into their *.ext files (sorted), keeps files as given.
std::vector<std::string> expand_inputs(const std::vector<std::string>& inputs, const std::string& ext) {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  for (const auto& in : inputs) {
    if (fs::is_directory(in)) {
      std::vector<std::string> found;
      for (const auto& e : fs::recursive_directory_iterator(in))
        if (e.is_regular_file() && e.path().extension() == ext) found.push_back(e.path().string());
      std::sort(found.begin(), found.end());
      if (found.empty()) throw ParseError(in, "", "directory holds no " + ext + " files");
      out.insert(out.end(), found.begin(), found.end());
    } else {
      if (!fs::exists(in)) throw ParseError(in, "", "no such file");
      out.push_back(in);
    }
  }
  return out;
}

void run_import_amass(ImportArgs& a) {
  const auto dev = apply_common_options(a.common);
  BodyModel body = load_body(a.body, dev);
  auto files = expand_inputs(a.files, ".npz");
  auto ds = import_amass(files, *body, a.amass);
  ds.save(a.out);
  double frames = 0;
  for (const auto& m : ds.motions) frames += static_cast<double>(m.num_frames());
  std::cout << fmt::format("wrote {} ({} motions, {:.0f} frames)\n", a.out, ds.size(), frames);
}

void run_import_bvh(ImportArgs& a) {
  const auto dev = apply_common_options(a.common);
  BodyModel body = load_body(a.body, dev);
  auto files = expand_inputs(a.files, ".bvh");
  if (!a.betas.empty()) a.retarget.betas = parse_numbers(a.betas, "--betas");
  if (static_cast<int64_t>(a.retarget.betas.size()) > body->num_betas())
    throw ParseError("", "--betas", "the body has " + std::to_string(body->num_betas()) + " shape coefficients, got " + std::to_string(a.retarget.betas.size()));
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<RetargetResult> reports;
  auto ds = import_bvh(files, *body, a.retarget, a.map, a.jobs, &reports);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ds.save(a.out);
  nlohmann::json j;
  double mean = 0, worst = 0, frames = 0;
  for (const auto& r : reports) {
    std::cout << r.brief_report() << "\n";
    mean += r.mean_mm / static_cast<double>(reports.size());
    worst = std::max(worst, r.max_mm);
    frames += static_cast<double>(r.motion.num_frames());
    nlohmann::json per_joint;
    for (int k = 0; k < kSmplJoints; ++k)
      if (r.joint_mean_mm[static_cast<size_t>(k)] > 0) per_joint[kSmplJointNames[static_cast<size_t>(k)]] = r.joint_mean_mm[static_cast<size_t>(k)];
    j["files"].push_back({{"source", r.motion.source}, {"label", r.motion.label}, {"map", r.map_name}, {"scale", r.scale}, {"unit", bvh_unit_name(r.scale)},
                          {"frames", r.motion.num_frames()}, {"mean_mm", r.mean_mm}, {"max_mm", r.max_mm},
                          {"init_mean_mm", r.init_mean_mm}, {"joint_mean_mm", per_joint}, {"seconds", r.seconds}});
  }
  j["summary"] = {{"files", reports.size()}, {"mean_of_file_means_mm", mean}, {"max_mm", worst}, {"frames", frames}, {"seconds", seconds}};
  std::cout << fmt::format("wrote {} ({} motions, {:.0f} frames); joint error: mean of file means {:.1f} mm, max {:.1f} mm; {:.1f} s\n",
                           a.out, ds.size(), frames, mean, worst, seconds);
  if (!a.report.empty()) write_file_atomically(a.report, j.dump(2) + "\n");
}

struct CycleArgs {
  CommonOptions common;
  std::string in, out, body = "procedural", templates, report;
  CycleExtractionOptions options;
};

void run_cycles(CycleArgs& a) {
  const auto dev = apply_common_options(a.common);
  BodyModel body = load_body(a.body, dev);
  auto raw = RawDataset::load(a.in);
  std::vector<CycleTemplate> templates;
  if (!a.templates.empty()) {
    auto t = RawDataset::load(a.templates);
    for (size_t i = 0; i < t.size(); ++i) {
      if (t.motions[i].num_frames() < 3) throw ParseError(a.templates, "poses", "template " + std::to_string(i) + " has fewer than 3 frames");
      templates.push_back({t.motions[i].label.empty() ? "template " + std::to_string(i) : t.motions[i].label, t.motions[i]});
    }
  }
  auto r = extract_cycles(raw, *body, templates, a.options);
  if (r.cycles.empty()) throw std::runtime_error("cycles: no cycle found in " + a.in + " (threshold " + std::to_string(a.options.threshold) + "; try a larger --threshold)");
  r.dataset.save(a.out);
  std::cout << r.brief_report() << "\n";
  // Duration distribution per label.
  std::map<std::string, std::vector<double>> by_label;
  for (size_t i = 0; i < r.cycles.size(); ++i) by_label[r.dataset.labels[i]].push_back(r.cycles[i].duration);
  nlohmann::json j;
  for (auto& [label, d] : by_label) {
    std::sort(d.begin(), d.end());
    auto q = [&](double p) { return d[static_cast<size_t>(p * static_cast<double>(d.size() - 1) + 0.5)]; };
    std::cout << fmt::format("  {:<18} {:4d} cycles, duration min {:.2f}  p10 {:.2f}  median {:.2f}  p90 {:.2f}  max {:.2f} s\n",
                             label.empty() ? "(no label)" : label, d.size(), q(0), q(0.1), q(0.5), q(0.9), q(1));
    j["labels"][label] = {{"count", d.size()}, {"min", q(0)}, {"p10", q(0.1)}, {"median", q(0.5)}, {"p90", q(0.9)}, {"max", q(1)}};
  }
  std::cout << "wrote " << a.out << " (" << r.cycles.size() << " cycles, " << a.options.anchoring.num_anchors << " anchors each)\n";
  if (!a.report.empty()) {
    for (size_t i = 0; i < r.cycles.size(); ++i) {
      const auto& c = r.cycles[i];
      j["cycles"].push_back({{"source", r.dataset.sources[i]}, {"label", r.dataset.labels[i]}, {"motion", c.motion}, {"start", c.start},
                             {"end", c.end}, {"duration", c.duration}, {"template", c.template_index}, {"distance", c.distance},
                             {"heading_change_deg", r.dataset.attributes.at("heading_change_deg")[i]},
                             {"file_label", r.dataset.text_attributes.at("file_label")[i]}});
    }
    j["per_motion"] = r.per_motion;
    j["summary"] = {{"cycles", r.cycles.size()}, {"motions", raw.size()}, {"frames", r.frames}, {"dtw_seconds", r.dtw_seconds}, {"seconds", r.seconds}};
    write_file_atomically(a.report, j.dump(2) + "\n");
  }
}

}  // namespace

void add_import_commands(CLI::App& app) {
  auto args = std::make_shared<ImportArgs>();
  auto* imp = app.add_subcommand("import", "import motion capture (AMASS npz, BVH) as a raw motion dataset");
  imp->require_subcommand(1);

  auto* amass = imp->add_subcommand("amass", "AMASS npz files (SMPL, SMPL-H, SMPL-X) → raw dataset, Z up → Y up");
  amass->add_option("files", args->files, "AMASS .npz files or directories")->required();
  amass->add_option("--out", args->out, "output raw dataset FILE.npz")->required();
  amass->add_option("--fps", args->amass.fps, "resample to this frame rate (0 = keep)")->capture_default_str();
  amass->add_option("--up", args->amass.up, "up axis of the files: auto (key up_axis, else z), z or y")->capture_default_str();
  amass->add_option("--body", args->body, "body SPEC (its pelvis J0(beta) is used for the axis change)")->capture_default_str();
  add_common_options(*amass, args->common);
  amass->callback([args] { run_import_amass(*args); });

  auto* bvh = imp->add_subcommand("bvh", "BVH files → body model fit (SMPL^-1 of Section 3.1) → raw dataset");
  bvh->add_option("files", args->files, "BVH files or directories")->required();
  bvh->add_option("--out", args->out, "output raw dataset FILE.npz")->required();
  bvh->add_option("--body", args->body, "body SPEC to fit")->capture_default_str();
  bvh->add_option("--map", args->map, "JSON joint map {\"pelvis\": \"Hips\", …} (default: detect bandai, cmu, mixamo)");
  bvh->add_option("--fps", args->retarget.fps, "resample to this frame rate (0 = keep)")->capture_default_str();
  bvh->add_option("--scale", args->retarget.scale, "metres per file unit (0 = detect m, CMU's 1/0.45 in, inch, cm or mm from the skeleton height)")->capture_default_str();
  bvh->add_option("--up", args->retarget.up, "up axis of the files: y or z")->capture_default_str();
  bvh->add_option("--iterations", args->retarget.iterations, "fit iterations")->capture_default_str();
  bvh->add_option("--lr", args->retarget.lr, "Adam step for rotations and translation")->capture_default_str();
  bvh->add_option("--frames-per-batch", args->retarget.frames_per_batch, "files are fitted in batches of about this many frames")->capture_default_str();
  bvh->add_option("--smooth", args->retarget.smooth_weight, "temporal smoothness weight")->capture_default_str();
  bvh->add_flag("!--no-fit-betas", args->retarget.fit_betas, "keep beta fixed (zeros or --betas)");
  bvh->add_option("--betas", args->betas, "initial (with --no-fit-betas: fixed) shape coefficients, comma-separated");
  bvh->add_option("--num-betas", args->retarget.num_betas, "beta coefficients to fit (0 = all)")->capture_default_str();
  bvh->add_option("--jobs", args->jobs, "files fitted in parallel (0 = hardware threads)")->capture_default_str();
  bvh->add_option("--report", args->report, "write per-file fit errors as JSON here");
  add_common_options(*bvh, args->common);
  bvh->callback([args] { run_import_bvh(*args); });

  auto cargs = std::make_shared<CycleArgs>();
  auto* cycles = app.add_subcommand("cycles", "extract gait cycles by subsequence DTW against 4D templates (Section 4.1) → anchored dataset");
  cycles->add_option("--in", cargs->in, "raw dataset FILE.npz (e.g. from import)")->required();
  cycles->add_option("--out", cargs->out, "output anchored dataset FILE.npz")->required();
  cycles->add_option("--templates", cargs->templates, "raw dataset whose motions are the templates (default: built-in left/right-foot cycles of walking, walking backward and running)");
  cycles->add_option("--threshold", cargs->options.threshold, "keep subsequences with DTW distance below this")->capture_default_str();
  cycles->add_option("--turn-threshold", cargs->options.turn_threshold_deg,
                     "degrees of heading change from which a cycle is labelled a turn (the file's label is kept as attribute file_label)")
      ->capture_default_str();
  cycles->add_option("--in-place-speed", cargs->options.in_place_speed, "m/s below which a cycle is labelled in place")->capture_default_str();
  cycles->add_option("--flight-clearance", cargs->options.flight_clearance, "m above the floor at which a foot is off the ground")->capture_default_str();
  cycles->add_option("--run-flight", cargs->options.run_flight_fraction, "share of frames in flight from which a cycle is a run")->capture_default_str();
  cycles->add_option("--dash-speed", cargs->options.dash_speed, "m/s from which a run is a dash")->capture_default_str();
  cycles->add_option("--min-duration", cargs->options.min_duration, "shortest cycle, seconds")->capture_default_str();
  cycles->add_option("--max-duration", cargs->options.max_duration, "longest cycle, seconds")->capture_default_str();
  cycles->add_option("--anchors", cargs->options.anchoring.num_anchors, "anchor frames n per cycle")->capture_default_str();
  cycles->add_option("--body", cargs->body, "body SPEC (rest pelvis for canonicalisation; built-in templates)")->capture_default_str();
  cycles->add_option("--report", cargs->report, "write every cycle (source, frames, distance) as JSON here");
  add_common_options(*cycles, cargs->common);
  cycles->callback([cargs] { run_cycles(*cargs); });
}

}  // namespace motionspace::cli
