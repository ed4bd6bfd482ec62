#include "motionspace/complete/completion.h"

#include <torch/optim/adam.h>

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "motionspace/complete/chamfer.h"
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

CompletionResult complete_motion(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& in, const CompletionOptions& o) {
  const auto t_start = Clock::now();
  o.validate();
  const int64_t N = model.options().num_anchors(), Z = model.options().latent_dim();
  in.validate(N, body.num_vertices());
  const int64_t k = std::min<int64_t>(model.options().beta_dim(), body.num_betas());
  const auto dev = body.device();
  const auto fopt = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  const bool was_training = model.is_training();
  model.eval();
  for (auto& p : model.parameters()) p.set_requires_grad(false);
  // 1. Observations on the device; one k-d tree per scan (built once).
  const int64_t F = static_cast<int64_t>(in.frames.size());
  auto I = torch::tensor(in.frames, torch::kLong).to(dev);
  std::vector<PointIndex> scans;
  int64_t dense_frames = 0;
  for (const auto& s : in.scans) {
    scans.emplace_back(s.to(fopt));  // on the device: no copies in the loop
    if (s.size(0) > 0) ++dense_frames;
  }
  const bool has_dense = dense_frames > 0;
  torch::Tensor markers, seen, vids;
  if (in.markers.defined() && in.markers.size(1) > 0) {
    markers = in.markers.to(fopt);
    seen = (in.marker_observed.defined() ? in.marker_observed : torch::ones({F, in.markers.size(1)}, torch::kBool)).to(dev).to(torch::kFloat);
    vids = in.marker_vertices.to(dev);
  }
  const bool has_mocap = markers.defined() && seen.sum().item<double>() > 0;
  const bool has_time = F >= 2 && !in.times.empty();
  torch::Tensor times;
  if (has_time) {
    times = torch::tensor(in.times, torch::kDouble).to(fopt);
    times = times - times[0];  // offsets from the first observed frame (the clock's origin is unknown)
  }
  if (!has_dense && !has_mocap && !has_time) throw std::invalid_argument("completion: nothing observed (all scans empty, no marker observed)");
  std::vector<int> term_ids;  // which of (dense, mocap, time) are present
  if (has_dense) term_ids.push_back(0);
  if (has_mocap) term_ids.push_back(1);
  if (has_time) term_ids.push_back(2);
  // Centroid of the observations (for the initial translation).
  torch::Tensor obs_centroid;
  {
    std::vector<torch::Tensor> pts;
    for (const auto& s : in.scans)
      if (s.size(0) > 0) pts.push_back(s.to(fopt));
    if (pts.empty() && has_mocap) pts.push_back(markers.reshape({-1, 3}).index({seen.reshape({-1}) > 0}));
    if (!pts.empty()) obs_centroid = torch::cat(pts).mean(0);
  }

  CompletionResult best;
  best.loss_total = std::numeric_limits<double>::infinity();
  double search = 0, step_time = 0;
  int steps = 0;
  auto gen = at::detail::createCPUGenerator(o.seed);
  auto meshes_at = [&](const torch::Tensor& z, const torch::Tensor& beta, const torch::Tensor& yaw, const torch::Tensor& trans) {
    auto m = apply_rigid(body, model.decode(z, beta), beta, yaw, trans);
    DecodedMotion obs{m.theta.index_select(1, I), m.gamma.index_select(1, I), m.tau};
    return std::pair{m, anchor_meshes(body, obs.theta, obs.gamma, beta)[0]};  // [F,V,3]
  };
  for (int start = 0; start <= o.restarts; ++start) {
    // 2. Variables: z, β, and the rigid transform.
    auto z = (start == 0 ? torch::zeros({1, Z}) : torch::randn({1, Z}, gen) * o.restart_std).to(fopt).requires_grad_(true);
    auto beta = torch::zeros({1, k}, fopt);
    if (in.initial_betas.defined()) beta.narrow(1, 0, std::min<int64_t>(k, in.initial_betas.size(0))).copy_(in.initial_betas.narrow(0, 0, std::min<int64_t>(k, in.initial_betas.size(0))));
    beta.requires_grad_(o.fit_betas);
    auto yaw = torch::zeros({1}, fopt), trans = torch::zeros({3}, fopt);
    if (o.rigid && obs_centroid.defined()) {
      torch::NoGradGuard ng;
      trans.copy_(obs_centroid - meshes_at(z, beta, yaw, trans).second.reshape({-1, 3}).mean(0));
    }
    yaw.requires_grad_(o.rigid);
    trans.requires_grad_(o.rigid);
    std::vector<torch::Tensor> params;
    params.push_back(z);
    if (o.fit_betas) params.push_back(beta);
    if (o.rigid) {
      params.push_back(yaw);
      params.push_back(trans);
    }
    torch::optim::Adam adam(params, torch::optim::AdamOptions(o.lr));
    GradNormOptions gno;
    gno.enabled = o.adaptive_weights && term_ids.size() > 1;
    GradNorm gradnorm(static_cast<int>(term_ids.size()), gno, dev);
    double terms[3] = {0, 0, 0};
    for (int it = 0; it < o.iterations; ++it) {
      const auto t0 = Clock::now();
      // 3. Decode, pose the observed anchors, and the three terms (Eq. 5–6).
      auto [m, M] = meshes_at(z, beta, yaw, trans);
      std::vector<torch::Tensor> losses;
      if (has_dense) {
        // Frames in turn, each frame's nearest-neighbour queries in parallel (measured faster
        // than parallel frames on 2 cores); on CUDA the searches stay on the device.
        torch::Tensor dense = torch::zeros({}, fopt);
        for (int64_t f = 0; f < F; ++f) {
          if (scans[static_cast<size_t>(f)].size() == 0) continue;
          const auto c = chamfer(M[f], scans[static_cast<size_t>(f)]);
          dense = dense + c.total();
          search += c.search_seconds;
        }
        losses.push_back(dense / static_cast<double>(dense_frames));
      }
      if (has_mocap) {
        auto Mv = M.index_select(1, vids);  // [F,K,3]
        losses.push_back(((Mv - markers).pow(2).sum(-1) * seen).sum() / seen.sum());
      }
      if (has_time) {
        auto tau = m.tau[0].index_select(0, I);
        losses.push_back((tau - tau[0] - times).pow(2).mean());
      }
      auto data = gno.enabled ? gradnorm.step(losses, z) : [&] { auto s = losses[0]; for (size_t q = 1; q < losses.size(); ++q) s = s + losses[q]; return s; }();
      auto loss = data + o.prior_z * z.pow(2).mean() + (o.fit_betas ? o.prior_beta * beta.pow(2).mean() : torch::zeros({}, fopt));
      adam.zero_grad();
      loss.backward();
      adam.step();
      for (size_t q = 0; q < losses.size(); ++q) terms[term_ids[q]] = losses[q].item<double>();
      step_time += since(t0);
      ++steps;
    }
    // 4. Keep the start whose data terms end lowest (unweighted: the same units for every start).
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
  // 5. The completed motion on every anchor, and per-frame residuals.
  torch::NoGradGuard no_grad;
  auto z = best.z.to(dev).unsqueeze(0), beta = best.betas.to(dev).unsqueeze(0);
  auto yaw = torch::full({1}, best.yaw, fopt), trans = best.translation.to(dev);
  auto m = apply_rigid(body, model.decode(z, beta), beta, yaw, trans);
  best.motion = {m.theta.to(torch::kCPU), m.gamma.to(torch::kCPU), m.tau.to(torch::kCPU)};
  best.vertices = anchor_meshes(body, m.theta, m.gamma, beta)[0].to(torch::kCPU);
  for (int64_t f = 0; f < F; ++f) {
    const auto Mi = best.vertices[in.frames[static_cast<size_t>(f)]];
    double sum = 0;
    int n = 0;
    if (!in.scans.empty() && in.scans[static_cast<size_t>(f)].size(0) > 0) {
      const auto P = in.scans[static_cast<size_t>(f)].to(torch::kCPU, torch::kFloat);
      sum += (P - Mi.index_select(0, nearest_neighbors(Mi, P))).norm(2, 1).mean().item<double>();
      ++n;
    }
    if (has_mocap) {
      auto s = seen[f].to(torch::kCPU);
      if (s.sum().item<double>() > 0) {
        auto d = (Mi.index_select(0, in.marker_vertices.to(torch::kCPU)) - in.markers[f].to(torch::kCPU, torch::kFloat)).norm(2, 1);
        sum += (d * s).sum().item<double>() / s.sum().item<double>();
        ++n;
      }
    }
    best.residual_mm.push_back(n > 0 ? 1000.0 * sum / n : std::numeric_limits<double>::quiet_NaN());
  }
  for (auto& p : model.parameters()) p.set_requires_grad(true);
  model.train(was_training);
  best.iterations = o.iterations;
  best.starts = o.restarts + 1;
  best.seconds = since(t_start);
  best.search_seconds = search;
  best.step_seconds = steps > 0 ? step_time / steps : 0.0;
  return best;
}

std::string CompletionResult::brief_report() const {
  double mean = 0;
  int n = 0;
  for (double r : residual_mm)
    if (std::isfinite(r)) mean += r, ++n;
  return fmt::format(
      "completion: {} starts x {} iterations (best: start {}), {:.1f} s ({:.0f} % in nearest-neighbour search, {:.1f} ms per step)\n"
      "  final terms: dense {:.3e} m², markers {:.3e} m², time {:.3e} s²; weights {:.2f} / {:.2f} / {:.2f}\n"
      "  duration {:.3f} s, yaw {:.3f} rad, mean residual over {} observed frames {:.1f} mm\n",
      starts, iterations, best_start, seconds, seconds > 0 ? 100.0 * search_seconds / seconds : 0.0, 1000.0 * step_seconds, loss_dense, loss_mocap,
      loss_time, weights[0].item<double>(), weights[1].item<double>(), weights[2].item<double>(), motion.tau[0][-1].item<double>(), yaw,
      residual_mm.size(), n > 0 ? mean / n : 0.0);
}

}  // namespace motionspace
