#include "motionspace/complete/completion_benchmark.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>
#include <stdexcept>

#include "motionspace/complete/chamfer.h"
#include "motionspace/complete/scan_simulation.h"
#include "motionspace/motion/motion.h"

namespace motionspace {
namespace {

/// A seed for one (motion, anchor, kind) draw, so that a scan is the same in every cell it
/// appears in (the f = 20 scans are those of f = 100 at the same anchors).
uint64_t draw_seed(uint64_t seed, int64_t motion, int64_t anchor, int64_t kind) {
  uint64_t h = seed * 0x9E3779B97F4A7C15ull + 0x632BE59BD9B4E019ull;
  for (uint64_t v : {static_cast<uint64_t>(motion), static_cast<uint64_t>(anchor), static_cast<uint64_t>(kind)}) {
    h ^= v + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
  }
  return h;
}

/// Mean over anchors of the symmetric Chamfer distance (mm). [A,V,3] both.
double mean_chamfer_mm(const torch::Tensor& completed, const torch::Tensor& truth) {
  double sum = 0;
  for (int64_t i = 0; i < truth.size(0); ++i) sum += chamfer_distance_m(completed[i].to(truth.device()), truth[i]);
  return 1000.0 * sum / static_cast<double>(truth.size(0));
}

/// Mean over anchors and vertices of ‖completed − truth‖ (mm): the meshes are in correspondence. [A,V,3] both.
double mean_vertex_distance_mm(const torch::Tensor& completed, const torch::Tensor& truth) {
  return 1000.0 * (completed.to(truth.device()) - truth).norm(2, -1).mean().item<double>();
}

BenchmarkTrial score(const torch::Tensor& completed, const torch::Tensor& truth, double seconds) {
  return {mean_chamfer_mm(completed, truth), mean_vertex_distance_mm(completed, truth), seconds};
}

/// The cell's means and sample standard deviations over its trials.
void summarise(BenchmarkCell& cell) {
  std::vector<double> chamfer, v2v;
  double seconds = 0;
  for (const auto& t : cell.trials) chamfer.push_back(t.chamfer_mm), v2v.push_back(t.v2v_mm), seconds += t.seconds;
  auto mean_std = [](const std::vector<double>& x) {
    auto v = torch::tensor(x, torch::kDouble);
    return std::pair{v.mean().item<double>(), v.numel() > 1 ? v.std().item<double>() : 0.0};
  };
  std::tie(cell.chamfer_mm, cell.chamfer_std_mm) = mean_std(chamfer);
  std::tie(cell.v2v_mm, cell.v2v_std_mm) = mean_std(v2v);
  cell.seconds = seconds / static_cast<double>(cell.trials.size());
}

/// The space's reconstruction of the ground truth, D(E(χ), β) with β as the completion fits it
/// (its first k components), posed at the anchors. [N,V,3]
torch::Tensor oracle_meshes(BodyModelImpl& body, const BenchmarkMethod& method, const BenchmarkMotion& motion) {
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  const int64_t k = std::min({method.decoder.beta_dim, body.num_betas(), motion.betas.size(0)});  // the decoder and body pad
  auto betas = motion.betas.narrow(0, 0, k).unsqueeze(0).to(dev, torch::kFloat);
  auto chi = DecodedMotion{motion.theta.unsqueeze(0), motion.gamma.unsqueeze(0), motion.tau.unsqueeze(0)};
  auto m = method.decoder.decode(method.decoder.encode(chi, motion.betas.unsqueeze(0).to(dev)).reshape({1, -1}).to(dev), betas);
  return anchor_meshes(body, m.theta, m.gamma, betas)[0];
}

/// One completion of `motion` at (p, f) by `method`, scored.
BenchmarkTrial run_trial(BodyModelImpl& body, const BenchmarkMethod& method, const BenchmarkMotion& motion, int64_t points, int64_t frames,
                         const torch::Tensor& marker_vertices, const CompletionBenchmarkOptions& o) {
  auto in = benchmark_input(body, motion, points, frames, marker_vertices, o);
  if (method.is_static()) {  // from the scans only, as [44] in Table 1
    in.markers = in.marker_observed = in.marker_vertices = torch::Tensor();
    in.times.clear();
    auto s = fit_static_frames(body, in, o.static_fit);
    return score(s.vertices, motion.vertices, s.seconds);
  }
  in.candidates = method.candidates;
  in.initial_betas = method.initial_betas;
  auto c = complete_motion(method.decoder, body, in, o.completion);
  return score(c.vertices, motion.vertices, c.seconds);
}

std::string cell_text(const BenchmarkCell* c, double BenchmarkCell::*mean, double BenchmarkCell::*std) {
  if (!c) return "N.A.";
  return std ? fmt::format("{:.1f} ± {:.1f}", c->*mean, c->*std) : fmt::format("{:.1f}", c->*mean);
}

}  // namespace

void CompletionBenchmarkOptions::validate(int64_t N) const {
  if (points.empty() || frames.empty()) throw std::invalid_argument("completion benchmark: give at least one point count and one frame count");
  for (auto p : points)
    if (p < 0) throw std::invalid_argument(fmt::format("completion benchmark: points per scan must be >= 0, got {}", p));
  for (auto f : frames)
    if (f < 1 || f > N || N % f != 0)
      throw std::invalid_argument(fmt::format("completion benchmark: frame count {} must divide the {} anchors", f, N));
  if (markers < 0) throw std::invalid_argument("completion benchmark: markers must be >= 0");
  if (!(noise_std >= 0) || !std::isfinite(noise_std)) throw std::invalid_argument("completion benchmark: noise must be finite and >= 0");
  if (motions < 1) throw std::invalid_argument("completion benchmark: motions must be >= 1");
  if (markers == 0 && !timestamps && *std::min_element(points.begin(), points.end()) == 0)
    throw std::invalid_argument("completion benchmark: p = 0 with no markers and no timestamps observes nothing");
  completion.validate();
  static_fit.validate();
}

std::vector<std::pair<int64_t, int64_t>> CompletionBenchmarkOptions::cells() const {
  std::vector<std::pair<int64_t, int64_t>> out;
  auto ps = points, fs = frames;
  std::sort(ps.begin(), ps.end());
  ps.erase(std::unique(ps.begin(), ps.end()), ps.end());
  std::sort(fs.begin(), fs.end());
  fs.erase(std::unique(fs.begin(), fs.end()), fs.end());
  if (grid) {
    for (auto p : ps)
      for (auto f : fs) out.emplace_back(p, f);
    return out;
  }
  for (auto p : ps) out.emplace_back(p, fs.back());  // spatial completion at the most frames
  for (auto f : fs)
    if (f != fs.back()) out.emplace_back(ps.back(), f);  // temporal completion at the densest scans
  return out;
}

std::vector<BenchmarkMotion> benchmark_motions(BodyModelImpl& body, const AnchoredDataset& data, const CompletionBenchmarkOptions& o) {
  TORCH_CHECK(data.size() > 0, "benchmark_motions: no motions");
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  const int64_t S = data.size(), count = std::min<int64_t>(o.motions, S);
  std::vector<BenchmarkMotion> out;
  for (int64_t m = 0; m < count; ++m) {
    BenchmarkMotion b;
    b.index = (m * S) / count;  // evenly spread
    b.label = data.labels.empty() ? "" : data.labels[static_cast<size_t>(b.index)];
    b.betas = data.betas[b.index].to(torch::kFloat);
    b.theta = data.theta[b.index].to(dev);
    b.gamma = data.gamma[b.index].to(dev);
    b.vertices = anchor_meshes(body, b.theta.unsqueeze(0), b.gamma.unsqueeze(0), b.betas.unsqueeze(0).to(dev))[0];  // [N,V,3]
    b.tau = data.tau[b.index].to(dev);
    out.push_back(std::move(b));
  }
  return out;
}

torch::Tensor benchmark_marker_vertices(BodyModelImpl& body, int64_t count) {
  if (count <= 0) return {};
  torch::NoGradGuard ng;
  return spread_vertices(body.shaped_vertices(torch::zeros({1, 1}, torch::TensorOptions().device(body.device())))[0], count);
}

CompletionInput benchmark_input(BodyModelImpl& body, const BenchmarkMotion& motion, int64_t points, int64_t frames,
                                const torch::Tensor& marker_vertices, const CompletionBenchmarkOptions& o) {
  torch::NoGradGuard no_grad;
  const int64_t N = motion.vertices.size(0), step = N / frames;
  CompletionInput in;
  for (int64_t j = 1; j <= frames; ++j) in.frames.push_back(j * step - 1);  // I_f, 1-based {step, 2·step, …, N}
  if (points > 0)
    for (auto i : in.frames)
      in.scans.push_back(sample_surface(motion.vertices[i], body.faces(), points, o.noise_std, draw_seed(o.seed, motion.index, i, points)));
  if (marker_vertices.defined() && marker_vertices.numel() > 0) {
    auto I = torch::tensor(in.frames, torch::kLong).to(motion.vertices.device());
    auto truth = motion.vertices.index_select(0, I).index_select(1, marker_vertices.to(motion.vertices.device()));  // [F,K,3]
    // Noise drawn per anchor so that a marker's noise does not depend on f.
    std::vector<torch::Tensor> noise;
    for (auto i : in.frames) {
      auto g = at::detail::createCPUGenerator(draw_seed(o.seed, motion.index, i, -1));
      noise.push_back(torch::randn({marker_vertices.numel(), 3}, g));
    }
    in.markers = truth + o.noise_std * torch::stack(noise).to(truth.device());
    in.marker_vertices = marker_vertices.to(torch::kCPU);
  }
  if (o.timestamps) {
    auto tau = motion.tau.to(torch::kCPU, torch::kDouble);
    for (auto i : in.frames) in.times.push_back(tau[i].item<double>());
  }
  return in;
}

std::string trial_key(const std::string& method, int64_t points, int64_t frames, int64_t motion) {
  return fmt::format("{}|p={}|f={}|motion={}", method, points, frames, motion);
}

CompletionBenchmarkResult run_completion_benchmark(BodyModelImpl& body, const std::vector<BenchmarkMethod>& methods,
                                                   const std::vector<BenchmarkMotion>& motions, const CompletionBenchmarkOptions& o,
                                                   const std::map<std::string, BenchmarkTrial>& done,
                                                   const std::function<void(const std::string&, const BenchmarkTrial&)>& on_trial) {
  TORCH_CHECK(!methods.empty() && !motions.empty(), "run_completion_benchmark: no methods or no motions");
  const int64_t N = motions[0].vertices.size(0);
  o.validate(N);
  std::set<std::string> names;
  for (const auto& m : methods)
    if (!names.insert(m.name).second) throw std::invalid_argument("completion benchmark: two methods named '" + m.name + "'");
  // 1. Fixed marker vertices, spread over the rest body.
  const auto vids = benchmark_marker_vertices(body, o.markers);
  CompletionBenchmarkResult r;
  r.num_anchors = N;
  for (const auto& m : methods) r.methods.push_back(m.name);
  // 2. Every method × cell × motion, reusing finished trials.
  for (const auto& [p, f] : o.cells()) {
    for (const auto& method : methods) {
      if (!method.applies(p, f, N)) continue;
      BenchmarkCell cell{method.name, p, f, {}};
      for (const auto& motion : motions) {
        const auto key = trial_key(method.name, p, f, motion.index);
        if (auto it = done.find(key); it != done.end()) {
          cell.trials.push_back(it->second);
          continue;
        }
        cell.trials.push_back(run_trial(body, method, motion, p, f, vids, o));
        if (on_trial) on_trial(key, cell.trials.back());
      }
      summarise(cell);
      r.cells.push_back(std::move(cell));
    }
  }
  // 3. The oracles: each space's own reconstruction of the ground truth, the same in every cell.
  for (const auto& method : methods) {
    if (method.is_static() || !method.decoder.encode) continue;
    const auto name = oracle_name(method.name);
    r.methods.push_back(name);
    std::vector<BenchmarkTrial> trials;
    for (const auto& motion : motions) {
      const auto start = std::chrono::steady_clock::now();
      auto meshes = oracle_meshes(body, method, motion);
      trials.push_back(score(meshes, motion.vertices, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()));
    }
    for (const auto& [p, f] : o.cells()) {
      BenchmarkCell cell{name, p, f, trials};
      summarise(cell);
      r.cells.push_back(std::move(cell));
    }
  }
  return r;
}

namespace {

/// One metric's table: Table 1's layout when the cells are its two sweeps, else one p × f block per method.
std::string metric_table(const CompletionBenchmarkResult& r, const std::string& title, double BenchmarkCell::*mean,
                         double BenchmarkCell::*std) {
  auto find = [&](const std::string& m, int64_t p, int64_t f) -> const BenchmarkCell* {
    for (const auto& c : r.cells)
      if (c.method == m && c.points == p && c.frames == f) return &c;
    return nullptr;
  };
  std::set<int64_t> ps, fs;
  for (const auto& c : r.cells) ps.insert(c.points), fs.insert(c.frames);
  const int64_t fmax = *fs.rbegin(), pmax = *ps.rbegin();
  bool sweeps = true;
  for (const auto& c : r.cells) sweeps = sweeps && (c.frames == fmax || c.points == pmax);
  const std::string spread = std ? ", mean ± std over motions" : ", mean over motions";
  std::string s = "### " + title + "\n\n";
  if (sweeps) {
    s += "| method |";
    for (auto p : ps) s += fmt::format(" p = {} |", p);
    for (auto f : fs) s += fmt::format(" f = {} |", f);
    s += "\n|---|";
    for (size_t q = 0; q < ps.size() + fs.size(); ++q) s += "---|";
    s += "\n";
    for (const auto& m : r.methods) {
      s += "| " + m + " |";
      for (auto p : ps) s += " " + cell_text(find(m, p, fmax), mean, std) + " |";
      for (auto f : fs) s += " " + cell_text(find(m, pmax, f), mean, std) + " |";
      s += "\n";
    }
    return s + fmt::format("\n{}{}; p columns at f = {}, f columns at p = {}.\n", title, spread, fmax, pmax);
  }
  for (const auto& m : r.methods) {
    s += "\n" + m + "\n\n| p \\ f |";
    for (auto f : fs) s += fmt::format(" {} |", f);
    s += "\n|---|";
    for (size_t q = 0; q < fs.size(); ++q) s += "---|";
    s += "\n";
    for (auto p : ps) {
      s += fmt::format("| {} |", p);
      for (auto f : fs) s += " " + cell_text(find(m, p, f), mean, std) + " |";
      s += "\n";
    }
  }
  return s + "\n" + title + spread + ".\n";
}

}  // namespace

std::string CompletionBenchmarkResult::table() const {
  return metric_table(*this, "Chamfer distance (mm)", &BenchmarkCell::chamfer_mm, &BenchmarkCell::chamfer_std_mm) + "\n" +
         metric_table(*this, "Per-vertex error (mm)", &BenchmarkCell::v2v_mm, &BenchmarkCell::v2v_std_mm) + "\n" +
         metric_table(*this, "Seconds per trial", &BenchmarkCell::seconds, nullptr);
}

std::string CompletionBenchmarkResult::brief_report() const {
  double seconds = 0;
  for (const auto& c : cells) seconds += c.seconds * static_cast<double>(c.trials.size());
  return fmt::format("completion benchmark: {} methods, {} cells, {} anchors, {:.0f} s of completion\n", methods.size(), cells.size(), num_anchors,
                     seconds) +
         table();
}

}  // namespace motionspace
