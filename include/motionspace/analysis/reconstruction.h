#pragma once
/// @file reconstruction.h
/// Reconstruction error of Section 4.2: the per-vertex error of the anchor meshes
/// F(D(E(χ)), β) against F(χ, β), and the linear PCA baseline on [χ, β].
#include <nlohmann/json_fwd.hpp>
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/model/cvae.h"
#include "motionspace/model/pca_baseline.h"
#include "motionspace/motion/vertex_error.h"

namespace motionspace {

/// Encodes (μ) and decodes every motion of `data` (eval mode, no gradients). @return χ̂ [S,…]
DecodedMotion reconstruct(CvaeImpl& model, const AnchoredDataset& data, torch::Device device, int64_t batch = 64);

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
  /// The `eval recon` metrics: `motions`, `pca_components`, `pca_training_motions` and
  /// `models.<key>` (`reconstruction_error_json` of each row). @param[in] weights the body's skinning weights [V,J]
  nlohmann::json to_json(const torch::Tensor& weights) const;
};

/// One error's metrics: `mean_mm`, `median_mm`, `squared_m2`, `box_mm` (Tukey's box of the
/// per-motion means), `per_motion_mm`, `per_frame_mm` (per anchor) and `per_joint_mm` (SMPL joint
/// names; each vertex counted for the joint that skins it most). @param[in] weights [V,J]
nlohmann::json reconstruction_error_json(const ReconstructionError& e, const torch::Tensor& weights);

/// Runs the protocol for the run in `run_dir` (its best.pt and phase1_best.pt).
/// @param[in] body          the run's body model
/// @param[in] train_part    the run's training split (`split_by_source(data, config).first`)
/// @param[in] heldout       motions none of whose sources were trained on
/// @param[in] device        where to evaluate
ReconstructionComparison compare_reconstruction(BodyModelImpl& body, const std::string& run_dir, const AnchoredDataset& train_part,
                                                const AnchoredDataset& heldout, torch::Device device);

}  // namespace motionspace
