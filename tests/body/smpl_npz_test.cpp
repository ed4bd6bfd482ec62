#include "motionspace/body/smpl_npz.h"

#include <gtest/gtest.h>

#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::max_abs_diff;

/// `values` as a little-endian uint32 npy array of `shape`.
NpyArray uint32_array(const std::vector<int64_t>& values, std::vector<int64_t> shape) {
  NpyArray a;
  a.descr = "<u4";
  a.shape = std::move(shape);
  for (int64_t v : values) {
    const auto u = static_cast<uint32_t>(v);
    a.data.append(reinterpret_cast<const char*>(&u), 4);
  }
  return a;
}

/// Writes a small SMPL-family model.npz in the exact layout of the licensed files: float64 arrays,
/// `kintree_table` uint32 with 4294967295 as the root's parent, `f` uint32, posedirs [V,3,P].
std::string write_fake_smpl(const std::string& dir, int J, const std::vector<std::string>& drop = {},
                            const std::map<std::string, torch::Tensor>& replace = {}) {
  torch::manual_seed(J);
  const int V = 3 * J;
  std::map<std::string, torch::Tensor> a;
  a["v_template"] = torch::randn({V, 3}, torch::kDouble);
  a["shapedirs"] = 0.01 * torch::randn({V, 3, 10}, torch::kDouble);
  a["posedirs"] = 0.001 * torch::randn({V, 3, (J - 1) * 9}, torch::kDouble);
  auto reg = torch::rand({J, V}, torch::kDouble);
  a["J_regressor"] = reg / reg.sum(1, true);
  auto w = torch::rand({V, J}, torch::kDouble);
  a["weights"] = w / w.sum(1, true);
  for (auto& [k, v] : replace) a[k] = v;
  auto keep = [&](const std::string& k) { return std::find(drop.begin(), drop.end(), k) == drop.end(); };
  NpzWriter wr;
  for (auto& [k, v] : a)
    if (keep(k)) wr.add(k, v);
  std::vector<int64_t> kin;
  for (int j = 0; j < J; ++j) kin.push_back(j == 0 ? 4294967295LL : (J == 24 ? kSmplParents[static_cast<size_t>(j)] : j - 1));
  for (int j = 0; j < J; ++j) kin.push_back(j);
  if (keep("kintree_table")) wr.add_raw("kintree_table", uint32_array(kin, {2, J}));
  std::vector<int64_t> faces;
  for (int i = 0; i < 3 * V; ++i) faces.push_back((7 * i) % V);
  if (keep("f")) wr.add_raw("f", uint32_array(faces, {V, 3}));
  const std::string path = dir + "/model_" + std::to_string(J) + "_" + std::to_string(drop.size() + 10 * replace.size()) + ".npz";
  wr.save(path);
  return path;
}

TEST(SmplNpz, LoadsSmplWithPosedirs) {
  const auto dir = test::temp_dir("smpl");
  // Build the file with int64 kintree (allowed by the loader) and check values and recognition.
  torch::manual_seed(3);
  const int J = 24, V = 40;
  NpzWriter w;
  auto v_template = torch::randn({V, 3}, torch::kDouble);
  auto reg = torch::rand({J, V}, torch::kDouble);
  reg = reg / reg.sum(1, true);
  auto wts = torch::rand({V, J}, torch::kDouble);
  wts = wts / wts.sum(1, true);
  auto posedirs = 0.001 * torch::randn({V, 3, (J - 1) * 9}, torch::kDouble);
  w.add("v_template", v_template);
  w.add("shapedirs", 0.01 * torch::randn({V, 3, 300}, torch::kDouble));
  w.add("posedirs", posedirs);
  w.add("J_regressor", reg);
  w.add("weights", wts);
  auto kin = torch::empty({2, J}, torch::kLong);
  for (int j = 0; j < J; ++j) {
    kin[0][j] = j == 0 ? -1 : kSmplParents[static_cast<size_t>(j)];
    kin[1][j] = j;
  }
  w.add("kintree_table", kin);
  w.add("f", torch::randint(0, V, {60, 3}, torch::kInt));
  w.save(dir + "/smpl.npz");

  auto d = load_smpl_npz(dir + "/smpl.npz");
  EXPECT_EQ(d.kind, "smpl");
  EXPECT_EQ(d.num_joints(), 24);
  EXPECT_EQ(d.num_betas(), 16);  // default min(16, 300)
  EXPECT_EQ(d.joint_names[16], "left_shoulder");
  EXPECT_EQ(d.parents[0], -1);
  ASSERT_TRUE(d.posedirs.defined());
  EXPECT_EQ(d.posedirs.sizes(), (std::vector<int64_t>{207, V * 3}));
  // posedirs [V,3,P] → [P,V*3] as smplx's lbs reshapes it.
  EXPECT_NEAR(d.posedirs[5][3 * 7 + 2].item<double>(), posedirs[7][2][5].item<double>(), 1e-7);
  EXPECT_EQ(load_smpl_npz(dir + "/smpl.npz", 10).num_betas(), 10);
  EXPECT_THROW(load_smpl_npz(dir + "/smpl.npz", 301), ParseError);
}

TEST(SmplNpz, RecognisesSmplhAndSmplxByJointCount) {
  const auto dir = test::temp_dir("smplhx");
  for (int J : {52, 55}) {
    auto d = load_smpl_npz(write_fake_smpl(dir, J));
    EXPECT_EQ(d.kind, J == 52 ? "smplh" : "smplx");
    EXPECT_EQ(d.num_joints(), J);
    EXPECT_EQ(d.joint_names.size(), static_cast<size_t>(J));
    EXPECT_EQ(d.joint_names[22], J == 52 ? "left_index1" : "jaw");
  }
}

TEST(SmplNpz, ErrorsNameTheKey) {
  const auto dir = test::temp_dir("smplbad");
  auto expect_error = [](const std::string& path, const std::string& key, const std::string& needle) {
    try {
      load_smpl_npz(path);
      FAIL() << "expected ParseError for " << key;
    } catch (const ParseError& e) {
      EXPECT_EQ(e.position(), key) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  };
  expect_error(write_fake_smpl(dir, 30), "J_regressor", "expected 24 (SMPL), 52 (SMPL-H) or 55 (SMPL-X) joints, got 30");
  auto p = write_fake_smpl(dir, 24, {"weights"});
  expect_error(p, "weights", "missing key");
  p = write_fake_smpl(dir, 24, {}, {{"v_template", torch::zeros({72, 2}, torch::kDouble)}});
  expect_error(p, "v_template", "expected shape [*,3], got [72,2]");
  auto nan = torch::rand({72, 24}, torch::kDouble);
  nan[3][4] = std::nan("");
  p = write_fake_smpl(dir, 24, {}, {{"weights", nan}});
  expect_error(p, "weights", "NaN");
}

TEST(SmplNpz, SaveLoadRoundTripOfTheProceduralBody) {
  const auto dir = test::temp_dir("save");
  const auto& d = test::procedural_body()->data();
  save_body_model_npz(d, dir + "/procedural.npz");
  auto back = load_smpl_npz(dir + "/procedural.npz", static_cast<int>(d.num_betas()));
  EXPECT_EQ(back.kind, "procedural");
  EXPECT_LT(max_abs_diff(back.v_template, d.v_template), 1e-7);
  EXPECT_LT(max_abs_diff(back.shapedirs, d.shapedirs), 1e-7);
  EXPECT_LT(max_abs_diff(back.J_regressor, d.J_regressor), 1e-7);
  EXPECT_TRUE(torch::equal(back.faces, d.faces));
  EXPECT_EQ(back.parents, d.parents);
  EXPECT_EQ(back.shape_names, d.shape_names);
  // The same pose gives the same mesh through both models.
  BodyModel a(d), b(back);
  torch::manual_seed(0);
  auto R = axis_angle_to_matrix(0.3 * torch::randn({2, 24, 3}));
  auto betas = torch::randn({2, d.num_betas()});
  EXPECT_LT(max_abs_diff(a->forward(betas, R, torch::zeros({2, 3})).vertices, b->forward(betas, R, torch::zeros({2, 3})).vertices), 1e-5);
}

}  // namespace
}  // namespace motionspace
