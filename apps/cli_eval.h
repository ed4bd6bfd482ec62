#pragma once
// Shared pieces of `motionspace eval …` and `motionspace report`.
#include <nlohmann/json.hpp>

#include <chrono>
#include <string>
#include <vector>

#include "cli.h"
#include "motionspace/analysis/generation_study.h"
#include "motionspace/analysis/metrics_json.h"
#include "motionspace/analysis/morphology_study.h"
#include "motionspace/analysis/structure_study.h"

namespace motionspace::cli {

/// Arguments of every analysis.
struct EvalArgs {
  CommonOptions common;
  std::string model, data, train, body, out, split = "all";
  // interpolate
  std::string from, to;  // motion selectors (see `select_motion`); both empty = the standard pairs the data has
  int steps = 11;        // values of k in [0, 1]
  // structure, morphology, generation and plausibility: their options' tables give the flags
  StructureStudyOptions structure;
  MorphologyStudyOptions morphology;
  std::string components = "1,2";  // morphology's shape components, 1-based
  GenerationStudyOptions generation;
};

/// The training data of a run: --train, else the run's record (`read_training_data_record`).
std::string training_data_path(const EvalArgs& a);
/// The evaluation data: `--data` (anchored or raw), restricted to the held-out sources with
/// `--split validation`; checks the anchor count against the model's.
AnchoredDataset load_eval_data(const EvalArgs& a, BodyModelImpl& body, const TrainedModel& tm);

/// Finishes an analysis: records the seconds since `t0`, writes OUT/metrics.json atomically and
/// says so with the count of `j["figures"]`.
void write_metrics(nlohmann::json& j, const std::string& out, std::chrono::steady_clock::time_point t0);

// Each analysis writes OUT/metrics.json and its figures and returns the metrics.
nlohmann::json run_recon(const EvalArgs& a);
nlohmann::json run_structure(const EvalArgs& a);
nlohmann::json run_interpolation(const EvalArgs& a);
nlohmann::json run_morphology(const EvalArgs& a);
nlohmann::json run_generation(const EvalArgs& a);
nlohmann::json run_plausibility(const EvalArgs& a);
/// All four into OUT/<analysis>/ and OUT/index.html (offline: relative links, inline style).
void run_report(const EvalArgs& a);

}  // namespace motionspace::cli
