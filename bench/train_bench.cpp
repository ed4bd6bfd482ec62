// Training-step and decoding throughput of the motion space (batch 32, n = 100 anchors, procedural body).
#include <benchmark/benchmark.h>
#include <torch/optim/adam.h>

#include "motionspace/body/body_spec.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/model/cvae.h"
#include "motionspace/motion/motion.h"
#include "motionspace/train/gradnorm.h"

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

Cvae make_model() {
  torch::manual_seed(0);
  Cvae m(CvaeOptions{});
  m->set_stats(MotionStats::from_data(data().theta, data().gamma, data().tau));
  return m;
}

torch::Tensor sq(const torch::Tensor& a, const torch::Tensor& b) { return (a - b).pow(2).flatten(1).sum(1).mean(); }

/// One optimisation step; phase 1 (χ loss) or phase 2 (vertex loss over all vertices); GradNorm on/off.
void BM_TrainStep(benchmark::State& state) {
  const int phase = static_cast<int>(state.range(0));
  const bool use_gradnorm = state.range(1) != 0;
  auto model = make_model();
  torch::optim::Adam opt(model->parameters(), torch::optim::AdamOptions(1e-4));
  GradNormOptions go;
  go.enabled = use_gradnorm;
  GradNorm gn(phase == 1 ? 3 : 2, go, torch::kCPU);
  const auto& d = data();
  torch::Tensor target;
  if (phase == 2) {
    torch::NoGradGuard ng;
    target = anchor_meshes(*body(), d.theta, d.gamma, d.betas);
  }
  auto step = [&] {
    auto out = model->forward(d.theta, d.gamma, d.tau, d.betas);
    auto kl = kl_divergence(out.mu, out.logvar);
    auto lt = sq(out.motion.tau, d.tau);
    torch::Tensor total;
    if (phase == 1) {
      total = gn.step({sq(out.motion.theta, d.theta), sq(out.motion.gamma, d.gamma), lt}, model->last_shared_weight()) + 0.01 * kl;
    } else {
      auto pred = anchor_meshes(*body(), out.motion.theta, out.motion.gamma, d.betas);
      total = gn.step({sq(pred, target), lt}, model->last_shared_weight()) + 0.01 * kl;
    }
    opt.zero_grad();
    total.backward();
    opt.step();
  };
  for (int w = 0; w < 2; ++w) step();  // warm-up: first touches of the allocator's pages are slow
  for (auto _ : state) step();
  state.counters["sequences/s"] = benchmark::Counter(32.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_TrainStep)->Args({1, 0})->Args({1, 1})->Args({2, 0})->Args({2, 1})->Unit(benchmark::kMillisecond)->UseRealTime();

/// z → 100 anchor meshes: decoder plus body model.
void BM_DecodeToMeshes(benchmark::State& state) {
  const int64_t B = state.range(0);
  auto model = make_model();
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
