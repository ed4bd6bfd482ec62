#include "motionspace/analysis/interpolation_study.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <stdexcept>
#include <utility>

#include "motionspace/analysis/metrics_json.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {

/// The pairs of Fig. 4 (synthetic labels) and the ones the Bandai cycles offer.
const std::vector<std::pair<std::string, std::string>>& standard_pairs() {
  static const std::vector<std::pair<std::string, std::string>> p = {
      {"run", "walk"},                 {"walk_backward", "walk"},         {"walk_turn_left", "walk_turn_right"},
      {"walk", "walk_arms_raised"},    {"walk-turn-left", "walk-turn-right"}, {"walk:normal", "walk:exhausted"},
      {"walk:youthful", "walk:elderly"}};
  return p;
}

nlohmann::json quality_json(const MotionQuality& q) {
  return {{"duration_s", to_doubles(q.duration_s)},       {"skating_cm_s", to_doubles(q.skating_cm_s)},
          {"contact_fraction", to_doubles(q.contact_fraction)}, {"penetration_mm", to_doubles(q.penetration_mm)},
          {"penetration_max_mm", to_doubles(q.penetration_max_mm)}, {"jerk_m_s3", to_doubles(q.jerk_m_s3)}};
}

/// metrics.json's record of one pair.
nlohmann::json pair_json(const InterpolatedPairStudy& p, int64_t steps) {
  const auto& m = p.motions;
  nlohmann::json e;
  e["name"] = p.spec.name();
  e["from"] = {{"selector", p.spec.from}, {"index", p.spec.from_index}, {"label", m.labels[0]}, {"source", m.sources[0]}};
  e["to"] = {{"selector", p.spec.to}, {"index", p.spec.to_index}, {"label", m.labels[1]}, {"source", m.sources[1]}};
  e["k"] = to_doubles(torch::linspace(0, 1, steps));
  e["ground_y"] = p.comparison.ground_y;
  e["reference"] = quality_json(p.comparison.reference);
  for (const auto& method : p.comparison.methods) {
    const auto& q = method.quality;
    auto mj = quality_json(q);
    mj["duration_monotone"] = changes_monotonically(q.duration_s);
    mj["interior_mean"] = {{"skating_cm_s", interior_mean(q.skating_cm_s)}, {"penetration_mm", interior_mean(q.penetration_mm)},
                           {"jerk_m_s3", interior_mean(q.jerk_m_s3)}};
    e["methods"][method.method] = mj;
  }
  return e;
}

}  // namespace

std::string InterpolationPairSpec::name() const {
  std::string n = from + "_to_" + to;
  std::replace(n.begin(), n.end(), ':', '-');
  return n;
}

std::vector<InterpolationPairSpec> interpolation_pairs(const AnchoredDataset& data, const std::string& from, const std::string& to,
                                                       const std::string& where) {
  if (!from.empty()) return {{from, to, select_motion(data, from, "--from"), select_motion(data, to, "--to")}};
  std::vector<InterpolationPairSpec> pairs;
  for (const auto& [s, t] : standard_pairs()) {
    try {
      pairs.push_back({s, t, select_motion(data, s, "--from"), select_motion(data, t, "--to")});
    } catch (const ParseError&) {
    }
  }
  if (pairs.empty()) throw ParseError(where, "labels", "none of the standard pairs (run/walk, turns, …) is in the data: pass --from and --to");
  return pairs;
}

InterpolationStudy study_interpolation(CvaeImpl& model, const PcaBaseline& pca, BodyModelImpl& body, const AnchoredDataset& data,
                                       const std::vector<InterpolationPairSpec>& pairs, int64_t steps) {
  if (steps < 3) throw std::invalid_argument("interpolation: expected at least 3 values of k, got " + std::to_string(steps));
  InterpolationStudy study;
  study.steps = steps;
  study.pca_components = pca.components();
  for (const auto& spec : pairs) {
    auto motions = data.subset({spec.from_index, spec.to_index});
    auto comparison = compare_interpolations(model, pca, body, motions, steps);
    study.pairs.push_back({spec, std::move(motions), std::move(comparison)});
  }
  return study;
}

nlohmann::json InterpolationStudy::to_json() const {
  nlohmann::json j, records = nlohmann::json::array();
  for (const auto& p : pairs) records.push_back(pair_json(p, steps));
  j["steps"] = steps;
  j["pca_components"] = pca_components;
  j["pairs"] = records;
  return j;
}

std::string InterpolationStudy::brief_report() const {
  std::string out = fmt::format("interpolation, {} values of k; means over 0 < k < 1 (skating cm/s, penetration mm, jerk m/s^3):\n", steps);
  out += fmt::format("  {:<34} {:<6} {:>22} {:>9} {:>11} {:>9}\n", "pair", "method", "duration k=0 → 1 (s)", "skating", "penetration", "jerk");
  for (const auto& p : pairs)
    for (const auto& m : p.comparison.methods) {
      const auto& q = m.quality;
      out += fmt::format("  {:<34} {:<6} {:>9.3f} → {:<6.3f}{:>6} {:>9.2f} {:>11.1f} {:>9.1f}\n", p.spec.name(), m.method, q.duration_s[0].item<double>(),
                         q.duration_s[-1].item<double>(), changes_monotonically(q.duration_s) ? "" : " (!)", interior_mean(q.skating_cm_s),
                         interior_mean(q.penetration_mm), interior_mean(q.jerk_m_s3));
    }
  return out;
}

}  // namespace motionspace
