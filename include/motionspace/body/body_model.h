#pragma once
/// @file body_model.h
/// One body-model structure for every source (SMPL-family npz, the built-in procedural body,
/// later MakeHuman): template, shape and pose blend shapes, joint regressor, skinning weights,
/// kinematic tree. `BodyModel` evaluates it by linear blend skinning (lbs.h).
#include <torch/nn/module.h>
#include <torch/nn/pimpl.h>
#include <torch/types.h>

#include <string>
#include <vector>

namespace motionspace {

/// The arrays of a body model, on the CPU, float32 (faces int64). Same content as SMPL's model.npz.
struct BodyModelData {
  std::string kind = "smpl";        ///< "smpl", "smplh", "smplx", "procedural", …
  torch::Tensor v_template;         ///< [V,3] rest-pose (T-pose) vertices, metres, Y up
  torch::Tensor shapedirs;          ///< [V,3,NB] shape blend shapes (β ~ N(0, I) by convention)
  torch::Tensor posedirs;           ///< [P,V*3] pose-corrective blend shapes, or undefined when absent
  torch::Tensor J_regressor;        ///< [J,V] joint regressor
  torch::Tensor weights;            ///< [V,J] skinning weights
  torch::Tensor faces;              ///< [F,3] int64 triangle indices
  std::vector<int64_t> parents;     ///< [J], parents[0] = −1
  std::vector<std::string> joint_names;  ///< [J]
  std::vector<std::string> shape_names;  ///< [NB] optional description of each shape direction

  int64_t num_vertices() const { return v_template.size(0); }
  int64_t num_joints() const { return J_regressor.size(0); }
  int64_t num_betas() const { return shapedirs.size(2); }
  /// Checks shapes, finiteness, the tree and weight normalisation; throws std::invalid_argument.
  void validate() const;
};

/// Output of the body model forward pass.
struct BodyOutput {
  torch::Tensor vertices;  ///< [B,V,3]
  torch::Tensor joints;    ///< [B,J,3] posed joint locations (translation included)
};

/// Evaluates a `BodyModelData` on a device (Section 3.1: m = SMPL(θ, γ, β)).
class BodyModelImpl : public torch::nn::Module {
 public:
  explicit BodyModelImpl(const BodyModelData& data);

  /// Shape blend shapes, joint regression, forward kinematics, pose correctives (when the model
  /// has them) and LBS, differentiable in every input.
  /// @param[in] betas     [B,k] with k ≤ NB (missing coefficients are zero)
  /// @param[in] rotations [B,J,3,3] local joint rotations; a model with more than 24 joints also
  ///                      accepts the SMPL 24-joint layout (see `expand_smpl_rotations`)
  /// @param[in] trans     [B,3] global translation
  /// @param[in] vertex_ids  optional [K] int64: skin only these vertices (joints still come from the
  ///                       full shaped mesh), e.g. for a cheaper vertex loss in training
  BodyOutput forward(const torch::Tensor& betas, const torch::Tensor& rotations, const torch::Tensor& trans,
                     const torch::Tensor& vertex_ids = {});

  /// The same for B bodies each in T poses (e.g. the anchors of B motions): the shape stage runs
  /// once per body, and only the chosen vertices' rows of the template, shape and pose blend
  /// shapes and skinning weights are evaluated (the joints come from the regressor applied to the
  /// blend shapes, J(β) = 𝒥 v_template + Σ β_l 𝒥 S_l, so they match the full mesh's exactly).
  /// @param[in] betas      [B,k]
  /// @param[in] rotations  [B,T,J,3,3] (or the SMPL layout [B,T,24,3,3])
  /// @param[in] trans      [B,T,3]
  /// @param[in] vertex_ids optional [K] int64
  /// @return vertices [B,T,K,3] (K = V without `vertex_ids`), joints [B,T,J,3]
  BodyOutput forward_sequences(const torch::Tensor& betas, const torch::Tensor& rotations, const torch::Tensor& trans,
                               const torch::Tensor& vertex_ids = {});

  /// Whether the model has pose-corrective blend shapes (then a posed mesh is not linear in the
  /// joint transforms, and `skinning_gram` does not apply).
  bool has_pose_correctives() const { return posedirs_.defined(); }

  /// The joint transforms of B bodies in T poses (forward kinematics on J(β)).
  /// @param[in] betas [B,k]  @param[in] rotations [B,T,J,3,3] (or SMPL layout)  @return A [B,T,J,4,4]
  torch::Tensor joint_transforms(const torch::Tensor& betas, const torch::Tensor& rotations);

  /// G = K̃ᵀK̃ of `rest_mesh_coefficients` for each body's rest mesh (model without pose correctives):
  /// for two posings of the same body, Σ_i ‖m_i − m̂_i‖² = tr(ΔÃᵀ G ΔÃ) with ΔÃ the difference of
  /// their `stacked_transforms`, a vertex loss that forms no mesh.
  /// @param[in] betas [B,k]  @param[in] vertex_ids optional [K] (rows summed over)  @return [B,J·4+1,J·4+1]
  torch::Tensor skinning_gram(const torch::Tensor& betas, const torch::Tensor& vertex_ids = {});

  /// Posed joints only (no skinning): [B,J,3]. Same inputs as forward.
  torch::Tensor posed_joints(const torch::Tensor& betas, const torch::Tensor& rotations, const torch::Tensor& trans);
  /// Shaped rest-pose vertices v_shaped [B,V,3].
  torch::Tensor shaped_vertices(const torch::Tensor& betas);
  /// Rest joints J(β) [B,J,3].
  torch::Tensor rest_joints(const torch::Tensor& betas);

  /// Maps SMPL-layout rotations [B,24,3,3] to this model's joints [B,J,3,3]: joints 0–21 are the
  /// same in SMPL, SMPL-H and SMPL-X; SMPL's hand joints 22–23 have no counterpart and are
  /// dropped; fingers, jaw and eyes get the identity.
  torch::Tensor expand_smpl_rotations(const torch::Tensor& rotations24) const;

  int64_t num_vertices() const { return num_vertices_; }
  int64_t num_joints() const { return static_cast<int64_t>(parents_.size()); }
  int64_t num_betas() const { return num_betas_; }
  const std::vector<int64_t>& parents() const { return parents_; }
  const std::vector<std::string>& joint_names() const { return joint_names_; }
  const std::string& kind() const { return kind_; }
  /// Faces [F,3] int64 on the model's device.
  const torch::Tensor& faces() const { return faces_; }
  torch::Device device() const { return v_template_.device(); }
  /// The data this model was built from (CPU copy), e.g. to save it as npz.
  const BodyModelData& data() const { return data_; }

 private:
  torch::Tensor pad_betas(const torch::Tensor& betas) const;
  torch::Tensor prepare_rotations(const torch::Tensor& rotations) const;
  /// The model's per-vertex arrays restricted to `vertex_ids` (all of them when undefined).
  struct VertexRows {
    torch::Tensor v_template, shapedirs, posedirs, weights;  // [K,3], [K,3,NB], [P,K*3] or undefined, [K,J]
    /// v_shaped = v_template + Σ β_l S_l on these rows. @param[in] betas [B,NB] (padded) @return [B,K,3]
    torch::Tensor shaped(const torch::Tensor& betas) const;
  };
  VertexRows vertex_rows(const torch::Tensor& vertex_ids) const;
  /// J(β) of each body repeated for its T frames: [B·T,J,3].
  torch::Tensor rest_joints_per_frame(const torch::Tensor& betas, int64_t T);

  BodyModelData data_;
  std::string kind_;
  std::vector<int64_t> parents_;
  std::vector<std::string> joint_names_;
  int64_t num_vertices_ = 0, num_betas_ = 0;
  torch::Tensor v_template_, shapedirs_, posedirs_, J_regressor_, weights_, faces_;
  torch::Tensor J_template_, J_shapedirs_;  // [J,3] = 𝒥 v_template, [J,3,NB] = 𝒥 S
};
TORCH_MODULE(BodyModel);

/// Body height (max − min vertex Y) of shaped rest-pose meshes. @param[in] betas [B,k] @return [B]
torch::Tensor stature(BodyModelImpl& model, const torch::Tensor& betas);

/// Which feet `foot_vertex_ids` returns.
enum class FootSide { kBoth, kLeft, kRight };

/// Vertices skinned mostly by the ankles and feet (SMPL joints 7, 10 left; 8, 11 right): the
/// feet's surface, where a body touches the ground.
/// @return [K] int64 on the body's device
torch::Tensor foot_vertex_ids(BodyModelImpl& body, FootSide side = FootSide::kBoth);

}  // namespace motionspace
