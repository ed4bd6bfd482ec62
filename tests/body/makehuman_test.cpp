// The MakeHuman/MPFB2 body model built from ../shared/data/mpfb2 (skips when absent).
#include "motionspace/body/makehuman.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>

#include "motionspace/body/smpl_npz.h"
#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/render.h"
#include "test_util.h"

namespace motionspace {
namespace {

struct Built {
  BodyModelData data;
  MakeHumanReport report;
};

/// The model with default options, built once per test binary: ctest runs every test in its own
/// process, so the first one leaves the model and report in a cache file keyed by this
/// executable's modification time (a rebuilt library relinks it, which invalidates the cache).
const Built* built() {
  static const Built* b = []() -> const Built* {
    namespace fs = std::filesystem;
    const auto dir = test::shared_data("mpfb2");
    if (dir.empty()) return nullptr;
    const auto stamp = fs::last_write_time(fs::read_symlink("/proc/self/exe")).time_since_epoch().count();
    const auto cache = fs::temp_directory_path() / ("motionspace-test-makehuman-" + std::to_string(stamp));
    auto* x = new Built;
    if (fs::exists(cache.string() + ".json")) {
      x->data = load_smpl_npz(cache.string() + ".npz");
      x->data.kind = "makehuman";
      const auto j = nlohmann::json::parse(read_file(cache.string() + ".json"));
      x->report.vertices = j["vertices"];
      x->report.boundary_edges = j["boundary_edges"];
      x->report.heldout_pca_mm = j["heldout_pca_mm"];
      x->report.regressor_mm = j["regressor_mm"];
      x->report.explained_variance = j["explained_variance"].get<std::vector<double>>();
    } else {
      x->data = build_makehuman_body(dir, {}, &x->report);
      save_body_model_npz(x->data, cache.string() + ".npz");
      const nlohmann::json j = {{"vertices", x->report.vertices}, {"boundary_edges", x->report.boundary_edges},
                                {"heldout_pca_mm", x->report.heldout_pca_mm}, {"regressor_mm", x->report.regressor_mm},
                                {"explained_variance", x->report.explained_variance}};
      write_file_atomically(cache.string() + ".json", j.dump());
    }
    std::cout << "[ MAKEHUMAN] " << x->report.brief_report() << "\n";
    return x;
  }();
  return b;
}

#define REQUIRE_ASSETS()                                                                                              \
  if (!built()) GTEST_SKIP() << "../shared/data/mpfb2 not found (set MOTIONSPACE_SHARED_DATA): skipping"

TEST(MakeHuman, MeshIsTheClosedBodyInMetres) {
  REQUIRE_ASSETS();
  const auto& d = built()->data;
  const auto& r = built()->report;
  EXPECT_EQ(d.kind, "makehuman");
  EXPECT_EQ(r.vertices, 13380);  // HM08's body group; helpers (eyes, teeth, tights, joint cubes) dropped
  EXPECT_EQ(r.boundary_edges, 0) << "the body group of HM08 is closed";
  EXPECT_EQ(d.faces.max().item<int64_t>(), d.num_vertices() - 1);
  auto y = d.v_template.select(1, 1);
  const double height = (y.max() - y.min()).item<double>();
  EXPECT_GT(height, 1.5);
  EXPECT_LT(height, 1.85);
  // T-pose: the wrists are level with the shoulders, far out along ±X.
  BodyModel body(d);
  auto J = body->rest_joints(torch::zeros({1, d.num_betas()}))[0];
  EXPECT_NEAR(J[20][1].item<double>(), J[16][1].item<double>(), 0.03);
  EXPECT_GT(J[20][0].item<double>() - J[16][0].item<double>(), 0.4);
  EXPECT_LT(J[21][0].item<double>() - J[17][0].item<double>(), -0.4);
  // Joint order, names and parents are SMPL's.
  for (int j = 0; j < kSmplJoints; ++j) {
    EXPECT_EQ(d.joint_names[static_cast<size_t>(j)], kSmplJointNames[static_cast<size_t>(j)]);
    EXPECT_EQ(d.parents[static_cast<size_t>(j)], kSmplParents[static_cast<size_t>(j)]);
  }
}

TEST(MakeHuman, WeightsSumToOneAndJointsLieInsideTheBody) {
  REQUIRE_ASSETS();
  const auto& d = built()->data;
  EXPECT_LT((d.weights.sum(1) - 1).abs().max().item<double>(), 1e-5);
  EXPECT_GE(d.weights.min().item<double>(), 0.0);
  BodyModel body(d);
  auto J = body->rest_joints(torch::zeros({1, d.num_betas()}))[0];
  auto w = test::winding_number(J, d.v_template, d.faces);
  for (int j = 0; j < kSmplJoints; ++j) EXPECT_GT(w[j].item<double>(), 0.5) << kSmplJointNames[static_cast<size_t>(j)] << " lies outside the body";
  // The regressor follows the rig's joint cubes on bodies it was not fitted on.
  EXPECT_LT(built()->report.regressor_mm, 10.0);
}

TEST(MakeHuman, ShapeSpaceIsRealisticAndCompact) {
  REQUIRE_ASSETS();
  const auto& d = built()->data;
  const auto& r = built()->report;
  EXPECT_EQ(d.num_betas(), 16);
  EXPECT_LT(r.heldout_pca_mm, 5.0);  // the bar, default number of components
  for (size_t k = 1; k < r.explained_variance.size(); ++k) EXPECT_LE(r.explained_variance[k], r.explained_variance[k - 1] + 1e-12);
  BodyModel body(d);
  auto b = torch::zeros({3, d.num_betas()});
  b[0][0] = -3.0;
  b[2][0] = 3.0;
  auto h = stature(*body, b);
  std::cout << "[ MAKEHUMAN] stature at beta1 = -3, 0, +3: " << h[0].item<double>() << ", " << h[1].item<double>() << ", " << h[2].item<double>() << " m\n";
  const double lo = std::min(h[0].item<double>(), h[2].item<double>()), hi = std::max(h[0].item<double>(), h[2].item<double>());
  EXPECT_GT(lo, 1.2);
  EXPECT_LT(lo, 1.6);
  EXPECT_GT(hi, 1.75);
  EXPECT_LT(hi, 2.2);
}

TEST(MakeHuman, AWalkingPoseDrivesItWithoutArtefacts) {
  REQUIRE_ASSETS();
  const auto& d = built()->data;
  BodyModel body(d);
  SyntheticOptions so;
  so.count = 1;
  so.actions = {"walk"};
  so.beta_std = 0;
  auto m = synthesize_locomotion(*body, so).motions[0];
  torch::NoGradGuard no_grad;
  auto R = axis_angle_to_matrix(m.poses);
  auto out = body->forward(torch::zeros({m.num_frames(), d.num_betas()}), R, m.trans);
  ASSERT_TRUE(torch::isfinite(out.vertices).all().item<bool>());
  // No edge stretches wildly and almost none collapses (broken weights would). LBS without pose
  // correctives compresses the armpit when the arms come down from the T-pose: a few edges there
  // keep only about a tenth of their length; 99.9 % keep more than 40 %.
  auto e0 = d.faces.select(1, 0), e1 = d.faces.select(1, 1);
  auto rest = (d.v_template.index_select(0, e0) - d.v_template.index_select(0, e1)).norm(2, -1);
  auto posed = (out.vertices.index_select(1, e0) - out.vertices.index_select(1, e1)).norm(2, -1);
  auto ratio = posed / rest.clamp_min(1e-6);
  EXPECT_LT(ratio.max().item<double>(), 3.0);
  EXPECT_GT(ratio.min().item<double>(), 0.05);
  EXPECT_GT(std::get<0>(ratio.flatten().sort()).index({ratio.numel() / 1000}).item<double>(), 0.4);
  // Save / load in the SMPL layout gives the same body.
  const auto dir = test::temp_dir("makehuman");
  save_body_model_npz(d, dir + "/model.npz");
  BodyModel again(load_smpl_npz(dir + "/model.npz"));
  EXPECT_FALSE(again->data().posedirs.defined());
  auto out2 = again->forward(torch::zeros({m.num_frames(), d.num_betas()}), R, m.trans);
  EXPECT_LT(test::max_abs_diff(out.vertices, out2.vertices), 1e-5);
  // Headless picture of one frame.
  if (!render_available()) GTEST_SKIP() << "no OSMesa: picture skipped";
  render_png(dir + "/walk.png", {RenderMesh{out.vertices[m.num_frames() / 4], body->faces()}});
  EXPECT_GT(std::filesystem::file_size(dir + "/walk.png"), 10000u);
}

}  // namespace
}  // namespace motionspace
