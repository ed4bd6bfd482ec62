#include "motionspace/train/trainer.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <limits>

#include "motionspace/analysis/reconstruction.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/train/train_step.h"
#include "test_util.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;

AnchoredDataset small_data(int count, uint64_t seed, int anchors, std::vector<std::string> actions = {}) {
  SyntheticOptions o;
  o.count = count;
  o.seed = seed;
  o.actions = std::move(actions);
  AnchoringOptions ao;
  ao.num_anchors = anchors;
  return anchor_dataset(synthesize_locomotion(*test::procedural_body(), o), *test::procedural_body(), ao);
}

TrainConfig tiny_config() {
  TrainConfig c;
  c.model.latent_dim(8).hidden(64);
  c.epochs_phase1 = 2;
  c.epochs_phase2 = 1;
  c.batch_size = 16;
  c.spatial_vertices = 256;
  c.seed = 3;
  return c;
}

TEST(Trainer, ValidationSplitIsBySource) {
  std::vector<std::string> sources = {"a", "a", "b", "c", "c", "c", "d", "e", "f", "g"};
  auto val = validation_split(sources, 0.3, 1);
  std::set<std::string> vs;
  for (auto i : val) vs.insert(sources[static_cast<size_t>(i)]);
  for (size_t i = 0; i < sources.size(); ++i) {
    const bool in_val = std::find(val.begin(), val.end(), static_cast<int64_t>(i)) != val.end();
    EXPECT_EQ(in_val, vs.count(sources[i]) > 0);  // all frames of a source on one side
  }
  EXPECT_EQ(vs.size(), 2u);  // round(0.3 · 7 sources)
}

TEST(Trainer, RunFolderAndResumeGiveTheSameResult) {
  auto data = small_data(48, 5, 20);
  const auto dir = test::temp_dir("train");
  TrainRunOptions run;
  run.run_dir = dir + "/full";
  auto s = train(data, *test::procedural_body(), tiny_config(), run);
  EXPECT_FALSE(s.interrupted);
  EXPECT_GT(s.best_val_mm_phase1, 0.0);
  for (const char* f : {"config.json", "split.json", "log.jsonl", "last.pt", "phase1_best.pt", "best.pt"})
    EXPECT_TRUE(fs::exists(fs::path(run.run_dir) / f)) << f;
  std::ifstream log(run.run_dir + "/log.jsonl");
  int lines = 0;
  for (std::string l; std::getline(log, l);) {
    auto j = nlohmann::json::parse(l);
    EXPECT_TRUE(j.contains("val_vertex_mm"));
    EXPECT_TRUE(j["weights"].contains("time"));
    ++lines;
  }
  EXPECT_EQ(lines, 3);

  // Stopped by the callback after 2 steps (mid-epoch), then resumed: identical parameters at the end.
  TrainRunOptions part = run;
  part.run_dir = dir + "/resumed";
  std::vector<TrainProgress> reports;
  part.callback = [&reports](const TrainProgress& p) {
    reports.push_back(p);
    return reports.size() == 2 ? CallbackReturn::kStop : CallbackReturn::kContinue;
  };
  EXPECT_TRUE(train(data, *test::procedural_body(), tiny_config(), part).interrupted);
  ASSERT_EQ(reports.size(), 2u);
  EXPECT_EQ(reports[1].phase, 1);
  EXPECT_EQ(reports[1].step, 2);
  EXPECT_FALSE(reports[1].end_of_epoch);
  EXPECT_GT(reports[1].steps_per_epoch, 2);
  // The stop flag (StopOnSignals' in the CLI) is polled after every step too.
  std::atomic<bool> stop{true};
  TrainRunOptions flagged = run;
  flagged.run_dir = dir + "/flagged";
  flagged.stop = &stop;
  EXPECT_TRUE(train(data, *test::procedural_body(), tiny_config(), flagged).interrupted);
  // Resumed to the end; every epoch reports its validation error once.
  int epochs_reported = 0;
  part.callback = [&epochs_reported](const TrainProgress& p) {
    if (p.end_of_epoch) {
      EXPECT_GT(p.val_mm, 0.0);
      EXPECT_FALSE(std::isnan(p.loss));
      ++epochs_reported;
    }
    return CallbackReturn::kContinue;
  };
  part.resume = true;
  EXPECT_FALSE(train(data, *test::procedural_body(), tiny_config(), part).interrupted);
  EXPECT_EQ(epochs_reported, 3);
  auto a = load_trained_model(run.run_dir, "last"), b = load_trained_model(part.run_dir, "last");
  auto pa = a.model->parameters(), pb = b.model->parameters();
  ASSERT_EQ(pa.size(), pb.size());
  for (size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(torch::allclose(pa[i], pb[i], 0, 1e-6)) << i;

  // A mismatched configuration or a corrupt checkpoint is a clear error.
  auto other = tiny_config();
  other.model.latent_dim(9);
  EXPECT_THROW(train(data, *test::procedural_body(), other, part), ParseError);
  std::ofstream(part.run_dir + "/last.pt") << "not a checkpoint";
  try {
    train(data, *test::procedural_body(), tiny_config(), part);
    FAIL();
  } catch (const ParseError& e) {
    EXPECT_NE(std::string(e.what()).find("corrupt checkpoint"), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_trained_model(dir + "/nowhere"), ParseError);
}

TEST(Trainer, ANonFiniteStepChangesNothingAndDivergenceStopsWithAnError) {
  auto data = small_data(16, 2, 12);
  TrainConfig config = tiny_config();
  config.model.num_anchors(12).num_joints(data.theta.size(2));
  const auto stats = MotionStats::from_data(data.theta, data.gamma, data.tau, config.init_components, data.betas.narrow(1, 0, config.model.beta_dim()));
  torch::manual_seed(0);
  Cvae model(config.model);
  model->set_stats(stats);
  TrainStep step(model, *test::procedural_body(), config, stats, torch::kCPU);
  const MotionBatch good{data.theta, data.gamma, data.tau, data.betas};
  EXPECT_FALSE(step.run(good).skipped);
  std::vector<torch::Tensor> before;
  for (const auto& p : model->parameters()) before.push_back(p.detach().clone());
  const auto weights = step.gradnorm().weights();
  MotionBatch poisoned = good;
  poisoned.gamma = good.gamma.clone();
  poisoned.gamma[3][5][1] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_TRUE(step.run(poisoned).skipped);
  const auto after = model->parameters();
  for (size_t i = 0; i < before.size(); ++i) EXPECT_TRUE(torch::equal(before[i], after[i])) << i;
  EXPECT_TRUE(torch::equal(weights, step.gradnorm().weights()));
  EXPECT_FALSE(step.run(good).skipped);  // and training goes on

  // A learning rate that blows the model up: every later step is non-finite, so `train` stops
  // with a message after 20 of them, and no checkpoint holds a NaN.
  const auto dir = test::temp_dir("diverge");
  TrainRunOptions run;
  run.run_dir = dir;
  TrainConfig wild = tiny_config();
  wild.lr = 1e30;
  wild.epochs_phase1 = 30;
  int skipped_reports = 0;
  run.callback = [&](const TrainProgress& p) {
    skipped_reports += p.step_skipped;
    return CallbackReturn::kContinue;
  };
  try {
    train(small_data(48, 5, 20), *test::procedural_body(), wild, run);
    ADD_FAILURE() << "a diverged run must not end normally";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("training diverged: 20 steps in a row"), std::string::npos) << e.what();
  }
  EXPECT_GE(skipped_reports, 19);
  for (const char* which : {"last", "phase1_best"}) {
    if (!fs::exists(dir + "/" + std::string(which) + ".pt")) continue;
    for (const auto& p : load_trained_model(dir, which).model->parameters()) EXPECT_TRUE(p.isfinite().all().item<bool>()) << which;
  }
}

TEST(Trainer, TheFootTermsAreAddedInPhaseTwoOnlyWhenWeighted) {
  auto data = small_data(16, 2, 12);
  TrainConfig config = tiny_config();
  config.model.num_anchors(12).num_joints(data.theta.size(2));
  const auto stats = MotionStats::from_data(data.theta, data.gamma, data.tau, config.init_components, data.betas.narrow(1, 0, config.model.beta_dim()));
  const MotionBatch batch{data.theta, data.gamma, data.tau, data.betas};
  struct Weights {
    double contact, skate, stance;
  };
  for (const Weights w : std::vector<Weights>{{0, 0, 0}, {50, 0, 0}, {0, 10, 0}, {0, 0, 20}, {50, 10, 20}}) {
    config.contact_weight = w.contact;
    config.skate_weight = w.skate;
    config.stance_weight = w.stance;
    torch::manual_seed(0);
    Cvae model(config.model);
    model->set_stats(stats);
    TrainStep step(model, *test::procedural_body(), config, stats, torch::kCPU);
    const StepLosses first = step.run(batch);
    EXPECT_EQ(first.parts.count("contact") + first.parts.count("skate") + first.parts.count("stance"), 0u) << "phase 1 has no foot terms";
    step.start_phase(2);
    const StepLosses s = step.run(batch);
    ASSERT_FALSE(s.skipped);
    double feet = 0;
    for (const auto& [term, weight] : std::vector<std::pair<std::string, double>>{{"contact", w.contact}, {"skate", w.skate}, {"stance", w.stance}}) {
      ASSERT_EQ(s.parts.count(term), weight > 0 ? 1u : 0u) << term;
      if (weight == 0) continue;
      EXPECT_GE(s.parts.at(term).item<double>(), 0.0) << term;
      if (term != "skate") {
        EXPECT_GT(s.parts.at(term).item<double>(), 0.0) << term;
      }
      feet += weight * s.parts.at(term).item<double>();
    }
    EXPECT_GT(s.total.item<double>(), feet);  // the weighted terms and the KL come on top
  }
  config.contact_weight = -1;
  EXPECT_THROW(config.validate(), std::invalid_argument);
  config.contact_weight = 0;
  config.skate_weight = -1;
  EXPECT_THROW(config.validate(), std::invalid_argument);
  config.skate_weight = 0;
  config.stance_weight = -1;
  EXPECT_THROW(config.validate(), std::invalid_argument);
}

TEST(Trainer, MirrorAugmentationDoublesTheTrainingSplitOnly) {
  auto data = small_data(40, 5, 20);
  TrainConfig c = tiny_config();
  auto [train_plain, val_plain] = split_by_source(data, c, *test::procedural_body());
  c.augment_mirror = true;
  EXPECT_TRUE(TrainConfig::from_json(c.to_json()).augment_mirror);
  auto [train_mirrored, val_mirrored] = split_by_source(data, c, *test::procedural_body());
  EXPECT_EQ(train_mirrored.size(), 2 * train_plain.size());
  EXPECT_EQ(val_mirrored.size(), val_plain.size());
  EXPECT_TRUE(torch::equal(val_mirrored.theta, val_plain.theta));
  EXPECT_TRUE(torch::equal(train_mirrored.theta.narrow(0, 0, train_plain.size()), train_plain.theta));
}

TEST(Trainer, ConfigJsonRoundTripAndValidation) {
  auto c = tiny_config();
  auto back = TrainConfig::from_json(c.to_json());
  EXPECT_EQ(back.to_json(), c.to_json());
  EXPECT_THROW(TrainConfig::from_json({{"epochs_phase3", 1}}), std::invalid_argument);
  EXPECT_THROW(TrainConfig::from_json({{"batch_size", 0}}), std::invalid_argument);
  EXPECT_THROW(TrainConfig::from_json({{"model", {{"architecture", "rnn"}}}}), std::invalid_argument);
}

TEST(Trainer, TheShippedConfigsAreValid) {
  // The README trains with configs/bandai.json and docs/real-data.md with configs/bandai-full.json:
  // every key known, every value in range, and what they set survives a round trip.
  int read = 0;
  for (const auto& entry : std::filesystem::directory_iterator(std::filesystem::path(MOTIONSPACE_SOURCE_DIR) / "configs")) {
    if (entry.path().extension() != ".json") continue;
    std::ifstream in(entry.path());
    const auto j = nlohmann::json::parse(in);
    TrainConfig c;
    ASSERT_NO_THROW(c = TrainConfig::from_json(j)) << entry.path();
    EXPECT_NO_THROW(c.validate()) << entry.path();
    const auto written = c.to_json().flatten(), given = j.flatten();
    for (const auto& [key, value] : given.items()) {
      ASSERT_TRUE(written.contains(key)) << entry.path() << ": " << key << " is not a configuration key";
      EXPECT_EQ(written.at(key), value) << entry.path() << ": " << key;
    }
    ++read;
  }
  EXPECT_GE(read, 2);
}

/// The quality bars of the motion-space issue on a small synthetic configuration.
TEST(Trainer, QualityBars) {
  auto train_data = small_data(600, 21, 25);
  auto test_data = small_data(60, 22, 25);
  TrainConfig c;  // defaults: residual CVAE, hidden 256, lr 2e-4 / 3e-4, GradNorm weights ≥ 0.3
  c.epochs_phase1 = 20;
  c.epochs_phase2 = 15;
  c.spatial_vertices = 512;
  c.seed = 1;
  TrainRunOptions run;
  run.run_dir = test::temp_dir("quality");
  train(train_data, *test::procedural_body(), c, run);
  auto p2 = load_trained_model(run.run_dir, "best");
  auto& body = *test::procedural_body();
  // The held-out protocol of train / eval recon / demo: PCA and the linear start on the training split.
  const auto cmp = compare_reconstruction(body, run.run_dir, split_by_source(train_data, c, body).first, test_data, torch::kCPU);
  std::cout << cmp.brief_report();
  ASSERT_EQ(cmp.rows.size(), 4u);
  EXPECT_EQ(cmp.rows[0].key, "pca");
  EXPECT_EQ(cmp.rows[1].key, "linear_start");
  const double e1 = cmp.at("ours_phase1").mean_mm, e2 = cmp.at("ours").mean_mm;
  EXPECT_LT(e2, 0.9 * e1);  // phase 2 earns ≥ 10 %
  EXPECT_LT(e1, cmp.at("linear_start").mean_mm);
  EXPECT_LT(e2, cmp.at("pca").mean_mm);
  auto r2 = reconstruct(*p2.model, test_data, torch::kCPU);
  // encode → decode keeps the duration within 5 %.
  auto rel = ((r2.tau.select(1, -1) - test_data.tau.select(1, -1)).abs() / test_data.tau.select(1, -1));
  std::cout << "duration error: mean " << rel.mean().item<double>() * 100 << " %, max " << rel.max().item<double>() * 100 << " %\n";
  EXPECT_LT(rel.mean().item<double>(), 0.05);
  // Along a walk → run interpolation the duration changes monotonically.
  int64_t w = -1, r = -1;
  for (int64_t i = 0; i < test_data.size(); ++i) {
    if (w < 0 && test_data.labels[static_cast<size_t>(i)] == "walk") w = i;
    if (r < 0 && test_data.labels[static_cast<size_t>(i)] == "run") r = i;
  }
  ASSERT_GE(w, 0);
  ASSERT_GE(r, 0);
  torch::NoGradGuard no_grad;
  auto idx = torch::tensor({w, r}, torch::kLong);
  auto mu = p2.model->encode(test_data.theta.index_select(0, idx), test_data.gamma.index_select(0, idx), test_data.tau.index_select(0, idx)).first;
  auto k = torch::linspace(0, 1, 11).unsqueeze(1);
  auto b = test_data.betas.index_select(0, idx);
  auto d = p2.model->decode((1 - k) * mu[0] + k * mu[1], (1 - k) * b[0] + k * b[1]).tau.select(1, -1);
  auto steps = d.diff();
  std::cout << "walk->run durations: " << d << "\n";
  EXPECT_TRUE((steps <= 1e-4).all().item<bool>() || (steps >= -1e-4).all().item<bool>());
  EXPECT_GT(d[0].item<double>(), d[-1].item<double>());  // walks last longer than runs
}

}  // namespace
}  // namespace motionspace
