// The procedural body's skeleton: its rest joints and bone segments.
#include "procedural_parts.h"

#include <initializer_list>
#include <utility>

namespace motionspace::procedural {

std::array<V3, kSmplJoints> rest_joints() {
  std::array<V3, kSmplJoints> J{};
  J[kPelvis] = {0.0, -0.22, 0.0};
  J[kLHip] = {0.085, -0.31, 0.0};
  J[kSpine1] = {0.0, -0.11, -0.01};
  J[kLKnee] = {0.105, -0.70, 0.01};
  J[kSpine2] = {0.0, 0.02, -0.01};
  J[kLAnkle] = {0.11, -1.10, -0.035};
  J[kSpine3] = {0.0, 0.08, 0.0};
  J[kLFoot] = {0.12, -1.165, 0.09};
  J[kNeck] = {0.0, 0.29, -0.02};
  J[kLCollar] = {0.07, 0.21, -0.01};
  J[kHead] = {0.0, 0.37, 0.02};
  J[kLShoulder] = {0.18, 0.23, -0.02};
  J[kLElbow] = {0.44, 0.22, -0.03};
  J[kLWrist] = {0.69, 0.22, -0.03};
  J[kLHand] = {0.775, 0.215, -0.03};
  for (auto [l, r] : std::initializer_list<std::pair<int, int>>{{kLHip, kRHip}, {kLKnee, kRKnee}, {kLAnkle, kRAnkle},
                                                                {kLFoot, kRFoot}, {kLCollar, kRCollar}, {kLShoulder, kRShoulder},
                                                                {kLElbow, kRElbow}, {kLWrist, kRWrist}, {kLHand, kRHand}})
    J[static_cast<size_t>(r)] = mirror(J[static_cast<size_t>(l)]);
  return J;
}

std::array<V3, kSmplJoints> bone_ends(const std::array<V3, kSmplJoints>& J) {
  std::array<V3, kSmplJoints> E{};
  E[kPelvis] = {0.0, -0.16, 0.0};
  E[kSpine1] = J[kSpine2];
  E[kSpine2] = J[kSpine3];
  E[kSpine3] = J[kNeck];
  E[kNeck] = J[kHead];
  E[kHead] = {0.0, 0.53, 0.02};
  const std::array<std::pair<int, V3>, 7> left = {{{kLHip, J[kLKnee]}, {kLKnee, J[kLAnkle]}, {kLAnkle, J[kLFoot]},
                                                   {kLFoot, V3{0.125, -1.17, 0.15}}, {kLCollar, J[kLShoulder]},
                                                   {kLShoulder, J[kLElbow]}, {kLElbow, J[kLWrist]}}};
  for (const auto& [j, e] : left) {
    E[static_cast<size_t>(j)] = e;
    E[static_cast<size_t>(j + 1)] = mirror(e);  // in SMPL order the right joint follows the left one
  }
  E[kLWrist] = J[kLHand];
  E[kRWrist] = J[kRHand];
  E[kLHand] = {0.875, 0.215, -0.03};
  E[kRHand] = mirror(E[kLHand]);
  return E;
}

}  // namespace motionspace::procedural
