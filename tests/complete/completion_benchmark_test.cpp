#include "motionspace/complete/completion_benchmark.h"

#include <gtest/gtest.h>

#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/motion/motion.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::procedural_body;

AnchoredDataset walks(int count, uint64_t seed, int anchors) {
  SyntheticOptions o;
  o.count = count;
  o.seed = seed;
  o.actions = {"walk"};
  AnchoringOptions a;
  a.num_anchors = anchors;
  return anchor_dataset(synthesize_locomotion(*procedural_body(), o), *procedural_body(), a);
}

TEST(CompletionBenchmark, CellsFollowTable1OrTheGrid) {
  CompletionBenchmarkOptions o;
  using Cells = std::vector<std::pair<int64_t, int64_t>>;
  EXPECT_EQ(o.cells(), (Cells{{0, 100}, {50, 100}, {100, 100}, {1000, 100}, {10000, 100}, {10000, 5}, {10000, 20}}));
  o.grid = true;
  EXPECT_EQ(o.cells().size(), 15u);
  EXPECT_NO_THROW(o.validate(100));
  o.frames = {3};
  EXPECT_THROW(o.validate(100), std::invalid_argument);  // 3 does not divide 100
  o.frames = {5};
  o.points = {-1};
  EXPECT_THROW(o.validate(100), std::invalid_argument);
}

TEST(CompletionBenchmark, SimulatedInputsAreConsistentAcrossCells) {
  auto data = walks(3, 2, 100);
  CompletionBenchmarkOptions o;
  o.motions = 2;
  auto motions = benchmark_motions(*procedural_body(), data, o);
  ASSERT_EQ(motions.size(), 2u);
  EXPECT_EQ(motions[1].index, 1);
  EXPECT_EQ(motions[0].vertices.sizes(), (std::vector<int64_t>{100, procedural_body()->num_vertices(), 3}));
  auto vids = torch::tensor({0L, 100L, 2000L});
  auto in5 = benchmark_input(*procedural_body(), motions[0], 300, 5, vids, o);
  EXPECT_EQ(in5.frames, (std::vector<int64_t>{19, 39, 59, 79, 99}));  // I₅ = {20, 40, …, 100}, 1-based
  ASSERT_EQ(in5.scans.size(), 5u);
  EXPECT_EQ(in5.scans[0].size(0), 300);
  auto in20 = benchmark_input(*procedural_body(), motions[0], 300, 20, vids, o);
  EXPECT_EQ(in20.frames[0], 4);
  // Anchor 99's scan and markers are the same draw whatever f is.
  EXPECT_TRUE(torch::equal(in5.scans[4], in20.scans[19]));
  EXPECT_TRUE(torch::allclose(in5.markers[4], in20.markers[19]));
  // Markers sit on their vertices up to the noise; times are the anchors'.
  auto err = (in5.markers[2] - motions[0].vertices[59].index_select(0, vids)).norm(2, 1);
  EXPECT_LT(err.max().item<double>(), 5 * o.noise_std * std::sqrt(3.0));
  EXPECT_DOUBLE_EQ(in5.times[1], motions[0].tau[39].item<double>());
  auto in0 = benchmark_input(*procedural_body(), motions[0], 0, 5, vids, o);
  EXPECT_TRUE(in0.scans.empty());  // p = 0: markers and timestamps only
}

TEST(CompletionBenchmark, RunsEveryMethodAndResumes) {
  // A small protocol: 20 anchors, a linear motion space, its PCA and the static fit.
  auto train = walks(80, 5, 20), test_data = walks(2, 9, 20);
  auto model = test::linear_motion_space(train, 16);
  PcaBaseline pca(train, 24);
  std::vector<BenchmarkMethod> methods{{"ours", MotionDecoder::from_cvae(*model, procedural_body()->num_betas())},
                                       {"PCA", MotionDecoder::from_pca(pca, 8)},
                                       {"static", {}}};
  CompletionBenchmarkOptions o;
  o.points = {0, 100};
  o.frames = {5, 20};
  o.motions = 2;
  o.completion.iterations = 25;
  o.static_fit.iterations = 25;
  auto motions = benchmark_motions(*procedural_body(), test_data, o);
  std::map<std::string, BenchmarkTrial> saved;
  auto r = run_completion_benchmark(*procedural_body(), methods, motions, o, {},
                                    [&](const std::string& key, const BenchmarkTrial& t) { saved[key] = t; });
  // Cells (0, 20), (100, 20), (100, 5) for the motion spaces; the static fit needs f = N = 20 and
  // p > 0; each space's oracle fills the three cells.
  ASSERT_EQ(r.cells.size(), 13u);
  EXPECT_EQ(saved.size(), 14u);
  for (const auto& c : r.cells) {
    ASSERT_EQ(c.trials.size(), 2u);
    EXPECT_TRUE(std::isfinite(c.chamfer_mm) && c.chamfer_mm > 0) << c.method;
    // Each vertex's distance to the other mesh is at most that to its counterpart.
    for (const auto& t : c.trials) EXPECT_GE(t.v2v_mm, t.chamfer_mm - 1e-9) << c.method;
    if (c.method == "static") { EXPECT_TRUE(c.frames == 20 && c.points > 0); }
  }
  auto cell = [&](const std::string& m, int64_t p, int64_t f) {
    for (const auto& c : r.cells)
      if (c.method == m && c.points == p && c.frames == f) return c;
    ADD_FAILURE() << "no cell " << m << " p = " << p << " f = " << f;
    return BenchmarkCell{};
  };
  EXPECT_EQ(r.methods, (std::vector<std::string>{"ours", "PCA", "static", "oracle: ours", "oracle: PCA"}));
  EXPECT_EQ(cell("oracle: ours", 0, 20).v2v_mm, cell("oracle: ours", 100, 5).v2v_mm);
  // The PCA oracle is the baseline's own reconstruction of each motion, posed with the k = 8 shape
  // components its completion fits.
  for (size_t i = 0; i < motions.size(); ++i) {
    auto one = test_data.subset({motions[i].index});
    one.betas = motions[i].betas.unsqueeze(0);
    auto rec = pca.reconstruct(one);
    auto betas = motions[i].betas.narrow(0, 0, 8).unsqueeze(0);
    auto meshes = anchor_meshes(*procedural_body(), rec.theta, rec.gamma, betas)[0];
    const double v2v = 1000.0 * (meshes - motions[i].vertices).norm(2, -1).mean().item<double>();
    EXPECT_NEAR(cell("oracle: PCA", 100, 20).trials[i].v2v_mm, v2v, 1e-3);
  }
  // The motion prior completes from 100 points per anchor within a few centimetres.
  EXPECT_LT(cell("ours", 100, 20).chamfer_mm, 40.0) << r.table();
  EXPECT_NE(r.table().find("### Per-vertex error (mm)"), std::string::npos);
  EXPECT_NE(r.table().find("N.A."), std::string::npos);  // static at f = 5
  // Resuming with every trial done recomputes nothing and gives the same table.
  int calls = 0;
  auto again = run_completion_benchmark(*procedural_body(), methods, motions, o, saved, [&](const std::string&, const BenchmarkTrial&) { ++calls; });
  EXPECT_EQ(calls, 0);
  EXPECT_EQ(again.table(), r.table());
}

}  // namespace
}  // namespace motionspace
