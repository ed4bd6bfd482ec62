#pragma once
/// @file makehuman.h
/// A free SMPL-layout body model built from MakeHuman / MPFB2 assets (CC0): the HM08 base mesh,
/// its macro targets and the `game_engine` rig with skinning weights.
///
/// Steps (`build_makehuman_body`):
///  1. the base mesh (`3dobjs/base.obj`, decimetres, Y up, facing +Z, A-pose): the `body` group
///     only, helper geometry (tights, eyes, teeth, joint cubes…) dropped, quads split, metres;
///  2. bodies sampled over the macro modifiers (gender, age over adults, muscle, weight, height,
///     proportions, race) with MakeHuman's blending rules: each modifier value gives weights to
///     its two neighbouring targets (piecewise linear over the parts of `macro.json`), and a
///     combined target (`universal-female-young-averagemuscle-minweight`, `…-maxheight`,
///     `…-idealproportions`, `african-female-young`) weighs the product of its modifiers' weights;
///  3. the SMPL 24 joints of every sample placed as the rig places the game_engine bone heads
///     (mean of a helper joint cube or of listed vertices): pelvis, thigh, calf, foot, ball,
///     spine_01…03, neck_01, head, clavicle, upperarm, lowerarm, hand; SMPL's hand joint at the
///     middle finger's base, the fingers' weights folded into it;
///  4. every sample turned from the A-pose into the SMPL T-pose by linear blend skinning (arms
///     horizontal, elbows and wrists straight);
///  5. the template and shape blend shapes as PCA of the T-posed samples (β ~ N(0, I)), ordered by
///     variance, the explained variance of each component recorded in `shape_names`;
///  6. a joint regressor: for each joint an affine combination of the nearest body vertices,
///     fitted by least squares over the samples so that joints follow the shape as the rig's
///     joint cubes do (the cubes themselves are helper geometry and are dropped);
///  7. skinning weights of the 53 game_engine bones merged onto the 24 joints and normalised.
#include <cstdint>
#include <string>
#include <vector>

#include "motionspace/body/body_model.h"

namespace motionspace {

/// Options of `build_makehuman_body`.
struct MakeHumanOptions {
  int shape_dims = 16;          ///< K, shape coefficients kept
  int samples = 400;            ///< bodies sampled over the macro modifiers for the PCA
  int heldout = 50;             ///< further samples, only to measure the PCA and regressor errors
  uint64_t seed = 0;            ///< sampling seed
  double age_min = 0.34;        ///< MakeHuman age value of 18 years (0.5 = 25 y, 1 = 90 y)
  double age_max = 0.77;        ///< … of 60 years
  int regressor_vertices = 24;  ///< nearest body vertices per joint in the regressor
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// What the build measured.
struct MakeHumanReport {
  int64_t vertices = 0, faces = 0, boundary_edges = 0, boundary_loops = 0;
  std::vector<double> explained_variance;  ///< fraction per kept component
  double heldout_pca_mm = 0.0;             ///< mean vertex error of held-out samples projected on the K components
  double heldout_pca_max_mm = 0.0;
  double regressor_mm = 0.0;               ///< mean joint error of the regressor on held-out samples
  double seconds = 0.0;
  std::string brief_report() const;
};

/// Builds the model from an MPFB2 asset folder (`3dobjs/`, `targets/`, `rigs/standard/`).
/// @throws ParseError naming the asset file and position when an asset is missing or malformed
BodyModelData build_makehuman_body(const std::string& assets, const MakeHumanOptions& options = {}, MakeHumanReport* report = nullptr);

}  // namespace motionspace
