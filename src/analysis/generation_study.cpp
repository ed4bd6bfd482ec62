#include "motionspace/analysis/generation_study.h"

#include <ATen/CPUGeneratorImpl.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <stdexcept>

#include "motionspace/analysis/interpolation.h"
#include "motionspace/analysis/reconstruction.h"
#include "motionspace/body/body_model.h"
#include "motionspace/model/pca_baseline.h"
#include "motionspace/motion/foot_planting.h"

namespace motionspace {
namespace {

DecodedMotion as_motion(const AnchoredDataset& d) { return {d.theta, d.gamma, d.tau}; }
DecodedMotion to_cpu(const DecodedMotion& m) { return {m.theta.cpu(), m.gamma.cpu(), m.tau.cpu()}; }

/// The data's betas, repeated in order to `count` rows: the bodies of samples from a prior that keeps none.
torch::Tensor betas_for(const AnchoredDataset& d, int64_t count) {
  return d.betas.index_select(0, torch::arange(count, torch::kLong) % d.size()).contiguous();
}

/// What every row needs: the run, its device, the PCA baseline on the training split, the sample count.
struct StudySetup {
  TrainedModel& trained;
  torch::Device device;
  PcaBaseline pca;
  int64_t sample_count;
};

StudySetup setup(TrainedModel& trained, BodyModelImpl& body, const AnchoredDataset& data, const AnchoredDataset& train_part,
                 const GenerationStudyOptions& options) {
  options.validate();
  if (data.size() < 8) throw std::invalid_argument("generation: need at least 8 motions to compare distributions, got " + std::to_string(data.size()));
  const int64_t components = trained.config.model.latent_dim() + trained.config.model.beta_dim();
  return {trained, body.device(), PcaBaseline(train_part, components), options.samples > 0 ? options.samples : std::max<int64_t>(200, data.size())};
}

/// Samples of the model and their bodies.
struct ModelSamples {
  DecodedMotion motion;
  torch::Tensor betas;  ///< [S,NB]
};

/// Samples of the model from `prior`, with bodies as `motionspace sample` draws them (the body
/// generator seeded seed + 7); `fallback_betas` [S,NB] when the prior keeps no bodies.
ModelSamples model_samples(StudySetup& s, const LatentPrior& prior, const torch::Tensor& fallback_betas, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed), body_gen = at::detail::createCPUGenerator(seed + 7);
  auto [z, betas] = prior.sample_with_betas(fallback_betas.size(0), gen, body_gen);
  betas = betas.defined() ? fit_beta_width(betas, fallback_betas.size(1)) : fallback_betas;
  torch::NoGradGuard no_grad;
  return {to_cpu(s.trained.model->decode(z.to(s.device), betas.to(s.device))), betas.cpu()};
}

DecodedMotion pca_samples(const StudySetup& s, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed + 1);
  torch::NoGradGuard no_grad;
  return to_cpu(s.pca.sample(s.sample_count, gen));
}

/// Midpoints (k = ½) of `pairs` random pairs of the data by ours, PCA and per-frame SLERP.
struct Midpoints {
  DecodedMotion ours, pca, slerp;
  torch::Tensor betas;
};

Midpoints interpolation_midpoints(StudySetup& s, const AnchoredDataset& data, int64_t pairs, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed + 2);
  const int64_t S = data.size();
  auto first = torch::randperm(S, gen, torch::kLong).narrow(0, 0, std::min(pairs, S));
  auto second = (first + 1 + torch::randint(S - 1, {first.size(0)}, gen, torch::kLong)) % S;  // never the same motion
  auto indices = [](const torch::Tensor& t) { return std::vector<int64_t>(t.data_ptr<int64_t>(), t.data_ptr<int64_t>() + t.numel()); };
  const AnchoredDataset a = data.subset(indices(first.contiguous())), b = data.subset(indices(second.contiguous()));
  Midpoints m;
  m.betas = 0.5 * (a.betas + b.betas);
  torch::NoGradGuard no_grad;
  auto [mu_a, sigma_a] = encode_dataset(*s.trained.model, a, s.device);
  auto [mu_b, sigma_b] = encode_dataset(*s.trained.model, b, s.device);
  m.ours = to_cpu(s.trained.model->decode((0.5 * (mu_a + mu_b)).to(s.device), m.betas.to(s.device)));
  m.pca = to_cpu(s.pca.decode(0.5 * (s.pca.project(a) + s.pca.project(b))));
  std::vector<torch::Tensor> theta, gamma, tau;
  for (int64_t i = 0; i < first.size(0); ++i) {
    auto idx = torch::stack({first[i], second[i]});
    auto [motion, betas] = slerp_interpolation(data.theta.index_select(0, idx), data.gamma.index_select(0, idx), data.tau.index_select(0, idx),
                                               data.betas.index_select(0, idx), 3);
    theta.push_back(motion.theta[1]), gamma.push_back(motion.gamma[1]), tau.push_back(motion.tau[1]);
  }
  m.slerp = {torch::stack(theta), torch::stack(gamma), torch::stack(tau)};
  return m;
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
          {"nearest_train", g.nearest_train},
          {"data_nearest_train", g.data_nearest_train},
          // Undefined when the "held-out" motions are training motions (split all): null.
          {"nearest_train_ratio", g.data_nearest_train > 1e-9 ? nlohmann::json(g.nearest_train / g.data_nearest_train) : nlohmann::json()},
          {"samples", stats(g.samples)},
          {"data", stats(g.data)},
          {"sample_count", g.sample_count},
          {"data_count", g.data_count},
          {"train_count", g.train_count},
          {"feature_dims", g.feature_dims}};
}

nlohmann::json plausibility_json(const Plausibility& p) {
  nlohmann::json j;
  for (const auto& [key, value] : p.means()) j[key] = value;
  return j;
}

}  // namespace

const OptionTable<GenerationStudyOptions>& GenerationStudyOptions::table() {
  static const OptionTable<GenerationStudyOptions> t = [] {
    OptionTable<GenerationStudyOptions> t;
    using O = GenerationStudyOptions;
    t.add("samples", &O::samples, "motions sampled (0: max(200, the data's motions))").at_least(0);
    t.add("seed", &O::seed, "seed of the samples");
    t.add("interpolation_pairs", &O::interpolation_pairs, "random pairs of the data whose midpoints the plausibility study measures").at_least(1);
    t.nest("scoring", &O::scoring, GenerationOptions::table());
    return t;
  }();
  return t;
}

void GenerationStudyOptions::validate() const { table().check_all(*this, "generation"); }

GenerationStudy study_generation(TrainedModel& trained, BodyModelImpl& body, const AnchoredDataset& data, const AnchoredDataset& train_part,
                                 const GenerationStudyOptions& options) {
  StudySetup s = setup(trained, body, data, train_part, options);
  const auto betas = betas_for(data, s.sample_count);
  const DecodedMotion train = as_motion(train_part), real = as_motion(data);
  const LatentPrior standard = trained.prior.with_kind(LatentPriorKind::kStandardNormal);
  GenerationStudy g;
  g.ours = generation_score(train, real, model_samples(s, trained.prior, betas, options.seed).motion, options.scoring);
  if (trained.prior.kind() == LatentPriorKind::kPosterior)
    g.ours_mixture = generation_score(train, real, model_samples(s, trained.prior.with_kind(LatentPriorKind::kMixture), betas, options.seed).motion,
                                      options.scoring);
  g.ours_standard = generation_score(train, real, model_samples(s, standard, betas, options.seed).motion, options.scoring);
  g.pca = generation_score(train, real, pca_samples(s, options.seed), options.scoring);
  g.prior = trained.prior.description();
  g.train_count = train_part.size();
  g.feature_dims = options.scoring.feature_dims;
  return g;
}

nlohmann::json GenerationStudy::to_json() const {
  nlohmann::json j;
  j["generation"] = score_json(ours);
  j["generation"]["prior"] = prior;
  j["rows"] = {{"ours", score_json(ours)}, {"ours_standard_normal", score_json(ours_standard)}, {"pca", score_json(pca)}};
  if (ours_mixture) j["rows"]["ours_mixture"] = score_json(*ours_mixture);
  j["features"] = fmt::format("chi standardised on the {} training motions, blocks Theta/Gamma/T at equal variance, {} principal directions",
                              train_count, feature_dims);
  return j;
}

std::string GenerationStudy::brief_report() const {
  std::string out = "ours (" + prior + "):\n" + ours.brief_report();
  if (ours_mixture) out += "ours, z from the fitted mixture:\n" + ours_mixture->brief_report();
  return out + "ours, z ~ N(0, I):\n" + ours_standard.brief_report() + "PCA samples:\n" + pca.brief_report();
}

PlausibilityStudy study_plausibility(TrainedModel& trained, BodyModelImpl& body, const AnchoredDataset& data, const AnchoredDataset& train_part,
                                     const GenerationStudyOptions& options) {
  StudySetup s = setup(trained, body, data, train_part, options);
  PlausibilityOptions measures;
  measures.floor_y = estimate_floor(body, as_motion(data), data.betas);
  const auto betas = betas_for(data, s.sample_count);
  const Midpoints mid = interpolation_midpoints(s, data, options.interpolation_pairs, options.seed);
  const ModelSamples samples = model_samples(s, trained.prior, betas, options.seed);
  const bool posterior = trained.prior.kind() == LatentPriorKind::kPosterior;
  const ModelSamples mixture = posterior ? model_samples(s, trained.prior.with_kind(LatentPriorKind::kMixture), betas, options.seed) : ModelSamples{};
  FootPlantingOptions planting;
  planting.floor_y = measures.floor_y;
  auto planted = [&](const DecodedMotion& m, const torch::Tensor& b) {
    return plant_feet(body, m, b, planting);
  };
  std::vector<std::tuple<std::string, DecodedMotion, torch::Tensor>> rows = {
      {"ground_truth", as_motion(data), data.betas},
      {"reconstruction", to_cpu(reconstruct(*trained.model, data, s.device)), data.betas},
      {"samples", samples.motion, samples.betas},
      {"pca_samples", pca_samples(s, options.seed), betas},
      {"interp_ours", mid.ours, mid.betas},
      {"interp_pca", mid.pca, mid.betas},
      {"interp_slerp", mid.slerp, mid.betas},
      {"samples_planted", planted(samples.motion, samples.betas), samples.betas},
      {"interp_ours_planted", planted(mid.ours, mid.betas), mid.betas}};
  if (posterior) rows.emplace_back("samples_mixture", mixture.motion, mixture.betas);
  PlausibilityStudy p;
  p.floor_y = measures.floor_y;
  p.fps = measures.fps;
  p.interpolation_pairs = mid.betas.size(0);
  for (const auto& [key, motion, row_betas] : rows) p.rows.emplace_back(key, plausibility(body, motion, row_betas, measures), motion.theta.size(0));
  return p;
}

nlohmann::json PlausibilityStudy::to_json() const {
  nlohmann::json j;
  j["floor_y"] = floor_y;
  for (const auto& [key, report, motions] : rows) {
    j["plausibility"][key] = plausibility_json(report.playback);
    j["plausibility"][key]["anchors"] = plausibility_json(report.anchors);
    j["plausibility"][key]["motions"] = motions;
  }
  j["interpolation_pairs"] = interpolation_pairs;
  return j;
}

std::string PlausibilityStudy::brief_report() const {
  std::string out = fmt::format("plausibility at {} fps (floor y = {:.3f} m; anchors in brackets):\n", fps, floor_y);
  out += fmt::format("  {:<19} {:>14} {:>15} {:>11} {:>9} {:>9} {:>10} {:>10}\n", "row", "skating ratio", "skate cm/frame", "penetr. %", "penetr mm",
                     "float mm", "jerk m/s3", "slip cm/s");
  for (const auto& [key, report, motions] : rows) {
    auto p = report.playback.means(), q = report.anchors.means();
    out += fmt::format("  {:<19} {:>6.3f} ({:.3f}) {:>15.2f} {:>11.1f} {:>9.1f} {:>9.1f} {:>10.0f} {:>4.1f} ({:.1f})\n", key, p[0].second, q[0].second,
                       p[1].second, 100 * p[2].second, p[3].second, p[4].second, p[5].second, p[6].second, q[6].second);
  }
  return out;
}

}  // namespace motionspace
