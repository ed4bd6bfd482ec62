#pragma once
/// @file fused_adam.h
/// Adam whose update of a CPU float parameter is one pass over its memory.
#include <torch/optim/adam.h>

namespace motionspace {

/// torch::optim::Adam with the same options, state and checkpoint format, whose step updates a
/// contiguous float parameter on the CPU in a single parallel loop (m, v, p and an optional
/// gradient scale together) instead of LibTorch's six tensor operations of one memory pass each.
/// Other parameters (CUDA, other dtypes, amsgrad, weight decay) take the tensor operations. The
/// training step is memory-bound on ~9 M parameters, so this is most of a phase-1 step's optimiser
/// time (docs/training.md).
class FusedAdam : public torch::optim::Adam {
 public:
  using torch::optim::Adam::Adam;

  /// One Adam step with every gradient multiplied by `gradient_scale` first (e.g. a clip factor).
  /// @param[in] gradient_scale scalar tensor (read once; 1 = plain Adam)
  void step_scaled(const torch::Tensor& gradient_scale);
  torch::Tensor step(LossClosure closure = nullptr) override;

  /// Drops every gradient (instead of zeroing it), so the next backward writes fresh buffers
  /// without an accumulation pass.
  void clear_gradients();
};

/// min(1, clip / ‖g‖) over all gradients of `params` (global norm, as clip_grad_norm_), as a
/// scalar tensor on the parameters' device; 1 when `clip` ≤ 0.
torch::Tensor gradient_clip_scale(const std::vector<torch::Tensor>& params, double clip);

}  // namespace motionspace
