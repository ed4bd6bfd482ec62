#include "motionspace/body/lbs.h"

#include "motionspace/body/sparse_skin.h"

#include <ATen/ATen.h>

namespace motionspace {
using torch::indexing::Slice;

torch::Tensor blend_shapes(const torch::Tensor& betas, const torch::Tensor& shapedirs) {
  TORCH_CHECK(betas.dim() == 2 && shapedirs.dim() == 3 && betas.size(1) == shapedirs.size(2),
              "blend_shapes: expected betas [B,NB] and shapedirs [V,3,NB], got ", betas.sizes(), " and ", shapedirs.sizes());
  // [B,NB] x [V,3,NB] -> [B,V,3]
  return torch::einsum("bl,mkl->bmk", {betas, shapedirs});
}

torch::Tensor vertices_to_joints(const torch::Tensor& J_regressor, const torch::Tensor& vertices) {
  TORCH_CHECK(J_regressor.dim() == 2 && vertices.dim() == 3 && J_regressor.size(1) == vertices.size(1),
              "vertices_to_joints: expected J_regressor [J,V] and vertices [B,V,3], got ", J_regressor.sizes(), " and ",
              vertices.sizes());
  // [J,V] x [B,V,3] -> [B,J,3]
  return torch::matmul(J_regressor, vertices);
}

torch::Tensor pose_blend_shapes(const torch::Tensor& rotations, const torch::Tensor& posedirs) {
  const int64_t B = rotations.size(0), J = rotations.size(1);
  TORCH_CHECK(posedirs.dim() == 2 && posedirs.size(0) == (J - 1) * 9,
              "pose_blend_shapes: expected posedirs [", (J - 1) * 9, ",V*3], got ", posedirs.sizes());
  auto I = torch::eye(3, rotations.options());
  // [B,J-1,3,3] -> [B,P]
  auto pose_feature = (rotations.index({Slice(), Slice(1)}) - I).reshape({B, -1});
  // [B,P] x [P,V*3] -> [B,V,3]
  return torch::matmul(pose_feature, posedirs).view({B, -1, 3});
}

RigidTransformResult rigid_transform(const torch::Tensor& rotations, const torch::Tensor& J,
                                     const std::vector<int64_t>& parents) {
  const int64_t B = rotations.size(0), NJ = rotations.size(1);
  TORCH_CHECK(J.dim() == 3 && J.size(0) == B && J.size(1) == NJ && static_cast<int64_t>(parents.size()) == NJ,
              "rigid_transform: expected rotations [B,J,3,3], J [B,J,3] and J parents, got ", rotations.sizes(), ", ",
              J.sizes(), " and ", parents.size());
  // 1. Joint offsets relative to the parent: [B,J,3].
  std::vector<int64_t> par(parents.begin(), parents.end());
  par[0] = 0;
  auto par_idx = torch::tensor(par, torch::TensorOptions().dtype(torch::kLong).device(J.device()));
  auto rel_joints = J - J.index_select(1, par_idx) * (torch::arange(NJ, J.options()) > 0).view({1, NJ, 1});
  // 2. Local transforms [B,J,4,4] = [R | t; 0 0 0 1].
  auto top = torch::cat({rotations, rel_joints.unsqueeze(-1)}, -1);  // [B,J,3,4]
  auto bottom = torch::tensor({0.0, 0.0, 0.0, 1.0}, J.options()).view({1, 1, 1, 4}).expand({B, NJ, 1, 4});
  auto local = torch::cat({top, bottom}, -2);
  // 3. Chain along the tree (parents precede children).
  std::vector<torch::Tensor> chain(static_cast<size_t>(NJ));
  chain[0] = local.select(1, 0);
  for (int64_t j = 1; j < NJ; ++j) {
    TORCH_CHECK(parents[static_cast<size_t>(j)] >= 0 && parents[static_cast<size_t>(j)] < j,
                "rigid_transform: parents must precede children, joint ", j, " has parent ", parents[static_cast<size_t>(j)]);
    chain[static_cast<size_t>(j)] = torch::matmul(chain[static_cast<size_t>(parents[static_cast<size_t>(j)])], local.select(1, j));
  }
  auto G = torch::stack(chain, 1);  // [B,J,4,4]
  RigidTransformResult r;
  r.posed_joints = G.index({Slice(), Slice(), Slice(0, 3), 3});
  // 4. Remove the rest joint location so A maps rest-pose points: A = G − [0 | G·[J;0]].
  auto GJ = torch::matmul(G.index({Slice(), Slice(), Slice(0, 3), Slice(0, 3)}), J.unsqueeze(-1));  // [B,J,3,1]
  auto pad = torch::cat({torch::zeros({B, NJ, 3, 3}, J.options()), GJ}, -1);
  pad = torch::cat({pad, torch::zeros({B, NJ, 1, 4}, J.options())}, -2);
  r.A = G - pad;
  return r;
}

torch::Tensor skin(const torch::Tensor& v_posed, const torch::Tensor& W, const torch::Tensor& A) {
  const int64_t B = v_posed.size(0), V = v_posed.size(1), NJ = W.size(1);
  TORCH_CHECK(W.dim() == 2 && W.size(0) == V && A.size(0) == B && A.size(1) == NJ,
              "skin: expected v_posed [B,V,3], W [V,J], A [B,J,4,4], got ", v_posed.sizes(), ", ", W.sizes(), ", ", A.sizes());
  // On CPU, a vertex's few joints blended on the fly beat the dense GEMM and K·B tiny products.
  if (v_posed.device().is_cpu() && !W.requires_grad()) return skin_sparse(v_posed, W, A);
  // 1. Blend the transforms with one GEMM for the whole batch: [V,J] x [J,B*12] -> [V,B,3,4]
  //    (only the top three rows of A matter). W broadcast in a batched matmul is ~10x slower
  //    in the backward pass.
  auto A12 = A.index({Slice(), Slice(), Slice(0, 3), Slice()}).reshape({B, NJ, 12}).permute({1, 0, 2}).reshape({NJ, B * 12});
  auto T = torch::matmul(W, A12).view({V, B, 3, 4});
  // 2. Apply to homogeneous rest points: [V,B,3,4] x [V,B,4,1] -> [V,B,3] -> [B,V,3]. A batched
  //    3x4 matmul is 3x faster here than a broadcast multiply and sum over the last axis.
  auto vh = torch::cat({v_posed, torch::ones({B, V, 1}, v_posed.options())}, -1).permute({1, 0, 2}).unsqueeze(-1);
  return torch::matmul(T, vh).squeeze(-1).permute({1, 0, 2});
}

torch::Tensor rest_mesh_coefficients(const torch::Tensor& v_shaped, const torch::Tensor& W) {
  const int64_t B = v_shaped.size(0), V = v_shaped.size(1), NJ = W.size(1);
  TORCH_CHECK(v_shaped.dim() == 3 && v_shaped.size(2) == 3 && W.dim() == 2 && W.size(0) == V,
              "rest_mesh_coefficients: expected v_shaped [B,V,3] and W [V,J], got ", v_shaped.sizes(), " and ", W.sizes());
  auto ones = torch::ones({B, V, 1}, v_shaped.options());
  auto vh = torch::cat({v_shaped, ones}, -1);                                                  // [B,V,4]
  auto K = (W.unsqueeze(0).unsqueeze(-1) * vh.unsqueeze(2)).reshape({B, V, NJ * 4});          // [B,V,J·4]
  return torch::cat({K, ones}, -1);
}

torch::Tensor stacked_transforms(const torch::Tensor& A, const torch::Tensor& trans) {
  TORCH_CHECK(A.dim() == 5 && A.size(3) == 4 && A.size(4) == 4 && trans.dim() == 3 && trans.size(0) == A.size(0) && trans.size(1) == A.size(1) &&
                  trans.size(2) == 3,
              "stacked_transforms: expected A [B,T,J,4,4] and trans [B,T,3], got ", A.sizes(), " and ", trans.sizes());
  const int64_t B = A.size(0), T = A.size(1), NJ = A.size(2);
  auto A3 = A.index({Slice(), Slice(), Slice(), Slice(0, 3), Slice()});  // [B,T,J,3,4]
  auto rows = A3.permute({0, 2, 4, 1, 3}).reshape({B, NJ * 4, T * 3});
  return torch::cat({rows, trans.reshape({B, 1, T * 3})}, 1);
}

torch::Tensor skin_rest_mesh(const torch::Tensor& v_shaped, const torch::Tensor& W, const torch::Tensor& A, const torch::Tensor& trans) {
  const int64_t B = v_shaped.size(0), V = v_shaped.size(1), T = A.size(1);
  // [B,V,J·4+1] x [B,J·4+1,T·3] -> [B,V,T,3] -> [B,T,V,3].
  return torch::bmm(rest_mesh_coefficients(v_shaped, W), stacked_transforms(A, trans)).view({B, V, T, 3}).permute({0, 2, 1, 3});
}

}  // namespace motionspace
