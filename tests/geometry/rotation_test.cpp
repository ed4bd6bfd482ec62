#include "motionspace/geometry/rotation.h"

#include <gtest/gtest.h>

#include <cmath>

#include "test_util.h"

namespace motionspace {
namespace {
using test::max_abs_diff;
constexpr double kPi = 3.14159265358979323846;

/// Random axis-angle vectors with angles spread over [0, π), plus zero, tiny and near-π cases. [K,3] double.
torch::Tensor test_rotations() {
  torch::manual_seed(0);
  auto axis = torch::randn({64, 3}, torch::kDouble);
  axis = axis / axis.norm(2, 1, true);
  auto angle = torch::rand({64, 1}, torch::kDouble) * (kPi - 1e-3);
  auto aa = axis * angle;
  auto special = torch::tensor({{0.0, 0.0, 0.0}, {1e-9, 0.0, 0.0}, {0.0, 1e-5, 0.0}, {kPi - 1e-6, 0.0, 0.0},
                                {0.0, 0.0, kPi - 1e-5}, {(kPi - 1e-4) / std::sqrt(3.0), (kPi - 1e-4) / std::sqrt(3.0), (kPi - 1e-4) / std::sqrt(3.0)}},
                               torch::kDouble);
  return torch::cat({aa, special}, 0);
}

TEST(Rotation, AxisAngleMatrixRoundTrip) {
  auto aa = test_rotations();
  auto R = axis_angle_to_matrix(aa);
  EXPECT_LT(max_abs_diff(matrix_to_axis_angle(R), aa), 1e-5);
  // Orthonormal with determinant +1.
  auto I = torch::eye(3, torch::kDouble).expand_as(R);
  EXPECT_LT(max_abs_diff(torch::matmul(R, R.transpose(1, 2)), I), 1e-10);
  EXPECT_LT((torch::det(R) - 1).abs().max().item<double>(), 1e-10);
}

TEST(Rotation, QuaternionRoundTrips) {
  auto aa = test_rotations();
  auto q = axis_angle_to_quaternion(aa);
  EXPECT_LT(max_abs_diff(q.norm(2, 1), torch::ones({q.size(0)}, torch::kDouble)), 1e-12);
  EXPECT_LT(max_abs_diff(quaternion_to_axis_angle(q), aa), 1e-5);
  auto R = axis_angle_to_matrix(aa);
  EXPECT_LT(max_abs_diff(quaternion_to_matrix(q), R), 1e-10);
  // Matrix → quaternion up to sign: compare the matrices.
  EXPECT_LT(max_abs_diff(quaternion_to_matrix(matrix_to_quaternion(R)), R), 1e-10);
}

TEST(Rotation, SixDRoundTrip) {
  auto R = axis_angle_to_matrix(test_rotations());
  auto d6 = matrix_to_rotation_6d(R);
  ASSERT_EQ(d6.size(-1), 6);
  // First two columns.
  EXPECT_EQ(max_abs_diff(d6.narrow(1, 0, 3), R.select(2, 0)), 0.0);
  EXPECT_LT(max_abs_diff(rotation_6d_to_matrix(d6), R), 1e-10);
  // Gram–Schmidt turns any (non-degenerate) 6D vector into a rotation.
  auto any = torch::randn({16, 6}, torch::kDouble);
  auto Rg = rotation_6d_to_matrix(any);
  EXPECT_LT(max_abs_diff(torch::matmul(Rg, Rg.transpose(1, 2)), torch::eye(3, torch::kDouble).expand_as(Rg)), 1e-10);
  EXPECT_LT((torch::det(Rg) - 1).abs().max().item<double>(), 1e-10);
}

TEST(Rotation, GradientsAreFiniteAtZeroAndNearPi) {
  auto aa = torch::tensor({{0.0, 0.0, 0.0}, {kPi - 1e-6, 0.0, 0.0}}, torch::kDouble).requires_grad_(true);
  auto loss = axis_angle_to_matrix(aa).sum() + matrix_to_axis_angle(axis_angle_to_matrix(aa)).sum() +
              quaternion_to_axis_angle(axis_angle_to_quaternion(aa)).sum();
  loss.backward();
  EXPECT_TRUE(torch::isfinite(aa.grad()).all().item<bool>());
  // d(R)/d(aa) at zero is the skew generator: R ≈ I + [aa]×, check against a finite difference.
  auto x = torch::zeros({1, 3}, torch::kDouble).requires_grad_(true);
  auto R = axis_angle_to_matrix(x);
  R[0][1][0].backward();  // R10 = +aa_z to first order
  EXPECT_NEAR(x.grad()[0][2].item<double>(), 1.0, 1e-9);
}

TEST(Rotation, SlerpEndpointsAndMidpoint) {
  auto q0 = axis_angle_to_quaternion(torch::tensor({{0.0, 0.0, 0.0}}, torch::kDouble));
  auto q1 = axis_angle_to_quaternion(torch::tensor({{0.0, 2.0, 0.0}}, torch::kDouble));
  auto t = [](double v) { return torch::tensor({v}, torch::kDouble); };
  EXPECT_LT(max_abs_diff(quaternion_slerp(q0, q1, t(0.0)), q0), 1e-12);
  EXPECT_LT(max_abs_diff(quaternion_slerp(q0, q1, t(1.0)), q1), 1e-12);
  EXPECT_LT(max_abs_diff(quaternion_to_axis_angle(quaternion_slerp(q0, q1, t(0.25))), torch::tensor({{0.0, 0.5, 0.0}}, torch::kDouble)), 1e-9);
  // Shorter arc: −q1 is the same rotation.
  EXPECT_LT(max_abs_diff(quaternion_slerp(q0, -q1, t(0.5)), quaternion_slerp(q0, q1, t(0.5))), 1e-12);
  // Nearly equal quaternions fall back to normalised lerp without NaN.
  auto qn = axis_angle_to_quaternion(torch::tensor({{0.0, 1e-7, 0.0}}, torch::kDouble));
  EXPECT_TRUE(torch::isfinite(quaternion_slerp(q0, qn, t(0.5))).all().item<bool>());
  // Matrix SLERP agrees.
  auto R = matrix_slerp(quaternion_to_matrix(q0), quaternion_to_matrix(q1), t(0.5));
  EXPECT_LT(max_abs_diff(R, axis_angle_to_matrix(torch::tensor({{0.0, 1.0, 0.0}}, torch::kDouble))), 1e-9);
}

TEST(Rotation, RotationAboutYMatchesAxisAngle) {
  auto a = torch::tensor({0.3, -2.0}, torch::kDouble);
  auto aa = torch::stack({torch::zeros_like(a), a, torch::zeros_like(a)}, 1);
  EXPECT_LT(max_abs_diff(rotation_about_y(a), axis_angle_to_matrix(aa)), 1e-12);
}

TEST(Rotation, RotationBetweenTurnsOneDirectionIntoTheOther) {
  torch::manual_seed(2);
  auto a = torch::randn({50, 3}), b = 3.0 * torch::randn({50, 3});
  auto R = rotation_between(a, b);
  auto ra = torch::matmul(R, a.unsqueeze(-1)).squeeze(-1);
  EXPECT_LT(max_abs_diff(ra / ra.norm(2, -1, true), b / b.norm(2, -1, true)), 1e-5);
  EXPECT_LT(max_abs_diff(torch::matmul(R, R.transpose(-1, -2)), torch::eye(3).expand({50, 3, 3})), 1e-5);
  // Z up → Y up: +Z becomes +Y, +Y becomes −Z.
  auto C = z_up_to_y_up();
  EXPECT_LT(max_abs_diff(torch::matmul(C, torch::tensor({0.f, 0.f, 1.f})), torch::tensor({0.f, 1.f, 0.f})), 1e-7);
  EXPECT_LT(max_abs_diff(torch::matmul(C, torch::tensor({0.f, 1.f, 0.f})), torch::tensor({0.f, 0.f, -1.f})), 1e-7);
}

TEST(Rotation, EulerZxyRoundTripsAndMatchesTheAxisProduct) {
  auto R = axis_angle_to_matrix(test_rotations());
  auto angles = matrix_to_euler_zxy(R);
  EXPECT_LT(max_abs_diff(euler_zxy_to_matrix(angles), R), 1e-9);
  EXPECT_LE(angles.select(1, 1).abs().max().item<double>(), kPi / 2 + 1e-12);
  // R_Z(a)·R_X(b)·R_Y(c) term by term, and single-axis rotations give their own angle.
  auto abc = torch::tensor({{0.3, -0.7, 1.9}}, torch::kDouble);
  auto about = [](int axis, double angle) {
    auto aa = torch::zeros({1, 3}, torch::kDouble);
    aa[0][axis] = angle;
    return axis_angle_to_matrix(aa);
  };
  auto product = torch::matmul(torch::matmul(about(2, 0.3), about(0, -0.7)), about(1, 1.9));
  EXPECT_LT(max_abs_diff(euler_zxy_to_matrix(abc), product), 1e-12);
  EXPECT_LT(max_abs_diff(matrix_to_euler_zxy(product), abc), 1e-9);
  EXPECT_NEAR(matrix_to_euler_zxy(about(1, -2.5))[0][2].item<double>(), -2.5, 1e-12);
}

TEST(Rotation, EulerZxyAtGimbalLockKeepsTheRotation) {
  // b = ±90°: only a ± c is defined; the decomposition sets c = 0 and keeps R.
  auto locked = torch::tensor({{0.4, kPi / 2, 0.9}, {-1.2, -kPi / 2, 0.5}, {0.0, kPi / 2 - 1e-8, 0.0}}, torch::kDouble);
  auto R = euler_zxy_to_matrix(locked);
  auto angles = matrix_to_euler_zxy(R);
  EXPECT_LT(max_abs_diff(euler_zxy_to_matrix(angles), R), 1e-7);
  EXPECT_TRUE(angles.isfinite().all().item<bool>());
}

}  // namespace
}  // namespace motionspace
