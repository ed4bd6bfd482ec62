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
}

GradNorm::GradNorm(int num_terms, const GradNormOptions& options, torch::Device device) : options_(options) {
  options.validate();
  weights_ = torch::ones({num_terms}, torch::TensorOptions().device(device)).requires_grad_(true);
  optimizer_ = std::make_unique<torch::optim::Adam>(std::vector<torch::Tensor>{weights_}, torch::optim::AdamOptions(options.lr));
}

GradNorm::~GradNorm() = default;

torch::Tensor GradNorm::step(const std::vector<torch::Tensor>& losses, const torch::Tensor& shared) {
  const int64_t T = weights_.size(0);
  TORCH_CHECK(static_cast<int64_t>(losses.size()) == T, "GradNorm::step: expected ", T, " losses, got ", losses.size());
  auto L = torch::stack(losses).detach();
  if (options_.enabled) {
    const auto t0 = std::chrono::steady_clock::now();
    if (!initial_.defined()) initial_ = L.clamp_min(1e-12).clone();
    // 1. gᵢ = ‖∂Lᵢ/∂W‖ (so Gᵢ = wᵢ gᵢ).
    std::vector<torch::Tensor> g;
    for (const auto& l : losses) {
      auto grad = torch::autograd::grad({l}, {shared}, {}, /*retain_graph=*/true, /*create_graph=*/false, /*allow_unused=*/true)[0];
      g.push_back(grad.defined() ? grad.norm() : torch::zeros({}, L.options()));
    }
    auto gn = torch::stack(g);
    // 2. Targets from the relative inverse training rates.
    auto w = weights_.detach();
    auto G = w * gn;
    auto ratio = L / initial_;
    auto r = ratio / ratio.mean().clamp_min(1e-12);
    auto target = G.mean() * r.pow(options_.alpha);
    // 3. ∂ Σ|Gᵢ − targetᵢ| / ∂wᵢ = sign(Gᵢ − targetᵢ)·gᵢ; Adam step; positive, renormalised.
    optimizer_->zero_grad();
    weights_.mutable_grad() = torch::sign(G - target) * gn;
    optimizer_->step();
    {
      torch::NoGradGuard no_grad;
      weights_.clamp_(1e-3);
      weights_.mul_(static_cast<double>(T) / weights_.sum());
    }
    last_overhead_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  auto w = weights_.detach();
  torch::Tensor total = w[0] * losses[0];
  for (int64_t i = 1; i < T; ++i) total = total + w[i] * losses[static_cast<size_t>(i)];
  return total;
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
