// Foot planting (`sample --plant-feet`, `decode-sequence --plant-feet`): 1 000 sampled motions of
// 100 anchors, and a 10-minute recording at 120 fps frame by frame; the root stage alone
// (`legs` = false) is the baseline measured in the same run.
#include <benchmark/benchmark.h>

#include "motionspace/body/body_spec.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/motion/foot_planting.h"

namespace motionspace {
namespace {

BodyModel& body() {
  static BodyModel b(load_body_data("procedural"));
  return b;
}

/// Arg 0: 1 = both stages (the default), 0 = the root alone.
void BM_PlantFeetSamples(benchmark::State& state) {
  static const AnchoredDataset data = [] {
    SyntheticOptions o;
    o.count = 50;
    o.seed = 3;
    return anchor_dataset(synthesize_locomotion(*body(), o), *body());
  }();
  const auto idx = torch::arange(1000, torch::kLong) % data.size();
  const DecodedMotion m{data.theta.index_select(0, idx), data.gamma.index_select(0, idx), data.tau.index_select(0, idx)};
  const auto betas = data.betas.index_select(0, idx);
  FootPlantingOptions o;
  o.legs = state.range(0) != 0;
  plant_feet(*body(), m, betas, o);  // warm: the first call pays for the feet's vertex ids and fresh pages
  for (auto _ : state) benchmark::DoNotOptimize(plant_feet(*body(), m, betas, o).gamma.data_ptr());
  state.counters["motions/s"] = benchmark::Counter(1000.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_PlantFeetSamples)->ArgName("legs")->Arg(0)->Arg(1)->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();

/// A 20-cycle walk at 120 fps tiled to 72 000 frames (10 minutes). Arg 0 as above.
void BM_PlantFeetRecording(benchmark::State& state) {
  static const RawMotion recording = [] {
    SyntheticOptions o;
    o.count = 1;
    o.seed = 3;
    o.cycles = 20;
    o.fps = 120;
    o.actions = {"walk"};
    RawMotion m = synthesize_locomotion(*body(), o).motions.at(0);
    const int64_t T = m.num_frames(), copies = (72000 + T - 1) / T;
    std::vector<torch::Tensor> poses, trans;
    auto offset = torch::zeros({3});
    for (int64_t c = 0; c < copies; ++c) {
      poses.push_back(m.poses);
      trans.push_back(m.trans + offset);
      offset = offset + (m.trans[-1] - m.trans[0]) * torch::tensor({1.f, 0.f, 1.f});
    }
    m.poses = torch::cat(poses).narrow(0, 0, 72000).contiguous();
    m.trans = torch::cat(trans).narrow(0, 0, 72000).contiguous();
    return m;
  }();
  FootPlantingOptions o;
  o.legs = state.range(0) != 0;
  o.follow_seconds = 0.2;  // as decode-sequence plants a recorded sequence
  plant_feet(*body(), recording, o);
  for (auto _ : state) benchmark::DoNotOptimize(plant_feet(*body(), recording, o).trans.data_ptr());
}
BENCHMARK(BM_PlantFeetRecording)->ArgName("legs")->Arg(0)->Arg(1)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace motionspace
