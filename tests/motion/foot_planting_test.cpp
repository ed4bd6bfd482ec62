#include "motionspace/motion/foot_planting.h"

#include <gtest/gtest.h>

#include "motionspace/body/body_model.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/data/synthetic_locomotion.h"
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
  EXPECT_LT(test::max_abs_diff(planted.select(2, 2), torch::zeros({1, N})), 1e-6);
  EXPECT_LT(test::max_abs_diff(planted.select(2, 1), torch::zeros({1, N})), 1e-6);
  EXPECT_LT(test::max_abs_diff(planted.select(2, 0), gamma.select(2, 0)), 1e-6);
  // Without a floor the motion's own is kept: only the sliding goes.
  auto own = planted_translation(standing_foot(N), gamma, tau);
  EXPECT_LT(test::max_abs_diff(own.select(2, 1), gamma.select(2, 1)), 1e-6);
}

TEST(FootPlanting, FlightKeepsTheDecodedStepAndTheArc) {
  const int64_t N = 12;
  auto tau = torch::linspace(0, 1.1, N).unsqueeze(0);
  auto gamma = torch::zeros({1, N, 3});
  gamma.select(2, 2).copy_(2.0 * tau[0]);  // 2 m/s
  // Airborne (20 cm up) over anchors 4–7, with the foot fixed to the root.
  for (int64_t i = 4; i <= 7; ++i) gamma[0][i][1] = 0.2;
  auto planted = planted_translation(standing_foot(N), gamma, tau);
  auto z = planted.select(2, 2)[0];
  for (int64_t i = 4; i <= 8; ++i) EXPECT_NEAR((z[i] - z[i - 1]).item<double>(), 0.2, 1e-5) << "flight step " << i;
  EXPECT_NEAR((z[2] - z[1]).item<double>(), 0.0, 1e-6);  // stance: held
  EXPECT_LT(test::max_abs_diff(planted.select(2, 1), gamma.select(2, 1)), 1e-6);  // the arc, on its own floor
}

TEST(FootPlanting, PlantedDataStaysAsItIs) {
  // The synthetic walks are built with planted feet: planting moves their root by millimetres.
  SyntheticOptions so;
  so.count = 6;
  so.seed = 4;
  so.actions = {"walk", "walk_turn_left", "side_step_left"};
  auto& body = *test::procedural_body();
  auto data = anchor_dataset(synthesize_locomotion(body, so), body);
  auto planted = plant_feet(body, data.theta, data.gamma, data.tau, data.betas);
  ASSERT_EQ(planted.sizes(), data.gamma.sizes());
  EXPECT_LT((planted - data.gamma).abs().max().item<double>(), 0.04);  // 2.8 cm: rolling contact sampled at anchors
  // A decode that slides: the same walks with the root path stretched by half.
  auto start = data.gamma.narrow(1, 0, 1);
  auto slid = data.gamma.clone();
  slid.narrow(2, 0, 1).copy_(start.narrow(2, 0, 1) + 1.5 * (data.gamma.narrow(2, 0, 1) - start.narrow(2, 0, 1)));
  slid.narrow(2, 2, 1).copy_(start.narrow(2, 2, 1) + 1.5 * (data.gamma.narrow(2, 2, 1) - start.narrow(2, 2, 1)));
  auto fixed = plant_feet(body, data.theta, slid, data.tau, data.betas);
  EXPECT_LT((fixed - data.gamma).abs().max().item<double>(), 0.04);
  EXPECT_GT((slid - data.gamma).abs().max().item<double>(), 0.2);
}

}  // namespace
}  // namespace motionspace
