// Real data: the shared Bandai Namco locomotion BVH files through import (retargeting) and cycle
// extraction. Skips with a message when ../shared/data/bandai-locomotion is absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "motionspace/body/body_model.h"
#include "motionspace/data/bvh_retarget.h"
#include "motionspace/data/cycle_extraction.h"
#include "test_util.h"

namespace motionspace {
namespace {

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

TEST(BandaiPipeline, EveryFileImportsAndYieldsRealisticCycles) {
  const auto dir = test::shared_data("bandai-locomotion");
  if (dir.empty()) GTEST_SKIP() << "../shared/data/bandai-locomotion not found (set MOTIONSPACE_SHARED_DATA): skipping";
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().extension() == ".bvh") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  ASSERT_EQ(files.size(), 168u);
  auto& body = *test::procedural_body();
  // 1. Import: every file, fit error below 20 mm on average (the bar) and per file below 25.
  std::vector<RetargetResult> reports;
  auto raw = import_bvh(files, body, {}, "", 0, &reports);
  ASSERT_EQ(raw.size(), files.size());
  double mean = 0;
  for (const auto& r : reports) {
    EXPECT_LT(r.mean_mm, 25.0) << r.brief_report();
    EXPECT_EQ(r.map_name, "bandai");
    mean += r.mean_mm / static_cast<double>(reports.size());
  }
  EXPECT_LT(mean, 20.0);
  std::cout << "[ BANDAI   ] import: mean joint error " << mean << " mm over " << reports.size() << " files\n";
  EXPECT_EQ(raw.text_attributes.at("style").size(), files.size());
  // 2. Cycles.
  auto c = extract_cycles(raw, body);
  std::cout << "[ BANDAI   ] " << c.brief_report() << "\n";
  std::map<std::string, std::vector<double>> durations;
  for (size_t i = 0; i < c.cycles.size(); ++i) durations[c.dataset.labels[i]].push_back(c.cycles[i].duration);
  for (const auto& [label, d] : durations) {
    std::cout << "[ BANDAI   ] " << label << ": " << d.size() << " cycles, duration p5 " << quantile(d, 0.05) << ", median " << quantile(d, 0.5)
              << ", p95 " << quantile(d, 0.95) << " s\n";
    if (d.size() < 10) continue;  // a handful of odd cycles (e.g. a turn on the spot) says nothing
    if (label.rfind("run", 0) == 0 || label.rfind("dash", 0) == 0) {
      EXPECT_GE(quantile(d, 0.05), 0.5) << label;
      EXPECT_LE(quantile(d, 0.95), 1.0) << label;
    } else {
      EXPECT_GE(quantile(d, 0.05), 0.7) << label;
      EXPECT_LE(quantile(d, 0.95), 1.6) << label;
    }
  }
  // Labels by what the cycle does: walking takes walk (no flight phase, forward), most cycles of
  // the running takes have a flight phase (their first and last cycles speed up and slow down).
  const auto& file_labels = c.dataset.text_attributes.at("file_label");
  int64_t walk_files = 0, walk_labels = 0, run_files = 0, run_labels = 0;
  for (size_t i = 0; i < c.cycles.size(); ++i) {
    const auto& label = c.dataset.labels[i];
    const bool runs = label.rfind("run", 0) == 0 || label.rfind("dash", 0) == 0;
    if (file_labels[i] == "run") {
      ++run_files;
      run_labels += runs;
    } else {
      ++walk_files;
      walk_labels += label.rfind("walk", 0) == 0 && label.find("backward") == std::string::npos && label.find("sideways") == std::string::npos;
    }
  }
  EXPECT_GE(static_cast<double>(walk_labels), 0.98 * static_cast<double>(walk_files));
  EXPECT_GE(static_cast<double>(run_labels), 0.5 * static_cast<double>(run_files));
  for (const char* label : {"walk", "walk-turn-left", "walk-turn-right", "run", "dash"}) EXPECT_GE(durations[label].size(), 10u) << label;
  for (size_t m = 0; m < raw.size(); ++m) {
    if (raw.motions[m].duration() >= 6.0) { EXPECT_GE(c.per_motion[m], 2) << raw.motions[m].source; }
  }
  // 3. No cycle spans a gap: inside every cycle the root moves less than 10 m/s between frames.
  for (size_t i = 0; i < c.cycles.size(); ++i) {
    const auto& cy = c.cycles[i];
    const auto& m = raw.motions[static_cast<size_t>(cy.motion)];
    ASSERT_LT(cy.end, m.num_frames());
    auto tr = m.trans.narrow(0, cy.start, cy.end - cy.start + 1);
    EXPECT_LT((tr.diff(1, 0).norm(2, -1) * m.fps).max().item<double>(), 10.0) << m.source;
    EXPECT_EQ(c.dataset.sources[i], m.source);
  }
}

}  // namespace
}  // namespace motionspace
