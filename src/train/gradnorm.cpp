#include "motionspace/train/gradnorm.h"

#include <torch/csrc/autograd/autograd.h>
#include <torch/optim/adam.h>
#include <torch/serialize/archive.h>

#include <chrono>
#include <stdexcept>

namespace motionspace {

void GradNormOptions::validate() const {
  if (!(alpha >= 0 && alpha <= 10)) throw std::invalid_argument("gradnorm: alpha must be in [0, 10]");
  if (!(lr > 0 && lr < 10)) throw std::invalid_argument("gradnorm: lr must be in (0, 10)");
  if (!(min_weight > 0 && min_weight < 1)) throw std::invalid_argument("gradnorm: min_weight must be in (0, 1)");
}

GradNorm::GradNorm(int num_terms, const GradNormOptions& options, torch::Device device) : options_(options) {
  options.validate();
  weights_ = torch::ones({num_terms}, torch::TensorOptions().device(device)).requires_grad_(true);
  optimizer_ = std::make_unique<torch::optim::Adam>(std::vector<torch::Tensor>{weights_}, torch::optim::AdamOptions(options.lr));
}

GradNorm::~GradNorm() = default;

namespace {
using Clock = std::chrono::steady_clock;

/// ∂L/∂outputs for each loss (undefined where an output does not enter the loss).
std::vector<std::vector<torch::Tensor>> output_gradients(const std::vector<torch::Tensor>& losses, const std::vector<torch::Tensor>& outputs) {
  std::vector<std::vector<torch::Tensor>> g;
  for (const auto& l : losses)
    g.push_back(torch::autograd::grad({l}, outputs, {}, /*retain_graph=*/true, /*create_graph=*/false, /*allow_unused=*/true));
  return g;
}

/// ‖∂L/∂W‖ from the loss's output gradients: one backward pass from the outputs to W.
torch::Tensor shared_gradient_norm(const std::vector<torch::Tensor>& outputs, const std::vector<torch::Tensor>& output_grads,
                                   const torch::Tensor& shared) {
  std::vector<torch::Tensor> used, grads;
  for (size_t t = 0; t < outputs.size(); ++t)
    if (output_grads[t].defined()) {
      used.push_back(outputs[t]);
      grads.push_back(output_grads[t]);
    }
  if (used.empty()) return torch::zeros({}, shared.options());
  auto g = torch::autograd::grad(used, {shared}, grads, /*retain_graph=*/true, /*create_graph=*/false, /*allow_unused=*/true)[0];
  return g.defined() ? g.norm() : torch::zeros({}, shared.options());
}
}  // namespace

torch::Tensor GradNorm::step(const std::vector<torch::Tensor>& losses, const std::vector<torch::Tensor>& outputs, const torch::Tensor& shared) {
  const int64_t T = weights_.size(0);
  TORCH_CHECK(static_cast<int64_t>(losses.size()) == T, "GradNorm::step: expected ", T, " losses, got ", losses.size());
  auto L = torch::stack(losses).detach();
  if (!options_.enabled) {
    torch::Tensor total = losses[0];
    for (int64_t i = 1; i < T; ++i) total = total + losses[static_cast<size_t>(i)];
    return total;
  }
  // 1. ∂Lᵢ/∂outputs: the only pass through what lies between the outputs and the losses.
  const auto dL = output_gradients(losses, outputs);
  const auto t0 = Clock::now();
  if (!initial_.defined()) initial_ = L.clamp_min(1e-12).clone();
  // 2. gᵢ = ‖∂Lᵢ/∂W‖ (so Gᵢ = wᵢ gᵢ), through the network only.
  std::vector<torch::Tensor> g;
  for (const auto& grads : dL) g.push_back(shared_gradient_norm(outputs, grads, shared));
  auto gn = torch::stack(g);
  // 3. Targets from the relative inverse training rates.
  auto w = weights_.detach();
  auto G = w * gn;
  auto ratio = L / initial_;
  auto r = ratio / ratio.mean().clamp_min(1e-12);
  auto target = G.mean() * r.pow(options_.alpha);
  // 4. ∂ Σ|Gᵢ − targetᵢ| / ∂wᵢ = sign(Gᵢ − targetᵢ)·gᵢ; Adam step; positive, renormalised.
  optimizer_->zero_grad();
  weights_.mutable_grad() = torch::sign(G - target) * gn;
  optimizer_->step();
  {
    torch::NoGradGuard no_grad;
    // Floor, then renormalise: the floor holds after renormalising when the others give way.
    for (int pass = 0; pass < 3; ++pass) {
      weights_.clamp_(options_.min_weight);
      weights_.mul_(static_cast<double>(T) / weights_.sum());
    }
  }
  last_overhead_ = std::chrono::duration<double>(Clock::now() - t0).count();
  // 5. Σ_t ⟨outputs_t, Σᵢ wᵢ ∂Lᵢ/∂outputs_t⟩ has the gradient of Σ wᵢ Lᵢ; shifted to its value.
  w = weights_.detach();
  torch::Tensor surrogate = torch::zeros({}, L.options());
  for (size_t t = 0; t < outputs.size(); ++t) {
    torch::Tensor G_t;
    for (int64_t i = 0; i < T; ++i) {
      const auto& d = dL[static_cast<size_t>(i)][t];
      if (d.defined()) G_t = G_t.defined() ? G_t + w[i] * d : w[i] * d;
    }
    if (G_t.defined()) surrogate = surrogate + (outputs[t] * G_t).sum();
  }
  return (w * L).sum() + (surrogate - surrogate.detach());
}

void GradNorm::save(torch::serialize::OutputArchive& archive) const {
  archive.write("gradnorm_weights", weights_.detach());
  archive.write("gradnorm_initial", initial_.defined() ? initial_ : torch::empty({0}));
  torch::serialize::OutputArchive opt;
  optimizer_->save(opt);
  archive.write("gradnorm_optimizer", opt);
}

void GradNorm::load(torch::serialize::InputArchive& archive) {
  torch::Tensor w, init;
  archive.read("gradnorm_weights", w);
  archive.read("gradnorm_initial", init);
  TORCH_CHECK(w.sizes() == weights_.sizes(), "GradNorm::load: expected ", weights_.size(0), " weights, got ", w.sizes());
  {
    torch::NoGradGuard no_grad;
    weights_.copy_(w);
  }
  initial_ = init.numel() ? init.to(weights_.device()) : torch::Tensor();
  torch::serialize::InputArchive opt;
  archive.read("gradnorm_optimizer", opt);
  optimizer_->load(opt);
}

}  // namespace motionspace
