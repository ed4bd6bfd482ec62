#include "motionspace/train/train_step.h"

#include <chrono>

#include "motionspace/motion/motion.h"
#include "motionspace/train/trainer.h"

namespace motionspace {
namespace {

/// (a − b)² summed over each motion's elements, averaged over the batch: the paper's (χ − χ̂)².
torch::Tensor sq_error(const torch::Tensor& a, const torch::Tensor& b) { return (a - b).pow(2).flatten(1).sum(1).mean(); }

}  // namespace

TrainStep::TrainStep(Cvae model, BodyModelImpl& body, const TrainConfig& config, const MotionStats& stats, torch::Device device)
    : model_(std::move(model)), body_(std::static_pointer_cast<BodyModelImpl>(body.shared_from_this())), config_(std::make_unique<TrainConfig>(config)), device_(device) {
  theta_std_ = stats.theta_std.to(device);
  gamma_std_ = stats.gamma_std.to(device);
  tau_std_ = stats.tau_std.to(device);
  const int64_t V = body_->num_vertices();
  if (config.spatial_vertices > 0 && config.spatial_vertices < V) {
    spatial_ids_ = torch::linspace(0, V - 1, config.spatial_vertices).round().to(torch::kLong).to(device);
    vertex_scale_ = static_cast<double>(V) / config.spatial_vertices;
  }
  model_->set_tap_shared_layer(config.gradnorm.enabled);
  start_phase(1);
}

TrainStep::~TrainStep() = default;

void TrainStep::start_phase(int phase) {
  TORCH_CHECK(phase == 1 || phase == 2, "TrainStep::start_phase: phase must be 1 or 2, got ", phase);
  phase_ = phase;
  optimizer_ = std::make_unique<FusedAdam>(model_->parameters(), torch::optim::AdamOptions(phase == 1 ? config_->lr : config_->lr_phase2));
  gradnorm_ = std::make_unique<GradNorm>(phase == 1 ? 3 : 2, config_->gradnorm, device_);
}

void TrainStep::set_learning_rate(double lr) {
  for (auto& g : optimizer_->param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
}

std::vector<std::string> TrainStep::weighted_terms() const {
  return phase_ == 1 ? std::vector<std::string>{"pose", "trans", "time"} : std::vector<std::string>{"spatial", "time"};
}

StepLosses TrainStep::phase1_losses(const CvaeOutput& out, const MotionBatch& batch) {
  const auto& m = out.motion;
  StepLosses s;
  s.parts["pose"] = sq_error(m.theta / theta_std_, batch.theta / theta_std_);
  s.parts["trans"] = sq_error(m.gamma / gamma_std_, batch.gamma / gamma_std_);
  s.parts["time"] = sq_error(m.tau / tau_std_, batch.tau / tau_std_);
  s.total = gradnorm_->weighted_sum({s.parts["pose"], s.parts["trans"], s.parts["time"]});
  return s;
}

StepLosses TrainStep::phase2_losses(const CvaeOutput& out, const MotionBatch& batch) {
  const auto& m = out.motion;
  StepLosses s;
  // Σ over anchors and vertices of ‖m − m̂‖², averaged over the batch (scaled to the full mesh when a subset is used).
  s.parts["spatial"] = anchor_mesh_squared_error(*body_, batch.theta, batch.gamma, m.theta, m.gamma, batch.betas, spatial_ids_).mean() * vertex_scale_;
  s.parts["time"] = sq_error(m.tau / tau_std_, batch.tau / tau_std_);
  s.total = gradnorm_->weighted_sum({s.parts["spatial"], s.parts["time"]});
  return s;
}

StepLosses TrainStep::run(const MotionBatch& batch) {
  auto out = model_->forward(batch.theta, batch.gamma, batch.tau, batch.betas);
  auto kl = kl_divergence(out.mu, out.logvar);
  if (config_->kl_squared) kl = kl.pow(2);
  StepLosses s = phase_ == 1 ? phase1_losses(out, batch) : phase2_losses(out, batch);
  s.parts["kl"] = kl;
  s.total = s.total + config_->kl_weight * kl;
  optimizer_->clear_gradients();
  s.total.backward();
  update_gradnorm(s);
  optimizer_->step_scaled(gradient_clip_scale(model_->parameters(), config_->grad_clip));
  return s;
}

void TrainStep::update_gradnorm(const StepLosses& losses) {
  if (!gradnorm_->enabled()) return;
  const auto t0 = std::chrono::steady_clock::now();
  // The heads (Θ 0, Γ 1, timing 2) each term's outputs leave the network by: its gradient at the
  // shared layer is theirs, since no other term reads those outputs.
  const auto& grads = model_->shared_layer_tap().head_gradients;
  auto sum = [&](std::initializer_list<size_t> heads) {
    torch::Tensor g;
    for (size_t h : heads)
      if (grads[h].defined()) g = g.defined() ? g + grads[h] : grads[h];
    return g;
  };
  const std::vector<torch::Tensor> term_gradients = phase_ == 1 ? std::vector<torch::Tensor>{sum({0}), sum({1}), sum({2})}
                                                                : std::vector<torch::Tensor>{sum({0, 1}), sum({2})};
  std::vector<torch::Tensor> values;
  for (const auto& n : weighted_terms()) values.push_back(losses.parts.at(n));
  gradnorm_->update(values, model_->shared_gradient_norms(term_gradients));
  last_gradnorm_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace motionspace
