#include "motionspace/analysis/morphology.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "motionspace/motion/motion.h"

namespace motionspace {

void MorphologyOptions::validate() const {
  if (components.empty()) throw std::invalid_argument("morphology: components must not be empty");
  for (auto c : components)
    if (c < 0) throw std::invalid_argument("morphology: components must be >= 0, got " + std::to_string(c));
  if (!(sigmas > 0) || !(epsilon > 0)) throw std::invalid_argument("morphology: sigmas and epsilon must be positive");
  if (!beta_std.empty() && beta_std.size() != components.size())
    throw std::invalid_argument("morphology: expected one beta_std per component, got " + std::to_string(beta_std.size()));
  for (double s : beta_std)
    if (!(s > 0) || !std::isfinite(s)) throw std::invalid_argument("morphology: beta_std must be positive and finite");
}

MorphologyEffect morphology_effect(CvaeImpl& model, BodyModelImpl& body, const torch::Tensor& z, const MorphologyOptions& o) {
  o.validate();
  TORCH_CHECK(z.dim() == 1 && z.size(0) == model.options().latent_dim(), "morphology_effect: expected z [", model.options().latent_dim(),
              "], got ", z.sizes());
  const int64_t NB = std::min<int64_t>(model.options().beta_dim(), body.num_betas());
  for (auto c : o.components)
    if (c >= NB) throw std::invalid_argument(fmt::format("morphology: component {} out of range: the decoder is conditioned on {} betas", c + 1, NB));
  torch::NoGradGuard no_grad;
  const bool was_training = model.is_training();
  model.eval();
  const auto dev = body.device();
  const int64_t C = static_cast<int64_t>(o.components.size());
  // 1. All βs in one batch: β̄, then per component β̄ − 3σ, β̄ + 3σ, β̄ − ε, β̄ + ε.
  auto centre = torch::zeros({NB}, torch::TensorOptions().device(dev));
  if (o.beta_mean.defined()) {
    const int64_t k = std::min<int64_t>(NB, o.beta_mean.size(0));
    centre.narrow(0, 0, k).copy_(o.beta_mean.narrow(0, 0, k));
  }
  auto betas = centre.unsqueeze(0).repeat({1 + 4 * C, 1});
  for (int64_t i = 0; i < C; ++i) {
    const double sd = o.beta_std.empty() ? 1.0 : o.beta_std[static_cast<size_t>(i)];
    const double values[4] = {-o.sigmas * sd, o.sigmas * sd, -o.epsilon * sd, o.epsilon * sd};
    for (int64_t s = 0; s < 4; ++s) betas[1 + 4 * i + s][o.components[static_cast<size_t>(i)]] += values[s];
  }
  auto m = model.decode(z.to(dev).unsqueeze(0).expand({betas.size(0), z.size(0)}), betas);
  // 2. Meshes on the decoded bodies (ours), on the mean body (for the gradient: motion only), and
  //    the mean body's decoded motion on the other bodies (the swap baseline).
  auto mean_body = betas[0].unsqueeze(0).expand_as(betas);
  auto ours = anchor_meshes(body, m.theta, m.gamma, betas);          // [1+4C,N,V,3]
  auto fixed = anchor_meshes(body, m.theta, m.gamma, mean_body);     // motion change only
  auto swap = anchor_meshes(body, m.theta[0].unsqueeze(0).expand_as(m.theta), m.gamma[0].unsqueeze(0).expand_as(m.gamma), betas);
  MorphologyEffect e;
  e.tau0 = m.tau[0].to(torch::kCPU);
  e.mesh0 = ours[0].to(torch::kCPU);
  for (int64_t i = 0; i < C; ++i) {
    MorphologyComponent r;
    r.component = o.components[static_cast<size_t>(i)];
    r.sigma = o.beta_std.empty() ? 1.0 : o.beta_std[static_cast<size_t>(i)];
    const int64_t b = 1 + 4 * i;
    // Central difference of the fixed-body meshes: [N,V,3] → norm [N,V], per unit β.
    auto dM = ((fixed[b + 3] - fixed[b + 2]) / (2 * o.epsilon * r.sigma)).to(torch::kCPU);  // [N,V,3]
    r.gradient = dM.norm(2, -1);
    r.gradient_local = (dM - dM.mean(1, true)).norm(2, -1);
    r.gradient_vertex = r.gradient_local.pow(2).mean(0).sqrt();
    for (int s = 0; s < 2; ++s) {
      r.ours[s] = ours[b + s].to(torch::kCPU);
      r.tau[s] = m.tau[b + s].to(torch::kCPU);
      r.swap[s] = swap[b + s].to(torch::kCPU);
      r.distance[s] = (r.ours[s] - r.swap[s]).norm(2, -1);
      r.distance_max_mm[s] = r.distance[s].max().item<double>() * 1000.0;
      r.distance_mean_mm[s] = r.distance[s].mean().item<double>() * 1000.0;
    }
    e.components.push_back(std::move(r));
  }
  model.train(was_training);
  return e;
}

std::string MorphologyEffect::brief_report() const {
  std::string s = fmt::format("morphology and motion: fixed z*, duration {:.3f} s at the mean shape\n", tau0[-1].item<double>());
  for (const auto& c : components)
    s += fmt::format("  beta_{} (sigma {:.3g}): max gradient {:.1f} mm per unit (articulation {:.1f}); ours vs body swap at -3 sigma: max {:.1f} mm, "
                     "mean {:.1f} mm; at +3 sigma: max {:.1f} mm, mean {:.1f} mm\n",
                     c.component + 1, c.sigma, c.gradient.max().item<double>() * 1000.0, c.gradient_local.max().item<double>() * 1000.0, c.distance_max_mm[0], c.distance_mean_mm[0],
                     c.distance_max_mm[1], c.distance_mean_mm[1]);
  return s;
}

double part_mean(const torch::Tensor& per_vertex, const torch::Tensor& weights, const std::vector<int64_t>& joints) {
  TORCH_CHECK(per_vertex.dim() == 1 && weights.dim() == 2 && weights.size(0) == per_vertex.size(0),
              "part_mean: expected per_vertex [V] and weights [V,J], got ", per_vertex.sizes(), " and ", weights.sizes());
  auto owner = std::get<1>(weights.to(torch::kCPU).max(1));
  auto in = torch::zeros_like(owner, torch::kBool);
  for (auto j : joints) in = in | (owner == j);
  if (!in.any().item<bool>()) return std::numeric_limits<double>::quiet_NaN();
  return per_vertex.to(torch::kCPU, torch::kDouble).masked_select(in).mean().item<double>();
}

}  // namespace motionspace
