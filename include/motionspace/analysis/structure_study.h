#pragma once
/// @file structure_study.h
/// The protocol of `eval structure` (Section 4.3, Fig. 1), as a library function: how well every
/// labelling a dataset carries (its labels and text attributes, e.g. style) clusters in four
/// feature spaces — the latent μ, μ in posterior units, the PCA baseline's coefficients and raw
/// χ — by silhouette and k-NN accuracy cross-validated by source, and, when the motions are held
/// out from a run's training split, by k-NN against that split (with its confusion matrix in μ).
/// The command line, `report` and Python (`motionspace.analysis.structure`) all call it.
#include <nlohmann/json_fwd.hpp>
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/data/motion_dataset.h"
#include "motionspace/model/cvae.h"
#include "motionspace/option_table.h"

namespace motionspace {

/// Options of `study_structure`.
struct StructureStudyOptions {
  int neighbours = 5;  ///< k of the k-NN accuracies
  int folds = 5;       ///< cross-validation folds (whole sources per fold)
  uint64_t seed = 0;   ///< of the folds
  /// Its fields, for the command line, Python and JSON (option_table.h).
  static const OptionTable<StructureStudyOptions>& table();
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// One feature space's scores for one labelling.
struct SpaceScores {
  std::string space;                  ///< "latent", "latent_scaled", "pca" or "raw_chi"
  double silhouette = 0;
  double knn_accuracy = 0;            ///< cross-validated by source
  double knn_heldout_accuracy = -1;   ///< against the training split; < 0 when not measured
};

/// One labelling's results.
struct LabellingStructure {
  std::string name;                     ///< "label" or a text attribute
  std::vector<std::string> classes;     ///< sorted class names of the motions
  std::vector<int64_t> motion_class;    ///< [S] index into `classes`
  std::vector<SpaceScores> spaces;      ///< latent, latent_scaled, pca, raw_chi
  std::vector<double> latent_knn_accuracy_by_class;  ///< [C] the cross-validated k-NN accuracy in μ of each class
  std::vector<double> latent_knn_heldout_accuracy_by_class;  ///< [C] the held-out one (empty when not measured)
  torch::Tensor lda_2d;                 ///< [S,2] μ projected on this labelling's Fisher discriminants (`lda_2d`)
  bool lda_fitted_on_training = false;  ///< the discriminants were fitted on the training split's μ (else on these motions)
  /// The held-out confusion in μ (empty when not measured): classes over both sets, counts [C,C].
  std::vector<std::string> confusion_classes;
  torch::Tensor confusion;
};

/// What `study_structure` measures.
struct StructureStudy {
  int64_t motions = 0, pca_components = 0, raw_chi_features = 0;
  int64_t heldout_reference_motions = 0;  ///< the training motions the held-out k-NN used (0: not measured)
  StructureStudyOptions options;
  std::vector<LabellingStructure> labellings;  ///< those with at least two classes
  torch::Tensor mu_2d, scaled_2d;              ///< [S,2] first two principal components of μ and of μ/σ̄ (Fig. 1)
  /// The `eval structure` metrics: `labellings.<name>.{<space>.{silhouette, knn5_accuracy,
  /// knn5_heldout_accuracy, knn5_heldout_confusion}, latent.knn5_[heldout_]accuracy_by_class, classes,
  /// lda_fitted_on}`, `heldout_reference_motions`,
  /// `motions`, `pca_components`, `raw_chi_features`.
  nlohmann::json to_json() const;
  /// The table the command prints: silhouette / k-NN accuracy per labelling and space, the
  /// held-out accuracies and the confusion matrices.
  std::string brief_report() const;
};

/// Runs the protocol on `data` for a trained model.
/// @param[in] model       eval mode, on `device`
/// @param[in] data        the motions studied (at least 4)
/// @param[in] train_part  the run's training split (`split_by_source(…).first`): the PCA baseline
///                        is fitted on it with `pca_components` components, and it is the held-out
///                        reference when no motion of `data` shares a source with it
/// @throws std::invalid_argument for fewer than 4 motions
StructureStudy study_structure(CvaeImpl& model, const AnchoredDataset& data, const AnchoredDataset& train_part, int64_t pca_components,
                               torch::Device device, const StructureStudyOptions& options = {});

}  // namespace motionspace
