// Batched evaluation of the body model: sequences, vertex subsets and the Gram-matrix vertex loss
// against per-frame skinning computed from the lbs.h functions directly.
#include "motionspace/body/body_model.h"

#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>

#include "motionspace/body/lbs.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/motion/motion.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::max_abs_diff;

/// Per-frame LBS as smplx's lbs.py writes it: v_shaped, J = 𝒥 v_shaped, forward kinematics, skin.
/// @param[in] betas [B,NB] @param[in] R [B,J,3,3] @param[in] trans [B,3] @return [B,V,3]
torch::Tensor reference_vertices(BodyModelImpl& body, const torch::Tensor& betas, const torch::Tensor& R, const torch::Tensor& trans) {
  const auto& d = body.data();
  auto v_shaped = d.v_template.unsqueeze(0) + blend_shapes(betas, d.shapedirs);
  auto J = vertices_to_joints(d.J_regressor, v_shaped);
  auto v_posed = d.posedirs.defined() ? v_shaped + pose_blend_shapes(R, d.posedirs) : v_shaped;
  return skin(v_posed, d.weights, rigid_transform(R, J, d.parents).A) + trans.unsqueeze(1);
}

struct Poses {
  torch::Tensor betas, R, trans;  // [B,NB], [B,T,J,3,3], [B,T,3]
};
Poses random_poses(BodyModelImpl& body, int64_t B, int64_t T, uint64_t seed) {
  torch::manual_seed(static_cast<int64_t>(seed));
  return {torch::randn({B, body.num_betas()}), axis_angle_to_matrix(0.4 * torch::randn({B, T, 24, 3})), torch::randn({B, T, 3})};
}

TEST(BodyModel, SequencesAndVertexSubsetsMatchPerFrameSkinning) {
  auto& body = *test::procedural_body();
  const int64_t B = 3, T = 10;  // T ≥ 8: the rest-mesh GEMM path
  auto p = random_poses(body, B, T, 1);
  auto out = body.forward_sequences(p.betas, p.R, p.trans);
  ASSERT_EQ(out.vertices.sizes(), torch::IntArrayRef({B, T, body.num_vertices(), 3}));
  auto betas_per_frame = p.betas.unsqueeze(1).expand({B, T, p.betas.size(1)}).reshape({B * T, -1});
  auto expected = reference_vertices(body, betas_per_frame, p.R.flatten(0, 1), p.trans.flatten(0, 1)).view({B, T, -1, 3});
  EXPECT_LT(max_abs_diff(out.vertices, expected), 2e-5);
  // The joints regressed from the blend shapes equal those of the full shaped mesh.
  auto J_ref = vertices_to_joints(body.data().J_regressor, body.data().v_template.unsqueeze(0) + blend_shapes(p.betas, body.data().shapedirs));
  EXPECT_LT(max_abs_diff(body.rest_joints(p.betas), J_ref), 1e-5);
  // A subset skins only the chosen rows, with the same values.
  auto ids = torch::tensor(std::vector<int64_t>{0, 17, 999, body.num_vertices() - 1});
  auto sub = body.forward_sequences(p.betas, p.R, p.trans, ids).vertices;
  EXPECT_LT(max_abs_diff(sub, out.vertices.index_select(2, ids)), 1e-6);
  // Short sequences take the per-frame path: the same values.
  auto p2 = random_poses(body, 2, 3, 2);
  auto short_out = body.forward_sequences(p2.betas, p2.R, p2.trans).vertices;
  auto short_ref = reference_vertices(body, p2.betas.repeat_interleave(3, 0), p2.R.flatten(0, 1), p2.trans.flatten(0, 1)).view({2, 3, -1, 3});
  EXPECT_LT(max_abs_diff(short_out, short_ref), 2e-5);
}

TEST(BodyModel, SubsetsWithPoseCorrectivesMatchTheFullMesh) {
  auto d = test::procedural_body()->data();
  torch::manual_seed(3);
  d.posedirs = 0.01 * torch::randn({23 * 9, d.num_vertices() * 3});
  BodyModel body(d);
  auto p = random_poses(*body, 2, 9, 4);
  auto full = body->forward_sequences(p.betas, p.R, p.trans).vertices;
  auto expected = reference_vertices(*body, p.betas.repeat_interleave(9, 0), p.R.flatten(0, 1), p.trans.flatten(0, 1)).view({2, 9, -1, 3});
  EXPECT_LT(max_abs_diff(full, expected), 2e-5);
  auto ids = torch::tensor(std::vector<int64_t>{5, 600, 3000});
  EXPECT_LT(max_abs_diff(body->forward_sequences(p.betas, p.R, p.trans, ids).vertices, full.index_select(2, ids)), 1e-6);
}

TEST(BodyModel, GramMatrixVertexLossEqualsTheSkinnedMeshes) {
  auto& body = *test::procedural_body();
  ASSERT_FALSE(body.has_pose_correctives());
  torch::manual_seed(5);
  const int64_t B = 2, N = 12;
  auto theta = matrix_to_rotation_6d(axis_angle_to_matrix(0.3 * torch::randn({B, N, 24, 3})));
  auto theta_hat = (theta + 0.05 * torch::randn_like(theta)).requires_grad_(true);
  auto gamma = torch::randn({B, N, 3});
  auto gamma_hat = (gamma + 0.02 * torch::randn_like(gamma)).requires_grad_(true);
  auto betas = torch::randn({B, 8});
  for (const auto& ids : {torch::Tensor(), torch::arange(0, body.num_vertices(), 7)}) {
    auto gram = anchor_mesh_squared_error(body, theta, gamma, theta_hat, gamma_hat, betas, ids);
    auto direct = (anchor_meshes(body, theta_hat, gamma_hat, betas, ids) - anchor_meshes(body, theta, gamma, betas, ids)).square().sum({1, 2, 3});
    ASSERT_EQ(gram.sizes(), torch::IntArrayRef({B}));
    EXPECT_LT(((gram - direct).abs() / direct).max().item<double>(), 1e-4) << gram << direct;
    auto g = torch::autograd::grad({gram.sum()}, {theta_hat, gamma_hat});
    auto g_ref = torch::autograd::grad({direct.sum()}, {theta_hat, gamma_hat});
    for (int k = 0; k < 2; ++k) EXPECT_LT(max_abs_diff(g[k], g_ref[k]) / g_ref[k].abs().max().item<double>(), 1e-3);
  }
}

}  // namespace
}  // namespace motionspace
