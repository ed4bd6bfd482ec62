#include "motionspace/model/cvae.h"

#include "motionspace/data/motion_dataset.h"

#include "motionspace/model/linear.h"

#include <torch/csrc/autograd/autograd.h>
#include <torch/nn/functional/activation.h>
#include <torch/nn/functional/upsampling.h>
#include <torch/nn/modules/activation.h>
#include <torch/serialize/archive.h>

#include <ATen/ATen.h>

#include <cmath>
#include <stdexcept>

namespace motionspace {
namespace F = torch::nn::functional;
using torch::indexing::Slice;

namespace {

/// A layer's x·Wᵀ + b through `linear` (oneDNN's products on the CPU).
torch::Tensor forward_layer(const torch::nn::Linear& layer, const torch::Tensor& x) { return linear(x, layer->weight, layer->bias); }

/// The Linear/ELU stacks of the MLP encoder and decoder, each Linear through `linear`.
torch::Tensor forward_stack(const torch::nn::Sequential& stack, torch::Tensor x) {
  for (const auto& module : stack->children()) {
    if (const auto* layer = module->as<torch::nn::Linear>()) {
      x = linear(x, layer->weight, layer->bias);
    } else if (auto* elu = module->as<torch::nn::ELU>()) {
      x = elu->forward(x);
    } else {
      TORCH_CHECK(false, "Cvae: unexpected layer ", module->name(), " in an MLP stack");
    }
  }
  return x;
}

}  // namespace

const OptionTable<CvaeOptions>& CvaeOptions::table() {
  // The upper bounds are sizes no motion space needs: a corrupt or mistyped configuration is
  // refused before allocating.
  static const OptionTable<CvaeOptions> t = [] {
    OptionTable<CvaeOptions> t;
    using O = CvaeOptions;
    t.add_accessor<int64_t>("latent_dim", [](const O& o) { return o.latent_dim(); }, [](O& o, int64_t v) { o.latent_dim(v); }, "dim(z)")
        .range(1, 16384);
    t.add_accessor<int64_t>("beta_dim", [](const O& o) { return o.beta_dim(); }, [](O& o, int64_t v) { o.beta_dim(v); },
                            "dim(β) the decoder is conditioned on")
        .range(0, 1024);
    t.add_accessor<int64_t>("hidden", [](const O& o) { return o.hidden(); }, [](O& o, int64_t v) { o.hidden(v); }, "width of the hidden layers / channels")
        .range(8, 65536);
    t.add_accessor<std::string>("architecture", [](const O& o) { return o.architecture(); }, [](O& o, std::string v) { o.architecture(v); },
                                "residual (MLP plus a linear path initialised by PCA), mlp or conv")
        .one_of({"residual", "mlp", "conv"});
    t.add_accessor<std::string>("timestamps", [](const O& o) { return o.timestamps(); }, [](O& o, std::string v) { o.timestamps(v); },
                                "uniform (anchors evenly spaced over the decoded duration, as sampled from the data) or free (one increment per anchor)")
        .one_of({"uniform", "free"});
    t.add_accessor<int64_t>("num_anchors", [](const O& o) { return o.num_anchors(); }, [](O& o, int64_t v) { o.num_anchors(v); }, "anchors n per motion")
        .range(4, 16384);
    t.add_accessor<int64_t>("num_joints", [](const O& o) { return o.num_joints(); }, [](O& o, int64_t v) { o.num_joints(v); }, "joints J")
        .range(1, 1024);
    return t;
  }();
  return t;
}

void CvaeOptions::validate() const { table().check_all(*this, "cvae"); }

namespace {
constexpr double kBetaPriorVariance = 10.0;  // per β coefficient, in the body model's units: bodies span about ±3

/// The fractions 1/(n−1), 2/(n−1), …, 1 of the duration at anchors 2 … n, shaped and placed as
/// `increment_logits` [B,N−1] (whose values the uniform timestamps do not use).
torch::Tensor evenly_spaced_steps(const torch::Tensor& increment_logits) {
  const int64_t M = increment_logits.size(-1);
  return (torch::arange(1, M + 1, increment_logits.options()) / static_cast<double>(M)).expand_as(increment_logits);
}

}  // namespace

MotionStats MotionStats::from_data(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau, int64_t pca_components,
                                   const torch::Tensor& betas) {
  MotionStats s;
  s.theta_mean = theta.mean(0);
  s.theta_std = theta.std(0).clamp_min(1e-3);
  s.gamma_mean = gamma.mean(0);
  s.gamma_std = gamma.std(0).clamp_min(1e-3);
  s.tau_mean = tau.mean(0);
  s.tau_std = tau.std(0).clamp_min(1e-3);
  auto d = tau.select(1, -1);
  s.duration_min = d.min().item<double>();
  s.duration_max = d.max().item<double>();
  if (s.duration_max - s.duration_min < 1e-3) {  // a single duration: give the sigmoid some room
    s.duration_min -= 0.05;
    s.duration_max += 0.05;
  }
  if (pca_components > 0) {
    const int64_t S = theta.size(0);
    auto x = torch::cat({((theta - s.theta_mean) / s.theta_std).flatten(1), ((gamma - s.gamma_mean) / s.gamma_std).flatten(1),
                         (tau - s.tau_mean) / s.tau_std}, 1).to(torch::kDouble);  // [S,D], zero mean
    auto ridge = [&](const torch::Tensor& A, const torch::Tensor& Y, const torch::Tensor& lambda) {  // argmin ‖A·W − Y‖² + Σ λ_i‖W_i‖²
      return at::linalg_solve(torch::matmul(A.t(), A) + torch::diag(lambda.expand({A.size(1)}).to(torch::kDouble)), torch::matmul(A.t(), Y));
    };
    auto penalty = [](double lambda) { return torch::tensor(lambda, torch::kDouble); };
    // β's effects are fitted with a Gaussian prior on each coefficient's spread (ridge S/variance): a
    // corpus of one performer has β that differ only by fitting noise (Bandai: 0.02–0.09), and an
    // unpenalised fit turned that noise into a file identifier the decoder read the motion from.
    const double beta_penalty = static_cast<double>(S) / kBetaPriorVariance;
    auto pca = [&](const torch::Tensor& X, int64_t K) {  // {U [D,K], s [K]}
      auto svd = at::linalg_svd(X, false);
      K = std::min<int64_t>(K, std::get<1>(svd).size(0));
      return std::pair{std::get<2>(svd).narrow(0, 0, K).t().contiguous(),
                       (std::get<1>(svd).narrow(0, 0, K) / std::sqrt(std::max<double>(1.0, S - 1.0))).clamp_min(1e-6)};
    };
    // 1.–2. Effect of β on x, and β as far as the motion shows it.
    auto [U0, s0] = pca(x, pca_components);
    auto style = x;
    torch::Tensor bc;
    if (betas.defined() && betas.size(1) > 0) {
      TORCH_CHECK(betas.dim() == 2 && betas.size(0) == S, "MotionStats::from_data: expected betas [", S, ",k], got ", betas.sizes());
      auto b = betas.to(torch::kDouble);
      s.beta_mean = b.mean(0).to(torch::kFloat);
      bc = b - b.mean(0);
      auto A = ridge(bc, x, penalty(beta_penalty));     // [k,D]
      auto c0 = torch::matmul(x, U0) / s0;             // [S,K0] whitened principal coordinates
      auto G = ridge(c0, bc, penalty(1e-2 * S));        // [K0,k]
      style = x - torch::matmul(torch::matmul(c0, G), A);
      s.beta_effect = A.to(torch::kFloat).contiguous();
      // 3. Style directions; 4. the encoder as one matrix on x: z = (Uᵀ − (A·U)ᵀ·Gᵀ·diag(1/s0)·U0ᵀ)·x / s.
      auto [U, sc] = pca(style, pca_components);
      auto W = U - torch::matmul(U0 / s0, torch::matmul(G, torch::matmul(A, U)));  // [D,K]
      s.pca_directions = U.to(torch::kFloat).contiguous();
      s.pca_scales = sc.to(torch::kFloat);
      s.encoder_matrix = (W / sc).t().to(torch::kFloat).contiguous();
    } else {
      const int64_t K = std::min<int64_t>(pca_components, U0.size(1));
      s.pca_directions = U0.narrow(1, 0, K).to(torch::kFloat).contiguous();
      s.pca_scales = s0.narrow(0, 0, K).to(torch::kFloat);
      s.encoder_matrix = (U0.narrow(1, 0, K) / s0.narrow(0, 0, K)).t().to(torch::kFloat).contiguous();
    }
    // Duration logit as a linear function of [z, β − β̄, 1] (least squares on the training set).
    auto zc = torch::matmul(x, s.encoder_matrix.t().to(torch::kDouble));  // [S,K]
    auto frac = ((d.to(torch::kDouble) - s.duration_min) / (s.duration_max - s.duration_min)).clamp(0.02, 0.98);
    auto logit = torch::log(frac / (1 - frac)).unsqueeze(1);
    std::vector<torch::Tensor> cols = {zc};
    if (bc.defined()) cols.push_back(bc);
    cols.push_back(torch::ones({S, 1}, torch::kDouble));
    auto F = torch::cat(cols, 1);
    auto lambda = torch::full({F.size(1)}, 1e-6, torch::kDouble);
    if (bc.defined()) lambda.narrow(0, zc.size(1), bc.size(1)).fill_(beta_penalty);
    s.duration_weights = ridge(F, logit, lambda).squeeze(1).to(torch::kFloat);
  }
  return s;
}

CvaeImpl::CvaeImpl(const CvaeOptions& o) : options_(o) {
  o.validate();
  const int64_t N = o.num_anchors(), J = o.num_joints(), H = o.hidden(), Z = o.latent_dim();
  motion_dim_ = N * J * 6 + N * 3 + N;
  theta_mean_ = register_buffer("theta_mean", torch::zeros({N, J, 6}));
  theta_std_ = register_buffer("theta_std", torch::ones({N, J, 6}));
  gamma_mean_ = register_buffer("gamma_mean", torch::zeros({N, 3}));
  gamma_std_ = register_buffer("gamma_std", torch::ones({N, 3}));
  tau_mean_ = register_buffer("tau_mean", torch::zeros({N}));
  tau_std_ = register_buffer("tau_std", torch::ones({N}));
  duration_range_ = register_buffer("duration_range", torch::tensor({0.3f, 3.0f}));
  using namespace torch::nn;
  mu_ = register_module("mu", Linear(H, Z));
  logvar_ = register_module("logvar", Linear(H, Z));
  if (o.architecture() == "mlp" || o.architecture() == "residual") {
    // E: [B,D] → H → H; D: [B,Z+β] → H → H (last shared) → all outputs.
    encoder_ = register_module("encoder", Sequential(Linear(motion_dim_, H), ELU(), Linear(H, H), ELU()));
    decoder_ = register_module("decoder", Sequential(Linear(Z + o.beta_dim(), H), ELU()));
    decoder_shared_ = register_module("decoder_shared", Linear(H, H));
    head_theta_ = register_module("head_theta", Linear(H, N * J * 6));
    head_gamma_ = register_module("head_gamma", Linear(H, N * 3));
    head_time_ = register_module("head_time", Linear(H, 1 + (N - 1)));  // duration logit, increment logits
    if (o.architecture() == "residual") {
      enc_linear_ = register_module("enc_linear", Linear(motion_dim_, Z));
      // The linear encoder stays the fixed PCA projection: Adam's per-weight steps on D ≈ 15 000
      // inputs would move z by O(1) per step; the encoder MLP learns the non-linear correction.
      enc_linear_->weight.set_requires_grad(false);
      enc_linear_->bias.set_requires_grad(false);
      dec_linear_ = register_module("dec_linear", Linear(Z, N * J * 6 + N * 3));
      dec_duration_ = register_module("dec_duration", Linear(Z, 1));
      // Linear effect of morphology on the motion (and on the duration logit, as its last row).
      dec_beta_ = register_module("dec_beta", Linear(o.beta_dim(), N * J * 6 + N * 3 + 1));
      torch::NoGradGuard ng;
      dec_beta_->weight.zero_();
      dec_beta_->bias.zero_();
      // Non-linear parts start at zero and the posterior narrow: the model starts as the linear autoencoder.
      torch::NoGradGuard no_grad;
      mu_->weight.zero_();
      mu_->bias.zero_();
      for (auto* head : {&head_theta_, &head_gamma_, &head_time_}) {
        (*head)->weight.zero_();
        (*head)->bias.zero_();
      }
      logvar_->weight.zero_();
      logvar_->bias.fill_(-6.0);
    }
  } else {
    // E: [B,C,N] → stride-2 convolutions → [B,H,L] → H; D mirrors it with linear upsampling.
    const int64_t C = J * 6 + 3 + 1;
    conv_length_ = ((N + 1) / 2 + 1) / 2;
    conv_encoder_ = register_module("conv_encoder",
                                    Sequential(Conv1d(Conv1dOptions(C, H, 5).stride(2).padding(2)), ELU(),
                                               Conv1d(Conv1dOptions(H, H, 5).stride(2).padding(2)), ELU(), Flatten(),
                                               Linear(H * conv_length_, H), ELU()));
    conv_in_ = register_module("conv_in", Linear(Z + o.beta_dim(), H * conv_length_));
    conv_decoder_ = register_module("conv_decoder", Sequential(Conv1d(Conv1dOptions(H, H, 5).padding(2)), ELU()));
    conv_shared_ = register_module("conv_shared", Conv1d(Conv1dOptions(H, H, 5).padding(2)));
    conv_head_ = register_module("conv_head", Conv1d(Conv1dOptions(H, C, 1)));
    conv_duration_ = register_module("conv_duration", Linear(H, 1));
  }
}

void CvaeImpl::set_stats(const MotionStats& s) {
  torch::NoGradGuard no_grad;
  theta_mean_.copy_(s.theta_mean);
  theta_std_.copy_(s.theta_std);
  gamma_mean_.copy_(s.gamma_mean);
  gamma_std_.copy_(s.gamma_std);
  tau_mean_.copy_(s.tau_mean);
  tau_std_.copy_(s.tau_std);
  duration_range_.copy_(torch::tensor({static_cast<float>(s.duration_min), static_cast<float>(s.duration_max)}));
  if (enc_linear_ && s.pca_directions.defined()) {
    // z = encoder_matrix·x (whitened coordinates), x̂ = U·s·z + (β − β̄)·A on the Θ, Γ rows.
    const int64_t K = std::min<int64_t>(s.pca_directions.size(1), options_.latent_dim());
    const int64_t out_rows = dec_linear_->weight.size(0);
    const auto dev = enc_linear_->weight.device();
    auto U = s.pca_directions.narrow(1, 0, K).to(dev);
    auto sc = s.pca_scales.narrow(0, 0, K).clamp_min(1e-6).to(dev);
    enc_linear_->weight.zero_();
    enc_linear_->bias.zero_();
    dec_linear_->weight.zero_();
    dec_linear_->bias.zero_();
    enc_linear_->weight.narrow(0, 0, K).copy_(s.encoder_matrix.narrow(0, 0, K).to(dev));
    dec_linear_->weight.narrow(1, 0, K).copy_(U.narrow(0, 0, out_rows) * sc.unsqueeze(0));
    dec_duration_->weight.zero_();
    dec_duration_->bias.zero_();
    dec_beta_->weight.zero_();
    dec_beta_->bias.zero_();
    const int64_t kb = s.beta_effect.defined() ? std::min<int64_t>(s.beta_effect.size(0), options_.beta_dim()) : 0;
    if (s.duration_weights.defined()) {
      dec_duration_->weight.narrow(1, 0, K).copy_(s.duration_weights.narrow(0, 0, K).unsqueeze(0).to(dev));
      dec_duration_->bias.fill_(s.duration_weights[-1].item<float>());
      if (kb > 0) dec_beta_->weight[out_rows].narrow(0, 0, kb).copy_(s.duration_weights.narrow(0, s.pca_directions.size(1), kb).to(dev));
    }
    if (kb > 0) {
      auto A = s.beta_effect.narrow(0, 0, kb).to(dev);  // [k,D]
      dec_beta_->weight.narrow(0, 0, out_rows).narrow(1, 0, kb).copy_(A.narrow(1, 0, out_rows).t());
      // (β − β̄)·A = β·A − β̄·A: the mean goes into the bias (duration row included).
      auto bm = s.beta_mean.narrow(0, 0, kb).to(dev);
      dec_beta_->bias.copy_(-torch::matmul(dec_beta_->weight.narrow(1, 0, kb), bm));
    }
  }
}

torch::Tensor CvaeImpl::flatten_normalised(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau) const {
  const int64_t B = theta.size(0), N = options_.num_anchors(), J = options_.num_joints();
  TORCH_CHECK(theta.dim() == 4 && theta.size(1) == N && theta.size(2) == J && theta.size(3) == 6 && gamma.sizes() == torch::IntArrayRef({B, N, 3}) &&
                  tau.sizes() == torch::IntArrayRef({B, N}),
              "Cvae::encode: expected theta [B,", N, ",", J, ",6], gamma [B,", N, ",3], tau [B,", N, "], got ", theta.sizes(), ", ",
              gamma.sizes(), ", ", tau.sizes());
  auto th = ((theta - theta_mean_) / theta_std_).reshape({B, N, J * 6});
  auto ga = (gamma - gamma_mean_) / gamma_std_;
  auto ta = ((tau - tau_mean_) / tau_std_).unsqueeze(-1);
  return torch::cat({th, ga, ta}, -1);  // [B,N,C]
}

std::pair<torch::Tensor, torch::Tensor> CvaeImpl::encode(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau) {
  auto x = flatten_normalised(theta, gamma, tau);
  if (options_.architecture() == "conv") {
    auto h = conv_encoder_->forward(x.transpose(1, 2));
    return {mu_->forward(h), logvar_->forward(h)};
  }
  auto flat = x.flatten(1);
  auto h = forward_stack(encoder_, flat);
  auto mu = forward_layer(mu_, h);
  if (enc_linear_) {
    // The linear path reads the features in block layout [Θ | Γ | 𝒯], as the principal directions were computed.
    const int64_t JC = options_.num_joints() * 6;
    auto block = torch::cat({x.narrow(2, 0, JC).flatten(1), x.narrow(2, JC, 3).flatten(1), x.select(2, JC + 3)}, 1);
    mu = mu + forward_layer(enc_linear_, block);
  }
  return {mu, forward_layer(logvar_, h)};
}

torch::Tensor CvaeImpl::condition(const torch::Tensor& betas) const {
  const int64_t k = options_.beta_dim();
  TORCH_CHECK(betas.dim() == 2, "Cvae::decode: expected betas [B,k], got ", betas.sizes());
  if (betas.size(1) >= k) return betas.narrow(1, 0, k);
  return torch::cat({betas, torch::zeros({betas.size(0), k - betas.size(1)}, betas.options())}, 1);
}

DecodedMotion CvaeImpl::heads(const torch::Tensor& theta_n, const torch::Tensor& gamma_n, const torch::Tensor& duration_logit,
                              const torch::Tensor& increment_logits) const {
  DecodedMotion m;
  m.theta = theta_n * theta_std_ + theta_mean_;
  m.gamma = gamma_n * gamma_std_ + gamma_mean_;
  auto lo = duration_range_[0], hi = duration_range_[1];
  auto duration = lo + (hi - lo) * torch::sigmoid(duration_logit);  // [B,1]
  auto steps = options_.timestamps() == "free" ? torch::cumsum(torch::softmax(increment_logits, -1), -1)  // [B,N-1], last = 1
                                               : evenly_spaced_steps(increment_logits);
  m.tau = duration * torch::cat({torch::zeros_like(duration), steps}, -1);
  return m;
}

DecodedMotion CvaeImpl::decode(const torch::Tensor& z, const torch::Tensor& betas) {
  const int64_t B = z.size(0), N = options_.num_anchors(), J = options_.num_joints();
  TORCH_CHECK(z.dim() == 2 && z.size(1) == options_.latent_dim() && betas.size(0) == B, "Cvae::decode: expected z [B,",
              options_.latent_dim(), "] and betas [B,k], got ", z.sizes(), " and ", betas.sizes());
  auto in = torch::cat({z, condition(betas)}, 1);
  if (options_.architecture() != "conv") {
    auto shared_input = forward_stack(decoder_, in);
    auto [h_theta, h_gamma, h_time] = tap_heads(shared_input, F::elu(forward_layer(decoder_shared_, shared_input)));
    auto th = forward_layer(head_theta_, h_theta);  // [B,N·J·6]
    auto ga = forward_layer(head_gamma_, h_gamma);  // [B,N·3]
    auto ti = forward_layer(head_time_, h_time);      // [B,N]: duration logit, N−1 increment logits
    auto du = ti.narrow(1, 0, 1);
    if (dec_linear_) {
      const int64_t R = N * J * 6 + N * 3;
      auto lin = torch::cat({forward_layer(dec_linear_, z), forward_layer(dec_duration_, z)}, 1) + forward_layer(dec_beta_, condition(betas));  // [B,R+1]
      th = th + lin.narrow(1, 0, N * J * 6);
      ga = ga + lin.narrow(1, N * J * 6, N * 3);
      du = du + lin.narrow(1, R, 1);
    }
    return heads(th.view({B, N, J, 6}), ga.view({B, N, 3}), du, ti.narrow(1, 1, N - 1));
  }
  const int64_t H = options_.hidden();
  auto h = conv_in_->forward(in).view({B, H, conv_length_});
  h = F::interpolate(h, F::InterpolateFuncOptions().size(std::vector<int64_t>{2 * conv_length_}).mode(torch::kLinear).align_corners(false));
  h = conv_decoder_->forward(h);
  h = F::interpolate(h, F::InterpolateFuncOptions().size(std::vector<int64_t>{N}).mode(torch::kLinear).align_corners(false));
  auto [h_theta, h_gamma, h_time] = tap_heads(h, F::elu(conv_shared_->forward(h)));  // [B,H,N]
  // The 1×1 output convolution, each term's channels from its own view of h.
  auto head = [&](const torch::Tensor& x, int64_t first, int64_t count) {
    return torch::conv1d(x, conv_head_->weight.narrow(0, first, count), conv_head_->bias.narrow(0, first, count)).transpose(1, 2);  // [B,N,count]
  };
  auto th = head(h_theta, 0, J * 6).reshape({B, N, J, 6});
  auto ga = head(h_gamma, J * 6, 3);
  auto inc = head(h_time, J * 6 + 3, 1).select(2, 0).narrow(1, 1, N - 1);
  auto du = conv_duration_->forward(h_time.mean(2));
  return heads(th, ga, du, inc);
}

std::array<torch::Tensor, 3> CvaeImpl::tap_heads(const torch::Tensor& shared_input, const torch::Tensor& h) {
  if (!tap_enabled_ || !is_training() || !h.requires_grad()) return {h, h, h};
  tap_->input = shared_input.detach();
  tap_->output = h.detach();
  std::array<torch::Tensor, 3> views;
  for (size_t t = 0; t < views.size(); ++t) {
    tap_->head_gradients[t] = torch::Tensor();
    views[t] = h.view(h.sizes());  // its own autograd node: its gradient is what head t sends back
    views[t].register_hook([tap = tap_, t](const torch::Tensor& grad) { tap->head_gradients[t] = grad.clone(); });
  }
  return views;
}

torch::Tensor CvaeImpl::shared_preactivation(const torch::Tensor& x) {
  return options_.architecture() == "conv" ? conv_shared_->forward(x) : forward_layer(decoder_shared_, x);
}

std::vector<torch::Tensor> CvaeImpl::shared_gradients(const std::vector<torch::Tensor>& output_gradients) {
  const auto& tap = *tap_;
  TORCH_CHECK(tap.input.defined(), "Cvae::shared_gradients: no recorded pass (set_tap_shared_layer and a training forward first)");
  // ELU′ at the pre-activation, from the output: 1 where h > 0, exp(pre) = h + 1 elsewhere.
  auto slope = torch::where(tap.output > 0, torch::ones_like(tap.output), tap.output + 1);
  torch::AutoGradMode grad_mode(true);
  auto W = last_shared_weight();
  auto pre = shared_preactivation(tap.input);
  std::vector<torch::Tensor> gradients;
  for (size_t i = 0; i < output_gradients.size(); ++i) {
    if (!output_gradients[i].defined()) {
      gradients.push_back(torch::zeros_like(W).detach());
      continue;
    }
    gradients.push_back(torch::autograd::grad({pre}, {W}, {output_gradients[i] * slope}, /*retain_graph=*/i + 1 < output_gradients.size())[0]);
  }
  return gradients;
}

torch::Tensor CvaeImpl::shared_gradient_norms(const std::vector<torch::Tensor>& output_gradients) {
  std::vector<torch::Tensor> norms;
  for (const auto& dW : shared_gradients(output_gradients)) norms.push_back(dW.norm());
  return torch::stack(norms).detach();
}

CvaeOutput CvaeImpl::forward(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau, const torch::Tensor& betas) {
  return forward(theta, gamma, tau, betas, torch::Tensor());
}

CvaeOutput CvaeImpl::forward(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau, const torch::Tensor& betas,
                             const torch::Tensor& eps) {
  CvaeOutput out;
  std::tie(out.mu, out.logvar) = encode(theta, gamma, tau);
  if (is_training()) {
    TORCH_CHECK(!eps.defined() || eps.sizes() == out.mu.sizes(), "Cvae::forward: eps must be ", out.mu.sizes(), ", got ", eps.sizes());
    out.z = out.mu + (eps.defined() ? eps : torch::randn_like(out.mu)) * torch::exp(0.5 * out.logvar);
  } else {
    out.z = out.mu;
  }
  out.motion = decode(out.z, betas);
  return out;
}

torch::Tensor CvaeImpl::last_shared_weight() {
  return options_.architecture() == "conv" ? conv_shared_->weight : decoder_shared_->weight;
}

void CvaeImpl::load(torch::serialize::InputArchive& archive) {
  torch::serialize::InputArchive old_head;
  if (!head_theta_ || !archive.try_read("head", old_head)) {
    torch::nn::Module::load(archive);
    return;
  }
  // The earlier layout: everything as usual except the three output layers, stacked as `head`.
  for (auto& p : named_parameters(/*recurse=*/false)) archive.read(p.key(), p.value());
  for (auto& b : named_buffers(/*recurse=*/false)) archive.read(b.key(), b.value(), /*is_buffer=*/true);
  const std::vector<torch::nn::Linear> split = {head_theta_, head_gamma_, head_time_};
  for (const auto& child : named_children()) {
    bool is_head = false;
    for (const auto& head : split) is_head = is_head || child.value().get() == head.ptr().get();
    if (is_head) continue;
    torch::serialize::InputArchive child_archive;
    archive.read(child.key(), child_archive);
    child.value()->load(child_archive);
  }
  torch::Tensor weight, bias;
  old_head.read("weight", weight);
  old_head.read("bias", bias);
  int64_t rows = 0;
  for (const auto& head : split) rows += head->weight.size(0);
  TORCH_CHECK(weight.dim() == 2 && weight.size(0) == rows && weight.size(1) == head_theta_->weight.size(1) && bias.numel() == rows,
              "Cvae::load: expected head.weight [", rows, ",", head_theta_->weight.size(1), "], got ", weight.sizes());
  torch::NoGradGuard no_grad;
  int64_t offset = 0;
  for (const auto& head : split) {
    const int64_t n = head->weight.size(0);
    head->weight.copy_(weight.narrow(0, offset, n));
    head->bias.copy_(bias.narrow(0, offset, n));
    offset += n;
  }
}

std::pair<DecodedMotion, torch::Tensor> interpolate_motions(CvaeImpl& model, const torch::Tensor& theta, const torch::Tensor& gamma,
                                                            const torch::Tensor& tau, const torch::Tensor& betas, int64_t steps) {
  TORCH_CHECK(theta.size(0) == 2 && betas.size(0) == 2 && steps >= 2, "interpolate_motions: expected two motions and steps >= 2, got ",
              theta.sizes(), ", ", betas.sizes(), ", steps ", steps);
  torch::NoGradGuard no_grad;
  auto mu = model.encode(theta, gamma, tau).first;
  auto k = torch::linspace(0, 1, steps, mu.options()).unsqueeze(1);
  auto b = (1 - k) * betas[0] + k * betas[1];
  return {model.decode((1 - k) * mu[0] + k * mu[1], b), b};
}

torch::Tensor kl_divergence(const torch::Tensor& mu, const torch::Tensor& logvar) {
  return (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(1)).mean();
}

std::pair<torch::Tensor, torch::Tensor> encode_dataset(CvaeImpl& model, const AnchoredDataset& data, torch::Device device, int64_t batch) {
  torch::NoGradGuard no_grad;
  model.eval();
  std::vector<torch::Tensor> mu, sigma;
  for (int64_t s = 0; s < data.size(); s += batch) {
    const int64_t n = std::min(batch, data.size() - s);
    auto [m, lv] = model.encode(data.theta.narrow(0, s, n).to(device), data.gamma.narrow(0, s, n).to(device), data.tau.narrow(0, s, n).to(device));
    mu.push_back(m.to(torch::kCPU));
    sigma.push_back(torch::exp(0.5 * lv).to(torch::kCPU));
  }
  return {torch::cat(mu), torch::cat(sigma)};
}

}  // namespace motionspace
