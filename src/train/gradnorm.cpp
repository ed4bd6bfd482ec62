#include "motionspace/train/gradnorm.h"

#include <torch/optim/adam.h>
#include <torch/serialize/archive.h>

#include <stdexcept>

namespace motionspace {

const OptionTable<GradNormOptions>& GradNormOptions::table() {
  static const OptionTable<GradNormOptions> t = [] {
    OptionTable<GradNormOptions> t;
    t.add("alpha", &GradNormOptions::alpha, "asymmetry α of GradNorm").range(0, 10);
    t.add("lr", &GradNormOptions::lr, "learning rate of the loss weights").range(0, 10, "()");
    t.add("enabled", &GradNormOptions::enabled, "adapt the loss weights (false: fixed at 1)").cli("off");
    t.add("min_weight", &GradNormOptions::min_weight, "floor of every loss weight").range(0, 1, "()");
    return t;
  }();
  return t;
}

void GradNormOptions::validate() const { table().check_all(*this, "gradnorm"); }

GradNorm::GradNorm(int num_terms, const GradNormOptions& options, torch::Device device) : options_(options) {
  options.validate();
  weights_ = torch::ones({num_terms}, torch::TensorOptions().device(device)).requires_grad_(true);
  optimizer_ = std::make_unique<torch::optim::Adam>(std::vector<torch::Tensor>{weights_}, torch::optim::AdamOptions(options.lr));
}

GradNorm::~GradNorm() = default;

torch::Tensor GradNorm::weighted_sum(const std::vector<torch::Tensor>& losses) const {
  const int64_t T = weights_.size(0);
  TORCH_CHECK(static_cast<int64_t>(losses.size()) == T, "GradNorm::weighted_sum: expected ", T, " losses, got ", losses.size());
  auto w = weights_.detach();
  torch::Tensor total = w[0] * losses[0];
  for (int64_t i = 1; i < T; ++i) total = total + w[i] * losses[static_cast<size_t>(i)];
  return total;
}

void GradNorm::update(const std::vector<torch::Tensor>& losses, const torch::Tensor& weighted_gradient_norms) {
  const int64_t T = weights_.size(0);
  TORCH_CHECK(static_cast<int64_t>(losses.size()) == T && weighted_gradient_norms.numel() == T, "GradNorm::update: expected ", T,
              " losses and norms, got ", losses.size(), " and ", weighted_gradient_norms.sizes());
  if (!options_.enabled) return;
  torch::NoGradGuard no_grad;
  auto L = torch::stack(losses).detach().to(weights_.device()).flatten();
  auto G = weighted_gradient_norms.detach().to(weights_.device()).flatten();
  if (!initial_.defined()) initial_ = L.clamp_min(1e-12).clone();
  // 1. gᵢ = ‖∇_W Lᵢ‖ of the weights the step used; targets from the relative inverse training rates.
  auto w = weights_.detach();
  auto g = G / w;
  auto ratio = L / initial_;
  auto r = ratio / ratio.mean().clamp_min(1e-12);
  auto target = G.mean() * r.pow(options_.alpha);
  // 2. ∂ Σ|Gᵢ − targetᵢ| / ∂wᵢ = sign(Gᵢ − targetᵢ)·gᵢ; Adam step; positive, renormalised.
  optimizer_->zero_grad();
  weights_.mutable_grad() = torch::sign(G - target) * g;
  optimizer_->step();
  // Floor, then renormalise: the floor holds after renormalising when the others give way.
  for (int pass = 0; pass < 3; ++pass) {
    weights_.clamp_(options_.min_weight);
    weights_.mul_(static_cast<double>(T) / weights_.sum());
  }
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
