#include "motionspace/motion/motion.h"

#include <gtest/gtest.h>

#include <cmath>

#include "motionspace/body/body_model.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::max_abs_diff;

RawMotion walk(uint64_t seed = 0, const std::string& action = "walk") {
  SyntheticOptions o;
  o.count = 1;
  o.seed = seed;
  o.actions = {action};
  return synthesize_locomotion(*test::procedural_body(), o).motions[0];
}

torch::Tensor root_offset(const RawMotion& m) {
  return test::procedural_body()->rest_joints(m.betas.unsqueeze(0))[0][0];
}

/// Rotates a raw motion about the vertical through the origin by `yaw` and shifts it.
RawMotion moved(const RawMotion& m, double yaw, const torch::Tensor& shift) {
  RawMotion out = m;
  auto Ry = rotation_about_y(torch::tensor(yaw));
  auto R = axis_angle_to_matrix(m.poses);
  R.select(1, 0).copy_(torch::matmul(Ry, R.select(1, 0)));
  out.poses = matrix_to_axis_angle(R);
  auto off = root_offset(m).view({1, 3});
  out.trans = torch::matmul(m.trans + off, Ry.t()) - off + shift.view({1, 3});
  return out;
}

TEST(Anchoring, TimestampsAndCanonicalFrame) {
  auto m = walk();
  AnchoringOptions o;
  o.num_anchors = 50;
  auto a = anchor_motion(m, 0, m.num_frames() - 1, root_offset(m), o);
  EXPECT_EQ(a.theta.sizes(), (std::vector<int64_t>{50, 24, 6}));
  EXPECT_EQ(a.gamma.sizes(), (std::vector<int64_t>{50, 3}));
  EXPECT_EQ(a.tau[0].item<double>(), 0.0);
  EXPECT_NEAR(a.duration(), m.duration(), 1e-6);
  EXPECT_TRUE((a.tau.diff() > 0).all().item<bool>());
  EXPECT_NEAR(a.tau.diff().std().item<double>(), 0.0, 1e-6);  // uniform in time
  // Pelvis of the first anchor above the origin, initial heading +Z.
  auto pelvis0 = a.gamma[0] + root_offset(m);
  EXPECT_NEAR(pelvis0[0].item<double>(), 0.0, 1e-5);
  EXPECT_NEAR(pelvis0[2].item<double>(), 0.0, 1e-5);
  EXPECT_NEAR(heading_angle(rotation_6d_to_matrix(a.theta[0][0])).item<double>(), 0.0, 1e-5);
  // Height is kept.
  EXPECT_NEAR(a.gamma[0][1].item<double>(), m.trans[0][1].item<double>(), 1e-5);
}

TEST(Anchoring, InvariantToHeadingAndPosition) {
  auto m = walk(1);
  auto off = root_offset(m);
  auto a = anchor_motion(m, 0, m.num_frames() - 1, off);
  for (double yaw : {0.7, -2.5, 3.1}) {
    auto b = anchor_motion(moved(m, yaw, torch::tensor({3.0, 0.0, -1.5})), 0, m.num_frames() - 1, off);
    EXPECT_LT(max_abs_diff(a.theta, b.theta), 1e-4) << yaw;
    EXPECT_LT(max_abs_diff(a.gamma, b.gamma), 1e-4) << yaw;
  }
  // The same anchor meshes come out: the canonicalisation is a rigid motion of the whole sequence.
  auto& body = test::procedural_body();
  auto Ma = anchor_meshes(*body, a.theta.unsqueeze(0), a.gamma.unsqueeze(0), a.betas.unsqueeze(0));
  EXPECT_EQ(Ma.sizes(), (std::vector<int64_t>{1, 100, body->num_vertices(), 3}));
}

TEST(Anchoring, AnchorsAtFrameTimesReproduceFramesAndPlaybackInterpolates) {
  auto m = walk(2);
  const int64_t T = m.num_frames();
  AnchoringOptions o;
  o.num_anchors = static_cast<int>(T);
  o.canonicalise = false;
  auto a = anchor_motion(m, 0, T - 1, root_offset(m), o);
  EXPECT_LT(max_abs_diff(rotation_6d_to_matrix(a.theta), axis_angle_to_matrix(m.poses)), 1e-5);
  EXPECT_LT(max_abs_diff(a.gamma, m.trans), 1e-6);
  // Playback at the source rate gives the source frames back.
  auto p = playback(a, m.fps);
  ASSERT_EQ(p.num_frames(), T);
  EXPECT_LT(max_abs_diff(axis_angle_to_matrix(p.poses), axis_angle_to_matrix(m.poses)), 1e-4);
  // At twice the rate, odd frames lie halfway (linear translation).
  auto p2 = playback(a, 2 * m.fps);
  EXPECT_EQ(p2.num_frames(), 2 * T - 1);
  EXPECT_LT(max_abs_diff(p2.trans[3], 0.5 * (m.trans[1] + m.trans[2])), 1e-5);
}

TEST(Anchoring, SubSegmentAndBadInput) {
  auto m = walk(3);
  auto a = anchor_motion(m, 5, 20, root_offset(m));
  EXPECT_EQ(a.source_start, 5);
  EXPECT_EQ(a.source_end, 20);
  EXPECT_NEAR(a.duration(), 15.0 / m.fps, 1e-6);
  EXPECT_THROW(anchor_motion(m, 10, 10, root_offset(m)), c10::Error);
  AnchoringOptions bad;
  bad.num_anchors = 1;
  EXPECT_THROW(anchor_motion(m, 0, 10, root_offset(m), bad), std::invalid_argument);
}

TEST(Mirror, ReflectsTheJointsAndTurnsLeftIntoRight) {
  auto m = walk(4, "walk_turn_left");
  auto root = root_offset(m);
  auto a = anchor_motion(m, 0, m.num_frames() - 1, root);
  auto [theta_m, gamma_m] = mirror_motions(a.theta, a.gamma, root);
  auto& body = *test::procedural_body();
  const int64_t N = a.num_anchors();
  auto joints_of = [&](const torch::Tensor& theta, const torch::Tensor& gamma) {
    return body.posed_joints(a.betas.unsqueeze(0).expand({N, -1}), rotation_6d_to_matrix(theta), gamma);  // [N,J,3]
  };
  auto J = joints_of(a.theta, a.gamma), J_m = joints_of(theta_m, gamma_m);
  // The mirrored joints are the original's left/right partners reflected in x.
  std::vector<int64_t> partner = {0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20, 23, 22};
  auto expected = J.index_select(1, torch::tensor(partner)) * torch::tensor({-1.0f, 1.0f, 1.0f});
  EXPECT_LT(max_abs_diff(J_m, expected), 1e-3);  // the procedural skeleton is symmetric to < 1 mm over β
  // A left turn (heading increases about +Y) becomes a right turn of the same angle.
  auto heading = [](const torch::Tensor& theta) { return heading_angle(rotation_6d_to_matrix(theta.select(1, 0))); };
  const double turn = (heading(a.theta)[-1] - heading(a.theta)[0]).item<double>();
  const double turn_m = (heading(theta_m)[-1] - heading(theta_m)[0]).item<double>();
  EXPECT_GT(std::abs(turn), 0.3);
  EXPECT_NEAR(turn_m, -turn, 1e-4);
  // Mirroring twice gives the motion back.
  auto [theta_mm, gamma_mm] = mirror_motions(theta_m, gamma_m, root);
  EXPECT_LT(max_abs_diff(theta_mm, a.theta), 1e-5);
  EXPECT_LT(max_abs_diff(gamma_mm, a.gamma), 1e-5);
  EXPECT_THROW(mirror_motions(a.theta.narrow(1, 0, 22), a.gamma, root), c10::Error);
}

}  // namespace
}  // namespace motionspace
