#include "motionspace/data/bvh_retarget.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "motionspace/body/body_model.h"
#include "motionspace/data/file_labels.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/rotation.h"
#include "test_util.h"

namespace motionspace {
namespace {

/// Writes a synthetic motion of the body as a BVH file with the Bandai joint names, in
/// centimetres, Euler "Xrotation Yrotation Zrotation" channels (R = Rx·Ry·Rz), spine2 folded
/// into the chest (the motion's spine2 must be the identity).
std::string motion_to_bvh(BodyModelImpl& body, const RawMotion& m) {
  const int smpl[] = {0, 3, 9, 12, 15, 13, 16, 18, 20, 14, 17, 19, 21, 1, 4, 7, 10, 2, 5, 8, 11};
  const char* names[] = {"Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L", "Shoulder_R", "UpperArm_R",
                         "LowerArm_R", "Hand_R", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R"};
  auto parent_of = [](int j) { return j == 9 ? 3 : kSmplParents[static_cast<size_t>(j)]; };
  torch::NoGradGuard no_grad;
  auto Jr = body.rest_joints(m.betas.unsqueeze(0))[0] * 100.0;  // cm
  std::ostringstream o;
  o << "HIERARCHY\n";
  // Children lists in the order above; emit recursively with an explicit depth.
  std::function<void(int, int)> emit = [&](int k, int depth) {
    const int j = smpl[k];
    std::string ind(static_cast<size_t>(depth), ' ');
    o << ind << (k == 0 ? "ROOT " : "JOINT ") << names[k] << "\n" << ind << "{\n";
    auto off = k == 0 ? torch::zeros({3}) : Jr[j] - Jr[parent_of(j)];
    o << ind << " OFFSET " << off[0].item<double>() << " " << off[1].item<double>() << " " << off[2].item<double>() << "\n";
    o << ind << (k == 0 ? " CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n" : " CHANNELS 3 Xrotation Yrotation Zrotation\n");
    bool child = false;
    for (int c = 1; c < 21; ++c)
      if (parent_of(smpl[c]) == j) {
        emit(c, depth + 1);
        child = true;
      }
    if (!child) o << ind << " End Site\n" << ind << " {\n" << ind << "  OFFSET 0 5 0\n" << ind << " }\n";
    o << ind << "}\n";
  };
  emit(0, 0);
  const int64_t T = m.num_frames();
  auto R = axis_angle_to_matrix(m.poses).to(torch::kDouble);  // [T,24,3,3]
  auto pelvis = (m.trans + Jr[0] / 100.0) * 100.0;
  o << "MOTION\nFrames: " << T << "\nFrame Time: " << 1.0 / m.fps << "\n";
  o.precision(10);
  for (int64_t t = 0; t < T; ++t) {
    o << pelvis[t][0].item<double>() << " " << pelvis[t][1].item<double>() << " " << pelvis[t][2].item<double>();
    for (int k = 0; k < 21; ++k) {
      auto r = R[t][smpl[k]];
      const double b = std::asin(std::clamp(r[0][2].item<double>(), -1.0, 1.0));
      const double a = std::atan2(-r[1][2].item<double>(), r[2][2].item<double>());
      const double c = std::atan2(-r[0][1].item<double>(), r[0][0].item<double>());
      o << " " << a * 180 / M_PI << " " << b * 180 / M_PI << " " << c * 180 / M_PI;
    }
    o << "\n";
  }
  return o.str();
}

RawMotion synthetic_walk(uint64_t seed) {
  SyntheticOptions so;
  so.count = 1;
  so.seed = seed;
  so.actions = {"walk"};
  auto m = synthesize_locomotion(*test::procedural_body(), so).motions[0];
  m.poses = m.poses.clone();
  m.poses.select(1, 6).zero_();  // spine2: the Bandai skeleton has no joint for it
  return m;
}

TEST(BvhRetarget, RecoversAKnownMotionOfTheBody) {
  auto m = synthetic_walk(3);
  auto bvh = parse_bvh(motion_to_bvh(*test::procedural_body(), m), "dataset-2_walk_normal_001.bvh");
  auto map = detect_skeleton_map(bvh);
  EXPECT_EQ(map.name, "bandai");
  EXPECT_EQ(map.num_mapped(), 21);
  auto r = retarget_bvh(bvh, *test::procedural_body(), map);
  EXPECT_DOUBLE_EQ(r.scale, 0.01);  // detected from the skeleton height
  EXPECT_LT(r.mean_mm, 5.0) << r.brief_report();
  EXPECT_LT(r.mean_mm, r.init_mean_mm);
  EXPECT_EQ(r.motion.label, "walk");
  EXPECT_EQ(r.motion.num_frames(), m.num_frames());
  // The fitted motion, played through the body, puts the joints where the original did.
  torch::NoGradGuard no_grad;
  auto& body = *test::procedural_body();
  auto J0 = body.posed_joints(m.betas.unsqueeze(0).expand({m.num_frames(), -1}), axis_angle_to_matrix(m.poses), m.trans);
  auto J1 = body.posed_joints(r.motion.betas.unsqueeze(0).expand({m.num_frames(), -1}), axis_angle_to_matrix(r.motion.poses), r.motion.trans);
  auto used = torch::tensor({0, 1, 2, 3, 4, 5, 7, 8, 9, 12, 15, 16, 17, 18, 19, 20, 21});
  EXPECT_LT((J0.index_select(1, used) - J1.index_select(1, used)).norm(2, -1).mean().item<double>() * 1000, 5.0);
  // Batched fitting gives every file the result it gets alone.
  auto m2 = synthetic_walk(4);
  auto bvh2 = parse_bvh(motion_to_bvh(body, m2), "b.bvh");
  auto both = retarget_bvh(std::vector<const BvhFile*>{&bvh, &bvh2}, body, map);
  ASSERT_EQ(both.size(), 2u);
  EXPECT_NEAR(both[0].mean_mm, r.mean_mm, 0.3);
  EXPECT_LT(both[1].mean_mm, 5.0);
  // Resampling on import.
  RetargetOptions o;
  o.fps = 60;
  o.iterations = 20;
  auto r60 = retarget_bvh(bvh, body, map, o);
  EXPECT_DOUBLE_EQ(r60.motion.fps, 60.0);
  EXPECT_NEAR(r60.motion.duration(), m.duration(), 1.5 / 60);  // the BVH text rounds the frame time
}

TEST(BvhRetarget, SkeletonMapsAreDetectedFromJointNames) {
  auto names_to_bvh = [](const std::vector<std::string>& names) {
    std::string s = "HIERARCHY\nROOT " + names[0] + "\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n";
    for (size_t i = 1; i < names.size(); ++i) s += "JOINT " + names[i] + "\n{\nOFFSET 0 1 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n";
    for (size_t i = 0; i < names.size(); ++i) s += "}\n";
    s += "MOTION\nFrames: 1\nFrame Time: 0.1\n";
    for (size_t i = 0; i < names.size() * 3; ++i) s += "0 ";
    return parse_bvh(s, "names.bvh");
  };
  auto cmu = names_to_bvh({"Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RHipJoint", "RightUpLeg", "RightLeg",
                           "RightFoot", "RightToeBase", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head", "LeftShoulder",
                           "LeftArm", "LeftForeArm", "LeftHand", "RightShoulder", "RightArm", "RightForeArm", "RightHand"});
  auto m = detect_skeleton_map(cmu);
  EXPECT_EQ(m.name, "cmu");
  EXPECT_EQ(m.bvh_joint[13], "LeftShoulder");  // collar when LeftArm exists
  EXPECT_EQ(m.bvh_joint[16], "LeftArm");
  auto cmu2 = names_to_bvh({"Hips", "LeftHip", "LeftKnee", "LeftAnkle", "LeftToe", "RightHip", "RightKnee", "RightAnkle", "RightToe", "Chest",
                            "LeftCollar", "LeftShoulder", "LeftElbow", "LeftWrist", "RightCollar", "RightShoulder", "RightElbow",
                            "RightWrist", "Neck", "Head"});
  auto m2 = detect_skeleton_map(cmu2);
  EXPECT_EQ(m2.name, "cmu");
  EXPECT_EQ(m2.bvh_joint[13], "LeftCollar");
  EXPECT_EQ(m2.bvh_joint[16], "LeftShoulder");
  EXPECT_EQ(m2.bvh_joint[4], "LeftKnee");
  auto mixamo = names_to_bvh({"mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2", "mixamorig:Neck", "mixamorig:Head",
                              "mixamorig:LeftShoulder", "mixamorig:LeftArm", "mixamorig:LeftForeArm", "mixamorig:LeftHand",
                              "mixamorig:RightShoulder", "mixamorig:RightArm", "mixamorig:RightForeArm", "mixamorig:RightHand",
                              "mixamorig:LeftUpLeg", "mixamorig:LeftLeg", "mixamorig:LeftFoot", "mixamorig:LeftToeBase",
                              "mixamorig:RightUpLeg", "mixamorig:RightLeg", "mixamorig:RightFoot", "mixamorig:RightToeBase"});
  auto m3 = detect_skeleton_map(mixamo);
  EXPECT_EQ(m3.name, "mixamo");
  EXPECT_EQ(m3.num_mapped(), 22);
  EXPECT_EQ(m3.bvh_joint[0], "mixamorig:Hips");
  // Unknown skeleton: the error lists the file's joints and suggests --map.
  try {
    detect_skeleton_map(names_to_bvh({"root", "a", "b"}));
    ADD_FAILURE() << "no error";
  } catch (const ParseError& e) {
    EXPECT_NE(std::string(e.what()).find("--map"), std::string::npos);
    EXPECT_EQ(e.file(), "names.bvh");
  }
  // A JSON map; unknown SMPL names are rejected.
  const auto dir = test::temp_dir("map");
  std::ofstream(dir + "/good.json") << R"({"pelvis": "root", "left_hip": ["lh", "LeftHip"]})";
  auto jm = SkeletonMap::from_json(dir + "/good.json");
  EXPECT_EQ(jm.bvh_joint[0], "root");
  EXPECT_EQ(jm.bvh_joint[1], "lh");
  std::ofstream(dir + "/bad.json") << R"({"pelvis": "root", "left_hipp": "x"})";
  try {
    SkeletonMap::from_json(dir + "/bad.json");
    ADD_FAILURE() << "no error";
  } catch (const ParseError& e) {
    EXPECT_EQ(e.position(), "left_hipp");
  }
}

TEST(FileLabels, BandaiAndGenericNames) {
  auto a = labels_from_file_name("/x/dataset-2_walk-turn-left_elderly_004.bvh");
  EXPECT_EQ(a.label, "walk-turn-left");
  EXPECT_EQ(a.style, "elderly");
  EXPECT_EQ(a.take, "004");
  EXPECT_EQ(labels_from_file_name("walk_03.bvh").label, "walk");
  auto c = labels_from_file_name("CMU/01/01_01_poses.npz");
  EXPECT_EQ(c.label, "");
  EXPECT_EQ(c.take, "01_01");
  EXPECT_EQ(labels_from_file_name("jog.bvh").label, "jog");
}

}  // namespace
}  // namespace motionspace
