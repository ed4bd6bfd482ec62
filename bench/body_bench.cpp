// Body model throughput: forward and forward+backward of the procedural body over batches of frames.
#include <benchmark/benchmark.h>

#include "motionspace/body/body_spec.h"
#include "motionspace/body/lbs.h"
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

namespace motionspace {
namespace {

/// Forward kinematics with one torch::matmul (bmm) per joint: the reference `rigid_transform`
/// is measured against (the implementation before the broadcast products).
torch::Tensor chain_with_bmm(const torch::Tensor& R, const torch::Tensor& J, const std::vector<int64_t>& parents) {
  const int64_t B = R.size(0), NJ = R.size(1);
  std::vector<int64_t> par(parents.begin(), parents.end());
  par[0] = 0;
  auto rel = J - J.index_select(1, torch::tensor(par)) * (torch::arange(NJ) > 0).view({1, NJ, 1});
  auto top = torch::cat({R, rel.unsqueeze(-1)}, -1);
  auto bottom = torch::tensor({0.f, 0.f, 0.f, 1.f}).view({1, 1, 1, 4}).expand({B, NJ, 1, 4});
  auto local = torch::cat({top, bottom}, -2);
  std::vector<torch::Tensor> chain(static_cast<size_t>(NJ));
  chain[0] = local.select(1, 0);
  for (int64_t j = 1; j < NJ; ++j) chain[static_cast<size_t>(j)] = torch::matmul(chain[static_cast<size_t>(parents[static_cast<size_t>(j)])], local.select(1, j));
  return torch::stack(chain, 1).index({torch::indexing::Slice(), torch::indexing::Slice(), torch::indexing::Slice(0, 3), 3});
}

/// Forward+backward of the joint chain for many frames (the retargeting fit's inner loop).
/// Arg 0: 0 = reference bmm chain, 1 = library rigid_transform.
void BM_JointChainForwardBackward(benchmark::State& state) {
  const int64_t frames = state.range(1);
  torch::manual_seed(0);
  auto R = axis_angle_to_matrix(0.3 * torch::randn({frames, 24, 3})).requires_grad_(true);
  auto J = body()->rest_joints(torch::zeros({1, body()->num_betas()})).expand({frames, 24, 3}).contiguous();
  const auto& parents = body()->parents();
  auto run = [&] {
    auto p = state.range(0) == 0 ? chain_with_bmm(R, J, parents) : rigid_transform(R, J, parents).posed_joints;
    p.square().sum().backward();
  };
  for (int k = 0; k < 3; ++k) run();  // warm-up: allocator pages
  for (auto _ : state) {
    run();
    benchmark::DoNotOptimize(R.grad().data_ptr());
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(frames * state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_JointChainForwardBackward)->ArgNames({"impl", "frames"})->Args({0, 6000})->Args({1, 6000})->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace motionspace
