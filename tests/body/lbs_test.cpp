#include "motionspace/body/lbs.h"

#include <gtest/gtest.h>

#include <cmath>

#include "motionspace/body/body_model.h"
#include "motionspace/geometry/rotation.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::max_abs_diff;

/// Two bones: root at the origin, child joint at (0,1,0). v0 follows the root, v1 the child,
/// v2 (at the child joint) is split half/half, v3 = (1,1,0) is split 0.25/0.75.
/// The regressor puts J0 on v0's mirror average and J1 at v2, so J = [(0,0,0), (0,1,0)].
BodyModelData two_bone_model() {
  BodyModelData d;
  d.kind = "two_bone";
  d.v_template = torch::tensor({{0.0f, 0.5f, 0.0f}, {0.0f, 1.5f, 0.0f}, {0.0f, 1.0f, 0.0f}, {1.0f, 1.0f, 0.0f}, {0.0f, -0.5f, 0.0f}});
  d.weights = torch::tensor({{1.0f, 0.0f}, {0.0f, 1.0f}, {0.5f, 0.5f}, {0.25f, 0.75f}, {1.0f, 0.0f}});
  d.J_regressor = torch::tensor({{0.5f, 0.0f, 0.0f, 0.0f, 0.5f}, {0.0f, 0.0f, 1.0f, 0.0f, 0.0f}});
  // One shape direction: stretch along +Y proportional to height.
  d.shapedirs = torch::zeros({5, 3, 1});
  d.shapedirs.select(1, 1).select(1, 0).copy_(d.v_template.select(1, 1) * 0.1);
  d.faces = torch::tensor({{0, 1, 2}, {1, 2, 3}}, torch::kLong);
  d.parents = {-1, 0};
  d.joint_names = {"root", "child"};
  return d;
}

torch::Tensor rz(double angle) { return axis_angle_to_matrix(torch::tensor({{0.0f, 0.0f, static_cast<float>(angle)}})); }

TEST(Lbs, TwoBoneModelMatchesHandComputedValues) {
  BodyModel model(two_bone_model());
  const double pi = 3.14159265358979323846;
  // Child rotated by +90° about Z: a point p on the child moves to J1 + Rz(90°)(p − J1) = (−(y−1), 1 + x, 0).
  auto R = torch::stack({torch::eye(3), rz(pi / 2)[0]}).unsqueeze(0);
  auto out = model->forward(torch::zeros({1, 1}), R, torch::tensor({{0.1f, 0.2f, 0.3f}}));
  auto v = out.vertices[0] - torch::tensor({0.1f, 0.2f, 0.3f});
  EXPECT_LT(max_abs_diff(v[0], torch::tensor({0.0f, 0.5f, 0.0f})), 1e-6);   // root only
  EXPECT_LT(max_abs_diff(v[1], torch::tensor({-0.5f, 1.0f, 0.0f})), 1e-6);  // child only
  EXPECT_LT(max_abs_diff(v[2], torch::tensor({0.0f, 1.0f, 0.0f})), 1e-6);   // on the joint: fixed
  // v3 = (1,1,0): 0.25·(1,1,0) + 0.75·(0,2,0) = (0.25, 1.75, 0).
  EXPECT_LT(max_abs_diff(v[3], torch::tensor({0.25f, 1.75f, 0.0f})), 1e-6);
  EXPECT_LT(max_abs_diff(out.joints[0], torch::tensor({{0.1f, 0.2f, 0.3f}, {0.1f, 1.2f, 0.3f}})), 1e-6);

  // Root rotated by 90° about Z carries everything: (x, y) → (−y, x).
  auto R2 = torch::stack({rz(pi / 2)[0], torch::eye(3)}).unsqueeze(0);
  auto out2 = model->forward(torch::zeros({1, 1}), R2, torch::zeros({1, 3}));
  auto tv = two_bone_model().v_template;
  auto expected = torch::stack({-tv.select(1, 1), tv.select(1, 0), tv.select(1, 2)}, 1);
  EXPECT_LT(max_abs_diff(out2.vertices[0], expected), 1e-6);

  // Shape: β = 1 stretches Y by 10 %, so the child joint (regressed from v2) moves to y = 1.1.
  auto J = model->rest_joints(torch::ones({1, 1}));
  EXPECT_NEAR(J[0][1][1].item<double>(), 1.1, 1e-6);
}

TEST(Lbs, PoseCorrectivesAreAddedBeforeSkinning) {
  auto d = two_bone_model();
  // P = (J−1)·9 = 9 features; feature 0 is (R_child − I)_00 = cos θ − 1 for a rotation about Z.
  d.posedirs = torch::zeros({9, 15});
  d.posedirs[0][3 * 1 + 2] = 1.0f;  // moves v1 along Z by (cos θ − 1)
  BodyModel model(d);
  const double theta = 0.7;
  auto R = torch::stack({torch::eye(3), rz(theta)[0]}).unsqueeze(0);
  auto out = model->forward(torch::zeros({1, 1}), R, torch::zeros({1, 3}));
  // v1 is rigidly attached to the child, rotation about Z keeps z: the offset shows unchanged.
  EXPECT_NEAR(out.vertices[0][1][2].item<double>(), std::cos(theta) - 1.0, 1e-6);
}

TEST(Lbs, AcceptsSmplLayoutForLargerSkeletons) {
  // A 52-joint chain model (SMPL-H sized) accepts [B,24,3,3] rotations: fingers get the identity.
  BodyModelData d;
  const int J = 52;
  d.kind = "smplh";
  d.v_template = torch::rand({J, 3});
  d.weights = torch::eye(J);
  d.J_regressor = torch::eye(J);
  d.shapedirs = torch::zeros({J, 3, 1});
  d.faces = torch::tensor({{0, 1, 2}}, torch::kLong);
  d.parents.push_back(-1);
  for (int j = 1; j < J; ++j) d.parents.push_back(j - 1);
  BodyModel model(d);
  auto R24 = torch::eye(3).expand({2, 24, 3, 3});
  auto out = model->forward(torch::zeros({2, 1}), R24, torch::zeros({2, 3}));
  EXPECT_EQ(out.vertices.sizes(), (std::vector<int64_t>{2, J, 3}));
  EXPECT_LT(max_abs_diff(out.vertices[0], d.v_template), 1e-6);
  EXPECT_THROW(model->forward(torch::zeros({2, 1}), torch::eye(3).expand({2, 23, 3, 3}), torch::zeros({2, 3})), c10::Error);
}

/// Body forward written with the pure LBS functions in double precision, on the procedural body.
torch::Tensor forward_double(const BodyModelData& d, const torch::Tensor& betas, const torch::Tensor& aa, const torch::Tensor& trans) {
  auto v_shaped = d.v_template.to(torch::kDouble).unsqueeze(0) + blend_shapes(betas, d.shapedirs.to(torch::kDouble));
  auto J = vertices_to_joints(d.J_regressor.to(torch::kDouble), v_shaped);
  auto fk = rigid_transform(axis_angle_to_matrix(aa), J, d.parents);
  return skin(v_shaped, d.weights.to(torch::kDouble), fk.A) + trans.unsqueeze(1);
}

TEST(Lbs, AutogradMatchesFiniteDifferences) {
  const auto& d = test::procedural_body()->data();
  torch::manual_seed(1);
  auto betas = (0.5 * torch::randn({1, d.num_betas()}, torch::kDouble)).requires_grad_(true);
  auto aa = (0.4 * torch::randn({1, 24, 3}, torch::kDouble)).requires_grad_(true);
  auto trans = torch::randn({1, 3}, torch::kDouble).requires_grad_(true);
  auto weights = torch::randn({1, d.num_vertices(), 3}, torch::kDouble);
  auto loss_of = [&](const torch::Tensor& b, const torch::Tensor& a, const torch::Tensor& t) {
    return (forward_double(d, b, a, t) * weights).sum();
  };
  loss_of(betas, aa, trans).backward();
  const double eps = 1e-6;
  auto check = [&](torch::Tensor x, const torch::Tensor& grad, int64_t index, int which) {
    auto xp = x.detach().clone(), xm = x.detach().clone();
    xp.view(-1)[index] += eps;
    xm.view(-1)[index] -= eps;
    auto lp = which == 0 ? loss_of(xp, aa.detach(), trans.detach()) : which == 1 ? loss_of(betas.detach(), xp, trans.detach()) : loss_of(betas.detach(), aa.detach(), xp);
    auto lm = which == 0 ? loss_of(xm, aa.detach(), trans.detach()) : which == 1 ? loss_of(betas.detach(), xm, trans.detach()) : loss_of(betas.detach(), aa.detach(), xm);
    const double fd = (lp.item<double>() - lm.item<double>()) / (2 * eps);
    const double g = grad.view(-1)[index].item<double>();
    EXPECT_NEAR(g, fd, 1e-5 * std::max(1.0, std::abs(fd))) << "input " << which << " index " << index;
  };
  for (int64_t i : {0, 3, 7}) check(betas, betas.grad(), i, 0);
  for (int64_t i : {0, 1, 5, 13, 30, 50, 62}) check(aa, aa.grad(), i, 1);
  for (int64_t i : {0, 1, 2}) check(trans, trans.grad(), i, 2);
}

TEST(Lbs, BodyModelIsDifferentiableInAllInputs) {
  auto& body = test::procedural_body();
  auto betas = torch::zeros({2, body->num_betas()}).requires_grad_(true);
  auto R = torch::eye(3).expand({2, 24, 3, 3}).clone().requires_grad_(true);
  auto trans = torch::zeros({2, 3}).requires_grad_(true);
  auto out = body->forward(betas, R, trans);
  out.vertices.pow(2).sum().backward();
  for (const auto& g : {betas.grad(), R.grad(), trans.grad()}) {
    ASSERT_TRUE(g.defined());
    EXPECT_TRUE(torch::isfinite(g).all().item<bool>());
    EXPECT_GT(g.abs().sum().item<double>(), 0.0);
  }
}

}  // namespace
}  // namespace motionspace
