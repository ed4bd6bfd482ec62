#pragma once
/// @file vertex_error.h
/// The per-vertex error of Section 4.2 between two sets of anchored motions on one body: the
/// anchor meshes F(χ̂, β) against F(χ, β). Training's validation, every evaluation and `report`
/// measure with it, so they agree.
#include <torch/types.h>

#include "motionspace/body/body_model.h"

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

}  // namespace motionspace
