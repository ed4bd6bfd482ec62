#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "motionspace/data/bvh_retarget.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/bvh.h"
#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {

// Root with 6 channels (position first, then Z X Y rotation), a child with rotations in X Y Z
// order and a position channel, an End Site.
const char* kTwoJoints = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 99 0
    CHANNELS 4 Xrotation Yposition Yrotation Zrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 0 0 0 0 10 0 0
4 5
6 90 0 0 0 20 0 90
)";

TEST(Bvh, ParsesHierarchyChannelsAndFrames) {
  auto bvh = parse_bvh(kTwoJoints, "two.bvh");
  ASSERT_EQ(bvh.joints.size(), 3u);
  EXPECT_EQ(bvh.joints[0].name, "Hips");
  EXPECT_EQ(bvh.joints[1].name, "Spine");
  EXPECT_TRUE(bvh.joints[2].end_site);
  EXPECT_EQ(bvh.joints[2].name, "Spine_end");
  EXPECT_EQ(bvh.joints[2].parent, 1);
  EXPECT_EQ(bvh.num_channels, 10);
  EXPECT_EQ(bvh.joints[1].first_channel, 6);
  ASSERT_EQ(bvh.joints[1].channels.size(), 4u);
  EXPECT_EQ(bvh.joints[1].channels[1], BvhChannel::kYposition);
  EXPECT_EQ(bvh.num_frames, 2);
  EXPECT_NEAR(bvh.fps(), 25.0, 1e-9);
  EXPECT_DOUBLE_EQ(bvh.frames[10], 4.0);  // numbers may wrap over lines
  EXPECT_EQ(bvh.find("Spine"), 1);
  EXPECT_EQ(bvh.find("Spine_end"), -1);  // End Sites are not joints
}

TEST(Bvh, ForwardKinematicsFollowsChannelOrderAndPositionChannels) {
  auto bvh = parse_bvh(kTwoJoints, "two.bvh");
  auto kin = bvh_forward_kinematics(bvh, 0.01);
  // Frame 0: root at (1,2,3) cm, no rotation; Spine's Yposition channel (10) replaces its OFFSET y.
  auto p0 = kin.positions[0];
  EXPECT_NEAR(p0[0][0].item<double>(), 0.01, 1e-6);
  EXPECT_NEAR(p0[1][1].item<double>(), 0.02 + 0.10, 1e-6);
  EXPECT_NEAR(p0[2][1].item<double>(), 0.02 + 0.10 + 0.05, 1e-6);
  // Frame 1: root Zrotation 90°, so the spine offset (0,20,0) cm turns to (−20,0,0) cm; the spine's
  // own rotation Rx(0)·Ry(0)·Rz(90°) makes its global rotation Rz(180°), which turns its End Site
  // offset (0,5,0) to (0,−5,0).
  auto p1 = kin.positions[1];
  EXPECT_NEAR(p1[1][0].item<double>(), 0.04 - 0.20, 1e-6);
  EXPECT_NEAR(p1[1][1].item<double>(), 0.05, 1e-6);
  EXPECT_NEAR(p1[2][0].item<double>(), 0.04 - 0.20, 1e-6);
  EXPECT_NEAR(p1[2][1].item<double>(), 0.05 - 0.05, 1e-6);
  // The composition order matters: R = Rz·Rx·Ry for the root's "Zrotation Xrotation Yrotation".
  const char* order = R"(HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  End Site
  {
    OFFSET 0 0 1
  }
}
MOTION
Frames: 1
Frame Time: 0.1
30 40 50
)";
  auto k2 = bvh_forward_kinematics(parse_bvh(order), 1.0);
  const double d = M_PI / 180.0;
  auto Rz = axis_angle_to_matrix(torch::tensor({0.0f, 0.0f, static_cast<float>(30 * d)}));
  auto Rx = axis_angle_to_matrix(torch::tensor({static_cast<float>(40 * d), 0.0f, 0.0f}));
  auto Ry = axis_angle_to_matrix(torch::tensor({0.0f, static_cast<float>(50 * d), 0.0f}));
  auto expected = torch::matmul(torch::matmul(torch::matmul(Rz, Rx), Ry), torch::tensor({0.0f, 0.0f, 1.0f}));
  EXPECT_LT(test::max_abs_diff(k2.positions[0][1], expected), 1e-6);
  // Z up: the end site straight above the root in a Z-up file points along +Y after conversion.
  const char* zup = R"(HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 3 Xposition Yposition Zposition
  End Site
  {
    OFFSET 0 0 1
  }
}
MOTION
Frames: 1
Frame Time: 0.1
0 0 0
)";
  auto k3 = bvh_forward_kinematics(parse_bvh(zup), 1.0, "z");
  EXPECT_LT(test::max_abs_diff(k3.positions[0][1], torch::tensor({0.0f, 1.0f, 0.0f})), 1e-6);
}

TEST(Bvh, WrittenTextParsesBackToTheSameFile) {
  const auto bvh = parse_bvh(kTwoJoints, "two.bvh");
  const auto again = parse_bvh(format_bvh(bvh), "again.bvh");
  ASSERT_EQ(again.joints.size(), bvh.joints.size());
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    EXPECT_EQ(again.joints[j].name, bvh.joints[j].name);
    EXPECT_EQ(again.joints[j].parent, bvh.joints[j].parent);
    EXPECT_EQ(again.joints[j].end_site, bvh.joints[j].end_site);
    EXPECT_EQ(again.joints[j].channels, bvh.joints[j].channels);
    EXPECT_EQ(again.joints[j].offset, bvh.joints[j].offset);
  }
  EXPECT_EQ(again.num_frames, bvh.num_frames);
  EXPECT_NEAR(again.frame_time, bvh.frame_time, 1e-12);
  EXPECT_EQ(again.frames, bvh.frames);
  // Two siblings: the second child of the root after the first child's subtree.
  auto siblings = bvh;
  BvhJoint arm;
  arm.name = "Arm";
  arm.parent = 0;
  arm.offset = {10, 0, 0};
  arm.channels = {BvhChannel::kYrotation};
  arm.first_channel = 10;
  siblings.joints.push_back(arm);
  siblings.num_channels = 11;
  siblings.frames = {1, 2, 3, 0, 0, 0, 0, 10, 0, 0, 45.25, 4, 5, 6, 90, 0, 0, 0, 20, 0, 90, -7.5};
  const auto text = format_bvh(siblings);
  const auto parsed = parse_bvh(text, "siblings.bvh");
  ASSERT_EQ(parsed.joint_names(), (std::vector<std::string>{"Hips", "Spine", "Arm"}));
  EXPECT_EQ(parsed.joints[3].parent, 0);
  EXPECT_EQ(parsed.frames, siblings.frames);
}

TEST(Bvh, WriterRefusesFilesItCannotWriteFaithfully) {
  auto bvh = parse_bvh(kTwoJoints, "two.bvh");
  auto short_frames = bvh;
  short_frames.frames.pop_back();
  EXPECT_THROW(format_bvh(short_frames), std::invalid_argument);
  auto nan = bvh;
  nan.frames[3] = std::nan("");
  EXPECT_THROW(format_bvh(nan), std::invalid_argument);
  auto later_parent = bvh;
  later_parent.joints[1].parent = 2;
  EXPECT_THROW(format_bvh(later_parent), std::invalid_argument);
}

TEST(Bvh, DetectsUnitsFromSkeletonHeight) {
  auto make = [](double height) {
    return "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site\n {\n  OFFSET 0 " +
           std::to_string(height) + " 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.0333\n0 0 0\n";
  };
  EXPECT_DOUBLE_EQ(detect_bvh_scale(parse_bvh(make(1.6))), 1.0);
  EXPECT_DOUBLE_EQ(detect_bvh_scale(parse_bvh(make(63.0))), 0.0254);
  EXPECT_DOUBLE_EQ(detect_bvh_scale(parse_bvh(make(160.0))), 0.01);
  EXPECT_DOUBLE_EQ(detect_bvh_scale(parse_bvh(make(1600.0))), 0.001);
}

TEST(Bvh, MalformedInputGivesParseErrorWithLine) {
  struct Case {
    std::string text, expect;
    int line;
  };
  const std::string head = "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\n";  // lines 1–6
  const std::vector<Case> cases = {
      {"", "expected HIERARCHY", 1},
      {"HIERARCHY\nROOT A\n{\nOFFSET 0 0\nCHANNELS", "expected a number", 5},
      {"HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Wrotation Zposition\n}\n", "channel name", 5},
      {"HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 2 Xposition Xposition\n}\n", "listed twice", 5},
      {"HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 9 Xposition\n}\n", "channel count", 5},
      {head + "MOTION\nFrames: -3\nFrame Time: 0.1\n", "frame count", 8},
      {head + "MOTION\nFrames: 1\nFrame Time: 0\n0 0 0\n", "Frame Time", 9},
      {head + "MOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0\n1 2\n", "the file ends in frame 2", 11},
      {head + "MOTION\nFrames: 1\nFrame Time: 0.1\n0 nan 0\n", "finite", 10},
      {head + "MOTION\nFrames: 1\nFrame Time: 0.1\n0 1.2.3 0\n", "expected a number", 10},
      {head + "MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 7\n", "unexpected data", 10},
      {head + "MOTION\nFrames: 100000000\nFrame Time: 0.1\n0 0 0\n", "too short", 9},
      {"HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\nJOINT B\n{\nOFFSET 0 1 0\nCHANNELS 0\n"
       "End Site\n{\nOFFSET 0 1 0\nJOINT C\n",
       "expected '}'", 13},
      {"HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\nJOINT B\n{\nOFFSET 0 1 0\nCHANNELS 0\n", "unexpected end", 10},
      {"HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n", "no channels", 9},
  };
  for (const auto& c : cases) {
    try {
      parse_bvh(c.text, "bad.bvh");
      ADD_FAILURE() << "no error for:\n" << c.text;
    } catch (const ParseError& e) {
      EXPECT_EQ(e.file(), "bad.bvh");
      EXPECT_NE(std::string(e.what()).find(c.expect), std::string::npos) << e.what();
      EXPECT_EQ(e.position(), "line " + std::to_string(c.line)) << e.what();
    }
  }
  EXPECT_THROW(load_bvh("/nonexistent/file.bvh"), ParseError);
}

TEST(Bvh, DeepHierarchiesDoNotOverflowTheStack) {
  std::string text = "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n";
  const int depth = 5000;
  for (int i = 1; i < depth; ++i) text += "JOINT J" + std::to_string(i) + "\n{\nOFFSET 0 0.01 0\nCHANNELS 1 Xrotation\n";
  for (int i = 0; i < depth; ++i) text += "}\n";
  text += "MOTION\nFrames: 1\nFrame Time: 0.1\n";
  for (int i = 0; i < depth; ++i) text += "0 ";
  auto bvh = parse_bvh(text);
  EXPECT_EQ(bvh.joints.size(), static_cast<size_t>(depth));
  EXPECT_EQ(bvh.joints.back().parent, depth - 2);
}

TEST(Bvh, SharedBandaiFilesParse) {
  const auto dir = test::shared_data("bandai-locomotion");
  if (dir.empty()) GTEST_SKIP() << "../shared/data/bandai-locomotion not found (set MOTIONSPACE_SHARED_DATA): skipping";
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".bvh") continue;
    auto bvh = load_bvh(e.path().string());
    EXPECT_EQ(bvh.joint_names().size(), 22u) << e.path();
    EXPECT_NEAR(bvh.fps(), 30.0, 0.01) << e.path();
    EXPECT_EQ(detect_skeleton_map(bvh).name, "bandai");
    EXPECT_DOUBLE_EQ(detect_bvh_scale(bvh), 0.01) << e.path();
    ++files;
  }
  EXPECT_EQ(files, 168);
}

}  // namespace
}  // namespace motionspace
