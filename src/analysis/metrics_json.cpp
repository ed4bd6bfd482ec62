#include "motionspace/analysis/metrics_json.h"

namespace motionspace {

std::vector<double> to_doubles(const torch::Tensor& t) {
  auto c = t.to(torch::kCPU, torch::kDouble).contiguous();
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
}

std::vector<std::vector<int64_t>> to_integer_rows(const torch::Tensor& M) {
  std::vector<std::vector<int64_t>> rows(static_cast<size_t>(M.size(0)));
  auto a = M.to(torch::kCPU, torch::kLong).contiguous();
  for (int64_t r = 0; r < M.size(0); ++r)
    for (int64_t c = 0; c < M.size(1); ++c) rows[static_cast<size_t>(r)].push_back(a[r][c].item<int64_t>());
  return rows;
}

}  // namespace motionspace
