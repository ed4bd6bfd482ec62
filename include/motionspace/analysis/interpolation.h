#pragma once
/// @file interpolation.h
/// Interpolation between two motions (Section 4.3, Fig. 4): ours decodes
/// ((1 − k)·z_s + k·z_t, (1 − k)·β_s + k·β_t) (`interpolate_motions` in cvae.h); the two baselines
/// are here. All three return the motions at k = 0, 1/(K−1), …, 1 and the interpolated β.
#include <torch/types.h>

#include <utility>

#include "motionspace/analysis/reconstruction.h"
#include "motionspace/model/cvae.h"

namespace motionspace {

/// The per-frame baseline: per anchor, SLERP between the joint rotations, linear between the
/// global translations, the timestamps and β.
/// @param[in] theta [2,N,J,6] @param[in] gamma [2,N,3] @param[in] tau [2,N] @param[in] betas [2,NB] (start, target)
/// @param[in] steps K ≥ 2 @return {motions [K,…], betas [K,NB]}
std::pair<DecodedMotion, torch::Tensor> slerp_interpolation(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau,
                                                            const torch::Tensor& betas, int64_t steps);

/// The linear baseline: linear between the PCA coefficients of [χ, β] (Section 4.2's model), β linear.
/// @param[in] pair a dataset of two motions (start, target) @param[in] steps K ≥ 2
std::pair<DecodedMotion, torch::Tensor> pca_interpolation(const PcaBaseline& pca, const AnchoredDataset& pair, int64_t steps);

}  // namespace motionspace
