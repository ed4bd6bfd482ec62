#pragma once
/// @file linear.h
/// The fully connected layer of the model, y = x·Wᵀ + b, with its matrix products in oneDNN.
#include <torch/types.h>

namespace motionspace {

/// y = x·Wᵀ + b, as torch::nn::functional::linear, differentiable in x, W and b. On the CPU in
/// fp32 with 2-D x, the forward product and the backward's two (∂x = ∂y·W, ∂W = ∂yᵀ·x) run in
/// oneDNN's sgemm, the library LibTorch itself links: it picks its kernels at run time for the
/// CPU at hand, while LibTorch's fp32 products go to OpenBLAS, which falls back to older kernels
/// on a CPU it does not know (docs/training.md). Other devices, types and shapes take at::linear.
/// @param[in] x       [B,I]
/// @param[in] weight  W [O,I]
/// @param[in] bias    b [O], or undefined for none
/// @return y [B,O]
torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);

}  // namespace motionspace
