#pragma once
/// @file interpolation.h
/// Interpolation between two motions (Section 4.3, Fig. 4): ours decodes
/// ((1 − k)·z_s + k·z_t, (1 − k)·β_s + k·β_t) (`interpolate_motions` in cvae.h); the two baselines
/// are here. All three return the motions at k = 0, 1/(K−1), …, 1 and the interpolated β.
#include <torch/types.h>

#include <string>
#include <utility>
#include <vector>

#include "motionspace/analysis/motion_quality.h"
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

/// One method's interpolation of a pair, with its quality measures.
struct InterpolatedPair {
  std::string method;      ///< "ours", "pca" or "slerp"
  DecodedMotion motion;    ///< [K,…] at k = 0, 1/(K−1), …, 1
  torch::Tensor betas;     ///< [K,NB]
  MotionQuality quality;   ///< per k
};

/// The comparison `eval interpolate` reports (Section 4.3, Fig. 4): ours, the PCA baseline and
/// per-frame SLERP between the same two motions, each measured on the ground of the real ones.
struct InterpolationComparison {
  std::vector<InterpolatedPair> methods;  ///< ours, pca, slerp
  MotionQuality reference;                ///< the start and target motions themselves
  double ground_y = 0;                    ///< the ground the measures use (`estimate_ground` of the real pair)
  const InterpolatedPair& get(const std::string& method) const;
};

/// Interpolates `pair` (start, target) in `steps` values of k with the three methods and measures
/// each (foot skating, penetration, jerk, duration: `motion_quality`).
/// @param[in] model the motion space (on `body`'s device) @param[in] pca the linear baseline
InterpolationComparison compare_interpolations(CvaeImpl& model, const PcaBaseline& pca, BodyModelImpl& body, const AnchoredDataset& pair,
                                               int64_t steps);

/// Mean over the interior values of k (0 < k < 1): the endpoints are reconstructions, not interpolations. @param[in] t [K]
double interior_mean(const torch::Tensor& t);
/// Whether a quantity over k changes monotonically from k = 0 to k = 1 (tolerance 1e-3). @param[in] d [K]
bool changes_monotonically(const torch::Tensor& d);

}  // namespace motionspace
