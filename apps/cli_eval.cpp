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
#include "motionspace/analysis/plot.h"
#include "motionspace/analysis/reconstruction.h"
#include "motionspace/analysis/structure.h"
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

std::vector<double> to_vector(const torch::Tensor& t) {
  auto c = t.to(torch::kCPU, torch::kDouble).contiguous();
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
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

namespace {

nlohmann::json error_json(const ReconstructionError& e, const torch::Tensor& weights) {
  auto pj = per_joint_mm(e.per_vertex_mm, weights);
  nlohmann::json joints;
  for (int64_t j = 0; j < pj.size(0); ++j)
    if (std::isfinite(pj[j].item<double>())) joints[j < kSmplJoints ? kSmplJointNames[static_cast<size_t>(j)] : std::to_string(j)] = pj[j].item<double>();
  const auto per_motion = to_vector(e.per_motion_mm);
  const auto box = tukey_box(per_motion);
  return {{"mean_mm", e.mean_mm},
          {"median_mm", e.median_mm},
          {"squared_m2", e.squared_m2},
          {"box_mm", {{"q1", box.q1}, {"median", box.median}, {"q3", box.q3}, {"whisker_low", box.whisker_low}, {"whisker_high", box.whisker_high},
                      {"outliers", box.outliers.size()}}},
          {"per_motion_mm", per_motion},
          {"per_frame_mm", to_vector(e.per_anchor_mm)},
          {"per_joint_mm", joints}};
}

/// Rows of an integer matrix, for JSON. @param[in] M [R,C] int64
std::vector<std::vector<int64_t>> tensor_to_rows(const torch::Tensor& M) {
  std::vector<std::vector<int64_t>> rows(static_cast<size_t>(M.size(0)));
  auto a = M.to(torch::kCPU, torch::kLong).contiguous();
  for (int64_t r = 0; r < M.size(0); ++r)
    for (int64_t c = 0; c < M.size(1); ++c) rows[static_cast<size_t>(r)].push_back(a[r][c].item<int64_t>());
  return rows;
}

/// The held-out confusion matrix of one labelling as text: rows the true classes held out, columns
/// every class by its row number ([k]; a class only the training split has gets a column alone).
std::string format_confusion(const std::string& labelling, const std::vector<std::string>& names, const torch::Tensor& counts) {
  std::string out = fmt::format("held-out 5-NN confusion in mu by {} (rows: true class, columns: predicted [k]):\n  {:<30}", labelling, "");
  for (size_t c = 0; c < names.size(); ++c) out += fmt::format(" {:>4}", fmt::format("[{}]", c));
  out += "\n";
  for (size_t r = 0; r < names.size(); ++r) {
    const bool held_out = counts[static_cast<int64_t>(r)].sum().item<int64_t>() > 0;
    out += fmt::format("  {:<30}", fmt::format("[{}] {}", r, names[r]));
    for (size_t c = 0; c < names.size() && held_out; ++c) out += fmt::format(" {:>4}", counts[static_cast<int64_t>(r)][static_cast<int64_t>(c)].item<int64_t>());
    out += held_out ? "\n" : " (training split only)\n";
  }
  return out;
}

/// Query and reference features in each space of `eval structure` for the held-out protocol:
/// `data` (encoded as mu, sigma) against the run's training split. The posterior units and the
/// standardisation of raw χ are taken over both sets together, so both share one geometry.
/// Empty when a motion of `data` shares a source with the training split.
std::map<std::string, std::pair<torch::Tensor, torch::Tensor>> heldout_reference_spaces(
    CvaeImpl& model, const PcaBaseline& pca, const AnchoredDataset& data, const AnchoredDataset& train_part, const torch::Tensor& mu,
    const torch::Tensor& sigma, torch::Device device) {
  const std::set<std::string> train_sources(train_part.sources.begin(), train_part.sources.end());
  for (const auto& s : data.sources)
    if (train_sources.count(s)) return {};
  const int64_t Q = data.size(), R = train_part.size();
  auto [mu_ref, sigma_ref] = encode_dataset(model, train_part, device);
  auto split = [&](const torch::Tensor& both) { return std::pair{both.narrow(0, 0, Q), both.narrow(0, Q, R)}; };
  return {{"latent", {mu, mu_ref}},
          {"latent_scaled", split(posterior_scaled(torch::cat({mu, mu_ref}), torch::cat({sigma, sigma_ref})))},
          {"pca", {pca.project(data).to(torch::kCPU), pca.project(train_part).to(torch::kCPU)}},
          {"raw_chi", split(raw_chi_features(concatenate(data, train_part)))}};
}

}  // namespace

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
    per_motion.push_back({r->name, to_vector(r->error.per_motion_mm)});
    per_frame.push_back({r->name, to_vector(r->error.per_anchor_mm)});
  }
  write_box_plot(box, per_motion, fmt::format("Reconstruction error, {} held-out motions (Tukey boxes)", test.size()),
                 "mean per-vertex error per motion (mm)");
  write_line_plot(frames, per_frame, "Reconstruction error per anchor frame", "anchor frame", "mean per-vertex error (mm)", 1.0, 1.0);
  for (const auto& s : {box, frames}) figures.insert(figures.end(), {s + ".png", s + ".svg"});
  nlohmann::json j;
  j["command"] = "eval recon";
  j["model"] = a.model;
  j["data"] = a.data;
  j["training_data"] = train_path;
  j["motions"] = test.size();
  j["anchors"] = anchors;
  j["pca_components"] = comparison.pca_components;
  j["pca_training_motions"] = comparison.training_motions;
  for (const auto& r : comparison.rows) j["models"][r.key] = error_json(r.error, W);
  j["figures"] = figures;
  std::cout << comparison.brief_report();
  write_metrics(j, a.out, t0);
  return j;
}

nlohmann::json run_structure(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto dev = apply_common_options(a.common);
  // 1. Model, body, data (all motions, or the held-out sources).
  auto tm = load_trained_model(a.model, "best", dev);
  BodyModel body = load_body(a.body.empty() ? tm.config.body : a.body, dev);
  const int anchors = static_cast<int>(tm.config.model.num_anchors());
  auto data = load_eval_data(a, *body, tm);
  if (data.size() < 4) throw ParseError(a.data, "", "need at least 4 motions to measure structure, got " + std::to_string(data.size()));
  // 2. The three spaces: latent μ, PCA-baseline coefficients (fitted on the run's training split), raw χ.
  auto [mu, sigma] = encode_dataset(*tm.model, data, dev);
  const int64_t k = tm.config.model.latent_dim() + tm.config.model.beta_dim();
  auto train_part = split_by_source(load_anchored_or_raw(training_data_path(a), *body, anchors), tm.config, *body).first;
  const PcaBaseline pca_baseline(train_part, k);
  auto pca = pca_baseline.project(data).to(torch::kCPU);
  auto chi = raw_chi_features(data);
  const std::vector<std::pair<std::string, torch::Tensor>> spaces = {
      {"latent", mu}, {"latent_scaled", posterior_scaled(mu, sigma)}, {"pca", pca}, {"raw_chi", chi}};
  // The held-out protocol, when no motion shares a source with the training split: each motion
  // classified by its nearest training motions, in the same four spaces.
  const auto reference = heldout_reference_spaces(*tm.model, pca_baseline, data, train_part, mu, sigma, dev);
  // 3. Every labelling the data carries: labels and text attributes (e.g. style).
  std::vector<std::pair<std::string, std::vector<std::string>>> labellings = {{"label", data.labels}};
  for (const auto& [name, values] : data.text_attributes)
    if (name != "take") labellings.emplace_back(name, values);  // a take number is no class
  // Cross-validation folds keep every source (recording) whole.
  const auto groups = label_classes(data.sources);
  std::filesystem::create_directories(a.out);
  const auto scaled = posterior_scaled(mu, sigma);
  const std::vector<std::tuple<std::string, std::string, torch::Tensor>> pictures = {
      {"", "Latent means (mu)", pca_2d(mu)}, {"_scaled", "Latent means in posterior units (mu/sigma)", pca_2d(scaled)}};
  nlohmann::json j, figures = nlohmann::json::array();
  std::string heldout_lines, confusion_lines;
  std::map<std::string, std::vector<std::string>> reference_labellings = {{"label", train_part.labels}};
  for (const auto& [name, values] : train_part.text_attributes) reference_labellings[name] = values;
  std::cout << fmt::format("structure of {} motions (silhouette / {}-NN accuracy, {}-fold cross-validated by source):\n", data.size(), 5, 5);
  std::cout << fmt::format("  {:<12} {:>8} {:>22} {:>22} {:>22} {:>22}\n", "labels", "classes", "latent mu", "latent mu/sigma",
                           fmt::format("PCA ({} dims)", k), "raw chi");
  for (const auto& [name, labels] : labellings) {
    std::vector<std::string> classes_names;
    auto classes = label_classes(labels, &classes_names);
    if (classes_names.size() < 2) continue;
    nlohmann::json m;
    std::string line = fmt::format("  {:<12} {:>8}", name, classes_names.size());
    for (const auto& [space, X] : spaces) {
      const double sil = silhouette_score(X, classes), acc = knn_accuracy(X, classes, 5, 5, 0, groups);
      m[space] = {{"silhouette", sil}, {"knn5_accuracy", acc}};
      line += fmt::format(" {:>10.3f} / {:>8.1f} %", sil, 100 * acc);
    }
    std::cout << line << "\n";
    if (!reference.empty() && reference_labellings.count(name)) {
      // Classes over both sets, so a class only the training split has still counts.
      std::vector<std::string> both = labels;
      const auto& ref_labels = reference_labellings.at(name);
      both.insert(both.end(), ref_labels.begin(), ref_labels.end());
      const auto all_classes = label_classes(both);
      const std::vector<int64_t> query_classes(all_classes.begin(), all_classes.begin() + static_cast<int64_t>(labels.size()));
      const std::vector<int64_t> ref_classes(all_classes.begin() + static_cast<int64_t>(labels.size()), all_classes.end());
      std::string held = fmt::format("  {:<12} {:>8}", name, "held out");
      std::vector<std::string> all_names;
      label_classes(both, &all_names);
      const auto num_classes = static_cast<int64_t>(all_names.size());
      for (const auto& [space, X] : spaces) {
        const auto& [query_X, reference_X] = reference.at(space);
        const auto predicted = knn_predict_against(query_X, reference_X, ref_classes, num_classes, 5);
        const double acc = (predicted == torch::tensor(query_classes, torch::kLong)).to(torch::kDouble).mean().item<double>();
        m[space]["knn5_heldout_accuracy"] = acc;
        held += fmt::format(" {:>10} / {:>8.1f} %", "", 100 * acc);
        if (space == "latent") {
          const auto counts = confusion_matrix(query_classes, predicted, num_classes);
          m[space]["knn5_heldout_confusion"] = {{"classes", all_names}, {"counts", tensor_to_rows(counts)}};
          confusion_lines += format_confusion(name, all_names, counts);
        }
      }
      heldout_lines += held + "\n";
    }
    nlohmann::json counts;
    for (const auto& [suffix, title, xy] : pictures) {
      std::vector<PointSeries> groups(classes_names.size());
      for (size_t c = 0; c < classes_names.size(); ++c) groups[c].name = classes_names[c].empty() ? "(none)" : classes_names[c];
      auto xy_cpu = xy.to(torch::kCPU, torch::kDouble).contiguous();
      for (size_t i = 0; i < classes.size(); ++i) {
        auto& g = groups[static_cast<size_t>(classes[i])];
        g.x.push_back(xy_cpu[static_cast<int64_t>(i)][0].item<double>());
        g.y.push_back(xy_cpu[static_cast<int64_t>(i)][1].item<double>());
      }
      for (const auto& g : groups) counts[g.name] = g.x.size();
      const std::string stem = (std::filesystem::path(a.out) / ("structure_" + name + suffix)).string();
      write_scatter_plot(stem, groups, fmt::format("{} of {} motions, first two principal components, by {}", title, data.size(), name), "PC 1", "PC 2");
      figures.push_back(stem + ".png");
      figures.push_back(stem + ".svg");
    }
    m["classes"] = counts;
    j["labellings"][name] = m;
  }
  if (!heldout_lines.empty())
    std::cout << fmt::format("held-out {}-NN accuracy: each motion classified by its nearest motions of the run's training split ({}):\n", 5,
                             train_part.size())
              << heldout_lines << confusion_lines;
  else
    std::cout << "(no held-out 5-NN accuracy: the data shares sources with the run's training split; use --split validation)\n";
  j["heldout_reference_motions"] = reference.empty() ? 0 : train_part.size();
  j["command"] = "eval structure";
  j["model"] = a.model;
  j["data"] = a.data;
  j["motions"] = data.size();
  j["pca_components"] = k;
  j["raw_chi_features"] = chi.size(1);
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

void add_sampling_options(CLI::App& sub, EvalArgs& a) {
  sub.add_option("--samples", a.samples, "motions sampled (0: max(200, the data's motions))")->check(CLI::NonNegativeNumber)->capture_default_str();
  sub.add_option("--seed", a.seed, "seed of the samples")->capture_default_str();
}

void add_morphology_options(CLI::App& sub, EvalArgs& a) {
  sub.add_option("--motion", a.motion, "motion of z*: INDEX, LABEL or LABEL:ATTRIBUTE (default: the most typical run)");
  sub.add_option("--components", a.components, "shape components, 1-based, comma-separated")->capture_default_str();
  sub.add_option("--sigmas", a.sigmas, "beta = mean +- this many standard deviations")->capture_default_str();
  sub.add_option("--beta-scale", a.beta_scale, "data: mean and standard deviation of the data's betas; unit: mean 0, deviation 1 (SMPL's convention)")
      ->check(CLI::IsMember({"data", "unit"}))
      ->capture_default_str();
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
  add_sampling_options(*generation, *ga);
  generation->callback([ga] { run_generation(*ga); });

  auto la = std::make_shared<EvalArgs>();
  auto* plaus = eval->add_subcommand("plausibility", "foot skating (GMD, NeMF), penetration, floating, jerk of data, reconstructions, samples, interpolations");
  add_eval_options(*plaus, *la, "held-out dataset FILE.npz (anchored or raw)");
  add_sampling_options(*plaus, *la);
  plaus->callback([la] { run_plausibility(*la); });

  auto pa = std::make_shared<EvalArgs>();
  auto* report = app.add_subcommand("report", "run every analysis (recon, structure, interpolate, morphology, generation, plausibility) and write OUT/index.html");
  add_eval_options(*report, *pa, "held-out labelled dataset FILE.npz (anchored or raw)");
  add_interpolation_options(*report, *pa);
  add_morphology_options(*report, *pa);
  add_sampling_options(*report, *pa);
  report->callback([pa] { run_report(*pa); });
}

}  // namespace motionspace::cli
