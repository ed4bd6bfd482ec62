// `motionspace eval generation` (do samples look like the held-out motions?) and `eval
// plausibility` (do motions keep their feet on the ground?): docs/plausibility.md.
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <iostream>

#include "cli_eval.h"
#include "motionspace/analysis/generation_study.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/io/parse_error.h"

namespace motionspace::cli {
namespace {

namespace fs = std::filesystem;

/// What both analyses read: the run, its body, the evaluation data and the run's training split.
struct GenerationInputs {
  TrainedModel tm;
  BodyModel body{nullptr};
  AnchoredDataset data, train_part;
  GenerationStudyOptions options;
};

GenerationInputs load_inputs(const EvalArgs& a) {
  GenerationInputs in;
  const auto device = apply_common_options(a.common);
  in.tm = load_trained_model(a.model, "best", device);
  in.body = load_body(a.body.empty() ? in.tm.config.body : a.body, device);
  in.data = load_eval_data(a, *in.body, in.tm);
  if (in.data.size() < 8) throw ParseError(a.data, "", "need at least 8 motions to compare distributions, got " + std::to_string(in.data.size()));
  const int anchors = static_cast<int>(in.tm.config.model.num_anchors());
  in.train_part = split_by_source(load_anchored_or_raw(training_data_path(a), *in.body, anchors), in.tm.config, *in.body).first;
  in.options = a.generation;
  return in;
}

}  // namespace

nlohmann::json run_generation(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  GenerationInputs in = load_inputs(a);
  const auto study = study_generation(in.tm, *in.body, in.data, in.train_part, in.options);
  std::cout << study.brief_report();
  nlohmann::json j = study.to_json();
  j["figures"] = nlohmann::json::array();
  fs::create_directories(a.out);
  write_metrics(j, a.out, t0);
  return j;
}

nlohmann::json run_plausibility(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  GenerationInputs in = load_inputs(a);
  const auto study = study_plausibility(in.tm, *in.body, in.data, in.train_part, in.options);
  std::cout << study.brief_report();
  nlohmann::json j = study.to_json();
  j["figures"] = nlohmann::json::array();
  fs::create_directories(a.out);
  write_metrics(j, a.out, t0);
  return j;
}

}  // namespace motionspace::cli
