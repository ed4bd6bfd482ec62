#include "motionspace/complete/completion.h"
#include "motionspace/io/parse_error.h"

#include <torch/csrc/autograd/autograd.h>
#include <torch/optim/adam.h>
#include <torch/optim/lbfgs.h>

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <type_traits>

#include "motionspace/complete/chamfer.h"
#include "motionspace/complete/scan_simulation.h"
#include "motionspace/complete/static_fit.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/model/latent_prior.h"
#include "motionspace/motion/motion.h"
#include "motionspace/train/gradnorm.h"

namespace motionspace {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

/// A recording's duration (s, `CompletionInput::recording_duration`): given, or its span plus
/// one mean frame interval, since it covers the motion. Needs two or more times.
double recording_duration_of(const CompletionInput& in) {
  if (in.recording_duration > 0) return in.recording_duration;
  const auto F = static_cast<double>(in.times.size());
  return (in.times.back() - in.times.front()) * F / (F - 1);
}

}  // namespace

const OptionTable<CompletionOptions>& CompletionOptions::table() {
  static const OptionTable<CompletionOptions> t = [] {
    OptionTable<CompletionOptions> t;
    using O = CompletionOptions;
    t.add_choice("optimizer", &O::optimizer, {{"adam", CompletionOptimizer::kAdam}, {"lbfgs", CompletionOptimizer::kLbfgs}},
                 "adam (GradNorm weights) | lbfgs (strong-Wolfe line search, terms scaled by 1/L(0))");
    t.add("iterations", &O::iterations, "steps per start (L-BFGS: objective evaluations)").at_least(1);
    t.add("lr", &O::lr, "Adam's learning rate").above(0);
    t.add("lr_final_fraction", &O::lr_final_fraction, "cosine decay of the learning rate to lr times this (1 = constant)")
        .range(0, 1, "(]")
        .cli("lr-final")
        .python("lr_final");
    t.add("restarts", &O::restarts, "starts besides z = 0").at_least(0);
    t.add("restart_std", &O::restart_std, "standard deviation of the random restarts' z").at_least(0);
    t.add("rigid", &O::rigid, "optimise a rotation about +Y and a translation (off: the input is in the model's canonical frame)").cli("no-rigid");
    t.add("fit_betas", &O::fit_betas, "fit the body shape (off: the mean body)").cli("no-fit-betas");
    t.add("adaptive_weights", &O::adaptive_weights, "GradNorm weights over the terms (off: weights 1)").cli("fixed-weights");
    t.add("prior_z", &O::prior_z, "weight of the prior mean(z^2)").range(0, 1e3);
    t.add("prior_beta", &O::prior_beta, "weight of the prior mean(beta^2)").range(0, 1e3);
    t.add("seed", &O::seed, "seed of the restarts");
    t.add("observed_start", &O::observed_start, "also start from the observations: per-frame fit, interpolated, encoded");
    t.add("observed_start_iterations", &O::observed_start_iterations, "Adam steps of the observed start's per-frame fit").at_least(1);
    t.add("observed_start_points", &O::observed_start_points, "scan points per frame the observed start uses").at_least(1);
    t.add("coverage_weighted", &O::coverage_weighted, "mesh-to-scan Chamfer term weighted by min(1, P/V) per frame").cli("no-coverage-weight");
    t.add("coarse_points", &O::coarse_points, "coarse to fine: denser scans are first matched through this many points per frame (0: off)").at_least(0);
    t.add("coarse_frames", &O::coarse_frames, "coarse to fine in time: with more observed anchors, the coarse stage sees this many, spread evenly (0: all; else >= 2)")
        .at_least(0);
    t.add("coarse_fraction", &O::coarse_fraction, "share of the iterations matched through the coarse subset").range(0, 1, "[)");
    t.add("tolerance", &O::tolerance, "stop once the data loss fell by less than this fraction over 10 steps (0: run every iteration)").range(0, 1, "[)");
    return t;
  }();
  return t;
}

void CompletionOptions::validate() const {
  table().check_all(*this, "completion");
  if (coarse_frames == 1) throw std::invalid_argument("completion: coarse_frames must be 0 or >= 2");
}

void CompletionInput::validate(int64_t num_anchors, int64_t num_vertices) const {
  const int64_t F = num_observed();
  if (F == 0) throw std::invalid_argument(at_times ? "completion: no observation times" : "completion: no observed frames");
  if (at_times && !frames.empty()) throw std::invalid_argument("completion: observations at times take no anchor indices");
  for (int64_t f = 0; f < static_cast<int64_t>(frames.size()); ++f) {
    const auto i = frames[static_cast<size_t>(f)];
    if (i < 0 || i >= num_anchors) throw std::invalid_argument(fmt::format("completion: frame index {} out of range [0, {})", i, num_anchors));
    if (f > 0 && i <= frames[static_cast<size_t>(f - 1)]) throw std::invalid_argument("completion: frame indices must increase strictly");
  }
  if (!scans.empty() && static_cast<int64_t>(scans.size()) != F)
    throw std::invalid_argument(fmt::format("completion: {} scans for {} observed frames", scans.size(), F));
  for (size_t f = 0; f < scans.size(); ++f) {
    TORCH_CHECK(scans[f].dim() == 2 && scans[f].size(1) == 3, "completion: scan ", f, ": expected [P,3], got ", scans[f].sizes());
    if (!torch::isfinite(scans[f]).all().item<bool>()) throw std::invalid_argument(fmt::format("completion: scan {} has NaN or Inf", f));
  }
  if (markers.defined()) {
    if (markers.dim() != 3 || markers.size(0) != F || markers.size(2) != 3)
      throw std::invalid_argument(fmt::format("completion: markers: expected [{},K,3], got {}", F, c10::str(markers.sizes())));
    if (!marker_vertices.defined() || marker_vertices.dim() != 1 || marker_vertices.size(0) != markers.size(1))
      throw std::invalid_argument("completion: markers: expected one vertex index per marker");
    if (marker_vertices.numel() > 0 && (marker_vertices.min().item<int64_t>() < 0 || marker_vertices.max().item<int64_t>() >= num_vertices))
      throw std::invalid_argument(fmt::format("completion: marker vertex indices must be in [0, {})", num_vertices));
    if (marker_observed.defined() && marker_observed.sizes() != markers.sizes().slice(0, 2))
      throw std::invalid_argument("completion: marker_observed must be [F,K]");
    auto seen = marker_observed.defined() ? marker_observed.unsqueeze(-1).expand_as(markers) : torch::ones_like(markers, torch::kBool);
    if (!torch::isfinite(markers.masked_select(seen)).all().item<bool>()) throw std::invalid_argument("completion: markers have NaN or Inf");
  }
  if (!(recording_duration >= 0 && std::isfinite(recording_duration)))
    throw std::invalid_argument(fmt::format("completion: recording_duration must be finite and >= 0, got {}", recording_duration));
  if (!times.empty()) {
    if (static_cast<int64_t>(times.size()) != F)
      throw std::invalid_argument(fmt::format("completion: {} timestamps for {} observed frames", times.size(), F));
    for (size_t f = 0; f < times.size(); ++f)
      if (!std::isfinite(times[f]) || (f > 0 && !(times[f] > times[f - 1])))
        throw std::invalid_argument("completion: timestamps must be finite and increase strictly");
  }
  const bool dense = !scans.empty(), mocap = markers.defined() && markers.size(1) > 0;
  if (!dense && !mocap && times.empty()) throw std::invalid_argument("completion: nothing observed (no scans, markers or timestamps)");
}

DecodedMotion apply_rigid(BodyModelImpl& body, const DecodedMotion& m, const torch::Tensor& betas, const torch::Tensor& yaw,
                          const torch::Tensor& translation) {
  auto R = rotation_about_y(yaw.reshape({1})).reshape({1, 1, 3, 3});             // [1,1,3,3]
  auto root = rotation_6d_to_matrix(m.theta.select(2, 0));                         // [B,N,3,3]
  auto theta = m.theta.clone();
  theta.select(2, 0).copy_(matrix_to_rotation_6d(torch::matmul(R, root)));
  auto J0 = body.rest_joints(betas).select(1, 0).unsqueeze(1);                    // [B,1,3]
  auto gamma = torch::matmul(m.gamma + J0, R.reshape({3, 3}).t()) - J0 + translation.reshape({1, 1, 3});
  return {theta, gamma, m.tau};
}

MotionDecoder MotionDecoder::from_cvae(CvaeImpl& model, int64_t num_betas) {
  MotionDecoder d;
  d.latent_dim = model.options().latent_dim();
  d.beta_dim = std::min<int64_t>(model.options().beta_dim(), num_betas);
  d.decode = [&model](const torch::Tensor& z, const torch::Tensor& betas) { return model.decode(z, betas); };
  d.encode = [&model](const DecodedMotion& chi, const torch::Tensor&) { return model.encode(chi.theta, chi.gamma, chi.tau).first; };
  return d;
}

MotionDecoder MotionDecoder::from_pca(const PcaBaseline& pca, int64_t beta_dim) {
  MotionDecoder d;
  d.latent_dim = pca.components();
  d.beta_dim = beta_dim;
  d.decode = [&pca](const torch::Tensor& z, const torch::Tensor&) { return pca.decode(z * pca.coefficient_std()); };
  d.encode = [&pca](const DecodedMotion& chi, const torch::Tensor& betas) {
    return (pca.project(chi.theta, chi.gamma, chi.tau, betas) / pca.coefficient_std()).to(torch::kFloat);
  };
  return d;
}

ObservationTerms::ObservationTerms(const CompletionInput& in, torch::Device dev, bool coverage_weighted) : coverage_weighted_(coverage_weighted) {
  const auto fopt = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  const int64_t F = in.num_observed();
  std::vector<torch::Tensor> pts;
  for (const auto& s : in.scans) {
    scans_.emplace_back(s.to(fopt));  // on the device: no copies in the loop
    if (s.size(0) > 0) ++dense_frames_, pts.push_back(scans_.back().points());
    max_points_ = std::max(max_points_, s.size(0));
  }
  if (in.markers.defined() && in.markers.size(1) > 0) {
    auto seen = (in.marker_observed.defined() ? in.marker_observed : torch::ones({F, in.markers.size(1)}, torch::kBool)).to(dev);
    if (seen.any().item<bool>()) {
      // Missing markers may hold NaN: zero them so that 0·NaN cannot reach the gradient.
      markers_ = torch::where(seen.unsqueeze(-1), in.markers.to(fopt), torch::zeros({}, fopt));
      seen_ = seen.to(torch::kFloat);
      vids_ = in.marker_vertices.to(dev);
      if (pts.empty()) pts.push_back(markers_.reshape({-1, 3}).index({seen.reshape({-1})}));
    }
  }
  if (F >= 2 && !in.times.empty()) {
    times_ = torch::tensor(in.times, torch::kDouble).to(fopt);
    times_ = times_ - times_[0];  // offsets from the first observed frame (the clock's origin is unknown)
    // A recording spans the motion: its duration is the last offset plus one mean frame interval.
    if (in.at_times) times_ = torch::full({1}, recording_duration_of(in), fopt), recording_ = true;
  }
  if (!pts.empty()) centroid_ = torch::cat(pts).mean(0);
}

torch::Tensor ObservationTerms::dense(const torch::Tensor& M) {
  TORCH_CHECK(M.dim() == 3 && M.size(0) == static_cast<int64_t>(scans_.size()), "ObservationTerms::dense: expected [", scans_.size(),
              ",V,3], got ", M.sizes());
  if (!subset_chosen_) {
    subset_chosen_ = true;
    const int64_t V = M.size(1), count = std::max(kMinMeshToScanVertices, 2 * max_points_);
    if (coverage_weighted_ && count < V) {
      auto gen = at::detail::createCPUGenerator(0);
      mesh_subset_ = std::get<0>(torch::randperm(V, gen, torch::TensorOptions().dtype(torch::kLong)).narrow(0, 0, count).sort()).to(M.device());
    }
  }
  return chamfer_frames(M, scans_, &search_seconds, coverage_weighted_, mesh_subset_).sum() / static_cast<double>(std::max<int64_t>(dense_frames_, 1));
}

torch::Tensor ObservationTerms::mocap(const torch::Tensor& M) const {
  auto Mv = M.index_select(1, vids_);  // [F,K,3]
  return ((Mv - markers_).pow(2).sum(-1) * seen_).sum() / seen_.sum();
}

torch::Tensor ObservationTerms::time(const torch::Tensor& tau) const {
  if (recording_) return (tau[-1] - tau[0] - times_[0]).pow(2);
  return (tau - tau[0] - times_).pow(2).mean();
}

std::vector<double> ObservationTerms::residual_mm(const torch::Tensor& M) const {
  torch::NoGradGuard no_grad;
  std::vector<double> out;
  for (int64_t f = 0; f < M.size(0); ++f) {
    double sum = 0;
    int n = 0;
    if (!scans_.empty() && scans_[static_cast<size_t>(f)].size() > 0) {
      const auto& P = scans_[static_cast<size_t>(f)].points();
      const auto Mi = M[f].to(P.device());
      sum += (P - Mi.index_select(0, nearest_neighbors(Mi, P))).norm(2, 1).mean().item<double>();
      ++n;
    }
    if (has_mocap() && seen_[f].sum().item<double>() > 0) {
      auto d = (M[f].to(markers_.device()).index_select(0, vids_) - markers_[f]).norm(2, 1);
      sum += (d * seen_[f]).sum().item<double>() / seen_[f].sum().item<double>();
      ++n;
    }
    out.push_back(n > 0 ? 1000.0 * sum / n : std::numeric_limits<double>::quiet_NaN());
  }
  return out;
}

CompletionResult complete_motion(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& in, const CompletionOptions& o) {
  const bool was_training = model.is_training();
  model.eval();
  for (auto& p : model.parameters()) p.set_requires_grad(false);
  struct Restore {  // also when the completion throws
    CvaeImpl& m;
    bool training;
    ~Restore() {
      for (auto& p : m.parameters()) p.set_requires_grad(true);
      m.train(training);
    }
  } restore{model, was_training};
  return complete_motion(MotionDecoder::from_cvae(model, body.num_betas()), body, in, o);
}

namespace {

/// The objective of one completion (Eq. 5–6): the decoder, the body, and the observations at
/// the observed anchors I.
struct CompletionProblem {
  const MotionDecoder& decoder;
  BodyModelImpl& body;
  ObservationTerms& obs;
  const CompletionOptions& options;
  torch::Tensor I;            ///< [F] observed anchors (empty with `at_times`)
  std::vector<int> term_ids;  ///< the present terms: 0 dense, 1 markers, 2 time
  torch::TensorOptions fopt;
  torch::Tensor sample_times;  ///< [F] with `at_times`: the observations' times from the first (s); else undefined

  /// The body posed at the observed frames [F,V,3] for a decoded motion χ [1,N,…].
  torch::Tensor observed_meshes(const DecodedMotion& m, const torch::Tensor& beta) const {
    if (!sample_times.defined()) return anchor_meshes(body, m.theta.index_select(1, I), m.gamma.index_select(1, I), beta)[0];
    // A recording: the motion between its anchors at the decoded times τ̂ (differentiable in τ̂),
    // its clock starting at the first anchor.
    auto [R, gamma] = interpolate_anchors(rotation_6d_to_matrix(m.theta[0]), m.gamma[0], m.tau[0], sample_times + m.tau[0][0]);
    return anchor_meshes(body, matrix_to_rotation_6d(R).unsqueeze(0), gamma.unsqueeze(0), beta)[0];
  }
  /// The decoded motion in the input's frame and its meshes at the observed frames [F,V,3].
  std::pair<DecodedMotion, torch::Tensor> meshes_at(const torch::Tensor& z, const torch::Tensor& beta, const torch::Tensor& yaw,
                                                   const torch::Tensor& trans) const {
    auto m = apply_rigid(body, decoder.decode(z, beta), beta, yaw, trans);
    return {m, observed_meshes(m, beta)};
  }
  /// The present terms of Eq. 6, in the order of term_ids.
  std::vector<torch::Tensor> data_terms(const DecodedMotion& m, const torch::Tensor& M) const {
    std::vector<torch::Tensor> losses;
    if (obs.has_dense()) losses.push_back(obs.dense(M));
    if (obs.has_mocap()) losses.push_back(obs.mocap(M));
    if (obs.has_time()) losses.push_back(obs.time(sample_times.defined() ? m.tau[0] : m.tau[0].index_select(0, I)));
    return losses;
  }
  /// The weak prior that keeps z and β where the decoder has seen data.
  torch::Tensor prior(const torch::Tensor& z, const torch::Tensor& beta) const {
    auto p = options.prior_z * z.pow(2).mean();
    return options.fit_betas ? p + options.prior_beta * beta.pow(2).mean() : p;
  }
  /// The translation that puts the decoded meshes' centroid (turned by `yaw` [1]) on the observations' (zero without rigid).
  torch::Tensor centred_translation(const torch::Tensor& z, const torch::Tensor& beta, const torch::Tensor& yaw) const {
    auto trans = torch::zeros({3}, fopt);
    if (!options.rigid || !obs.centroid().defined()) return trans;
    torch::NoGradGuard ng;
    return obs.centroid() - meshes_at(z, beta, yaw, trans).second.reshape({-1, 3}).mean(0);
  }
};

torch::Tensor sum_of(const std::vector<torch::Tensor>& terms) {
  auto s = terms[0];
  for (size_t q = 1; q < terms.size(); ++q) s = s + terms[q];
  return s;
}

/// The variables of one start and what its descent ended with.
struct StartState {
  torch::Tensor z, beta, yaw, trans;  ///< [1,Z], [1,k], [1], [3]
  double terms[3] = {0, 0, 0};        ///< final data terms (dense, markers, time), 0 where absent
  torch::Tensor weights;              ///< [3] final weights
  int steps = 0;
  double step_seconds = 0;            ///< summed
  /// L-BFGS' fixed scaling, from the data terms where the start's descent began (kept across the
  /// coarse and fine stages, so the prior's share does not grow as the data terms shrink).
  std::vector<torch::Tensor> term_scale;  ///< 1 / L_q(0)
  torch::Tensor prior_scale;              ///< (number of terms) / Σ_q L_q(0)
};

/// Where a descent starts: a code and a rotation about +Y (the translation is centred on the data).
struct StartGuess {
  torch::Tensor z;    ///< [1,Z]
  torch::Tensor yaw;  ///< [1]
};

StartState initial_state(const CompletionProblem& pb, const StartGuess& guess, const torch::Tensor& beta0) {
  StartState s;
  s.z = guess.z.clone().requires_grad_(true);
  s.beta = beta0.clone().requires_grad_(pb.options.fit_betas);
  s.yaw = guess.yaw.clone().requires_grad_(pb.options.rigid);
  s.trans = pb.centred_translation(s.z, s.beta, s.yaw).requires_grad_(pb.options.rigid);
  return s;
}

std::vector<torch::Tensor> variables(const CompletionProblem& pb, const StartState& s) {
  std::vector<torch::Tensor> params{s.z};
  if (pb.options.fit_betas) params.push_back(s.beta);
  if (pb.options.rigid) params.push_back(s.yaw), params.push_back(s.trans);
  return params;
}

/// Relative convergence over a sliding window of the (unweighted) data loss, read from the
/// device once per window.
class ConvergenceTest {
 public:
  explicit ConvergenceTest(double tolerance) : tolerance_(tolerance) {}
  /// @return true when the loss of `step` (0-based) fell by less than the tolerance since the last window
  bool converged(int step, const torch::Tensor& data_loss) {
    if (tolerance_ <= 0 || (step + 1) % CompletionOptions::kConvergenceWindow != 0) return false;
    const double now = data_loss.item<double>();
    const bool flat = std::isfinite(last_) && last_ - now < tolerance_ * std::abs(last_);
    last_ = now;
    return flat;
  }

 private:
  double tolerance_;
  double last_ = std::numeric_limits<double>::quiet_NaN();
};

/// GradNorm's Gᵢ = ‖∇_z (wᵢ Lᵢ)‖ with z as the shared layer: one pass per term (the step's
/// backward gives only their sum, and no network layer separates the terms here).
torch::Tensor weighted_gradient_norms_on_z(const std::vector<torch::Tensor>& losses, const torch::Tensor& weights, const torch::Tensor& z) {
  std::vector<torch::Tensor> norms;
  for (size_t i = 0; i < losses.size(); ++i) {
    auto g = torch::autograd::grad({losses[i]}, {z}, {}, /*retain_graph=*/true, /*create_graph=*/false, /*allow_unused=*/true)[0];
    norms.push_back(g.defined() ? weights[static_cast<int64_t>(i)] * g.norm() : torch::zeros({}, z.options()));
  }
  return torch::stack(norms).detach();
}

void record_terms(const CompletionProblem& pb, const std::vector<torch::Tensor>& losses, StartState& s) {
  for (size_t q = 0; q < losses.size(); ++q) s.terms[pb.term_ids[q]] = losses[q].item<double>();
}

/// Adam on z, β and the rigid transform, the terms weighted by GradNorm on z (Section 5.1):
/// steps [first, first + count) of the `iterations` of the learning-rate schedule.
void descend_adam(const CompletionProblem& pb, StartState& s, int first, int count) {
  const auto& o = pb.options;
  torch::optim::Adam adam(variables(pb, s), torch::optim::AdamOptions(o.lr));
  GradNormOptions gno;
  gno.enabled = o.adaptive_weights && pb.term_ids.size() > 1;
  gno.min_weight = 1e-3;  // the completion's measurements (docs/completion.md) were taken with this floor
  GradNorm gradnorm(static_cast<int>(pb.term_ids.size()), gno, pb.fopt.device());
  ConvergenceTest convergence(o.tolerance);
  for (int it = first; it < first + count; ++it) {
    const auto t0 = Clock::now();
    auto [m, M] = pb.meshes_at(s.z, s.beta, s.yaw, s.trans);
    const auto losses = pb.data_terms(m, M);
    if (gno.enabled) gradnorm.update(losses, weighted_gradient_norms_on_z(losses, gradnorm.weights().to(s.z.device()), s.z));
    auto data = gno.enabled ? gradnorm.weighted_sum(losses) : sum_of(losses);
    auto loss = data + pb.prior(s.z, s.beta);
    adam.zero_grad();
    loss.backward();
    const double progress = o.iterations > 1 ? static_cast<double>(it) / (o.iterations - 1) : 1.0;
    for (auto& g : adam.param_groups())
      static_cast<torch::optim::AdamOptions&>(g.options()).lr(o.lr * (o.lr_final_fraction + (1 - o.lr_final_fraction) * 0.5 * (1 + std::cos(M_PI * progress))));
    adam.step();
    s.step_seconds += since(t0);
    ++s.steps;
    // The terms are read at the last step only (a host copy every step would sync a CUDA device).
    const bool last = it + 1 == first + count || convergence.converged(it - first, sum_of(losses).detach());
    if (last) {
      record_terms(pb, losses, s);
      break;
    }
  }
  s.weights = gradnorm.weights().to(torch::kCPU);
  if (!gno.enabled) s.weights = torch::ones({static_cast<int64_t>(pb.term_ids.size())});
}

/// L-BFGS with a strong-Wolfe line search on the terms scaled by their values at the start (so
/// that every present term starts at 1 and their units do not matter), weights then fixed.
void descend_lbfgs(const CompletionProblem& pb, StartState& s, int evaluations) {
  const auto& o = pb.options;
  const double n_terms = static_cast<double>(pb.term_ids.size());
  torch::optim::LBFGSOptions lo(1.0);
  lo.max_iter(evaluations).max_eval(evaluations).history_size(20).line_search_fn("strong_wolfe");
  lo.tolerance_change(o.tolerance > 0 ? o.tolerance * 1e-2 : 1e-12).tolerance_grad(1e-9);
  torch::optim::LBFGS lbfgs(variables(pb, s), lo);
  auto closure = [&] {
    const auto t0 = Clock::now();
    lbfgs.zero_grad();
    auto [m, M] = pb.meshes_at(s.z, s.beta, s.yaw, s.trans);
    const auto losses = pb.data_terms(m, M);
    if (s.term_scale.empty()) {  // the start's first evaluation fixes the scaling
      for (const auto& l : losses) s.term_scale.push_back(1.0 / l.detach().clamp_min(1e-12));
      s.prior_scale = n_terms / sum_of(losses).detach().clamp_min(1e-12);  // the prior keeps its ratio to the raw sum
    }
    auto weighted = losses[0] * s.term_scale[0];
    for (size_t q = 1; q < losses.size(); ++q) weighted = weighted + losses[q] * s.term_scale[q];
    auto loss = weighted / n_terms + pb.prior(s.z, s.beta) * s.prior_scale;
    loss.backward();
    s.step_seconds += since(t0);
    ++s.steps;
    return loss;
  };
  lbfgs.step(closure);
  // The terms where L-BFGS left the variables: the strong-Wolfe search may end on a point it
  // evaluated before its last evaluation.
  torch::NoGradGuard ng;
  auto [m, M] = pb.meshes_at(s.z, s.beta, s.yaw, s.trans);
  record_terms(pb, pb.data_terms(m, M), s);
  s.weights = (torch::stack(s.term_scale) / (s.prior_scale * n_terms)).to(torch::kCPU);  // relative to the raw sum's unit weights
}

/// The result's variables and terms from start `start`'s final state `s` (data loss `total`).
void keep_start(const CompletionProblem& pb, const StartState& s, int start, double total, CompletionResult& best) {
  best.loss_total = total;
  best.loss_dense = s.terms[0];
  best.loss_mocap = s.terms[1];
  best.loss_time = s.terms[2];
  best.best_start = start;
  best.z = s.z.detach().to(torch::kCPU).squeeze(0);
  best.betas = s.beta.detach().to(torch::kCPU).squeeze(0);
  best.yaw = s.yaw.item<double>();
  best.translation = s.trans.detach().to(torch::kCPU);
  best.weights = torch::zeros({3});
  for (size_t q = 0; q < pb.term_ids.size(); ++q) best.weights[pb.term_ids[q]] = s.weights[static_cast<int64_t>(q)].item<float>();
  best.iterations = s.steps;
}

/// Whether every observed frame has scan points or an observed marker (what a per-frame fit needs).
bool every_frame_observed(const CompletionInput& in) {
  for (size_t f = 0; f < in.frames.size(); ++f) {
    const bool points = !in.scans.empty() && in.scans[f].size(0) > 0;
    const bool marker = in.markers.defined() && in.markers.size(1) > 0 &&
                        (!in.marker_observed.defined() || in.marker_observed[static_cast<int64_t>(f)].any().item<bool>());
    if (!points && !marker) return false;
  }
  return true;
}

/// Which observed frames the coarse stage keeps: all, or `max_frames` (≥ 2) spread evenly
/// over them, the first and last included.
std::vector<int64_t> coarse_frame_selection(int64_t observed, int64_t max_frames) {
  std::vector<int64_t> keep;
  const int64_t count = max_frames >= 2 && observed > max_frames ? max_frames : observed;
  for (int64_t q = 0; q < count; ++q) keep.push_back(count == observed ? q : (q * (observed - 1) + (count - 1) / 2) / (count - 1));
  return keep;
}

/// The observations at the observed frames `keep` (indices into them), through at most
/// `max_points` random points per scan, with the markers (and the times if asked).
CompletionInput subsampled_input(const CompletionInput& in, const std::vector<int64_t>& keep, int64_t max_points, uint64_t seed, bool keep_times) {
  auto pick = [&](const auto& all) {
    std::remove_const_t<std::remove_reference_t<decltype(all)>> out;
    if (!all.empty())
      for (auto f : keep) out.push_back(all[static_cast<size_t>(f)]);
    return out;
  };
  const auto rows = torch::tensor(keep, torch::kLong);
  CompletionInput sub;
  sub.frames = pick(in.frames);
  sub.at_times = in.at_times;
  if (keep_times || in.at_times) sub.times = pick(in.times);
  if (in.at_times && in.times.size() >= 2) sub.recording_duration = recording_duration_of(in);
  if (in.markers.defined()) sub.markers = in.markers.index_select(0, rows.to(in.markers.device()));
  if (in.marker_observed.defined()) sub.marker_observed = in.marker_observed.index_select(0, rows.to(in.marker_observed.device()));
  sub.marker_vertices = in.marker_vertices;
  sub.initial_betas = in.initial_betas;
  sub.candidates = in.candidates;
  auto gen = at::detail::createCPUGenerator(seed);
  for (const auto& scan : pick(in.scans)) {
    if (scan.size(0) <= max_points) {
      sub.scans.push_back(scan);
      continue;
    }
    auto keep = torch::randperm(scan.size(0), gen, torch::TensorOptions().dtype(torch::kLong)).narrow(0, 0, max_points);
    sub.scans.push_back(scan.index_select(0, keep.to(scan.device())));
  }
  return sub;
}

/// Times from the first [F] (s), computed in double.
torch::Tensor offsets_from_first(const std::vector<double>& times, const torch::TensorOptions& fopt) {
  auto t = torch::tensor(times, torch::kDouble);
  return (t - t[0]).to(fopt);
}

/// Which of the terms (dense, markers, time) the observations hold.
std::array<bool, 3> present_terms(const CompletionInput& in) {
  const bool dense = std::any_of(in.scans.begin(), in.scans.end(), [](const torch::Tensor& scan) { return scan.size(0) > 0; });
  const bool mocap = in.markers.defined() && in.markers.size(1) > 0 && (!in.marker_observed.defined() || in.marker_observed.any().item<bool>());
  return {dense, mocap, in.num_observed() >= 2 && !in.times.empty()};
}

/// The coarse stage's observations (`CompletionOptions::coarse_frames`, `coarse_points`), or
/// none where they would be the input itself. A frame subset that would lose a term (e.g. the
/// few frames with scan points) gives way to every frame: both stages must have the same terms.
std::optional<CompletionInput> coarse_input_of(const CompletionInput& in, const CompletionOptions& o) {
  const int64_t max_points = o.coarse_points > 0 ? o.coarse_points : std::numeric_limits<int64_t>::max();
  const bool fewer_points = std::any_of(in.scans.begin(), in.scans.end(), [&](const torch::Tensor& scan) { return scan.size(0) > max_points; });
  const auto every_frame = coarse_frame_selection(in.num_observed(), 0);
  const auto frames = coarse_frame_selection(in.num_observed(), o.coarse_frames);
  if (frames.size() < every_frame.size()) {
    auto sub = subsampled_input(in, frames, max_points, o.seed, /*keep_times=*/true);
    if (present_terms(sub) == present_terms(in)) return sub;
  }
  if (!fewer_points) return std::nullopt;
  return subsampled_input(in, every_frame, max_points, o.seed, /*keep_times=*/true);
}

/// The start from the observations (`CompletionOptions::observed_start`): the motion decoded at
/// `z_guess`, placed on the data, refined frame by frame at the observed anchors; the refinement
/// (a rotation per joint, a translation, a time offset) is interpolated over the anchors in
/// between and held beyond the first and last, then the motion is brought to the canonical frame
/// (with `rigid`: its heading becomes the start's yaw) and encoded.
StartGuess observed_start(const CompletionProblem& pb, const CompletionInput& in, const StartGuess& from, const torch::Tensor& beta0) {
  const auto& o = pb.options;
  // 1. The guess in the input's frame (centred), χ̂ [N,…].
  auto trans = pb.centred_translation(from.z, beta0, from.yaw);
  DecodedMotion guess;
  {
    torch::NoGradGuard ng;
    guess = apply_rigid(pb.body, pb.decoder.decode(from.z, beta0), beta0, from.yaw, trans);
  }
  auto R_hat = rotation_6d_to_matrix(guess.theta[0]), gamma_hat = guess.gamma[0], tau_hat = guess.tau[0];  // [N,J,3,3], [N,3], [N]
  // 2. Refine each observed frame on its own, from the guess.
  StaticFitOptions so;
  so.iterations = o.observed_start_iterations;
  so.num_betas = beta0.size(1);
  StaticFitStart start{guess.theta[0].index_select(0, pb.I), gamma_hat.index_select(0, pb.I), beta0.expand({pb.I.size(0), beta0.size(1)})};
  auto fit = fit_static_frames(pb.body, subsampled_input(in, coarse_frame_selection(in.num_observed(), 0), o.observed_start_points, o.seed, /*keep_times=*/false), so, start);
  // 3. The refinement at the observed anchors: ΔR = R·R̂ᵀ per joint, Δγ, and Δτ where times are given.
  const auto I = pb.I;
  auto dR = torch::matmul(rotation_6d_to_matrix(fit.theta.to(pb.fopt)), R_hat.index_select(0, I).transpose(-1, -2));  // [F,J,3,3]
  auto dgamma = fit.gamma.to(pb.fopt) - gamma_hat.index_select(0, I);                                                   // [F,3]
  auto dtau = torch::zeros({I.size(0), 1}, pb.fopt);
  if (pb.obs.has_time()) {
    auto observed = torch::tensor(in.times, torch::kDouble).to(pb.fopt);
    auto decoded = tau_hat.index_select(0, I);
    dtau = ((observed - observed[0]) - (decoded - decoded[0])).unsqueeze(1);
  }
  // 4. Interpolated over the anchor index and applied to the guess.
  const int64_t N = tau_hat.size(0);
  auto [dR_all, d_all] = interpolate_anchors(dR, torch::cat({dgamma, dtau}, 1), I.to(torch::kFloat), torch::arange(N, pb.fopt));
  auto R = torch::matmul(dR_all, R_hat);
  auto gamma = gamma_hat + d_all.narrow(1, 0, 3);
  // 5. Back to the model's frame: without `rigid` the input is in it; with it, canonicalised
  //    (first heading +Z, first pelvis above the origin) and its heading kept as the yaw.
  StartGuess out{torch::Tensor(), torch::zeros({1}, pb.fopt)};
  if (o.rigid) {
    torch::NoGradGuard ng;
    out.yaw = heading_angle(R[0][0]).reshape({1});
    std::tie(R, gamma) = canonicalise(R, gamma, pb.body.rest_joints(beta0)[0][0]);
  }
  DecodedMotion chi{matrix_to_rotation_6d(R).unsqueeze(0), gamma.unsqueeze(0), (tau_hat + d_all.select(1, 3)).unsqueeze(0)};
  torch::NoGradGuard ng;
  out.z = pb.decoder.encode(chi, beta0).to(pb.fopt).reshape({1, -1});
  return out;
}

/// The objective at a start, its translation centred on the observations: the unweighted data
/// terms and the prior (which keeps an encoder's far extrapolations from winning).
double start_score(const CompletionProblem& pb, const StartGuess& g, const torch::Tensor& beta0) {
  torch::NoGradGuard ng;
  auto [m, M] = pb.meshes_at(g.z, beta0, g.yaw, pb.centred_translation(g.z, beta0, g.yaw));
  return (sum_of(pb.data_terms(m, M)) + pb.prior(g.z, beta0)).item<double>();
}

/// The starts: the restarts + 1 lowest by their data terms of z = 0, the candidates and the start
/// from the observations; without candidates z = 0, the start from the observations and random draws.
std::vector<StartGuess> choose_starts(const CompletionProblem& pb, const CompletionInput& in, const torch::Tensor& beta0) {
  const auto& o = pb.options;
  const int64_t Z = pb.decoder.latent_dim;
  auto guess = [&](const torch::Tensor& z) { return StartGuess{z, torch::zeros({1}, pb.fopt)}; };
  std::vector<std::pair<double, StartGuess>> scored;  // (data loss, start)
  auto add = [&](const StartGuess& g) { scored.emplace_back(start_score(pb, g, beta0), g); };
  add(guess(torch::zeros({1, Z}, pb.fopt)));
  if (in.candidates.defined() && in.candidates.size(0) > 0) {
    TORCH_CHECK(in.candidates.dim() == 2 && in.candidates.size(1) == Z, "complete_motion: expected candidates [C,", Z, "], got ", in.candidates.sizes());
    auto C = in.candidates.to(pb.fopt);
    for (int64_t c = 0; c < C.size(0); ++c) add(guess(C.narrow(0, c, 1).clone()));
  }
  auto by_score = [](const auto& a, const auto& b) { return a.first < b.first; };
  std::stable_sort(scored.begin(), scored.end(), by_score);
  if (o.observed_start && !in.at_times && pb.decoder.encode && in.frames.size() >= 2 && every_frame_observed(in)) {
    // The encoder's step from the best start is a good direction whose length an off-data χ can
    // exaggerate: the best of four fractions of it competes.
    const auto from = scored.front().second, observed = observed_start(pb, in, from, beta0);
    for (double alpha : {0.25, 0.5, 0.75, 1.0}) add({from.z + alpha * (observed.z - from.z), from.yaw + alpha * (observed.yaw - from.yaw)});
    std::stable_sort(scored.begin(), scored.end(), by_score);
  }
  // With candidates the restarts + 1 lowest; without, z = 0 and the observed start, then random draws.
  const bool sampled = !in.candidates.defined() || in.candidates.size(0) == 0;
  const size_t keep = sampled ? 2 : static_cast<size_t>(o.restarts) + 1;
  std::vector<StartGuess> starts;
  for (size_t s = 0; s < keep && s < scored.size(); ++s) starts.push_back(scored[s].second);
  if (sampled) {
    auto gen = at::detail::createCPUGenerator(o.seed);
    for (int s = 0; s < o.restarts; ++s) starts.push_back(guess((torch::randn({1, Z}, gen) * o.restart_std).to(pb.fopt)));
  }
  return starts;
}

/// The completed motion on every anchor from the best start's variables, with its residuals.
void finish_result(const CompletionProblem& pb, CompletionResult& best) {
  torch::NoGradGuard no_grad;
  const auto dev = pb.fopt.device();
  auto z = best.z.to(dev).unsqueeze(0), beta = best.betas.to(dev).unsqueeze(0);
  auto m = apply_rigid(pb.body, pb.decoder.decode(z, beta), beta, torch::full({1}, best.yaw, pb.fopt), best.translation.to(dev));
  best.motion = {m.theta.to(torch::kCPU), m.gamma.to(torch::kCPU), m.tau.to(torch::kCPU)};
  auto V = anchor_meshes(pb.body, m.theta, m.gamma, beta)[0];  // [N,V,3]
  auto observed = pb.observed_meshes(m, beta);                 // [F,V,3]
  best.residual_mm = pb.obs.residual_mm(observed);
  best.vertices = V.to(torch::kCPU);
  best.observed_vertices = observed.to(torch::kCPU);
}

}  // namespace

CompletionResult complete_motion(const MotionDecoder& decoder, BodyModelImpl& body, const CompletionInput& in, const CompletionOptions& o) {
  const auto t_start = Clock::now();
  o.validate();
  TORCH_CHECK(decoder.decode && decoder.latent_dim > 0, "complete_motion: the decoder is empty");
  const int64_t Z = decoder.latent_dim, k = std::min<int64_t>(decoder.beta_dim, body.num_betas());
  const auto dev = body.device();
  const auto fopt = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  // 1. Observations on the device, and which of (dense, mocap, time) are present.
  const int64_t N = [&] {
    torch::NoGradGuard ng;
    return decoder.decode(torch::zeros({1, Z}, fopt), torch::zeros({1, k}, fopt)).tau.size(1);
  }();
  in.validate(N, body.num_vertices());
  ObservationTerms obs(in, dev, o.coverage_weighted);
  if (!obs.has_dense() && !obs.has_mocap() && !obs.has_time())
    throw std::invalid_argument("completion: nothing observed (all scans empty, no marker observed)");
  CompletionProblem pb{decoder, body, obs, o, torch::tensor(in.frames, torch::kLong).to(dev), {}, fopt, {}};
  if (in.at_times) pb.sample_times = offsets_from_first(in.times, fopt);
  if (obs.has_dense()) pb.term_ids.push_back(0);
  if (obs.has_mocap()) pb.term_ids.push_back(1);
  if (obs.has_time()) pb.term_ids.push_back(2);
  // Coarse to fine: the same problem through a subset of the observed frames and of the points of dense scans.
  const auto coarse_input = coarse_input_of(in, o);
  const bool coarse = coarse_input.has_value();
  ObservationTerms coarse_obs = coarse ? ObservationTerms(*coarse_input, dev, o.coverage_weighted) : ObservationTerms(CompletionInput{}, dev);
  CompletionProblem pb_coarse{decoder, body, coarse ? coarse_obs : obs, o, coarse ? torch::tensor(coarse_input->frames, torch::kLong).to(dev) : pb.I,
                              pb.term_ids, fopt, coarse && in.at_times ? offsets_from_first(coarse_input->times, fopt) : pb.sample_times};
  const int coarse_iterations = coarse ? std::min(o.iterations - 1, static_cast<int>(std::lround(o.coarse_fraction * o.iterations))) : 0;
  // 2. The starts, from the mean shape or the given one.
  auto beta0 = torch::zeros({1, k}, fopt);
  if (in.initial_betas.defined()) {
    const int64_t kb = std::min<int64_t>(k, in.initial_betas.size(0));
    beta0.narrow(1, 0, kb).copy_(in.initial_betas.narrow(0, 0, kb));
  }
  const auto starts = choose_starts(pb_coarse, coarse ? *coarse_input : in, beta0);
  // 3. Descend from each; keep the start whose data terms end lowest (unweighted: the same units for every start).
  CompletionResult best;
  best.loss_total = std::numeric_limits<double>::infinity();
  int total_steps = 0;
  double step_time = 0;
  for (int start = 0; start < static_cast<int>(starts.size()); ++start) {
    auto s = initial_state(pb, starts[static_cast<size_t>(start)], beta0);
    for (const auto& [problem, first, count] : {std::tuple{&pb_coarse, 0, coarse_iterations}, std::tuple{&pb, coarse_iterations, o.iterations - coarse_iterations}}) {
      if (count == 0) continue;
      if (o.optimizer == CompletionOptimizer::kLbfgs) descend_lbfgs(*problem, s, count);
      else descend_adam(*problem, s, first, count);
    }
    total_steps += s.steps;
    step_time += s.step_seconds;
    const double total = s.terms[0] + s.terms[1] + s.terms[2];
    if (total < best.loss_total) keep_start(pb, s, start, total, best);
    const CompletionProgress progress{start, static_cast<int>(starts.size()), total, best.loss_total, since(t_start)};
    const bool callback_stop = o.callback && o.callback(progress) == CallbackReturn::kStop;
    if ((callback_stop || (o.stop && o.stop->load())) && start + 1 < static_cast<int>(starts.size())) {
      best.stopped = true;
      break;
    }
  }
  // 4. The completed motion on every anchor, and per-frame residuals.
  finish_result(pb, best);
  best.starts = static_cast<int>(starts.size());
  best.seconds = since(t_start);
  best.search_seconds = obs.search_seconds + (coarse ? coarse_obs.search_seconds : 0.0);
  best.step_seconds = total_steps > 0 ? step_time / total_steps : 0.0;
  return best;
}

CompletionInput observed_input(Observations obs, int64_t N) {
  CompletionInput in;
  int64_t T = -1;
  std::string counted_by;
  auto count = [&](int64_t n, const std::string& what) {
    if (T >= 0 && n != T)
      throw ParseError("", what, fmt::format("{} frames, but {} gives {}: every input must cover the same observed frames", n, counted_by, T));
    if (T < 0) T = n, counted_by = what;
  };
  if (!obs.scans.empty()) count(static_cast<int64_t>(obs.scans.size()), obs.scans_name);
  if (obs.markers.positions.defined()) count(obs.markers.num_frames(), obs.markers_name);
  if (!obs.times.empty()) count(static_cast<int64_t>(obs.times.size()), obs.times_name);
  if (T < 0) throw ParseError("", obs.scans_name, fmt::format("nothing to complete from: give {}, {} or {}", obs.scans_name, obs.markers_name, obs.times_name));
  in.scans = std::move(obs.scans);
  in.markers = obs.markers.positions;
  in.marker_observed = obs.markers.observed;
  in.marker_vertices = obs.markers.vertex_ids;
  in.times = obs.times.empty() ? std::move(obs.scan_times) : std::move(obs.times);
  // A recording (times, no anchor indices): each frame is compared with the motion at its time.
  // Else the observed anchors I: given, or spread evenly over the motion.
  in.at_times = obs.frames.empty() && !in.times.empty() && (!in.scans.empty() || in.markers.defined());
  if (!in.at_times && T > N) throw ParseError("", counted_by, fmt::format("{} frames given, but the model has {} anchors", T, N));
  if (!obs.frames.empty()) {
    in.frames = std::move(obs.frames);
    if (static_cast<int64_t>(in.frames.size()) != T)
      throw ParseError("", obs.frames_name, fmt::format("{} anchor indices for {} observed frames ({})", in.frames.size(), T, counted_by));
  } else if (!in.at_times) {
    for (int64_t f = 0; f < T; ++f) in.frames.push_back(T == 1 ? 0 : static_cast<int64_t>(std::llround(static_cast<double>(f) * (N - 1) / (T - 1))));
  }
  for (size_t f = 0; f < in.frames.size(); ++f)
    if (in.frames[f] < 0 || in.frames[f] >= N || (f > 0 && in.frames[f] <= in.frames[f - 1]))
      throw ParseError("", obs.frames_name, fmt::format("anchor indices must increase strictly within [0, {}), got {} at position {}", N, in.frames[f], f));
  bool any_point = false;
  for (const auto& s : in.scans) any_point = any_point || s.size(0) > 0;
  if (!in.scans.empty() && !any_point && !in.markers.defined() && in.times.empty())
    throw ParseError("", obs.scans_name, "every scan is empty and nothing else is observed");
  return in;
}

void add_training_starts(CvaeImpl& model, const AnchoredDataset& train, int64_t count, torch::Device device, CompletionInput& input) {
  input.candidates = latent_prototypes(encode_dataset(model, train, device).first, count);
  input.initial_betas = train.betas.mean(0);
}

double mean_finite(const std::vector<double>& values) {
  double sum = 0;
  int n = 0;
  for (double v : values)
    if (std::isfinite(v)) sum += v, ++n;
  return n > 0 ? sum / n : 0.0;
}

std::string CompletionResult::brief_report() const {
  return fmt::format(
      "completion: {} starts x {} iterations (best: start {}), {:.1f} s ({:.0f} % in nearest-neighbour search, {:.1f} ms per step)\n"
      "  final terms: dense {:.3e} m², markers {:.3e} m², time {:.3e} s²; weights {:.2f} / {:.2f} / {:.2f}\n"
      "  duration {:.3f} s, yaw {:.3f} rad, mean residual over {} observed frames {:.1f} mm\n",
      starts, iterations, best_start, seconds, seconds > 0 ? 100.0 * search_seconds / seconds : 0.0, 1000.0 * step_seconds, loss_dense, loss_mocap,
      loss_time, weights[0].item<double>(), weights[1].item<double>(), weights[2].item<double>(), motion.tau[0][-1].item<double>(), yaw,
      residual_mm.size(), mean_finite(residual_mm));
}

}  // namespace motionspace
