// Completion (Section 5): the Chamfer kernel with grid / k-d tree nearest neighbours against the
// brute-force O(P·V) reference in the same run, and one whole optimisation step.
#include <benchmark/benchmark.h>

#include <chrono>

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

/// Arg 0: scan points P; arg 1: 0 = brute force (every pair), 1 = PointIndex (grid + tree). Value and gradient.
void BM_Chamfer(benchmark::State& state) {
  auto [V, scan] = mesh_and_scan(state.range(0));
  const bool tree = state.range(1) == 1;
  const PointIndex index(scan);  // built once per scan, as in completion
  auto mesh = V.clone().requires_grad_(true);
  double search_seconds = 0;
  auto run = [&] {
    auto t = tree ? chamfer(mesh, index) : chamfer_brute_force(mesh, scan);
    search_seconds += t.search_seconds;
    t.total().backward();
    mesh.mutable_grad().zero_();
  };
  run();
  search_seconds = 0;
  for (auto _ : state) run();
  state.counters["points"] = static_cast<double>(scan.size(0) + V.size(0));
  if (tree) state.counters["search_ms"] = benchmark::Counter(1e3 * search_seconds / static_cast<double>(state.iterations()));
}
BENCHMARK(BM_Chamfer)->ArgNames({"P", "index"})->Args({1000, 0})->Args({1000, 1})->Args({10000, 0})->Args({10000, 1})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

/// The completion's dense term as it runs: `chamfer_frames` of F meshes against F scans of P
/// points (frames in parallel over threads), value and gradient. Time is per frame.
/// Arg 2: the scans' offset from the meshes in mm (20: early in an optimisation; 0: converged,
/// the points 1 cm around the surface).
void BM_ChamferFrames(benchmark::State& state) {
  const int64_t F = state.range(0), P = state.range(1);
  const double offset_m = 1e-3 * static_cast<double>(state.range(2));
  std::vector<torch::Tensor> meshes;
  std::vector<PointIndex> scans;
  for (int64_t f = 0; f < F; ++f) {
    auto [V, scan] = mesh_and_scan(P);
    const auto shift = 0.003 * static_cast<double>(f);  // each frame its own mesh
    meshes.push_back(V + shift);
    scans.emplace_back(scan + shift + offset_m);
  }
  auto mesh = torch::stack(meshes).requires_grad_(true);  // [F,V,3]
  double search_seconds = 0;
  auto run = [&] {
    chamfer_frames(mesh, scans, &search_seconds).sum().backward();
    mesh.mutable_grad().zero_();
  };
  run();
  search_seconds = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    run();
    state.SetIterationTime(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / static_cast<double>(F));
  }
  state.counters["search_ms"] = 1e3 * search_seconds / static_cast<double>(state.iterations() * F);
}
BENCHMARK(BM_ChamferFrames)->ArgNames({"F", "P", "offset_mm"})->Args({10, 1000, 0})->Args({10, 10000, 0})->Args({10, 10000, 20})->Unit(benchmark::kMillisecond)->UseManualTime();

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
