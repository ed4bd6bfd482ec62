#include "motionspace/analysis/morphology_study.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

#include "motionspace/analysis/metrics_json.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/motion/vertex_error.h"

namespace motionspace {
namespace {

/// Body parts by their SMPL joints: where the motion responds to the shape.
const std::vector<std::pair<std::string, std::vector<int64_t>>>& body_parts() {
  static const std::vector<std::pair<std::string, std::vector<int64_t>>> parts = {
      {"legs", {1, 2, 4, 5, 7, 8, 10, 11}}, {"arms", {16, 17, 18, 19, 20, 21, 22, 23}}, {"torso", {0, 3, 6, 9, 13, 14}}, {"head", {12, 15}}};
  return parts;
}

/// The options of `morphology_effect`: the components, and β̄ and σ_c from the data's bodies
/// (SMPL-style spaces have β ~ N(0, I), fitted data — one actor, a few subjects — a narrow cloud
/// the decoder never saw beyond) or the unit scale.
MorphologyOptions effect_options(const AnchoredDataset& data, int64_t beta_dims, const MorphologyStudyOptions& options) {
  MorphologyOptions mo;
  mo.components = options.components;
  mo.sigmas = options.sigmas;
  if (options.beta_scale == "data") {
    mo.beta_mean = data.betas.narrow(1, 0, beta_dims).mean(0);
    for (auto c : mo.components)
      mo.beta_std.push_back(c < beta_dims && data.size() > 1 ? std::max(data.betas.select(1, c).std().item<double>(), 1e-3) : 1.0);
  }
  return mo;
}

nlohmann::json component_json(const MorphologyStudy& study, const MorphologyComponent& c) {
  nlohmann::json x;
  x["component"] = c.component + 1;
  x["sigma"] = c.sigma;
  if (static_cast<size_t>(c.component) < study.shape_names.size()) x["name"] = study.shape_names[static_cast<size_t>(c.component)];
  x["gradient_mm_per_unit"] = {{"max", c.gradient.max().item<double>() * 1000.0}, {"mean", c.gradient.mean().item<double>() * 1000.0}};
  x["gradient_local_mm_per_unit"] = {{"max", c.gradient_local.max().item<double>() * 1000.0}, {"mean", c.gradient_local.mean().item<double>() * 1000.0}};
  for (const auto& [part, joints] : body_parts()) x["gradient_by_part_mm"][part] = part_mean(c.gradient_vertex, study.weights, joints) * 1000.0;
  auto pj = per_joint_mm(c.gradient_vertex * 1000.0, study.weights);
  for (int64_t j = 0; j < pj.size(0); ++j)
    if (std::isfinite(pj[j].item<double>()))
      x["gradient_by_joint_mm"][j < kSmplJoints ? kSmplJointNames[static_cast<size_t>(j)] : std::to_string(j)] = pj[j].item<double>();
  for (int s = 0; s < 2; ++s)
    x[s == 0 ? "minus" : "plus"] = {{"beta_offset", (s == 0 ? -1 : 1) * study.effect_options.sigmas * c.sigma},
                                    {"duration_s", c.tau[s][-1].item<double>()},
                                    {"distance_to_swap_mm", {{"max", c.distance_max_mm[s]}, {"mean", c.distance_mean_mm[s]}}}};
  return x;
}

}  // namespace

const OptionTable<MorphologyStudyOptions>& MorphologyStudyOptions::table() {
  static const OptionTable<MorphologyStudyOptions> t = [] {
    OptionTable<MorphologyStudyOptions> t;
    using O = MorphologyStudyOptions;
    t.add("motion", &O::motion, "motion of z*: INDEX, LABEL or LABEL:ATTRIBUTE (empty: the most typical run, else the first)");
    t.add("sigmas", &O::sigmas, "beta = mean +- this many standard deviations").above(0);
    t.add("beta_scale", &O::beta_scale, "data: mean and standard deviation of the data's betas; unit: mean 0, deviation 1 (SMPL's convention)")
        .one_of({"data", "unit"});
    return t;
  }();
  return t;
}

void MorphologyStudyOptions::validate() const {
  table().check_all(*this, "morphology");
  if (components.empty()) throw std::invalid_argument("morphology: at least one shape component");
}

MorphologyStudy study_morphology(CvaeImpl& model, BodyModelImpl& body, const AnchoredDataset& data, int64_t beta_dim,
                                 const MorphologyStudyOptions& options) {
  options.validate();
  MorphologyStudy study;
  study.selector = options.motion;
  if (study.selector.empty()) study.selector = std::find(data.labels.begin(), data.labels.end(), "run") != data.labels.end() ? "run" : "0";
  study.index = select_motion(data, study.selector, "--motion");
  study.label = data.labels[static_cast<size_t>(study.index)];
  study.source = data.sources[static_cast<size_t>(study.index)];
  study.beta_scale = options.beta_scale;
  study.beta_dims = std::min<int64_t>(beta_dim, data.betas.size(1));
  study.effect_options = effect_options(data, study.beta_dims, options);
  const auto z = encode_dataset(model, data.subset({study.index}), body.device()).first[0];
  study.effect = morphology_effect(model, body, z, study.effect_options);
  study.shape_names = body.data().shape_names;
  study.weights = body.data().weights;
  return study;
}

nlohmann::json MorphologyStudy::to_json() const {
  nlohmann::json j, components = nlohmann::json::array();
  for (const auto& c : effect.components) components.push_back(component_json(*this, c));
  j["motion"] = {{"selector", selector}, {"index", index}, {"label", label}, {"source", source}, {"duration_s", effect.tau0[-1].item<double>()}};
  j["sigmas"] = effect_options.sigmas;
  j["beta_scale"] = beta_scale;
  j["beta_mean"] = effect_options.beta_mean.defined() ? to_doubles(effect_options.beta_mean) : std::vector<double>(static_cast<size_t>(beta_dims), 0.0);
  j["gradient"] = "central difference (epsilon 1e-2) of the anchor meshes F(D(z*, beta), 0) w.r.t. beta_c at beta = 0: the motion's response only; "
                  "'local' and the heat map and parts without each anchor's mean displacement (the whole body moving)";
  j["components"] = components;
  return j;
}

std::string MorphologyStudy::brief_report() const {
  std::string out = effect.brief_report();
  for (const auto& c : effect.components) {
    out += fmt::format("  beta_{} articulation gradient by part (mm per unit, RMS over time):", c.component + 1);
    for (const auto& [part, joints] : body_parts()) out += fmt::format(" {} {:.2f}", part, part_mean(c.gradient_vertex, weights, joints) * 1000.0);
    out += "\n";
  }
  return out;
}

}  // namespace motionspace
