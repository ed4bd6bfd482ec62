// Data preparation throughput: subsequence DTW of cycle extraction (Section 4.1), batched over all
// motions against a per-motion loop measured in the same run.
#include <benchmark/benchmark.h>

#include "motionspace/data/cycle_extraction.h"

namespace motionspace {
namespace {

/// Arg 0: 0 = one call per motion (reference), 1 = all motions in one batched call.
/// Sizes as the shared Bandai set: 168 motions of up to 270 frames, a 31-frame template.
void BM_SubsequenceDtw(benchmark::State& state) {
  const int64_t B = 168, T = 270, M = 31, F = 36;
  torch::manual_seed(0);
  auto X = torch::randn({B, T, F}), Y = torch::randn({M, F});
  auto L = torch::randint(90, T + 1, {B}, torch::kLong);
  auto run = [&] {
    if (state.range(0) == 1) {
      benchmark::DoNotOptimize(subsequence_dtw(X, L, Y).first.data_ptr());
    } else {
      for (int64_t b = 0; b < B; ++b) {
        const int64_t n = L[b].item<int64_t>();
        benchmark::DoNotOptimize(subsequence_dtw(X[b].narrow(0, 0, n).unsqueeze(0), L.narrow(0, b, 1), Y).first.data_ptr());
      }
    }
  };
  run();  // warm-up: allocator pages
  for (auto _ : state) run();
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(L.sum().item<int64_t>() * state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_SubsequenceDtw)->ArgName("batched")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace motionspace
