#pragma once
/// @file lbs.h
/// Linear blend skinning as small pure functions, after smplx's `lbs.py` (Loper et al., SMPL, 2015).
///
/// Symbol legend (used in every shape comment of the project):
///   B batch (frames of all motions in a batch), T frames, N anchors, J joints, V vertices,
///   NB betas (shape coefficients), P pose-corrective features = (J−1)·9, F faces.
#include <torch/types.h>

#include <vector>

namespace motionspace {

/// Shape blend shapes: Σ_l β_l S_l.
/// @param[in] betas      [B,NB]
/// @param[in] shapedirs  [V,3,NB]
/// @return offsets       [B,V,3]
torch::Tensor blend_shapes(const torch::Tensor& betas, const torch::Tensor& shapedirs);

/// Joint regression J = 𝒥 v.
/// @param[in] J_regressor [J,V]
/// @param[in] vertices    [B,V,3]
/// @return joints         [B,J,3]
torch::Tensor vertices_to_joints(const torch::Tensor& J_regressor, const torch::Tensor& vertices);

/// Pose-corrective blend shapes from (R_j − I) of every non-root joint.
/// @param[in] rotations [B,J,3,3]
/// @param[in] posedirs  [P,V*3], P = (J−1)·9
/// @return offsets      [B,V,3]
torch::Tensor pose_blend_shapes(const torch::Tensor& rotations, const torch::Tensor& posedirs);

/// Result of forward kinematics.
struct RigidTransformResult {
  torch::Tensor posed_joints;  ///< [B,J,3] joint locations after posing (before translation)
  torch::Tensor A;             ///< [B,J,4,4] transforms that map rest-pose points to posed points
};

/// Forward kinematics along the kinematic tree.
/// @param[in] rotations [B,J,3,3] local joint rotations
/// @param[in] J         [B,J,3] rest joint locations
/// @param[in] parents   parent of every joint, parents[0] = −1, parents[j] < j
RigidTransformResult rigid_transform(const torch::Tensor& rotations, const torch::Tensor& J,
                                     const std::vector<int64_t>& parents);

/// Linear blend skinning: v_i = Σ_j W_ij A_j v_i.
/// @param[in] v_posed [B,V,3] rest-pose vertices with blend shapes applied
/// @param[in] W       [V,J] skinning weights (rows sum to 1)
/// @param[in] A       [B,J,4,4]
/// @return            [B,V,3]
torch::Tensor skin(const torch::Tensor& v_posed, const torch::Tensor& W, const torch::Tensor& A);

/// Coefficients of rest-mesh skinning with translation, K̃ = [W ⊗ [v;1], 1]: without per-frame
/// correctives a posed mesh is linear in the joint transforms, m = K̃ · Ã (`stacked_transforms`).
/// @param[in] v_shaped [B,V,3] rest vertices of each body
/// @param[in] W        [V,J] skinning weights
/// @return K̃           [B,V,J·4+1], column (j,c) = W_ij ṽ_ic, last column 1
torch::Tensor rest_mesh_coefficients(const torch::Tensor& v_shaped, const torch::Tensor& W);

/// The transforms of T poses as `rest_mesh_coefficients` multiplies them.
/// @param[in] A     [B,T,J,4,4] (only the top three rows are used)
/// @param[in] trans [B,T,3] global translation
/// @return Ã        [B,J·4+1,T·3]: row (j,c), column (t,r) = A_tj[r,c]; last row t_t[r]
torch::Tensor stacked_transforms(const torch::Tensor& A, const torch::Tensor& trans);

/// Linear blend skinning of one rest mesh per body in T poses (no per-frame correctives) as one
/// batched GEMM per body, K̃ · Ã: equal in value to `skin` of the mesh repeated over the frames
/// plus the translation, without its [V,B·T,3,4] blended transforms.
/// @param[in] v_shaped [B,V,3]  @param[in] W [V,J]  @param[in] A [B,T,J,4,4]  @param[in] trans [B,T,3]
/// @return             [B,T,V,3]
torch::Tensor skin_rest_mesh(const torch::Tensor& v_shaped, const torch::Tensor& W, const torch::Tensor& A, const torch::Tensor& trans);

}  // namespace motionspace
