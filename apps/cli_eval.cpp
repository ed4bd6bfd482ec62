// `motionspace eval …`: analysis of the space (Section 4). So far: `eval recon` (Section 4.2,
// Fig. 3) and `eval structure` (Section 4.3, Fig. 1).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <set>

#include <fmt/format.h>

#include "cli_eval.h"
#include "cli_options.h"
#include "motionspace/analysis/plot.h"
#include "motionspace/analysis/reconstruction.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/analysis/structure_study.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"

namespace motionspace::cli {

std::string training_data_path(const EvalArgs& a) {
  if (!a.train.empty()) return a.train;
  try {
    return read_training_data_record(a.model);
  } catch (const ParseError& e) {
    throw ParseError(e.file(), e.position(), e.message() + ": pass --train DATA.npz");
  }
}

void write_metrics(nlohmann::json& j, const std::string& out, std::chrono::steady_clock::time_point t0) {
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  write_file_atomically((std::filesystem::path(out) / "metrics.json").string(), j.dump(2) + "\n");
  std::cout << fmt::format("wrote {}/metrics.json and {} figures in {:.1f} s\n", out, j["figures"].size(), j["seconds"].get<double>());
}

AnchoredDataset load_eval_data(const EvalArgs& a, BodyModelImpl& body, const TrainedModel& tm) {
  const int anchors = static_cast<int>(tm.config.model.num_anchors());
  auto data = load_anchored_or_raw(a.data, body, anchors);
  if (a.split == "validation") data = split_by_source(data, tm.config, body).second;  // the sources the run held out
  if (data.size() == 0) throw ParseError(a.data, "", "no motions to evaluate (split '" + a.split + "')");
  if (data.theta.size(1) != anchors)
    throw ParseError(a.data, "theta", "expected " + std::to_string(anchors) + " anchors (the model's), got " + std::to_string(data.theta.size(1)));
  return data;
}

nlohmann::json run_recon(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto dev = apply_common_options(a.common);
  // 1. Model, body, data.
  auto phase2 = load_trained_model(a.model, "best", dev);
  BodyModel body = load_body(a.body.empty() ? phase2.config.body : a.body, dev);
  const int anchors = static_cast<int>(phase2.config.model.num_anchors());
  auto test = load_eval_data(a, *body, phase2);
  const std::string train_path = training_data_path(a);
  auto train_part = split_by_source(load_anchored_or_raw(train_path, *body, anchors), phase2.config, *body).first;
  // 2. Errors: PCA, the linear start, phase 1 and phase 2 (one protocol for every command).
  const auto comparison = compare_reconstruction(*body, a.model, train_part, test, dev);
  const auto W = body->data().weights;
  // 3. Figures and metrics.
  std::filesystem::create_directories(a.out);
  std::vector<std::string> figures;
  const std::string box = (std::filesystem::path(a.out) / "recon_box").string(), frames = (std::filesystem::path(a.out) / "recon_per_frame").string();
  std::vector<Series> per_motion, per_frame;
  for (auto r = comparison.rows.rbegin(); r != comparison.rows.rend(); ++r) {  // ours first
    per_motion.push_back({r->name, to_doubles(r->error.per_motion_mm)});
    per_frame.push_back({r->name, to_doubles(r->error.per_anchor_mm)});
  }
  write_box_plot(box, per_motion, fmt::format("Reconstruction error, {} held-out motions (Tukey boxes)", test.size()),
                 "mean per-vertex error per motion (mm)");
  write_line_plot(frames, per_frame, "Reconstruction error per anchor frame", "anchor frame", "mean per-vertex error (mm)", 1.0, 1.0);
  for (const auto& s : {box, frames}) figures.insert(figures.end(), {s + ".png", s + ".svg"});
  nlohmann::json j = comparison.to_json(W);
  j["command"] = "eval recon";
  j["model"] = a.model;
  j["data"] = a.data;
  j["training_data"] = train_path;
  j["anchors"] = anchors;
  j["figures"] = figures;
  std::cout << comparison.brief_report();
  write_metrics(j, a.out, t0);
  return j;
}

namespace {

/// Fig. 1 for one labelling: the motions' 2D projections coloured by class, for μ and μ/σ̄.
/// @return the files written
std::vector<std::string> write_structure_figures(const StructureStudy& study, const LabellingStructure& l, const std::string& out) {
  const std::string pcs = "first two principal components", lda = l.lda_fitted_on_training ? "discriminants of the training split" : "discriminants";
  const std::vector<std::tuple<std::string, std::string, torch::Tensor, std::string, std::string>> pictures = {
      {"", "Latent means (mu)", study.mu_2d, pcs, "PC"},
      {"_scaled", "Latent means in posterior units (mu/sigma)", study.scaled_2d, pcs, "PC"},
      {"_lda", "mu", l.lda_2d, lda, "LD"}};
  std::vector<std::string> files;
  for (const auto& [suffix, title, xy, projection, axis] : pictures) {
    std::vector<PointSeries> groups(l.classes.size());
    for (size_t c = 0; c < l.classes.size(); ++c) {
      groups[c].name = l.classes[c].empty() ? "(none)" : l.classes[c];
      // The discriminant view's legend carries each class's k-NN accuracy in μ (the caption of Fig. 1):
      // held out against the training split when measured, else cross-validated by source.
      const auto& by_class = l.latent_knn_heldout_accuracy_by_class.empty() ? l.latent_knn_accuracy_by_class : l.latent_knn_heldout_accuracy_by_class;
      if (axis == "LD") groups[c].name += fmt::format(": {:.0f} %", 100 * by_class[c]);
    }
    auto xy_cpu = xy.to(torch::kCPU, torch::kDouble).contiguous();
    for (size_t i = 0; i < l.motion_class.size(); ++i) {
      auto& g = groups[static_cast<size_t>(l.motion_class[i])];
      g.x.push_back(xy_cpu[static_cast<int64_t>(i)][0].item<double>());
      g.y.push_back(xy_cpu[static_cast<int64_t>(i)][1].item<double>());
    }
    const std::string stem = (std::filesystem::path(out) / ("structure_" + l.name + suffix)).string();
    const std::string caption = axis != "LD" ? ""
                                : fmt::format(" ({}{}-NN accuracy)", l.latent_knn_heldout_accuracy_by_class.empty() ? "" : "held-out ", study.options.neighbours);
    write_scatter_plot(stem, groups, fmt::format("{} of {} motions, {}, by {}{}", title, study.motions, projection, l.name, caption), axis + " 1",
                       axis + " 2");
    files.insert(files.end(), {stem + ".png", stem + ".svg"});
  }
  return files;
}

}  // namespace

nlohmann::json run_structure(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto dev = apply_common_options(a.common);
  // 1. Model, body, data (all motions, or the held-out sources), the run's training split.
  auto tm = load_trained_model(a.model, "best", dev);
  BodyModel body = load_body(a.body.empty() ? tm.config.body : a.body, dev);
  const int anchors = static_cast<int>(tm.config.model.num_anchors());
  auto data = load_eval_data(a, *body, tm);
  if (data.size() < 4) throw ParseError(a.data, "", "need at least 4 motions to measure structure, got " + std::to_string(data.size()));
  auto train_part = split_by_source(load_anchored_or_raw(training_data_path(a), *body, anchors), tm.config, *body).first;
  // 2. The protocol (PCA with as many components as the model has latent and shape dimensions), 3. figures and metrics.
  const int64_t k = tm.config.model.latent_dim() + tm.config.model.beta_dim();
  const auto study = study_structure(*tm.model, data, train_part, k, dev, a.structure);
  std::cout << study.brief_report();
  std::filesystem::create_directories(a.out);
  nlohmann::json j = study.to_json(), figures = nlohmann::json::array();
  for (const auto& l : study.labellings)
    for (const auto& f : write_structure_figures(study, l, a.out)) figures.push_back(f);
  j["command"] = "eval structure";
  j["model"] = a.model;
  j["data"] = a.data;
  j["figures"] = figures;
  write_metrics(j, a.out, t0);
  return j;
}

namespace {

/// Options every analysis takes.
void add_eval_options(CLI::App& sub, EvalArgs& a, const std::string& data_help) {
  sub.add_option("--model", a.model, "run folder")->required();
  sub.add_option("--data", a.data, data_help)->required();
  sub.add_option("--split", a.split, "all: every motion of --data; validation: only the sources the run held out of it")
      ->check(CLI::IsMember({"all", "validation"}))
      ->capture_default_str();
  sub.add_option("--train", a.train, "training data for the PCA baseline (default: the run's, from RUN/data.json)");
  sub.add_option("--body", a.body, "body SPEC (default: the run's)");
  sub.add_option("--out", a.out, "output folder")->required();
  add_common_options(sub, a.common);
}

void add_interpolation_options(CLI::App& sub, EvalArgs& a) {
  sub.add_option("--from", a.from, "start motion: INDEX, LABEL or LABEL:ATTRIBUTE (the most typical match); default: the standard pairs");
  sub.add_option("--to", a.to, "target motion, as --from");
  sub.add_option("--steps", a.steps, "values of k from 0 to 1")->capture_default_str();
}

void add_morphology_options(CLI::App& sub, EvalArgs& a) {
  add_table_flags(&sub, MorphologyStudyOptions::table(), a.morphology);
  sub.add_option("--components", a.components, "shape components, 1-based, comma-separated")->capture_default_str();
}

}  // namespace

void add_eval_commands(CLI::App& app) {
  auto* eval = app.add_subcommand("eval", "analyse a trained motion space (Section 4): metrics.json and figures");
  eval->require_subcommand(1);
  auto ra = std::make_shared<EvalArgs>();
  auto* recon = eval->add_subcommand("recon", "reconstruction error against the phase-1 model and the PCA baseline (Section 4.2, Fig. 3)");
  add_eval_options(*recon, *ra, "held-out dataset FILE.npz (anchored or raw)");
  recon->callback([ra] { run_recon(*ra); });

  auto sa = std::make_shared<EvalArgs>();
  auto* structure = eval->add_subcommand("structure", "label clustering in the latent space vs the PCA baseline and raw chi (Section 4.3, Fig. 1)");
  add_eval_options(*structure, *sa, "labelled dataset FILE.npz (anchored or raw)");
  add_table_flags(structure, StructureStudyOptions::table(), sa->structure);
  structure->callback([sa] { run_structure(*sa); });

  auto ia = std::make_shared<EvalArgs>();
  auto* itp = eval->add_subcommand("interpolate", "ours vs PCA and per-frame SLERP interpolation: duration, skating, penetration, jerk (Section 4.3, Fig. 4)");
  add_eval_options(*itp, *ia, "dataset FILE.npz holding the motions (anchored or raw)");
  add_interpolation_options(*itp, *ia);
  itp->callback([ia] { run_interpolation(*ia); });

  auto ma = std::make_shared<EvalArgs>();
  auto* morph = eval->add_subcommand("morphology", "a fixed z* at beta +-3 sigma: gradient heat map and the body-swap baseline (Section 4.4, Fig. 5)");
  add_eval_options(*morph, *ma, "dataset FILE.npz holding the motion of z* (anchored or raw)");
  add_morphology_options(*morph, *ma);
  morph->callback([ma] { run_morphology(*ma); });

  auto ga = std::make_shared<EvalArgs>();
  auto* generation = eval->add_subcommand("generation", "samples against held-out motions: FID, precision/recall, diversity, duration/displacement/pelvis distributions");
  add_eval_options(*generation, *ga, "held-out dataset FILE.npz (anchored or raw)");
  add_table_flags(generation, GenerationStudyOptions::table(), ga->generation);
  generation->callback([ga] { run_generation(*ga); });

  auto la = std::make_shared<EvalArgs>();
  auto* plaus = eval->add_subcommand("plausibility", "foot skating (GMD, NeMF), penetration, floating, jerk of data, reconstructions, samples, interpolations");
  add_eval_options(*plaus, *la, "held-out dataset FILE.npz (anchored or raw)");
  add_table_flags(plaus, GenerationStudyOptions::table(), la->generation);
  plaus->callback([la] { run_plausibility(*la); });

  auto pa = std::make_shared<EvalArgs>();
  auto* report = app.add_subcommand("report", "run every analysis (recon, structure, interpolate, morphology, generation, plausibility) and write OUT/index.html");
  add_eval_options(*report, *pa, "held-out labelled dataset FILE.npz (anchored or raw)");
  add_interpolation_options(*report, *pa);
  add_morphology_options(*report, *pa);
  add_table_flags(report, GenerationStudyOptions::table(), pa->generation);
  add_table_flags(report, StructureStudyOptions::table(), pa->structure, {}, "structure-");
  report->callback([pa] { run_report(*pa); });
}

}  // namespace motionspace::cli
