#include "motionspace/train/foot_terms.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace motionspace {
namespace {

constexpr int64_t kAnchors = 31;

/// One motion over 1 s: every joint at 0.5 m but the feet, the left foot (ankle 7, toe 10) standing
/// on the floor at x = 0 or sliding at `left_speed`, the right toe (11) moving at `right_speed` at
/// `right_height` with its ankle (8) 8 cm above it. @return joints [1,N,24,3], tau [1,N]
std::pair<torch::Tensor, torch::Tensor> feet_motion(double left_speed, double right_speed, double right_height) {
  auto tau = torch::linspace(0, 1, kAnchors).unsqueeze(0);
  auto joints = torch::full({1, kAnchors, 24, 3}, 0.5);
  const auto t = tau[0];
  joints.select(2, 7).select(2, 1).fill_(0.08);
  joints.select(2, 10).select(2, 1).fill_(0.0);
  joints.select(2, 7).select(2, 0).copy_(left_speed * t);
  joints.select(2, 10).select(2, 0).copy_(left_speed * t);
  joints.select(2, 11).select(2, 1).fill_(right_height);
  joints.select(2, 8).select(2, 1).fill_(right_height + 0.08);
  joints.select(2, 11).select(2, 0).copy_(right_speed * t);
  joints.select(2, 8).select(2, 0).copy_(right_speed * t);
  return {joints, tau};
}

const torch::Tensor& foot_joints() {
  static const torch::Tensor ids = torch::tensor({7, 8, 10, 11}, torch::kLong);
  return ids;
}

TEST(FootTerms, SkateIsGmdSkatingMadeSmooth) {
  // A toe at the floor 1 m/s over GMD's 0.5 m/s for 1 s: ∫ s·(v − 0.5)² dt with s = sigmoid(5).
  auto [low, tau] = feet_motion(0.0, 1.5, 0.0);
  EXPECT_NEAR(foot_skate_loss(low, tau, foot_joints()).item<double>(), 1.0 / (1.0 + std::exp(-5.0)), 1e-3);
  // Lifted 15 cm, or slower than the threshold, it does not skate.
  auto [lifted, tau2] = feet_motion(0.0, 1.5, 0.15);
  EXPECT_LT(foot_skate_loss(lifted, tau2, foot_joints()).item<double>(), 1e-4);
  auto [slow, tau3] = feet_motion(0.0, 0.4, 0.0);
  EXPECT_LT(foot_skate_loss(slow, tau3, foot_joints()).item<double>(), 1e-9);
}

TEST(FootTerms, SkateLiftsALowFastToe) {
  auto [joints, tau] = feet_motion(0.0, 1.5, 0.04);
  joints.requires_grad_(true);
  foot_skate_loss(joints, tau, foot_joints()).backward();
  const auto toe_height_grad = joints.grad().select(2, 11).select(2, 1);
  EXPECT_LE(toe_height_grad.max().item<double>(), 0.0) << "raising the toe never raises the term";
  EXPECT_LT(toe_height_grad.sum().item<double>(), 0.0) << "raising it lowers the term";
  const auto toe_speed_grad = joints.grad().select(2, 11).select(2, 0);
  EXPECT_LT(toe_speed_grad[0][0].item<double>(), 0.0) << "so does slowing it: the first anchor moves towards the second";
}

TEST(FootTerms, ContactHoldsDownFeetAndNeverLifts) {
  // The standing foot slides at 0.2 m/s: ankle and toe at their lowest (w = 1), ∫ v² dt each; the
  // other foot stands still.
  auto [sliding, tau] = feet_motion(0.2, 0.0, 0.15);
  sliding.requires_grad_(true);
  const auto contact = foot_contact_loss(sliding, tau, foot_joints());
  EXPECT_NEAR(contact.item<double>(), 2 * 0.2 * 0.2, 2e-3) ;
  contact.backward();
  EXPECT_EQ(sliding.grad().select(3, 1).abs().max().item<double>(), 0.0) << "no gradient on heights";
  auto [standing, tau2] = feet_motion(0.0, 0.0, 0.15);
  EXPECT_LT(foot_contact_loss(standing, tau2, foot_joints()).item<double>(), 1e-6);
}

TEST(FootTerms, StanceTakesTheContactsFromTheData) {
  // Two foot vertices over 1 s: the reconstruction's first slides at 0.2 m/s where the data's
  // stands on the floor, ∫ v² dt averaged over the two vertices; where the data's is lifted 15 cm
  // (its floor is the other vertex), nothing, although the reconstruction's is down.
  auto tau = torch::linspace(0, 1, kAnchors).unsqueeze(0);
  auto feet = torch::zeros({1, kAnchors, 2, 3});
  feet.select(2, 0).select(2, 0).copy_(0.2 * tau[0]);
  auto data = torch::zeros({1, kAnchors, 2, 3});
  EXPECT_NEAR(foot_stance_loss(feet, data, tau).item<double>(), 0.5 * 0.2 * 0.2, 1e-4);
  data.select(2, 0).select(2, 1).fill_(0.15);
  EXPECT_LT(foot_stance_loss(feet, data, tau).item<double>(), 1e-6);
  // Its gradient slows the sliding vertex and never moves heights.
  data.zero_();
  feet.requires_grad_(true);
  foot_stance_loss(feet, data, tau).backward();
  EXPECT_EQ(feet.grad().select(3, 1).abs().max().item<double>(), 0.0);
  EXPECT_GT(feet.grad().select(2, 0).select(2, 0)[0][kAnchors - 1].item<double>(), 0.0) << "the last anchor pulled back";
}

}  // namespace
}  // namespace motionspace
