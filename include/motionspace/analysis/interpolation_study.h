#pragma once
/// @file interpolation_study.h
/// The protocol of `eval interpolate` (Section 4.3, Fig. 4) as a library function: pairs of the
/// data's motions (given by selectors, or every standard pair the data has: run/walk, turns,
/// styles), each interpolated by ours, the PCA baseline and per-frame SLERP
/// (`compare_interpolations`) and measured. The command line adds the figures and viewer sites;
/// Python calls it as `motionspace.analysis.interpolation`.
#include <nlohmann/json_fwd.hpp>

#include <string>
#include <vector>

#include "motionspace/analysis/interpolation.h"

namespace motionspace {

/// One pair: the selectors (`select_motion`) and the motions they chose.
struct InterpolationPairSpec {
  std::string from, to;
  int64_t from_index = 0, to_index = 0;
  /// "<from>_to_<to>" with ':' as '-' (file names).
  std::string name() const;
};

/// The pair `from` → `to` when both are given, else every standard pair the data has.
/// @throws ParseError (field "labels") naming `where` when none is there
std::vector<InterpolationPairSpec> interpolation_pairs(const AnchoredDataset& data, const std::string& from, const std::string& to,
                                                       const std::string& where);

/// One pair's motions and the three methods' interpolations with their measures.
struct InterpolatedPairStudy {
  InterpolationPairSpec spec;
  AnchoredDataset motions;  ///< the two motions (start, target)
  InterpolationComparison comparison;
};

/// What `study_interpolation` measures.
struct InterpolationStudy {
  int64_t steps = 0;           ///< values of k in [0, 1]
  int64_t pca_components = 0;
  std::vector<InterpolatedPairStudy> pairs;
  /// `steps`, `pca_components`, `pairs[]` with each pair's `name`, `from`, `to`, `k`, `ground_y`,
  /// `reference` and `methods.<ours|pca|slerp>` (measures over k, `duration_monotone`, `interior_mean`).
  nlohmann::json to_json() const;
  /// The table the command prints: per pair and method, the duration at k = 0 → 1 and the
  /// interior means of skating, penetration and jerk.
  std::string brief_report() const;
};

/// Interpolates every pair in `steps` values of k (≥ 3) with ours, PCA and SLERP.
/// @param[in] model eval mode, on `body`'s device @param[in] pca the baseline on the run's training split
InterpolationStudy study_interpolation(CvaeImpl& model, const PcaBaseline& pca, BodyModelImpl& body, const AnchoredDataset& data,
                                       const std::vector<InterpolationPairSpec>& pairs, int64_t steps);

}  // namespace motionspace
