#pragma once
/// @file gradnorm.h
/// GradNorm adaptive loss weights (Chen et al., ICML 2018), used for ω_pose, ω_trans, ω_time
/// (phase 1) and ω_spatial, ω_time (phase 2) of Section 3.3.
///
/// Weights start at 1.0. Each step measures Gᵢ = ‖∇_W (wᵢ Lᵢ)‖ on the last shared layer W, the
/// relative inverse training rates rᵢ = L̃ᵢ / mean(L̃) with L̃ᵢ = Lᵢ / Lᵢ(0), and moves the weights
/// to reduce Σ |Gᵢ − mean(G)·rᵢ^α| (the target held constant, as in the paper). The weights are
/// kept positive and renormalised to sum to the number of terms.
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
  void validate() const;   ///< throws std::invalid_argument
};

class GradNorm {
 public:
  GradNorm(int num_terms, const GradNormOptions& options, torch::Device device);
  ~GradNorm();

  /// Σ wᵢ Lᵢ with the weights detached (the network's loss), after updating the weights from the
  /// gradients of `losses` on `shared`. The graph of `losses` is retained for the caller's backward.
  /// @param[in] losses scalar losses  @param[in] shared the last shared layer's weight
  torch::Tensor step(const std::vector<torch::Tensor>& losses, const torch::Tensor& shared);

  /// Current weights [T] (a copy).
  torch::Tensor weights() const { return weights_.detach().clone(); }
  /// Seconds spent in the last step's extra gradient computations and update.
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
