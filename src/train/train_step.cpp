#include "motionspace/train/train_step.h"

#include <chrono>

#include "motionspace/geometry/rotation.h"
#include "motionspace/motion/motion.h"
#include "motionspace/train/foot_terms.h"
#include "motionspace/train/trainer.h"

namespace motionspace {
namespace {

/// (a − b)² summed over each motion's elements, averaged over the batch: the paper's (χ − χ̂)².
torch::Tensor sq_error(const torch::Tensor& a, const torch::Tensor& b) { return (a - b).pow(2).flatten(1).sum(1).mean(); }

/// Joint positions of motions at their anchors. @param[in] theta [B,N,J,6] @param[in] gamma [B,N,3] @return [B,N,J,3]
torch::Tensor anchor_joints(BodyModelImpl& body, const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& betas) {
  const auto one_vertex = torch::zeros({1}, torch::TensorOptions().dtype(torch::kLong).device(betas.device()));
  return body.forward_sequences(betas, rotation_6d_to_matrix(theta), gamma, one_vertex).joints;
}

}  // namespace

TrainStep::TrainStep(Cvae model, BodyModelImpl& body, const TrainConfig& config, const MotionStats& stats, torch::Device device,
                     std::shared_ptr<Communicator> communicator)
    : model_(std::move(model)),
      body_(std::static_pointer_cast<BodyModelImpl>(body.shared_from_this())),
      config_(std::make_unique<TrainConfig>(config)),
      device_(device),
      communicator_(std::move(communicator)) {
  theta_std_ = stats.theta_std.to(device);
  gamma_std_ = stats.gamma_std.to(device);
  tau_std_ = stats.tau_std.to(device);
  const int64_t V = body_->num_vertices();
  if (config.spatial_vertices > 0 && config.spatial_vertices < V) {
    spatial_ids_ = torch::linspace(0, V - 1, config.spatial_vertices).round().to(torch::kLong).to(device);
    vertex_scale_ = static_cast<double>(V) / config.spatial_vertices;
  }
  model_->set_tap_shared_layer(config.gradnorm.enabled);
  foot_joints_ = torch::tensor({7, 8, 10, 11}, torch::TensorOptions().dtype(torch::kLong).device(device));
  if (config.stance_weight > 0) foot_vertex_ids_ = foot_vertex_ids(*body_).to(device);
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
  if (config_->stance_weight > 0) {
    // The reconstructions' feet where the data's are down: contact from the training motion.
    torch::Tensor data_feet;
    {
      torch::NoGradGuard labels_only;
      data_feet = body_->forward_sequences(batch.betas, rotation_6d_to_matrix(batch.theta), batch.gamma, foot_vertex_ids_).vertices;
    }
    const auto feet = body_->forward_sequences(batch.betas, rotation_6d_to_matrix(m.theta), m.gamma, foot_vertex_ids_).vertices;
    s.parts["stance"] = foot_stance_loss(feet, data_feet, m.tau);
    s.total = s.total + config_->stance_weight * s.parts["stance"];
  }
  if (config_->contact_weight > 0 || config_->skate_weight > 0) {
    // On decodes between two training motions of the batch (z mixed with a uniform weight, the
    // first motion's body), where samples and interpolations are decoded, away from any training
    // code. This decode records no GradNorm tap: the tap's head gradients stay the weighted terms'.
    auto lambda = torch::rand({out.z.size(0), 1}, out.z.options());
    auto z_mixed = lambda * out.z + (1 - lambda) * out.z.roll(1, 0);
    struct TapOff {  // restored however the decode ends
      CvaeImpl& model;
      bool on;
      ~TapOff() { model.set_tap_shared_layer(on); }
    } tap_off{*model_, config_->gradnorm.enabled};
    model_->set_tap_shared_layer(false);
    const DecodedMotion mixed = model_->decode(z_mixed, batch.betas);
    const auto joints = anchor_joints(*body_, mixed.theta, mixed.gamma, batch.betas);
    if (config_->contact_weight > 0) {
      s.parts["contact"] = foot_contact_loss(joints, mixed.tau, foot_joints_);
      s.total = s.total + config_->contact_weight * s.parts["contact"];
    }
    if (config_->skate_weight > 0) {
      s.parts["skate"] = foot_skate_loss(joints, mixed.tau, foot_joints_);
      s.total = s.total + config_->skate_weight * s.parts["skate"];
    }
  }
  return s;
}

StepLosses TrainStep::run(const MotionBatch& batch) {
  const int64_t global_rows = batch.theta.size(0);
  // ε for the whole global batch: a rank's rows get what one process would draw for them, and
  // every rank's generator stays in step.
  const auto eps = torch::randn({global_rows, model_->options().latent_dim()}, theta_std_.options());
  const int world = communicator_ ? communicator_->world_size() : 1;
  const BatchShard shard = BatchShard::of(global_rows, communicator_ ? communicator_->rank() : 0, world);
  // A rank left without rows (a last batch smaller than the world) computes row 0 at weight 0,
  // so that every rank runs the same collectives.
  const int64_t begin = shard.count > 0 ? shard.begin : 0, rows = std::max<int64_t>(shard.count, 1);
  const double share = static_cast<double>(shard.count) / static_cast<double>(global_rows);
  auto rows_of = [&](const torch::Tensor& t) { return world == 1 ? t : t.narrow(0, begin, rows); };
  const MotionBatch local{rows_of(batch.theta), rows_of(batch.gamma), rows_of(batch.tau), rows_of(batch.betas)};

  auto out = model_->forward(local.theta, local.gamma, local.tau, local.betas, rows_of(eps));
  auto kl = kl_divergence(out.mu, out.logvar);
  if (config_->kl_squared) kl = kl.pow(2);
  StepLosses s = phase_ == 1 ? phase1_losses(out, local) : phase2_losses(out, local);
  s.parts["kl"] = kl;
  s.total = s.total + config_->kl_weight * kl;
  optimizer_->clear_gradients();
  (world == 1 ? s.total : s.total * share).backward();
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<torch::Tensor> term_gradients = gradnorm_->enabled() ? term_shared_gradients() : std::vector<torch::Tensor>{};
  double gradnorm_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (communicator_) reduce_across_ranks(s, share, term_gradients);
  auto clip_scale = gradient_clip_scale(model_->parameters(), config_->grad_clip);
  std::vector<torch::Tensor> term_norms;
  for (const auto& dW : term_gradients) term_norms.push_back(dW.norm());
  // These norms are reductions whose rounding depends on the thread count and the CPU: rank 0's
  // values hold for all, so ranks with other --threads or machines still take the same step.
  if (communicator_) {
    term_norms.push_back(clip_scale);
    auto scalars = torch::stack(term_norms);
    communicator_->broadcast({scalars});
    clip_scale = scalars[-1];
    term_norms = scalars.narrow(0, 0, scalars.size(0) - 1).unbind();
  }
  // A NaN/Inf loss or gradient skips the update: parameters, Adam's moments and GradNorm's weights
  // stay as they were (one scalar read per step, as PyTorch's GradScaler; the CPU optimiser reads
  // the scale anyway). Every rank reads the same summed values, so all skip together.
  s.skipped = !torch::stack({s.total.detach().to(clip_scale.dtype()), clip_scale}).isfinite().all().item<bool>();
  last_gradnorm_seconds_ = gradnorm_seconds;
  if (s.skipped) return s;
  const auto t1 = std::chrono::steady_clock::now();
  update_gradnorm(s, term_norms);
  last_gradnorm_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  optimizer_->step_scaled(clip_scale);
  return s;
}

std::vector<torch::Tensor> TrainStep::term_shared_gradients() {
  // The heads (Θ 0, Γ 1, timing 2) each term's outputs leave the network by: its gradient at the
  // shared layer is theirs, since no other term reads those outputs.
  const auto& grads = model_->shared_layer_tap().head_gradients;
  auto sum = [&](std::initializer_list<size_t> heads) {
    torch::Tensor g;
    for (size_t h : heads)
      if (grads[h].defined()) g = g.defined() ? g + grads[h] : grads[h];
    return g;
  };
  const std::vector<torch::Tensor> head_sums = phase_ == 1 ? std::vector<torch::Tensor>{sum({0}), sum({1}), sum({2})}
                                                           : std::vector<torch::Tensor>{sum({0, 1}), sum({2})};
  return model_->shared_gradients(head_sums);
}

void TrainStep::reduce_across_ranks(StepLosses& losses, double share, std::vector<torch::Tensor>& term_gradients) {
  const auto t0 = std::chrono::steady_clock::now();
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> values{losses.total.detach()};
  for (const auto& [name, value] : losses.parts) values.push_back(value.detach());
  auto packed = torch::stack(values).to(torch::kFloat) * share;  // [1 + terms]: this rank's share of each loss
  std::vector<torch::Tensor> tensors;
  for (auto& p : model_->parameters())
    if (p.grad().defined()) tensors.push_back(p.mutable_grad());
  for (auto& g : term_gradients) tensors.push_back(g);
  tensors.push_back(packed);
  communicator_->all_reduce_sum(tensors);
  losses.total = packed[0];
  int64_t i = 1;
  for (auto& [name, value] : losses.parts) value = packed[i++];
  last_communication_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void TrainStep::update_gradnorm(const StepLosses& losses, const std::vector<torch::Tensor>& norms) {
  if (!gradnorm_->enabled()) return;
  std::vector<torch::Tensor> values;
  for (const auto& n : weighted_terms()) values.push_back(losses.parts.at(n));
  gradnorm_->update(values, torch::stack(norms).detach());
}

}  // namespace motionspace
