#include "motionspace/complete/scan_simulation.h"

#include <ATen/ATen.h>

namespace motionspace {

torch::Tensor sample_surface(const torch::Tensor& vertices, const torch::Tensor& faces, int64_t count, double noise_std, uint64_t seed) {
  TORCH_CHECK(vertices.dim() == 2 && vertices.size(1) == 3 && faces.dim() == 2 && faces.size(1) == 3 && faces.size(0) > 0 && count >= 0,
              "sample_surface: expected vertices [V,3], faces [F,3] (F > 0) and count >= 0, got ", vertices.sizes(), ", ", faces.sizes(), ", ", count);
  if (count == 0) return torch::zeros({0, 3}, vertices.options());
  torch::NoGradGuard no_grad;
  auto gen = at::detail::createCPUGenerator(seed);
  auto v = vertices.detach().to(torch::kCPU, torch::kFloat);
  auto f = faces.to(torch::kCPU, torch::kLong);
  auto a = v.index_select(0, f.select(1, 0)), b = v.index_select(0, f.select(1, 1)), c = v.index_select(0, f.select(1, 2));  // [F,3]
  auto area = torch::cross(b - a, c - a, 1).norm(2, 1);  // 2·area
  auto pick = torch::multinomial(area, count, true, gen);
  // Uniform on a triangle: (1 − √u)·a + √u(1 − w)·b + √u·w·c.
  auto u = torch::rand({count, 1}, gen).sqrt(), w = torch::rand({count, 1}, gen);
  auto p = (1 - u) * a.index_select(0, pick) + u * (1 - w) * b.index_select(0, pick) + u * w * c.index_select(0, pick);
  if (noise_std > 0) p = p + noise_std * torch::randn({count, 3}, gen);
  return p.to(vertices.device(), vertices.scalar_type());
}

torch::Tensor spread_vertices(const torch::Tensor& vertices, int64_t count) {
  TORCH_CHECK(vertices.dim() == 2 && vertices.size(1) == 3 && count >= 1 && count <= vertices.size(0),
              "spread_vertices: expected vertices [V,3] and 1 <= count <= V, got ", vertices.sizes(), " and ", count);
  return farthest_point_sampling(vertices, count);
}

}  // namespace motionspace
