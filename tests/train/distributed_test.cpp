// Data-parallel training on c10d/Gloo over loopback: the collectives in one process (two ranks on
// two threads), then `motionspace train` as two processes, launched the torchrun way.
#include <gtest/gtest.h>
#include <fmt/format.h>


#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "motionspace/train/distributed.h"
#include "motionspace/train/trainer.h"
#include "cli_process.h"
#include "test_util.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using test::Process;
using test::read_text;
using test::start_cli;
using test::wait_exit;

DistributedOptions loopback(int port, int rank, double timeout_s = 20) {
  DistributedOptions o;
  o.rendezvous_timeout_s = 120;  // joining may take long on a loaded machine; the collectives time out at timeout_s
  o.master_port = port;
  o.world_size = 2;
  o.rank = rank;
  o.timeout_s = timeout_s;
  return o;
}

/// Runs `body(communicator)` as ranks 0 and 1 on two threads.
template <typename F>
void on_two_ranks(F body, double timeout_s = 20, double bucket_mb = 25) {
  const int port = free_loopback_port();
  std::vector<std::thread> threads;
  std::vector<std::exception_ptr> errors(2);
  for (int rank = 0; rank < 2; ++rank)
    threads.emplace_back([&, rank] {
      try {
        auto options = loopback(port, rank, timeout_s);
        options.bucket_mb = bucket_mb;
        Communicator c(options, torch::kCPU);
        body(c);
      } catch (...) {
        errors[static_cast<size_t>(rank)] = std::current_exception();
      }
    });
  for (auto& t : threads) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

TEST(Distributed, BatchShardsCoverTheBatchOnceInOrder) {
  for (int64_t rows : {0, 1, 5, 32, 33}) {
    for (int world : {1, 2, 3, 7}) {
      int64_t next = 0;
      for (int r = 0; r < world; ++r) {
        const auto s = BatchShard::of(rows, r, world);
        EXPECT_EQ(s.begin, next) << rows << " " << world;
        EXPECT_LE(s.count, rows / world + 1);
        EXPECT_GE(s.count, rows / world);
        next += s.count;
      }
      EXPECT_EQ(next, rows);
    }
  }
}

TEST(Distributed, OptionsComeFromTheEnvironmentAndAreChecked) {
  ::setenv("WORLD_SIZE", "4", 1);
  ::setenv("RANK", "3", 1);
  ::setenv("MASTER_PORT", "1234", 1);
  auto o = DistributedOptions::from_environment();
  EXPECT_EQ(o.world_size, 4);
  EXPECT_EQ(o.rank, 3);
  EXPECT_EQ(o.master_port, 1234);
  EXPECT_NO_THROW(o.validate());
  ::setenv("RANK", "three", 1);
  EXPECT_THROW(DistributedOptions::from_environment(), std::invalid_argument);
  ::unsetenv("WORLD_SIZE");
  ::unsetenv("RANK");
  ::unsetenv("MASTER_PORT");
  o.rank = 4;
  EXPECT_THROW(o.validate(), std::invalid_argument);
  o.rank = 0;
  o.backend = "mpi";
  EXPECT_THROW(o.validate(), std::invalid_argument);
}

TEST(Distributed, CollectivesOverLoopback) {
  // Buckets of 1 kB: the three float tensors travel in several buckets, the double in its own.
  on_two_ranks(
      [](Communicator& c) {
        const double r = c.rank();
        std::vector<torch::Tensor> t{torch::full({300}, r + 1), torch::full({2, 3}, 10 * (r + 1)), torch::arange(500).to(torch::kFloat) * r,
                                     torch::full({1}, 0.5 + r, torch::kDouble)};
        c.all_reduce_sum(t);
        EXPECT_TRUE(torch::equal(t[0], torch::full({300}, 3.0)));
        EXPECT_TRUE(torch::equal(t[1], torch::full({2, 3}, 30.0)));
        EXPECT_TRUE(torch::equal(t[2], torch::arange(500).to(torch::kFloat)));
        EXPECT_EQ(t[3].item<double>(), 2.0);
        auto b = torch::full({4}, r);
        c.broadcast({b});
        EXPECT_TRUE(torch::equal(b, torch::zeros({4})));
        EXPECT_EQ(c.broadcast_bytes(c.rank() == 0 ? std::string("checkpoint\0bytes", 16) : "other"), std::string("checkpoint\0bytes", 16));
        EXPECT_TRUE(c.any(c.rank() == 1));
        EXPECT_FALSE(c.any(false));
        EXPECT_EQ(c.all_gather(7 + c.rank()), (std::vector<int64_t>{7, 8}));
        EXPECT_NO_THROW(c.check_same_on_all_ranks(42, "answer"));
        try {
          c.check_same_on_all_ranks(c.rank(), "rank number");
          ADD_FAILURE() << "ranks that differ must not pass";
        } catch (const DistributedError& e) {
          EXPECT_NE(std::string(e.what()).find("rank number on rank 1 differs from rank 0's"), std::string::npos) << e.what();
        }
      },
      20, 0.001);
}

TEST(Distributed, APeerThatNeverAnswersFailsTheCollectiveWithinTheTimeout) {
  std::atomic<bool> done{false};
  double waited = 0;
  std::string message;
  on_two_ranks(
      [&](Communicator& c) {
        if (c.rank() == 1) {  // joins, then hangs
          while (!done) std::this_thread::sleep_for(std::chrono::milliseconds(10));
          return;
        }
        const auto t0 = Clock::now();
        try {
          c.all_reduce_sum({torch::ones({8})});
        } catch (const DistributedError& e) {
          message = e.what();
        }
        waited = std::chrono::duration<double>(Clock::now() - t0).count();
        done = true;
      },
      /*timeout_s=*/1.5);
  EXPECT_NE(message.find("rank 0 of 2"), std::string::npos) << message;
  EXPECT_NE(message.find("hung for more than 1.5 s"), std::string::npos) << message;
  EXPECT_GE(waited, 1.4);
  EXPECT_LT(waited, 10.0);
}

TEST(Distributed, TensorFingerprintSeesEveryBit) {
  auto a = torch::randn({100});
  auto b = a.clone();
  EXPECT_EQ(tensor_fingerprint({a}), tensor_fingerprint({b}));
  b.view(torch::kInt).data_ptr<int32_t>()[57] ^= 1;  // the lowest mantissa bit of one element
  EXPECT_NE(tensor_fingerprint({a}), tensor_fingerprint({b}));
  EXPECT_NE(tensor_fingerprint({a.view({10, 10})}), tensor_fingerprint({a}));
}

// ---- `motionspace train` as the ranks of a job ---------------------------------------------

std::vector<std::string> rank_env(int port, int rank) {
  return {fmt::format("MASTER_ADDR=127.0.0.1"), fmt::format("MASTER_PORT={}", port), "WORLD_SIZE=2", fmt::format("RANK={}", rank),
          fmt::format("LOCAL_RANK={}", rank)};
}

/// The tiny training set and configuration the job tests share (written once per test).
struct JobFixture {
  std::string dir = test::temp_dir("distributed");
  JobFixture(int epochs_phase1) {
    std::ofstream(dir + "/cfg.json") << fmt::format(R"({{"model": {{"latent_dim": 8, "hidden": 32}}, "epochs_phase1": {},
        "epochs_phase2": 1, "batch_size": 15, "spatial_vertices": 128}})", epochs_phase1);
    const Process synth = start_cli(fmt::format("synth --count 30 --seed 4 --out {0}/raw.npz --anchored-out {0}/a.npz --anchors 20", dir), {},
                                    dir + "/synth.log");
    EXPECT_EQ(wait_exit(synth, 120), 0) << read_text(synth.log);
  }
  std::string train_args(const std::string& run) const {
    return fmt::format("train --data {0}/a.npz --config {0}/cfg.json --threads 1 --dist-timeout 20 --out {0}/{1}", dir, run);
  }
};

/// max |a − b| over every parameter of two runs' `last` models.
double max_parameter_difference(const std::string& run_a, const std::string& run_b) {
  const auto a = load_trained_model(run_a, "last").model->parameters();
  const auto b = load_trained_model(run_b, "last").model->parameters();
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, test::max_abs_diff(a[i], b[i]));
  return worst;
}

std::string fingerprint_line(const std::string& output) {
  const auto at = output.find("parameters fingerprint ");
  return at == std::string::npos ? "" : output.substr(at, output.find('\n', at) - at);
}

TEST(Distributed, TwoRanksEndEqualToEachOtherAndToOneProcess) {
  JobFixture job(3);
  const Process one = start_cli(job.train_args("single"), {}, job.dir + "/single.log");
  ASSERT_EQ(wait_exit(one, 300), 0) << read_text(one.log);
  const int port = free_loopback_port();
  // Rank 1 gets its own --out: only rank 0 may write the run folder.
  const Process r1 = start_cli(job.train_args("rank1"), rank_env(port, 1), job.dir + "/rank1.log");
  const Process r0 = start_cli(job.train_args("job"), rank_env(port, 0), job.dir + "/rank0.log");
  ASSERT_EQ(wait_exit(r0, 300), 0) << read_text(r0.log);
  ASSERT_EQ(wait_exit(r1, 60), 0) << read_text(r1.log);
  // The ranks compared their parameters bit for bit after every epoch (a failure would have
  // ended both); each prints the final fingerprint.
  const std::string f0 = fingerprint_line(read_text(r0.log)), f1 = fingerprint_line(read_text(r1.log));
  EXPECT_FALSE(f0.empty()) << read_text(r0.log);
  EXPECT_EQ(f0, f1);
  EXPECT_NE(read_text(r1.log).find("rank 1 of 2"), std::string::npos);
  EXPECT_FALSE(fs::exists(job.dir + "/rank1")) << "rank 1 wrote a run folder";
  EXPECT_EQ(read_text(job.dir + "/job/log.jsonl").find("\"world_size\":2") != std::string::npos, true);
  // The same global batches as one process, summed in another order: equal to float rounding.
  const double difference = max_parameter_difference(job.dir + "/single", job.dir + "/job");
  RecordProperty("max_parameter_difference", fmt::format("{:.3g}", difference));
  std::cout << "max |parameter difference| to one process: " << difference << "\n";
  EXPECT_LT(difference, 1e-5);  // measured: 4e-7 (3 epochs) and 1.2e-6 (150 epochs, resumed)
}

TEST(Distributed, AKilledRankEndsTheOtherWithinTheTimeoutAndTheCheckpointLoads) {
  JobFixture job(2000);  // long enough to be killed mid-run
  const int port = free_loopback_port();
  const Process r1 = start_cli(job.train_args("job"), rank_env(port, 1), job.dir + "/rank1.log");
  const Process r0 = start_cli(job.train_args("job"), rank_env(port, 0), job.dir + "/rank0.log");
  // Once rank 0 has written a checkpoint, rank 1 dies.
  const auto t0 = Clock::now();
  while (!fs::exists(job.dir + "/job/last.pt") && std::chrono::duration<double>(Clock::now() - t0).count() < 120)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_TRUE(fs::exists(job.dir + "/job/last.pt")) << read_text(r0.log);
  ::kill(r1.pid, SIGKILL);
  const auto killed = Clock::now();
  EXPECT_EQ(wait_exit(r1, 10), -SIGKILL);
  const int code = wait_exit(r0, 30);  // the timeout is 20 s; a closed connection fails at once
  const double seconds = std::chrono::duration<double>(Clock::now() - killed).count();
  EXPECT_EQ(code, 3) << read_text(r0.log);
  EXPECT_LT(seconds, 25) << read_text(r0.log);
  const std::string out = read_text(r0.log);
  EXPECT_NE(out.find("error: distributed"), std::string::npos) << out;
  EXPECT_NE(out.find("peer rank died"), std::string::npos) << out;
  EXPECT_NO_THROW(load_trained_model(job.dir + "/job", "last"));
}

TEST(Distributed, AStoppedJobResumesInOneProcessLikeAnUninterruptedRun) {
  JobFixture job(150);
  const Process one = start_cli(job.train_args("single"), {}, job.dir + "/single.log");
  ASSERT_EQ(wait_exit(one, 300), 0) << read_text(one.log);
  const int port = free_loopback_port();
  const Process r1 = start_cli(job.train_args("rank1"), rank_env(port, 1), job.dir + "/rank1.log");
  const Process r0 = start_cli(job.train_args("job"), rank_env(port, 0), job.dir + "/rank0.log");
  // SIGTERM to rank 0 only, after its first epoch: rank 1 must stop at the same step.
  const auto t0 = Clock::now();
  while (!fs::exists(job.dir + "/job/log.jsonl") && std::chrono::duration<double>(Clock::now() - t0).count() < 120)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ::kill(r0.pid, SIGTERM);
  const int code0 = wait_exit(r0, 60), code1 = wait_exit(r1, 60);
  const std::string out0 = read_text(r0.log);
  ASSERT_NE(out0.find("interrupted"), std::string::npos) << "the job ended before the stop; make it longer\n" << out0;
  EXPECT_EQ(code0, 1);
  EXPECT_EQ(code1, 1) << read_text(r1.log);
  // World size 2 → 1: the checkpoint holds the global batch's state, not the ranks'.
  const Process resumed = start_cli(job.train_args("job") + " --resume", {}, job.dir + "/resumed.log");
  ASSERT_EQ(wait_exit(resumed, 300), 0) << read_text(resumed.log);
  const double difference = max_parameter_difference(job.dir + "/single", job.dir + "/job");
  std::cout << "max |parameter difference| to the uninterrupted run: " << difference << "\n";
  EXPECT_LT(difference, 1e-5);  // measured: 4e-7 (3 epochs) and 1.2e-6 (150 epochs, resumed)
}

}  // namespace
}  // namespace motionspace
