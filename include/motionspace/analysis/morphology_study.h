#pragma once
/// @file morphology_study.h
/// The protocol of `eval morphology` (Section 4.4, Fig. 5) as a library function: z* = μ of one
/// motion of the data (by default its most typical run), β̄ and σ from the data's bodies (or
/// β ~ N(0, I)), `morphology_effect` along the chosen shape components, and where the motion
/// responds: the gradient by body part (legs, arms, torso, head) and by joint. The command line
/// adds the figures; Python calls it as `motionspace.analysis.morphology`.
#include <nlohmann/json_fwd.hpp>
#include <torch/types.h>

#include <string>
#include <vector>

#include "motionspace/analysis/morphology.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/option_table.h"

namespace motionspace {

/// Options of `study_morphology`.
struct MorphologyStudyOptions {
  std::string motion;                        ///< z*'s motion (`select_motion`); empty: "run" when the data has one, else the first
  std::vector<int64_t> components = {0, 1};  ///< shape components (0-based)
  double sigmas = 3.0;                       ///< β = β̄ ± sigmas·σ_c·e_c
  std::string beta_scale = "data";           ///< "data": β̄ and σ_c of the data's bodies; "unit": β̄ = 0, σ = 1
  /// Its fields but `components`, a list, which the command line and Python take 1-based.
  static const OptionTable<MorphologyStudyOptions>& table();
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// What `study_morphology` measures.
struct MorphologyStudy {
  std::string selector, label, source;  ///< z*'s motion: the selector used and what it chose
  int64_t index = 0;
  std::string beta_scale;
  MorphologyOptions effect_options;     ///< as passed to `morphology_effect` (β̄, σ, components)
  int64_t beta_dims = 0;                ///< the β the decoder reads
  MorphologyEffect effect;
  std::vector<std::string> shape_names;  ///< of the body's shape components
  torch::Tensor weights;                 ///< [V,J] the body's skinning weights (vertices to parts and joints)
  /// `motion`, `sigmas`, `beta_scale`, `beta_mean`, `gradient` (what it is), `components[]` with
  /// `component` (1-based), `sigma`, `name`, `gradient_mm_per_unit`, `gradient_local_mm_per_unit`,
  /// `gradient_by_part_mm`, `gradient_by_joint_mm`, and `minus`/`plus` (`beta_offset`,
  /// `duration_s`, `distance_to_swap_mm`).
  nlohmann::json to_json() const;
  /// `MorphologyEffect::brief_report` and the gradient by body part per component.
  std::string brief_report() const;
};

/// Runs the protocol. @param[in] model eval mode, on `body`'s device @param[in] beta_dim the decoder's dim β
/// @throws ParseError (field "--motion") when the selector matches nothing
MorphologyStudy study_morphology(CvaeImpl& model, BodyModelImpl& body, const AnchoredDataset& data, int64_t beta_dim,
                                 const MorphologyStudyOptions& options = {});

}  // namespace motionspace
