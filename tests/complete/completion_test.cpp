#include "motionspace/complete/completion.h"

#include <gtest/gtest.h>

#include <cmath>

#include "motionspace/complete/scan_simulation.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/model/latent_prior.h"
#include "motionspace/motion/motion.h"
#include "test_util.h"

namespace motionspace {
namespace {
using test::procedural_body;

AnchoredDataset walks(int count, uint64_t seed) {
  SyntheticOptions o;
  o.count = count;
  o.seed = seed;
  o.actions = {"walk"};
  return anchor_dataset(synthesize_locomotion(*procedural_body(), o), *procedural_body());
}

struct Fixture {
  Cvae model{nullptr};
  torch::Tensor truth;  // [N,V,3] the held-out walk, moved by the rigid transform below
  double yaw = 0.4;
  Fixture() {
    model = test::linear_motion_space(walks(200, 5), 32);
    auto d = walks(1, 11);
    torch::NoGradGuard ng;
    auto m = moved({d.theta, d.gamma, d.tau}, d.betas);
    truth = anchor_meshes(*procedural_body(), m.theta, m.gamma, d.betas)[0];
  }
  /// A motion turned and shifted by the fixture's rigid transform, as `truth`.
  DecodedMotion moved(const DecodedMotion& m, const torch::Tensor& betas) const {
    return apply_rigid(*procedural_body(), m, betas, torch::full({1}, yaw), torch::tensor({0.5f, 0.0f, -1.0f}));
  }
  std::vector<int64_t> every_fifth() const {
    std::vector<int64_t> I;
    for (int64_t i = 4; i < truth.size(0); i += 5) I.push_back(i);
    return I;
  }
  double error_mm(const torch::Tensor& v) const { return 1000.0 * (v - truth).norm(2, -1).mean().item<double>(); }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

TEST(Completion, RigidTransformFoldsIntoTheMotion) {
  auto d = walks(1, 3);
  torch::NoGradGuard ng;
  auto& body = *procedural_body();
  auto yaw = torch::full({1}, 0.7f);
  auto t = torch::tensor({0.1f, 0.2f, 0.3f});
  auto moved = apply_rigid(body, {d.theta, d.gamma, d.tau}, d.betas, yaw, t);
  auto M = anchor_meshes(body, d.theta, d.gamma, d.betas)[0], M2 = anchor_meshes(body, moved.theta, moved.gamma, d.betas)[0];
  auto R = rotation_about_y(yaw)[0];
  EXPECT_LT(test::max_abs_diff(torch::matmul(M, R.t()) + t, M2), 1e-4);
}

TEST(Completion, ScansAtOneFrameInFiveRecoverTheWholeMotion) {
  auto& fx = fixture();
  const auto I = fx.every_fifth();
  CompletionInput in;
  in.frames = I;
  torch::manual_seed(0);
  for (size_t f = 0; f < I.size(); ++f) {
    // 400 points on the body with 3 mm noise; one frame seen by nobody (empty scan).
    auto ids = torch::randint(fx.truth.size(1), {400}, torch::kLong);
    in.scans.push_back(f == 7 ? torch::zeros({0, 3}) : fx.truth[I[f]].index_select(0, ids) + 0.003 * torch::randn({400, 3}));
  }
  CompletionOptions o;
  o.iterations = 150;
  o.restarts = 1;
  auto r = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_LT(fx.error_mm(r.vertices), 30.0) << r.brief_report();
  EXPECT_NEAR(r.yaw, fx.yaw, 0.05);
  ASSERT_EQ(r.residual_mm.size(), I.size());
  EXPECT_TRUE(std::isnan(r.residual_mm[7]));  // nothing to compare with
  EXPECT_LT(r.residual_mm[0], 20.0);
  EXPECT_EQ(r.weights[1].item<double>(), 0.0);  // no markers, no time: zero weights
  EXPECT_EQ(r.weights[2].item<double>(), 0.0);
  EXPECT_GT(r.search_seconds, 0.0);
  EXPECT_NE(r.brief_report().find("nearest-neighbour"), std::string::npos);
}

TEST(Completion, MarkersAndTimestampsAlone) {
  auto& fx = fixture();
  const auto I = fx.every_fifth();
  const auto vids = torch::arange(0, fx.truth.size(1), fx.truth.size(1) / 16).narrow(0, 0, 16);
  CompletionInput in;
  in.frames = I;
  in.markers = fx.truth.index_select(0, torch::tensor(I)).index_select(1, vids);
  in.marker_vertices = vids;
  in.marker_observed = torch::ones({static_cast<int64_t>(I.size()), 16}, torch::kBool);
  in.marker_observed[3][2] = false;
  in.markers[3][2][0] = 1e3;  // a missing marker's value is never read
  auto d = walks(1, 11);
  for (auto i : I) in.times.push_back(12.0 + d.tau[0][i].item<double>());  // any clock origin
  CompletionOptions o;
  o.iterations = 150;
  o.restarts = 0;
  auto r = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_LT(fx.error_mm(r.vertices), 40.0) << r.brief_report();
  EXPECT_NEAR(r.motion.tau[0][-1].item<double>(), d.tau[0][-1].item<double>(), 0.05);
  EXPECT_GT(r.weights[1].item<double>(), 0.0);
  EXPECT_GT(r.weights[2].item<double>(), 0.0);
}

TEST(Completion, RejectsInconsistentInput) {
  auto& fx = fixture();
  auto& body = *procedural_body();
  CompletionInput in;
  EXPECT_THROW(complete_motion(*fx.model, body, in), std::invalid_argument);  // nothing observed
  in.frames = {3, 2};
  in.times = {0.0, 0.1};
  EXPECT_THROW(complete_motion(*fx.model, body, in), std::invalid_argument);  // not increasing
  in.frames = {2, 300};
  EXPECT_THROW(complete_motion(*fx.model, body, in), std::invalid_argument);  // out of range
  in.frames = {2, 3};
  in.scans = {torch::zeros({5, 3})};
  EXPECT_THROW(complete_motion(*fx.model, body, in), std::invalid_argument);  // 1 scan, 2 frames
  in.scans = {torch::zeros({5, 3}), torch::full({2, 3}, NAN)};
  EXPECT_THROW(complete_motion(*fx.model, body, in), std::invalid_argument);  // NaN
  in.scans = {torch::zeros({5, 3}), torch::zeros({5, 3})};
  in.recording_duration = NAN;
  EXPECT_THROW(complete_motion(*fx.model, body, in), std::invalid_argument);  // NaN duration
  in.recording_duration = -1;
  EXPECT_THROW(complete_motion(*fx.model, body, in), std::invalid_argument);  // negative duration
}

TEST(Completion, SearchesThePcaSpaceWithTheSameOptimiser) {
  auto& fx = fixture();
  const PcaBaseline pca(walks(200, 5), 40);
  const auto I = fx.every_fifth();
  CompletionInput in;
  in.frames = I;
  torch::manual_seed(1);
  for (auto i : I) in.scans.push_back(fx.truth[i].index_select(0, torch::randint(fx.truth.size(1), {400}, torch::kLong)));
  CompletionOptions o;
  o.iterations = 100;
  o.restarts = 0;
  auto r = complete_motion(MotionDecoder::from_pca(pca, 8), *procedural_body(), in, o);
  EXPECT_EQ(r.z.size(0), 40);
  EXPECT_GT(r.z.abs().max().item<double>(), 0.05);  // the coefficients moved
  EXPECT_LT(fx.error_mm(r.vertices), 40.0) << r.brief_report();
}

TEST(Completion, StartsFromTheBestCandidatePrototypes) {
  auto& fx = fixture();
  auto train = walks(200, 5);
  torch::Tensor protos;
  {
    torch::NoGradGuard ng;
    protos = latent_prototypes(fx.model->encode(train.theta, train.gamma, train.tau).first, 8);  // of [200,32]
  }
  ASSERT_EQ(protos.sizes(), (std::vector<int64_t>{8, 32}));
  EXPECT_GT(torch::cdist(protos, protos).add(torch::eye(8) * 1e9).min().item<double>(), 0.0);  // distinct codes
  // Markers at every fifth anchor: with the candidates, the starts are the best two of z = 0 and them.
  const auto I = fx.every_fifth();
  CompletionInput in;
  in.frames = I;
  auto vids = torch::arange(0, fx.truth.size(1), 400, torch::kLong);
  in.markers = fx.truth.index_select(0, torch::tensor(I)).index_select(1, vids);
  in.marker_vertices = vids;
  in.candidates = protos;
  CompletionOptions o;
  o.iterations = 40;
  o.restarts = 1;
  auto r = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_EQ(r.starts, 2);
  EXPECT_LT(fx.error_mm(r.vertices), 40.0) << r.brief_report();
  in.candidates = torch::zeros({3, 5});
  EXPECT_THROW(complete_motion(*fx.model, *procedural_body(), in, o), c10::Error);  // wrong dim z
}

/// Scans of 400 noisy points at every fifth anchor of the fixture's walk.
CompletionInput fifth_frame_scans(const Fixture& fx, uint64_t seed) {
  CompletionInput in;
  in.frames = fx.every_fifth();
  torch::manual_seed(seed);
  for (auto i : in.frames) in.scans.push_back(fx.truth[i].index_select(0, torch::randint(fx.truth.size(1), {400}, torch::kLong)) + 0.003 * torch::randn({400, 3}));
  return in;
}

TEST(Completion, AdamAndLbfgsBothComplete) {
  // The same input and evaluation budget for the paper's Adam + GradNorm and for L-BFGS.
  auto& fx = fixture();
  auto in = fifth_frame_scans(fx, 3);
  CompletionOptions o;
  o.iterations = 100;
  o.restarts = 0;
  o.optimizer = CompletionOptimizer::kAdam;
  auto adam = complete_motion(*fx.model, *procedural_body(), in, o);
  o.optimizer = CompletionOptimizer::kLbfgs;
  auto lbfgs = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_LT(fx.error_mm(adam.vertices), 40.0) << adam.brief_report();
  EXPECT_LT(fx.error_mm(lbfgs.vertices), 40.0) << lbfgs.brief_report();
  EXPECT_NEAR(lbfgs.yaw, fx.yaw, 0.05);
  EXPECT_LE(lbfgs.iterations, 100);  // evaluations, line search included
  EXPECT_GT(lbfgs.weights[0].item<double>(), 0.0);
}

TEST(Completion, CoarseToFineMatchesEveryPoint) {
  // 400-point scans seen through 100 of their points for 80 % of the evaluations: as accurate as
  // every point throughout (within 5 mm).
  auto& fx = fixture();
  auto in = fifth_frame_scans(fx, 5);
  CompletionOptions o;
  o.iterations = 100;
  o.restarts = 0;
  o.coarse_points = 0;
  auto fine = complete_motion(*fx.model, *procedural_body(), in, o);
  o.coarse_points = 100;
  auto coarse = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_LT(fx.error_mm(coarse.vertices), fx.error_mm(fine.vertices) + 5.0) << coarse.brief_report() << fine.brief_report();
  EXPECT_LT(fx.error_mm(coarse.vertices), 40.0);
  o.coarse_fraction = 1.0;
  EXPECT_THROW(complete_motion(*fx.model, *procedural_body(), in, o), std::invalid_argument);
}

TEST(Completion, CoarseInTimeMatchesEveryFrame) {
  // Every anchor observed (100 points, 16 markers, times): the coarse stage on 10 of the 100
  // frames (the first and last among them) ends as accurately as every frame throughout.
  auto& fx = fixture();
  const int64_t N = fx.truth.size(0);
  const auto vids = torch::arange(0, fx.truth.size(1), fx.truth.size(1) / 16).narrow(0, 0, 16);
  auto d = walks(1, 11);
  CompletionInput in;
  torch::manual_seed(7);
  for (int64_t i = 0; i < N; ++i) {
    in.frames.push_back(i);
    in.scans.push_back(fx.truth[i].index_select(0, torch::randint(fx.truth.size(1), {100}, torch::kLong)) + 0.003 * torch::randn({100, 3}));
    in.times.push_back(d.tau[0][i].item<double>());
  }
  in.markers = fx.truth.index_select(1, vids);
  in.marker_vertices = vids;
  CompletionOptions o;
  o.iterations = 60;
  o.restarts = 0;
  o.coarse_frames = 0;
  auto every = complete_motion(*fx.model, *procedural_body(), in, o);
  o.coarse_frames = 10;
  auto coarse = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_LT(fx.error_mm(coarse.vertices), fx.error_mm(every.vertices) + 5.0) << coarse.brief_report() << every.brief_report();
  EXPECT_LT(fx.error_mm(coarse.vertices), 30.0) << coarse.brief_report();
  EXPECT_NEAR(coarse.motion.tau[0][-1].item<double>(), d.tau[0][-1].item<double>(), 0.05);
  EXPECT_EQ(coarse.residual_mm.size(), static_cast<size_t>(N));  // the result is scored on every frame
  // Scans at frames 1–3 only, none of the 10 the subset keeps: the coarse stage keeps every frame
  // rather than lose the dense term (both stages must weigh the same terms).
  for (int64_t i = 0; i < N; ++i)
    if (i < 1 || i > 3) in.scans[static_cast<size_t>(i)] = torch::zeros({0, 3});
  o.iterations = 10;
  auto few_scans = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_GT(few_scans.loss_dense, 0.0) << few_scans.brief_report();
  EXPECT_GT(few_scans.weights[0].item<double>(), 0.0);
  EXPECT_TRUE(std::isfinite(fx.error_mm(few_scans.vertices)));
  for (int bad : {-1, 1}) {
    o.coarse_frames = bad;
    EXPECT_THROW(complete_motion(*fx.model, *procedural_body(), in, o), std::invalid_argument) << bad;
  }
}

/// Meshes of the fixture's walk (turned and shifted as `fx.truth`) sampled at `times` (s from its start). [T,V,3]
torch::Tensor walk_at(const Fixture& fx, const torch::Tensor& times) {
  auto& body = *procedural_body();
  auto d = walks(1, 11);
  torch::NoGradGuard ng;
  auto m = fx.moved({d.theta, d.gamma, d.tau}, d.betas);
  auto [R, gamma] = interpolate_anchors(rotation_6d_to_matrix(m.theta[0]), m.gamma[0], m.tau[0], times);
  return anchor_meshes(body, matrix_to_rotation_6d(R).unsqueeze(0), gamma.unsqueeze(0), d.betas)[0];
}

TEST(Completion, ARecordingAt120FpsCompletesAtItsOwnTimes) {
  // The held-out walk recorded at 120 fps over its duration as 40 noisy points per frame: frames
  // between the anchors, not resampled to them. It must complete to within 1.5× of its oracle:
  // the truth's own reconstruction in this space (encoded, decoded with the true β, moved).
  auto& fx = fixture();
  auto& body = *procedural_body();
  auto d = walks(1, 11);
  const double duration = d.tau[0][-1].item<double>();
  auto frame_times = torch::arange(0.0, duration, 1.0 / 120.0, torch::kFloat);
  auto recorded = walk_at(fx, frame_times);
  ASSERT_GT(recorded.size(0), 140);
  CompletionInput recording;
  recording.at_times = true;
  for (int64_t i = 0; i < frame_times.size(0); ++i) {
    recording.times.push_back(3.0 + frame_times[i].item<double>());  // any clock origin
    recording.scans.push_back(sample_surface(recorded[i], body.faces(), 40, 0.002, 100 + static_cast<uint64_t>(i)));
  }
  double oracle_mm = 0;
  {
    torch::NoGradGuard ng;
    auto train = walks(200, 5);
    recording.candidates = latent_prototypes(fx.model->encode(train.theta, train.gamma, train.tau).first, 8);
    auto decoded = fx.model->decode(fx.model->encode(d.theta, d.gamma, d.tau).first, d.betas);
    auto moved = fx.moved(decoded, d.betas);
    oracle_mm = fx.error_mm(anchor_meshes(body, moved.theta, moved.gamma, d.betas)[0]);
  }
  CompletionOptions o;  // 400 L-BFGS evaluations, 320 of them on 20 of the 152 frames; one start
  // At the default prior weights (1e-4) the prior weighs as much as this data term (≈ 1e-4 m²) and
  // holds z and β off the truth: 13.4 mm, 3.2× the oracle (docs/completion.md).
  o.prior_z = o.prior_beta = 1e-6;
  auto r = complete_motion(*fx.model, body, recording, o);
  EXPECT_LT(fx.error_mm(r.vertices), 1.5 * oracle_mm) << "oracle " << oracle_mm << " mm; " << r.brief_report();
  EXPECT_NEAR(r.motion.tau[0][-1].item<double>(), duration, 0.02);  // the recording's span fixes the duration
  EXPECT_NEAR(r.yaw, fx.yaw, 0.05);
  ASSERT_EQ(r.residual_mm.size(), recording.times.size());
  EXPECT_EQ(r.observed_vertices.size(0), recorded.size(0));
  recording.frames = {0};
  EXPECT_THROW(complete_motion(*fx.model, body, recording, o), std::invalid_argument);  // times or anchors, not both
}

TEST(Completion, StopsOnceTheLossIsFlat) {
  auto& fx = fixture();
  auto in = fifth_frame_scans(fx, 4);
  CompletionOptions o;
  o.optimizer = CompletionOptimizer::kAdam;
  o.iterations = 400;
  o.restarts = 0;
  o.tolerance = 0.05;  // 5 % over 10 steps: reached long before 400
  auto r = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_LT(r.iterations, 400);
  EXPECT_EQ(r.iterations % CompletionOptions::kConvergenceWindow, 0);
  EXPECT_LT(fx.error_mm(r.vertices), 60.0) << r.brief_report();
  o.tolerance = 1.5;
  EXPECT_THROW(complete_motion(*fx.model, *procedural_body(), in, o), std::invalid_argument);
}

TEST(Completion, StartsFromTheObservationsWhenAsked) {
  // Markers at every fifth anchor; z = 0 is the only other start. After one evaluation the
  // completion is where it started: the start from the observations must be nearer the truth.
  auto& fx = fixture();
  const auto I = fx.every_fifth();
  CompletionInput in;
  in.frames = I;
  auto vids = torch::arange(0, fx.truth.size(1), 200, torch::kLong);
  in.markers = fx.truth.index_select(0, torch::tensor(I)).index_select(1, vids);
  in.marker_vertices = vids;
  CompletionOptions o;
  o.iterations = 1;
  o.restarts = 0;
  auto plain = complete_motion(*fx.model, *procedural_body(), in, o);
  o.observed_start = true;
  auto observed = complete_motion(*fx.model, *procedural_body(), in, o);
  EXPECT_EQ(observed.starts, 2);
  EXPECT_LT(fx.error_mm(observed.vertices), fx.error_mm(plain.vertices) - 5.0) << observed.brief_report();
}

}  // namespace
}  // namespace motionspace
