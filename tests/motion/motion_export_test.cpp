#include "motionspace/motion/motion_export.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>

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

}  // namespace
}  // namespace motionspace
