#include "motionspace/complete/completion.h"

#include <torch/optim/adam.h>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "motionspace/complete/chamfer.h"
#include "motionspace/complete/scan_simulation.h"
#include "motionspace/motion/motion.h"
#include "motionspace/motion/rotation.h"
#include "motionspace/train/gradnorm.h"

namespace motionspace {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

}  // namespace

void CompletionOptions::validate() const {
  if (iterations < 1) throw std::invalid_argument("completion: iterations must be >= 1");
  if (!(lr > 0)) throw std::invalid_argument("completion: lr must be positive");
  if (!(lr_final_fraction > 0 && lr_final_fraction <= 1)) throw std::invalid_argument("completion: lr_final_fraction must be in (0, 1]");
  if (restarts < 0) throw std::invalid_argument("completion: restarts must be >= 0");
  if (!(restart_std >= 0) || !(prior_z >= 0) || !(prior_beta >= 0)) throw std::invalid_argument("completion: restart_std and priors must be >= 0");
}

void CompletionInput::validate(int64_t num_anchors, int64_t num_vertices) const {
  const int64_t F = static_cast<int64_t>(frames.size());
  if (F == 0) throw std::invalid_argument("completion: no observed frames");
  for (int64_t f = 0; f < F; ++f) {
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
  return d;
}

torch::Tensor latent_prototypes(const torch::Tensor& codes, int64_t count) {
  TORCH_CHECK(codes.dim() == 2 && codes.size(0) > 0 && count >= 1, "latent_prototypes: expected codes [S,Z] and count >= 1, got ", codes.sizes());
  return codes.index_select(0, farthest_point_sampling(codes, std::min(count, codes.size(0))).to(codes.device()));
}

MotionDecoder MotionDecoder::from_pca(const PcaBaseline& pca, int64_t beta_dim) {
  MotionDecoder d;
  d.latent_dim = pca.components();
  d.beta_dim = beta_dim;
  d.decode = [&pca](const torch::Tensor& z, const torch::Tensor&) { return pca.decode(z * pca.coefficient_std()); };
  return d;
}

ObservationTerms::ObservationTerms(const CompletionInput& in, torch::Device dev, bool coverage_weighted) : coverage_weighted_(coverage_weighted) {
  const auto fopt = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  const int64_t F = static_cast<int64_t>(in.frames.size());
  std::vector<torch::Tensor> pts;
  for (const auto& s : in.scans) {
    scans_.emplace_back(s.to(fopt));  // on the device: no copies in the loop
    if (s.size(0) > 0) ++dense_frames_, pts.push_back(scans_.back().points());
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
  }
  if (!pts.empty()) centroid_ = torch::cat(pts).mean(0);
}

torch::Tensor ObservationTerms::dense(const torch::Tensor& M) {
  TORCH_CHECK(M.dim() == 3 && M.size(0) == static_cast<int64_t>(scans_.size()), "ObservationTerms::dense: expected [", scans_.size(),
              ",V,3], got ", M.sizes());
  return chamfer_frames(M, scans_, &search_seconds, coverage_weighted_).sum() / static_cast<double>(std::max<int64_t>(dense_frames_, 1));
}

torch::Tensor ObservationTerms::mocap(const torch::Tensor& M) const {
  auto Mv = M.index_select(1, vids_);  // [F,K,3]
  return ((Mv - markers_).pow(2).sum(-1) * seen_).sum() / seen_.sum();
}

torch::Tensor ObservationTerms::time(const torch::Tensor& tau) const { return (tau - tau[0] - times_).pow(2).mean(); }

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
  auto I = torch::tensor(in.frames, torch::kLong).to(dev);
  ObservationTerms obs(in, dev, o.coverage_weighted);
  if (!obs.has_dense() && !obs.has_mocap() && !obs.has_time())
    throw std::invalid_argument("completion: nothing observed (all scans empty, no marker observed)");
  std::vector<int> term_ids;
  if (obs.has_dense()) term_ids.push_back(0);
  if (obs.has_mocap()) term_ids.push_back(1);
  if (obs.has_time()) term_ids.push_back(2);

  double step_time = 0;
  int steps = 0;
  auto gen = at::detail::createCPUGenerator(o.seed);
  auto meshes_at = [&](const torch::Tensor& z, const torch::Tensor& beta, const torch::Tensor& yaw, const torch::Tensor& trans) {
    auto m = apply_rigid(body, decoder.decode(z, beta), beta, yaw, trans);
    return std::pair{m, anchor_meshes(body, m.theta.index_select(1, I), m.gamma.index_select(1, I), beta)[0]};  // [F,V,3]
  };
  // The present terms of Eq. 6, in the order of term_ids.
  auto data_terms = [&](const DecodedMotion& m, const torch::Tensor& M) {
    std::vector<torch::Tensor> losses;
    if (obs.has_dense()) losses.push_back(obs.dense(M));
    if (obs.has_mocap()) losses.push_back(obs.mocap(M));
    if (obs.has_time()) losses.push_back(obs.time(m.tau[0].index_select(0, I)));
    return losses;
  };
  // 2. The starts: z = 0 and random draws, or the lowest of z = 0 and the candidates.
  std::vector<torch::Tensor> starts;
  auto beta0 = torch::zeros({1, k}, fopt);
  if (in.initial_betas.defined()) {
    const int64_t kb = std::min<int64_t>(k, in.initial_betas.size(0));
    beta0.narrow(1, 0, kb).copy_(in.initial_betas.narrow(0, 0, kb));
  }
  if (in.candidates.defined() && in.candidates.size(0) > 0) {
    TORCH_CHECK(in.candidates.dim() == 2 && in.candidates.size(1) == Z, "complete_motion: expected candidates [C,", Z, "], got ", in.candidates.sizes());
    torch::NoGradGuard ng;
    auto C = torch::cat({torch::zeros({1, Z}, fopt), in.candidates.to(fopt)});
    std::vector<std::pair<double, int64_t>> scored;
    for (int64_t c = 0; c < C.size(0); ++c) {
      auto z = C.narrow(0, c, 1);
      auto yaw = torch::zeros({1}, fopt), trans = torch::zeros({3}, fopt);
      if (o.rigid && obs.centroid().defined()) trans = obs.centroid() - meshes_at(z, beta0, yaw, trans).second.reshape({-1, 3}).mean(0);
      auto [m, M] = meshes_at(z, beta0, yaw, trans);
      double score = 0;
      for (const auto& l : data_terms(m, M)) score += l.item<double>();
      scored.emplace_back(score, c);
    }
    std::sort(scored.begin(), scored.end());
    for (int s = 0; s <= o.restarts && s < static_cast<int>(scored.size()); ++s) starts.push_back(C.narrow(0, scored[static_cast<size_t>(s)].second, 1).clone());
  } else {
    starts.push_back(torch::zeros({1, Z}, fopt));
    for (int s = 0; s < o.restarts; ++s) starts.push_back((torch::randn({1, Z}, gen) * o.restart_std).to(fopt));
  }

  CompletionResult best;
  best.loss_total = std::numeric_limits<double>::infinity();
  for (int start = 0; start < static_cast<int>(starts.size()); ++start) {
    // 3. Variables: z, β, and the rigid transform.
    auto z = starts[static_cast<size_t>(start)].clone().requires_grad_(true);
    auto beta = beta0.clone().requires_grad_(o.fit_betas);
    auto yaw = torch::zeros({1}, fopt), trans = torch::zeros({3}, fopt);
    if (o.rigid && obs.centroid().defined()) {
      torch::NoGradGuard ng;
      trans.copy_(obs.centroid() - meshes_at(z, beta, yaw, trans).second.reshape({-1, 3}).mean(0));
    }
    yaw.requires_grad_(o.rigid);
    trans.requires_grad_(o.rigid);
    std::vector<torch::Tensor> params{z};
    if (o.fit_betas) params.push_back(beta);
    if (o.rigid) params.push_back(yaw), params.push_back(trans);
    torch::optim::Adam adam(params, torch::optim::AdamOptions(o.lr));
    GradNormOptions gno;
    gno.enabled = o.adaptive_weights && term_ids.size() > 1;
    gno.min_weight = 1e-3;  // the completion's measurements (docs/completion.md) were taken with this floor
    GradNorm gradnorm(static_cast<int>(term_ids.size()), gno, dev);
    double terms[3] = {0, 0, 0};
    for (int it = 0; it < o.iterations; ++it) {
      const auto t0 = Clock::now();
      // 4. Decode, pose the observed anchors, and the three terms (Eq. 5–6).
      auto [m, M] = meshes_at(z, beta, yaw, trans);
      const auto losses = data_terms(m, M);
      auto data = gno.enabled ? gradnorm.step(losses, {M, m.tau}, z) : [&] { auto s = losses[0]; for (size_t q = 1; q < losses.size(); ++q) s = s + losses[q]; return s; }();
      auto loss = data + o.prior_z * z.pow(2).mean() + (o.fit_betas ? o.prior_beta * beta.pow(2).mean() : torch::zeros({}, fopt));
      adam.zero_grad();
      loss.backward();
      const double progress = o.iterations > 1 ? static_cast<double>(it) / (o.iterations - 1) : 1.0;
      for (auto& g : adam.param_groups())
        static_cast<torch::optim::AdamOptions&>(g.options()).lr(o.lr * (o.lr_final_fraction + (1 - o.lr_final_fraction) * 0.5 * (1 + std::cos(M_PI * progress))));
      adam.step();
      // The last step's terms, read once (a host copy every step would sync a CUDA device).
      if (it + 1 == o.iterations)
        for (size_t q = 0; q < losses.size(); ++q) terms[term_ids[q]] = losses[q].item<double>();
      step_time += since(t0);
      ++steps;
    }
    // 5. Keep the start whose data terms end lowest (unweighted: the same units for every start).
    const double total = terms[0] + terms[1] + terms[2];
    if (total < best.loss_total) {
      best.loss_total = total;
      best.loss_dense = terms[0];
      best.loss_mocap = terms[1];
      best.loss_time = terms[2];
      best.best_start = start;
      best.z = z.detach().to(torch::kCPU).squeeze(0);
      best.betas = beta.detach().to(torch::kCPU).squeeze(0);
      best.yaw = yaw.item<double>();
      best.translation = trans.detach().to(torch::kCPU);
      auto w = torch::zeros({3});
      auto gw = gradnorm.weights().to(torch::kCPU);
      for (size_t q = 0; q < term_ids.size(); ++q) w[term_ids[q]] = gno.enabled ? gw[static_cast<int64_t>(q)].item<float>() : 1.0f;
      best.weights = w;
    }
  }
  // 6. The completed motion on every anchor, and per-frame residuals.
  torch::NoGradGuard no_grad;
  auto z = best.z.to(dev).unsqueeze(0), beta = best.betas.to(dev).unsqueeze(0);
  auto yaw = torch::full({1}, best.yaw, fopt), trans = best.translation.to(dev);
  auto m = apply_rigid(body, decoder.decode(z, beta), beta, yaw, trans);
  best.motion = {m.theta.to(torch::kCPU), m.gamma.to(torch::kCPU), m.tau.to(torch::kCPU)};
  auto V = anchor_meshes(body, m.theta, m.gamma, beta)[0];  // [N,V,3]
  best.residual_mm = obs.residual_mm(V.index_select(0, I));
  best.vertices = V.to(torch::kCPU);
  best.iterations = o.iterations;
  best.starts = static_cast<int>(starts.size());
  best.seconds = since(t_start);
  best.search_seconds = obs.search_seconds;
  best.step_seconds = steps > 0 ? step_time / steps : 0.0;
  return best;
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
