#pragma once
/// @file generation_study.h
/// The protocols of `eval generation` and `eval plausibility` (docs/plausibility.md) as library
/// functions: the rows they compare (ours from the run's prior and from N(0, I), the PCA baseline's
/// samples, reconstructions, interpolation midpoints, planted variants), drawn the same way for the
/// command line, `report` and Python (`motionspace.analysis.generation`, `.plausibility`).
#include <nlohmann/json_fwd.hpp>
#include <torch/types.h>

#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "motionspace/analysis/generation.h"
#include "motionspace/analysis/motion_quality.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/train/trainer.h"

namespace motionspace {

class BodyModelImpl;

/// Options of `study_generation` and `study_plausibility`.
struct GenerationStudyOptions {
  int64_t samples = 0;               ///< motions sampled per row; 0: max(200, the data's count)
  uint64_t seed = 0;                 ///< of the samples (PCA: seed + 1, interpolation pairs: seed + 2)
  int64_t interpolation_pairs = 64;  ///< random pairs of the data whose midpoints (k = ½) are rows of the plausibility study
  GenerationOptions scoring;         ///< the generation score's feature space and neighbours
  /// Its fields, for the command line, Python and JSON (option_table.h).
  static const OptionTable<GenerationStudyOptions>& table();
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// The rows of `eval generation`.
struct GenerationStudy {
  GenerationScore ours;           ///< z from the run's prior
  GenerationScore ours_standard;  ///< z ~ N(0, I), the paper's sampling
  std::optional<GenerationScore> ours_mixture;  ///< z from the fitted mixture, when the run samples its aggregate posterior
  GenerationScore pca;            ///< the PCA baseline's samples
  std::string prior;              ///< the prior's description
  int64_t train_count = 0;
  int64_t feature_dims = 0;
  /// `generation` (ours, with `prior`), `rows.{ours, ours_standard_normal, pca[, ours_mixture]}`, `features`.
  nlohmann::json to_json() const;
  std::string brief_report() const;
};

/// Scores samples of the model (from its prior and from N(0, I)) and of the PCA baseline against
/// `data`, in the feature space fitted on `train_part`, with bodies as `motionspace sample` draws
/// them (the training bodies; the data's in order for a prior that keeps none).
/// @param[in] trained the run (model on `body`'s device, eval mode) @param[in] data at least 8 motions
GenerationStudy study_generation(TrainedModel& trained, BodyModelImpl& body, const AnchoredDataset& data, const AnchoredDataset& train_part,
                                 const GenerationStudyOptions& options = {});

/// The rows of `eval plausibility`, in order: ground_truth, reconstruction, samples, pca_samples,
/// interp_ours, interp_pca, interp_slerp, samples_planted, interp_ours_planted, and samples_mixture
/// (the fitted mixture's samples, drawn the same way) when the run samples its aggregate posterior.
struct PlausibilityStudy {
  double floor_y = 0;  ///< `estimate_floor` of the data, one floor for every row
  double fps = 30;
  int64_t interpolation_pairs = 0;
  std::vector<std::tuple<std::string, PlausibilityReport, int64_t>> rows;  ///< name, measures, motions
  /// `floor_y`, `interpolation_pairs`, `plausibility.<row>.{<measure>, anchors.<measure>, motions}`.
  nlohmann::json to_json() const;
  /// One line per row: the playback means (anchors in brackets).
  std::string brief_report() const;
};

/// Measures foot plausibility of every row on the data's floor.
PlausibilityStudy study_plausibility(TrainedModel& trained, BodyModelImpl& body, const AnchoredDataset& data, const AnchoredDataset& train_part,
                                     const GenerationStudyOptions& options = {});

}  // namespace motionspace
