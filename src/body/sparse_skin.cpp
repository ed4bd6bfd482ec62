#include "motionspace/body/sparse_skin.h"

#include <ATen/Dispatch.h>
#include <ATen/Parallel.h>
#include <torch/csrc/autograd/custom_function.h>

namespace motionspace {
namespace {
using torch::indexing::Slice;

/// W's non-zeros by row (CSR): row_start [K+1], joint [nnz], weight [nnz].
struct SparseWeights {
  torch::Tensor row_start, joint, weight;
};

SparseWeights sparse_weights(const torch::Tensor& W) {
  auto nz = W.nonzero();  // [nnz,2], row-major order
  auto rows = nz.select(1, 0), cols = nz.select(1, 1);
  auto counts = torch::bincount(rows, {}, W.size(0));
  return {torch::cat({torch::zeros({1}, counts.options()), counts.cumsum(0)}).contiguous(), cols.contiguous(),
          W.index({rows, cols}).contiguous()};
}

/// Σ_j W_kj A_bj for one vertex k of batch element b: the blended top 3×4 rows.
template <typename scalar_t>
inline void blend(const int64_t* start, const int64_t* joint, const scalar_t* weight, const scalar_t* A_b, int64_t k, scalar_t* T) {
  for (int c = 0; c < 12; ++c) T[c] = 0;
  for (int64_t e = start[k]; e < start[k + 1]; ++e) {
    const scalar_t* a = A_b + joint[e] * 12;
    const scalar_t w = weight[e];
    for (int c = 0; c < 12; ++c) T[c] += w * a[c];
  }
}

/// Batch elements spread over threads: each owns its rows of the output and of ∂/∂A.
template <typename F>
void for_each_batch_element(int64_t B, const F& f) {
  at::parallel_for(0, B, 1, [&](int64_t begin, int64_t end) {
    for (int64_t b = begin; b < end; ++b) f(b);
  });
}

torch::Tensor forward_cpu(const torch::Tensor& v, const SparseWeights& sw, const torch::Tensor& A12) {
  const int64_t B = v.size(0), K = v.size(1), NJ = A12.size(1);
  auto out = torch::empty_like(v);
  AT_DISPATCH_FLOATING_TYPES(v.scalar_type(), "skin_sparse", [&] {
    const int64_t* start = sw.row_start.data_ptr<int64_t>();
    const int64_t* joint = sw.joint.data_ptr<int64_t>();
    const scalar_t* weight = sw.weight.data_ptr<scalar_t>();
    const scalar_t* p = v.data_ptr<scalar_t>();
    const scalar_t* a = A12.data_ptr<scalar_t>();
    scalar_t* o = out.data_ptr<scalar_t>();
    for_each_batch_element(B, [&](int64_t b) {
      scalar_t T[12];
      for (int64_t k = 0; k < K; ++k) {
        blend(start, joint, weight, a + b * NJ * 12, k, T);
        const scalar_t* pk = p + (b * K + k) * 3;
        scalar_t* ok = o + (b * K + k) * 3;
        for (int r = 0; r < 3; ++r) ok[r] = T[4 * r] * pk[0] + T[4 * r + 1] * pk[1] + T[4 * r + 2] * pk[2] + T[4 * r + 3];
      }
    });
  });
  return out;
}

/// ∂/∂v_bk = T_bk[:, :3]ᵀ g_bk and ∂/∂A_bj = Σ_k W_kj g_bk ⊗ [v_bk; 1], each only where wanted.
std::pair<torch::Tensor, torch::Tensor> backward_cpu(const torch::Tensor& v, const SparseWeights& sw, const torch::Tensor& A12,
                                                     const torch::Tensor& g, bool want_v, bool want_A) {
  const int64_t B = v.size(0), K = v.size(1), NJ = A12.size(1);
  torch::Tensor dv = want_v ? torch::empty_like(v) : torch::Tensor();
  torch::Tensor dA = want_A ? torch::zeros_like(A12) : torch::Tensor();
  AT_DISPATCH_FLOATING_TYPES(v.scalar_type(), "skin_sparse_backward", [&] {
    const int64_t* start = sw.row_start.data_ptr<int64_t>();
    const int64_t* joint = sw.joint.data_ptr<int64_t>();
    const scalar_t* weight = sw.weight.data_ptr<scalar_t>();
    const scalar_t* p = v.data_ptr<scalar_t>();
    const scalar_t* a = A12.data_ptr<scalar_t>();
    const scalar_t* gp = g.data_ptr<scalar_t>();
    scalar_t* dp = want_v ? dv.data_ptr<scalar_t>() : nullptr;
    scalar_t* da = want_A ? dA.data_ptr<scalar_t>() : nullptr;
    for_each_batch_element(B, [&](int64_t b) {
      scalar_t T[12], outer[12];
      for (int64_t k = 0; k < K; ++k) {
        const int64_t pk = (b * K + k) * 3;
        const scalar_t* gk = gp + pk;
        if (dp) {
          blend(start, joint, weight, a + b * NJ * 12, k, T);
          for (int c = 0; c < 3; ++c) dp[pk + c] = T[c] * gk[0] + T[4 + c] * gk[1] + T[8 + c] * gk[2];
        }
        if (da) {
          for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) outer[4 * r + c] = gk[r] * p[pk + c];
            outer[4 * r + 3] = gk[r];
          }
          for (int64_t e = start[k]; e < start[k + 1]; ++e) {
            scalar_t* d = da + (b * NJ + joint[e]) * 12;
            const scalar_t w = weight[e];
            for (int c = 0; c < 12; ++c) d[c] += w * outer[c];
          }
        }
      }
    });
  });
  return {dv, dA};
}

struct SparseSkin : public torch::autograd::Function<SparseSkin> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& v, const torch::Tensor& A12,
                               const torch::Tensor& row_start, const torch::Tensor& joint, const torch::Tensor& weight) {
    ctx->save_for_backward({v, A12, row_start, joint, weight});
    return forward_cpu(v, {row_start, joint, weight}, A12);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx, torch::autograd::variable_list grads) {
    const auto s = ctx->get_saved_variables();
    auto [dv, dA] = backward_cpu(s[0], {s[2], s[3], s[4]}, s[1], grads[0].contiguous(), ctx->needs_input_grad(0), ctx->needs_input_grad(1));
    return {dv, dA, {}, {}, {}};
  }
};

}  // namespace

torch::Tensor skin_sparse(const torch::Tensor& v_posed, const torch::Tensor& W, const torch::Tensor& A) {
  const int64_t B = v_posed.size(0), K = v_posed.size(1), NJ = W.size(1);
  TORCH_CHECK(v_posed.dim() == 3 && v_posed.size(2) == 3 && W.dim() == 2 && W.size(0) == K && A.dim() == 4 && A.size(0) == B &&
                  A.size(1) == NJ && A.size(2) == 4 && A.size(3) == 4,
              "skin_sparse: expected v_posed [B,K,3], W [K,J], A [B,J,4,4], got ", v_posed.sizes(), ", ", W.sizes(), ", ", A.sizes());
  TORCH_CHECK(v_posed.device().is_cpu() && W.device().is_cpu() && A.device().is_cpu(), "skin_sparse: CPU tensors only");
  TORCH_CHECK(!W.requires_grad(), "skin_sparse: W is a constant here; use the dense skinning for gradients in W");
  TORCH_CHECK(v_posed.scalar_type() == A.scalar_type() && W.scalar_type() == A.scalar_type(), "skin_sparse: dtypes differ");
  const auto sw = sparse_weights(W);
  auto A12 = A.index({Slice(), Slice(), Slice(0, 3), Slice()}).reshape({B, NJ, 12}).contiguous();
  return SparseSkin::apply(v_posed.contiguous(), A12, sw.row_start, sw.joint, sw.weight);
}

}  // namespace motionspace
