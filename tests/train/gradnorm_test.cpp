#include "motionspace/train/gradnorm.h"

#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>

namespace motionspace {
namespace {

TEST(GradNorm, WeightsStartAtOneStayPositiveAndSumToTheTermCount) {
  GradNorm gn(3, GradNormOptions{}, torch::kCPU);
  EXPECT_TRUE(torch::equal(gn.weights(), torch::ones({3})));
  auto W = torch::randn({4, 4}).requires_grad_(true);
  for (int it = 0; it < 50; ++it) {
    auto y = 2 * W;  // the "network output" the losses are computed from
    auto s = y.sum();
    std::vector<torch::Tensor> losses = {s.pow(2), 100 * s.pow(2), 0.01 * (y * y).sum()};
    auto total = gn.step(losses, {y}, W);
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
  torch::Tensor y;
  auto losses = [&](double f0, double f1) {
    y = 3 * W;
    auto q = (y * y).sum();
    return std::vector<torch::Tensor>{f0 * q, f1 * q};
  };
  auto first = losses(1.0, 1.0);
  gn.step(first, {y}, W);  // records L(0)
  for (int it = 0; it < 20; ++it) {
    auto l = losses(1.0, 0.1);
    gn.step(l, {y}, W);
  }
  auto w = gn.weights();
  EXPECT_GT(w[0].item<double>(), w[1].item<double>());
  // Disabled: constant weights.
  GradNormOptions off;
  off.enabled = false;
  GradNorm fixed(2, off, torch::kCPU);
  for (int it = 0; it < 5; ++it) {
    auto l = losses(1.0, 0.1);
    fixed.step(l, {y}, W);
  }
  EXPECT_TRUE(torch::equal(fixed.weights(), torch::ones({2})));
}

TEST(GradNorm, ReturnedLossHasTheValueAndGradientOfTheWeightedSum) {
  // Losses behind a non-linear map of the outputs (as skinning is): the returned loss must carry
  // exactly ∇ Σ wᵢ Lᵢ although its backward stops at the outputs.
  torch::manual_seed(0);
  auto P = torch::randn({5, 3}).requires_grad_(true);  // parameters
  auto W = torch::randn({3, 3}).requires_grad_(true);  // shared layer
  auto x = torch::randn({7, 5});
  GradNorm gn(2, GradNormOptions{}, torch::kCPU);
  for (int it = 0; it < 3; ++it) {
    auto y = torch::matmul(torch::tanh(torch::matmul(x, P)), W);  // [7,3] outputs
    std::vector<torch::Tensor> losses = {torch::sin(y).pow(2).sum(), (y.pow(3) - 1).pow(2).mean()};
    auto total = gn.step(losses, {y}, W);
    auto w = gn.weights();
    auto reference = w[0] * losses[0] + w[1] * losses[1];
    EXPECT_NEAR(total.item<double>(), reference.item<double>(), 1e-5 * std::abs(reference.item<double>()));
    auto g = torch::autograd::grad({total}, {P, W}, {}, true);
    auto g_ref = torch::autograd::grad({reference}, {P, W});
    EXPECT_TRUE(torch::allclose(g[0], g_ref[0], 1e-4, 1e-6));
    EXPECT_TRUE(torch::allclose(g[1], g_ref[1], 1e-4, 1e-6));
  }
}

}  // namespace
}  // namespace motionspace
