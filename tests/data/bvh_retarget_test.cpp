#include "motionspace/data/bvh_retarget.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <functional>
#include <sstream>

#include "motionspace/body/body_model.h"
#include "motionspace/data/file_labels.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {

/// One joint of a BVH skeleton written from the body: the SMPL joint it is (−1: a joint the SMPL
/// layout lacks, e.g. CMU's LHipJoint, kept at the identity rotation and placed halfway between
/// its parent and its child) and its parent in the layout's list.
struct BvhJointSpec {
  std::string name;
  int smpl;
  int parent;
};
struct BvhLayout {
  std::vector<BvhJointSpec> joints;  ///< parents before children
  double metres_per_unit;
};

/// The Bandai Namco skeleton in centimetres; spine2 folded into the chest (the motion's spine2
/// must be the identity).
BvhLayout bandai_layout() {
  return {{{"Hips", 0, -1}, {"Spine", 3, 0}, {"Chest", 9, 1}, {"Neck", 12, 2}, {"Head", 15, 3}, {"Shoulder_L", 13, 2}, {"UpperArm_L", 16, 5},
           {"LowerArm_L", 18, 6}, {"Hand_L", 20, 7}, {"Shoulder_R", 14, 2}, {"UpperArm_R", 17, 9}, {"LowerArm_R", 19, 10}, {"Hand_R", 21, 11},
           {"UpperLeg_L", 1, 0}, {"LowerLeg_L", 4, 13}, {"Foot_L", 7, 14}, {"Toes_L", 10, 15}, {"UpperLeg_R", 2, 0}, {"LowerLeg_R", 5, 17},
           {"Foot_R", 8, 18}, {"Toes_R", 11, 19}},
          0.01};
}

/// The original CMU mocap conversion (cgspeed's "3dsMax-friendly" BVH: LHipJoint, LowerBack,
/// Neck1, …) in CMU's unit of 1/0.45 inch.
BvhLayout cmu_layout() {
  return {{{"Hips", 0, -1}, {"LHipJoint", -1, 0}, {"LeftUpLeg", 1, 1}, {"LeftLeg", 4, 2}, {"LeftFoot", 7, 3}, {"LeftToeBase", 10, 4},
           {"RHipJoint", -1, 0}, {"RightUpLeg", 2, 6}, {"RightLeg", 5, 7}, {"RightFoot", 8, 8}, {"RightToeBase", 11, 9},
           {"LowerBack", 3, 0}, {"Spine", 6, 11}, {"Spine1", 9, 12}, {"Neck", 12, 13}, {"Neck1", -1, 14}, {"Head", 15, 15},
           {"LeftShoulder", 13, 13}, {"LeftArm", 16, 17}, {"LeftForeArm", 18, 18}, {"LeftHand", 20, 19},
           {"RightShoulder", 14, 13}, {"RightArm", 17, 21}, {"RightForeArm", 19, 22}, {"RightHand", 21, 23}},
          0.0254 / 0.45};
}

/// Writes a synthetic motion of the body as a BVH file of `layout`, Euler "Xrotation Yrotation
/// Zrotation" channels (R = Rx·Ry·Rz).
std::string motion_to_bvh(BodyModelImpl& body, const RawMotion& m, const BvhLayout& layout = bandai_layout()) {
  const auto& joints = layout.joints;
  const int K = static_cast<int>(joints.size());
  torch::NoGradGuard no_grad;
  auto Jr = body.rest_joints(m.betas.unsqueeze(0))[0].to(torch::kDouble) / layout.metres_per_unit;  // file units
  std::vector<torch::Tensor> rest(static_cast<size_t>(K));
  for (int k = 0; k < K; ++k) {
    const auto& spec = joints[static_cast<size_t>(k)];
    if (spec.smpl >= 0) {
      rest[static_cast<size_t>(k)] = Jr[spec.smpl];
      continue;
    }
    const auto child = std::find_if(joints.begin(), joints.end(), [k](const BvhJointSpec& c) { return c.parent == k; });
    rest[static_cast<size_t>(k)] = 0.5 * (rest[static_cast<size_t>(spec.parent)] + Jr[child->smpl]);
  }
  std::ostringstream o;
  o.precision(10);
  o << "HIERARCHY\n";
  std::vector<int> order;  // the hierarchy's order, which the MOTION channels follow
  std::function<void(int, int)> emit = [&](int k, int depth) {
    order.push_back(k);
    const auto& spec = joints[static_cast<size_t>(k)];
    std::string ind(static_cast<size_t>(depth), ' ');
    o << ind << (k == 0 ? "ROOT " : "JOINT ") << spec.name << "\n" << ind << "{\n";
    auto off = k == 0 ? torch::zeros({3}, torch::kDouble) : rest[static_cast<size_t>(k)] - rest[static_cast<size_t>(spec.parent)];
    o << ind << " OFFSET " << off[0].item<double>() << " " << off[1].item<double>() << " " << off[2].item<double>() << "\n";
    o << ind << (k == 0 ? " CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n" : " CHANNELS 3 Xrotation Yrotation Zrotation\n");
    bool child = false;
    for (int c = 1; c < K; ++c)
      if (joints[static_cast<size_t>(c)].parent == k) {
        emit(c, depth + 1);
        child = true;
      }
    if (!child) o << ind << " End Site\n" << ind << " {\n" << ind << "  OFFSET 0 " << 0.05 / layout.metres_per_unit << " 0\n" << ind << " }\n";
    o << ind << "}\n";
  };
  emit(0, 0);
  const int64_t T = m.num_frames();
  auto R = axis_angle_to_matrix(m.poses).to(torch::kDouble);  // [T,24,3,3]
  auto pelvis = (m.trans.to(torch::kDouble) / layout.metres_per_unit + Jr[0]);
  o << "MOTION\nFrames: " << T << "\nFrame Time: " << 1.0 / m.fps << "\n";
  for (int64_t t = 0; t < T; ++t) {
    o << pelvis[t][0].item<double>() << " " << pelvis[t][1].item<double>() << " " << pelvis[t][2].item<double>();
    for (int k : order) {
      const auto& spec = joints[static_cast<size_t>(k)];
      if (spec.smpl < 0) {
        o << " 0 0 0";
        continue;
      }
      auto r = R[t][spec.smpl];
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

TEST(BvhRetarget, CmuMocapInItsOwnUnitImportsAtHumanSize) {
  auto& body = *test::procedural_body();
  auto m = synthetic_walk(5);
  auto bvh = parse_bvh(motion_to_bvh(body, m, cmu_layout()), "01_01.bvh");
  auto map = detect_skeleton_map(bvh);
  EXPECT_EQ(map.name, "cmu");
  EXPECT_EQ(map.num_mapped(), 22);
  const double cmu_unit = 0.0254 / 0.45;
  EXPECT_DOUBLE_EQ(detect_bvh_scale(bvh), cmu_unit);  // inches would make the skeleton 0.45× a human
  EXPECT_EQ(bvh_unit_name(cmu_unit), "CMU unit (1/0.45 in)");
  auto r = retarget_bvh(bvh, body, map);
  EXPECT_DOUBLE_EQ(r.scale, cmu_unit);
  EXPECT_NE(r.brief_report().find("CMU unit"), std::string::npos) << r.brief_report();
  for (int j = 0; j < 22; ++j) EXPECT_LT(r.joint_mean_mm[static_cast<size_t>(j)], 20.0) << kSmplJointNames[static_cast<size_t>(j)] << ": " << r.brief_report();
  // An explicit scale still overrides the detection (here the old, wrong guess: inches).
  RetargetOptions inches;
  inches.scale = 0.0254;
  auto wrong = retarget_bvh(bvh, body, map, inches);
  EXPECT_DOUBLE_EQ(wrong.scale, 0.0254);
  EXPECT_GT(wrong.mean_mm, 2 * r.mean_mm) << wrong.brief_report();
  // The same skeleton written in every unit is read back in that unit.
  for (const auto& unit : bvh_units()) {
    BvhLayout layout = cmu_layout();
    layout.metres_per_unit = unit.metres;
    EXPECT_DOUBLE_EQ(detect_bvh_scale(parse_bvh(motion_to_bvh(body, m, layout), "u.bvh")), unit.metres) << unit.name;
  }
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
