#pragma once
/// @file rotation.h
/// Batched, differentiable rotation conversions. Every function takes any leading batch shape
/// `[...]`; all are plain tensor code that runs on the device of its input.
///
/// Conventions: rotation matrices act on column vectors (x' = R x); quaternions are (w, x, y, z);
/// axis-angle is the rotation vector θ·axis (SMPL/AMASS `poses`); the continuous 6D representation
/// (Zhou et al., CVPR 2019, used for Θ in Section 3.1 of the paper) is the first two *columns* of R,
/// stored [R00, R10, R20, R01, R11, R21].
#include <torch/types.h>

namespace motionspace {

/// Rodrigues' formula. @param[in] axis_angle [...,3] @return [...,3,3]
torch::Tensor axis_angle_to_matrix(const torch::Tensor& axis_angle);
/// Via the quaternion, stable at 0 and near π. @param[in] R [...,3,3] @return [...,3] with angle in [0, π]
torch::Tensor matrix_to_axis_angle(const torch::Tensor& R);
/// @param[in] axis_angle [...,3] @return unit quaternions [...,4] (w ≥ 0)
torch::Tensor axis_angle_to_quaternion(const torch::Tensor& axis_angle);
/// @param[in] q [...,4] (need not be unit) @return [...,3] with angle in [0, π]
torch::Tensor quaternion_to_axis_angle(const torch::Tensor& q);
/// @param[in] q [...,4] (normalised inside) @return [...,3,3]
torch::Tensor quaternion_to_matrix(const torch::Tensor& q);
/// Branch-free Shepperd method (best-conditioned of four candidates). @param[in] R [...,3,3] @return [...,4], w ≥ 0
torch::Tensor matrix_to_quaternion(const torch::Tensor& R);
/// @param[in] R [...,3,3] @return [...,6] first two columns
torch::Tensor matrix_to_rotation_6d(const torch::Tensor& R);
/// Gram–Schmidt on the two columns, third = cross product. @param[in] d6 [...,6] @return [...,3,3]
torch::Tensor rotation_6d_to_matrix(const torch::Tensor& d6);
/// Hamilton product. @param[in] a,b [...,4] @return [...,4]
torch::Tensor quaternion_multiply(const torch::Tensor& a, const torch::Tensor& b);
/// Spherical linear interpolation along the shorter arc.
/// @param[in] q0,q1 [...,4] unit quaternions @param[in] t fraction, broadcastable to [...] @return [...,4]
torch::Tensor quaternion_slerp(const torch::Tensor& q0, const torch::Tensor& q1, const torch::Tensor& t);
/// SLERP between rotation matrices. @param[in] R0,R1 [...,3,3] @param[in] t broadcastable to [...] @return [...,3,3]
torch::Tensor matrix_slerp(const torch::Tensor& R0, const torch::Tensor& R1, const torch::Tensor& t);
/// Rotation about the vertical (+Y) axis. @param[in] angle [...] radians @return [...,3,3]
torch::Tensor rotation_about_y(const torch::Tensor& angle);
/// Minimal rotation turning directions a into b (about a × b; a and b need not be unit).
/// @param[in] a,b [...,3] @return [...,3,3]
torch::Tensor rotation_between(const torch::Tensor& a, const torch::Tensor& b);
/// Euler angles (a, b, c) of R = R_Z(a)·R_X(b)·R_Y(c), the intrinsic ZXY order of BVH's
/// "Zrotation Xrotation Yrotation" channels: b ∈ [−π/2, π/2], a, c ∈ (−π, π]; at gimbal lock
/// (|cos b| < 10⁻⁶) c = 0. @param[in] R [...,3,3] @return [...,3] radians
torch::Tensor matrix_to_euler_zxy(const torch::Tensor& R);
/// R_Z(a)·R_X(b)·R_Y(c). @param[in] angles [...,3] radians (a, b, c) @return [...,3,3]
torch::Tensor euler_zxy_to_matrix(const torch::Tensor& angles);
/// R_c = R_x(−90°), taking Z-up coordinates to Y-up ones: (x, y, z) ↦ (x, z, −y). @return [3,3]
torch::Tensor z_up_to_y_up();

}  // namespace motionspace
