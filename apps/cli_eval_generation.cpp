// `motionspace eval generation` (do samples look like the held-out motions?) and `eval
// plausibility` (do motions keep their feet on the ground?): docs/plausibility.md.
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <iostream>

#include <ATen/CPUGeneratorImpl.h>
#include <fmt/format.h>

#include "cli_eval.h"
#include "motionspace/analysis/generation.h"
#include "motionspace/analysis/interpolation.h"
#include "motionspace/analysis/motion_quality.h"
#include "motionspace/analysis/reconstruction.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/foot_planting.h"

namespace motionspace::cli {
namespace {

namespace fs = std::filesystem;

/// What every generation and plausibility row needs: the model, its body, the evaluation data,
/// the run's training split and the PCA baseline fitted on it.
struct GenerationSetup {
  TrainedModel tm;
  BodyModel body{nullptr};
  AnchoredDataset data, train_part;
  std::unique_ptr<PcaBaseline> pca;
  torch::Device device = torch::kCPU;
  int64_t sample_count = 0;
};

GenerationSetup load_setup(const EvalArgs& a) {
  GenerationSetup s;
  s.device = apply_common_options(a.common);
  s.tm = load_trained_model(a.model, "best", s.device);
  s.body = load_body(a.body.empty() ? s.tm.config.body : a.body, s.device);
  s.data = load_eval_data(a, *s.body, s.tm);
  if (s.data.size() < 8) throw ParseError(a.data, "", "need at least 8 motions to compare distributions, got " + std::to_string(s.data.size()));
  const int anchors = static_cast<int>(s.tm.config.model.num_anchors());
  s.train_part = split_by_source(load_anchored_or_raw(training_data_path(a), *s.body, anchors), s.tm.config, *s.body).first;
  s.pca = std::make_unique<PcaBaseline>(s.train_part, s.tm.config.model.latent_dim() + s.tm.config.model.beta_dim());
  if (a.samples < 0) throw ParseError("", "--samples", "expected >= 0, got " + std::to_string(a.samples));
  s.sample_count = a.samples > 0 ? a.samples : std::max<int64_t>(200, s.data.size());
  return s;
}

DecodedMotion as_motion(const AnchoredDataset& d) { return {d.theta, d.gamma, d.tau}; }

/// The data's betas, repeated in order to `count` rows: samples are drawn for the same bodies.
torch::Tensor betas_for(const AnchoredDataset& d, int64_t count) {
  return d.betas.index_select(0, torch::arange(count, torch::kLong) % d.size()).contiguous();
}

DecodedMotion to_cpu(const DecodedMotion& m) { return {m.theta.cpu(), m.gamma.cpu(), m.tau.cpu()}; }

/// Samples of the model from `prior`, decoded for the data's bodies.
DecodedMotion model_samples(GenerationSetup& s, const LatentPrior& prior, const torch::Tensor& betas, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  torch::NoGradGuard no_grad;
  auto z = prior.sample(betas.size(0), gen).to(s.device);
  return to_cpu(s.tm.model->decode(z, betas.to(s.device)));
}

DecodedMotion pca_samples(const GenerationSetup& s, int64_t count, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed + 1);
  torch::NoGradGuard no_grad;
  return to_cpu(s.pca->sample(count, gen));
}

nlohmann::json percentiles_json(const Percentiles& p) { return {{"p10", p.p10}, {"p50", p.p50}, {"p90", p.p90}}; }

nlohmann::json score_json(const GenerationScore& g) {
  auto stats = [](const MotionStatistics& m) {
    return nlohmann::json{{"duration_s", percentiles_json(m.duration_s)}, {"displacement_m", percentiles_json(m.displacement_m)},
                          {"pelvis_range_m", percentiles_json(m.pelvis_range_m)}};
  };
  return {{"fid", g.fid},
          {"reference_fid", g.reference_fid},
          {"fid_ratio", g.fid / std::max(g.reference_fid, 1e-12)},
          {"precision", g.precision},
          {"recall", g.recall},
          {"reference_precision", g.reference_precision},
          {"reference_recall", g.reference_recall},
          {"diversity", g.diversity},
          {"data_diversity", g.data_diversity},
          {"samples", stats(g.samples)},
          {"data", stats(g.data)},
          {"sample_count", g.sample_count},
          {"data_count", g.data_count},
          {"train_count", g.train_count},
          {"feature_dims", g.feature_dims}};
}

/// Midpoints (k = ½) of `pairs` random pairs of the data by ours, PCA and per-frame SLERP.
struct Midpoints {
  DecodedMotion ours, pca, slerp;
  torch::Tensor betas;
};

Midpoints interpolation_midpoints(GenerationSetup& s, int64_t pairs, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed + 2);
  const int64_t S = s.data.size();
  auto first = torch::randperm(S, gen, torch::kLong).narrow(0, 0, std::min(pairs, S));
  auto second = (first + 1 + torch::randint(S - 1, {first.size(0)}, gen, torch::kLong)) % S;  // never the same motion
  auto indices = [](const torch::Tensor& t) { return std::vector<int64_t>(t.data_ptr<int64_t>(), t.data_ptr<int64_t>() + t.numel()); };
  const AnchoredDataset a = s.data.subset(indices(first.contiguous())), b = s.data.subset(indices(second.contiguous()));
  Midpoints m;
  m.betas = 0.5 * (a.betas + b.betas);
  torch::NoGradGuard no_grad;
  auto [mu_a, sigma_a] = encode_dataset(*s.tm.model, a, s.device);
  auto [mu_b, sigma_b] = encode_dataset(*s.tm.model, b, s.device);
  m.ours = to_cpu(s.tm.model->decode((0.5 * (mu_a + mu_b)).to(s.device), m.betas.to(s.device)));
  m.pca = to_cpu(s.pca->decode(0.5 * (s.pca->project(a) + s.pca->project(b))));
  std::vector<torch::Tensor> theta, gamma, tau;
  for (int64_t i = 0; i < first.size(0); ++i) {
    auto idx = torch::stack({first[i], second[i]});
    auto [motion, betas] = slerp_interpolation(s.data.theta.index_select(0, idx), s.data.gamma.index_select(0, idx), s.data.tau.index_select(0, idx),
                                               s.data.betas.index_select(0, idx), 3);
    theta.push_back(motion.theta[1]), gamma.push_back(motion.gamma[1]), tau.push_back(motion.tau[1]);
  }
  m.slerp = {torch::stack(theta), torch::stack(gamma), torch::stack(tau)};
  return m;
}

nlohmann::json plausibility_json(const Plausibility& p) {
  nlohmann::json j;
  for (const auto& [key, value] : p.means()) j[key] = value;
  return j;
}

}  // namespace

nlohmann::json run_generation(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  GenerationSetup s = load_setup(a);
  const auto betas = betas_for(s.data, s.sample_count);
  const DecodedMotion train = as_motion(s.train_part), real = as_motion(s.data);
  GenerationOptions options;
  // The rows: ours from the run's prior, ours from N(0, I) (the paper's sampling), the PCA baseline.
  const LatentPrior standard = LatentPrior::standard_normal(s.tm.config.model.latent_dim());
  const GenerationScore ours = generation_score(train, real, model_samples(s, s.tm.prior, betas, a.seed), options);
  const GenerationScore ours_standard = generation_score(train, real, model_samples(s, standard, betas, a.seed), options);
  const GenerationScore pca = generation_score(train, real, pca_samples(s, s.sample_count, a.seed), options);
  std::cout << "ours (" << s.tm.prior.description() << "):\n" << ours.brief_report();
  std::cout << "ours, z ~ N(0, I):\n" << ours_standard.brief_report();
  std::cout << "PCA samples:\n" << pca.brief_report();
  nlohmann::json j;
  j["generation"] = score_json(ours);
  j["generation"]["prior"] = s.tm.prior.description();
  j["rows"] = {{"ours", score_json(ours)}, {"ours_standard_normal", score_json(ours_standard)}, {"pca", score_json(pca)}};
  j["features"] = fmt::format("chi standardised on the {} training motions, blocks Theta/Gamma/T at equal variance, {} principal directions",
                              s.train_part.size(), options.feature_dims);
  j["figures"] = nlohmann::json::array();
  fs::create_directories(a.out);
  write_metrics(j, a.out, t0);
  return j;
}

nlohmann::json run_plausibility(const EvalArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  GenerationSetup s = load_setup(a);
  PlausibilityOptions options;
  options.floor_y = estimate_floor(*s.body, as_motion(s.data), s.data.betas);
  const auto betas = betas_for(s.data, s.sample_count);
  const Midpoints mid = interpolation_midpoints(s, 64, a.seed);
  const DecodedMotion samples = model_samples(s, s.tm.prior, betas, a.seed);
  FootPlantingOptions planting;
  planting.floor_y = options.floor_y;
  auto planted = [&](DecodedMotion m, const torch::Tensor& b) {
    m.gamma = plant_feet(*s.body, m.theta, m.gamma, m.tau, b, planting);
    return m;
  };
  const std::vector<std::tuple<std::string, DecodedMotion, torch::Tensor>> rows = {
      {"ground_truth", as_motion(s.data), s.data.betas},
      {"reconstruction", to_cpu(reconstruct(*s.tm.model, s.data, s.device)), s.data.betas},
      {"samples", samples, betas},
      {"pca_samples", pca_samples(s, s.sample_count, a.seed), betas},
      {"interp_ours", mid.ours, mid.betas},
      {"interp_pca", mid.pca, mid.betas},
      {"interp_slerp", mid.slerp, mid.betas},
      {"samples_planted", planted(samples, betas), betas},
      {"interp_ours_planted", planted(mid.ours, mid.betas), mid.betas}};
  nlohmann::json j;
  j["floor_y"] = options.floor_y;
  std::cout << fmt::format("plausibility at {} fps (floor y = {:.3f} m; anchors in brackets):\n", options.fps, options.floor_y);
  std::cout << fmt::format("  {:<19} {:>14} {:>15} {:>11} {:>9} {:>9} {:>10} {:>10}\n", "row", "skating ratio", "skate cm/frame", "penetr. %",
                           "penetr mm", "float mm", "jerk m/s3", "slip cm/s");
  for (const auto& [key, motion, row_betas] : rows) {
    const PlausibilityReport r = plausibility(*s.body, motion, row_betas, options);
    j["plausibility"][key] = plausibility_json(r.playback);
    j["plausibility"][key]["anchors"] = plausibility_json(r.anchors);
    j["plausibility"][key]["motions"] = motion.theta.size(0);
    auto p = r.playback.means(), q = r.anchors.means();
    std::cout << fmt::format("  {:<19} {:>6.3f} ({:.3f}) {:>15.2f} {:>11.1f} {:>9.1f} {:>9.1f} {:>10.0f} {:>4.1f} ({:.1f})\n", key, p[0].second,
                             q[0].second, p[1].second, 100 * p[2].second, p[3].second, p[4].second, p[5].second, p[6].second, q[6].second);
  }
  j["interpolation_pairs"] = mid.betas.size(0);
  j["figures"] = nlohmann::json::array();
  fs::create_directories(a.out);
  write_metrics(j, a.out, t0);
  return j;
}

}  // namespace motionspace::cli
