#include "motionspace/model/linear.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace motionspace {
namespace {

/// Value and gradients of `linear` against at::linear on the same inputs.
void expect_matches_aten(int64_t B, int64_t I, int64_t O, bool with_bias, bool input_grad) {
  torch::manual_seed(0);
  auto x = torch::randn({B, I}).requires_grad_(input_grad);
  auto W = torch::randn({O, I}).mul_(0.1).requires_grad_(true);
  auto b = with_bias ? torch::randn({O}).requires_grad_(true) : torch::Tensor();
  auto dy = torch::randn({B, O});
  auto y = linear(x, W, b);
  ASSERT_EQ(y.sizes(), torch::IntArrayRef({B, O}));
  auto grads = torch::autograd::grad({y}, input_grad ? std::vector<torch::Tensor>{x, W} : std::vector<torch::Tensor>{W}, {dy}, true);
  auto y_ref = at::linear(x, W, b);
  auto grads_ref = torch::autograd::grad({y_ref}, input_grad ? std::vector<torch::Tensor>{x, W} : std::vector<torch::Tensor>{W}, {dy}, true);
  const std::string where = "B=" + std::to_string(B) + " I=" + std::to_string(I) + " O=" + std::to_string(O);
  EXPECT_TRUE(torch::allclose(y, y_ref, 1e-4, 1e-4)) << where << " max |Δy| " << (y - y_ref).abs().max().item<double>();
  for (size_t i = 0; i < grads.size(); ++i)
    EXPECT_TRUE(torch::allclose(grads[i], grads_ref[i], 1e-4, 1e-3)) << where << " gradient " << i << " max |Δ| "
                                                                     << (grads[i] - grads_ref[i]).abs().max().item<double>();
  if (with_bias) {
    auto db = torch::autograd::grad({linear(x, W, b)}, {b}, {dy})[0];
    EXPECT_TRUE(torch::allclose(db, dy.sum(0), 1e-5, 1e-4)) << where;
  }
}

TEST(Linear, MatchesAtenLinearInValueAndGradient) {
  expect_matches_aten(32, 1480, 256, true, false);   // narrow output: the transposed product (encoder input layer)
  expect_matches_aten(32, 256, 1440, true, true);    // wide output (Θ head)
  expect_matches_aten(7, 64, 1470, false, true);     // no bias, an odd batch (linear path)
  expect_matches_aten(1, 3, 5, true, true);
}

TEST(Linear, FallsBackWhereOneDnnDoesNotApply) {
  auto x = torch::randn({4, 6}, torch::kDouble), W = torch::randn({3, 6}, torch::kDouble), b = torch::randn({3}, torch::kDouble);
  EXPECT_TRUE(torch::allclose(linear(x, W, b), at::linear(x, W, b)));
  auto x3 = torch::randn({2, 4, 6}), W3 = torch::randn({3, 6});  // batched input: at::linear
  EXPECT_TRUE(torch::allclose(linear(x3, W3, torch::Tensor()), at::linear(x3, W3, torch::Tensor())));
  auto xt = torch::randn({6, 4}).t();  // a transposed view is made contiguous first
  EXPECT_TRUE(torch::allclose(linear(xt, W3, torch::Tensor()), at::linear(xt, W3, torch::Tensor()), 1e-5, 1e-5));
  EXPECT_THROW(linear(torch::randn({4, 5}), W3, torch::Tensor()), c10::Error);  // shape mismatch: at::linear's own error
}

}  // namespace
}  // namespace motionspace
