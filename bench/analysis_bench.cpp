// Plausibility of many motions (`eval plausibility`): 1 000 motions in the library's batches
// against one motion per batch, measured in the same run.
#include <benchmark/benchmark.h>

#include "motionspace/analysis/motion_quality.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/data/synthetic_locomotion.h"

namespace motionspace {
namespace {

/// Arg 0: motions per batch (`PlausibilityOptions::batch`): 1 = one at a time (reference), 64 = the default.
void BM_Plausibility(benchmark::State& state) {
  static BodyModel body(load_body_data("procedural"));
  static const AnchoredDataset data = [] {
    SyntheticOptions o;
    o.count = 50;
    o.seed = 3;
    return anchor_dataset(synthesize_locomotion(*body, o), *body);
  }();
  // 1 000 motions of 100 anchors: the 50 synthetic ones, 20 times.
  const auto idx = torch::arange(1000, torch::kLong) % data.size();
  const DecodedMotion m{data.theta.index_select(0, idx), data.gamma.index_select(0, idx), data.tau.index_select(0, idx)};
  const auto betas = data.betas.index_select(0, idx);
  PlausibilityOptions o;
  o.batch = state.range(0);
  for (auto _ : state) benchmark::DoNotOptimize(plausibility(*body, m, betas, o).playback.skating_ratio.data_ptr());
  state.counters["motions/s"] = benchmark::Counter(1000.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Plausibility)->ArgName("batch")->Arg(1)->Arg(64)->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace motionspace
