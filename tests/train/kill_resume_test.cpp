// Nothing is lost: `kill -9` at random moments, then a rerun, ends where an uninterrupted run
// ends, with no temporary file left; writes that fail keep the previous output.
#include <gtest/gtest.h>
#include <fmt/format.h>

#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "cli_process.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/train/trainer.h"
#include "test_util.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using test::read_text;
using test::start_cli;
using test::wait_exit;

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::vector<std::string> temporaries_in(const std::string& dir) {
  std::vector<std::string> found;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().find(kTemporarySuffix) != std::string::npos) found.push_back(e.path().string());
  return found;
}

/// Runs `args` (training or benchmark into `out`) to the end, after a kill -9 at `kill_after_s`:
/// reruns with `resume_flag` while a checkpoint exists, from scratch otherwise.
void kill_then_finish(const std::string& args, const std::string& resume_flag, const std::string& out, const std::string& checkpoint,
                      double kill_after_s, const std::string& log) {
  const auto first = start_cli(args, {}, log);
  std::this_thread::sleep_for(std::chrono::duration<double>(kill_after_s));
  ::kill(first.pid, SIGKILL);
  const int code = wait_exit(first, 30);
  EXPECT_TRUE(code == -SIGKILL || code == 0) << code << " " << read_text(log);  // 0: it finished before the kill
  const bool resumable = fs::exists(out + "/" + checkpoint);
  const auto rerun = start_cli(args + (resumable ? " " + resume_flag : ""), {}, log + ".rerun");
  ASSERT_EQ(wait_exit(rerun, 300), 0) << read_text(log + ".rerun");
}

/// DIR/a.npz (30 synthetic motions, 20 anchors) and DIR/cfg.json with `epochs` of each phase;
/// with `train`, also the run DIR/run trained on them.
void tiny_run(const std::string& dir, int epochs_phase1 = 1, int epochs_phase2 = 1, bool train = true) {
  std::ofstream(dir + "/cfg.json") << fmt::format(R"({{"model": {{"latent_dim": 8, "hidden": 32}}, "epochs_phase1": {}, "epochs_phase2": {},
                                                      "batch_size": 15, "spatial_vertices": 128}})", epochs_phase1, epochs_phase2);
  const auto synth = start_cli(fmt::format("synth --count 30 --seed 4 --out {0}/raw.npz --anchored-out {0}/a.npz --anchors 20", dir), {}, dir + "/synth.log");
  ASSERT_EQ(wait_exit(synth, 120), 0) << read_text(dir + "/synth.log");
  if (!train) return;
  const auto run = start_cli(fmt::format("train --data {0}/a.npz --config {0}/cfg.json --out {0}/run", dir), {}, dir + "/train.log");
  ASSERT_EQ(wait_exit(run, 300), 0) << read_text(dir + "/train.log");
}

TEST(KillSafety, TrainingKilledAtTenRandomMomentsResumesToTheUninterruptedResult) {
  const auto dir = test::temp_dir("kill");
  ASSERT_NO_FATAL_FAILURE(tiny_run(dir, 8, 4, /*train=*/false));
  auto train_args = [&](const std::string& run) { return fmt::format("train --data {0}/a.npz --config {0}/cfg.json --threads 1 --out {0}/{1}", dir, run); };
  const auto t0 = Clock::now();
  const auto whole = start_cli(train_args("whole"), {}, dir + "/whole.log");
  ASSERT_EQ(wait_exit(whole, 300), 0) << read_text(dir + "/whole.log");
  const double seconds = seconds_since(t0);
  const auto reference = load_trained_model(dir + "/whole", "best").model->parameters();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> moment(0.05 * seconds, 0.95 * seconds);
  for (int k = 0; k < 10; ++k) {
    const std::string run = fmt::format("killed{}", k);
    const double at = moment(rng);
    kill_then_finish(train_args(run), "--resume", dir + "/" + run, "last.pt", at, dir + "/" + run + ".log");
    const auto resumed = load_trained_model(dir + "/" + run, "best").model->parameters();
    ASSERT_EQ(resumed.size(), reference.size());
    for (size_t i = 0; i < resumed.size(); ++i) EXPECT_TRUE(torch::equal(resumed[i], reference[i])) << run << " killed at " << at << " s, tensor " << i;
    EXPECT_EQ(temporaries_in(dir + "/" + run), std::vector<std::string>{}) << run;
  }
}

TEST(KillSafety, CompletionBenchmarkKilledAtThreeMomentsResumesToTheSameTable) {
  const auto dir = test::temp_dir("killbench");
  ASSERT_NO_FATAL_FAILURE(tiny_run(dir));
  auto bench_args = [&](const std::string& out) {
    return fmt::format("bench completion --model {0}/run --data {0}/a.npz --motions 2 --points 0,30 --frames 5,20 --iterations 3 "
                       "--candidates 4 --threads 1 --out {0}/{1}", dir, out);
  };
  const auto t0 = Clock::now();
  const auto whole = start_cli(bench_args("whole"), {}, dir + "/whole.log");
  ASSERT_EQ(wait_exit(whole, 300), 0) << read_text(dir + "/whole.log");
  const double seconds = seconds_since(t0);
  auto table = [](const std::string& out) {
    auto m = nlohmann::json::parse(read_text(out + "/metrics.json"));
    std::vector<std::string> cells;  // the numbers, not the seconds each trial took
    for (const auto& c : m["cells"]) cells.push_back(fmt::format("{} p={} f={}: {} {}", c["method"].get<std::string>(), c["points"].dump(),
                                                                 c["frames"].dump(), c["chamfer_mm"].dump(), c["v2v_mm"].dump()));
    return cells;
  };
  const auto reference = table(dir + "/whole");
  for (int k = 0; k < 3; ++k) {
    const std::string out = fmt::format("killed{}", k);
    // The rerun of `bench completion` itself resumes from trials.json (no flag).
    kill_then_finish(bench_args(out), "", dir + "/" + out, "trials.json", seconds * (0.3 + 0.25 * k), dir + "/" + out + ".log");
    EXPECT_EQ(table(dir + "/" + out), reference) << out;
    EXPECT_EQ(temporaries_in(dir + "/" + out), std::vector<std::string>{}) << out;
  }
}

TEST(KillSafety, AFailedWriteNamesTheFileAndKeepsThePreviousOutput) {
  const auto dir = test::temp_dir("faults");
  ASSERT_NO_FATAL_FAILURE(tiny_run(dir));
  const std::string before = read_text(dir + "/run/last.pt");
  // A file-size limit (ulimit -f 64: 32 or 64 kB) too small for a checkpoint: the write fails
  // with a message instead of SIGXFSZ killing the process, and leaves no temporary file.
  const auto limited = test::start_shell(fmt::format("ulimit -f 64; exec {1} train --data {0}/a.npz --config {0}/cfg.json --out {0}/run2", dir,
                                                     MOTIONSPACE_CLI_PATH), {}, dir + "/limited.log");
  EXPECT_NE(wait_exit(limited, 300), 0);
  const std::string message = read_text(dir + "/limited.log");
  EXPECT_NE(message.find("cannot write"), std::string::npos) << message;
  EXPECT_NE(message.find("run2/"), std::string::npos) << message;
  EXPECT_EQ(temporaries_in(dir + "/run2"), std::vector<std::string>{});
  // The same limit on a rewrite of an existing file: the old file stays, byte for byte.
  const std::string data_before = read_text(dir + "/a.npz");
  const auto rewrite = test::start_shell(fmt::format("ulimit -f 64; exec {1} anchor --in {0}/raw.npz --out {0}/a.npz --anchors 20", dir,
                                                     MOTIONSPACE_CLI_PATH), {}, dir + "/rewrite.log");
  EXPECT_NE(wait_exit(rewrite, 300), 0);
  EXPECT_NE(read_text(dir + "/rewrite.log").find("a.npz: cannot write"), std::string::npos) << read_text(dir + "/rewrite.log");
  EXPECT_EQ(read_text(dir + "/a.npz"), data_before);
  EXPECT_EQ(temporaries_in(dir), std::vector<std::string>{});
  // A folder that cannot be written: read-only (for a non-root user), or one that cannot be
  // created (for anyone). One line naming the file; the run folder is unchanged.
  auto expect_write_error = [&](const std::string& out, const std::string& name) {
    const auto p = start_cli(fmt::format("sample --model {0}/run --count 1 --no-glb --out {1}", dir, out), {}, dir + "/" + name + ".log");
    EXPECT_NE(wait_exit(p, 120), 0) << name;
    const std::string text = read_text(dir + "/" + name + ".log");
    EXPECT_NE(text.find(out), std::string::npos) << text;
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;
  };
  ::chmod((dir + "/run").c_str(), 0555);
  if (::geteuid() != 0) expect_write_error(dir + "/run/samples", "readonly");  // root writes anyway
  ::chmod((dir + "/run").c_str(), 0755);
  expect_write_error("/proc/motionspace-test/samples", "uncreatable");
  EXPECT_EQ(read_text(dir + "/run/last.pt"), before);
}

}  // namespace
}  // namespace motionspace
