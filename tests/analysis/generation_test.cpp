// Generation scores: Fréchet distance, precision/recall, diversity and the motion distributions.
#include <gtest/gtest.h>

#include <ATen/CPUGeneratorImpl.h>

#include "motionspace/analysis/generation.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "test_util.h"

namespace motionspace {
namespace {

TEST(Generation, FrechetDistanceOfShiftedAndScaledGaussians) {
  auto gen = at::detail::createCPUGenerator(1);
  auto a = torch::randn({20000, 4}, gen, torch::kDouble);
  auto b = torch::randn({20000, 4}, gen, torch::kDouble);
  EXPECT_LT(frechet_distance(a, b), 0.01);
  // ‖Δm‖² = 4·0.5² = 1; tr(Σ₁ + Σ₂ − 2(Σ₁Σ₂)^½) = 4·(1 + 4 − 4) = 4 for a scale of 2.
  EXPECT_NEAR(frechet_distance(a, b + 0.5), 1.0, 0.05);
  EXPECT_NEAR(frechet_distance(a, 2.0 * b), 4.0, 0.1);
  EXPECT_NEAR(frechet_distance(a, a), 0.0, 1e-6);
}

TEST(Generation, PrecisionAndRecallSeeCollapseAndOutliers) {
  auto gen = at::detail::createCPUGenerator(2);
  auto real = torch::randn({500, 3}, gen, torch::kDouble);
  auto same = torch::randn({500, 3}, gen, torch::kDouble);
  auto [p, r] = precision_recall(real, same, 3);
  EXPECT_GT(p, 0.85);
  EXPECT_GT(r, 0.85);
  // Samples collapsed on one mode: all inside the data (precision 1), little of the data covered.
  auto collapsed = 0.05 * torch::randn({500, 3}, gen, torch::kDouble);
  std::tie(p, r) = precision_recall(real, collapsed, 3);
  EXPECT_GT(p, 0.95);
  EXPECT_LT(r, 0.2);
  // Samples far from the data: nothing is real-looking.
  std::tie(p, r) = precision_recall(real, same + 20.0, 3);
  EXPECT_EQ(p, 0.0);
  EXPECT_EQ(r, 0.0);
  EXPECT_NEAR(mean_pairwise_distance(torch::tensor({{0.0, 0.0}, {3.0, 4.0}}, torch::kDouble)), 5.0, 1e-12);
}

DecodedMotion synthetic(int count, uint64_t seed, std::vector<std::string> actions) {
  SyntheticOptions o;
  o.count = count;
  o.seed = seed;
  o.actions = std::move(actions);
  auto d = anchor_dataset(synthesize_locomotion(*test::procedural_body(), o), *test::procedural_body(), AnchoringOptions{});
  return {d.theta, d.gamma, d.tau};
}

TEST(Generation, HeldOutDataScoresLikeTrainingDataAndBrokenSamplesDoNot) {
  const auto train = synthetic(120, 1, {"walk", "run"}), real = synthetic(60, 2, {"walk", "run"});
  const auto more = synthetic(60, 3, {"walk", "run"});
  GenerationOptions o;
  o.feature_dims = 16;
  const auto good = generation_score(train, real, more, o);
  EXPECT_LT(good.fid, 3.0 * good.reference_fid) << good.brief_report();
  EXPECT_GT(good.precision, 0.7);
  EXPECT_GT(good.recall, 0.7);
  EXPECT_NEAR(good.samples.duration_s.p50, good.data.duration_s.p50, 0.15 * good.data.duration_s.p50);
  // Samples that all last 1.6 s and bob the pelvis by a metre, as the Bandai model's N(0, I) samples did.
  DecodedMotion broken{more.theta.clone(), more.gamma.clone(), more.tau / more.tau.select(1, -1).unsqueeze(1) * 1.6};
  broken.gamma.select(2, 1) += 0.5 * torch::sin(torch::linspace(0, 6.28, broken.gamma.size(1))).unsqueeze(0);
  const auto bad = generation_score(train, real, broken, o);
  EXPECT_GT(bad.fid, 4.0 * good.fid) << bad.brief_report();
  EXPECT_LT(bad.precision, good.precision);
  EXPECT_NEAR(bad.samples.duration_s.p50, 1.6, 1e-5);
  EXPECT_GT(bad.samples.pelvis_range_m.p50, 0.9);
  EXPECT_LT(good.samples.pelvis_range_m.p50, 0.3);
}

}  // namespace
}  // namespace motionspace
