#pragma once
/// @file reconstruction.h
/// Reconstruction error of Section 4.2: the per-vertex error of the anchor meshes
/// F(D(E(χ)), β) against F(χ, β), and the linear PCA baseline on [χ, β].
#include <torch/types.h>

#include "motionspace/body/body_model.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/model/cvae.h"

namespace motionspace {

/// Per-vertex errors of a set of reconstructions.
struct ReconstructionError {
  double mean_mm = 0;        ///< mean Euclidean vertex distance, millimetres
  double squared_m2 = 0;     ///< the paper's (1/nk)·Σ‖M − M̂‖², m²
  torch::Tensor per_motion_mm;  ///< [S] mean over anchors and vertices
  torch::Tensor per_anchor_mm;  ///< [N] mean over motions and vertices (the per-frame breakdown)
  torch::Tensor per_vertex_mm;  ///< [V] mean over motions and anchors (group by joint with `per_joint_mm`)
};

/// Per-joint breakdown: the mean of per-vertex errors over the vertices each joint skins most.
/// @param[in] per_vertex_mm [V] @param[in] weights [V,J] skinning weights @return [J] (NaN where a joint owns no vertex)
torch::Tensor per_joint_mm(const torch::Tensor& per_vertex_mm, const torch::Tensor& weights);

/// Error between anchor meshes of (theta, gamma, betas) and of reconstructed (theta_hat, gamma_hat, betas),
/// evaluated in batches. All [S,…] tensors. `vertex_ids` restricts to a vertex subset.
ReconstructionError vertex_error(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma,
                                 const torch::Tensor& theta_hat, const torch::Tensor& gamma_hat, const torch::Tensor& betas,
                                 int64_t batch = 16, const torch::Tensor& vertex_ids = {});

/// Encodes (μ) and decodes every motion of `data` (eval mode, no gradients). @return χ̂ [S,…]
DecodedMotion reconstruct(CvaeImpl& model, const AnchoredDataset& data, torch::Device device, int64_t batch = 64);

/// Linear PCA on [χ, β] (each feature standardised on the training set), Section 4.2's baseline.
class PcaBaseline {
 public:
  /// Fits `components` principal directions on a training set.
  PcaBaseline(const AnchoredDataset& train, int64_t components);
  /// Projects [χ, β] and reconstructs χ (β is then replaced by the true β, as in the paper).
  DecodedMotion reconstruct(const AnchoredDataset& data) const;
  /// Coefficients of motions [S,K] and back; used for interpolation in PCA space.
  torch::Tensor project(const AnchoredDataset& data) const;
  /// χ of coefficients [S,K] (any device the baseline is on; differentiable in them).
  DecodedMotion decode(const torch::Tensor& coefficients) const;
  int64_t components() const { return basis_.size(1); }
  /// Standard deviation of each coefficient over the training set [K]: whitens the space for optimisation.
  const torch::Tensor& coefficient_std() const { return coefficient_std_; }
  /// Moves the baseline to `device` (for decoding there without copies).
  void to(torch::Device device);

 private:
  torch::Tensor features(const AnchoredDataset& data) const;
  torch::Tensor mean_, std_, basis_, coefficient_std_;  // [D], [D], [D,K], [K]
  int64_t N_ = 0, J_ = 0, NB_ = 0;
};

}  // namespace motionspace
