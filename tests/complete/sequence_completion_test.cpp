#include "motionspace/complete/sequence_completion.h"

#include <gtest/gtest.h>

#include <cmath>

#include "motionspace/complete/completion_benchmark.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {

constexpr int kAnchors = 40;

/// The linear conditional autoencoder on 100 synthetic walking cycles: a cycle space in seconds.
Cvae& walk_space() {
  static Cvae model = [] {
    SyntheticOptions o;
    o.count = 100;
    o.seed = 11;
    o.actions = {"walk"};
    AnchoringOptions a;
    a.num_anchors = kAnchors;
    return test::linear_motion_space(anchor_dataset(synthesize_locomotion(*test::procedural_body(), o), *test::procedural_body(), a), 24, 8);
  }();
  return model;
}

/// A walk of 4 cycles starting at a random phase, its meshes, and 16 noisy markers at its frame times.
struct MarkedRecording {
  RawMotion motion;
  torch::Tensor meshes;  // [T,V,3]
  CompletionInput input;
};
MarkedRecording marked_walk() {
  auto& body = *test::procedural_body();
  SyntheticOptions o;
  o.count = 1;
  o.seed = 21;
  o.cycles = 4;
  o.actions = {"walk"};
  o.phase_jitter = 0.3;
  MarkedRecording r;
  r.motion = synthesize_locomotion(body, o).motions[0];
  r.meshes = frame_meshes(body, r.motion);
  r.input.at_times = true;
  r.input.marker_vertices = benchmark_marker_vertices(body, 16).cpu();
  torch::manual_seed(3);
  r.input.markers = r.meshes.index_select(1, r.input.marker_vertices) + 0.002 * torch::randn({r.meshes.size(0), 16, 3});
  for (int64_t t = 0; t < r.meshes.size(0); ++t) r.input.times.push_back(static_cast<double>(t) / r.motion.fps);
  return r;
}

SequenceCompletionOptions quick_options() {
  SequenceCompletionOptions o;
  o.encoding.cycles.anchoring.num_anchors = kAnchors;
  o.frame_fit.iterations = 150;
  o.cycle_completion.iterations = 100;
  o.iterations = 400;
  return o;
}

double mean_vertex_mm(const torch::Tensor& a, const torch::Tensor& b) {
  auto d = 1e3 * (a - b).norm(2, -1).mean(-1);  // [T]
  return d.index({torch::isfinite(d)}).mean().item<double>();
}

TEST(SequenceCompletion, MarkersOverManyCyclesBecomeOneContinuousMotionBetterThanEachCycleAlone) {
  auto& body = *test::procedural_body();
  auto& model = *walk_space();
  const auto walk = marked_walk();
  const int64_t T = walk.motion.num_frames();
  const auto options = quick_options();
  const auto r = complete_sequence(model, body, walk.input, options);
  // Consecutive cycles over every frame, at the recording's rate, one frame out per frame in.
  ASSERT_GE(r.sequence.num_cycles(), 3);
  EXPECT_EQ(r.sequence.num_frames(), T);
  EXPECT_NEAR(r.sequence.fps, walk.motion.fps, 1e-6);
  ASSERT_EQ(r.motion.num_frames(), T);
  EXPECT_EQ(static_cast<int64_t>(r.residual_mm.size()), T);
  // The joint fit lowers the data term from its start (each cycle completed alone, then assembled).
  EXPECT_LT(r.data_loss, r.data_loss_start);
  // Against the recorded meshes: below the per-frame fit (no motion prior), and the full cycles'
  // frames at most as far as completing each of them alone with the same evaluations.
  const auto ours = frame_meshes(body, r.motion);
  const double ours_mm = mean_vertex_mm(ours, walk.meshes), frame_fit_mm = mean_vertex_mm(frame_meshes(body, r.frame_fit), walk.meshes);
  auto alone = torch::full_like(walk.meshes, std::numeric_limits<float>::quiet_NaN());
  complete_each_cycle(model, body, walk.input, r.sequence, options.cycle_completion, [&](int64_t c, const CompletionResult& done) {
    alone.narrow(0, r.sequence.boundaries[c].item<int64_t>(), done.observed_vertices.size(0)).copy_(done.observed_vertices);
  });
  auto covered = torch::isfinite(alone).all(-1).all(-1);
  ASSERT_GT(covered.sum().item<int64_t>(), T / 2);
  const double ours_full_mm = mean_vertex_mm(ours.index({covered}), walk.meshes.index({covered}));
  const double alone_mm = mean_vertex_mm(alone.index({covered}), walk.meshes.index({covered}));
  EXPECT_LT(ours_mm, 40.0);
  EXPECT_LT(ours_mm, frame_fit_mm);
  EXPECT_LT(ours_full_mm, alone_mm);
}

TEST(SequenceCompletion, RejectsWhatIsNotARecording) {
  auto& body = *test::procedural_body();
  auto& model = *walk_space();
  auto walk = marked_walk();
  auto anchors = walk.input;
  anchors.at_times = false;
  anchors.times.clear();
  for (int64_t f = 0; f < anchors.markers.size(0); ++f) anchors.frames.push_back(f);
  EXPECT_THROW(complete_sequence(model, body, anchors, quick_options()), ParseError);
  auto uneven = walk.input;
  uneven.times[5] += 0.01;
  try {
    complete_sequence(model, body, uneven, quick_options());
    FAIL() << "expected a ParseError";
  } catch (const ParseError& e) {
    EXPECT_NE(std::string(e.what()).find("times"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("evenly spaced"), std::string::npos) << e.what();
  }
  auto bad = quick_options();
  bad.lr = 0;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

}  // namespace
}  // namespace motionspace
