#include "motionspace/analysis/plot.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "motionspace/analysis/reconstruction.h"
#include "test_util.h"

namespace motionspace {
namespace {

TEST(TukeyBox, QuartilesWhiskersAndOutliers) {
  auto b = tukey_box({1, 2, 3, 4, 5, 6, 7, 8, 9, 100});
  EXPECT_DOUBLE_EQ(b.median, 5.5);
  EXPECT_DOUBLE_EQ(b.q1, 3.25);
  EXPECT_DOUBLE_EQ(b.q3, 7.75);
  ASSERT_EQ(b.outliers.size(), 1u);  // 100 > q3 + 1.5·IQR = 14.5
  EXPECT_DOUBLE_EQ(b.outliers[0], 100);
  EXPECT_DOUBLE_EQ(b.whisker_low, 1);
  EXPECT_DOUBLE_EQ(b.whisker_high, 9);
  EXPECT_DOUBLE_EQ(b.mean, 14.5);
  EXPECT_THROW(tukey_box({std::nan("")}), std::invalid_argument);
}

TEST(Plot, WritesPngAndSvg) {
  if (!gnuplot_available()) GTEST_SKIP() << "gnuplot not installed (apt-get install gnuplot-nox): skipping";
  const auto dir = test::temp_dir("plot");
  write_box_plot(dir + "/box", {{"jumping_jacks", {1, 2, 3, 4, 50}}, {"b \"quoted\"", {2, 3, 4}}}, "title", "mm");
  write_line_plot(dir + "/line", {{"x", {1, 2, 3}}, {"y", {3, 2, 1}}}, "t", "frame", "mm", 1.0, 1.0);
  for (const char* f : {"/box.png", "/box.svg", "/line.png", "/line.svg"}) EXPECT_GT(std::filesystem::file_size(dir + f), 1000u) << f;
  std::ifstream svg(dir + "/box.svg");
  std::stringstream ss;
  ss << svg.rdbuf();
  EXPECT_NE(ss.str().find("<svg"), std::string::npos);
  // Labels print as written: gnuplot's enhanced text would set "jacks" as a subscript.
  EXPECT_NE(ss.str().find("jumping_jacks"), std::string::npos);
  std::ifstream png(dir + "/box.png", std::ios::binary);
  char magic[4] = {};
  png.read(magic, 4);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");
}

TEST(Reconstruction, PerJointGroupsVerticesByTheirMainJoint) {
  auto W = torch::tensor({0.9f, 0.1f, 0.0f, 0.2f, 0.8f, 0.0f, 0.6f, 0.4f, 0.0f}).view({3, 3});
  auto pj = per_joint_mm(torch::tensor({1.0f, 5.0f, 3.0f}), W);
  EXPECT_DOUBLE_EQ(pj[0].item<double>(), 2.0);  // vertices 0 and 2
  EXPECT_DOUBLE_EQ(pj[1].item<double>(), 5.0);
  EXPECT_TRUE(std::isnan(pj[2].item<double>()));
}

}  // namespace
}  // namespace motionspace
