#include "motionspace/geometry/rotation.h"

#include <ATen/ATen.h>

namespace motionspace {
namespace {
using torch::indexing::Ellipsis;
using torch::indexing::Slice;

/// Skew-symmetric cross-product matrix. [...,3] -> [...,3,3]
torch::Tensor skew(const torch::Tensor& v) {
  auto x = v.select(-1, 0), y = v.select(-1, 1), z = v.select(-1, 2);
  auto o = torch::zeros_like(x);
  return torch::stack({o, -z, y, z, o, -x, -y, x, o}, -1).unflatten(-1, {3, 3});
}
}  // namespace

torch::Tensor axis_angle_to_matrix(const torch::Tensor& axis_angle) {
  TORCH_CHECK(axis_angle.size(-1) == 3, "axis_angle_to_matrix: expected [...,3], got ", axis_angle.sizes());
  // R = I + A K + B K², A = sin θ/θ, B = (1 − cos θ)/θ², K = skew(axis_angle); Taylor near θ = 0.
  auto theta2 = (axis_angle * axis_angle).sum(-1, true).unsqueeze(-1);  // [...,1,1]
  const auto small = theta2 < 1e-8;
  auto theta = torch::sqrt(torch::where(small, torch::ones_like(theta2), theta2));
  auto A = torch::where(small, 1.0 - theta2 / 6.0, torch::sin(theta) / theta);
  auto B = torch::where(small, 0.5 - theta2 / 24.0, (1.0 - torch::cos(theta)) / (theta * theta));
  auto K = skew(axis_angle);
  auto I = torch::eye(3, axis_angle.options()).expand_as(K);
  return I + A * K + B * torch::matmul(K, K);
}

torch::Tensor axis_angle_to_quaternion(const torch::Tensor& axis_angle) {
  TORCH_CHECK(axis_angle.size(-1) == 3, "axis_angle_to_quaternion: expected [...,3], got ", axis_angle.sizes());
  auto theta2 = (axis_angle * axis_angle).sum(-1, true);  // [...,1]
  const auto small = theta2 < 1e-8;
  auto theta = torch::sqrt(torch::where(small, torch::ones_like(theta2), theta2));
  auto half = 0.5 * theta;
  auto s = torch::where(small, 0.5 - theta2 / 48.0, torch::sin(half) / theta);  // sin(θ/2)/θ
  auto w = torch::where(small, 1.0 - theta2 / 8.0, torch::cos(half));
  return torch::cat({w, axis_angle * s}, -1);
}

torch::Tensor quaternion_to_axis_angle(const torch::Tensor& q_in) {
  TORCH_CHECK(q_in.size(-1) == 4, "quaternion_to_axis_angle: expected [...,4], got ", q_in.sizes());
  // Choose the representative with w ≥ 0 so the angle lies in [0, π].
  auto q = torch::where(q_in.index({Ellipsis, Slice(0, 1)}) < 0, -q_in, q_in);
  auto w = q.index({Ellipsis, Slice(0, 1)});
  auto xyz = q.index({Ellipsis, Slice(1, 4)});
  auto n2 = (xyz * xyz).sum(-1, true);
  const auto small = n2 < 1e-12;
  auto n = torch::sqrt(torch::where(small, torch::ones_like(n2), n2));
  auto half = torch::atan2(n, w);
  // aa = xyz · θ / sin(θ/2) with θ = 2·half; near 0: 2/|q| (first order).
  auto factor = torch::where(small, 2.0 / torch::clamp_min(w, 1e-12), 2.0 * half / n);
  return xyz * factor;
}

torch::Tensor quaternion_to_matrix(const torch::Tensor& q_in) {
  TORCH_CHECK(q_in.size(-1) == 4, "quaternion_to_matrix: expected [...,4], got ", q_in.sizes());
  auto q = q_in / q_in.norm(2, -1, true).clamp_min(1e-12);
  auto w = q.select(-1, 0), x = q.select(-1, 1), y = q.select(-1, 2), z = q.select(-1, 3);
  return torch::stack({1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                       2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                       2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)},
                      -1)
      .unflatten(-1, {3, 3});
}

torch::Tensor matrix_to_quaternion(const torch::Tensor& R) {
  TORCH_CHECK(R.dim() >= 2 && R.size(-1) == 3 && R.size(-2) == 3, "matrix_to_quaternion: expected [...,3,3], got ", R.sizes());
  auto m = R.flatten(-2);  // [...,9]
  auto m00 = m.select(-1, 0), m01 = m.select(-1, 1), m02 = m.select(-1, 2);
  auto m10 = m.select(-1, 3), m11 = m.select(-1, 4), m12 = m.select(-1, 5);
  auto m20 = m.select(-1, 6), m21 = m.select(-1, 7), m22 = m.select(-1, 8);
  // 4·q_k² for k = w, x, y, z; clamp before the sqrt so the gradient stays finite.
  auto q_abs = torch::sqrt(torch::clamp_min(torch::stack({1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                                                          1 - m00 + m11 - m22, 1 - m00 - m11 + m22}, -1),
                                            1e-12));  // [...,4]
  // Candidate k is 2·q_k·q; rows: [...,4(candidate),4(component)].
  auto cand = torch::stack({torch::stack({q_abs.select(-1, 0) * q_abs.select(-1, 0), m21 - m12, m02 - m20, m10 - m01}, -1),
                            torch::stack({m21 - m12, q_abs.select(-1, 1) * q_abs.select(-1, 1), m10 + m01, m02 + m20}, -1),
                            torch::stack({m02 - m20, m10 + m01, q_abs.select(-1, 2) * q_abs.select(-1, 2), m12 + m21}, -1),
                            torch::stack({m10 - m01, m20 + m02, m21 + m12, q_abs.select(-1, 3) * q_abs.select(-1, 3)}, -1)},
                           -2);
  cand = cand / (2.0 * torch::clamp_min(q_abs, 0.1)).unsqueeze(-1);
  auto best = torch::one_hot(q_abs.argmax(-1), 4).to(R.scalar_type()).unsqueeze(-1);  // [...,4,1]
  auto q = (cand * best).sum(-2);
  q = q / q.norm(2, -1, true).clamp_min(1e-12);
  return torch::where(q.index({Ellipsis, Slice(0, 1)}) < 0, -q, q);
}

torch::Tensor matrix_to_axis_angle(const torch::Tensor& R) { return quaternion_to_axis_angle(matrix_to_quaternion(R)); }

torch::Tensor matrix_to_rotation_6d(const torch::Tensor& R) {
  TORCH_CHECK(R.dim() >= 2 && R.size(-1) == 3 && R.size(-2) == 3, "matrix_to_rotation_6d: expected [...,3,3], got ", R.sizes());
  // [...,3,2] -> columns first -> [...,6]
  return R.index({Ellipsis, Slice(), Slice(0, 2)}).transpose(-1, -2).flatten(-2);
}

torch::Tensor rotation_6d_to_matrix(const torch::Tensor& d6) {
  TORCH_CHECK(d6.size(-1) == 6, "rotation_6d_to_matrix: expected [...,6], got ", d6.sizes());
  auto a1 = d6.index({Ellipsis, Slice(0, 3)});
  auto a2 = d6.index({Ellipsis, Slice(3, 6)});
  auto b1 = a1 / a1.norm(2, -1, true).clamp_min(1e-8);
  auto u2 = a2 - (b1 * a2).sum(-1, true) * b1;
  auto b2 = u2 / u2.norm(2, -1, true).clamp_min(1e-8);
  auto b3 = torch::cross(b1, b2, -1);
  return torch::stack({b1, b2, b3}, -1);  // columns
}

torch::Tensor quaternion_multiply(const torch::Tensor& a, const torch::Tensor& b) {
  auto aw = a.select(-1, 0), ax = a.select(-1, 1), ay = a.select(-1, 2), az = a.select(-1, 3);
  auto bw = b.select(-1, 0), bx = b.select(-1, 1), by = b.select(-1, 2), bz = b.select(-1, 3);
  return torch::stack({aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                       aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw},
                      -1);
}

torch::Tensor quaternion_slerp(const torch::Tensor& q0, const torch::Tensor& q1_in, const torch::Tensor& t_in) {
  TORCH_CHECK(q0.size(-1) == 4 && q1_in.size(-1) == 4, "quaternion_slerp: expected [...,4], got ", q0.sizes(), " and ", q1_in.sizes());
  auto t = t_in.to(q0.options()).unsqueeze(-1);
  auto dot = (q0 * q1_in).sum(-1, true);
  auto q1 = torch::where(dot < 0, -q1_in, q1_in);  // shorter arc
  dot = dot.abs().clamp_max(1.0);
  const auto near = dot > 0.9995;
  auto omega = torch::acos(torch::where(near, torch::zeros_like(dot), dot));
  auto so = torch::where(near, torch::ones_like(dot), torch::sin(omega));
  auto s0 = torch::where(near, 1.0 - t, torch::sin((1.0 - t) * omega) / so);
  auto s1 = torch::where(near, t, torch::sin(t * omega) / so);
  auto q = s0 * q0 + s1 * q1;
  return q / q.norm(2, -1, true).clamp_min(1e-12);
}

torch::Tensor matrix_slerp(const torch::Tensor& R0, const torch::Tensor& R1, const torch::Tensor& t) {
  return quaternion_to_matrix(quaternion_slerp(matrix_to_quaternion(R0), matrix_to_quaternion(R1), t));
}

torch::Tensor rotation_about_y(const torch::Tensor& angle) {
  auto c = torch::cos(angle), s = torch::sin(angle);
  auto o = torch::zeros_like(angle), l = torch::ones_like(angle);
  return torch::stack({c, o, s, o, l, o, -s, o, c}, -1).unflatten(-1, {3, 3});
}

torch::Tensor rotation_between(const torch::Tensor& a, const torch::Tensor& b) {
  auto an = a / a.norm(2, -1, true).clamp_min(1e-9), bn = b / b.norm(2, -1, true).clamp_min(1e-9);
  auto axis = torch::cross(an, bn, -1);
  auto s = axis.norm(2, -1, true), c = (an * bn).sum(-1, true);
  return axis_angle_to_matrix(axis / s.clamp_min(1e-9) * torch::atan2(s, c));
}

torch::Tensor z_up_to_y_up() { return torch::tensor({1.f, 0.f, 0.f, 0.f, 0.f, 1.f, 0.f, -1.f, 0.f}).view({3, 3}); }

torch::Tensor matrix_to_euler_zxy(const torch::Tensor& R) {
  TORCH_CHECK(R.dim() >= 2 && R.size(-1) == 3 && R.size(-2) == 3, "matrix_to_euler_zxy: expected [...,3,3], got ", R.sizes());
  auto at = [&](int64_t i, int64_t j) { return R.select(-2, i).select(-1, j); };
  // R = R_Z(a)R_X(b)R_Y(c) has R21 = sin b, R01 = −sin a cos b, R11 = cos a cos b,
  // R20 = −cos b sin c, R22 = cos b cos c; at cos b = 0 only a + c (or a − c) is defined.
  auto cos_b = torch::sqrt(at(0, 1).pow(2) + at(1, 1).pow(2));
  auto b = torch::atan2(at(2, 1), cos_b);
  auto locked = cos_b < 1e-6;
  auto a = torch::where(locked, torch::atan2(at(1, 0), at(0, 0)), torch::atan2(-at(0, 1), at(1, 1)));
  auto c = torch::where(locked, torch::zeros_like(b), torch::atan2(-at(2, 0), at(2, 2)));
  return torch::stack({a, b, c}, -1);
}

torch::Tensor euler_zxy_to_matrix(const torch::Tensor& angles) {
  TORCH_CHECK(angles.dim() >= 1 && angles.size(-1) == 3, "euler_zxy_to_matrix: expected [...,3], got ", angles.sizes());
  auto about = [&](int64_t axis, int64_t component) {
    auto aa = torch::zeros_like(angles);
    aa.select(-1, axis).copy_(angles.select(-1, component));
    return axis_angle_to_matrix(aa);
  };
  return torch::matmul(torch::matmul(about(2, 0), about(0, 1)), about(1, 2));
}

}  // namespace motionspace
