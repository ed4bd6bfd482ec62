// Interpolation baselines, motion-quality measures and the morphology analysis (Section 4.3–4.4).
#include <gtest/gtest.h>

#include "motionspace/analysis/interpolation.h"
#include "motionspace/analysis/morphology.h"
#include "motionspace/analysis/motion_quality.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/render.h"
#include "motionspace/motion/motion.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::max_abs_diff;
using test::procedural_body;

AnchoredDataset walks(int count, bool coupling, uint64_t seed = 5) {
  SyntheticOptions o;
  o.count = count;
  o.seed = seed;
  o.actions = {"walk"};
  o.coupling = coupling;
  return anchor_dataset(synthesize_locomotion(*procedural_body(), o), *procedural_body());
}

TEST(MotionQuality, JerkOfACubicIsSixAndOfALineZero) {
  auto t = torch::linspace(0, 1, 50).unsqueeze(0);  // [1,N]
  auto cubic = torch::stack({t.pow(3), torch::zeros_like(t), torch::zeros_like(t)}, -1).unsqueeze(2);  // [1,N,1,3]
  EXPECT_NEAR(mean_jerk(cubic, t).item<double>(), 6.0, 1e-3);
  auto line = torch::stack({2 * t, -t, 0.5 * t}, -1).unsqueeze(2);
  EXPECT_NEAR(mean_jerk(line, t).item<double>(), 0.0, 1e-6);
}

TEST(MotionQuality, PlantedFeetDoNotSkateAndSlidingOrSinkingIsMeasured) {
  auto& body = procedural_body();
  auto d = walks(3, true);
  const DecodedMotion real{d.theta, d.gamma, d.tau};
  auto q = motion_quality(*body, real, d.betas);
  for (int64_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(q.duration_s[i].item<double>(), d.tau[i][-1].item<double>(), 1e-6);
    EXPECT_LT(q.skating_cm_s[i].item<double>(), 8.0) << "the generator plants the stance foot";
    EXPECT_GT(q.contact_fraction[i].item<double>(), 0.9);
    EXPECT_LT(q.penetration_mm[i].item<double>(), 1.0);
  }
  // Slide the whole body forward by an extra 1 m/s: the planted foot now slips at about 100 cm/s.
  auto slide = d.gamma.clone();
  slide.select(2, 2) += d.tau;
  auto qs = motion_quality(*body, {d.theta, slide, d.tau}, d.betas);
  for (int64_t i = 0; i < 3; ++i) EXPECT_NEAR(qs.skating_cm_s[i].item<double>(), q.skating_cm_s[i].item<double>() + 100.0, 15.0);
  // Sink it 2 cm: the lowest vertex is about 20 mm below the ground at every anchor.
  auto sink = d.gamma.clone();
  sink.select(2, 1) -= 0.02;
  auto qp = motion_quality(*body, {d.theta, sink, d.tau}, d.betas);
  for (int64_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(qp.penetration_mm[i].item<double>(), 20.0, 1.5);
    EXPECT_GE(qp.penetration_max_mm[i].item<double>(), qp.penetration_mm[i].item<double>());
  }
}

TEST(Interpolation, BaselinesStartAndEndAtTheirEndpoints) {
  auto d = walks(2, true);
  auto [m, b] = slerp_interpolation(d.theta, d.gamma, d.tau, d.betas, 5);
  ASSERT_EQ(m.theta.size(0), 5);
  auto R = rotation_6d_to_matrix(m.theta), R_in = rotation_6d_to_matrix(d.theta);
  EXPECT_LT(max_abs_diff(R[0], R_in[0]), 1e-4);
  EXPECT_LT(max_abs_diff(R[4], R_in[1]), 1e-4);
  EXPECT_LT(max_abs_diff(m.gamma[2], 0.5 * (d.gamma[0] + d.gamma[1])), 1e-5);
  EXPECT_LT(max_abs_diff(m.tau[2], 0.5 * (d.tau[0] + d.tau[1])), 1e-6);
  EXPECT_LT(max_abs_diff(b[2], 0.5 * (d.betas[0] + d.betas[1])), 1e-6);
  // Per joint, the midpoint rotation is halfway: equal angles to both ends.
  auto angle = [](const torch::Tensor& A, const torch::Tensor& B) {
    return matrix_to_axis_angle(torch::matmul(A.transpose(-1, -2), B)).norm(2, -1);
  };
  EXPECT_LT(max_abs_diff(angle(R_in[0], R[2]), angle(R[2], R_in[1])), 1e-3);

  auto train = walks(40, true, 9);
  const PcaBaseline pca(train, 20);
  auto [p, pb] = pca_interpolation(pca, d, 3);
  const auto rec = pca.reconstruct(d);
  // Projecting tensors (β zero-padded) is projecting the dataset.
  auto coefficients = pca.project(d);
  EXPECT_LT(max_abs_diff(pca.project(d.theta, d.gamma, d.tau, d.betas), coefficients), 1e-9);
  auto padded = d.betas.clone();
  padded.narrow(1, 4, padded.size(1) - 4).zero_();
  EXPECT_LT(max_abs_diff(pca.project(d.theta, d.gamma, d.tau, d.betas.narrow(1, 0, 4)), pca.project(d.theta, d.gamma, d.tau, padded)), 1e-9);
  EXPECT_THROW(pca.project(d.theta, d.gamma, d.tau.narrow(1, 0, 3), d.betas), c10::Error);
  EXPECT_LT(max_abs_diff(p.theta[0], rec.theta[0]), 1e-4);
  EXPECT_LT(max_abs_diff(p.gamma[2], rec.gamma[1]), 1e-4);
  EXPECT_LT(max_abs_diff(p.tau[1], 0.5 * (rec.tau[0] + rec.tau[1])), 1e-4);
}

TEST(Render, ColormapTilesAndTimeCoding) {
  auto c = colormap(torch::tensor({-1.0f, 0.0f, 1.0f, 2.0f}));
  EXPECT_LT(max_abs_diff(c[0], c[1]), 1e-6);  // clamped
  EXPECT_LT(max_abs_diff(c[2], c[3]), 1e-6);
  EXPECT_GT(c[2][0].item<float>(), 0.9f);     // yellow end
  EXPECT_LT(c[1][1].item<float>(), 0.05f);    // dark start
  Image a{2, 3, std::vector<unsigned char>(24, 0)}, b{4, 1, std::vector<unsigned char>(16, 0)};
  auto t = tile_images({a, b, a}, 2, 1);
  EXPECT_EQ(t.width, 2 * 4 + 1);
  EXPECT_EQ(t.height, 2 * 3 + 1);
  EXPECT_EQ(t.rgba[0], 255);  // background: a (2 wide) is centred in a 4-wide cell …
  EXPECT_EQ(t.rgba[4], 0);    // … so its first pixel is the second
  auto d = walks(1, true);
  auto v = anchor_meshes(*procedural_body(), d.theta, d.gamma, d.betas)[0];
  auto meshes = time_coded_meshes(v, d.tau[0], procedural_body()->faces(), 4);
  ASSERT_EQ(meshes.size(), 4u);
  EXPECT_LT(max_abs_diff(meshes[3].vertices, v[-1]), 1e-6);
  EXPECT_NE(meshes[0].color, meshes[3].color);
}

TEST(Morphology, GradientIsLargestOnTheCoupledBodyParts) {
  // The generator couples stride to leg length (β2 is mostly leg length) and arm abduction to
  // waist girth (β4 is mostly weight). A decoder that learnt the coupling moves the legs most for
  // β2 and the arms most for β4; without the coupling in the data the arms barely respond to β4.
  auto& body = procedural_body();
  const auto W = body->data().weights;
  const std::vector<int64_t> legs = {1, 2, 4, 5, 7, 8, 10, 11}, arms = {16, 17, 18, 19, 20, 21, 22, 23}, torso = {0, 3, 6, 9, 13, 14};
  double arm_response[2];
  for (bool coupling : {true, false}) {
    auto d = walks(240, coupling);
    auto model = test::linear_motion_space(d);
    auto z = model->encode(d.theta.narrow(0, 0, 1), d.gamma.narrow(0, 0, 1), d.tau.narrow(0, 0, 1)).first[0].detach();
    MorphologyOptions mo;
    mo.components = {1, 3};
    auto e = morphology_effect(*model, *body, z, mo);
    ASSERT_EQ(e.components.size(), 2u);
    const auto& g2 = e.components[0].gradient_vertex, & g4 = e.components[1].gradient_vertex;
    ASSERT_EQ(g2.size(0), body->num_vertices());
    const double arms4 = part_mean(g4, W, arms), legs4 = part_mean(g4, W, legs), torso4 = part_mean(g4, W, torso);
    arm_response[coupling ? 0 : 1] = arms4 / torso4;
    if (coupling) {
      EXPECT_GT(part_mean(g2, W, legs), part_mean(g2, W, arms)) << "leg length moves the legs most";
      EXPECT_GT(arms4, legs4) << "girth moves the arms most";
      EXPECT_GT(arms4, 1.5 * torso4);
      // The ±3σ motions differ from the body swap, and the report is readable.
      EXPECT_GT(e.components[1].distance_max_mm[1], 5.0);
      EXPECT_NE(e.brief_report().find("beta_4"), std::string::npos);
    }
  }
  EXPECT_GT(arm_response[0], 1.5 * arm_response[1]) << "the arm response comes from the coupling in the data";
}

}  // namespace
}  // namespace motionspace
