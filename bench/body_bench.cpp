// Body model throughput: forward and forward+backward of the procedural body over batches of frames.
#include <benchmark/benchmark.h>

#include "motionspace/body/body_spec.h"
#include "motionspace/motion/rotation.h"

namespace motionspace {
namespace {

BodyModel& body() {
  static BodyModel b = load_body("procedural");
  return b;
}

struct Inputs {
  torch::Tensor betas, R, trans;
};
Inputs inputs(int64_t frames, bool grad) {
  torch::manual_seed(0);
  Inputs in;
  in.betas = torch::randn({frames, body()->num_betas()}).requires_grad_(grad);
  in.R = axis_angle_to_matrix(0.3 * torch::randn({frames, 24, 3})).requires_grad_(grad);
  in.trans = torch::randn({frames, 3}).requires_grad_(grad);
  return in;
}

void BM_BodyForward(benchmark::State& state) {
  const int64_t frames = state.range(0);
  auto in = inputs(frames, false);
  torch::NoGradGuard no_grad;
  for (auto _ : state) {
    auto out = body()->forward(in.betas, in.R, in.trans);
    benchmark::DoNotOptimize(out.vertices.data_ptr());
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(frames * state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_BodyForward)->Arg(1)->Arg(100)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_BodyForwardBackward(benchmark::State& state) {
  const int64_t frames = state.range(0);
  auto in = inputs(frames, true);
  for (auto _ : state) {
    auto out = body()->forward(in.betas, in.R, in.trans);
    out.vertices.square().sum().backward();
    benchmark::DoNotOptimize(in.R.grad().data_ptr());
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(frames * state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_BodyForwardBackward)->Arg(100)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RotationSixDToMatrix(benchmark::State& state) {
  auto d6 = torch::randn({100 * 24, 6});
  for (auto _ : state) benchmark::DoNotOptimize(rotation_6d_to_matrix(d6).data_ptr());
  state.counters["rotations/s"] = benchmark::Counter(2400.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RotationSixDToMatrix)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace
}  // namespace motionspace

