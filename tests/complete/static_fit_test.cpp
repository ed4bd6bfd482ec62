#include "motionspace/complete/static_fit.h"

#include <gtest/gtest.h>

#include "motionspace/complete/chamfer.h"
#include "motionspace/complete/scan_simulation.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/motion/motion.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::procedural_body;

/// Two anchors (10 and 60) of a synthetic walk on a body of shape β₁ = 1, as per-frame poses:
/// theta [2,J,6], gamma [2,3], betas [2,NB].
StaticFitStart walk_poses() {
  SyntheticOptions o;
  o.count = 1;
  o.actions = {"walk"};
  auto d = anchor_dataset(synthesize_locomotion(*procedural_body(), o), *procedural_body());
  auto I = torch::tensor({10L, 60L});
  auto betas = torch::zeros({2, d.betas.size(1)});
  betas.select(1, 0).fill_(1.0);
  return {d.theta[0].index_select(0, I), d.gamma[0].index_select(0, I), betas};
}

/// The meshes of `walk_poses`: [2,V,3].
torch::Tensor walk_frames(const StaticFitStart& poses = walk_poses()) {
  torch::NoGradGuard ng;
  return anchor_meshes(*procedural_body(), poses.theta.unsqueeze(1), poses.gamma.unsqueeze(1), poses.betas).squeeze(1);
}

TEST(StaticFit, DenseScansAreFittedFrameByFrame) {
  auto truth = walk_frames();
  const auto& faces = procedural_body()->faces();
  CompletionInput in;
  in.frames = {0, 1};
  for (int64_t f = 0; f < 2; ++f) in.scans.push_back(sample_surface(truth[f], faces, 3000, 0.002, 7 + f));
  // A rest body on the same spot: how far the fit has to go.
  StaticFitOptions o;
  o.iterations = 1;
  o.lr = 1e-9;
  auto start = fit_static_frames(*procedural_body(), in, o);
  o = {};
  o.iterations = 200;
  auto r = fit_static_frames(*procedural_body(), in, o);
  for (int64_t f = 0; f < 2; ++f) {
    const double before = 1000 * chamfer_distance_m(start.vertices[f], truth[f]), after = 1000 * chamfer_distance_m(r.vertices[f], truth[f]);
    EXPECT_LT(after, 12.0) << r.brief_report();
    EXPECT_LT(after, 0.5 * before) << r.brief_report();
  }
  ASSERT_EQ(r.residual_mm.size(), 2u);
  EXPECT_LT(r.residual_mm[0], 12.0);
  EXPECT_EQ(r.theta.sizes(), (std::vector<int64_t>{2, 24, 6}));
  EXPECT_EQ(r.betas.size(0), 2);  // one shape per frame
  EXPECT_GT(r.search_seconds, 0.0);
}

TEST(StaticFit, MarkersAloneAreFittedAndAFrameWithoutDataIsRejected) {
  auto truth = walk_frames();
  auto vids = spread_vertices(truth[0], 16);
  CompletionInput in;
  in.frames = {0, 1};
  in.markers = truth.index_select(1, vids);
  in.marker_vertices = vids;
  StaticFitOptions o;
  o.iterations = 150;
  auto r = fit_static_frames(*procedural_body(), in, o);
  EXPECT_LT(r.loss_mocap, 1e-3) << r.brief_report();
  EXPECT_TRUE(std::isfinite(r.residual_mm[1]));
  // Frame 1's markers all missing and no scans: nothing to fit it to.
  in.marker_observed = torch::tensor({1, 1}, torch::kBool).reshape({2, 1}).expand({2, 16}).clone();
  in.marker_observed[1].fill_(false);
  EXPECT_THROW(fit_static_frames(*procedural_body(), in, o), std::invalid_argument);
}

TEST(StaticFit, StartsFromAGivenPose) {
  const auto poses = walk_poses();
  const auto truth = walk_frames(poses);
  auto vids = spread_vertices(truth[0], 16);
  CompletionInput in;
  in.frames = {0, 1};
  in.markers = truth.index_select(1, vids);
  in.marker_vertices = vids;
  StaticFitOptions o;
  o.iterations = 1;
  o.lr = 1e-9;  // stays where it starts
  auto at_truth = fit_static_frames(*procedural_body(), in, o, poses);
  EXPECT_LT(1000 * (at_truth.vertices - truth).norm(2, -1).max().item<double>(), 0.1);
  auto at_rest = fit_static_frames(*procedural_body(), in, o);
  EXPECT_GT(1000 * (at_rest.vertices - truth).norm(2, -1).mean().item<double>(), 20.0);
  EXPECT_THROW(fit_static_frames(*procedural_body(), in, o, {poses.theta.narrow(0, 0, 1), poses.gamma, poses.betas}), c10::Error);
}

}  // namespace
}  // namespace motionspace
