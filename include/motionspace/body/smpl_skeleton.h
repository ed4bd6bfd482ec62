#pragma once
/// @file smpl_skeleton.h
/// The SMPL 24-joint skeleton, shared by every body model and by the motion representation.
/// Conventions as in SMPL: Y up, metres, the body faces +Z in the rest (T) pose, the subject's
/// left side is +X.
#include <array>
#include <string>

namespace motionspace {

constexpr int kSmplJoints = 24;

/// SMPL joint names in SMPL order.
extern const std::array<const char*, kSmplJoints> kSmplJointNames;
/// Parent of each joint (-1 for the root `pelvis`).
extern const std::array<int, kSmplJoints> kSmplParents;

/// Index of a SMPL joint by name; -1 when unknown.
int smpl_joint_index(const std::string& name);

}  // namespace motionspace
