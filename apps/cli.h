#pragma once
// Shared pieces of the motionspace command-line tool.
#include <CLI/CLI.hpp>

#include <set>
#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/complete/completion.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/data/pose_spec.h"
#include "motionspace/model/cvae.h"
#include "motionspace/motion/motion_export.h"
#include "motionspace/train/trainer.h"

namespace motionspace::cli {

/// Options every command that touches tensors takes.
struct CommonOptions {
  std::string device = "cpu";  // cpu | cuda | cuda:N
  int threads = 0;             // 0 = LibTorch default
};
void add_common_options(CLI::App& app, CommonOptions& common);
torch::Device apply_common_options(const CommonOptions& common);

/// "0.5,-1,2" → {0.5,-1,2}; rejects non-numbers and NaN/Inf naming the option.
std::vector<double> parse_numbers(const std::string& text, const std::string& option);

/// --fps, --no-glb, --bvh, --bvh-unit, --meshes.
void add_output_options(CLI::App* c, MotionOutputOptions& o);
/// The training callback of `train` and `demo`: a progress bar with the ETA on a terminal, one
/// line per epoch (validation error, best, time) on stderr.
TrainCallback training_progress_printer();

/// `complete`'s and `bench completion`'s flags of `CompletionOptions` (from its table), except those in `skip`.
void add_completion_flags(CLI::App* c, CompletionOptions& o, const std::set<std::string>& skip = {});

void add_body_commands(CLI::App& app);
void add_model_commands(CLI::App& app);
void add_data_commands(CLI::App& app);
void add_demo_command(CLI::App& app);
void add_view_command(CLI::App& app);
/// export bvh.
void add_export_commands(CLI::App& app);

/// One column of the viewer: a motion (`file`), or the steps of an interpolation at k = 0 … 1.
struct ViewerColumn {
  std::string name;
  std::string file;                ///< a .glb, or empty for `steps`
  std::vector<std::string> steps;  ///< .glb per k, in order
  std::string points;              ///< optional JSON of observed points over the motion, {"frames": [{"t": s, "p": [x,y,z,…]}]}
};
/// Writes the viewer site (web/viewer, three.js, the motions, manifest.json) into `site_dir`.
/// @throws ParseError when web/ or its npm packages are missing (`viewer_available`)
void write_viewer_site(const std::vector<ViewerColumn>& columns, const std::string& site_dir);
/// Whether this build finds the viewer's files and three.js.
bool viewer_available();
void add_import_commands(CLI::App& app);
void add_eval_commands(CLI::App& app);
void add_complete_commands(CLI::App& app);
void add_bench_commands(CLI::App& app);
/// encode-sequence, decode-sequence, generate, and `eval sequence` (after add_eval_commands).
void add_sequence_commands(CLI::App& app);

}  // namespace motionspace::cli
