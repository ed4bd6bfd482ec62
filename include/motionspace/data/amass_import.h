#pragma once
/// @file amass_import.h
/// AMASS npz files (SMPL, SMPL-H or SMPL-X parameters) as raw motions of the motion representation.
///
/// Joint mapping: `poses` holds 3 axis-angle values per joint in the model's own order. Joints
/// 0–21 (pelvis = global orientation, then left_hip … right_wrist) are identical in SMPL (72
/// values, 24 joints), SMPL-H (156, 52 joints) and SMPL-X (165, 55 joints) and are taken as they
/// are (`poses[:, 0:66]`). SMPL's joints 22–23 (left_hand, right_hand) are `poses[:, 66:72]` for
/// SMPL; SMPL-H/X have no such joints there (66+ are fingers, resp. jaw, eyes and fingers), so
/// they get the identity. Fingers, jaw and eyes are dropped.
///
/// Axes: AMASS is Z up; the project is Y up. The whole body is turned by R_c = R_x(−90°),
/// (x, y, z) ↦ (x, z, −y): the root rotation becomes R_c·R₀ and, because SMPL rotates the root
/// about the pelvis J₀(β), the translation becomes R_c·(γ + J₀) − J₀ (J₀ of the body used, with
/// the file's β). Files this project writes carry `up_axis = "y"` and are not turned.
#include <string>
#include <vector>

#include "motionspace/data/motion_dataset.h"

namespace motionspace {

class BodyModelImpl;

/// Options of the AMASS importer.
struct AmassImportOptions {
  double fps = 0.0;            ///< resample to this rate; 0 = keep `mocap_framerate`
  std::string up = "auto";     ///< "auto" (the file's `up_axis`, else "z"), "z" or "y"
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// Reads one AMASS npz. Keys: `poses [T,72|156|165]`, `trans [T,3]`, `betas [K]` (all kept,
/// e.g. 16), `gender` (optional), `mocap_framerate` or `mocap_frame_rate`. The label comes from
/// the file name (file_labels.h), the source is the path as given.
/// @param[in] body gives J₀(β) for the axis change (its first min(K, NB) coefficients)
/// @throws ParseError naming the file and the key
RawMotion load_amass(const std::string& path, BodyModelImpl& body, const AmassImportOptions& options = {},
                     std::string* gender = nullptr);

/// Imports many files into one raw dataset (text attribute `gender`). β are zero-padded to the
/// longest β of the files.
RawDataset import_amass(const std::vector<std::string>& files, BodyModelImpl& body, const AmassImportOptions& options = {});

}  // namespace motionspace
