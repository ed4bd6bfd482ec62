#include "motionspace/model/latent_sequence.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include "motionspace/analysis/sequence_quality.h"
#include "motionspace/body/body_model.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {

/// A cycle space fitted in seconds: the linear conditional autoencoder on 120 synthetic cycles of
/// walking and running (anchors n = 40).
struct Fixture {
  Cvae model{nullptr};
  AnchoredDataset cycles;
};
Fixture& fixture() {
  static Fixture f = [] {
    SyntheticOptions o;
    o.count = 120;
    o.seed = 5;
    o.actions = {"walk", "run", "walk_turn_left"};
    AnchoringOptions a;
    a.num_anchors = 40;
    Fixture x;
    x.cycles = anchor_dataset(synthesize_locomotion(*test::procedural_body(), o), *test::procedural_body(), a);
    x.model = test::linear_motion_space(x.cycles, 24, 8);
    return x;
  }();
  return f;
}

/// One recording of `cycles` gait cycles of `action`, starting at a random phase within
/// ±`phase_jitter` cycles of the left heel strike (a partial cycle first).
RawMotion recording(const std::string& action, int cycles, uint64_t seed, double fps = 30.0, double phase_jitter = 0.3) {
  SyntheticOptions o;
  o.count = 1;
  o.seed = seed;
  o.cycles = cycles;
  o.fps = fps;
  o.actions = {action};
  o.phase_jitter = phase_jitter;
  auto m = synthesize_locomotion(*test::procedural_body(), o).motions[0];
  m.poses = m.poses.cpu();
  m.trans = m.trans.cpu();
  m.betas = m.betas.cpu();
  return m;
}

SequenceEncodingOptions encoding() {
  SequenceEncodingOptions o;
  o.cycles.anchoring.num_anchors = 40;
  return o;
}

TEST(LatentSequence, EncodesEveryFrameAndDecodesTheWholeRecording) {
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  const RawMotion walk = recording("walk", 6, 3);
  const auto s = encode_sequence(model, body, walk, encoding());
  // Consecutive cycles covering every frame, one z per cycle, the recording's β and rate.
  ASSERT_GE(s.num_cycles(), 5);
  EXPECT_EQ(s.boundaries[0].item<int64_t>(), 0);
  EXPECT_EQ(s.num_frames(), walk.num_frames());
  EXPECT_TRUE((s.boundaries.diff() > 0).all().item<bool>());
  EXPECT_EQ(s.z.size(1), 24);
  EXPECT_DOUBLE_EQ(s.fps, walk.fps);
  EXPECT_EQ(static_cast<int64_t>(s.labels.size()), s.num_cycles());
  EXPECT_FALSE(s.chained);
  const auto decoded = decode_sequence(model, body, s);
  ASSERT_EQ(decoded.num_frames(), walk.num_frames());
  EXPECT_TRUE(torch::isfinite(decoded.poses).all().item<bool>());
  // The whole recording is rebuilt about as well as each cycle alone (issue 32: ≤ 1.2×).
  AnchoringOptions anchoring;
  anchoring.num_anchors = 40;
  const auto e = sequence_error(model, body, walk, s, decoded, anchoring);
  EXPECT_GT(e.per_cycle_mm, 0.0);
  EXPECT_LT(e.whole_mm, 1.2 * e.per_cycle_mm) << e.brief_report();
  EXPECT_LT(e.whole_mm, 40.0) << e.brief_report();
}

TEST(LatentSequence, CutsWithTheTemplatesWhoseCyclesTheSpaceKnows) {
  // The fixture's space saw only cycles that start at the left heel strike; cut with the
  // right-foot-first templates, every cycle of a recording is a phase it never saw.
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  RawMotion walk = recording("walk", 6, 1, 30.0, 0.0);
  const int64_t T = walk.num_frames(), cycle = (T - 1) / 6, from = cycle / 2;  // from the right heel strike
  walk.poses = walk.poses.narrow(0, from, T - from).clone();
  walk.trans = walk.trans.narrow(0, from, T - from).clone();
  AnchoringOptions anchoring;
  anchoring.num_anchors = 40;
  auto per_cycle_mm = [&](const std::string& cut) {
    auto options = encoding();
    options.cut = cut;
    const auto s = encode_sequence(model, body, walk, options);
    return sequence_error(model, body, walk, s, decode_sequence(model, body, s), anchoring).per_cycle_mm;
  };
  const double left = per_cycle_mm("left"), right = per_cycle_mm("right"), best = per_cycle_mm("best");
  const double both = per_cycle_mm("both");
  // Both feet's templates (the cut before "best") take the right-foot-first ones here.
  EXPECT_GT(right, 2.0 * left) << "left " << left << " mm, right " << right << " mm";
  EXPECT_GT(both, 2.0 * left) << "left " << left << " mm, both " << both << " mm";
  EXPECT_NEAR(best, left, 1e-6) << "best " << best << " mm, left " << left << " mm";
  // The sequence says which cut it took, also once written and read back.
  const auto s = encode_sequence(model, body, walk, encoding());
  EXPECT_EQ(s.cut, "left");
  EXPECT_EQ(LatentSequence::from_npz(NpzFile::from_arrays("seq.npz", s.to_npz().arrays())).cut, "left");
  EXPECT_THROW(
      [] {
        SequenceEncodingOptions bad;
        bad.cut = "middle";
        bad.validate();
      }(),
      std::invalid_argument);
}

TEST(LatentSequence, TheSpacesOwnCyclesCutWhatTheWalkTemplatesCannot) {
  // A space of walks and jumping jacks, and its prior: the built-in templates are walks, whose hips
  // and knees match a jumping jack at neither its phase nor its length.
  auto& body = *test::procedural_body();
  SyntheticOptions o;
  o.count = 80;
  o.seed = 9;
  o.actions = {"walk", "jumping_jacks"};
  AnchoringOptions anchoring;
  anchoring.num_anchors = 40;
  const auto cycles = anchor_dataset(synthesize_locomotion(body, o), body, anchoring);
  auto model = test::linear_motion_space(cycles, 24, 8);
  torch::NoGradGuard no_grad;
  const auto [mu, log_var] = model->encode(cycles.theta, cycles.gamma, cycles.tau);
  const auto prior = LatentPrior::fit(mu, (0.5 * log_var).exp(), {}, cycles.betas);
  const auto templates = space_cycle_templates(*model, prior, 6);
  ASSERT_EQ(templates.size(), 6u);
  EXPECT_EQ(templates[0].name, "space/1");
  EXPECT_GT(templates[0].motion.num_frames(), 10);
  EXPECT_TRUE(space_cycle_templates(*model, LatentPrior::standard_normal(24), 6).empty());

  const RawMotion jacks = recording("jumping_jacks", 6, 4, 30.0, 0.0);
  auto per_cycle_mm = [&](const std::string& cut) {
    auto options = encoding();
    options.cut = cut;
    options.space_templates = templates;
    try {
      const auto s = encode_sequence(*model, body, jacks, options);
      return sequence_error(*model, body, jacks, s, decode_sequence(*model, body, s), anchoring).per_cycle_mm;
    } catch (const ParseError&) {
      return std::numeric_limits<double>::infinity();  // no cycle found at all
    }
  };
  const double walks = per_cycle_mm("both"), own = per_cycle_mm("space"), best = per_cycle_mm("best");
  // Cut by the space's own cycles: six full cycles, each starting within 3 frames of a jumping
  // jack's start (every (T − 1)/6 frames), and far better rebuilt than the cut of the walks.
  auto options = encoding();
  options.cut = "space";
  options.space_templates = templates;
  const auto s = encode_sequence(*model, body, jacks, options);
  ASSERT_EQ(s.num_cycles(), 6) << s.boundaries;
  EXPECT_EQ((s.kind != 0).sum().item<int64_t>(), 0) << s.kind;
  const auto truth = torch::arange(7, torch::kLong) * ((jacks.num_frames() - 1) / 6);
  EXPECT_LE((s.boundaries - truth).abs().max().item<int64_t>(), 3) << s.boundaries;
  EXPECT_EQ(s.cut, "space");
  EXPECT_GT(walks, 2.0 * own) << "walks " << walks << " mm, the space's own " << own << " mm";
  EXPECT_NEAR(best, own, 1e-6) << "best " << best << " mm, the space's own " << own << " mm";
  // Without its templates the cut "space" is refused.
  SequenceEncodingOptions bad = encoding();
  bad.cut = "space";
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

/// "start:end:kind,…" of pieces, kind F (full), L (leading), S (start of a cycle).
std::string pieces_text(const std::vector<SequencePiece>& pieces) {
  std::string text;
  for (const auto& p : pieces)
    text += (text.empty() ? "" : ",") + std::to_string(p.start) + ":" + std::to_string(p.end) + ":" + "FLS"[static_cast<int>(p.kind)];
  return text;
}

TEST(LatentSequence, GapsOfLessThanACycleBecomeTheStartOfOne) {
  auto cycle = [](int64_t a, int64_t b) {
    Cycle c;
    c.start = a;
    c.end = b;
    return c;
  };
  // A short gap goes half to each neighbour; the frames after the last cycle are the start of one.
  EXPECT_EQ(pieces_text(cover_recording({cycle(0, 30), cycle(34, 64)}, 80, 9, 2)), "0:32:F,32:64:F,64:79:S");
  // Half a cycle between two cycles (the search changed feet): the start of a cycle, not a squeezed cycle.
  EXPECT_EQ(pieces_text(cover_recording({cycle(0, 30), cycle(45, 75)}, 76, 9, 2)), "0:30:F,30:45:S,45:75:F");
  // Two cycles' worth: two whole cycles; 1.17 cycles: one, stretched; 1.5: one and the start of another.
  EXPECT_EQ(pieces_text(cover_recording({cycle(0, 30), cycle(90, 120)}, 121, 9, 2)), "0:30:F,30:60:F,60:90:F,90:120:F");
  EXPECT_EQ(pieces_text(cover_recording({cycle(0, 30), cycle(65, 95)}, 96, 9, 2)), "0:30:F,30:65:F,65:95:F");
  EXPECT_EQ(pieces_text(cover_recording({cycle(0, 30), cycle(75, 105)}, 106, 9, 2)), "0:30:F,30:60:F,60:75:S,75:105:F");
  // Frames before the first cycle: whole cycles while they last, then the end of one.
  EXPECT_EQ(pieces_text(cover_recording({cycle(40, 70)}, 71, 9, 2)), "0:10:L,10:40:F,40:70:F");
  // A sequence with a start piece inside it reads back; a leading one anywhere but first does not.
  LatentSequence s;
  s.z = torch::zeros({3, 4});
  s.betas = torch::zeros({10});
  s.boundaries = torch::tensor({0, 30, 45, 75}, torch::kLong);
  s.offsets = torch::zeros({3, 3}, torch::kDouble);
  s.kind = torch::tensor({0, 2, 0}, torch::kLong);
  EXPECT_NO_THROW(s.validate("seq.npz"));
  s.kind = torch::tensor({0, 1, 0}, torch::kLong);
  EXPECT_THROW(s.validate("seq.npz"), ParseError);
}

TEST(LatentSequence, KeepsThePartialCyclesAtBothEnds) {
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  const RawMotion walk = recording("walk", 5, 11);
  auto cut = walk;  // start and end mid-cycle
  const int64_t from = 9, to = walk.num_frames() - 12;
  cut.poses = walk.poses.narrow(0, from, to - from).clone();
  cut.trans = walk.trans.narrow(0, from, to - from).clone();
  const auto s = encode_sequence(model, body, cut, encoding());
  EXPECT_EQ(s.kind[0].item<int64_t>(), static_cast<int64_t>(CycleKind::kLeading));
  EXPECT_EQ(s.kind[-1].item<int64_t>(), static_cast<int64_t>(CycleKind::kStart));
  const auto decoded = decode_sequence(model, body, s);
  ASSERT_EQ(decoded.num_frames(), cut.num_frames());
  // The partial frames are rebuilt, not dropped: their error is of the order of the full cycles'.
  auto frames = [](const RawMotion& m, int64_t a, int64_t b) {
    RawMotion p = m;
    p.poses = m.poses.narrow(0, a, b - a + 1);
    p.trans = m.trans.narrow(0, a, b - a + 1);
    return p;
  };
  const int64_t b1 = s.boundaries[1].item<int64_t>(), b_last = s.boundaries[-2].item<int64_t>();
  const double head = frame_vertex_error_mm(body, frames(cut, 0, b1), frames(decoded, 0, b1));
  const double middle = frame_vertex_error_mm(body, frames(cut, b1, b_last), frames(decoded, b1, b_last));
  EXPECT_LT(head, 2.5 * middle + 10.0) << "head " << head << " mm, full cycles " << middle << " mm";
}

TEST(LatentSequence, BlendingMakesTheBoundariesContinuous) {
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  const RawMotion walk = recording("walk", 6, 7);
  const auto s = encode_sequence(model, body, walk, encoding());
  SequenceDecodingOptions none;
  none.blend_seconds = 0.0;
  const auto hard_motion = decode_sequence(model, body, s, none);
  const auto hard = sequence_continuity(body, hard_motion, s.boundaries);
  const auto blended = sequence_continuity(body, decode_sequence(model, body, s), s.boundaries);
  const auto truth = sequence_continuity(body, walk, s.boundaries);
  EXPECT_GE(blended.boundaries, 4);
  EXPECT_LT(blended.velocity_jump_boundary, hard.velocity_jump_boundary) << hard.brief_report() << "\n" << blended.brief_report();
  EXPECT_LT(blended.root_velocity_ratio(), hard.root_velocity_ratio()) << hard.brief_report() << "\n" << blended.brief_report() << "\n" << truth.brief_report();
  // Within 1.5× of the recording's own jumps at the same frames (heel strikes jump in real gait too).
  EXPECT_LT(blended.velocity_jump_boundary, 1.5 * truth.velocity_jump_boundary + 0.2) << blended.brief_report() << "\n" << truth.brief_report();
}

TEST(LatentSequence, TheCyclesOwnSkatingLeavesTheSeamOut) {
  // A recording with a 15 cm sideways jump of the whole body at each interior boundary, a seam
  // that slides the stance foot (GMD's test averages the speed over 5 frames, so a smaller jump
  // of one frame does not count): the boundary windows count it, the cycles' own rate (the seam
  // step standing still) does not, and is that of the recording without the jumps.
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  const RawMotion walk = recording("walk", 6, 7);
  const auto s = encode_sequence(model, body, walk, encoding());
  // Boundaries a quarter cycle after the heel strikes: one foot is flat on the floor there.
  auto boundaries = s.boundaries.clone();
  const int64_t quarter = (s.boundaries[2] - s.boundaries[1]).item<int64_t>() / 4;
  boundaries.narrow(0, 1, boundaries.size(0) - 2).add_(quarter);
  RawMotion jumped = walk;
  jumped.trans = walk.trans.clone();
  for (int64_t c = 1; c + 1 < boundaries.size(0); ++c) {
    const int64_t f = boundaries[c].item<int64_t>();
    jumped.trans.narrow(0, f, walk.num_frames() - f).select(1, 0).add_(0.15);
  }
  const auto seamless = sequence_continuity(body, walk, boundaries, {}, walk);
  const auto seamed = sequence_continuity(body, jumped, boundaries, {}, jumped);
  EXPECT_TRUE(std::isnan(sequence_continuity(body, walk, boundaries).skating_own));
  ASSERT_FALSE(std::isnan(seamed.skating_own));
  EXPECT_NEAR(seamed.skating_own, seamless.skating_own, 1e-9);
  EXPECT_GT(seamed.skating_boundary, seamless.skating_boundary) << seamed.brief_report() << "\n" << seamless.brief_report();
  EXPECT_GT(seamed.skating_own_ratio(), 1.0) << seamed.brief_report();
}

TEST(LatentSequence, BlendKeepsTheLandingsOfTheCycles) {
  // Cycles are cut at heel strikes, where the pelvis stops falling and rises: a blend that matched
  // the rates on both sides of each boundary would smooth the landing away and move the pelvis
  // over its window. Matching only what is not the cycles' own change keeps the recorded path.
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  for (const std::string action : {"run", "walk"}) {
    const RawMotion motion = recording(action, 6, 9);
    const auto s = encode_sequence(model, body, motion, encoding());
    SequenceDecodingOptions none;
    none.blend_seconds = 0.0;
    SequenceDecodingOptions blend_alone;  // the legs' hold at the boundaries apart
    blend_alone.plant_boundaries = false;
    const double hard = frame_vertex_error_mm(body, motion, decode_sequence(model, body, s, none));
    const double blended = frame_vertex_error_mm(body, motion, decode_sequence(model, body, s, blend_alone));
    EXPECT_LT(blended, 1.1 * hard + 0.5) << action << ": " << hard << " mm without the blend";
  }
}

TEST(LatentSequence, RepeatedTurningCyclesLeaveNothingToBlend) {
  // One turning cycle chained to itself: every boundary changes its rates exactly as the cycle
  // does from its own end to its own start, seen at the boundary's heading from either side, so
  // the blend has nothing to remove although the cycle turns.
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  const auto& data = fixture().cycles;
  const int64_t i = std::find(data.labels.begin(), data.labels.end(), "walk_turn_left") - data.labels.begin();
  ASSERT_LT(i, data.size());
  auto [mu, sigma] = encode_dataset(model, data, torch::kCPU);
  torch::NoGradGuard no_grad;
  const int64_t C = 4, L = std::llround(model.decode(mu.narrow(0, i, 1), data.betas.narrow(0, i, 1)).tau[0][-1].item<double>() * 30.0);
  LatentSequence s;
  s.z = mu.narrow(0, i, 1).repeat({C, 1});
  s.betas = data.betas[i].clone();
  s.boundaries = torch::arange(C + 1, torch::kLong) * L;
  s.offsets = torch::zeros({C, 3}, torch::kDouble);
  s.kind = torch::zeros({C}, torch::kLong);
  s.labels = std::vector<std::string>(C, "walk_turn_left");
  s.fps = 30.0;
  s.chained = true;
  const auto f = sequence_frames(model, body, s, SequenceDecodingOptions());
  ASSERT_TRUE(f.jumps.velocity.defined());
  EXPECT_LT(f.jumps.velocity.abs().max().item<double>(), 1e-3);
  EXPECT_LT(f.jumps.angular_velocity.select(1, 0).abs().max().item<double>(), 1e-3);
  EXPECT_LT(f.jumps.acceleration.abs().max().item<double>(), 1e-2);
}

TEST(LatentSequence, PlanChainsCyclesWithTransitions) {
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  const auto& data = fixture().cycles;
  auto [mu, sigma] = encode_dataset(model, data, torch::kCPU);
  const auto contents = group_latents(mu, data.labels);
  ASSERT_TRUE(contents.count("walk") && contents.count("run"));
  const auto plan = SequencePlan::parse(" walk:3, run:2 ");
  ASSERT_EQ(plan.steps.size(), 2u);
  EXPECT_EQ(plan.to_string(), "walk:3,run:2");
  SequenceGenerationOptions o;
  o.transition_cycles = 2;
  const auto s = plan_sequence(model, plan, contents, data.betas[0], o);
  ASSERT_EQ(s.num_cycles(), 7);
  EXPECT_TRUE(s.chained);
  EXPECT_EQ(s.labels[0], "walk");
  EXPECT_EQ(s.labels[3], "walk>run");
  EXPECT_EQ(s.labels[6], "run");
  // Transitions lie on the segment between the two contents' latents, in order.
  auto a = s.z[2], b = s.z[5];
  EXPECT_LT((s.z[3] - (a * 2.0 / 3.0 + b / 3.0)).abs().max().item<double>(), 1e-5);
  EXPECT_LT((s.z[4] - (a / 3.0 + b * 2.0 / 3.0)).abs().max().item<double>(), 1e-5);
  const auto motion = decode_sequence(model, body, s);
  EXPECT_EQ(motion.num_frames(), s.num_frames());
  // Chained: the root travels on without jumps; running cycles are faster than walking ones.
  auto step = (motion.trans.narrow(0, 1, motion.num_frames() - 1) - motion.trans.narrow(0, 0, motion.num_frames() - 1)).norm(2, 1) * motion.fps;
  EXPECT_LT(step.max().item<double>(), 8.0);
  auto speed = [&](int64_t c) {
    const int64_t f0 = s.boundaries[c].item<int64_t>(), f1 = s.boundaries[c + 1].item<int64_t>();
    auto d = motion.trans[f1] - motion.trans[f0];
    return std::hypot(d[0].item<double>(), d[2].item<double>()) * motion.fps / static_cast<double>(f1 - f0);
  };
  EXPECT_GT(speed(6), speed(1) * 1.3) << "walk " << speed(1) << " m/s, run " << speed(6) << " m/s";
  // The blend matches pose, velocity and acceleration at each boundary: jumps within issue 32's
  // 1.5× the within-cycle p99.
  const auto continuity = sequence_continuity(body, motion, s.boundaries);
  EXPECT_LT(continuity.velocity_ratio(), 1.5) << continuity.brief_report();
  EXPECT_LT(continuity.acceleration_ratio(), 1.5) << continuity.brief_report();
  // The same at abrupt changes of content (no transition cycles).
  SequenceGenerationOptions abrupt;
  abrupt.transition_cycles = 0;
  const auto switching = plan_sequence(model, SequencePlan::parse("walk:2,run:2,walk:2,run:2"), contents, data.betas[0], abrupt);
  const auto switched = sequence_continuity(body, decode_sequence(model, body, switching), switching.boundaries);
  EXPECT_LT(switched.velocity_ratio(), 1.5) << switched.brief_report();
  EXPECT_LT(switched.acceleration_ratio(), 1.5) << switched.brief_report();
}

TEST(LatentSequence, GeneratedSequencesKeepTheirFeetWhereTheBlendWorks) {
  // Abrupt changes of content: the blend spreads a large pose difference over ±0.3 s. By default
  // a generated sequence's feet are planted there; away from the boundaries nothing changes.
  auto& body = *test::procedural_body();
  auto& model = *fixture().model;
  const auto& data = fixture().cycles;
  auto [mu, sigma] = encode_dataset(model, data, torch::kCPU);
  SequenceGenerationOptions abrupt;
  abrupt.transition_cycles = 0;
  const auto s = plan_sequence(model, SequencePlan::parse("walk:2,run:2,walk:2,run:2"), group_latents(mu, data.labels), data.betas[0], abrupt);
  SequenceDecodingOptions free_feet;
  free_feet.plant_boundaries = false;
  const auto planted = decode_sequence(model, body, s), as_blended = decode_sequence(model, body, s, free_feet);
  const int64_t T = planted.num_frames();
  ASSERT_EQ(as_blended.num_frames(), T);
  // Frames beyond the window and its fade from every boundary: the same poses and root steps.
  const int64_t reach = std::llround((SequenceDecodingOptions{}.blend_seconds + SequenceDecodingOptions{}.plant_fade_seconds) * s.fps) + 1;
  auto far = torch::ones({T}, torch::kBool);
  for (int64_t c = 1; c + 1 < s.boundaries.size(0); ++c) far &= (torch::arange(T) - s.boundaries[c]).abs() > reach;
  ASSERT_GT(far.sum().item<int64_t>(), 10);
  EXPECT_TRUE(torch::equal(planted.poses.index({far}), as_blended.poses.index({far})));
  auto steps = [](const RawMotion& m) { return m.trans.narrow(0, 1, m.num_frames() - 1) - m.trans.narrow(0, 0, m.num_frames() - 1); };
  auto far_steps = far.narrow(0, 1, T - 1) & far.narrow(0, 0, T - 1);
  EXPECT_LT((steps(planted) - steps(as_blended)).index({far_steps}).abs().max().item<double>(), 1e-6);
  EXPECT_GT((planted.poses - as_blended.poses).abs().max().item<double>(), 1e-3) << "nothing was planted";
  // The stance feet slide less, and the boundaries stay as continuous (issue 32: ≤ 1.5×).
  auto slip = [&](const RawMotion& m) {
    const auto a = frames_as_anchors(m);
    DecodedMotion d{a.theta.unsqueeze(0), a.gamma.unsqueeze(0), a.tau.unsqueeze(0)};
    PlausibilityOptions o;
    o.fps = m.fps;
    return plausibility(body, d, a.betas.to(torch::kFloat).reshape({1, -1}), o).anchors.slip_cm_s[0].item<double>();
  };
  EXPECT_LT(slip(planted), slip(as_blended)) << "planted " << slip(planted) << " cm/s, as blended " << slip(as_blended) << " cm/s";
  const auto continuity = sequence_continuity(body, planted, s.boundaries);
  EXPECT_LT(continuity.velocity_ratio(), 1.5) << continuity.brief_report();
  EXPECT_LT(continuity.acceleration_ratio(), 1.5) << continuity.brief_report();
  // A recording's sequence keeps its path and its upper body as blended; its legs hold its stance
  // feet where the blend works, and they slide less than as blended.
  const RawMotion walk = recording("walk", 4, 3);
  const auto recorded = encode_sequence(model, body, walk, encoding());
  const auto held = decode_sequence(model, body, recorded), as_recorded = decode_sequence(model, body, recorded, free_feet);
  EXPECT_TRUE(torch::equal(held.trans, as_recorded.trans));
  for (int64_t j = 0; j < held.poses.size(1); ++j) {
    const bool leg = j == 1 || j == 2 || j == 4 || j == 5 || j == 7 || j == 8;
    if (!leg) {
      EXPECT_TRUE(torch::equal(held.poses.select(1, j), as_recorded.poses.select(1, j))) << "joint " << j;
    }
  }
  EXPECT_LT(slip(held), slip(as_recorded)) << "held " << slip(held) << " cm/s, as blended " << slip(as_recorded) << " cm/s";
  const auto held_continuity = sequence_continuity(body, held, recorded.boundaries);
  EXPECT_LT(held_continuity.acceleration_ratio(), 1.5) << held_continuity.brief_report();
  // Asked to, it is planted as a plan is instead, its path pinned: frames away from the boundaries
  // keep the positions they are decoded at (the recording's placement) exactly.
  SequenceDecodingOptions recording_planted;
  recording_planted.plant_recordings = true;
  const auto planted_recording = decode_sequence(model, body, recorded, recording_planted);
  const int64_t R = as_recorded.num_frames();
  auto far_from_seams = torch::ones({R}, torch::kBool);
  const int64_t recorded_reach = std::llround((SequenceDecodingOptions{}.blend_seconds + SequenceDecodingOptions{}.plant_fade_seconds) * recorded.fps) + 1;
  for (int64_t c = 1; c + 1 < recorded.boundaries.size(0); ++c) far_from_seams &= (torch::arange(R) - recorded.boundaries[c]).abs() > recorded_reach;
  ASSERT_GT(far_from_seams.sum().item<int64_t>(), 10);
  EXPECT_TRUE(torch::equal(planted_recording.trans.index({far_from_seams}), as_recorded.trans.index({far_from_seams})));
  EXPECT_TRUE(torch::equal(planted_recording.poses.index({far_from_seams}), as_recorded.poses.index({far_from_seams})));
  EXPECT_GT((planted_recording.poses - as_recorded.poses).abs().max().item<double>(), 1e-3) << "nothing was planted";
}

TEST(LatentSequence, BadPlansAndFilesNameTheField) {
  auto expect_parse_error = [](const std::function<void()>& f, const std::vector<std::string>& needles) {
    try {
      f();
      ADD_FAILURE() << "no error";
    } catch (const ParseError& e) {
      for (const auto& n : needles) EXPECT_NE(std::string(e.what()).find(n), std::string::npos) << e.what();
    }
  };
  expect_parse_error([] { SequencePlan::parse("walk:0"); }, {"--plan", "positive", "walk"});
  expect_parse_error([] { SequencePlan::parse("walk:-2"); }, {"--plan", "positive"});
  expect_parse_error([] { SequencePlan::parse("walk3"); }, {"--plan", "walk3"});
  expect_parse_error([] { SequencePlan::parse("walk:3x"); }, {"--plan", "3x"});
  expect_parse_error([] { SequencePlan::parse(""); }, {"--plan", "empty"});
  auto& model = *fixture().model;
  ContentLatents contents = {{"walk", torch::zeros({2, 24})}, {"run", torch::zeros({1, 24})}};
  expect_parse_error([&] { plan_sequence(model, SequencePlan::parse("fly:2"), contents, torch::zeros({8})); }, {"--plan", "fly", "known: run, walk"});
  // A sequence file whose arrays disagree.
  LatentSequence s;
  s.z = torch::zeros({3, 24});
  s.betas = torch::zeros({8});
  s.boundaries = torch::tensor(std::vector<int64_t>{0, 10, 20});
  s.offsets = torch::zeros({3, 3}, torch::kDouble);
  s.kind = torch::zeros({3}, torch::kLong);
  const auto dir = test::temp_dir("latent-sequence");
  expect_parse_error([&] { s.save(dir + "/bad.npz"); }, {"bad.npz", "boundaries", "[4]"});
  EXPECT_FALSE(std::filesystem::exists(dir + "/bad.npz"));
  s.boundaries = torch::tensor(std::vector<int64_t>{0, 10, 20, 30});
  s.kind[1] = 1;
  expect_parse_error([&] { s.save(dir + "/bad.npz"); }, {"kind", "cycle 1"});
  s.kind[1] = 0;
  s.labels = {"walk", "walk", "run"};
  s.save(dir + "/good.npz");
  const auto back = LatentSequence::load(dir + "/good.npz");
  EXPECT_TRUE(torch::equal(back.boundaries, s.boundaries));
  EXPECT_EQ(back.labels, s.labels);
  EXPECT_EQ(back.num_frames(), 31);
  // A recording shorter than one cycle.
  auto short_one = recording("walk", 1, 2);
  short_one.poses = short_one.poses.narrow(0, 0, 6).clone();
  short_one.trans = short_one.trans.narrow(0, 0, 6).clone();
  short_one.source = "short.bvh";
  expect_parse_error([&] { encode_sequence(model, *test::procedural_body(), short_one, encoding()); }, {"short.bvh", "frames", "cycle"});
}

}  // namespace
}  // namespace motionspace
