#pragma once
/// @file gradnorm.h
/// GradNorm adaptive loss weights (Chen et al., ICML 2018), used for ω_pose, ω_trans, ω_time
/// (phase 1) and ω_spatial, ω_time (phase 2) of Section 3.3.
///
/// Weights start at 1.0. Each step's backward gives Gᵢ = ‖∇_W (wᵢ Lᵢ)‖ on the last shared layer W;
/// with the relative inverse training rates rᵢ = L̃ᵢ / mean(L̃), L̃ᵢ = Lᵢ / Lᵢ(0), the weights move
/// to reduce Σ |Gᵢ − mean(G)·rᵢ^α| (the target held constant, as in the paper). The weights are
/// kept at or above `min_weight` and renormalised to sum to the number of terms.
#include <torch/types.h>

#include <memory>
#include <vector>

#include "motionspace/option_table.h"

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
  static const OptionTable<GradNormOptions>& table();  ///< the fields with their ranges and help
};

class GradNorm {
 public:
  GradNorm(int num_terms, const GradNormOptions& options, torch::Device device);
  ~GradNorm();

  /// The network's loss Σ wᵢ Lᵢ with the current weights (constants to the backward).
  /// @param[in] losses scalar losses Lᵢ
  torch::Tensor weighted_sum(const std::vector<torch::Tensor>& losses) const;

  /// Moves the weights after the backward of `weighted_sum`, from what that backward gave on the
  /// last shared layer W — Gᵢ = ‖∇_W (wᵢ Lᵢ)‖, as in Chen et al., the gradients of the step itself
  /// (`CvaeImpl::shared_gradient_norms`) — and the losses' values. The new weights apply from the
  /// next step. No-op when disabled.
  /// @param[in] losses the step's scalar Lᵢ (their values are read) @param[in] weighted_gradient_norms [T] Gᵢ
  void update(const std::vector<torch::Tensor>& losses, const torch::Tensor& weighted_gradient_norms);

  /// Current weights [T] (a copy).
  torch::Tensor weights() const { return weights_.detach().clone(); }
  bool enabled() const { return options_.enabled; }

  void save(torch::serialize::OutputArchive& archive) const;
  void load(torch::serialize::InputArchive& archive);

 private:
  GradNormOptions options_;
  torch::Tensor weights_, initial_;  // [T], initial_ empty until the first step
  std::unique_ptr<torch::optim::Adam> optimizer_;
};

}  // namespace motionspace
