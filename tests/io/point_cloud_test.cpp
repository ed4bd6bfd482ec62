#include "motionspace/io/point_cloud.h"

#include <gtest/gtest.h>

#include <fstream>

#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::max_abs_diff;

/// The ParseError message of `f`, or "" when it does not throw one.
template <class F>
std::string parse_error_of(F&& f) {
  try {
    f();
  } catch (const ParseError& e) {
    return e.what();
  }
  return "";
}

TEST(PointCloud, ReadsEveryFormatAndKeepsEmptyFrames) {
  const auto dir = test::temp_dir("pc");
  auto pts = torch::rand({40, 3});
  save_point_cloud(dir + "/a.ply", pts);
  EXPECT_LT(max_abs_diff(load_point_cloud(dir + "/a.ply"), pts), 1e-6);
  std::ofstream(dir + "/b.xyz") << "# scan\n0 1 2 0.5\n3, 4, 5\n\n";
  auto b = load_point_cloud(dir + "/b.xyz");
  ASSERT_EQ(b.size(0), 2);
  EXPECT_FLOAT_EQ(b[1][2].item<float>(), 5.0f);
  std::ofstream(dir + "/c.obj") << "v 1 2 3\nv 4 5 6\nvn 0 0 1\n";
  EXPECT_EQ(load_point_cloud(dir + "/c.obj").size(0), 2);
  std::ofstream(dir + "/d.xyz") << "";
  EXPECT_EQ(load_point_cloud(dir + "/d.xyz").size(0), 0);
  // A sequence in one npz: points + offsets (frame 1 is empty).
  NpzWriter w;
  w.add("points", torch::rand({7, 3}));
  w.add("offsets", torch::tensor({0, 3, 3, 7}, torch::kLong));
  w.save(dir + "/seq.npz");
  auto seq = load_scans({dir + "/seq.npz"}).scans;
  ASSERT_EQ(seq.size(), 3u);
  EXPECT_EQ(seq[1].size(0), 0);
  EXPECT_EQ(seq[2].size(0), 4);
  // A folder: its scans sorted by name.
  std::filesystem::create_directories(dir + "/f");
  save_point_cloud(dir + "/f/frame_002.ply", pts.narrow(0, 0, 5));
  save_point_cloud(dir + "/f/frame_001.ply", pts.narrow(0, 0, 3));
  auto folder = load_scans({dir + "/f"}).scans;
  ASSERT_EQ(folder.size(), 2u);
  EXPECT_EQ(folder[0].size(0), 3);
  EXPECT_TRUE(load_scans({dir + "/f"}).times.empty());
  // AMASS-style mocap without vids: unlabelled points per frame, times from the frame rate.
  auto markers = torch::rand({4, 5, 3});
  markers[2][1][0] = NAN;  // not seen in frame 2
  NpzWriter m;
  m.add("markers", markers);
  m.add("mocap_framerate", torch::tensor(120.0));
  m.save(dir + "/mocap.npz");
  auto mocap = load_scans({dir + "/mocap.npz"});
  ASSERT_EQ(mocap.scans.size(), 4u);
  EXPECT_EQ(mocap.scans[2].size(0), 4);
  EXPECT_LT(max_abs_diff(mocap.scans[0], markers[0]), 1e-7);
  ASSERT_EQ(mocap.times.size(), 4u);
  EXPECT_DOUBLE_EQ(mocap.times[3], 3.0 / 120.0);
  EXPECT_NE(parse_error_of([&] { load_scans({dir + "/mocap.npz", dir + "/f"}); }).find("only scan input"), std::string::npos);
}

TEST(PointCloud, BadInputNamesFileAndPlace) {
  const auto dir = test::temp_dir("pcbad");
  std::ofstream(dir + "/nan.xyz") << "0 0 0\n1 nan 2\n";
  EXPECT_NE(parse_error_of([&] { load_point_cloud(dir + "/nan.xyz"); }).find("line 2"), std::string::npos);
  std::ofstream(dir + "/short.xyz") << "0 0\n";
  EXPECT_NE(parse_error_of([&] { load_point_cloud(dir + "/short.xyz"); }).find("expected x y z"), std::string::npos);
  std::ofstream(dir + "/x.las") << "";
  EXPECT_NE(parse_error_of([&] { load_point_cloud(dir + "/x.las"); }).find("unknown scan format"), std::string::npos);
  std::filesystem::create_directories(dir + "/empty");
  EXPECT_NE(parse_error_of([&] { load_scans({dir + "/empty"}); }).find("holds no scan"), std::string::npos);
  std::ofstream(dir + "/t.txt") << "0\n0.1\n0.1\n";
  EXPECT_NE(parse_error_of([&] { load_times(dir + "/t.txt"); }).find("increase strictly"), std::string::npos);
}

TEST(PointCloud, MarkersFromNpzAndCsv) {
  const auto dir = test::temp_dir("markers");
  auto pos = torch::rand({4, 3, 3});
  pos[2][1][0] = NAN;  // missing
  NpzWriter w;
  w.add("markers", pos);
  w.add("vids", torch::tensor({10, 20, 30}, torch::kLong));
  w.save(dir + "/m.npz");
  auto m = load_markers(dir + "/m.npz", 100);
  EXPECT_EQ(m.num_frames(), 4);
  EXPECT_FALSE(m.observed[2][1].item<bool>());
  EXPECT_TRUE(m.observed[2][0].item<bool>());
  EXPECT_TRUE(torch::isfinite(m.positions).all().item<bool>());
  EXPECT_NE(parse_error_of([&] { load_markers(dir + "/m.npz", 25); }).find("vids"), std::string::npos);
  std::ofstream(dir + "/m.csv") << "frame,vertex,x,y,z\n0,5,0.1,0.2,0.3\n2,7,1,2,3\n2,5,4,5,6\n";
  auto c = load_markers(dir + "/m.csv");
  EXPECT_EQ(c.num_frames(), 3);
  EXPECT_EQ(c.vertex_ids.size(0), 2);
  EXPECT_TRUE(c.observed[2][1].item<bool>());
  EXPECT_FALSE(c.observed[1][0].item<bool>());
  EXPECT_FLOAT_EQ(c.positions[2][0][2].item<float>(), 6.0f);
  std::ofstream(dir + "/bad.csv") << "frame,vertex,x,y,z\n0,5,0.1,0.2\n";
  EXPECT_NE(parse_error_of([&] { load_markers(dir + "/bad.csv"); }).find("line 2"), std::string::npos);
}

}  // namespace
}  // namespace motionspace
