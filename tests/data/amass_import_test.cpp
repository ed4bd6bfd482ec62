#include "motionspace/data/amass_import.h"

#include <gtest/gtest.h>

#include "motionspace/body/body_model.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {

/// A synthetic motion (Y up) written as an AMASS file (Z up) with `joints` joints per frame.
RawMotion write_amass(const std::string& path, int joints, double fps, bool with_rate = true) {
  auto& body = *test::procedural_body();
  SyntheticOptions so;
  so.count = 1;
  so.seed = 5;
  so.fps = fps;
  so.actions = {"walk_turn_left"};
  auto m = synthesize_locomotion(body, so).motions[0];
  const int64_t T = m.num_frames();
  // Y up → Z up: R_cᵀ, about the pelvis.
  auto Rc = z_up_to_y_up();
  torch::NoGradGuard no_grad;
  auto J0 = body.rest_joints(m.betas.unsqueeze(0))[0][0];
  auto poses = m.poses.clone();
  poses.select(1, 0).copy_(matrix_to_axis_angle(torch::matmul(Rc.t(), axis_angle_to_matrix(m.poses.select(1, 0)))));
  auto trans = torch::matmul(m.trans + J0, Rc) - J0;  // rows: (R_cᵀ·(γ + J₀))ᵀ
  auto all = torch::zeros({T, joints, 3});
  if (joints == 24) all.copy_(poses);
  else {
    all.narrow(1, 0, 22).copy_(poses.narrow(1, 0, 22));
    all.narrow(1, 22, joints - 22).copy_(0.2 * torch::randn({T, joints - 22, 3}));  // fingers etc., dropped on import
  }
  auto betas16 = torch::zeros({16});
  betas16.narrow(0, 0, m.betas.size(0)).copy_(m.betas);
  NpzWriter w;
  w.add("poses", all.reshape({T, -1}).to(torch::kDouble));
  w.add("trans", trans.to(torch::kDouble));
  w.add("betas", betas16.to(torch::kDouble));
  w.add_string("gender", "female");
  if (with_rate) w.add("mocap_framerate", torch::tensor(fps, torch::kDouble));
  w.save(path);
  return m;
}

TEST(AmassImport, SmplSmplhSmplxLayoutsAndZUp) {
  const auto dir = test::temp_dir("amass");
  auto& body = *test::procedural_body();
  for (int joints : {24, 52, 55}) {
    const std::string path = dir + "/walk_" + std::to_string(joints) + "_poses.npz";
    auto m = write_amass(path, joints, 30.0);
    std::string gender;
    auto got = load_amass(path, body, {}, &gender);
    EXPECT_EQ(gender, "female");
    EXPECT_EQ(got.label, "walk");
    ASSERT_EQ(got.poses.sizes(), m.poses.sizes());
    EXPECT_EQ(got.betas.size(0), 16);  // all given coefficients are kept
    // Joints 0–21 (root turned back to Y up) and translation are the original motion's.
    auto R0 = axis_angle_to_matrix(got.poses.narrow(1, 0, 22)), R1 = axis_angle_to_matrix(m.poses.narrow(1, 0, 22));
    EXPECT_LT(test::max_abs_diff(R0, R1), 1e-4) << joints;
    EXPECT_LT(test::max_abs_diff(got.trans, m.trans), 1e-4) << joints;
    if (joints != 24) { EXPECT_LT(got.poses.narrow(1, 22, 2).abs().max().item<double>(), 1e-12); }  // no SMPL hands there
  }
  // Resampling 120 → 30 fps keeps the duration.
  const std::string fast = dir + "/run_120.npz";
  auto m = write_amass(fast, 24, 120.0);
  AmassImportOptions o;
  o.fps = 30;
  auto d = import_amass({fast}, body, o);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_DOUBLE_EQ(d.motions[0].fps, 30.0);
  EXPECT_NEAR(d.motions[0].duration(), m.duration(), 1.0 / 30);
  EXPECT_EQ(d.text_attributes.at("gender")[0], "female");
}

TEST(AmassImport, ErrorsNameFileAndKey) {
  const auto dir = test::temp_dir("amass-bad");
  auto& body = *test::procedural_body();
  write_amass(dir + "/norate.npz", 24, 30.0, /*with_rate=*/false);
  try {
    load_amass(dir + "/norate.npz", body);
    ADD_FAILURE() << "no error";
  } catch (const ParseError& e) {
    EXPECT_EQ(e.position(), "mocap_framerate");
    EXPECT_EQ(e.file(), dir + "/norate.npz");
  }
  NpzWriter w;
  w.add("poses", torch::zeros({4, 100}, torch::kDouble));
  w.add("trans", torch::zeros({4, 3}, torch::kDouble));
  w.add("mocap_framerate", torch::tensor(60.0, torch::kDouble));
  w.save(dir + "/wide.npz");
  try {
    load_amass(dir + "/wide.npz", body);
    ADD_FAILURE() << "no error";
  } catch (const ParseError& e) {
    EXPECT_EQ(e.position(), "poses");
    EXPECT_NE(std::string(e.what()).find("got 100"), std::string::npos);
  }
  NpzWriter n;
  auto p = torch::zeros({4, 72}, torch::kDouble);
  p[2][5] = std::nan("");
  n.add("poses", p);
  n.add("trans", torch::zeros({4, 3}, torch::kDouble));
  n.add("mocap_frame_rate", torch::tensor(60.0, torch::kDouble));
  n.save(dir + "/nan.npz");
  try {
    load_amass(dir + "/nan.npz", body);
    ADD_FAILURE() << "no error";
  } catch (const ParseError& e) {
    EXPECT_EQ(e.position(), "poses");
  }
}

}  // namespace
}  // namespace motionspace
