#pragma once
/// @file gradnorm.h
/// GradNorm adaptive loss weights (Chen et al., ICML 2018), used for ω_pose, ω_trans, ω_time
/// (phase 1) and ω_spatial, ω_time (phase 2) of Section 3.3.
///
/// Weights start at 1.0. Each step measures Gᵢ = ‖∇_W (wᵢ Lᵢ)‖ on the last shared layer W, the
/// relative inverse training rates rᵢ = L̃ᵢ / mean(L̃) with L̃ᵢ = Lᵢ / Lᵢ(0), and moves the weights
/// to reduce Σ |Gᵢ − mean(G)·rᵢ^α| (the target held constant, as in the paper). The weights are
/// kept at or above `min_weight` and renormalised to sum to the number of terms.
#include <torch/types.h>

#include <memory>
#include <vector>

namespace torch::optim {
class Adam;
}
namespace torch::serialize {
class OutputArchive;
class InputArchive;
}  // namespace torch::serialize

namespace motionspace {

/// Options of GradNorm.
struct GradNormOptions {
  double alpha = 1.5;      ///< asymmetry α (paper of Chen et al.: 0.12–3; 1.5 is their default)
  double lr = 0.025;       ///< Adam learning rate of the weights
  bool enabled = true;     ///< false: fixed weights 1.0
  /// Floor of every weight (the weights sum to the number of terms). GradNorm equalises the
  /// weighted gradient norms, so a term whose gradient is orders of magnitude larger (phase 2's
  /// vertex loss against the timing loss) is otherwise driven to ~0 within epochs and the phase
  /// stops training it, leaving the KL term in charge (docs/training.md).
  double min_weight = 0.3;
  void validate() const;   ///< throws std::invalid_argument
};

class GradNorm {
 public:
  GradNorm(int num_terms, const GradNormOptions& options, torch::Device device);
  ~GradNorm();

  /// The network's loss Σ wᵢ Lᵢ (weights detached), after updating the weights from the gradient
  /// norms of every Lᵢ on the shared layer. Each Lᵢ is differentiated once, at `outputs` — the
  /// network outputs the losses are computed from (e.g. the decoded χ̂ before skinning): ∇_W Lᵢ
  /// then follows from Lᵢ's output gradient by a pass through the network alone, and the returned
  /// loss carries Σ wᵢ ∂Lᵢ/∂outputs, so its backward never re-enters what lies between the
  /// outputs and the losses (differentiable skinning). Its value is Σ wᵢ Lᵢ; the losses must
  /// depend on the parameters only through `outputs`.
  /// @param[in] losses scalar losses Lᵢ
  /// @param[in] outputs tensors the losses are functions of
  /// @param[in] shared the last shared layer's weight W
  torch::Tensor step(const std::vector<torch::Tensor>& losses, const std::vector<torch::Tensor>& outputs, const torch::Tensor& shared);

  /// Current weights [T] (a copy).
  torch::Tensor weights() const { return weights_.detach().clone(); }
  /// Seconds the last step spent on GradNorm's own work: the gradient norms on W and the update.
  double last_overhead_seconds() const { return last_overhead_; }

  void save(torch::serialize::OutputArchive& archive) const;
  void load(torch::serialize::InputArchive& archive);

 private:
  GradNormOptions options_;
  torch::Tensor weights_, initial_;  // [T], initial_ empty until the first step
  std::unique_ptr<torch::optim::Adam> optimizer_;
  double last_overhead_ = 0;
};

}  // namespace motionspace
