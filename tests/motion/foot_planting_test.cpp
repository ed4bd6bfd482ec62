#include "motionspace/motion/foot_planting.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "motionspace/analysis/motion_quality.h"
#include "motionspace/body/body_model.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/model/latent_sequence.h"
#include "test_util.h"

namespace motionspace {
namespace {

/// One foot of two vertices, root-relative: [1,N,2,3], standing at x = 0.
torch::Tensor standing_foot(int64_t N) {
  auto feet = torch::zeros({1, N, 2, 3});
  feet.select(3, 0).select(2, 1).fill_(0.1);  // a second vertex 10 cm to the side, 5 cm up
  feet.select(3, 1).select(2, 1).fill_(0.05);
  return feet;
}

TEST(FootPlanting, ASlidingStanceFootIsHeldAndASunkOneLifted) {
  const int64_t N = 10;
  auto tau = torch::linspace(0, 0.9, N).unsqueeze(0);
  // The decoded root slides 1 m/s forward and sinks the foot 1 cm, while the foot stands still
  // relative to it: planting holds the root, and puts the foot on the given floor.
  auto gamma = torch::zeros({1, N, 3});
  gamma.select(2, 2).copy_(tau[0]);
  gamma.select(2, 1).fill_(-0.01);
  FootPlantingOptions o;
  o.floor_y = 0.0;
  auto planted = planted_translation(standing_foot(N), gamma, tau, o);
  EXPECT_LT(test::max_abs_diff(planted.select(2, 2), torch::zeros({1, N})), 1e-5);
  EXPECT_LT(test::max_abs_diff(planted.select(2, 1), torch::zeros({1, N})), 1e-5);
  EXPECT_LT(test::max_abs_diff(planted.select(2, 0), gamma.select(2, 0)), 1e-6);
  // Without a floor the motion's own is kept: only the sliding goes.
  auto own = planted_translation(standing_foot(N), gamma, tau);
  EXPECT_LT(test::max_abs_diff(own.select(2, 1), gamma.select(2, 1)), 1e-5);
}

/// A root running 2 m/s forward over N anchors 10 ms apart, airborne (20 cm up) over anchors
/// [N/3, 2N/3), with the foot fixed to it: held in stance, it must change speed at take-off and landing.
struct FlightCase {
  static constexpr int64_t N = 180;
  torch::Tensor tau = torch::arange(N, torch::kFloat).unsqueeze(0) * 0.01f;
  torch::Tensor gamma = torch::zeros({1, N, 3});
  FlightCase() {
    gamma.select(2, 2).copy_(2.0 * tau[0]);
    gamma.narrow(1, N / 3, N / 3).select(2, 1).fill_(0.2);
  }
  /// Steps of the planted root along z [N−1].
  torch::Tensor steps(const FootPlantingOptions& o) const {
    auto z = planted_translation(standing_foot(N), gamma, tau, o).select(2, 2)[0];
    return z.narrow(0, 1, N - 1) - z.narrow(0, 0, N - 1);
  }
};

TEST(FootPlanting, TheHardRuleHoldsStanceStepsAndKeepsFlightSteps) {
  FlightCase c;
  FootPlantingOptions hard;
  hard.root_seconds = hard.height_seconds = 0;
  auto dz = c.steps(hard);
  for (int64_t i = c.N / 3; i <= 2 * c.N / 3 - 1; ++i) EXPECT_NEAR(dz[i - 1].item<double>(), 0.02, 1e-4) << "flight step " << i;
  EXPECT_NEAR(dz.narrow(0, 0, c.N / 3 - 2).abs().max().item<double>(), 0.0, 1e-5);  // stance: held
  auto planted = planted_translation(standing_foot(c.N), c.gamma, c.tau, hard);
  EXPECT_LT(test::max_abs_diff(planted.select(2, 1), c.gamma.select(2, 1)), 1e-5);  // the arc, on its own floor
}

TEST(FootPlanting, TheRootChangesSpeedOverRootSecondsNotAtOnce) {
  FlightCase c;
  FootPlantingOptions hard, smooth;
  hard.root_seconds = hard.height_seconds = 0;
  auto change = [](const torch::Tensor& dz) { return (dz.narrow(0, 1, dz.size(0) - 1) - dz.narrow(0, 0, dz.size(0) - 1)).abs().max().item<double>(); };
  auto hard_dz = c.steps(hard), smooth_dz = c.steps(smooth);
  // The hard rule jumps from 0 to 2 m/s between two steps; over 0.1 s the largest change per step is far smaller.
  EXPECT_NEAR(change(hard_dz), 0.02, 1e-4);
  EXPECT_LT(change(smooth_dz), 0.25 * change(hard_dz));
  // Away from take-off and landing (0.25 s) the stance is still held and the flight keeps its speed.
  EXPECT_LT(smooth_dz.narrow(0, 0, c.N / 3 - 25).abs().max().item<double>(), 2e-3);
  EXPECT_NEAR(smooth_dz[c.N / 2].item<double>(), 0.02, 2e-3);
}

/// Six synthetic walks, turns and side steps (built with planted feet), anchored.
AnchoredDataset planted_walks(BodyModelImpl& body) {
  SyntheticOptions so;
  so.count = 6;
  so.seed = 4;
  so.actions = {"walk", "walk_turn_left", "side_step_left"};
  return anchor_dataset(synthesize_locomotion(body, so), body);
}

/// The walks' root path stretched by `factor`: the stance feet slide.
torch::Tensor stretched(const torch::Tensor& gamma, double factor = 1.5) {
  auto start = gamma.narrow(1, 0, 1);
  auto slid = gamma.clone();
  for (int64_t axis : {0, 2}) slid.narrow(2, axis, 1).copy_(start.narrow(2, axis, 1) + factor * (gamma.narrow(2, axis, 1) - start.narrow(2, axis, 1)));
  return slid;
}

TEST(FootPlanting, PlantedDataStaysAsItIs) {
  auto& body = *test::procedural_body();
  const auto data = planted_walks(body);
  auto planted = plant_feet(body, {data.theta, data.gamma, data.tau}, data.betas).gamma;
  ASSERT_EQ(planted.sizes(), data.gamma.sizes());
  EXPECT_LT((planted - data.gamma).abs().max().item<double>(), 0.04);  // rolling contact sampled at anchors
  auto slid = stretched(data.gamma);
  auto fixed = plant_feet(body, {data.theta, slid, data.tau}, data.betas).gamma;
  EXPECT_LT((fixed - data.gamma).abs().max().item<double>(), 0.05);
  EXPECT_GT((slid - data.gamma).abs().max().item<double>(), 0.2);
}

TEST(FootPlanting, TheLegsTakeUpWhatTheRootLeavesAndNothingElseMoves) {
  auto& body = *test::procedural_body();
  const auto data = planted_walks(body);
  const DecodedMotion slid{data.theta, stretched(data.gamma), data.tau};
  FootPlantingOptions root_only;
  root_only.legs = false;
  const auto with_legs = plant_feet(body, slid, data.betas), without = plant_feet(body, slid, data.betas, root_only);
  EXPECT_TRUE(torch::equal(without.theta, data.theta));
  EXPECT_TRUE(torch::equal(with_legs.gamma, without.gamma));  // stage 2 leaves the root
  // Only the hips, knees and ankles turn.
  for (int64_t j = 0; j < data.theta.size(2); ++j) {
    const bool leg = j == 1 || j == 2 || j == 4 || j == 5 || j == 7 || j == 8;
    if (!leg) {
      EXPECT_TRUE(torch::equal(with_legs.theta.select(2, j), data.theta.select(2, j))) << "joint " << j;
    }
  }
  EXPECT_GT((with_legs.theta - data.theta).abs().max().item<double>(), 1e-4);
  const auto slip = [&](const DecodedMotion& m) { return plausibility(body, m, data.betas).playback.slip_cm_s.mean().item<double>(); };
  const auto jerk = [&](const DecodedMotion& m) { return plausibility(body, m, data.betas).playback.jerk.mean().item<double>(); };
  const double slid_slip = slip(slid), root_slip = slip(without), legs_slip = slip(with_legs);
  EXPECT_LT(root_slip, 0.5 * slid_slip) << root_slip << " vs " << slid_slip;
  EXPECT_LT(legs_slip, root_slip) << legs_slip << " vs " << root_slip;
  EXPECT_LT(jerk(with_legs), 1.3 * jerk(slid)) << "planting must not make the motion jerk";
}

TEST(FootPlanting, FollowingTheDecodedPathLeavesTheSlidingToTheLegs) {
  auto& body = *test::procedural_body();
  const auto data = planted_walks(body);
  // A decode's root that wanders ±3 cm about the walks' path every 0.6 s: stance feet slide.
  auto wander = 0.03 * torch::sin(data.tau * (2 * M_PI / 0.6));
  const DecodedMotion slid{data.theta, data.gamma + torch::stack({wander, torch::zeros_like(wander), wander}, 2), data.tau};
  FootPlantingOptions follow;
  follow.follow_seconds = 0.2;
  const auto free = plant_feet(body, slid, data.betas), followed = plant_feet(body, slid, data.betas, follow);
  const auto off_path = [&](const DecodedMotion& m) { return (m.gamma - slid.gamma).narrow(2, 0, 1).abs().max().item<double>(); };
  // Free, the root goes where the feet lead (the data's path); following, it stays nearer the
  // decoded path, and the legs hold the feet where the root may not.
  EXPECT_LT(off_path(followed), off_path(free));
  FootPlantingOptions follow_root_only = follow;
  follow_root_only.legs = false;
  const auto slip = [&](const DecodedMotion& m) { return plausibility(body, m, data.betas).playback.slip_cm_s.mean().item<double>(); };
  const double slid_slip = slip(slid), root_slip = slip(plant_feet(body, slid, data.betas, follow_root_only)), legs_slip = slip(followed);
  EXPECT_LT(legs_slip, 0.25 * slid_slip) << legs_slip << " vs " << slid_slip;
  EXPECT_LT(legs_slip, 0.5 * root_slip) << legs_slip << " vs " << root_slip;
}

/// A planted synthetic walk of `seed` and 3 cycles (its stance feet do not slide).
RawMotion planted_walk(BodyModelImpl& body, uint64_t seed) {
  SyntheticOptions so;
  so.count = 1;
  so.seed = seed;
  so.cycles = 3;
  so.actions = {"walk"};
  return synthesize_locomotion(body, so).motions.at(0);
}

/// Contact slip of a motion's frames (cm/s).
double frame_slip(BodyModelImpl& body, const RawMotion& m) {
  const auto f = frames_as_anchors(m);
  return plausibility(body, {f.theta.unsqueeze(0), f.gamma.unsqueeze(0), f.tau.unsqueeze(0)}, f.betas.reshape({1, -1})).anchors.slip_cm_s[0].item<double>();
}

TEST(FootPlanting, ARecordingIsPlantedFrameByFrame) {
  auto& body = *test::procedural_body();
  RawMotion walk = planted_walk(body, 7);
  walk.trans = torch::cat({walk.trans.narrow(1, 0, 1) * 1.5, walk.trans.narrow(1, 1, 1), walk.trans.narrow(1, 2, 1) * 1.5}, 1);  // sliding
  const RawMotion planted = plant_feet(body, walk);
  ASSERT_EQ(planted.poses.sizes(), walk.poses.sizes());
  for (int64_t j = 0; j < walk.poses.size(1); ++j) {
    const bool leg = j == 1 || j == 2 || j == 4 || j == 5 || j == 7 || j == 8;
    EXPECT_EQ(torch::equal(planted.poses.select(1, j), walk.poses.select(1, j)), !leg) << "joint " << j;
  }
  EXPECT_LT(frame_slip(body, planted), 0.25 * frame_slip(body, walk)) << frame_slip(body, planted) << " vs " << frame_slip(body, walk);
}

TEST(FootPlanting, StanceFeetHeldWithinAWindowByTheLegsAlone) {
  auto& body = *test::procedural_body();
  const RawMotion walk = planted_walk(body, 7);
  const int64_t T = walk.num_frames();
  // The walk's root shifted sideways and forwards by a smooth bump of 5 cm over 0.6 s about its
  // middle, as a blend shifts a cycle's end: the feet standing there slide with it.
  auto t = torch::arange(T, torch::kDouble) / walk.fps - 0.5 * (T - 1) / walk.fps;
  auto bump = (0.05 * torch::where(t.abs() < 0.3, 0.5 * (1 + torch::cos(t * (M_PI / 0.3))), torch::zeros_like(t))).to(walk.trans.scalar_type());
  RawMotion shifted = walk;
  shifted.trans = walk.trans + torch::stack({bump, torch::zeros_like(bump), bump}, 1);
  auto window = (t.narrow(0, 0, T - 1).abs() < 0.3) & (t.narrow(0, 1, T - 1).abs() < 0.3);
  FootPlantingOptions as_decoded;  // the time scale decode_sequence holds a recording's feet with
  as_decoded.foot_seconds = SequenceDecodingOptions{}.hold_seconds;
  const RawMotion held = hold_stance_feet(body, shifted, window, as_decoded);
  EXPECT_TRUE(torch::equal(held.trans, shifted.trans));  // the path as it was
  for (int64_t j = 0; j < walk.poses.size(1); ++j) {
    const bool leg = j == 1 || j == 2 || j == 4 || j == 5 || j == 7 || j == 8;
    if (!leg) {
      EXPECT_TRUE(torch::equal(held.poses.select(1, j), shifted.poses.select(1, j))) << "joint " << j;
    }
  }
  // Frames well away from the window (beyond the stances that reach into it and the swings that
  // release them) are hardly moved.
  const auto far = (t.abs() > 1.0).nonzero().squeeze(1);
  ASSERT_GT(far.size(0), 10);
  const double far_change = (held.poses.index_select(0, far) - shifted.poses.index_select(0, far)).abs().max().item<double>();
  const double change = (held.poses - shifted.poses).abs().max().item<double>();
  EXPECT_GT(change, 1e-2);
  EXPECT_LT(far_change, 0.1 * change) << far_change << " rad against " << change << " rad";
  const double walk_slip = frame_slip(body, walk), shifted_slip = frame_slip(body, shifted), held_slip = frame_slip(body, held);
  EXPECT_GT(shifted_slip, walk_slip + 0.5) << shifted_slip << " vs " << walk_slip;
  // Smoothed over decode's time scale the hold gives way where a foot lifts within the window and
  // its correction is released; with planting's own (0.005 s) it holds nearly all.
  EXPECT_LT(held_slip - walk_slip, 0.6 * (shifted_slip - walk_slip)) << held_slip << " vs " << walk_slip << " and " << shifted_slip;
  const double hard_slip = frame_slip(body, hold_stance_feet(body, shifted, window));
  EXPECT_LT(hard_slip - walk_slip, 0.3 * (shifted_slip - walk_slip)) << hard_slip << " vs " << walk_slip << " and " << shifted_slip;
}

TEST(FootPlanting, NothingIsHeldOutsideTheWindow) {
  auto& body = *test::procedural_body();
  RawMotion walk = planted_walk(body, 3);
  walk.trans = torch::cat({walk.trans.narrow(1, 0, 1) * 1.1, walk.trans.narrow(1, 1, 1), walk.trans.narrow(1, 2, 1) * 1.1}, 1);  // sliding everywhere
  const int64_t T = walk.num_frames();
  const RawMotion untouched = hold_stance_feet(body, walk, torch::zeros({T - 1}, torch::kBool));
  EXPECT_TRUE(torch::equal(untouched.poses, walk.poses));
  EXPECT_TRUE(torch::equal(untouched.trans, walk.trans));
  const RawMotion everywhere = hold_stance_feet(body, walk, torch::ones({T - 1}, torch::kBool));
  EXPECT_LT(frame_slip(body, everywhere), 0.5 * frame_slip(body, walk)) << frame_slip(body, everywhere) << " vs " << frame_slip(body, walk);
  EXPECT_THROW(hold_stance_feet(body, walk, torch::zeros({T}, torch::kBool)), c10::Error);
}

TEST(FootPlanting, RejectsBadOptions) {
  FootPlantingOptions o;
  o.root_seconds = -1;
  EXPECT_THROW(o.validate(), std::invalid_argument);
  o = {};
  o.height_seconds = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(o.validate(), std::invalid_argument);
  o = {};
  o.stance_speed = 0;
  EXPECT_THROW(o.validate(), std::invalid_argument);
  o = {};
  o.foot_release_seconds = std::numeric_limits<double>::infinity();
  EXPECT_THROW(o.validate(), std::invalid_argument);
}

}  // namespace
}  // namespace motionspace
