// Completion (Section 5): the Chamfer kernel with k-d tree nearest neighbours against the
// brute-force O(P·V) reference in the same run, and one whole optimisation step.
#include <benchmark/benchmark.h>

#include "motionspace/body/body_spec.h"
#include "motionspace/complete/chamfer.h"
#include "motionspace/complete/completion.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/motion/motion.h"

namespace motionspace {
namespace {

BodyModel& body() {
  static BodyModel b(load_body_data("procedural"));
  return b;
}

/// One posed mesh of the procedural body (6 140 vertices) and a scan of P points near it.
std::pair<torch::Tensor, torch::Tensor> mesh_and_scan(int64_t P) {
  torch::manual_seed(0);
  auto V = body()->shaped_vertices(torch::zeros({1, 1}))[0];
  auto scan = V.index_select(0, torch::randint(V.size(0), {P}, torch::kLong)) + 0.01 * torch::randn({P, 3});
  return {V, scan};
}

/// Arg 0: scan points P; arg 1: 0 = brute force (every pair), 1 = k-d trees. Value and gradient.
void BM_Chamfer(benchmark::State& state) {
  auto [V, scan] = mesh_and_scan(state.range(0));
  const bool tree = state.range(1) == 1;
  const PointIndex index(scan);  // built once per scan, as in completion
  auto mesh = V.clone().requires_grad_(true);
  auto run = [&] {
    auto t = tree ? chamfer(mesh, index) : chamfer_brute_force(mesh, scan);
    t.total().backward();
    mesh.mutable_grad().zero_();
  };
  run();
  for (auto _ : state) run();
  state.counters["points"] = static_cast<double>(scan.size(0) + V.size(0));
}
BENCHMARK(BM_Chamfer)->ArgNames({"P", "kdtree"})->Args({1000, 0})->Args({1000, 1})->Args({10000, 0})->Args({10000, 1})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

/// One completion step at F observed frames of P points each (a linear conditional motion space
/// fitted to 200 synthetic walks): decode, skin the F anchors, nearest neighbours, backward, and
/// the optimiser's update (an L-BFGS objective evaluation, the default).
/// Arg 0: F; arg 1: P. Reported: ms per step and the share of the call spent in nearest-neighbour search.
void BM_CompletionStep(benchmark::State& state) {
  static Cvae model = [] {
    SyntheticOptions so;
    so.count = 200;
    so.actions = {"walk"};
    auto d = anchor_dataset(synthesize_locomotion(*body(), so), *body());
    CvaeOptions o;
    o.latent_dim(64).beta_dim(8).hidden(256);
    Cvae m(o);
    m->set_stats(MotionStats::from_data(d.theta, d.gamma, d.tau, 64, d.betas.narrow(1, 0, 8)));
    m->eval();
    return m;
  }();
  const int64_t F = state.range(0), P = state.range(1);
  // Scans near the motion the optimisation starts from (decoded z = 0, shifted 2 cm), as after
  // the rigid initialisation: a k-d tree query far from its data costs much more.
  CompletionInput in;
  torch::manual_seed(0);
  torch::Tensor M;
  {
    torch::NoGradGuard ng;
    auto m = model->decode(torch::zeros({1, 64}), torch::zeros({1, 8}));
    M = anchor_meshes(*body(), m.theta, m.gamma, torch::zeros({1, 8}))[0];
  }
  for (int64_t f = 0; f < F; ++f) {
    const int64_t i = f * (100 / F) + (100 / F) - 1;
    in.frames.push_back(i);
    in.scans.push_back(M[i].index_select(0, torch::randint(M.size(1), {P}, torch::kLong)) + 0.02 + 0.005 * torch::randn({P, 3}));
  }
  CompletionOptions o;  // the defaults (L-BFGS: a step is one objective evaluation) at full density
  o.iterations = 3;
  o.restarts = 0;
  o.coarse_points = 0;
  double step = 0, share = 0;
  for (auto _ : state) {
    auto r = complete_motion(*model, *body(), in, o);
    step = r.step_seconds;
    share = r.search_seconds / r.seconds;  // of the whole call (scaling and residual evaluations included)
    state.SetIterationTime(r.step_seconds);
  }
  state.counters["search_share"] = share;
  state.counters["step_ms"] = 1000.0 * step;
}
BENCHMARK(BM_CompletionStep)->ArgNames({"F", "P"})->Args({100, 50})->Args({20, 1000})->Args({100, 1000})->Args({100, 10000})
    ->Unit(benchmark::kMillisecond)->UseManualTime()->Iterations(2);

}  // namespace
}  // namespace motionspace
