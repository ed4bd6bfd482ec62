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
/// It also keeps the bodies β of the training motions: D(z, β) is conditioned on β, and a body
/// far from every training body (β = 0 for real recordings, whose fitted shapes sit tens of
/// standard deviations away from it) decodes nothing that resembles a motion. A sample without a
/// given body takes one of these.
#include <torch/types.h>

#include <cstdint>
#include <string>

namespace motionspace {

/// Options of `LatentPrior::fit`.
struct LatentPriorOptions {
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
  /// Fits q(z) from training posteriors. @param[in] mu [S,Z] @param[in] sigma [S,Z] (σ, not log σ²)
  /// @param[in] betas optional [S,NB]: the training motions' bodies, kept for `sample_betas`
  static LatentPrior fit(const torch::Tensor& mu, const torch::Tensor& sigma, const LatentPriorOptions& options = {},
                         const torch::Tensor& betas = {});
  /// Reads `save`'s npz; ParseError naming the file and key on a bad one.
  static LatentPrior load(const std::string& path);
  /// Writes weights [K], means [K,Z], covariances [K,Z,Z] and the bodies betas [S,NB] (atomically).
  void save(const std::string& path) const;

  /// Draws z. @param[in] count S @param[in] generator CPU generator @return [S,Z] float on the CPU
  torch::Tensor sample(int64_t count, at::Generator& generator) const;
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
  bool is_standard_normal() const { return standard_; }
  /// "N(0, I)" or "Gaussian mixture, K components (BIC), fitted on S training posteriors".
  std::string description() const;
  const torch::Tensor& weights() const { return weights_; }          ///< [K] float64
  const torch::Tensor& means() const { return means_; }              ///< [K,Z] float64
  const torch::Tensor& covariances() const { return covariances_; }  ///< [K,Z,Z] float64

 private:
  LatentPrior(torch::Tensor weights, torch::Tensor means, torch::Tensor covariances);
  torch::Tensor weights_, means_, covariances_, cholesky_;  // cholesky_ [K,Z,Z] lower factors of Σₖ
  torch::Tensor betas_;                                    // [S,NB] training bodies (optional)
  bool standard_ = false;
  int64_t fitted_on_ = 0;
  bool chosen_by_bic_ = false;
};

}  // namespace motionspace
