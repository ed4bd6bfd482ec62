// Data preparation throughput: subsequence DTW of cycle extraction (Section 4.1), batched over all
// motions against a per-motion loop measured in the same run; BVH import with cache-sized fit
// batches against one batch per worker.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <filesystem>
#include <limits>

#include "motionspace/body/body_spec.h"
#include "motionspace/data/bvh_retarget.h"
#include "motionspace/data/cycle_extraction.h"
#include "shared_data.h"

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

/// The first `count` BVH files of the shared Bandai set; empty when absent.
std::vector<std::string> bandai_files(size_t count) {
  const auto folder = bench::shared_data_folder("bandai-locomotion");
  if (folder.empty()) return {};
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(folder))
    if (e.path().extension() == ".bvh") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  files.resize(std::min(files.size(), count));
  return files;
}

/// `import_bvh` of the 168 Bandai files (29 389 frames, 2 workers). Arg: frames per fit batch
/// (4096, the default, against one batch per worker, the former behaviour).
void BM_ImportBvh(benchmark::State& state) {
  const auto files = bandai_files(168);
  if (files.empty()) {
    state.SkipWithError("../shared/data/bandai-locomotion not found (set MOTIONSPACE_SHARED_DATA)");
    return;
  }
  BodyModel body = load_body("procedural");
  RetargetOptions options;
  options.frames_per_batch = state.range(0);
  int64_t frames = 0;
  for (auto _ : state) {
    auto raw = import_bvh(files, *body, options, "", 2);
    frames = 0;
    for (const auto& m : raw.motions) frames += m.num_frames();
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(frames * state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ImportBvh)->ArgName("frames_per_batch")->Arg(4096)->Arg(std::numeric_limits<int>::max())->Unit(benchmark::kSecond)->UseRealTime()->Iterations(1);

}  // namespace
}  // namespace motionspace
