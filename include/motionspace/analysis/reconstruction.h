#pragma once
/// @file reconstruction.h
/// Reconstruction error of Section 4.2: the per-vertex error of the anchor meshes
/// F(D(E(χ)), β) against F(χ, β), and the linear PCA baseline on [χ, β].
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/model/cvae.h"

namespace motionspace {

/// Per-vertex errors of a set of reconstructions.
struct ReconstructionError {
  double mean_mm = 0;        ///< mean Euclidean vertex distance, millimetres
  double median_mm = 0;      ///< median over motions of each motion's mean (the Tukey box's median)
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

/// One model's row of the held-out comparison.
struct ReconstructionRow {
  std::string key;    ///< "pca", "linear_start", "ours_phase1" or "ours" (JSON keys)
  std::string name;   ///< for tables and figures, e.g. "PCA (72 dims)"
  ReconstructionError error;
};

/// Section 4.2's held-out protocol, the one every command that reports reconstruction uses
/// (`train`, `eval recon`, `demo`): each row's per-vertex error on the same held-out motions.
struct ReconstructionComparison {
  /// In this order: PCA on [χ, β] with dim z + dim β components fitted on the run's training split;
  /// the linear start the residual model begins from, before any step (`initial_model` on the same
  /// split; "residual" architecture only); the best phase-1 model; the best model (phase 2).
  std::vector<ReconstructionRow> rows;
  int64_t pca_components = 0;
  int64_t training_motions = 0;  ///< the training split PCA and the linear start were fitted on
  int64_t heldout_motions = 0;
  /// The row with `key`; throws std::out_of_range when absent.
  const ReconstructionError& at(const std::string& key) const;
  /// One line per row: mean and median (mm), and the change against PCA and the linear start.
  std::string brief_report() const;
};

/// Runs the protocol for the run in `run_dir` (its best.pt and phase1_best.pt).
/// @param[in] body          the run's body model
/// @param[in] train_part    the run's training split (`split_by_source(data, config).first`)
/// @param[in] heldout       motions none of whose sources were trained on
/// @param[in] device        where to evaluate
ReconstructionComparison compare_reconstruction(BodyModelImpl& body, const std::string& run_dir, const AnchoredDataset& train_part,
                                                const AnchoredDataset& heldout, torch::Device device);

}  // namespace motionspace
