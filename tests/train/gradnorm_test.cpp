#include "motionspace/train/gradnorm.h"

#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>

namespace motionspace {
namespace {

/// Gᵢ = ‖∇_W (wᵢ Lᵢ)‖ as the step's backward would give them, by autograd.
torch::Tensor weighted_norms(const std::vector<torch::Tensor>& losses, const torch::Tensor& w, const torch::Tensor& W) {
  std::vector<torch::Tensor> G;
  for (size_t i = 0; i < losses.size(); ++i)
    G.push_back(w[static_cast<int64_t>(i)] * torch::autograd::grad({losses[i]}, {W}, {}, /*retain_graph=*/true)[0].norm());
  return torch::stack(G).detach();
}

TEST(GradNorm, WeightsStartAtOneStayPositiveAndSumToTheTermCount) {
  GradNorm gn(3, GradNormOptions{}, torch::kCPU);
  EXPECT_TRUE(torch::equal(gn.weights(), torch::ones({3})));
  auto W = torch::randn({4, 4}).requires_grad_(true);
  for (int it = 0; it < 50; ++it) {
    auto y = 2 * W;
    auto s = y.sum();
    std::vector<torch::Tensor> losses = {s.pow(2), 100 * s.pow(2), 0.01 * (y * y).sum()};
    gn.update(losses, weighted_norms(losses, gn.weights(), W));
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
    auto y = 3 * W;
    auto q = (y * y).sum();
    return std::vector<torch::Tensor>{f0 * q, f1 * q};
  };
  auto first = losses(1.0, 1.0);
  gn.update(first, weighted_norms(first, gn.weights(), W));  // records L(0)
  for (int it = 0; it < 20; ++it) {
    auto l = losses(1.0, 0.1);
    gn.update(l, weighted_norms(l, gn.weights(), W));
  }
  auto w = gn.weights();
  EXPECT_GT(w[0].item<double>(), w[1].item<double>());
  // Disabled: constant weights.
  GradNormOptions off;
  off.enabled = false;
  GradNorm fixed(2, off, torch::kCPU);
  for (int it = 0; it < 5; ++it) {
    auto l = losses(1.0, 0.1);
    fixed.update(l, weighted_norms(l, fixed.weights(), W));
  }
  EXPECT_TRUE(torch::equal(fixed.weights(), torch::ones({2})));
}

TEST(GradNorm, WeightedSumHasTheWeightsAsConstants) {
  GradNorm gn(2, GradNormOptions{}, torch::kCPU);
  auto W = torch::randn({3}).requires_grad_(true);
  std::vector<torch::Tensor> losses = {W.pow(2).sum(), W.sin().sum()};
  gn.update(losses, torch::tensor({1.0f, 3.0f}));  // moves the weights off 1
  auto w = gn.weights();
  EXPECT_GT(std::abs(w[0].item<double>() - 1.0), 1e-4);
  auto total = gn.weighted_sum(losses);
  auto reference = w[0] * losses[0] + w[1] * losses[1];
  EXPECT_NEAR(total.item<double>(), reference.item<double>(), 1e-5);
  auto g = torch::autograd::grad({total}, {W}, {}, true)[0];
  EXPECT_TRUE(torch::allclose(g, torch::autograd::grad({reference}, {W})[0]));
  EXPECT_THROW(gn.weighted_sum({losses[0]}), c10::Error);
  EXPECT_THROW(gn.update({losses[0], losses[1], losses[0]}, torch::ones({2})), c10::Error);
}

}  // namespace
}  // namespace motionspace
