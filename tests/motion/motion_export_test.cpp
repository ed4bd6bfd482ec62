#include "motionspace/motion/motion_export.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/data/bvh_retarget.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/npz.h"
#include "test_util.h"

namespace motionspace {
namespace {

AnchoredMotion one_walk() {
  SyntheticOptions o;
  o.count = 1;
  o.actions = {"walk"};
  AnchoringOptions ao;
  ao.num_anchors = 40;
  return anchor_dataset(synthesize_locomotion(*test::procedural_body(), o), *test::procedural_body(), ao).get(0);
}

TEST(MotionExport, AmassStyleNpz) {
  const auto dir = test::temp_dir("amass");
  auto m = one_walk();
  write_amass_npz(dir + "/m.npz", m, 60.0);
  auto f = NpzFile::load(dir + "/m.npz");
  const int64_t T = static_cast<int64_t>(std::floor(m.duration() * 60.0 + 1e-3)) + 1;
  EXPECT_EQ(f.tensor("poses").sizes(), (std::vector<int64_t>{T, 72}));
  EXPECT_EQ(f.tensor("trans").sizes(), (std::vector<int64_t>{T, 3}));
  EXPECT_EQ(f.scalar("mocap_framerate"), 60.0);
  EXPECT_EQ(f.string("gender"), "neutral");
  EXPECT_TRUE(torch::allclose(f.tensor("anchor_tau").to(torch::kFloat), m.tau));
  // The first played frame is the first anchor.
  auto R0 = axis_angle_to_matrix(f.tensor("poses")[0].view({24, 3}).to(torch::kFloat));
  EXPECT_LT(test::max_abs_diff(R0, rotation_6d_to_matrix(m.theta[0])), 1e-4);
}

TEST(MotionExport, GlbLoadsBackAsASkinnedAnimation) {
  const auto dir = test::temp_dir("glb");
  auto m = one_walk();
  auto& body = test::procedural_body();
  write_glb(dir + "/m.glb", *body, m, "walk");
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, dir + "/m.glb")) << err;
  EXPECT_TRUE(err.empty()) << err;
  ASSERT_EQ(model.skins.size(), 1u);
  EXPECT_EQ(model.skins[0].joints.size(), 24u);
  ASSERT_EQ(model.animations.size(), 1u);
  EXPECT_EQ(model.animations[0].channels.size(), 25u);  // 24 rotations + root translation
  const auto& times = model.accessors[static_cast<size_t>(model.animations[0].samplers[0].input)];
  EXPECT_EQ(times.count, 40u);
  EXPECT_NEAR(times.maxValues[0], m.duration(), 1e-5);  // plays at the decoded timestamps
  const auto& prim = model.meshes[0].primitives[0];
  EXPECT_EQ(model.accessors[static_cast<size_t>(prim.attributes.at("POSITION"))].count, static_cast<size_t>(body->num_vertices()));
  EXPECT_EQ(model.accessors[static_cast<size_t>(prim.indices)].count, static_cast<size_t>(body->faces().numel()));
}

/// A played-back walk on a shaped body, turned so that its heading covers every angle, and posed
/// far from the rest pose (a spin about Y of up to 2π over the motion, large arm rotations).
RawMotion turning_walk() {
  auto walk = playback(one_walk(), 30.0);
  const int64_t T = walk.num_frames();
  auto spin = torch::linspace(0, 2 * M_PI, T).unsqueeze(1) * torch::tensor({{0.0, 1.0, 0.0}});
  auto R = axis_angle_to_matrix(walk.poses);
  R.select(1, 0).copy_(torch::matmul(axis_angle_to_matrix(spin), R.select(1, 0)));
  R.select(1, 16).copy_(torch::matmul(axis_angle_to_matrix(torch::tensor({0.3, 0.2, 1.4}).expand({T, 3})), R.select(1, 16)));
  walk.poses = matrix_to_axis_angle(R);
  walk.betas = torch::tensor({1.5, -1.0, 0.5, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0});
  return walk;
}

TEST(MotionExport, BvhJointsMatchTheBodyWithinAMillimetre) {
  auto& body = *test::procedural_body();
  const auto motion = turning_walk();
  const int64_t T = motion.num_frames();
  auto betas = motion.betas.narrow(0, 0, std::min<int64_t>(10, body.num_betas())).unsqueeze(0).expand({T, -1});
  auto ours = body.posed_joints(betas, axis_angle_to_matrix(motion.poses), motion.trans);  // [T,24,3]
  for (const std::string unit : {"m", "cm"}) {
    BvhExportOptions o;
    o.unit = unit;
    const auto dir = test::temp_dir("bvh_" + unit);
    write_bvh(dir + "/walk.bvh", body, motion, o);
    const auto bvh = load_bvh(dir + "/walk.bvh");
    EXPECT_EQ(bvh.num_frames, T);
    EXPECT_NEAR(bvh.fps(), 30.0, 1e-6);
    ASSERT_EQ(bvh.joint_names().size(), 24u);
    EXPECT_EQ(bvh.joints.size(), 24u + 5u);  // End Sites beyond the head, both hands and both feet
    const auto fk = bvh_forward_kinematics(bvh, unit == "cm" ? 0.01 : 1.0);
    double worst = 0;
    for (int j = 0; j < kSmplJoints; ++j) {
      const int k = bvh.find(kSmplJointNames[static_cast<size_t>(j)]);
      ASSERT_GE(k, 0) << kSmplJointNames[static_cast<size_t>(j)];
      worst = std::max(worst, test::max_abs_diff(fk.positions.select(1, k), ours.select(1, j)));
    }
    EXPECT_LT(worst, 1e-3) << unit;
  }
  // Z and Y angles are unwrapped: the root turns through 360° without a jump between frames.
  const auto bvh = motion_to_bvh(body, motion);
  double largest_step = 0;
  for (int64_t t = 1; t < T; ++t)
    for (int c = 3; c < bvh.num_channels; ++c)
      largest_step = std::max(largest_step, std::abs(bvh.frames[static_cast<size_t>(t * bvh.num_channels + c)] -
                                                     bvh.frames[static_cast<size_t>((t - 1) * bvh.num_channels + c)]));
  EXPECT_LT(largest_step, 90.0);
  BvhExportOptions bad;
  bad.unit = "inch";
  EXPECT_THROW(motion_to_bvh(body, motion, bad), std::invalid_argument);
}

TEST(MotionExport, WriteMotionsAddsBvhWhenAsked) {
  const auto dir = test::temp_dir("write_bvh");
  auto m = one_walk();
  MotionOutputOptions o;
  o.glb = false;
  o.bvh = true;
  o.bvh_format.unit = "cm";
  const auto wrote = write_motions(dir, "sample", {m.theta.unsqueeze(0), m.gamma.unsqueeze(0), m.tau.unsqueeze(0)}, m.betas.unsqueeze(0), {},
                                   *test::procedural_body(), o);
  ASSERT_EQ(wrote, (std::vector<std::string>{dir + "/sample_000.npz", dir + "/sample_000.bvh"}));
  const auto bvh = load_bvh(dir + "/sample_000.bvh");
  EXPECT_EQ(bvh.num_frames, playback(m, 30.0).num_frames());
  EXPECT_GT(detect_bvh_scale(bvh), 0.009);  // centimetres
  EXPECT_LT(detect_bvh_scale(bvh), 0.011);
}

}  // namespace
}  // namespace motionspace
