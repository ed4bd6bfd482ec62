// Skinning through the weights' sparsity against the dense Σ_j W_kj A_bj [v; 1] it replaces.
#include "motionspace/body/sparse_skin.h"

#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>

namespace motionspace {
namespace {
using torch::indexing::Slice;

/// The dense form. [B,K,3], [K,J], [B,J,4,4] → [B,K,3]
torch::Tensor dense_skin(const torch::Tensor& v, const torch::Tensor& W, const torch::Tensor& A) {
  auto T = torch::einsum("kj,bjrc->bkrc", {W, A.index({Slice(), Slice(), Slice(0, 3), Slice()})});  // [B,K,3,4]
  auto vh = torch::cat({v, torch::ones({v.size(0), v.size(1), 1}, v.options())}, -1);
  return torch::matmul(T, vh.unsqueeze(-1)).squeeze(-1);
}

/// Weights with 1 to J joints per vertex, rows summing to 1.
torch::Tensor sparse_random_weights(int64_t K, int64_t J, const torch::TensorOptions& options) {
  auto W = torch::rand({K, J}, options);
  auto keep = torch::rand({K, J}, options) < torch::linspace(0.05, 1.0, K, options).unsqueeze(1);
  keep.index_put_({Slice(), 0}, true);
  W = W * keep;
  return W / W.sum(1, true);
}

TEST(SparseSkin, MatchesDenseSkinningInValueAndGradient) {
  torch::manual_seed(0);
  const auto f64 = torch::TensorOptions().dtype(torch::kDouble);
  const int64_t B = 4, K = 50, J = 24;
  auto W = sparse_random_weights(K, J, f64);
  auto v = torch::randn({B, K, 3}, f64).requires_grad_(true);
  auto A = torch::randn({B, J, 4, 4}, f64).requires_grad_(true);
  auto g = torch::randn({B, K, 3}, f64);
  auto ours = skin_sparse(v, W, A);
  auto ref = dense_skin(v, W, A);
  EXPECT_TRUE(torch::allclose(ours, ref, 1e-12, 1e-12));
  auto d_ours = torch::autograd::grad({ours}, {v, A}, {g});
  auto d_ref = torch::autograd::grad({ref}, {v, A}, {g});
  EXPECT_TRUE(torch::allclose(d_ours[0], d_ref[0], 1e-12, 1e-12));
  EXPECT_TRUE(torch::allclose(d_ours[1], d_ref[1], 1e-12, 1e-12));
  EXPECT_GT(d_ours[1].abs().max().item<double>(), 0.0);
}

TEST(SparseSkin, DifferentiatesOnlyWhatNeedsItAndRejectsGradientsInW) {
  torch::manual_seed(1);
  const int64_t B = 3, K = 20, J = 5;
  auto W = sparse_random_weights(K, J, torch::TensorOptions());
  auto v = torch::randn({B, K, 3});
  auto A = torch::randn({B, J, 4, 4}).requires_grad_(true);
  // A non-contiguous A (a transposed copy) is accepted.
  auto At = A.transpose(0, 1).contiguous().transpose(0, 1);
  skin_sparse(v, W, At).square().sum().backward();
  auto A2 = A.detach().clone().requires_grad_(true);
  dense_skin(v, W, A2).square().sum().backward();
  EXPECT_TRUE(torch::allclose(A.grad(), A2.grad(), 1e-4, 1e-4));
  EXPECT_THROW(skin_sparse(v, W.clone().requires_grad_(true), A), c10::Error);
  EXPECT_THROW(skin_sparse(v, W, torch::randn({B, J + 1, 4, 4})), c10::Error);
}

}  // namespace
}  // namespace motionspace
