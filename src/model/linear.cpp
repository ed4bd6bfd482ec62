#include "motionspace/model/linear.h"

#include <oneapi/dnnl/dnnl.h>
#include <torch/csrc/autograd/custom_function.h>

#include <ATen/ATen.h>

namespace motionspace {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

/// Row-major C[M,N] = op(A)·op(B) (op: 'N' as is, 'T' transposed), leading dimensions those of
/// contiguous matrices.
void sgemm(char trans_a, char trans_b, int64_t M, int64_t N, int64_t K, const torch::Tensor& A, const torch::Tensor& B, torch::Tensor& C) {
  const dnnl_status_t status = dnnl_sgemm(trans_a, trans_b, M, N, K, 1.0f, A.data_ptr<float>(), A.size(1), B.data_ptr<float>(), B.size(1),
                                          0.0f, C.data_ptr<float>(), C.size(1));
  TORCH_CHECK(status == dnnl_success, "linear: oneDNN sgemm failed (status ", static_cast<int>(status), ") for M=", M, " N=", N, " K=", K);
}

/// x [B,I] · W [O,I]ᵀ → [B,O], both contiguous.
torch::Tensor product(const torch::Tensor& x, const torch::Tensor& W) {
  const int64_t B = x.size(0), I = x.size(1), O = W.size(0);
  if (B <= 64 && I >= 256) {
    // A batch of motions through a layer with long rows (the encoder's 14 800 → 256, the Θ head's
    // 256 → 14 400): oneDNN computes (x·Wᵀ)ᵀ = W·xᵀ faster than x·Wᵀ, transpose included; with
    // short rows or large batches it is slower (measured per shape in docs/training.md).
    auto yt = torch::empty({O, B}, x.options());
    sgemm('N', 'T', O, B, I, W, x, yt);
    return yt.t().contiguous();
  }
  auto y = torch::empty({B, O}, x.options());
  sgemm('N', 'T', B, O, I, x, W, y);
  return y;
}

/// x·Wᵀ with its backward in oneDNN (the bias is added outside, by ATen).
class DnnlProduct : public torch::autograd::Function<DnnlProduct> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x, const torch::Tensor& W) {
    ctx->save_for_backward({x, W});
    return product(x, W);
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &W = saved[1];
    const auto dy = grad_outputs[0].contiguous();  // [B,O]
    const int64_t B = x.size(0), I = x.size(1), O = W.size(0);
    torch::Tensor dx, dW;
    if (ctx->needs_input_grad(0)) {
      dx = torch::empty({B, I}, dy.options());
      sgemm('N', 'N', B, I, O, dy, W, dx);  // ∂y·W
    }
    if (ctx->needs_input_grad(1)) {
      dW = torch::empty({O, I}, dy.options());
      sgemm('T', 'N', O, I, B, dy, x, dW);  // ∂yᵀ·x
    }
    return {dx, dW};
  }
};

bool fits_dnnl(const torch::Tensor& x, const torch::Tensor& W, const torch::Tensor& b) {
  auto cpu_float = [](const torch::Tensor& t) { return t.device().is_cpu() && t.scalar_type() == torch::kFloat && t.layout() == torch::kStrided; };
  return cpu_float(x) && cpu_float(W) && (!b.defined() || cpu_float(b)) && x.dim() == 2 && W.dim() == 2 && x.size(1) == W.size(1) &&
         (!b.defined() || (b.dim() == 1 && b.size(0) == W.size(0))) && x.numel() > 0 && W.numel() > 0 && W.is_contiguous();
}

}  // namespace

torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias) {
  if (!fits_dnnl(x, weight, bias)) return at::linear(x, weight, bias);
  auto y = DnnlProduct::apply(x.contiguous(), weight);
  return bias.defined() ? y + bias : y;
}

}  // namespace motionspace
