#include "motionspace/body/procedural_body.h"

#include <gtest/gtest.h>

#include <map>

#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "test_util.h"

namespace motionspace {
namespace {

TEST(ProceduralBody, ClosedOrientedMeshOfAFewThousandVertices) {
  const auto& d = test::procedural_body()->data();
  EXPECT_GE(d.num_vertices(), 3000);
  EXPECT_LE(d.num_vertices(), 10000);
  // Every undirected edge is shared by exactly two faces, every directed edge appears once
  // (closed, manifold, consistently oriented).
  std::map<std::pair<int64_t, int64_t>, int> directed;
  auto f = d.faces.accessor<int64_t, 2>();
  for (int64_t i = 0; i < d.faces.size(0); ++i)
    for (int k = 0; k < 3; ++k) directed[{f[i][k], f[i][(k + 1) % 3]}]++;
  int bad = 0;
  for (const auto& [e, n] : directed)
    if (n != 1 || !directed.count({e.second, e.first})) ++bad;
  EXPECT_EQ(bad, 0);
  // Euler characteristic of a sphere: V − E + F = 2.
  EXPECT_EQ(d.num_vertices() - static_cast<int64_t>(directed.size()) / 2 + d.faces.size(0), 2);
  // Outward orientation and a human volume (≈ 0.06–0.08 m³ for 1.7 m).
  auto v = d.v_template.to(torch::kDouble);
  auto a = v.index_select(0, d.faces.select(1, 0)), b = v.index_select(0, d.faces.select(1, 1)), c = v.index_select(0, d.faces.select(1, 2));
  const double volume = (torch::cross(a, b, 1) * c).sum().item<double>() / 6.0;
  EXPECT_GT(volume, 0.05);
  EXPECT_LT(volume, 0.09);
}

TEST(ProceduralBody, SmplSkeletonConventions) {
  auto& body = test::procedural_body();
  const auto& d = body->data();
  EXPECT_EQ(d.num_joints(), kSmplJoints);
  for (int j = 0; j < kSmplJoints; ++j) {
    EXPECT_EQ(d.joint_names[static_cast<size_t>(j)], kSmplJointNames[static_cast<size_t>(j)]);
    EXPECT_EQ(d.parents[static_cast<size_t>(j)], kSmplParents[static_cast<size_t>(j)]);
  }
  auto J = body->rest_joints(torch::zeros({1, body->num_betas()}))[0];
  // Y up: head above pelvis above knees above ankles; left side is +X; T-pose arms along ±X.
  EXPECT_GT(J[15][1].item<double>(), J[0][1].item<double>());
  EXPECT_GT(J[0][1].item<double>(), J[4][1].item<double>());
  EXPECT_GT(J[4][1].item<double>(), J[7][1].item<double>());
  EXPECT_GT(J[16][0].item<double>(), 0.1);
  EXPECT_LT(J[17][0].item<double>(), -0.1);
  EXPECT_NEAR(J[20][1].item<double>(), J[16][1].item<double>(), 0.03);
  // Feet point forward (+Z): the toe joint lies in front of the ankle.
  EXPECT_GT(J[10][2].item<double>(), J[7][2].item<double>());
  // Every joint lies inside the body.
  auto w = test::winding_number(J, d.v_template, d.faces);
  for (int j = 0; j < kSmplJoints; ++j) EXPECT_GT(w[j].item<double>(), 0.5) << d.joint_names[static_cast<size_t>(j)];
}

TEST(ProceduralBody, WeightsAndRegressor) {
  const auto& d = test::procedural_body()->data();
  EXPECT_LT((d.weights.sum(1) - 1).abs().max().item<double>(), 1e-5);
  EXPECT_GE(d.weights.min().item<double>(), 0.0);
  // Regressor rows are affine combinations (sum to 1) that reproduce the joints.
  EXPECT_LT((d.J_regressor.sum(1) - 1).abs().max().item<double>(), 1e-4);
  // No vertex of the left leg moves with the right leg.
  auto left_leg = torch::nonzero((d.v_template.select(1, 0) > 0.05) & (d.v_template.select(1, 1) < -0.5)).squeeze(1);
  for (int j : {2, 5, 8, 11}) EXPECT_EQ(d.weights.index_select(0, left_leg).select(1, j).max().item<double>(), 0.0);
}

TEST(ProceduralBody, ShapeSpaceOrderedAndRealistic) {
  auto& body = test::procedural_body();
  const auto& d = body->data();
  ASSERT_GE(d.num_betas(), 8);
  EXPECT_EQ(d.shape_names.size(), static_cast<size_t>(d.num_betas()));
  auto norms = d.shapedirs.pow(2).sum(0).sum(0).sqrt();
  for (int64_t i = 1; i < d.num_betas(); ++i) EXPECT_GE(norms[i - 1].item<double>(), norms[i].item<double>());
  // Orthogonal directions.
  auto S = d.shapedirs.reshape({-1, d.num_betas()}).to(torch::kDouble);
  auto G = torch::matmul(S.t(), S);
  EXPECT_LT((G - torch::diag(torch::diag(G))).abs().max().item<double>(), 1e-6);
  // Statures at β = 0 and ±3 along β1.
  auto b = torch::zeros({3, d.num_betas()});
  b[1][0] = -3;
  b[2][0] = 3;
  auto st = stature(*body, b);
  EXPECT_GT(st[0].item<double>(), 1.6);
  EXPECT_LT(st[0].item<double>(), 1.85);
  EXPECT_LT(st[1].item<double>(), st[0].item<double>() - 0.15);
  EXPECT_GT(st[2].item<double>(), st[0].item<double>() + 0.15);
  // Joints follow the shape: a taller body has longer legs.
  auto J = body->rest_joints(b);
  auto leg = (J.select(1, 1) - J.select(1, 7)).norm(2, -1);
  EXPECT_GT(leg[2].item<double>(), leg[1].item<double>() + 0.05);
}

TEST(ProceduralBody, DrivenByAnAmassStylePose) {
  auto& body = test::procedural_body();
  SyntheticOptions o;
  o.count = 1;
  o.actions = {"walk"};
  auto m = synthesize_locomotion(*body, o).motions[0];
  auto R = axis_angle_to_matrix(m.poses);
  auto out = body->forward(m.betas.unsqueeze(0).expand({m.num_frames(), -1}), R, m.trans);
  EXPECT_TRUE(torch::isfinite(out.vertices).all().item<bool>());
  // No vertex is thrown away from the body: every vertex stays within 1.2 m of the pelvis.
  auto dist = (out.vertices - out.joints.select(1, 0).unsqueeze(1)).norm(2, -1);
  EXPECT_LT(dist.max().item<double>(), 1.2);
  // Edge lengths stay close to the rest pose (LBS without tearing): 99th percentile stretch < 1.6.
  const auto& f = body->faces();
  auto edge = [&](const torch::Tensor& v, int a, int b) { return (v.index_select(-2, f.select(1, a)) - v.index_select(-2, f.select(1, b))).norm(2, -1); };
  auto rest = body->shaped_vertices(m.betas.unsqueeze(0));
  auto ratio = edge(out.vertices, 0, 1) / edge(rest, 0, 1).clamp_min(1e-6);
  EXPECT_LT(torch::quantile(ratio.flatten(), 0.99).item<double>(), 1.6);
}

}  // namespace
}  // namespace motionspace
