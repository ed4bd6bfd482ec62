#include "motionspace/complete/scan_simulation.h"

#include <gtest/gtest.h>

#include "motionspace/complete/chamfer.h"
#include "test_util.h"

namespace motionspace {
namespace {

TEST(ScanSimulation, SurfaceSamplesAreUniformInAreaAndOnTheSurface) {
  // Two triangles of areas 1 and 3 in the plane z = 0: a quarter of the points on the first.
  auto v = torch::tensor({0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 10.0, 0.0, 0.0, 13.0, 0.0, 0.0, 10.0, 2.0, 0.0}, torch::kFloat).view({6, 3});
  auto f = torch::tensor({0, 1, 2, 3, 4, 5}, torch::kLong).view({2, 3});
  auto p = sample_surface(v, f, 20000, 0.0, 7);
  ASSERT_EQ(p.size(0), 20000);
  EXPECT_EQ(p.select(1, 2).abs().max().item<float>(), 0.0f);
  const double first = (p.select(1, 0) < 5).to(torch::kDouble).mean().item<double>();
  EXPECT_NEAR(first, 0.25, 0.015);
  auto q = p.index({p.select(1, 0) < 5});
  EXPECT_TRUE(((q.select(1, 0) >= 0) & (q.select(1, 1) >= 0) & (2 * q.select(1, 0) + q.select(1, 1) <= 2.0001)).all().item<bool>());
  // Noise: the spread off the plane is noise_std; the same seed gives the same points.
  auto n = sample_surface(v, f, 20000, 0.01, 7);
  EXPECT_NEAR(n.select(1, 2).std().item<double>(), 0.01, 0.0005);
  EXPECT_TRUE(torch::equal(sample_surface(v, f, 10, 0.0, 3), sample_surface(v, f, 10, 0.0, 3)));
  EXPECT_EQ(sample_surface(v, f, 0).size(0), 0);
}

TEST(ScanSimulation, SurfaceSamplesOfTheBodyLieOnIt) {
  auto& body = test::procedural_body();
  auto V = body->shaped_vertices(torch::zeros({1, 1}))[0];
  auto p = sample_surface(V, body->faces(), 5000, 0.0, 1);
  // Every sample is within an edge length of a vertex, and the samples cover the body.
  EXPECT_LT(chamfer_distance_m(p, V), 0.01);
}

TEST(ScanSimulation, MarkersSpreadOverTheBody) {
  auto& body = test::procedural_body();
  auto V = body->shaped_vertices(torch::zeros({1, 1}))[0];
  auto ids = spread_vertices(V, 16);
  ASSERT_EQ(ids.size(0), 16);
  EXPECT_EQ(std::get<0>(at::_unique(ids)).size(0), 16);
  auto M = V.index_select(0, ids);
  auto d = torch::cdist(M, M) + 10 * torch::eye(16);
  EXPECT_GT(d.min().item<double>(), 0.15) << "16 markers on a 1.7 m body lie far apart";
  EXPECT_TRUE(torch::equal(ids, spread_vertices(V, 16)));
}

TEST(ScanSimulation, FarthestPointSamplingWorksInAnyDimension) {
  // Three tight clusters in 5-D: three samples take one point of each.
  torch::manual_seed(0);
  auto centres = torch::tensor({0.0f, 10.0f, -10.0f}).reshape({3, 1}) * torch::ones({3, 5});
  auto pts = (centres.unsqueeze(1) + 0.01 * torch::randn({3, 20, 5})).reshape({60, 5});
  auto idx = farthest_point_sampling(pts, 3);
  auto cluster = torch::floor_divide(idx, 20);
  EXPECT_EQ(std::get<0>(at::_unique(cluster)).numel(), 3);
  EXPECT_THROW(farthest_point_sampling(pts, 61), c10::Error);
}

}  // namespace
}  // namespace motionspace
