#pragma once
/// @file pca_baseline.h
/// The linear baseline of Section 4.2: PCA on [χ, β], each feature standardised on the training
/// set. Reconstruction, interpolation, generation and completion compare against it.
#include <torch/types.h>

#include "motionspace/data/motion_dataset.h"
#include "motionspace/motion/motion.h"

namespace motionspace {

/// Linear PCA on [χ, β] (each feature standardised on the training set), Section 4.2's baseline.
class PcaBaseline {
 public:
  /// Fits `components` principal directions on a training set.
  PcaBaseline(const AnchoredDataset& train, int64_t components);
  /// Projects [χ, β] and reconstructs χ (β is then replaced by the true β, as in the paper).
  DecodedMotion reconstruct(const AnchoredDataset& data) const;
  /// Coefficients of motions [S,K] and back; used for interpolation in PCA space.
  torch::Tensor project(const AnchoredDataset& data) const;
  /// The same for motions as tensors: theta [S,N,J,6], gamma [S,N,3], tau [S,N], betas [S,k]
  /// (k ≤ the training set's, zero-padded). @return [S,K] on the baseline's device
  torch::Tensor project(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau, const torch::Tensor& betas) const;
  /// χ of coefficients [S,K] (any device the baseline is on; differentiable in them).
  DecodedMotion decode(const torch::Tensor& coefficients) const;
  /// Samples of the linear model: coefficients ~ N(0, diag(coefficient_std²)) decoded, with the
  /// timestamps rebuilt from τ₁ = 0 by the decoded steps floored at 1 ms (a linear model does not
  /// keep them increasing).
  /// @param[in] count S @param[in] generator CPU generator @return χ [S,…]
  DecodedMotion sample(int64_t count, at::Generator& generator) const;
  int64_t components() const { return basis_.size(1); }
  /// Standard deviation of each coefficient over the training set [K]: whitens the space for optimisation.
  const torch::Tensor& coefficient_std() const { return coefficient_std_; }
  /// Moves the baseline to `device` (for decoding there without copies).
  void to(torch::Device device);

 private:
  torch::Tensor mean_, std_, basis_, coefficient_std_;  // [D], [D], [D,K], [K]
  int64_t N_ = 0, J_ = 0, NB_ = 0;
};

}  // namespace motionspace
