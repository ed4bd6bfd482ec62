// Plausibility measures (docs/plausibility.md): skating (GMD, NeMF), penetration, floating, jerk.
#include <gtest/gtest.h>

#include "motionspace/analysis/motion_quality.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/motion/motion.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::procedural_body;

/// B = 2 motions of the body standing still in its rest pose for 1 s (40 anchors), pelvis at
/// the origin, and their betas.
std::pair<DecodedMotion, torch::Tensor> standing(int64_t N = 40) {
  auto R = torch::eye(3).expand({2, N, 24, 3, 3});
  DecodedMotion m{matrix_to_rotation_6d(R).contiguous(), torch::zeros({2, N, 3}), torch::linspace(0, 1, N).unsqueeze(0).expand({2, N}).contiguous()};
  return {m, torch::zeros({2, procedural_body()->num_betas()})};
}

TEST(Plausibility, StandingStillIsPerfectAndSlidingSinkingFloatingAreMeasured) {
  auto& body = procedural_body();
  auto [still, betas] = standing();
  PlausibilityOptions o;
  o.floor_y = estimate_floor(*body, still, betas);
  const auto s = plausibility(*body, still, betas, o);
  for (const auto* p : {&s.playback, &s.anchors}) {
    EXPECT_EQ(p->skating_ratio.max().item<double>(), 0.0);
    EXPECT_LT(p->foot_skate_cm_per_frame.max().item<double>(), 1e-6);
    EXPECT_EQ(p->penetration_freq.max().item<double>(), 0.0);
    EXPECT_LT(p->float_mm.max().item<double>(), 1e-3);
    EXPECT_LT(p->jerk.max().item<double>(), 1e-3);
    EXPECT_NEAR(p->contact_fraction.min().item<double>(), 1.0, 1e-9);
  }
  EXPECT_EQ(s.playback.skating_ratio.size(0), 2);
  // Gliding at 1 m/s with the feet on the floor: every step skates (GMD's speed and its moving
  // average are above 0.5 m/s even at the ends), the contact slip is 100 cm/s.
  DecodedMotion glide{still.theta, still.gamma.clone(), still.tau};
  glide.gamma.select(2, 2).copy_(still.tau);
  const auto g = plausibility(*body, glide, betas, o);
  for (const auto* p : {&g.playback, &g.anchors}) {
    EXPECT_NEAR(p->skating_ratio.min().item<double>(), 1.0, 1e-9);
    EXPECT_NEAR(p->slip_cm_s.min().item<double>(), 100.0, 1.0);
    // NeMF: 1 m/s is 3.33 cm per 30 fps frame, weighted by height below H, averaged over 4 joints.
    EXPECT_GT(p->foot_skate_cm_per_frame.min().item<double>(), 0.3);
    EXPECT_LT(p->foot_skate_cm_per_frame.max().item<double>(), 3.34);
  }
  // 5 cm into the floor: every frame penetrates by 50 mm.
  DecodedMotion sunk{still.theta, still.gamma - torch::tensor({0.0f, 0.05f, 0.0f}), still.tau};
  const auto k = plausibility(*body, sunk, betas, o);
  EXPECT_NEAR(k.playback.penetration_freq.min().item<double>(), 1.0, 1e-9);
  EXPECT_NEAR(k.playback.penetration_mm.mean().item<double>(), 50.0, 0.1);
  // 5 cm above it while standing still: floating by 50 mm, no contact.
  DecodedMotion lifted{still.theta, still.gamma + torch::tensor({0.0f, 0.05f, 0.0f}), still.tau};
  const auto f = plausibility(*body, lifted, betas, o);
  EXPECT_NEAR(f.playback.float_mm.mean().item<double>(), 50.0, 0.1);
  EXPECT_EQ(f.playback.penetration_freq.max().item<double>(), 0.0);
  EXPECT_EQ(f.playback.contact_fraction.max().item<double>(), 0.0);
}

TEST(Plausibility, MotionsOfDifferentLengthsAreMeasuredAsIfAlone) {
  auto& body = procedural_body();
  SyntheticOptions so;
  so.count = 3;
  so.seed = 4;
  so.actions = {"walk", "run"};
  auto d = anchor_dataset(synthesize_locomotion(*body, so), *body);
  const DecodedMotion all{d.theta, d.gamma, d.tau};
  PlausibilityOptions o;
  o.floor_y = estimate_floor(*body, all, d.betas);
  const auto together = plausibility(*body, all, d.betas, o);
  for (int64_t i = 0; i < 3; ++i) {
    const DecodedMotion one{d.theta.narrow(0, i, 1), d.gamma.narrow(0, i, 1), d.tau.narrow(0, i, 1)};
    const auto alone = plausibility(*body, one, d.betas.narrow(0, i, 1), o);
    for (const auto& [key, field] : Plausibility::fields())
      for (const auto& [t, one_alone] : {std::pair{&together.playback, &alone.playback}, std::pair{&together.anchors, &alone.anchors}}) {
        const double a = (one_alone->*field)[0].item<double>();
        // Counts of threshold crossings (the ratios) may flip one step on rounding; the rest is continuous.
        const bool counted = field == &Plausibility::skating_ratio || field == &Plausibility::contact_fraction || field == &Plausibility::penetration_freq;
        EXPECT_NEAR((t->*field)[i].item<double>(), a, counted ? 0.02 : 1e-4 * std::max(1.0, std::abs(a))) << key << " of motion " << i;
      }
  }
}

TEST(Plausibility, BatchedPlaybackIsEachMotionsPlayback) {
  auto& body = procedural_body();
  SyntheticOptions so;
  so.count = 3;
  so.seed = 8;
  auto d = anchor_dataset(synthesize_locomotion(*body, so), *body);
  auto [times, valid] = playback_times(d.tau, 30.0);
  auto R = rotation_6d_to_matrix(d.theta);
  auto [Rb, tb] = interpolate_anchor_batch(R, d.gamma, d.tau, times);
  for (int64_t i = 0; i < 3; ++i) {
    AnchoredMotion motion;
    motion.theta = d.theta[i], motion.gamma = d.gamma[i], motion.tau = d.tau[i], motion.betas = d.betas[i];
    const RawMotion p = playback(motion, 30.0);
    ASSERT_EQ(valid[i].sum().item<int64_t>(), p.num_frames());
    const int64_t T = p.num_frames();
    EXPECT_LT((Rb[i].narrow(0, 0, T) - axis_angle_to_matrix(p.poses)).abs().max().item<double>(), 1e-4);
    EXPECT_LT((tb[i].narrow(0, 0, T) - p.trans).abs().max().item<double>(), 1e-5);
  }
}

}  // namespace
}  // namespace motionspace
