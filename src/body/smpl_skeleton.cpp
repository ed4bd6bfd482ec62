#include "motionspace/body/smpl_skeleton.h"

namespace motionspace {

const std::array<const char*, kSmplJoints> kSmplJointNames = {
    "pelvis",     "left_hip",       "right_hip",      "spine1",     "left_knee",   "right_knee",
    "spine2",     "left_ankle",     "right_ankle",    "spine3",     "left_foot",   "right_foot",
    "neck",       "left_collar",    "right_collar",   "head",       "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow",    "left_wrist",     "right_wrist", "left_hand",  "right_hand"};

const std::array<int, kSmplJoints> kSmplParents = {-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8,
                                                   9,  9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21};

int smpl_joint_index(const std::string& name) {
  for (int j = 0; j < kSmplJoints; ++j)
    if (name == kSmplJointNames[static_cast<size_t>(j)]) return j;
  return -1;
}

}  // namespace motionspace
