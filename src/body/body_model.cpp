#include "motionspace/body/body_model.h"

#include <stdexcept>

#include "motionspace/body/lbs.h"
#include "motionspace/io/npz.h"

namespace motionspace {
using torch::indexing::Slice;

void BodyModelData::validate() const {
  auto fail = [&](const std::string& m) { throw std::invalid_argument("body model '" + kind + "': " + m); };
  if (!v_template.defined() || v_template.dim() != 2 || v_template.size(1) != 3) fail("v_template must be [V,3]");
  const int64_t V = v_template.size(0);
  if (!shapedirs.defined() || shapedirs.dim() != 3 || shapedirs.size(0) != V || shapedirs.size(1) != 3)
    fail("shapedirs must be [V,3,NB] with V=" + std::to_string(V) + ", got " + shape_to_string(shapedirs.sizes()));
  if (!J_regressor.defined() || J_regressor.dim() != 2 || J_regressor.size(1) != V)
    fail("J_regressor must be [J,V], got " + shape_to_string(J_regressor.sizes()));
  const int64_t J = J_regressor.size(0);
  if (!weights.defined() || weights.dim() != 2 || weights.size(0) != V || weights.size(1) != J)
    fail("weights must be [V,J]=[" + std::to_string(V) + "," + std::to_string(J) + "], got " + shape_to_string(weights.sizes()));
  if (posedirs.defined() && (posedirs.dim() != 2 || posedirs.size(0) != (J - 1) * 9 || posedirs.size(1) != V * 3))
    fail("posedirs must be [(J-1)*9,V*3], got " + shape_to_string(posedirs.sizes()));
  if (!faces.defined() || faces.dim() != 2 || faces.size(1) != 3) fail("faces must be [F,3]");
  if (faces.numel() > 0 && (faces.min().item<int64_t>() < 0 || faces.max().item<int64_t>() >= V)) fail("faces index out of range");
  if (static_cast<int64_t>(parents.size()) != J) fail("parents must have J entries");
  if (parents[0] != -1) fail("parents[0] must be -1");
  for (int64_t j = 1; j < J; ++j)
    if (parents[static_cast<size_t>(j)] < 0 || parents[static_cast<size_t>(j)] >= j) fail("parent of joint " + std::to_string(j) + " must precede it");
  for (const auto& t : {v_template, shapedirs, J_regressor, weights})
    if (!torch::isfinite(t).all().item<bool>()) fail("contains NaN or Inf");
  if ((weights.sum(1) - 1.0).abs().max().item<double>() > 1e-3) fail("skinning weights must sum to 1 per vertex");
}

BodyModelImpl::BodyModelImpl(const BodyModelData& data) : data_(data) {
  data_.validate();
  kind_ = data.kind;
  parents_ = data.parents;
  joint_names_ = data.joint_names;
  if (joint_names_.size() != parents_.size()) {
    joint_names_.clear();
    for (size_t j = 0; j < parents_.size(); ++j) joint_names_.push_back("joint_" + std::to_string(j));
  }
  num_vertices_ = data.num_vertices();
  num_betas_ = data.num_betas();
  auto f = torch::kFloat;
  v_template_ = register_buffer("v_template", data.v_template.to(f).contiguous());
  shapedirs_ = register_buffer("shapedirs", data.shapedirs.to(f).contiguous());
  J_regressor_ = register_buffer("J_regressor", data.J_regressor.to(f).contiguous());
  weights_ = register_buffer("weights", data.weights.to(f).contiguous());
  faces_ = register_buffer("faces", data.faces.to(torch::kLong).contiguous());
  if (data.posedirs.defined()) posedirs_ = register_buffer("posedirs", data.posedirs.to(f).contiguous());
}

torch::Tensor BodyModelImpl::pad_betas(const torch::Tensor& betas) const {
  TORCH_CHECK(betas.dim() == 2 && betas.size(1) <= num_betas_, "BodyModel: expected betas [B,k] with k <= ", num_betas_,
              ", got ", betas.sizes());
  if (betas.size(1) == num_betas_) return betas;
  return torch::cat({betas, torch::zeros({betas.size(0), num_betas_ - betas.size(1)}, betas.options())}, 1);
}

torch::Tensor BodyModelImpl::expand_smpl_rotations(const torch::Tensor& rotations24) const {
  const int64_t J = num_joints();
  TORCH_CHECK(rotations24.dim() == 4 && rotations24.size(1) == 24, "expand_smpl_rotations: expected [B,24,3,3], got ",
              rotations24.sizes());
  if (J == 24) return rotations24;
  const int64_t B = rotations24.size(0);
  auto eye = torch::eye(3, rotations24.options()).expand({B, J - 22, 3, 3});
  return torch::cat({rotations24.index({Slice(), Slice(0, 22)}), eye}, 1);
}

torch::Tensor BodyModelImpl::prepare_rotations(const torch::Tensor& rotations) const {
  TORCH_CHECK(rotations.dim() == 4 && rotations.size(2) == 3 && rotations.size(3) == 3 &&
                  (rotations.size(1) == num_joints() || rotations.size(1) == 24),
              "BodyModel: expected rotations [B,", num_joints(), ",3,3] (or the SMPL layout [B,24,3,3]), got ",
              rotations.sizes());
  return rotations.size(1) == num_joints() ? rotations : expand_smpl_rotations(rotations);
}

torch::Tensor BodyModelImpl::shaped_vertices(const torch::Tensor& betas) {
  return v_template_.unsqueeze(0) + blend_shapes(pad_betas(betas), shapedirs_);
}

torch::Tensor BodyModelImpl::rest_joints(const torch::Tensor& betas) {
  return vertices_to_joints(J_regressor_, shaped_vertices(betas));
}

BodyOutput BodyModelImpl::forward(const torch::Tensor& betas, const torch::Tensor& rotations, const torch::Tensor& trans,
                                  const torch::Tensor& vertex_ids) {
  auto R = prepare_rotations(rotations);
  const int64_t B = R.size(0);
  TORCH_CHECK(betas.size(0) == B && trans.dim() == 2 && trans.size(0) == B && trans.size(1) == 3,
              "BodyModel: expected betas [B,k] and trans [B,3] with B=", B, ", got ", betas.sizes(), " and ", trans.sizes());
  // 1. Shape: v_shaped [B,V,3], joints J [B,J,3].
  auto v_shaped = shaped_vertices(betas);
  auto J = vertices_to_joints(J_regressor_, v_shaped);
  // 2. Pose correctives.
  auto v_posed = posedirs_.defined() ? v_shaped + pose_blend_shapes(R, posedirs_) : v_shaped;
  auto W = weights_;
  if (vertex_ids.defined()) {
    v_posed = v_posed.index_select(1, vertex_ids);
    W = W.index_select(0, vertex_ids);
  }
  // 3. Forward kinematics and skinning.
  auto fk = rigid_transform(R, J, parents_);
  auto verts = skin(v_posed, W, fk.A);
  auto t = trans.unsqueeze(1);
  return {verts + t, fk.posed_joints + t};
}

torch::Tensor BodyModelImpl::posed_joints(const torch::Tensor& betas, const torch::Tensor& rotations, const torch::Tensor& trans) {
  auto R = prepare_rotations(rotations);
  auto J = rest_joints(betas);
  return rigid_transform(R, J, parents_).posed_joints + trans.unsqueeze(1);
}

torch::Tensor stature(BodyModel& model, const torch::Tensor& betas) {
  auto v = model->shaped_vertices(betas);
  auto y = v.select(2, 1);
  return std::get<0>(y.max(1)) - std::get<0>(y.min(1));
}

}  // namespace motionspace
