#include "motionspace/data/cycle_extraction.h"

#include <gtest/gtest.h>

#include <cmath>

#include "motionspace/body/body_model.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "test_util.h"

namespace motionspace {
namespace {

TEST(SubsequenceDtw, FindsAnEmbeddedAndAStretchedCopy) {
  torch::manual_seed(0);
  auto Y = torch::randn({12, 5});
  auto X = torch::randn({2, 60, 5}) * 3.0;
  X[0].narrow(0, 7, 12).copy_(Y);                                      // exact copy at frames 7–18
  X[1].narrow(0, 20, 24).copy_(Y.repeat_interleave(2, 0));             // slowed down ×2: frames 20–43
  auto [cost, start] = subsequence_dtw(X, torch::tensor({60, 60}), Y);
  EXPECT_LT(cost[0][18].item<double>(), 1e-6);
  EXPECT_EQ(start[0][18].item<int64_t>(), 7);
  EXPECT_EQ(std::get<1>(cost[0].min(0)).item<int64_t>(), 18);
  // Slope 2 is allowed; the path ends on the last copy of the last template frame or just before.
  auto best = std::get<1>(cost[1].min(0)).item<int64_t>();
  EXPECT_NEAR(static_cast<double>(best), 42.5, 1.0);
  EXPECT_LT(cost[1][best].item<double>(), 1e-6);
  EXPECT_NEAR(static_cast<double>(start[1][best].item<int64_t>()), 20.5, 1.0);  // frames 20 and 21 both copy Y[0]
  // Padding beyond the length and paths across a gap are excluded.
  auto [c2, s2] = subsequence_dtw(X, torch::tensor({15, 60}), Y);
  EXPECT_TRUE(std::isinf(c2[0][18].item<double>()));
  auto gaps = torch::zeros({2, 60}, torch::kBool);
  gaps[0][12] = true;
  auto [c3, s3] = subsequence_dtw(X, torch::tensor({60, 60}), Y, gaps);
  EXPECT_GT(c3[0][18].item<double>(), 0.1);
  EXPECT_GE(s3[0][18].item<int64_t>(), 12);
}

TEST(SubsequenceDtw, ExactCopyCostsZeroFarFromTheOrigin) {
  // Features far from the origin: the ‖x‖² + ‖y‖² − 2x·y form of the distance loses about
  // ‖x‖²·ε to cancellation (here ≈ 1e-4 after the square root); the direct difference is exact.
  torch::manual_seed(1);
  auto Y = torch::randn({12, 5}, torch::kDouble) + 1e4;
  auto X = torch::randn({1, 60, 5}, torch::kDouble) * 3.0 + 1e4;
  X[0].narrow(0, 30, 12).copy_(Y);
  auto [cost, start] = subsequence_dtw(X, torch::tensor({60}), Y);
  EXPECT_EQ(cost[0][41].item<double>(), 0.0);
  EXPECT_EQ(start[0][41].item<int64_t>(), 30);
  // One motion at a time gives the batched call's answer.
  auto X2 = torch::cat({X, torch::randn({1, 60, 5}, torch::kDouble) + 1e4});
  auto [cost2, start2] = subsequence_dtw(X2, torch::tensor({60, 60}), Y);
  EXPECT_TRUE(torch::equal(cost2[0], cost[0]));
  EXPECT_TRUE(torch::equal(start2[0], start[0]));
}

/// Walks and runs with known cycle boundaries: 4 cycles, start phase drawn in ±0.06 cycles, no
/// tempo warp, so the left heel strikes (phase 0) fall at frames (k − φ₀)·P.
RawDataset known_cycles(const std::vector<std::string>& actions = {"walk", "walk_turn_left", "walk_turn_right"}) {
  SyntheticOptions o;
  o.count = 8;
  o.seed = 21;
  o.cycles = 4;
  o.actions = actions;
  o.time_warp = 0.0;
  return synthesize_locomotion(*test::procedural_body(), o);
}

/// Checks every extracted cycle against the known boundaries; returns the result.
CycleExtractionResult check_known_boundaries(const RawDataset& raw, const std::vector<CycleTemplate>& templates) {
  auto r = extract_cycles(raw, *test::procedural_body(), templates);
  EXPECT_FALSE(r.cycles.empty());
  for (size_t s = 0; s < raw.size(); ++s) {
    const auto& m = raw.motions[s];
    const double P = static_cast<double>(m.num_frames() - 1) / 4.0, phi0 = raw.attributes.at("phase_offset")[s];
    EXPECT_GE(r.per_motion[s], 3) << m.label << " motion " << s << ": " << r.brief_report();
    for (const auto& c : r.cycles) {
      if (c.motion != static_cast<int64_t>(s)) continue;
      // Left-foot cycles start at phase 0, right-foot cycles at phase 0.5.
      const double shift = c.template_index == 0 ? 0.0 : 0.5;
      const double k = std::round(static_cast<double>(c.start) / P + phi0 - shift);
      // A boundary outside the motion clamps to its first or last frame (it starts or ends mid-cycle).
      const double boundary = (k + shift - phi0) * P, last = static_cast<double>(m.num_frames() - 1);
      EXPECT_NEAR(static_cast<double>(c.start), std::max(0.0, boundary), 2.0) << m.label << " motion " << s << " template " << c.template_index;
      EXPECT_NEAR(static_cast<double>(c.end), std::min(last, boundary + P), 2.0) << m.label << " motion " << s;
    }
  }
  return r;
}

TEST(CycleExtraction, FindsKnownBoundariesWithinTwoFrames) {
  // Walking gaits with the built-in (walking) templates.
  auto raw = known_cycles();
  auto r = check_known_boundaries(raw, {});
  // Runs with user templates (synthetic running cycles): the walking templates would match only
  // about two thirds of a running cycle, whose flight phase no walking pose resembles.
  check_known_boundaries(known_cycles({"run"}), synthetic_cycle_templates(*test::procedural_body(), "run"));
  // Anchored output with provenance, labels and carried attributes.
  ASSERT_EQ(r.dataset.size(), static_cast<int64_t>(r.cycles.size()));
  for (int64_t i = 0; i < r.dataset.size(); ++i) {
    const auto& c = r.cycles[static_cast<size_t>(i)];
    // Labelled by what the cycle does; the file's label is kept.
    const auto& file_label = raw.motions[static_cast<size_t>(c.motion)].label;
    const double heading = r.dataset.attributes.at("heading_change_deg")[static_cast<size_t>(i)];
    EXPECT_EQ(r.dataset.text_attributes.at("file_label")[static_cast<size_t>(i)], file_label);
    CycleMotion measured;
    measured.speed = r.dataset.attributes.at("speed_m_s")[static_cast<size_t>(i)];
    measured.direction_deg = r.dataset.attributes.at("direction_deg")[static_cast<size_t>(i)];
    measured.heading_change_deg = heading;
    measured.flight_fraction = r.dataset.attributes.at("flight_fraction")[static_cast<size_t>(i)];
    const auto& label = r.dataset.labels[static_cast<size_t>(i)];
    EXPECT_EQ(label, label_by_motion(measured, CycleExtractionOptions{}));
    EXPECT_EQ(label.rfind("walk", 0), 0u) << label;  // forward walks, with or without a measured turn
    EXPECT_EQ(label.find("backward"), std::string::npos) << label;
    EXPECT_EQ(label.find("sideways"), std::string::npos) << label;
    if (file_label == "walk") { EXPECT_LT(std::abs(heading), 5.0); }
    if (file_label == "walk_turn_left") { EXPECT_GT(heading, 20.0); }    // 0.5–1.4 rad per cycle
    if (file_label == "walk_turn_right") { EXPECT_LT(heading, -20.0); }
    EXPECT_EQ(r.dataset.source_start[i].item<int64_t>(), c.start);
    EXPECT_EQ(r.dataset.source_end[i].item<int64_t>(), c.end);
    EXPECT_NEAR(r.dataset.tau[i][-1].item<double>(), c.duration, 1e-4);
  }
  EXPECT_EQ(r.dataset.attributes.at("dtw_distance").size(), r.cycles.size());
  EXPECT_EQ(r.dataset.attributes.at("stride").size(), r.cycles.size());
}

TEST(CycleExtraction, FindCyclesIsTheSearchOfExtractCycles) {
  // The search alone (what a sequence needs) gives the extraction's cycles, bound for bound.
  const auto raw = known_cycles();
  const auto found = find_cycles(raw, *test::procedural_body());
  const auto extracted = extract_cycles(raw, *test::procedural_body()).cycles;
  ASSERT_EQ(found.size(), extracted.size());
  for (size_t i = 0; i < found.size(); ++i) {
    EXPECT_EQ(found[i].motion, extracted[i].motion);
    EXPECT_EQ(found[i].start, extracted[i].start);
    EXPECT_EQ(found[i].end, extracted[i].end);
    EXPECT_EQ(found[i].template_index, extracted[i].template_index);
    EXPECT_DOUBLE_EQ(found[i].duration, extracted[i].duration);
  }
}

TEST(CycleExtraction, HeadingChangeAndTurnLabels) {
  // A root turning about +Y (Y up) by 90° to the left over 11 frames, then 45° back.
  auto poses = torch::zeros({16, 24, 3});
  for (int t = 0; t <= 10; ++t) poses[t][0][1] = 0.5 * M_PI * t / 10.0;
  for (int t = 11; t < 16; ++t) poses[t][0][1] = 0.5 * M_PI - 0.25 * M_PI * (t - 10) / 5.0;
  EXPECT_NEAR(heading_change_deg(poses, 0, 10), 90.0, 1e-4);
  EXPECT_NEAR(heading_change_deg(poses, 10, 15), -45.0, 1e-4);
  EXPECT_NEAR(heading_change_deg(poses.reshape({16, 72}), 0, 15), 45.0, 1e-4);
  // Across ±180° the yaw is unwrapped.
  auto spin = torch::zeros({5, 24, 3});
  for (int t = 0; t < 5; ++t) spin[t][0][1] = 2.8 + 0.2 * t;  // 160° … 206°
  EXPECT_NEAR(heading_change_deg(spin, 0, 4), 0.8 * 180.0 / M_PI, 1e-3);
}

TEST(CycleExtraction, LabelsByGaitDirectionAndTurn) {
  const CycleExtractionOptions o;
  auto label = [&](double speed, double direction, double heading, double flight) {
    CycleMotion c;
    c.speed = speed;
    c.direction_deg = direction;
    c.heading_change_deg = heading;
    c.flight_fraction = flight;
    return label_by_motion(c, o);
  };
  EXPECT_EQ(label(1.2, 3.0, 6.0, 0.0), "walk");
  EXPECT_EQ(label(1.2, 3.0, 31.0, 0.0), "walk-turn-left");
  EXPECT_EQ(label(1.2, -10.0, -40.0, 0.0), "walk-turn-right");
  EXPECT_EQ(label(0.6, 170.0, 0.0, 0.0), "walk-backward");
  EXPECT_EQ(label(0.6, -175.0, 45.0, 0.0), "walk-backward-turn-left");
  EXPECT_EQ(label(0.5, 80.0, 0.0, 0.0), "walk-sideways-left");
  EXPECT_EQ(label(0.5, -100.0, 0.0, 0.0), "walk-sideways-right");
  EXPECT_EQ(label(0.1, 120.0, 0.0, 0.3), "run-in-place");
  EXPECT_EQ(label(2.2, 0.0, 0.0, 0.3), "run");
  EXPECT_EQ(label(3.5, 0.0, -35.0, 0.3), "dash-turn-right");
  EXPECT_EQ(label(3.5, 0.0, 0.0, 0.05), "walk");  // no flight phase: a walk, however fast
}

/// The first cycle of one synthetic motion of `action`, measured.
CycleMotion first_cycle_of(const std::string& action) {
  SyntheticOptions o;
  o.count = 1;
  o.seed = 5;
  o.cycles = 2;
  o.actions = {action};
  o.time_warp = 0.0;
  auto body = test::procedural_body();
  const RawMotion m = synthesize_locomotion(*body, o).motions[0];
  return describe_cycle(m, foot_heights(m, *body), 0, (m.num_frames() - 1) / 2, CycleExtractionOptions{}.flight_clearance);
}

TEST(CycleExtraction, DescribesWhatTheCycleDoes) {
  const auto walk = first_cycle_of("walk"), back = first_cycle_of("walk_backward"), run = first_cycle_of("run");
  const auto left = first_cycle_of("side_step_left"), right = first_cycle_of("side_step_right");
  EXPECT_LT(std::abs(walk.direction_deg), 10.0);
  EXPECT_GT(walk.speed, 0.5);
  EXPECT_EQ(walk.flight_fraction, 0.0);
  EXPECT_GT(std::abs(back.direction_deg), 170.0);
  EXPECT_EQ(back.flight_fraction, 0.0);
  EXPECT_NEAR(left.direction_deg, 90.0, 20.0);
  EXPECT_NEAR(right.direction_deg, -90.0, 20.0);
  EXPECT_GT(run.flight_fraction, 0.1);
  EXPECT_GT(run.speed, walk.speed);
}

TEST(CycleExtraction, BuiltInTemplatesFindBackwardWalks) {
  // Walking backward runs the hip cycle the other way; the forward templates alone miss it.
  auto r = extract_cycles(known_cycles({"walk_backward"}), *test::procedural_body());
  for (size_t s = 0; s < r.per_motion.size(); ++s) EXPECT_GE(r.per_motion[s], 3) << "motion " << s << ": " << r.brief_report();
  for (const auto& label : r.dataset.labels) EXPECT_EQ(label, "walk-backward");
}

TEST(CycleExtraction, NoCycleSpansAGapAndDurationsArePruned) {
  auto raw = known_cycles();
  raw.motions.resize(2);
  for (auto& [k, v] : raw.attributes) v.resize(2);
  // Teleport motion 0 by 3 m in the middle of its second cycle.
  auto& m = raw.motions[0];
  const int64_t T = m.num_frames(), g = (T - 1) * 3 / 8;
  m.trans = m.trans.clone();
  m.trans.narrow(0, g, T - g).select(1, 0).add_(3.0);
  auto r = extract_cycles(raw, *test::procedural_body());
  for (const auto& c : r.cycles)
    if (c.motion == 0) { EXPECT_FALSE(c.start < g && c.end >= g) << "cycle [" << c.start << "," << c.end << "] spans the gap at " << g; }
  // Pruning: with a maximum duration below every cycle nothing is kept.
  CycleExtractionOptions o;
  o.max_duration = 0.35;
  EXPECT_TRUE(extract_cycles(raw, *test::procedural_body(), {}, o).cycles.empty());
}

TEST(CycleExtraction, BuiltInTemplatesStartWithEachFoot) {
  auto t = default_cycle_templates(*test::procedural_body());
  ASSERT_EQ(t.size(), 6u);
  EXPECT_EQ(t[0].name, "walk/left");
  EXPECT_EQ(t[1].name, "walk/right");
  EXPECT_EQ(t[2].name, "walk_backward/left");
  EXPECT_EQ(t[5].name, "run/right");
  EXPECT_EQ(t[0].motion.num_frames(), t[1].motion.num_frames());
  // Half a cycle apart: the left hip's flexion at the start of one is the right hip's in the other.
  auto f0 = cycle_features(t[0].motion.poses), f1 = cycle_features(t[1].motion.poses);
  EXPECT_LT(test::max_abs_diff(f0[0].narrow(0, 0, 9), f1[0].narrow(0, 9, 9)), 0.05);
  EXPECT_GT(test::max_abs_diff(f0[0].narrow(0, 0, 9), f1[0].narrow(0, 0, 9)), 0.2);
}

}  // namespace
}  // namespace motionspace
