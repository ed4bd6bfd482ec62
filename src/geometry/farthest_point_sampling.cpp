#include "motionspace/geometry/farthest_point_sampling.h"

#include <torch/torch.h>

#include <vector>

namespace motionspace {

torch::Tensor farthest_point_sampling(const torch::Tensor& points, int64_t count) {
  TORCH_CHECK(points.dim() == 2 && count >= 1 && count <= points.size(0),
              "farthest_point_sampling: expected points [P,D] and 1 <= count <= P, got ", points.sizes(), " and ", count);
  torch::NoGradGuard no_grad;
  auto v = points.detach().to(torch::kCPU, torch::kFloat);
  std::vector<int64_t> chosen = {(v - v.mean(0)).norm(2, 1).argmin().item<int64_t>()};
  auto d = (v - v[chosen[0]]).norm(2, 1);  // distance to the nearest chosen point
  while (static_cast<int64_t>(chosen.size()) < count) {
    chosen.push_back(d.argmax().item<int64_t>());
    d = torch::minimum(d, (v - v[chosen.back()]).norm(2, 1));
  }
  return torch::tensor(chosen, torch::kLong);
}

}  // namespace motionspace
