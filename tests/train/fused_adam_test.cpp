#include "motionspace/train/fused_adam.h"

#include <gtest/gtest.h>
#include <torch/serialize.h>

#include <sstream>

namespace motionspace {
namespace {

/// Parameters (a large fused one, a small one, a non-contiguous one that takes the tensor ops)
/// with the same gradients every step.
struct Problem {
  std::vector<torch::Tensor> params;
  explicit Problem(uint64_t seed) {
    torch::manual_seed(static_cast<int64_t>(seed));
    params = {torch::randn({300, 257}).requires_grad_(true), torch::randn({7}).requires_grad_(true),
              torch::randn({40, 30}).t().requires_grad_(true)};
  }
  void set_gradients(int step) {
    for (size_t i = 0; i < params.size(); ++i) {
      torch::manual_seed(100 * step + static_cast<int64_t>(i));
      params[i].mutable_grad() = torch::randn_like(params[i]) * (1.0 + step);
    }
  }
};

TEST(FusedAdam, MatchesLibTorchAdamAndItsCheckpoints) {
  Problem a(1), b(1);
  const auto options = torch::optim::AdamOptions(0.01).betas({0.9, 0.99}).eps(1e-6);
  FusedAdam fused(a.params, options);
  torch::optim::Adam reference(b.params, options);
  for (int step = 0; step < 5; ++step) {
    a.set_gradients(step);
    b.set_gradients(step);
    fused.step();
    reference.step();
  }
  for (size_t i = 0; i < a.params.size(); ++i) EXPECT_TRUE(torch::allclose(a.params[i], b.params[i], 1e-5, 1e-6)) << i;
  // The state is LibTorch's own: a checkpoint of one continues in the other.
  std::stringstream saved;
  {
    torch::serialize::OutputArchive archive;
    fused.save(archive);
    archive.save_to(saved);
  }
  Problem c(2);
  for (size_t i = 0; i < c.params.size(); ++i) c.params[i].data().copy_(a.params[i]);
  torch::optim::Adam resumed(c.params, options);
  {
    torch::serialize::InputArchive archive;
    archive.load_from(saved);
    resumed.load(archive);
  }
  a.set_gradients(5);
  c.set_gradients(5);
  fused.step();
  resumed.step();
  for (size_t i = 0; i < a.params.size(); ++i) EXPECT_TRUE(torch::allclose(a.params[i], c.params[i], 1e-5, 1e-6)) << i;
}

TEST(FusedAdam, ScaledStepEqualsScalingTheGradientsAndClearDropsThem) {
  Problem a(3), b(3);
  FusedAdam fa(a.params, torch::optim::AdamOptions(0.01)), fb(b.params, torch::optim::AdamOptions(0.01));
  for (int step = 0; step < 3; ++step) {
    a.set_gradients(step);
    b.set_gradients(step);
    // Clip to a global norm of 5: the scale is 5 / ‖g‖.
    auto scale = gradient_clip_scale(a.params, 5.0);
    double norm2 = 0;
    for (auto& p : b.params) norm2 += p.grad().square().sum().item<double>();
    EXPECT_NEAR(scale.item<double>(), 5.0 / (std::sqrt(norm2) + 1e-6), 1e-6);
    for (auto& p : b.params) p.mutable_grad().mul_(scale);
    fa.step_scaled(scale);
    fb.step();
  }
  for (size_t i = 0; i < a.params.size(); ++i) EXPECT_TRUE(torch::allclose(a.params[i], b.params[i], 1e-5, 1e-6)) << i;
  EXPECT_EQ(gradient_clip_scale(a.params, 1e9).item<double>(), 1.0);  // no clipping below the threshold
  fa.clear_gradients();
  for (auto& p : a.params) EXPECT_FALSE(p.grad().defined());
}

}  // namespace
}  // namespace motionspace
