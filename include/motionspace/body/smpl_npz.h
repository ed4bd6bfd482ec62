#pragma once
/// @file smpl_npz.h
/// The SMPL-family `model.npz` layout that AMASS and smplx use: `v_template [V,3]`,
/// `shapedirs [V,3,NB]`, `posedirs [V,3,P]`, `J_regressor [J,V]` (dense), `weights [V,J]`,
/// `kintree_table [2,J]`, `f [F,3]`. SMPL (24 joints), SMPL-H (52) and SMPL-X (55) are told apart
/// by the joint count. Any body model (the procedural one included) can be saved in it.
#include <string>

#include "motionspace/body/body_model.h"

namespace motionspace {

/// Loads a SMPL/SMPL-H/SMPL-X `model.npz`.
/// @param[in] path       the npz file
/// @param[in] num_betas  shape coefficients to keep (≤ 0: min(16, available))
/// @return the model data; throws ParseError naming the file and the offending key
BodyModelData load_smpl_npz(const std::string& path, int num_betas = 0);

/// Writes `data` in the same layout (plus `joint_names`, `shape_names`, `kind`), atomically.
void save_body_model_npz(const BodyModelData& data, const std::string& path);

/// Joint names of SMPL (24), SMPL-H (52) or SMPL-X (55) for a joint count; empty otherwise.
std::vector<std::string> smpl_family_joint_names(int64_t num_joints);

}  // namespace motionspace
