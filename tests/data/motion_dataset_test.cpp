#include "motionspace/data/motion_dataset.h"

#include <gtest/gtest.h>

#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "test_util.h"

namespace motionspace {
namespace {

RawDataset small_dataset(int count = 12, uint64_t seed = 4) {
  SyntheticOptions o;
  o.count = count;
  o.seed = seed;
  return synthesize_locomotion(*test::procedural_body(), o);
}

TEST(MotionDataset, RawRoundTripIsExact) {
  const auto dir = test::temp_dir("raw");
  auto d = small_dataset();
  d.save(dir + "/raw.npz");
  auto back = RawDataset::load(dir + "/raw.npz");
  ASSERT_EQ(back.size(), d.size());
  for (size_t i = 0; i < d.size(); ++i) {
    EXPECT_TRUE(torch::equal(back.motions[i].poses, d.motions[i].poses));
    EXPECT_TRUE(torch::equal(back.motions[i].trans, d.motions[i].trans));
    EXPECT_TRUE(torch::equal(back.motions[i].betas, d.motions[i].betas));
    EXPECT_EQ(back.motions[i].fps, d.motions[i].fps);
    EXPECT_EQ(back.motions[i].label, d.motions[i].label);
    EXPECT_EQ(back.motions[i].source, d.motions[i].source);
    EXPECT_EQ(back.motions[i].source_end, d.motions[i].source_end);
  }
  EXPECT_EQ(back.attributes, d.attributes);
  // Concatenated frames plus offsets.
  auto f = NpzFile::load(dir + "/raw.npz");
  auto off = f.tensor("offsets");
  EXPECT_EQ(off.size(0), static_cast<int64_t>(d.size()) + 1);
  EXPECT_EQ(off[-1].item<int64_t>(), f.tensor("poses").size(0));
}

TEST(MotionDataset, AnchoredRoundTripIsExact) {
  const auto dir = test::temp_dir("anch");
  auto raw = small_dataset();
  auto d = anchor_dataset(raw, *test::procedural_body());
  EXPECT_EQ(d.size(), static_cast<int64_t>(raw.size()));
  d.save(dir + "/a.npz");
  auto back = AnchoredDataset::load(dir + "/a.npz");
  for (auto [x, y] : {std::pair{d.theta, back.theta}, {d.gamma, back.gamma}, {d.tau, back.tau}, {d.betas, back.betas},
                      {d.source_start, back.source_start}, {d.source_end, back.source_end}})
    EXPECT_TRUE(torch::equal(x, y));
  EXPECT_EQ(back.labels, d.labels);
  EXPECT_EQ(back.sources, d.sources);
  EXPECT_EQ(back.attributes, d.attributes);
}

TEST(MotionDataset, CorruptFilesGiveErrorsNamingTheKey) {
  const auto dir = test::temp_dir("bad");
  auto raw = small_dataset(3);
  raw.save(dir + "/raw.npz");
  auto f = NpzFile::load(dir + "/raw.npz");
  auto rewrite = [&](const std::string& key, const torch::Tensor& value) {
    NpzWriter w;
    for (const auto& k : f.keys()) {
      if (k == key) continue;
      if (f.raw(k).descr.rfind("<U", 0) == 0) {
        auto s = f.strings(k);
        if (f.raw(k).shape.empty()) w.add_string(k, s[0]); else w.add_strings(k, s);
      } else {
        w.add(k, f.tensor(k));
      }
    }
    if (value.defined()) w.add(key, value);
    w.save(dir + "/bad.npz");
    return dir + "/bad.npz";
  };
  auto expect = [](const std::string& path, const std::string& key, const std::string& needle) {
    try {
      RawDataset::load(path);
      FAIL() << "expected an error for " << key;
    } catch (const ParseError& e) {
      EXPECT_EQ(e.position(), key) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  auto poses = f.tensor("poses").clone();
  poses[2][3][1] = std::numeric_limits<float>::infinity();
  expect(rewrite("poses", poses), "poses", "NaN or Inf");
  expect(rewrite("trans", torch::zeros({5, 3})), "trans", "expected shape");
  expect(rewrite("betas", torch::Tensor()), "betas", "missing key");
  expect(rewrite("offsets", torch::tensor({0, 5, 3, 200}, torch::kLong)), "offsets", "");
  EXPECT_THROW(AnchoredDataset::load(dir + "/raw.npz"), ParseError);  // wrong format
}

TEST(MotionDataset, MirrorImagesSwapLeftAndRightAndKeepTheirSources) {
  auto d = anchor_dataset(small_dataset(), *test::procedural_body());
  d.labels[0] = "walk_turn_left";
  d.labels[1] = "dataset-2_walk-turn-right";
  d.attributes["heading_change_deg"] = std::vector<double>(static_cast<size_t>(d.size()), 30.0);
  auto m = mirror_dataset(d, *test::procedural_body());
  EXPECT_EQ(m.labels[0], "walk_turn_right");
  EXPECT_EQ(m.labels[1], "dataset-2_walk-turn-left");
  EXPECT_EQ(m.sources, d.sources);
  EXPECT_EQ(m.attributes["heading_change_deg"][0], -30.0);
  // The mirror image is another motion of the same body, not a copy.
  EXPECT_TRUE(torch::equal(m.betas, d.betas));
  EXPECT_GT(test::max_abs_diff(m.theta, d.theta), 0.1);
  auto both = concatenate(d, m);
  EXPECT_EQ(both.size(), 2 * d.size());
  EXPECT_TRUE(torch::equal(both.theta.narrow(0, d.size(), d.size()), m.theta));
  EXPECT_EQ(both.labels[static_cast<size_t>(d.size())], "walk_turn_right");
  EXPECT_EQ(both.attributes["heading_change_deg"].size(), static_cast<size_t>(2 * d.size()));
  EXPECT_NO_THROW(both.validate("mirrored"));
}

}  // namespace
}  // namespace motionspace
