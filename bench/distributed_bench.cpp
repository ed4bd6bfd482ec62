// The communication of a data-parallel training step: `Communicator::all_reduce_sum` (the call
// `TrainStep::run` makes after its backward) on the default model's gradients, between two ranks
// over loopback Gloo. The ranks are two threads of this process; the step's compute side is
// measured with real processes by scripts/bench-distributed.sh (docs/distributed.md).
#include <benchmark/benchmark.h>

#include <unistd.h>

#include <thread>

#include "motionspace/model/cvae.h"
#include "motionspace/train/distributed.h"
#include "motionspace/train/trainer.h"

namespace motionspace {
namespace {

/// Gradients shaped as the default training configuration's model (n = 100 anchors, 24 joints).
std::vector<torch::Tensor> default_model_gradients() {
  TrainConfig config;
  config.model.num_anchors(100).num_joints(24);
  Cvae model(config.model);
  std::vector<torch::Tensor> grads;
  for (const auto& p : model->parameters()) grads.push_back(torch::randn_like(p));
  return grads;
}

/// One all-reduce of every gradient per iteration (args: bucket size in MB).
void BM_GradientAllReduce(benchmark::State& state) {
  const double bucket_mb = static_cast<double>(state.range(0));
  const int port = free_loopback_port();
  const int64_t iterations = state.max_iterations;
  auto make_options = [&](int rank) {
    DistributedOptions o;
    o.master_port = port;
    o.world_size = 2;
    o.rank = rank;
    o.bucket_mb = bucket_mb;
    o.timeout_s = 60;
    return o;
  };
  std::thread peer([&] {
    Communicator c(make_options(1), torch::kCPU);
    auto grads = default_model_gradients();
    for (int64_t i = 0; i < iterations + 1; ++i) c.all_reduce_sum(grads);
  });
  Communicator c(make_options(0), torch::kCPU);
  auto grads = default_model_gradients();
  int64_t floats = 0;
  for (const auto& g : grads) floats += g.numel();
  c.all_reduce_sum(grads);  // warm-up: the connections' first buffers
  for (auto _ : state) c.all_reduce_sum(grads);
  peer.join();
  state.counters["MB"] = static_cast<double>(floats) * 4 / 1e6;
  state.SetBytesProcessed(state.iterations() * floats * 4);
}
BENCHMARK(BM_GradientAllReduce)->ArgName("bucket_mb")->Arg(25)->Arg(100)->Iterations(20)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace motionspace
