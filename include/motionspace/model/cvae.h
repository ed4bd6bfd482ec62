#pragma once
/// @file cvae.h
/// The conditional VAE of Section 3.2: E(χ) → (μ, log σ²), z = μ + ε·σ, D(z, β) → χ̂.
/// The encoder is not conditioned on β; the decoder is. Three architectures share the interface:
/// "mlp" (fully connected over the whole flattened motion), "conv" (temporal convolutions over
/// the anchors) and "residual" (the default): the MLP plus a linear path from χ to z (fixed) and
/// from z to (Θ, Γ, duration) (trained), initialised with the whitened principal directions of the
/// training motions, while the non-linear parts start at zero — training starts from the linear (PCA) autoencoder and learns
/// the non-linear correction, the β conditioning and the timing. docs/model.md compares the three.
///
/// Decoded timestamps are valid by construction: the duration is d_lo + (d_hi − d_lo)·sigmoid(·)
/// with [d_lo, d_hi] the training data's range. With `timestamps` "uniform" (the default) the
/// anchors are spread evenly over it, τᵢ = duration·(i − 1)/(n − 1), as Section 3.1 samples them
/// from the data; with "free" τ = duration · [0, cumsum(softmax(·))], a timestamp vector of its
/// own. Either way τ₁ = 0, τ increases strictly and τₙ is the duration.
#include <torch/nn/module.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/pimpl.h>

#include <array>
#include <memory>
#include <string>

#include "motionspace/motion/motion.h"
#include "motionspace/option_table.h"

namespace motionspace {

struct AnchoredDataset;

/// Options of the CVAE (defaults: Section 4.2 of the paper).
struct CvaeOptions {
  TORCH_ARG(int64_t, latent_dim) = 64;     ///< dim(z); 256 for completion
  TORCH_ARG(int64_t, beta_dim) = 8;        ///< dim(β) the decoder is conditioned on
  TORCH_ARG(int64_t, num_anchors) = 100;   ///< n
  TORCH_ARG(int64_t, num_joints) = 24;     ///< J
  TORCH_ARG(int64_t, hidden) = 512;        ///< width of the hidden layers / channels
  TORCH_ARG(std::string, architecture) = "residual";  ///< "residual", "mlp" or "conv"
  /// "uniform": anchors evenly spaced over the decoded duration, as the data's are; "free": a
  /// decoded increment per anchor (docs/model.md: its errors at a cycle's ends jolt the root)
  TORCH_ARG(std::string, timestamps) = "uniform";
 public:
  /// Throws std::invalid_argument on bad values.
  void validate() const;
  /// The fields with their ranges and help (the "model" keys of a training configuration).
  static const OptionTable<CvaeOptions>& table();
};

/// What a training pass leaves at the decoder's last shared layer h = ELU(W·x + b), so that
/// GradNorm (Section 3.3) reads each term's gradient norm on W from the network's own backward
/// instead of a pass per term: the layer's input and output, and the gradient that reached h
/// through each output head — Θ, Γ and the timing (𝒯) — filled in when that backward runs.
struct SharedLayerTap {
  torch::Tensor input;   ///< x [B,…] (detached)
  torch::Tensor output;  ///< h [B,…] (detached)
  std::array<torch::Tensor, 3> head_gradients;  ///< ∂loss/∂h through the Θ, Γ and 𝒯 heads; undefined until backward
};

/// Output of a full pass.
struct CvaeOutput {
  torch::Tensor mu, logvar, z;  ///< [B,Z]
  DecodedMotion motion;
};

/// Normalisation statistics of χ (computed on the training set, stored in the model).
struct MotionStats {
  torch::Tensor theta_mean, theta_std;  ///< [N,J,6]
  torch::Tensor gamma_mean, gamma_std;  ///< [N,3]
  torch::Tensor tau_mean, tau_std;      ///< [N]
  double duration_min = 0.3, duration_max = 3.0;
  // The linear autoencoder the "residual" architecture starts from (see `from_data`).
  torch::Tensor pca_directions;  ///< [D,K] principal directions of the style part of the normalised features (optional)
  torch::Tensor pca_scales;      ///< [K] standard deviation along each
  torch::Tensor encoder_matrix;  ///< [K,D] z = encoder_matrix · x (whitened style coordinates, β estimated from x)
  torch::Tensor beta_effect;     ///< [k,D] least-squares effect of (β − β̄) on x (undefined without betas)
  torch::Tensor beta_mean;       ///< [k] β̄
  torch::Tensor duration_weights;  ///< [K+k+1] least-squares map from [z, β − β̄, 1] to the duration logit
  /// From a training set: theta [S,N,J,6], gamma [S,N,3], tau [S,N]; `pca_components` > 0 also
  /// fits the linear model the "residual" architecture starts from. With `betas` [S,k] (the
  /// decoder's conditioning) it is a linear *conditional* autoencoder, so that the decoder starts
  /// out knowing how morphology shapes motion (Section 4.4) instead of leaving it all to z:
  ///  1. x = the normalised features; A = least squares of x on β − β̄ (x ≈ (β − β̄)·A);
  ///  2. β̂(x) = least squares of β − β̄ on the K leading principal coordinates of x (what the
  ///     motion itself tells about the body: root height, stride, …; the encoder sees no β);
  ///  3. the style part x − β̂(x)·A gives the principal directions U and scales s;
  ///  4. encoder z = Uᵀ(x − β̂(x)·A)/s, decoder x̂ = U·s·z + (β − β̄)·A.
  /// Without betas, A = 0 and this is PCA.
  static MotionStats from_data(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau,
                               int64_t pca_components = 0, const torch::Tensor& betas = {});
};

class CvaeImpl : public torch::nn::Module {
 public:
  explicit CvaeImpl(const CvaeOptions& options);

  /// Sets the normalisation (and the duration range) from training data.
  void set_stats(const MotionStats& stats);

  /// E(χ). @param[in] theta [B,N,J,6] @param[in] gamma [B,N,3] @param[in] tau [B,N] @return {μ, log σ²} [B,Z]
  std::pair<torch::Tensor, torch::Tensor> encode(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau);
  /// D(z, β). @param[in] z [B,Z] @param[in] betas [B,k] (first beta_dim used, zero-padded) @return χ̂
  DecodedMotion decode(const torch::Tensor& z, const torch::Tensor& betas);
  /// Encode, reparameterise (ε ~ N(0, I) in training mode, z = μ in eval mode), decode.
  CvaeOutput forward(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau, const torch::Tensor& betas);
  /// The same with the reparameterisation's ε [B,Z] given (training mode; ignored in eval mode),
  /// e.g. one rank's rows of the ε drawn for a whole data-parallel batch.
  CvaeOutput forward(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau, const torch::Tensor& betas,
                     const torch::Tensor& eps);

  /// The last layer shared by all outputs (GradNorm measures gradient norms on it).
  torch::Tensor last_shared_weight();
  /// From now on every forward in training mode records `shared_layer_tap` (off by default: a
  /// model that is not trained with GradNorm keeps no activations).
  void set_tap_shared_layer(bool on) { tap_enabled_ = on; }
  /// What the last recording forward, and the backward through it, left at the shared layer.
  const SharedLayerTap& shared_layer_tap() const { return *tap_; }
  /// ‖∂ℓᵢ/∂W‖ on the last shared layer's weight for losses ℓᵢ whose gradients at its output h were
  /// `output_gradients` [B,…] (e.g. sums of the tap's head gradients), from the tap's input and
  /// output: ∂ℓᵢ/∂W = ∂/∂W ⟨W·x + b, ∂ℓᵢ/∂h ⊙ ELU′⟩. @return [T]
  torch::Tensor shared_gradient_norms(const std::vector<torch::Tensor>& output_gradients);
  /// The gradients ∂ℓᵢ/∂W themselves (zeros for an undefined output gradient), whose norms
  /// `shared_gradient_norms` takes: data-parallel training sums them over ranks first. @return T × W's shape
  std::vector<torch::Tensor> shared_gradients(const std::vector<torch::Tensor>& output_gradients);
  const CvaeOptions& options() const { return options_; }

  /// Reads a checkpoint's parameters; also reads the earlier layout with one output layer `head`.
  void load(torch::serialize::InputArchive& archive) override;

 private:
  torch::Tensor flatten_normalised(const torch::Tensor& theta, const torch::Tensor& gamma, const torch::Tensor& tau) const;
  torch::Tensor condition(const torch::Tensor& betas) const;
  DecodedMotion heads(const torch::Tensor& theta_n, const torch::Tensor& gamma_n, const torch::Tensor& duration_logit,
                      const torch::Tensor& increment_logits) const;

  /// h seen by the three heads: h itself, or (recording) three aliases whose gradients the tap keeps.
  std::array<torch::Tensor, 3> tap_heads(const torch::Tensor& shared_input, const torch::Tensor& h);
  /// W·x + b of the last shared layer.
  torch::Tensor shared_preactivation(const torch::Tensor& x);

  CvaeOptions options_;
  int64_t motion_dim_ = 0;
  bool tap_enabled_ = false;
  std::shared_ptr<SharedLayerTap> tap_ = std::make_shared<SharedLayerTap>();
  // Normalisation buffers.
  torch::Tensor theta_mean_, theta_std_, gamma_mean_, gamma_std_, tau_mean_, tau_std_, duration_range_;
  // MLP.
  torch::nn::Sequential encoder_{nullptr}, decoder_{nullptr};
  torch::nn::Linear mu_{nullptr}, logvar_{nullptr}, decoder_shared_{nullptr};
  // One output layer per loss term's outputs (Θ; Γ; duration and increments), so that GradNorm's
  // pass from a term's outputs back to the shared layer reads only that term's rows.
  torch::nn::Linear head_theta_{nullptr}, head_gamma_{nullptr}, head_time_{nullptr};
  // Residual: linear paths.
  torch::nn::Linear enc_linear_{nullptr}, dec_linear_{nullptr}, dec_duration_{nullptr}, dec_beta_{nullptr};
  // Temporal convolution.
  torch::nn::Sequential conv_encoder_{nullptr}, conv_decoder_{nullptr};
  torch::nn::Linear conv_in_{nullptr}, conv_duration_{nullptr};
  torch::nn::Conv1d conv_shared_{nullptr}, conv_head_{nullptr};
  int64_t conv_length_ = 0;
};
TORCH_MODULE(Cvae);

/// Latent interpolation of Section 4.3: decodes ((1−k)·z_s + k·z_t, (1−k)·β_s + k·β_t) for `steps`
/// values of k from 0 to 1, with z = μ of the start and target motions (no gradients).
/// @param[in] theta [2,N,J,6] @param[in] gamma [2,N,3] @param[in] tau [2,N] @param[in] betas [2,NB] (start, target)
/// @return the decoded motions [steps,…] and the interpolated betas [steps,NB]
std::pair<DecodedMotion, torch::Tensor> interpolate_motions(CvaeImpl& model, const torch::Tensor& theta, const torch::Tensor& gamma,
                                                            const torch::Tensor& tau, const torch::Tensor& betas, int64_t steps);

/// E(χ) of every motion (eval mode, no gradients), in batches. @return {μ [S,Z], σ [S,Z]} on the CPU
std::pair<torch::Tensor, torch::Tensor> encode_dataset(CvaeImpl& model, const AnchoredDataset& data, torch::Device device, int64_t batch = 64);

/// KL(N(μ, σ²) ‖ N(0, I)) summed over latent dimensions, averaged over the batch. [B,Z] → scalar.
torch::Tensor kl_divergence(const torch::Tensor& mu, const torch::Tensor& logvar);

}  // namespace motionspace
