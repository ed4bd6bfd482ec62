#include "motionspace/data/synthetic_locomotion.h"

#include <gtest/gtest.h>

#include <map>

#include "motionspace/body/body_model.h"
#include "motionspace/geometry/rotation.h"
#include "test_util.h"

namespace motionspace {
namespace {

const RawDataset& dataset() {
  static RawDataset d = [] {
    SyntheticOptions o;
    o.count = 180;
    o.seed = 11;
    return synthesize_locomotion(*test::procedural_body(), o);
  }();
  return d;
}

double correlation(const std::vector<double>& a, const std::vector<double>& b) {
  auto x = torch::tensor(a, torch::kDouble), y = torch::tensor(b, torch::kDouble);
  x = x - x.mean();
  y = y - y.mean();
  return ((x * y).sum() / (x.norm() * y.norm())).item<double>();
}

TEST(SyntheticLocomotion, LabelsAndRealisticDurations) {
  const auto& d = dataset();
  std::map<std::string, std::vector<double>> dur;
  for (const auto& m : d.motions) dur[m.label].push_back(m.duration());
  EXPECT_EQ(dur.size(), synthetic_actions().size());
  for (const auto& [label, v] : dur) {
    for (double x : v) {
      EXPECT_GE(x, 0.3) << label;
      EXPECT_LE(x, 3.0) << label;
    }
  }
  // Runs are faster cycles than walks.
  for (double x : dur["run"]) EXPECT_LT(x, 0.85);
  for (double x : dur["walk"]) EXPECT_GT(x, 0.9);
  // Speeds are realistic.
  for (size_t i = 0; i < d.size(); ++i) {
    const double v = d.attributes.at("speed")[i];
    if (d.motions[i].label == "walk") { EXPECT_GT(v, 0.7); EXPECT_LT(v, 2.2); }
    if (d.motions[i].label == "run") { EXPECT_GT(v, 1.8); EXPECT_LT(v, 6.0); }
    if (d.motions[i].label == "jumping_jacks") { EXPECT_LT(v, 1e-6); }
  }
}

TEST(SyntheticLocomotion, DirectionsOfTravel) {
  auto& body = test::procedural_body();
  for (const auto& m : dataset().motions) {
    auto disp = m.trans[-1] - m.trans[0];
    const double dx = disp[0].item<double>(), dz = disp[2].item<double>();
    if (m.label == "walk" || m.label == "run" || m.label == "skip") { EXPECT_GT(dz, 0.3) << m.label; }
    if (m.label == "walk_backward") { EXPECT_LT(dz, -0.3); }
    if (m.label == "side_step_left") { EXPECT_GT(dx, 0.1); }   // subject's left is +X
    if (m.label == "side_step_right") { EXPECT_LT(dx, -0.1); }
    if (m.label == "walk_turn_left" || m.label == "walk_turn_right") {
      auto R = axis_angle_to_matrix(m.poses.select(1, 0));
      auto f = R.index({-1, torch::indexing::Slice(), 2});
      const double heading = std::atan2(f[0].item<double>(), f[2].item<double>());
      EXPECT_GT(m.label == "walk_turn_left" ? heading : -heading, 0.3) << m.label;
    }
  }
  (void)body;
}

TEST(SyntheticLocomotion, FeetOnTheGroundWithoutSkating) {
  auto& body = test::procedural_body();
  int checked = 0;
  for (const auto& m : dataset().motions) {
    if (m.label != "walk" && m.label != "walk_backward" && m.label != "walk_turn_left") continue;
    const int64_t T = m.num_frames();
    auto out = body->forward(m.betas.unsqueeze(0).expand({T, -1}), axis_angle_to_matrix(m.poses), m.trans);
    // The lowest vertex touches y = 0 in every frame.
    auto lowest = std::get<0>(out.vertices.select(2, 1).min(1));
    EXPECT_LT(lowest.abs().max().item<double>(), 1e-4);
    // Foot skating: vertices on the ground (y < 5 mm) in two consecutive frames barely move.
    auto y = out.vertices.select(2, 1);
    auto contact = (y.narrow(0, 0, T - 1) < 0.005) & (y.narrow(0, 1, T - 1) < 0.005);  // [T-1,V]
    auto dv = out.vertices.narrow(0, 1, T - 1) - out.vertices.narrow(0, 0, T - 1);
    auto speed = dv.index({"...", torch::tensor({0, 2})}).norm(2, -1) * m.fps;  // [T-1,V] m/s
    const double skate = (speed * contact).sum().item<double>() / contact.sum().item<double>();
    EXPECT_LT(skate, 0.1) << m.label;
    ++checked;
  }
  EXPECT_GT(checked, 5);
}

TEST(SyntheticLocomotion, MorphologyCouplingIsInTheData) {
  const auto& d = dataset();
  std::vector<double> leg, stride, girth, abd;
  for (size_t i = 0; i < d.size(); ++i) {
    girth.push_back(d.attributes.at("girth")[i]);
    abd.push_back(d.attributes.at("arm_abduction")[i]);
    if (d.motions[i].label == "walk" || d.motions[i].label == "run") {
      leg.push_back(d.attributes.at("leg_length")[i]);
      stride.push_back(d.attributes.at("stride")[i] / d.attributes.at("hip_amplitude")[i]);
    }
  }
  EXPECT_GT(correlation(leg, stride), 0.3);
  EXPECT_GT(correlation(girth, abd), 0.9);  // linear up to the clamp at the extremes
  // Without coupling the abduction is constant.
  SyntheticOptions o;
  o.count = 10;
  o.coupling = false;
  auto plain = synthesize_locomotion(*test::procedural_body(), o);
  for (double a : plain.attributes.at("arm_abduction")) EXPECT_DOUBLE_EQ(a, 0.10);
}

TEST(SyntheticLocomotion, DeterministicAndMultiCycle) {
  SyntheticOptions o;
  o.count = 4;
  o.seed = 99;
  auto a = synthesize_locomotion(*test::procedural_body(), o), b = synthesize_locomotion(*test::procedural_body(), o);
  for (size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(torch::equal(a.motions[i].poses, b.motions[i].poses));
  o.cycles = 3;
  o.actions = {"walk"};
  auto c = synthesize_locomotion(*test::procedural_body(), o);
  const auto& m = c.motions[0];
  const int64_t per_cycle = (m.num_frames() - 1) / 3;
  // The pose repeats every cycle (periodic curves).
  EXPECT_LT(test::max_abs_diff(axis_angle_to_matrix(m.poses[3]).narrow(0, 1, 23), axis_angle_to_matrix(m.poses[3 + per_cycle]).narrow(0, 1, 23)), 1e-4);
  SyntheticOptions bad;
  bad.actions = {"moonwalk"};
  EXPECT_THROW(synthesize_locomotion(*test::procedural_body(), bad), std::invalid_argument);
}

}  // namespace
}  // namespace motionspace
