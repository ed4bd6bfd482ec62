#include "motionspace/data/cycle_extraction.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <limits>
#include <stdexcept>
#include <vector>

#include "motionspace/body/body_model.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"

namespace motionspace {
namespace {
constexpr int64_t kFeatureJoints[] = {1, 2, 4, 5};  // left_hip, right_hip, left_knee, right_knee
const double kInf = std::numeric_limits<double>::infinity();
// Forward walking alone misses backward walks (the hip cycle runs the other way) and short runs and
// dashes (knee flexion twice a walk's); sideways walks match the walk templates already.
constexpr const char* kDefaultTemplateActions[] = {"walk", "walk_backward", "run"};
constexpr int64_t kDirectEuclideanDistance = 2;  // cdist's compute_mode "donot_use_mm_for_euclid_dist"
constexpr int64_t kCostTermsPerTask = 1 << 19;    // (frame, template frame, feature) terms per parallel task
constexpr int64_t kFootFramesPerChunk = 2048;     // frames skinned at once by foot_heights (a few MB of foot vertices)

/// Motion frame t ↦ the frame one or two steps earlier, inf where that would cross a gap or the start.
/// @param[in] D [B,T] @param[in] blocked [B,T] bool @param[in] k shift
torch::Tensor shifted(const torch::Tensor& D, const torch::Tensor& blocked, int64_t k) {
  const int64_t T = D.size(1);
  auto pad = torch::full({D.size(0), std::min(k, T)}, kInf, D.options());
  auto s = k >= T ? pad : torch::cat({pad, D.narrow(1, 0, T - k)}, 1);
  return blocked.defined() ? s.masked_fill(blocked, kInf) : s;
}
torch::Tensor shifted_index(const torch::Tensor& S, int64_t k) {
  const int64_t T = S.size(1);
  auto pad = torch::zeros({S.size(0), std::min(k, T)}, S.options());
  return k >= T ? pad : torch::cat({pad, S.narrow(1, 0, T - k)}, 1);
}

/// Rows [begin, end) of the local costs: c[m·R + i] = ‖x_i − y_m‖ for R = rows of x. Compiled for
/// AVX-512 and AVX2 besides the baseline; vectorised over template frames m, each sum in feature order.
/// @param[in] x [R,F] @param[in] y_t [F,M] (the template transposed) @param[out] c [M,R]
__attribute__((target_clones("avx512f", "avx2", "default"))) void local_cost_rows(const double* x, const double* y_t, double* c, int64_t R,
                                                                                   int64_t F, int64_t M, int64_t begin, int64_t end) {
  std::vector<double> sum(static_cast<size_t>(M));
  for (int64_t i = begin; i < end; ++i) {
    std::fill(sum.begin(), sum.end(), 0.0);
    for (int64_t f = 0; f < F; ++f) {
      const double xf = x[i * F + f];
      const double* yf = y_t + f * M;
      for (int64_t m = 0; m < M; ++m) sum[m] += (xf - yf[m]) * (xf - yf[m]);
    }
    for (int64_t m = 0; m < M; ++m) c[m * R + i] = std::sqrt(sum[m]);
  }
}

/// Local DTW costs: the Euclidean distance of every template frame to every motion frame.
/// On the CPU the difference form (exact, where ‖x‖² + ‖y‖² − 2x·y loses digits to cancellation) in
/// one parallel loop whose grain keeps one motion of a few hundred frames on one thread: a parallel
/// region for that little work costs more on two threads than it saves (ATen's cdist opens one).
/// @param[in] X [B,T,F] double @param[in] Y [M,F] double, same device @return C [M,B,T]
torch::Tensor local_costs(const torch::Tensor& X, const torch::Tensor& Y) {
  const int64_t B = X.size(0), T = X.size(1), F = X.size(2), M = Y.size(0);
  if (!X.device().is_cpu()) {
    return torch::cdist(X, Y.unsqueeze(0).expand({B, M, F}).contiguous(), 2.0, kDirectEuclideanDistance).permute({2, 0, 1}).contiguous();
  }
  const auto x = X.contiguous(), y_t = Y.t().contiguous();
  auto C = torch::empty({M, B, T}, X.options());
  const int64_t R = B * T;
  const double *x_data = x.data_ptr<double>(), *y_t_data = y_t.data_ptr<double>();
  double* c_data = C.data_ptr<double>();
  at::parallel_for(0, R, std::max<int64_t>(1, kCostTermsPerTask / std::max<int64_t>(1, M * F)),
                   [&](int64_t begin, int64_t end) { local_cost_rows(x_data, y_t_data, c_data, R, F, M, begin, end); });
  return C;
}
}  // namespace

double heading_change_deg(const torch::Tensor& poses, int64_t start, int64_t end) {
  TORCH_CHECK(poses.dim() >= 2 && start >= 0 && end >= start && end < poses.size(0), "heading_change_deg: expected poses [T,…] and 0 <= start <= end < T, got ",
              poses.sizes(), ", ", start, ", ", end);
  auto root = poses.narrow(0, start, end - start + 1).reshape({end - start + 1, -1}).narrow(1, 0, 3).to(torch::kCPU, torch::kDouble);
  auto forward = axis_angle_to_matrix(root).select(2, 2);                            // [T,3] = R·(0,0,1)
  auto yaw = torch::atan2(forward.select(1, 0), forward.select(1, 2));               // [T]
  if (yaw.size(0) < 2) return 0.0;
  auto step = yaw.narrow(0, 1, yaw.size(0) - 1) - yaw.narrow(0, 0, yaw.size(0) - 1);
  step = torch::remainder(step + M_PI, 2 * M_PI) - M_PI;                              // unwrap
  return step.sum().item<double>() * 180.0 / M_PI;
}

torch::Tensor foot_heights(const RawMotion& motion, BodyModelImpl& body) {
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  const int64_t T = motion.num_frames();
  const auto left = foot_vertex_ids(body, FootSide::kLeft), right = foot_vertex_ids(body, FootSide::kRight);
  const auto ids = torch::cat({left, right});
  auto betas = motion.betas.to(dev, torch::kFloat).reshape({1, -1});
  betas = betas.narrow(1, 0, std::min<int64_t>(betas.size(1), body.num_betas()));
  auto poses = motion.poses.reshape({T, -1, 3}), trans = motion.trans;
  std::vector<torch::Tensor> lowest;  // [t,2] per chunk: each foot's lowest vertex
  for (int64_t t0 = 0; t0 < T; t0 += kFootFramesPerChunk) {
    const int64_t n = std::min(kFootFramesPerChunk, T - t0);
    auto rotations = axis_angle_to_matrix(poses.narrow(0, t0, n).to(dev, torch::kFloat)).unsqueeze(0);  // [1,n,J,3,3]
    auto v = body.forward_sequences(betas, rotations, trans.narrow(0, t0, n).to(dev, torch::kFloat).unsqueeze(0), ids).vertices[0];
    auto y = v.select(2, 1);                                                                              // [n,K]
    lowest.push_back(torch::stack({std::get<0>(y.narrow(1, 0, left.size(0)).min(1)), std::get<0>(y.narrow(1, left.size(0), right.size(0)).min(1))}, 1));
  }
  auto heights = torch::cat(lowest).to(torch::kCPU, torch::kDouble);  // [T,2]
  return heights - torch::quantile(std::get<0>(heights.min(1)), 0.05);
}

CycleMotion describe_cycle(const RawMotion& motion, const torch::Tensor& feet, int64_t start, int64_t end, double flight_clearance) {
  TORCH_CHECK(start >= 0 && end > start && end < motion.num_frames() && feet.size(0) == motion.num_frames(),
              "describe_cycle: expected 0 <= start < end < T and feet [T,2], got ", start, ", ", end, ", ", feet.sizes());
  CycleMotion c;
  const int64_t T = end - start + 1;
  auto root = motion.poses.narrow(0, start, T).reshape({T, -1}).narrow(1, 0, 3).to(torch::kCPU, torch::kDouble);
  auto R = axis_angle_to_matrix(root);                                                        // [T,3,3]
  auto forward = R.select(2, 2).mean(0);                                                      // mean facing
  const double fx = forward[0].item<double>(), fz = forward[2].item<double>(), norm = std::hypot(fx, fz);
  auto trans = motion.trans.to(torch::kCPU, torch::kDouble);
  const double dx = (trans[end][0] - trans[start][0]).item<double>(), dz = (trans[end][2] - trans[start][2]).item<double>();
  const double duration = static_cast<double>(end - start) / motion.fps;
  c.speed = std::hypot(dx, dz) / duration;
  if (norm > 0) {
    const double ahead = (dx * fx + dz * fz) / norm, left = (dx * fz - dz * fx) / norm;  // left = up × forward
    c.direction_deg = std::atan2(left, ahead) * 180.0 / M_PI;
  }
  c.heading_change_deg = heading_change_deg(motion.poses, start, end);
  auto cycle_feet = feet.narrow(0, start, T);
  c.flight_fraction = (std::get<0>(cycle_feet.min(1)) > flight_clearance).to(torch::kDouble).mean().item<double>();
  c.double_support = (std::get<0>(cycle_feet.max(1)) <= flight_clearance).to(torch::kDouble).mean().item<double>();
  return c;
}

std::string label_by_motion(const CycleMotion& c, const CycleExtractionOptions& o) {
  std::string label = c.flight_fraction < o.run_flight_fraction ? "walk" : c.speed >= o.dash_speed ? "dash" : "run";
  const double a = std::abs(c.direction_deg);
  if (c.speed < o.in_place_speed) label += "-in-place";
  else if (a > 135.0) label += "-backward";
  else if (a >= 45.0) label += c.direction_deg > 0 ? "-sideways-left" : "-sideways-right";
  if (std::abs(c.heading_change_deg) >= o.turn_threshold_deg) label += c.heading_change_deg > 0 ? "-turn-left" : "-turn-right";
  return label;
}

std::vector<CycleTemplate> default_cycle_templates(BodyModelImpl& body, double fps) {
  std::vector<CycleTemplate> all;
  for (const char* action : kDefaultTemplateActions)
    for (auto& t : synthetic_cycle_templates(body, action, fps)) {
      t.name = std::string(action) + "/" + t.name;
      all.push_back(std::move(t));
    }
  return all;
}

std::vector<CycleTemplate> synthetic_cycle_templates(BodyModelImpl& body, const std::string& action, double fps) {
  SyntheticOptions o;
  o.count = 1;
  o.seed = 11;
  o.fps = fps;
  o.cycles = 2;
  o.actions = {action};
  o.beta_std = 0.0;
  o.phase_jitter = 0.0;
  o.time_warp = 0.0;
  torch::NoGradGuard no_grad;
  RawMotion walk = synthesize_locomotion(body, o).motions[0];
  walk.poses = walk.poses.to(torch::kCPU);
  walk.trans = walk.trans.to(torch::kCPU);
  walk.betas = walk.betas.to(torch::kCPU);
  const int64_t cycle = (walk.num_frames() - 1) / 2;  // frames per cycle; phase 0 = left heel strike
  auto cut = [&](int64_t start, const std::string& name) {
    CycleTemplate t;
    t.name = name;
    t.motion = walk;
    t.motion.poses = walk.poses.narrow(0, start, cycle + 1).clone();
    t.motion.trans = walk.trans.narrow(0, start, cycle + 1).clone();
    t.motion.source = "synthetic " + action + " (" + name + " foot first)";
    t.motion.source_start = start;
    t.motion.source_end = start + cycle;
    return t;
  };
  return {cut(0, "left"), cut(cycle / 2, "right")};
}

torch::Tensor cycle_features(const torch::Tensor& poses) {
  TORCH_CHECK(poses.dim() == 3 && poses.size(1) >= 6 && poses.size(2) == 3, "cycle_features: expected poses [T,J,3] with J >= 6, got ", poses.sizes());
  auto ids = torch::tensor(std::vector<int64_t>(std::begin(kFeatureJoints), std::end(kFeatureJoints)), torch::TensorOptions().dtype(torch::kLong).device(poses.device()));
  auto R = axis_angle_to_matrix(poses.index_select(1, ids).to(torch::kFloat));  // [T,4,3,3]
  return R.reshape({poses.size(0), 36});
}

std::pair<torch::Tensor, torch::Tensor> subsequence_dtw(const torch::Tensor& X, const torch::Tensor& lengths, const torch::Tensor& Y,
                                                        const torch::Tensor& gaps) {
  TORCH_CHECK(X.dim() == 3 && Y.dim() == 2 && X.size(2) == Y.size(1) && lengths.dim() == 1 && lengths.size(0) == X.size(0),
              "subsequence_dtw: expected X [B,T,F], lengths [B], Y [M,F], got ", X.sizes(), ", ", lengths.sizes(), ", ", Y.sizes());
  const int64_t B = X.size(0), T = X.size(1), M = Y.size(0);
  TORCH_CHECK(M >= 2, "subsequence_dtw: the template needs at least 2 frames, got ", M);
  auto Xd = X.to(torch::kDouble), Yd = Y.to(torch::kDouble).to(X.device());
  // 1. Local costs C [M,B,T]: distance of template frame m to motion frame t; inf on padding.
  auto C = local_costs(Xd, Yd);
  auto valid = torch::arange(T, lengths.options()).unsqueeze(0) < lengths.to(X.device()).unsqueeze(1);  // [B,T]
  C.masked_fill_(~valid.unsqueeze(0), kInf);
  // 2. Which steps are blocked: j−1 → j crosses a gap at j; j−2 → j also one at j−1.
  torch::Tensor block1, block2;
  if (gaps.defined()) {
    TORCH_CHECK(gaps.sizes() == torch::IntArrayRef({B, T}), "subsequence_dtw: expected gaps [B,T], got ", gaps.sizes());
    block1 = gaps.to(X.device()).to(torch::kBool);
    block2 = block1 | shifted_index(block1.to(torch::kLong), 1).to(torch::kBool);
  }
  // 3. Recursion over template frames, all motions and end frames at once. Steps (Δm, Δt):
  //    (1,1): D[m−1,t−1] + C[m,t]; (1,2): D[m−1,t−2] + C[m,t]; (2,1): D[m−2,t−1] + C[m−1,t] + C[m,t].
  auto start = torch::arange(T, torch::TensorOptions().dtype(torch::kLong).device(X.device())).unsqueeze(0).expand({B, T}).contiguous();
  torch::Tensor D_prev2, S_prev2, D_prev = C[0], S_prev = start;  // free start anywhere
  for (int64_t m = 1; m < M; ++m) {
    std::vector<torch::Tensor> cand = {shifted(D_prev, block1, 1) + C[m], shifted(D_prev, block2, 2) + C[m]};
    std::vector<torch::Tensor> cand_start = {shifted_index(S_prev, 1), shifted_index(S_prev, 2)};
    if (m >= 2) {
      cand.push_back(shifted(D_prev2, block1, 1) + C[m - 1] + C[m]);
      cand_start.push_back(shifted_index(S_prev2, 1));
    }
    // The cheapest step and its start, ties to the first candidate as min(0) breaks them. Element-
    // wise: ATen's min over a dimension opens a parallel region even for one motion's few hundred
    // elements, which made the per-motion calls slower on two threads than on one.
    auto D = cand[0], S = cand_start[0];  // [B,T]
    for (size_t k = 1; k < cand.size(); ++k) {
      const auto cheaper = cand[k] < D;
      D = torch::where(cheaper, cand[k], D);
      S = torch::where(cheaper, cand_start[k], S);
    }
    D_prev2 = D_prev;
    S_prev2 = S_prev;
    D_prev = D;
    S_prev = S;
  }
  return {D_prev / static_cast<double>(M), S_prev};
}

void CycleExtractionOptions::validate() const {
  auto fail = [](const std::string& m) { throw std::invalid_argument("cycles: " + m); };
  if (!(threshold > 0)) fail("threshold must be positive");
  if (!(min_duration >= 0) || !(max_duration > min_duration)) fail("need 0 <= min_duration < max_duration");
  if (!(analysis_fps > 0) || !std::isfinite(analysis_fps)) fail("analysis_fps must be positive");
  if (!(gap_speed > 0) || !(gap_rotation > 0)) fail("gap thresholds must be positive");
  if (overlap_frames < 0) fail("overlap_frames must be >= 0");
  if (!(turn_threshold_deg > 0) || !std::isfinite(turn_threshold_deg)) fail("turn_threshold_deg must be positive");
  anchoring.validate();
}

std::string CycleExtractionResult::brief_report() const {
  std::vector<double> d;
  for (const auto& c : cycles) d.push_back(c.duration);
  std::sort(d.begin(), d.end());
  auto q = [&](double p) { return d.empty() ? 0.0 : d[static_cast<size_t>(p * static_cast<double>(d.size() - 1) + 0.5)]; };
  const auto none = std::count(per_motion.begin(), per_motion.end(), 0);
  return fmt::format("{} cycles from {} motions ({} without any), durations min {:.2f} / median {:.2f} / max {:.2f} s; "
                     "{} frames, DTW {:.2f} s ({:.0f} frames/s), total {:.2f} s",
                     cycles.size(), per_motion.size(), none, q(0), q(0.5), q(1), frames, dtw_seconds,
                     dtw_seconds > 0 ? static_cast<double>(frames) / dtw_seconds : 0.0, seconds);
}

namespace {

/// Every motion's cycle features at the analysis rate, padded: X [B,T,36], gaps G [B,T], lengths.
struct PaddedFeatures {
  torch::Tensor X, G, L;
  std::vector<int64_t> lengths;
  int64_t Tmax = 0;
};

PaddedFeatures padded_cycle_features(const RawDataset& raw, torch::Device dev, const CycleExtractionOptions& options) {
  const double afps = options.analysis_fps;
  const int64_t B = static_cast<int64_t>(raw.size());
  std::vector<torch::Tensor> feats, gaps;
  PaddedFeatures p;
  const double chord_gap = 2.0 * std::sqrt(2.0) * std::sin(options.gap_rotation / 2.0);
  for (const auto& m : raw.motions) {
    RawMotion a = resample(m, afps);
    auto f = cycle_features(a.poses.to(dev));  // [T,36]
    const int64_t T = f.size(0);
    f = f - f.mean(0, true);  // a constant posture offset (toe-out, retargeting rest offsets) is not motion
    auto g = torch::zeros({T}, torch::TensorOptions().dtype(torch::kBool).device(dev));
    if (T > 1) {
      auto speed = (a.trans.to(dev).diff(1, 0)).norm(2, -1) * afps;          // [T−1]
      auto jump = (f.diff(1, 0)).view({T - 1, 4, 9}).norm(2, -1).amax(-1);  // [T−1] chordal
      g.narrow(0, 1, T - 1).copy_((speed > options.gap_speed) | (jump > chord_gap));
    }
    feats.push_back(f);
    gaps.push_back(g);
    p.lengths.push_back(T);
  }
  p.Tmax = *std::max_element(p.lengths.begin(), p.lengths.end());
  p.X = torch::zeros({B, p.Tmax, 36}, torch::TensorOptions().dtype(torch::kFloat).device(dev));
  p.G = torch::zeros({B, p.Tmax}, torch::TensorOptions().dtype(torch::kBool).device(dev));
  for (int64_t b = 0; b < B; ++b) {
    p.X[b].narrow(0, 0, p.lengths[static_cast<size_t>(b)]).copy_(feats[static_cast<size_t>(b)]);
    p.G[b].narrow(0, 0, p.lengths[static_cast<size_t>(b)]).copy_(gaps[static_cast<size_t>(b)]);
  }
  p.L = torch::tensor(p.lengths, torch::TensorOptions().dtype(torch::kLong).device(dev));
  return p;
}

/// DTW against every template: cost [K,B,T] of the cycle ending at t (∞ above the threshold or
/// outside the duration range) and its start [K,B,T], on the CPU.
std::pair<torch::Tensor, torch::Tensor> template_costs(const PaddedFeatures& p, const std::vector<CycleTemplate>& templates, torch::Device dev,
                                                       const CycleExtractionOptions& options) {
  const double afps = options.analysis_fps;
  std::vector<torch::Tensor> costs, starts;
  for (const auto& t : templates) {
    auto Y = cycle_features(resample(t.motion, afps).poses.to(dev));
    Y = Y - Y.mean(0, true);
    auto [cost, start] = subsequence_dtw(p.X, p.L, Y, p.G);
    auto ends = torch::arange(p.Tmax, start.options()).unsqueeze(0);
    auto dur = (ends - start).to(torch::kDouble) / afps;
    cost.masked_fill_((dur < options.min_duration) | (dur > options.max_duration) | ~(cost <= options.threshold), kInf);
    costs.push_back(cost);
    starts.push_back(start);
  }
  return {torch::stack(costs).to(torch::kCPU), torch::stack(starts).to(torch::kCPU)};
}

/// Best first, non-overlapping (cycles may share their boundary frame): a greedy pass over the
/// candidates sorted by cost, as in non-maximum suppression. @return the cycles by motion and start
std::vector<Cycle> select_cycles(const torch::Tensor& cost, const torch::Tensor& start, const std::vector<int64_t>& lengths,
                                 const CycleExtractionOptions& options) {
  auto cand = torch::nonzero(torch::isfinite(cost));  // [C,3] (k,b,t)
  auto cand_cost = cost.index({cand.select(1, 0), cand.select(1, 1), cand.select(1, 2)});
  auto order = torch::argsort(cand_cost).contiguous();
  std::vector<std::vector<char>> taken(lengths.size());  // taken[b][t]: the step t → t+1 is used
  for (size_t b = 0; b < lengths.size(); ++b) taken[b].assign(static_cast<size_t>(lengths[b]), 0);
  auto ca = cand.accessor<int64_t, 2>();
  auto sa = start.accessor<int64_t, 3>();
  auto cc = cand_cost.accessor<double, 1>();
  auto oa = order.accessor<int64_t, 1>();
  std::vector<Cycle> accepted;
  const int64_t tol = options.overlap_frames;
  for (int64_t i = 0; i < order.size(0); ++i) {
    const int64_t c = oa[i], k = ca[c][0], b = ca[c][1], e0 = ca[c][2], s0 = sa[k][b][e0];
    auto& tk = taken[static_cast<size_t>(b)];
    // Trim up to `tol` frames that run into an accepted neighbour, so that consecutive cycles
    // share their boundary frame; any other overlap rejects the candidate.
    int64_t s = s0, e = e0;
    while (s < e && s - s0 < tol && tk[static_cast<size_t>(s)]) ++s;
    while (e > s && e0 - e < tol && tk[static_cast<size_t>(e - 1)]) --e;
    if (std::any_of(tk.begin() + s, tk.begin() + e, [](char x) { return x != 0; })) continue;
    const double duration = static_cast<double>(e - s) / options.analysis_fps;
    if (duration < options.min_duration) continue;
    std::fill(tk.begin() + s, tk.begin() + e, 1);
    accepted.push_back({b, s, e, static_cast<int>(k), cc[c], duration});
  }
  std::sort(accepted.begin(), accepted.end(), [](const Cycle& a, const Cycle& b) { return a.motion != b.motion ? a.motion < b.motion : a.start < b.start; });
  return accepted;
}

/// The cycles' bounds moved from the analysis rate to their motions' own frames.
void to_motion_frames(const RawDataset& raw, std::vector<Cycle>& cycles, const CycleExtractionOptions& options) {
  for (auto& c : cycles) {
    const RawMotion& m = raw.motions[static_cast<size_t>(c.motion)];
    const double ratio = m.fps / options.analysis_fps;
    c.start = std::clamp<int64_t>(std::llround(static_cast<double>(c.start) * ratio), 0, m.num_frames() - 2);
    c.end = std::clamp<int64_t>(std::llround(static_cast<double>(c.end) * ratio), c.start + 1, m.num_frames() - 1);
    c.duration = static_cast<double>(c.end - c.start) / m.fps;
  }
}

/// Each cycle anchored on its motion's own frames; counts per motion into `per_motion`.
std::vector<AnchoredMotion> anchor_cycles(const RawDataset& raw, BodyModelImpl& body, const std::vector<Cycle>& cycles, const CycleExtractionOptions& options,
                                          std::vector<int64_t>& per_motion) {
  per_motion.assign(raw.size(), 0);
  std::vector<AnchoredMotion> anchored;
  for (const auto& c : cycles) {
    const RawMotion& m = raw.motions[static_cast<size_t>(c.motion)];
    auto betas = m.betas.to(body.device(), torch::kFloat).unsqueeze(0);
    auto root = body.rest_joints(betas.narrow(1, 0, std::min<int64_t>(betas.size(1), body.num_betas())))[0][0].to(torch::kCPU);
    anchored.push_back(anchor_motion(m, c.start, c.end, root, options.anchoring));
    ++per_motion[static_cast<size_t>(c.motion)];
  }
  return anchored;
}

/// The dataset's attributes per cycle: the motion's own, then what the cycle does (speed,
/// direction, turn, flight, double support) and the label that follows from it.
void describe_cycles(const RawDataset& raw, BodyModelImpl& body, const std::vector<Cycle>& cycles, const CycleExtractionOptions& options,
                     AnchoredDataset& dataset) {
  for (const auto& [name, values] : raw.attributes)
    for (const auto& c : cycles) dataset.attributes[name].push_back(values[static_cast<size_t>(c.motion)]);
  for (const auto& [name, values] : raw.text_attributes)
    for (const auto& c : cycles) dataset.text_attributes[name].push_back(values[static_cast<size_t>(c.motion)]);
  std::vector<torch::Tensor> feet(raw.motions.size());
  for (size_t i = 0; i < cycles.size(); ++i) {
    const auto& c = cycles[i];
    const RawMotion& m = raw.motions[static_cast<size_t>(c.motion)];
    auto& motion_feet = feet[static_cast<size_t>(c.motion)];
    if (!motion_feet.defined()) motion_feet = foot_heights(m, body);
    const CycleMotion measured = describe_cycle(m, motion_feet, c.start, c.end, options.flight_clearance);
    auto& attributes = dataset.attributes;
    attributes["cycle_template"].push_back(c.template_index);
    attributes["dtw_distance"].push_back(c.distance);
    attributes["speed_m_s"].push_back(measured.speed);
    attributes["direction_deg"].push_back(measured.direction_deg);
    attributes["heading_change_deg"].push_back(measured.heading_change_deg);
    attributes["flight_fraction"].push_back(measured.flight_fraction);
    attributes["double_support"].push_back(measured.double_support);
    dataset.text_attributes["file_label"].push_back(m.label);
    dataset.labels[i] = label_by_motion(measured, options);
  }
}

}  // namespace

std::vector<Cycle> find_cycles(const RawDataset& raw, BodyModelImpl& body, const std::vector<CycleTemplate>& templates_in,
                               const CycleExtractionOptions& options) {
  options.validate();
  if (raw.size() == 0) throw std::invalid_argument("cycles: the dataset has no motions");
  torch::NoGradGuard no_grad;
  const auto dev = body.device();
  const auto templates = templates_in.empty() ? default_cycle_templates(body, options.analysis_fps) : templates_in;
  // 1. Features; 2. DTW against every template; 3. the best non-overlapping cycles, 4. on the motions' own frames.
  const PaddedFeatures features = padded_cycle_features(raw, dev, options);
  const auto [cost, start] = template_costs(features, templates, dev, options);
  std::vector<Cycle> accepted = select_cycles(cost, start, features.lengths, options);
  to_motion_frames(raw, accepted, options);
  return accepted;
}

CycleExtractionResult extract_cycles(const RawDataset& raw, BodyModelImpl& body, const std::vector<CycleTemplate>& templates,
                                     const CycleExtractionOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  torch::NoGradGuard no_grad;
  CycleExtractionResult res;
  std::vector<Cycle> accepted = find_cycles(raw, body, templates, options);
  for (const auto& m : raw.motions) res.frames += m.num_frames();
  res.dtw_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // 5. Anchored, 6. described and labelled by what they do.
  const auto anchored = anchor_cycles(raw, body, accepted, options, res.per_motion);
  res.cycles = accepted;
  if (!anchored.empty()) {
    res.dataset = AnchoredDataset::from_motions(anchored);
    describe_cycles(raw, body, accepted, options, res.dataset);
  }
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace motionspace
