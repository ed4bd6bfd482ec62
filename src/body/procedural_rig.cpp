// The procedural body's rig: skinning weights and the joint regressor.
#include "procedural_parts.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <string>

namespace motionspace::procedural {
namespace {

double segment_distance(V3 q, V3 a, V3 b) {
  const V3 ba = b - a;
  const double t = std::clamp(dot(q - a, ba) / dot(ba, ba), 0.0, 1.0);
  return norm(q - (a + t * ba));
}

bool is_left(int j) { return std::string(kSmplJointNames[static_cast<size_t>(j)]).rfind("left_", 0) == 0; }
bool is_right(int j) { return std::string(kSmplJointNames[static_cast<size_t>(j)]).rfind("right_", 0) == 0; }

/// Joints within two tree hops of `owner`, never those of the opposite side.
std::array<bool, kSmplJoints> allowed_joints(int owner) {
  std::array<int, kSmplJoints> dist;
  dist.fill(99);
  dist[static_cast<size_t>(owner)] = 0;
  for (int round = 0; round < 2; ++round)
    for (int j = 1; j < kSmplJoints; ++j) {
      auto& dj = dist[static_cast<size_t>(j)];
      auto& dp = dist[static_cast<size_t>(kSmplParents[static_cast<size_t>(j)])];
      dj = std::min(dj, dp + 1);
      dp = std::min(dp, dj + 1);
    }
  std::array<bool, kSmplJoints> ok{};
  for (int j = 0; j < kSmplJoints; ++j)
    ok[static_cast<size_t>(j)] = dist[static_cast<size_t>(j)] <= 2 && !(is_left(owner) && is_right(j)) && !(is_right(owner) && is_left(j));
  return ok;
}

}  // namespace

std::vector<std::array<double, kSmplJoints>> skinning_weights(const Mesh& m, const Field& field,
                                                              const std::array<V3, kSmplJoints>& J,
                                                              const std::array<V3, kSmplJoints>& E,
                                                              const std::vector<std::vector<int64_t>>& nb, int smoothing) {
  const size_t V = m.v.size();
  std::vector<std::array<bool, kSmplJoints>> allowed(V);
  std::vector<std::array<double, kSmplJoints>> W(V);
  for (size_t i = 0; i < V; ++i) {
    allowed[i] = allowed_joints(field.owner(m.v[i]));
    double sum = 0;
    for (int j = 0; j < kSmplJoints; ++j) {
      const double d = segment_distance(m.v[i], J[static_cast<size_t>(j)], E[static_cast<size_t>(j)]);
      const double w = allowed[i][static_cast<size_t>(j)] ? 1.0 / (std::pow(d, 4) + 1e-10) : 0.0;
      W[i][static_cast<size_t>(j)] = w;
      sum += w;
    }
    for (auto& w : W[i]) w /= sum;
  }
  for (int it = 0; it < smoothing; ++it) {
    auto next = W;
    for (size_t i = 0; i < V; ++i) {
      double sum = 0;
      for (int j = 0; j < kSmplJoints; ++j) {
        double avg = 0;
        for (auto n : nb[i]) avg += W[static_cast<size_t>(n)][static_cast<size_t>(j)];
        avg /= static_cast<double>(std::max<size_t>(nb[i].size(), 1));
        double w = allowed[i][static_cast<size_t>(j)] ? 0.5 * W[i][static_cast<size_t>(j)] + 0.5 * avg : 0.0;
        next[i][static_cast<size_t>(j)] = w;
        sum += w;
      }
      for (auto& w : next[i]) w /= sum;
    }
    W.swap(next);
  }
  // Drop negligible weights (< 1e-3) and renormalise, as SMPL's sparse weights are.
  for (auto& row : W) {
    double sum = 0;
    for (auto& w : row) {
      if (w < 1e-3) w = 0;
      sum += w;
    }
    for (auto& w : row) w /= sum;
  }
  return W;
}

torch::Tensor joint_regressor(const Mesh& m, const std::array<V3, kSmplJoints>& J) {
  const int64_t V = static_cast<int64_t>(m.v.size());
  auto R = torch::zeros({kSmplJoints, V}, torch::kDouble);
  for (int j = 0; j < kSmplJoints; ++j) {
    const V3 c = J[static_cast<size_t>(j)];
    double dmin = 1e30;
    for (const auto& v : m.v) dmin = std::min(dmin, norm(v - c));
    std::vector<int64_t> idx;
    for (double r = 1.25 * dmin + 0.01; idx.size() < 12; r *= 1.2) {
      idx.clear();
      for (int64_t i = 0; i < V; ++i)
        if (norm(m.v[static_cast<size_t>(i)] - c) < r) idx.push_back(i);
    }
    const int64_t k = static_cast<int64_t>(idx.size());
    auto A = torch::ones({4, k}, torch::kDouble);
    for (int64_t q = 0; q < k; ++q) {
      const V3 v = m.v[static_cast<size_t>(idx[static_cast<size_t>(q)])];
      A[0][q] = v.x; A[1][q] = v.y; A[2][q] = v.z;
    }
    auto b = torch::tensor({c.x, c.y, c.z, 1.0}, torch::kDouble);
    auto u = torch::full({k}, 1.0 / static_cast<double>(k), torch::kDouble);
    // w = u + Aᵀ (A Aᵀ)⁻¹ (b − A u)
    auto lam = at::linalg_solve(torch::matmul(A, A.t()) + 1e-12 * torch::eye(4, torch::kDouble),
                                (b - torch::matmul(A, u)).unsqueeze(1));
    auto w = u + torch::matmul(A.t(), lam).squeeze(1);
    R.index_put_({j, torch::tensor(idx)}, w);
  }
  return R;
}

}  // namespace motionspace::procedural
