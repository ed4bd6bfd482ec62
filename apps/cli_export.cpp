// `motionspace export bvh`: motions written by motionspace (or AMASS npz files) as BVH.
#include <filesystem>
#include <iostream>
#include <memory>

#include "cli.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/data/amass_import.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/motion_export.h"

namespace motionspace::cli {
namespace {
namespace fs = std::filesystem;

struct ExportArgs {
  CommonOptions common;
  std::vector<std::string> in;
  std::string out, body = "procedural", model;
  double fps = 0.0;
  BvhExportOptions bvh;
};

/// Where `input` goes: `--out` itself for one input named *.bvh, else OUT/STEM.bvh.
std::string bvh_path_for(const ExportArgs& a, const std::string& input) {
  if (a.in.size() == 1 && fs::path(a.out).extension() == ".bvh") return a.out;
  return (fs::path(a.out) / fs::path(input).stem()).string() + ".bvh";
}

void run_export_bvh(const ExportArgs& a) {
  a.bvh.validate();
  const auto dev = apply_common_options(a.common);
  const std::string body_spec = a.model.empty() ? a.body : read_run_config(a.model).body;
  BodyModel body = load_body(body_spec, dev);
  AmassImportOptions read;
  read.fps = a.fps;
  for (const auto& input : a.in) {
    const RawMotion motion = load_amass(input, *body, read);
    const auto path = bvh_path_for(a, input);
    write_bvh(path, *body, motion, a.bvh);
    std::cout << "wrote " << path << " (" << motion.num_frames() << " frames at " << motion.fps << " fps, " << a.bvh.unit << ")\n";
  }
}

}  // namespace

void add_export_commands(CLI::App& app) {
  auto args = std::make_shared<ExportArgs>();
  auto* exp = app.add_subcommand("export", "write motions for other tools");
  exp->require_subcommand(1);
  auto* bvh = exp->add_subcommand(
      "bvh", "AMASS-style npz motions (what sample, decode, generate… write; AMASS files) as BVH on the body's skeleton: SMPL joint names, ZXY Euler angles");
  bvh->add_option("--in", args->in, "motion npz files (poses, trans, betas, mocap_framerate)")->required()->check(CLI::ExistingFile);
  bvh->add_option("--out", args->out, "FILE.bvh (one input) or a folder (OUT/STEM.bvh per input)")->required();
  bvh->add_option("--body", args->body, "body SPEC the motions were decoded on: procedural | smpl:PATH.npz | makehuman:ASSETS_DIR | MODEL.npz")
      ->capture_default_str();
  bvh->add_option("--model", args->model, "take the body of this run folder instead of --body");
  bvh->add_option("--unit", args->bvh.unit, "length unit of offsets and root position: m or cm")->capture_default_str()->check(CLI::IsMember({"m", "cm"}));
  bvh->add_option("--fps", args->fps, "resample to this frame rate (0: the file's)")->capture_default_str()->check(CLI::NonNegativeNumber);
  add_common_options(*bvh, args->common);
  bvh->callback([args] { run_export_bvh(*args); });
}

}  // namespace motionspace::cli
