// Body model throughput: forward and forward+backward of the procedural body over batches of frames.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <filesystem>
#include <memory>

#include "motionspace/body/body_spec.h"
#include "motionspace/geometry/rotation.h"
#include "shared_data.h"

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


namespace motionspace {
namespace {

/// The MakeHuman body from MPFB2 assets ($MOTIONSPACE_SHARED_DATA/mpfb2 or shared/data/mpfb2 next
/// to the working directory or a folder above it); null when absent.
BodyModel* makehuman_body() {
  static std::unique_ptr<BodyModel> b = []() -> std::unique_ptr<BodyModel> {
    const auto folder = bench::shared_data_folder("mpfb2");
    if (folder.empty()) return nullptr;
    return std::make_unique<BodyModel>(load_body("makehuman:" + folder.string()));
  }();
  return b.get();
}

/// Forward pass of 100 frames on the MakeHuman body, against the procedural body in the same run.
/// Arg 0: 0 = procedural, 1 = MakeHuman.
void BM_BodyForwardByModel(benchmark::State& state) {
  BodyModel* mh = makehuman_body();
  if (state.range(0) == 1 && !mh) {
    state.SkipWithError("MPFB2 assets not found (set MOTIONSPACE_SHARED_DATA)");
    return;
  }
  BodyModel& b = state.range(0) == 1 ? *mh : body();
  const int64_t frames = 100;
  torch::manual_seed(0);
  auto betas = torch::randn({frames, b->num_betas()});
  auto R = axis_angle_to_matrix(0.3 * torch::randn({frames, 24, 3}));
  auto trans = torch::randn({frames, 3});
  torch::NoGradGuard no_grad;
  for (int k = 0; k < 3; ++k) b->forward(betas, R, trans);  // warm-up: allocator pages
  for (auto _ : state) benchmark::DoNotOptimize(b->forward(betas, R, trans).vertices.data_ptr());
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(frames * state.iterations()), benchmark::Counter::kIsRate);
  state.counters["vertices"] = static_cast<double>(b->num_vertices());
}
BENCHMARK(BM_BodyForwardByModel)->ArgName("makehuman")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace motionspace
