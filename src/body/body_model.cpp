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
  // Joint regression is linear in the vertices, so J(β) needs only the regressed blend shapes.
  auto Jreg = data.J_regressor.to(torch::kDouble);
  J_template_ = register_buffer("J_template", torch::matmul(Jreg, data.v_template.to(torch::kDouble)).to(f).contiguous());
  J_shapedirs_ = register_buffer("J_shapedirs", torch::einsum("jv,vkl->jkl", {Jreg, data.shapedirs.to(torch::kDouble)}).to(f).contiguous());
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

torch::Tensor BodyModelImpl::shaped_vertices(const torch::Tensor& betas) { return vertex_rows({}).shaped(pad_betas(betas)); }

torch::Tensor BodyModelImpl::VertexRows::shaped(const torch::Tensor& betas) const {
  return v_template.unsqueeze(0) + blend_shapes(betas, shapedirs);
}

torch::Tensor BodyModelImpl::rest_joints(const torch::Tensor& betas) {
  return J_template_.unsqueeze(0) + blend_shapes(pad_betas(betas), J_shapedirs_);
}

BodyModelImpl::VertexRows BodyModelImpl::vertex_rows(const torch::Tensor& vertex_ids) const {
  if (!vertex_ids.defined()) return {v_template_, shapedirs_, posedirs_, weights_};
  VertexRows r;
  r.v_template = v_template_.index_select(0, vertex_ids);
  r.shapedirs = shapedirs_.index_select(0, vertex_ids);
  r.weights = weights_.index_select(0, vertex_ids);
  if (posedirs_.defined())
    r.posedirs = posedirs_.view({posedirs_.size(0), num_vertices_, 3}).index_select(1, vertex_ids).reshape({posedirs_.size(0), -1});
  return r;
}

BodyOutput BodyModelImpl::forward(const torch::Tensor& betas, const torch::Tensor& rotations, const torch::Tensor& trans,
                                  const torch::Tensor& vertex_ids) {
  TORCH_CHECK(rotations.dim() == 4 && trans.dim() == 2, "BodyModel: expected rotations [B,J,3,3] and trans [B,3], got ", rotations.sizes(),
              " and ", trans.sizes());
  auto out = forward_sequences(betas, rotations.unsqueeze(1), trans.unsqueeze(1), vertex_ids);
  return {out.vertices.squeeze(1), out.joints.squeeze(1)};
}

BodyOutput BodyModelImpl::forward_sequences(const torch::Tensor& betas, const torch::Tensor& rotations, const torch::Tensor& trans,
                                            const torch::Tensor& vertex_ids) {
  TORCH_CHECK(rotations.dim() == 5 && trans.dim() == 3 && trans.size(2) == 3 && rotations.size(0) == trans.size(0) &&
                  rotations.size(1) == trans.size(1) && betas.dim() == 2 && betas.size(0) == rotations.size(0),
              "BodyModel: expected betas [B,k], rotations [B,T,J,3,3] and trans [B,T,3], got ", betas.sizes(), ", ", rotations.sizes(),
              " and ", trans.sizes());
  const int64_t B = rotations.size(0), T = rotations.size(1);
  auto R = prepare_rotations(rotations.flatten(0, 1));  // [B·T,J,3,3]
  const int64_t NJ = R.size(1);
  // 1. Shape, once per body: v_shaped [B,K,3] on the chosen rows, J [B,J,3].
  const auto rows = vertex_rows(vertex_ids);
  const auto b = pad_betas(betas);
  auto v_shaped = rows.shaped(b);
  // 2. Forward kinematics per frame.
  auto fk = rigid_transform(R, rest_joints_per_frame(b, T), parents_);
  auto joints = fk.posed_joints.view({B, T, NJ, 3}) + trans.unsqueeze(2);
  // 3. Skinning. Without pose correctives, one rest mesh per body is skinned in all its poses at
  //    once (`skin_rest_mesh`), whose [B,K,J·4+1] coefficients are smaller than `skin`'s
  //    [K,B·T,12] blended transforms from T = 8 on; correctives make the rest mesh differ per frame.
  const int64_t K = v_shaped.size(1);
  if (!rows.posedirs.defined() && T >= 8) return {skin_rest_mesh(v_shaped, rows.weights, fk.A.view({B, T, NJ, 4, 4}), trans), joints};
  auto v_posed = v_shaped.unsqueeze(1).expand({B, T, K, 3});
  if (rows.posedirs.defined()) v_posed = v_posed + pose_blend_shapes(R, rows.posedirs).view({B, T, K, 3});
  auto verts = skin(v_posed.reshape({B * T, K, 3}), rows.weights, fk.A).view({B, T, K, 3});
  return {verts + trans.unsqueeze(2), joints};
}

torch::Tensor BodyModelImpl::joint_transforms(const torch::Tensor& betas, const torch::Tensor& rotations) {
  TORCH_CHECK(rotations.dim() == 5 && betas.dim() == 2 && betas.size(0) == rotations.size(0),
              "BodyModel::joint_transforms: expected betas [B,k] and rotations [B,T,J,3,3], got ", betas.sizes(), " and ", rotations.sizes());
  const int64_t B = rotations.size(0), T = rotations.size(1);
  auto R = prepare_rotations(rotations.flatten(0, 1));
  return rigid_transform(R, rest_joints_per_frame(betas, T), parents_).A.view({B, T, R.size(1), 4, 4});
}

torch::Tensor BodyModelImpl::rest_joints_per_frame(const torch::Tensor& betas, int64_t T) {
  auto J = rest_joints(betas);  // [B,J,3]
  return J.unsqueeze(1).expand({J.size(0), T, J.size(1), 3}).reshape({-1, J.size(1), 3});
}

torch::Tensor BodyModelImpl::skinning_gram(const torch::Tensor& betas, const torch::Tensor& vertex_ids) {
  TORCH_CHECK(!posedirs_.defined(), "BodyModel::skinning_gram: the model has pose correctives, so its meshes are not linear in the transforms");
  const auto rows = vertex_rows(vertex_ids);
  auto K = rest_mesh_coefficients(rows.shaped(pad_betas(betas)), rows.weights);  // [B,V,J·4+1]
  return torch::bmm(K.transpose(1, 2), K);
}

torch::Tensor BodyModelImpl::posed_joints(const torch::Tensor& betas, const torch::Tensor& rotations, const torch::Tensor& trans) {
  auto R = prepare_rotations(rotations);
  auto J = rest_joints(betas);
  return rigid_transform(R, J, parents_).posed_joints + trans.unsqueeze(1);
}

torch::Tensor foot_vertex_ids(BodyModelImpl& body, FootSide side) {
  auto owner = std::get<1>(body.data().weights.max(1));
  auto left = (owner == 7) | (owner == 10), right = (owner == 8) | (owner == 11);
  auto chosen = side == FootSide::kLeft ? left : side == FootSide::kRight ? right : left | right;
  auto ids = torch::nonzero(chosen).squeeze(1).to(body.device());
  TORCH_CHECK(ids.numel() > 0, "foot_vertex_ids: the body has no vertices skinned mostly by the ankles or feet (SMPL joints 7, 8, 10, 11)");
  return ids;
}

torch::Tensor stature(BodyModelImpl& model, const torch::Tensor& betas) {
  auto v = model.shaped_vertices(betas);
  auto y = v.select(2, 1);
  return std::get<0>(y.max(1)) - std::get<0>(y.min(1));
}

}  // namespace motionspace
