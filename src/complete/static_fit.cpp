#include "motionspace/complete/static_fit.h"

#include <torch/optim/adam.h>

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/motion/motion.h"

namespace motionspace {

void StaticFitOptions::validate() const {
  if (iterations < 1) throw std::invalid_argument("static fit: iterations must be >= 1");
  if (!(lr > 0)) throw std::invalid_argument("static fit: lr must be positive");
  if (num_betas < 0) throw std::invalid_argument("static fit: num_betas must be >= 0");
  if (!(prior_pose >= 0) || !(prior_beta >= 0)) throw std::invalid_argument("static fit: priors must be >= 0");
}

StaticFitResult fit_static_frames(BodyModelImpl& body, const CompletionInput& in, const StaticFitOptions& o, const StaticFitStart& start) {
  using Clock = std::chrono::steady_clock;
  const auto t_start = Clock::now();
  o.validate();
  in.validate(std::numeric_limits<int64_t>::max(), body.num_vertices());
  const auto dev = body.device();
  const auto fopt = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  const int64_t F = static_cast<int64_t>(in.frames.size()), J = kSmplJoints, k = std::min<int64_t>(o.num_betas, body.num_betas());
  // 1. Every frame must be observed; its centroid places the rest body.
  ObservationTerms obs(in, dev, /*coverage_weighted=*/true);  // the same Chamfer objective as the completion
  auto centroid = torch::zeros({F, 3}, fopt);
  for (int64_t f = 0; f < F; ++f) {
    std::vector<torch::Tensor> pts;
    if (!in.scans.empty() && in.scans[static_cast<size_t>(f)].size(0) > 0) pts.push_back(in.scans[static_cast<size_t>(f)].to(fopt));
    if (in.markers.defined() && in.markers.size(1) > 0) {
      auto seen = in.marker_observed.defined() ? in.marker_observed[f] : torch::ones({in.markers.size(1)}, torch::kBool);
      if (seen.any().item<bool>()) pts.push_back(in.markers[f].index({seen}).to(fopt));
    }
    if (pts.empty()) throw std::invalid_argument(fmt::format("static fit: frame {} (anchor {}) has no points and no marker", f, in.frames[static_cast<size_t>(f)]));
    centroid[f] = torch::cat(pts).mean(0);
  }
  // 2. Variables: the given start, else the rest pose (identity rotations) translated onto the observations, mean shape.
  auto identity6 = matrix_to_rotation_6d(torch::eye(3, fopt)).reshape({1, 1, 6});
  const auto theta0 = start.theta.defined() ? start.theta.to(fopt) : identity6.expand({F, J, 6}).clone();
  TORCH_CHECK(theta0.sizes() == torch::IntArrayRef({F, J, 6}), "fit_static_frames: start theta: expected [", F, ",", J, ",6], got ", theta0.sizes());
  auto theta = theta0.clone().requires_grad_(true);
  auto beta = torch::zeros({F, k}, fopt);
  if (start.betas.defined() && k > 0) {
    const int64_t kb = std::min<int64_t>(k, start.betas.size(1));
    beta.narrow(1, 0, kb).copy_(start.betas.narrow(1, 0, kb));
  }
  beta.requires_grad_(k > 0);
  auto gamma = torch::zeros({F, 3}, fopt);
  if (start.gamma.defined()) {
    gamma.copy_(start.gamma);
  } else {
    torch::NoGradGuard ng;
    auto M0 = anchor_meshes(body, theta.unsqueeze(0), gamma.unsqueeze(0), torch::zeros({1, k}, fopt)).squeeze(0);
    gamma.copy_(centroid - M0.mean(1));
  }
  gamma.requires_grad_(true);
  std::vector<torch::Tensor> params{theta, gamma};
  if (k > 0) params.push_back(beta);
  torch::optim::Adam adam(params, torch::optim::AdamOptions(o.lr));
  // 3. Adam on the data terms of every frame at once (fixed unit weights: both are m²).
  StaticFitResult r;
  torch::Tensor M;
  for (int it = 0; it < o.iterations; ++it) {
    // Frames as a batch of one-anchor motions, each with its own β: [F,1,…] → [F,V,3].
    M = anchor_meshes(body, theta.unsqueeze(1), gamma.unsqueeze(1), beta).squeeze(1);
    auto loss = o.prior_pose * (theta - theta0).pow(2).mean() + (k > 0 ? o.prior_beta * beta.pow(2).mean() : torch::zeros({}, fopt));
    torch::Tensor dense, mocap;
    if (obs.has_dense()) loss = loss + (dense = obs.dense(M));
    if (obs.has_mocap()) loss = loss + (mocap = obs.mocap(M));
    adam.zero_grad();
    loss.backward();
    adam.step();
    if (it + 1 == o.iterations) {  // read once: a host copy every step would sync a CUDA device
      r.loss_dense = dense.defined() ? dense.item<double>() : 0.0;
      r.loss_mocap = mocap.defined() ? mocap.item<double>() : 0.0;
    }
  }
  // 4. The fitted meshes and their residuals.
  torch::NoGradGuard no_grad;
  M = anchor_meshes(body, theta.unsqueeze(1), gamma.unsqueeze(1), beta).squeeze(1);
  r.residual_mm = obs.residual_mm(M);
  r.theta = theta.detach().to(torch::kCPU);
  r.gamma = gamma.detach().to(torch::kCPU);
  r.betas = beta.detach().to(torch::kCPU);
  r.vertices = M.to(torch::kCPU);
  r.iterations = o.iterations;
  r.search_seconds = obs.search_seconds;
  r.seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
  return r;
}

std::string StaticFitResult::brief_report() const {
  return fmt::format("static fit: {} frames x {} iterations, {:.1f} s ({:.0f} % in nearest-neighbour search); final dense {:.3e} m², markers {:.3e} m²; mean residual {:.1f} mm\n",
                     residual_mm.size(), iterations, seconds, seconds > 0 ? 100.0 * search_seconds / seconds : 0.0, loss_dense, loss_mocap,
                     mean_finite(residual_mm));
}

}  // namespace motionspace
