#pragma once
/// @file generation.h
/// How well samples of a motion space match real motions — the question the paper's title asks
/// (motion *generation*) and which reconstruction does not answer. Every score compares sets of
/// motions in one fixed feature space that does not depend on the model being scored:
///
///  * features: χ = [Θ, Γ, 𝒯] flattened (Θ through its rotations back to 6D, so that the free
///    scale of a decoder's raw 6D output does not count), each coordinate standardised over the *training* motions,
///    each of the three blocks scaled so that it carries a third of the total variance (the 6D
///    rotations would otherwise outnumber the path and timing 48 to 1), then projected on the
///    leading principal directions of the training motions (`GenerationOptions::feature_dims`);
///  * Fréchet distance (FID, Heusel et al. 2017): ‖m₁ − m₂‖² + tr(Σ₁ + Σ₂ − 2(Σ₁Σ₂)^½) between the
///    Gaussians fitted to two sets' features;
///  * precision and recall (Kynkäänniemi et al. 2019): a set's manifold is the union of balls
///    around its points, each of radius the distance to its k-th nearest neighbour in the set;
///    precision = share of samples inside the real manifold, recall = share of real motions inside
///    the samples' manifold;
///  * diversity: the mean distance between two different motions of a set (all pairs);
///  * novelty: the median distance from a sample to its nearest training motion, next to the same
///    for the held-out motions — near 0 a model replays its training set, near 1 its samples are
///    as new as unseen recordings, far above 1 they leave the data;
///  * the distributions a viewer sees first: duration τₙ, horizontal root displacement
///    ‖(γₙ − γ₁)ₓ𝓏‖ and the pelvis height range max γ_y − min γ_y.
#include <torch/types.h>

#include <string>

#include "motionspace/model/cvae.h"
#include "motionspace/option_table.h"

namespace motionspace {

/// Options of `GenerationFeatures` and `generation_score`.
struct GenerationOptions {
  int64_t feature_dims = 32;  ///< principal directions of the training motions the features keep (at most S − 1)
  int64_t neighbours = 3;     ///< k of the precision/recall manifolds (Kynkäänniemi et al. use 3)
  /// Its fields, for the command line, Python and JSON (option_table.h).
  static const OptionTable<GenerationOptions>& table();
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// The fixed feature space: standardisation, block balance and principal directions of χ from a
/// training set.
class GenerationFeatures {
 public:
  /// @param[in] train motions theta [S,N,J,6], gamma [S,N,3], tau [S,N] (S ≥ 3)
  GenerationFeatures(const DecodedMotion& train, const GenerationOptions& options = {});
  /// Features of motions. @return [S,K] float64 on the CPU
  torch::Tensor operator()(const DecodedMotion& motions) const;
  int64_t dims() const { return basis_.size(1); }

 private:
  torch::Tensor flatten(const DecodedMotion& m) const;  // standardised, block-balanced [S,D]
  torch::Tensor mean_, scale_, basis_;                  // [D], [D], [D,K]
  int64_t theta_size_ = 0, gamma_size_ = 0;
};

/// Percentiles 10, 50 and 90 of a per-motion quantity.
struct Percentiles {
  double p10 = 0, p50 = 0, p90 = 0;
  static Percentiles of(const torch::Tensor& values);  ///< @param[in] values [S]
};

/// The distributions of one set of motions (`motion_statistics`).
struct MotionStatistics {
  Percentiles duration_s, displacement_m, pelvis_range_m;
};
/// @param[in] m motions [S,…] @return their duration, root displacement and pelvis height range
MotionStatistics motion_statistics(const DecodedMotion& m);

/// Scores of a set of samples against real motions (all distances in feature units).
struct GenerationScore {
  double fid = 0;                  ///< samples vs the real (held-out) motions
  double reference_fid = 0;        ///< the training motions vs the same real motions: what real data scores
  double precision = 0, recall = 0;
  /// Precision and recall of the training motions against the same real motions: what real data
  /// scores with this k and these set sizes (a small held-out set has sparse balls).
  double reference_precision = 0, reference_recall = 0;
  double diversity = 0;            ///< of the samples
  double data_diversity = 0;       ///< of the real motions
  double nearest_train = 0;        ///< median distance from a sample to its nearest training motion
  double data_nearest_train = 0;   ///< the same for the real motions
  MotionStatistics samples, data;  ///< the distributions side by side
  int64_t sample_count = 0, data_count = 0, train_count = 0, feature_dims = 0;
  /// Lines: FID (and the reference), precision, recall, diversity, the medians of the distributions.
  std::string brief_report() const;
};

/// Scores `samples` against `real` (held-out) motions in the feature space of `train`.
/// @param[in] train the motions the model was trained on (fixes the features, and the reference FID)
/// @param[in] real held-out motions @param[in] samples generated motions
GenerationScore generation_score(const DecodedMotion& train, const DecodedMotion& real, const DecodedMotion& samples,
                                 const GenerationOptions& options = {});

/// The pieces, for tests and other protocols.
/// Fréchet distance between Gaussians fitted to two feature sets. @param[in] a [S₁,K] @param[in] b [S₂,K]
double frechet_distance(const torch::Tensor& a, const torch::Tensor& b);
/// {precision, recall} of `fake` against `real` with k-th-neighbour balls. @param[in] real [S₁,K] @param[in] fake [S₂,K]
std::pair<double, double> precision_recall(const torch::Tensor& real, const torch::Tensor& fake, int64_t k);
/// Mean distance between two different rows. @param[in] x [S,K], S ≥ 2
double mean_pairwise_distance(const torch::Tensor& x);
/// Median over the rows of x of the distance to the nearest row of `reference`. @param[in] x [S,K] @param[in] reference [R,K]
double median_nearest_distance(const torch::Tensor& x, const torch::Tensor& reference);

}  // namespace motionspace
