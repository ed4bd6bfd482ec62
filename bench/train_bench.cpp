// Training-step and decoding throughput of the motion space (batch 32, n = 100 anchors, procedural body).
#include <benchmark/benchmark.h>

#include "motionspace/body/body_spec.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/model/cvae.h"
#include "motionspace/model/linear.h"
#include "motionspace/motion/motion.h"
#include "motionspace/train/train_step.h"
#include "motionspace/train/trainer.h"

namespace motionspace {
namespace {

BodyModel& body() {
  static BodyModel b = load_body("procedural");
  return b;
}

const AnchoredDataset& data() {
  static AnchoredDataset d = [] {
    SyntheticOptions o;
    o.count = 32;
    return anchor_dataset(synthesize_locomotion(*body(), o), *body());
  }();
  return d;
}

Cvae make_model(const CvaeOptions& options, const MotionStats& stats) {
  torch::manual_seed(0);
  Cvae m(options);
  m->set_stats(stats);
  return m;
}

/// The trainer's own step (`TrainStep::run`, as `motionspace train` runs it) with the default
/// configuration: phase 1, or phase 2 on all vertices (arg 1 = 0) or on `spatial_vertices` rows.
void BM_TrainStep(benchmark::State& state) {
  const int phase = static_cast<int>(state.range(0));
  TrainConfig config;
  config.spatial_vertices = static_cast<int>(state.range(1));
  const auto& d = data();
  config.model.num_anchors(d.theta.size(1)).num_joints(d.theta.size(2));
  const auto stats = MotionStats::from_data(d.theta, d.gamma, d.tau, config.init_components, d.betas.narrow(1, 0, config.model.beta_dim()));
  TrainStep step(make_model(config.model, stats), *body(), config, stats, torch::kCPU);
  step.start_phase(phase);
  const MotionBatch batch{d.theta, d.gamma, d.tau, d.betas};
  for (int w = 0; w < 2; ++w) step.run(batch);  // warm-up: first touches of the allocator's pages are slow
  double gradnorm_seconds = 0;
  for (auto _ : state) {
    step.run(batch);
    gradnorm_seconds += step.last_gradnorm_seconds();
  }
  state.counters["sequences/s"] = benchmark::Counter(32.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["gradnorm_ms"] = 1000 * gradnorm_seconds / static_cast<double>(state.iterations());
}
BENCHMARK(BM_TrainStep)->ArgNames({"phase", "spatial_vertices"})->Args({1, 0})->Args({2, 0})->Args({2, 1024})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

/// One fully connected layer forward and backward (∂x where asked, ∂W, ∂b) at batch 32, as the
/// model's `linear` runs it (oneDNN, arg 2 = 1) and as at::linear does (OpenBLAS, arg 2 = 0), in
/// one run: the encoder's input layer (14 800 → 256, no ∂x), the Θ head (256 → 14 400) and the
/// linear decoder path (64 → 14 700).
void BM_Linear(benchmark::State& state) {
  const int64_t I = state.range(0), O = state.range(1);
  const bool onednn = state.range(2) != 0;
  torch::manual_seed(0);
  auto x = torch::randn({32, I}).requires_grad_(I < 1000);
  auto W = (0.01 * torch::randn({O, I})).requires_grad_(true);
  auto b = torch::zeros({O}).requires_grad_(true);
  auto dy = torch::randn({32, O});
  auto run = [&] {
    auto y = onednn ? linear(x, W, b) : at::linear(x, W, b);
    y.backward(dy);
    W.mutable_grad().reset();
    b.mutable_grad().reset();
    if (x.requires_grad()) x.mutable_grad().reset();
  };
  run();  // warm-up
  for (auto _ : state) run();
}
BENCHMARK(BM_Linear)->ArgNames({"in", "out", "onednn"})->ArgsProduct({{14800}, {256}, {0, 1}})->ArgsProduct({{256}, {14400}, {0, 1}})
    ->ArgsProduct({{64}, {14700}, {0, 1}})->Unit(benchmark::kMillisecond)->UseRealTime();

/// z → 100 anchor meshes: decoder plus body model.
void BM_DecodeToMeshes(benchmark::State& state) {
  const int64_t B = state.range(0);
  const auto& d = data();
  auto model = make_model(CvaeOptions{}, MotionStats::from_data(d.theta, d.gamma, d.tau));
  model->eval();
  torch::NoGradGuard ng;
  auto z = torch::randn({B, 64});
  auto betas = data().betas.narrow(0, 0, 1).expand({B, -1}).contiguous();
  auto run = [&] {
    auto m = model->decode(z, betas);
    auto V = anchor_meshes(*body(), m.theta, m.gamma, betas);
    benchmark::DoNotOptimize(V.data_ptr());
  };
  run();  // warm-up
  for (auto _ : state) run();
  state.counters["motions/s"] = benchmark::Counter(static_cast<double>(B * state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_DecodeToMeshes)->Arg(1)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace motionspace
