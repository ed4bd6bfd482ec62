#pragma once
/// @file latent_prior.h
/// The distribution `sample` draws z from. The paper samples z ~ N(0, I) (Section 3.2), which
/// is right only where the encoded data fills the prior. A VAE whose KL weight is small next to
/// its reconstruction loss leaves the aggregate posterior q(z) = (1/S) Σᵢ N(μᵢ, σᵢ²) far from
/// N(0, I) — on real recordings the posteriors shrink to near points away from the origin, and
/// decodes of N(0, I) draws are not motions (docs/plausibility.md). So a run also fits q(z):
/// a Gaussian mixture with full covariances over the training μ (expectation–maximisation), each
/// component's covariance widened by the mean posterior variance so that it models q(z) and not
/// only its centres. The number of components is chosen by the Bayesian information criterion.
///
/// A mixture of a few components still fills the space between the clusters of real data, whose
/// decodes are not motions. So a run samples by default from q(z) itself: one training motion's
/// posterior N(μᵢ, σᵢ²), decoded with that motion's body — the prior the ELBO is optimal for
/// (Hoffman & Johnson 2016, "ELBO surgery"; the VampPrior of Tomczak & Welling 2018 learns a
/// smaller set of such atoms). Its samples are variations of training motions within the
/// encoder's uncertainty, not motions far from every training one; `eval generation` measures
/// how far (docs/plausibility.md). The mixture stays in the file for `--prior mixture`.
///
/// It also keeps the bodies β of the training motions: D(z, β) is conditioned on β, and a body
/// far from every training body (β = 0 for real recordings, whose fitted shapes sit tens of
/// standard deviations away from it) decodes nothing that resembles a motion. A sample without a
/// given body takes one of these.
#include <torch/types.h>

#include <cstdint>
#include <string>
#include <utility>

namespace motionspace {

/// Which distribution `LatentPrior::sample` draws from.
enum class LatentPriorKind {
  kStandardNormal,  ///< N(0, I), the paper's
  kMixture,         ///< the Gaussian mixture fitted to the training μ
  kPosterior,       ///< the aggregate posterior q(z) = (1/S) Σᵢ N(μᵢ, σᵢ²), with each motion's body
};
/// "standard", "mixture", "posterior".
std::string to_string(LatentPriorKind kind);
/// The inverse of `to_string`; std::invalid_argument naming the known kinds otherwise.
LatentPriorKind latent_prior_kind_from_string(const std::string& name);

/// Options of `LatentPrior::fit`.
struct LatentPriorOptions {
  LatentPriorKind kind = LatentPriorKind::kPosterior;  ///< what `sample` draws from (both are fitted)
  int64_t components = 0;      ///< mixture components; 0 = chosen by BIC among 1, 2, 4, … ≤ max_components
  int64_t max_components = 8;  ///< upper end of the BIC search
  int iterations = 200;        ///< EM iterations at most
  double tolerance = 1e-7;     ///< stop when the mean log-likelihood gains less than this
  /// Added to every covariance's diagonal, relative to the data's mean variance per dimension,
  /// so that a component with few points stays positive definite.
  double regularisation = 1e-4;
  uint64_t seed = 0;           ///< k-means++ initialisation
  /// Throws std::invalid_argument on bad values.
  void validate() const;
};

/// A Gaussian mixture over the latent space: p(z) = Σₖ wₖ N(z; mₖ, Σₖ).
class LatentPrior {
 public:
  LatentPrior() = default;
  /// N(0, I): the paper's prior. @param[in] latent_dim Z
  static LatentPrior standard_normal(int64_t latent_dim);
  /// Fits q(z) from training posteriors: keeps them (the posterior kind) and fits the mixture.
  /// @param[in] mu [S,Z] @param[in] sigma [S,Z] (σ, not log σ²)
  /// @param[in] betas optional [S,NB]: the training motions' bodies, row i that of μᵢ
  static LatentPrior fit(const torch::Tensor& mu, const torch::Tensor& sigma, const LatentPriorOptions& options = {},
                         const torch::Tensor& betas = {});
  /// Reads `save`'s npz; ParseError naming the file and key on a bad one.
  static LatentPrior load(const std::string& path);
  /// Writes kind, weights [K], means [K,Z], covariances [K,Z,Z], posterior_mu and posterior_sigma
  /// [S,Z], and the bodies betas [S,NB] (atomically).
  void save(const std::string& path) const;
  /// The same fitted distributions, sampled as `kind` (std::invalid_argument when this prior
  /// lacks it: a file written before the posterior was kept, or a mixture of N(0, I)); the
  /// standard kind keeps the training bodies.
  LatentPrior with_kind(LatentPriorKind kind) const;

  /// Draws z. @param[in] count S @param[in] generator CPU generator @return [S,Z] float on the CPU
  torch::Tensor sample(int64_t count, at::Generator& generator) const;
  /// z with bodies, as `motionspace sample` draws them when no body is given: the posterior kind
  /// takes each drawn motion's own body; the others draw training bodies uniformly from
  /// `body_generator`. @return z [S,Z] and betas [S,NB] (undefined when the prior keeps no bodies)
  std::pair<torch::Tensor, torch::Tensor> sample_with_betas(int64_t count, at::Generator& generator, at::Generator& body_generator) const;
  /// log p(z). @param[in] z [S,Z] @return [S] float64 on the CPU
  torch::Tensor log_prob(const torch::Tensor& z) const;
  /// Whether the training bodies are known (priors fitted before they were kept, and N(0, I), have none).
  bool has_betas() const { return betas_.defined() && betas_.numel() > 0; }
  /// Training bodies drawn uniformly with replacement. @return [S,NB] float on the CPU
  torch::Tensor sample_betas(int64_t count, at::Generator& generator) const;
  /// The training bodies' mean β̄. @return [NB] float on the CPU
  torch::Tensor mean_betas() const;

  int64_t components() const { return weights_.defined() ? weights_.size(0) : 0; }
  int64_t latent_dim() const { return means_.defined() ? means_.size(1) : 0; }
  bool is_standard_normal() const { return kind_ == LatentPriorKind::kStandardNormal; }
  LatentPriorKind kind() const { return kind_; }
  /// Whether the training posteriors are kept (the posterior kind is available).
  bool has_posteriors() const { return posterior_mu_.defined() && posterior_mu_.numel() > 0; }
  /// "N(0, I)", "Gaussian mixture, K components (BIC), fitted on S training posteriors" or
  /// "aggregate posterior of S training motions".
  std::string description() const;
  const torch::Tensor& weights() const { return weights_; }          ///< [K] float64
  const torch::Tensor& means() const { return means_; }              ///< [K,Z] float64
  const torch::Tensor& covariances() const { return covariances_; }  ///< [K,Z,Z] float64
  const torch::Tensor& posterior_mu() const { return posterior_mu_; }        ///< [S,Z] float64
  const torch::Tensor& posterior_sigma() const { return posterior_sigma_; }  ///< [S,Z] float64

 private:
  LatentPrior(torch::Tensor weights, torch::Tensor means, torch::Tensor covariances);
  /// z [S,Z] and, for the posterior kind, the training motion of each draw [S] (else undefined).
  std::pair<torch::Tensor, torch::Tensor> sample_with_motions(int64_t count, at::Generator& generator) const;
  torch::Tensor weights_, means_, covariances_, cholesky_;  // cholesky_ [K,Z,Z] lower factors of Σₖ
  torch::Tensor posterior_mu_, posterior_sigma_;           // [S,Z] training posteriors (optional)
  torch::Tensor betas_;                                    // [S,NB] training bodies (optional)
  LatentPriorKind kind_ = LatentPriorKind::kMixture;
  int64_t fitted_on_ = 0;
  bool chosen_by_bic_ = false;
};

/// `count` latent codes spread over a set (farthest-point sampling from the one nearest the
/// mean): codes that cover the space's motions, as completion starts or cycle templates.
/// @param[in] codes [S,Z] @return [min(count,S),Z]
torch::Tensor latent_prototypes(const torch::Tensor& codes, int64_t count);

/// β of another width: the first NB columns, or zeros appended (shape coefficients are ordered by
/// importance, so a body of fewer terms is the same body truncated). @param[in] betas [S,k] @return [S,NB]
torch::Tensor fit_beta_width(const torch::Tensor& betas, int64_t nb);

/// The prior `sample --prior NAME` draws from: "fitted" the run's own (its file's kind), or
/// "posterior", "mixture", "standard" that kind of it (`with_kind`); std::invalid_argument otherwise.
LatentPrior choose_prior(const LatentPrior& run_prior, const std::string& name);

}  // namespace motionspace
