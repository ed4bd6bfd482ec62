#pragma once
/// @file bvh_retarget.h
/// BVH → body model: forward kinematics of a BVH skeleton, joint-name maps onto the SMPL joints,
/// and the fit of the body parameters to the BVH joint positions — the SMPL⁻¹ of Section 3.1
/// (a raw frame ↦ θ, γ, β).
///
/// The fit (`retarget_bvh`) minimises over one β per sequence and θ_t, γ_t per frame
///   E = Σ_t Σ_j ‖J_j(θ_t, β) + γ_t − P_tj‖² / (T·M)          (mapped joints j, M of them)
///     + λ_smooth Σ_t ‖θ_{t+1} − 2θ_t + θ_{t−1}‖² / T          (6D rotations, temporal smoothness)
///     + λ_pose Σ_t Σ_j ‖R_tj − I‖² / T + λ_β ‖β‖²             (weak priors for unobserved DOF)
/// with Adam over all frames at once, initialised by a rotation transfer: the root orientation by
/// Kabsch on the hip and spine directions, every other joint by the minimal rotation that turns
/// its rest bone direction into the observed one (twist inherited from the parent).
#include <torch/types.h>

#include <array>
#include <string>
#include <vector>

#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/io/bvh.h"

namespace motionspace {

class BodyModelImpl;

/// Joint positions and global rotations of every BVH joint (End Sites included).
struct BvhKinematics {
  torch::Tensor positions;  ///< [T,J,3] metres, Y up
  torch::Tensor rotations;  ///< [T,J,3,3] global joint orientations
  std::vector<std::string> names;  ///< [J] (End Sites "<parent>_end")
};

/// Forward kinematics of a BVH file (rotation channels compose in file order, R = R_c1·R_c2·R_c3;
/// a position channel replaces that component of the OFFSET).
/// @param[in] bvh   parsed file
/// @param[in] scale metres per file unit
/// @param[in] up    "y" (BVH default) or "z": the file's up axis, converted to Y up
BvhKinematics bvh_forward_kinematics(const BvhFile& bvh, double scale, const std::string& up = "y");

/// The units BVH files come in, as metres per unit: metres, CMU's mocap unit (1/0.45 inch, the
/// original CMU BVH conversion's), inches, centimetres, millimetres.
struct BvhUnit {
  const char* name;
  double metres;
};
const std::vector<BvhUnit>& bvh_units();
/// The name of `metres_per_unit` among `bvh_units()`, or "custom".
std::string bvh_unit_name(double metres_per_unit);

/// Metres per file unit: the unit of `bvh_units()` that makes the skeleton a human's size, i.e.
/// puts the skeleton height (median over frames of the vertical extent of all joints) nearest,
/// by ratio, to `kHumanJointHeightM`. CMU's own unit and inches differ by 2.2×, so a CMU file is
/// no longer read as a 0.45×-size skeleton in inches.
double detect_bvh_scale(const BvhFile& bvh, const std::string& up = "y");
/// The vertical extent of an adult's joints in a standing or walking pose (ankle to head joint,
/// about 1.45 m for a 1.70 m person; the fit's β absorbs the rest).
constexpr double kHumanJointHeightM = 1.45;

/// Which BVH joint drives each SMPL joint ("" = none).
struct SkeletonMap {
  std::string name;                                  ///< "bandai", "cmu", "mixamo", "json", …
  std::array<std::string, kSmplJoints> bvh_joint{};  ///< by SMPL joint index

  int num_mapped() const;
  /// The built-in maps, with alternatives per joint; `resolve` picks names present in a file.
  static const std::vector<std::pair<std::string, std::array<std::vector<std::string>, kSmplJoints>>>& builtin();
  /// A JSON map {"pelvis": "Hips", "left_hip": ["LeftUpLeg", "LeftHip"], …} keyed by SMPL joint
  /// names (smpl_skeleton.h); ParseError on unknown keys or bad values.
  static SkeletonMap from_json(const std::string& path);
  /// The candidate names per SMPL joint of such a JSON map (one or more each; `resolve_skeleton_map`
  /// picks those present in a file). ParseError as `from_json`.
  static std::array<std::vector<std::string>, kSmplJoints> candidates_from_json(const std::string& path);
  /// The map name a JSON map gets ("json:<file name>").
  static std::string json_name(const std::string& path);
};

/// Resolves candidate names against a file's joints (namespace prefixes such as "mixamorig:" are
/// ignored; a BVH joint drives at most one SMPL joint). @return the map with names as in the file
SkeletonMap resolve_skeleton_map(const std::string& name, const std::array<std::vector<std::string>, kSmplJoints>& candidates,
                                 const std::vector<std::string>& bvh_names);

/// Chooses the built-in map that resolves the most joints; throws ParseError naming the file when
/// none resolves the pelvis, hips, knees, ankles, shoulders, elbows and wrists.
SkeletonMap detect_skeleton_map(const BvhFile& bvh);

/// Options of `retarget_bvh`.
struct RetargetOptions {
  double scale = 0.0;           ///< metres per file unit; 0 = detect_bvh_scale
  std::string up = "y";         ///< the file's up axis: "y" or "z"
  int iterations = 150;         ///< Adam iterations over the whole sequence
  double lr = 0.02;             ///< Adam step for rotations (6D) and translation (m)
  double lr_betas = 0.05;       ///< Adam step for β
  bool fit_betas = true;        ///< false: keep `betas` fixed
  std::vector<double> betas;    ///< initial (or fixed) β; empty = zeros
  int num_betas = 0;            ///< β coefficients fitted, 0 = all of the body model
  double smooth_weight = 0.05;  ///< λ_smooth on second differences of the 6D rotations
  double pose_prior = 1e-5;     ///< λ_pose towards the rest pose (twists, unmapped joints)
  double beta_prior = 1e-5;     ///< λ_β
  double fps = 0.0;             ///< resample the result to this rate; 0 = keep the file's rate
  int64_t frames_per_batch = 4096;  ///< `import_bvh` fits files in batches of about this many frames (one iteration's tensors stay in cache)
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// Result of one retargeted file.
struct RetargetResult {
  RawMotion motion;                 ///< SMPL-layout poses, translation, fitted β (Y up, metres)
  std::string map_name;             ///< skeleton map used
  double scale = 0.0;               ///< metres per file unit used
  double mean_mm = 0.0, max_mm = 0.0;  ///< joint position error of the fit over mapped joints and frames
  double init_mean_mm = 0.0;        ///< the same for the rotation-transfer initialisation
  std::array<double, kSmplJoints> joint_mean_mm{};  ///< per SMPL joint (0 where unmapped)
  double seconds = 0.0;             ///< wall time of the fit
  std::string brief_report() const;
};

/// Fits the body to several BVH files that share a skeleton map, as one batched optimisation over
/// all their frames (β per file). The loss is the sum of the per-file losses, each normalised by
/// its frame count, so every file is fitted as if alone. `seconds` is the wall time of the batch.
/// @param[in] files parsed files @param[in] body the body model (its device is used)
/// @param[in] map skeleton map (e.g. detect_skeleton_map)
/// @return one result per file, in order
std::vector<RetargetResult> retarget_bvh(const std::vector<const BvhFile*>& files, BodyModelImpl& body, const SkeletonMap& map,
                                         const RetargetOptions& options = {});
/// One file (see above).
RetargetResult retarget_bvh(const BvhFile& bvh, BodyModelImpl& body, const SkeletonMap& map, const RetargetOptions& options = {});

/// Imports BVH files in parallel (`jobs` worker threads, 0 = hardware threads): parse, choose the
/// map (`map_json` overrides detection), fit; labels from the file names (file_labels.h).
/// @param[out] reports one result per file (motion moved into the dataset), may be null
RawDataset import_bvh(const std::vector<std::string>& files, BodyModelImpl& body, const RetargetOptions& options,
                      const std::string& map_json = "", int jobs = 0, std::vector<RetargetResult>* reports = nullptr);

}  // namespace motionspace
