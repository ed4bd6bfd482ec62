#pragma once

#include <torch/torch.h>

namespace motionspace {

/// Linear blend skinning through the weights' sparsity (Eq. 2 of SMPL): v'_bk = Σ_{j: W_kj ≠ 0}
/// W_kj A_bj [v_bk; 1], each vertex's few joints blended on the fly, without the [K,B,3,4]
/// per-vertex transforms a dense W·A forms. CPU only; differentiable once, in v_posed and A
/// (W is the body's constant). `skin` (lbs.h) calls it where it applies.
/// @param[in] v_posed [B,K,3] rest-pose points with blend shapes applied
/// @param[in] W       [K,J] skinning weights
/// @param[in] A       [B,J,4,4] joint transforms relative to the rest pose
/// @return            [B,K,3]
torch::Tensor skin_sparse(const torch::Tensor& v_posed, const torch::Tensor& W, const torch::Tensor& A);

}  // namespace motionspace
