#include "motionspace/complete/chamfer.h"

#include <gtest/gtest.h>

#include "motionspace/runtime.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::max_abs_diff;

TEST(Chamfer, KdTreeMatchesBruteForceInValueAndGradient) {
  torch::manual_seed(1);
  auto mesh = torch::randn({500, 3}).requires_grad_(true);
  auto scan = torch::randn({2000, 3}) * 1.3 + 0.2;
  auto nn = nearest_neighbors(mesh.detach(), scan);
  auto ref = torch::cdist(scan, mesh.detach()).argmin(1);
  EXPECT_TRUE(torch::equal(nn, ref));
  auto fast = chamfer(mesh, PointIndex(scan));
  auto slow_mesh = mesh.detach().clone().requires_grad_(true);
  auto slow = chamfer_brute_force(slow_mesh, scan);
  EXPECT_NEAR(fast.scan_to_mesh.item<double>(), slow.scan_to_mesh.item<double>(), 1e-5);
  EXPECT_NEAR(fast.mesh_to_scan.item<double>(), slow.mesh_to_scan.item<double>(), 1e-5);
  fast.total().backward();
  slow.total().backward();
  EXPECT_LT(max_abs_diff(mesh.grad(), slow_mesh.grad()), 1e-6);
  EXPECT_GT(mesh.grad().abs().sum().item<double>(), 0.0);
}

/// Nearest neighbours equal comparing every pair, by distance (ties may pick either point).
void expect_exact_nearest(const torch::Tensor& reference, const torch::Tensor& queries, const char* what) {
  SCOPED_TRACE(what);
  ASSERT_GT(reference.size(0) * queries.size(0), int64_t{1} << 19) << "small sets are compared pair by pair, not searched";
  const auto found = nearest_neighbors(reference, queries);
  const auto d2 = torch::cdist(queries.to(torch::kDouble), reference.to(torch::kDouble)).pow(2);  // [Q,R]
  const auto best = std::get<0>(d2.min(1));
  const auto got = d2.gather(1, found.unsqueeze(1)).squeeze(1);
  EXPECT_LE((got - best).abs().max().item<double>(), 1e-6 * (1.0 + best.max().item<double>()));
  // The index structure built once answers the same.
  EXPECT_TRUE(torch::equal(PointIndex(reference).nearest(queries), found));
}

TEST(Chamfer, GridAndTreeSearchIsExactNearAndFarFromTheData) {
  torch::manual_seed(11);
  // A surface (a sphere of 2 000 points) with queries on it, 1 cm and 20 cm off it, and far away.
  auto on_sphere = [](int64_t n) {
    auto d = torch::randn({n, 3});
    return d / d.norm(2, 1, true);
  };
  auto sphere = on_sphere(2000) * 0.3;
  auto near_points = on_sphere(3000) * 0.3 + 0.01 * torch::randn({3000, 3});
  expect_exact_nearest(sphere, near_points, "near a surface");
  expect_exact_nearest(sphere, on_sphere(3000) * 0.5, "20 cm off it");
  expect_exact_nearest(sphere, torch::randn({1000, 3}) * 10.0 + 30.0, "far outside the grid");
  expect_exact_nearest(sphere, torch::rand({3000, 3}) * 0.6 - 0.3, "inside, in the empty interior");
  // A flat set (no extent along z), duplicated points, and a cluster with a far outlier.
  auto flat = torch::cat({torch::rand({3000, 2}), torch::zeros({3000, 1})}, 1);
  expect_exact_nearest(flat, torch::rand({1000, 3}) - 0.5, "a plane");
  expect_exact_nearest(torch::cat({sphere, sphere}), near_points, "every point twice");
  auto clustered = torch::cat({torch::randn({3000, 3}) * 0.001, torch::full({1, 3}, 1000.0f)});
  expect_exact_nearest(clustered, torch::randn({1000, 3}) * 0.002, "a tight cluster and an outlier");
  expect_exact_nearest(torch::rand({1, 3}).expand({600, 3}).contiguous() + 1e-4 * torch::randn({600, 3}), torch::rand({1000, 3}), "600 points within 0.1 mm");
}

TEST(Chamfer, FusedValueAndGradientMatchBruteForceOnABody) {
  // The CPU kernel's own gradient (2·residual per correspondence) against autograd through
  // comparing every pair, on mesh-like data with a scan near it.
  torch::manual_seed(12);
  auto d = torch::randn({3, 1500, 3});
  auto meshes = (d / d.norm(2, 2, true) * torch::tensor({0.2f, 0.15f, 0.8f})).requires_grad_(true);
  std::vector<PointIndex> scans;
  for (int64_t f = 0; f < 3; ++f) scans.emplace_back(meshes[f].detach().index_select(0, torch::randint(1500, {2500}, torch::kLong)) + 0.005 * torch::randn({2500, 3}));
  auto per_frame = chamfer_frames(meshes, scans);
  (per_frame * torch::tensor({1.0f, 2.0f, 3.0f})).sum().backward();
  auto g = meshes.grad().clone();
  meshes.mutable_grad().zero_();
  auto ref = torch::zeros({}, torch::kFloat);
  for (int64_t f = 0; f < 3; ++f) {
    auto t = chamfer_brute_force(meshes[f], scans[static_cast<size_t>(f)].points()).total();
    EXPECT_NEAR(per_frame[f].item<double>(), t.item<double>(), 1e-7);
    ref = ref + static_cast<double>(f + 1) * t;
  }
  ref.backward();
  EXPECT_LT((g - meshes.grad()).abs().max().item<double>(), 1e-6);
  EXPECT_GT(g.abs().max().item<double>(), 1e-4);
}

TEST(Chamfer, EmptyScanGivesZeroAndNoNan) {
  auto mesh = torch::randn({50, 3}).requires_grad_(true);
  auto t = chamfer(mesh, PointIndex(torch::zeros({0, 3})));
  EXPECT_EQ(t.total().item<double>(), 0.0);
  t.total().backward();
  EXPECT_TRUE(torch::isfinite(mesh.grad()).all().item<bool>());
  EXPECT_EQ(mesh.grad().abs().sum().item<double>(), 0.0);
  EXPECT_THROW(PointIndex(torch::zeros({0, 3})).nearest(torch::zeros({1, 3})), std::invalid_argument);
  EXPECT_THROW(PointIndex(torch::full({2, 3}, NAN)), c10::Error);
}

TEST(Chamfer, DistanceOfAShiftedSetIsTheShift) {
  auto a = torch::rand({300, 3});
  EXPECT_NEAR(chamfer_distance_m(a, a), 0.0, 1e-7);
  // A far shift: every nearest neighbour is the shifted twin.
  auto grid = torch::stack(torch::meshgrid({torch::arange(5.0), torch::arange(5.0), torch::arange(5.0)}, "ij"), -1).reshape({-1, 3}).to(torch::kFloat);
  auto shift = torch::tensor({0.0f, 0.0f, 0.1f});
  EXPECT_NEAR(chamfer_distance_m(grid, grid + shift), 0.1, 1e-6);
}

TEST(Chamfer, FramesAtOnceMatchFrameByFrame) {
  torch::manual_seed(3);
  auto meshes = torch::randn({3, 400, 3}).requires_grad_(true);
  std::vector<PointIndex> scans;
  scans.emplace_back(torch::randn({50, 3}));    // few pairs: every distance
  scans.emplace_back(torch::zeros({0, 3}));     // nobody saw this frame
  scans.emplace_back(torch::randn({3000, 3}));  // many pairs: k-d trees
  double seconds = 0;
  auto per_frame = chamfer_frames(meshes, scans, &seconds);
  ASSERT_EQ(per_frame.sizes(), (std::vector<int64_t>{3}));
  EXPECT_EQ(per_frame[1].item<double>(), 0.0);
  EXPECT_GT(seconds, 0.0);
  per_frame.sum().backward();
  auto g = meshes.grad().clone();
  meshes.mutable_grad().zero_();
  auto ref = chamfer_brute_force(meshes[0], scans[0].points()).total() + chamfer_brute_force(meshes[2], scans[2].points()).total();
  EXPECT_NEAR(per_frame.sum().item<double>(), ref.item<double>(), 1e-4);
  ref.backward();
  EXPECT_LT((g - meshes.grad()).abs().max().item<double>(), 1e-5);
}

TEST(Chamfer, CoverageWeightScalesTheMeshToScanTermOfSparseScans) {
  torch::manual_seed(7);
  auto meshes = torch::randn({2, 400, 3}).requires_grad_(true);
  std::vector<PointIndex> scans;
  scans.emplace_back(torch::randn({100, 3}));  // sparse: weight 100 / 400
  scans.emplace_back(torch::randn({800, 3}));  // denser than the mesh: weight 1
  auto weighted = chamfer_frames(meshes, scans, nullptr, /*coverage_weighted=*/true);
  auto sparse = chamfer_brute_force(meshes[0], scans[0].points()), dense = chamfer_brute_force(meshes[1], scans[1].points());
  EXPECT_NEAR(weighted[0].item<double>(), (sparse.scan_to_mesh + 0.25 * sparse.mesh_to_scan).item<double>(), 1e-4);
  EXPECT_NEAR(weighted[1].item<double>(), dense.total().item<double>(), 1e-4);
  EXPECT_LT(weighted[0].item<double>(), chamfer_frames(meshes, scans)[0].item<double>());
}

TEST(Chamfer, MeshToScanTermOverAVertexSubset) {
  torch::manual_seed(8);
  auto meshes = torch::randn({2, 400, 3}).requires_grad_(true);
  std::vector<PointIndex> scans;
  scans.emplace_back(torch::randn({100, 3}));
  scans.emplace_back(torch::randn({3000, 3}));
  auto subset = torch::arange(0, 400, 3, torch::kLong);  // 134 of the 400 vertices
  auto terms = chamfer_frames(meshes, scans, nullptr, /*coverage_weighted=*/false, subset);
  terms.sum().backward();
  auto g = meshes.grad().clone();
  meshes.mutable_grad().zero_();
  auto ref = torch::zeros({}, torch::kFloat);
  for (int64_t f = 0; f < 2; ++f) {
    // scan → mesh still against every vertex, mesh → scan over the subset only
    const auto& P = scans[static_cast<size_t>(f)].points();
    auto full = chamfer_brute_force(meshes[f], P), part = chamfer_brute_force(meshes[f].index_select(0, subset), P);
    EXPECT_NEAR(terms[f].item<double>(), (full.scan_to_mesh + part.mesh_to_scan).item<double>(), 1e-4);
    ref = ref + full.scan_to_mesh + part.mesh_to_scan;
  }
  ref.backward();
  EXPECT_LT((g - meshes.grad()).abs().max().item<double>(), 1e-5);
}

// The dense term of a long completion, step after step: live memory is the same every step, so
// the process must not grow either. At this size it grew 118 MB over these 6 steps while jemalloc
// kept freed pages it would not reuse (MALLOC_CONF=lg_extent_max_active_fit:6 brings that back;
// see configure_memory_allocator); 0.0 MB with the fix.
TEST(Chamfer, RepeatedStepsKeepMemoryFlat) {
  if (resident_bytes() < 0) GTEST_SKIP() << "no /proc/self/statm on this system";
  torch::manual_seed(4);
  const int64_t F = 100, V = 6000, P = 10000;
  auto meshes = torch::rand({F, V, 3}).requires_grad_(true);
  std::vector<PointIndex> scans;
  for (int64_t f = 0; f < F; ++f) scans.emplace_back(torch::rand({P, 3}));
  auto step = [&] {
    chamfer_frames(meshes * 1.01, scans, nullptr).sum().backward();
    meshes.mutable_grad().zero_();
  };
  for (int i = 0; i < 2; ++i) step();  // the first steps reach the steady state's peak
  const double before_mb = resident_bytes() / 1e6;
  for (int i = 0; i < 6; ++i) step();
  const double growth_mb = resident_bytes() / 1e6 - before_mb;
  EXPECT_LT(growth_mb, 16.0) << "resident memory grew from " << before_mb << " MB over 6 identical steps";
}

}  // namespace
}  // namespace motionspace
