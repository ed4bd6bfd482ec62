#include "motionspace/train/gradnorm.h"

#include <gtest/gtest.h>

namespace motionspace {
namespace {

TEST(GradNorm, WeightsStartAtOneStayPositiveAndSumToTheTermCount) {
  GradNorm gn(3, GradNormOptions{}, torch::kCPU);
  EXPECT_TRUE(torch::equal(gn.weights(), torch::ones({3})));
  auto W = torch::randn({4, 4}).requires_grad_(true);
  for (int it = 0; it < 50; ++it) {
    auto s = W.sum();
    std::vector<torch::Tensor> losses = {s.pow(2), 100 * s.pow(2), 0.01 * (W * W).sum()};
    auto total = gn.step(losses, W);
    EXPECT_TRUE(total.requires_grad());
    auto w = gn.weights();
    EXPECT_GT(w.min().item<double>(), 0.0);
    EXPECT_NEAR(w.sum().item<double>(), 3.0, 1e-4);
  }
  // The term with a 100x larger gradient is down-weighted relative to the others.
  auto w = gn.weights();
  EXPECT_LT(w[1].item<double>(), w[0].item<double>());
}

TEST(GradNorm, SlowerTermGainsWeight) {
  GradNormOptions o;
  o.alpha = 1.5;
  GradNorm gn(2, o, torch::kCPU);
  auto W = torch::ones({3}).requires_grad_(true);
  // Equal gradient norms; term 0 keeps its initial loss while term 1 drops to a tenth.
  auto losses = [&](double f0, double f1) {
    auto q = (W * W).sum();
    return std::vector<torch::Tensor>{f0 * q, f1 * q};
  };
  gn.step(losses(1.0, 1.0), W);  // records L(0)
  for (int it = 0; it < 20; ++it) gn.step(losses(1.0, 0.1), W);
  auto w = gn.weights();
  EXPECT_GT(w[0].item<double>(), w[1].item<double>());
  // Disabled: constant weights.
  GradNormOptions off;
  off.enabled = false;
  GradNorm fixed(2, off, torch::kCPU);
  for (int it = 0; it < 5; ++it) fixed.step(losses(1.0, 0.1), W);
  EXPECT_TRUE(torch::equal(fixed.weights(), torch::ones({2})));
}

}  // namespace
}  // namespace motionspace
