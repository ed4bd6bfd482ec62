#include "motionspace/model/latent_prior.h"

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <torch/linalg.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "motionspace/geometry/farthest_point_sampling.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {

namespace {

constexpr double kLogTwoPi = 1.8378770664093453;

/// log N(x; mₖ, Σₖ) for every point and component from the Cholesky factors.
/// @param[in] x [S,Z] @param[in] means [K,Z] @param[in] cholesky [K,Z,Z] @return [S,K]
torch::Tensor component_log_densities(const torch::Tensor& x, const torch::Tensor& means, const torch::Tensor& cholesky) {
  const int64_t K = means.size(0), Z = means.size(1);
  auto centred = (x.unsqueeze(0) - means.unsqueeze(1)).transpose(1, 2);  // [K,Z,S]
  auto whitened = torch::linalg_solve_triangular(cholesky, centred, /*upper=*/false);  // L⁻¹(x − m)
  auto mahalanobis = whitened.pow(2).sum(1);                             // [K,S]
  auto log_det = 2.0 * cholesky.diagonal(0, 1, 2).log().sum(1, true);    // [K,1]
  return (-0.5 * (mahalanobis + log_det + static_cast<double>(Z) * kLogTwoPi)).t().view({-1, K});
}

/// k-means++ seeds: each next centre drawn with probability ∝ squared distance to the nearest one.
torch::Tensor kmeans_plus_plus(const torch::Tensor& x, int64_t K, at::Generator& gen) {
  const int64_t S = x.size(0);
  std::vector<int64_t> chosen = {torch::randint(S, {1}, gen, torch::kLong).item<int64_t>()};
  auto nearest = (x - x[chosen[0]]).pow(2).sum(1);
  while (static_cast<int64_t>(chosen.size()) < K) {
    const int64_t next = torch::multinomial(nearest.clamp_min(1e-30), 1, false, gen).item<int64_t>();
    chosen.push_back(next);
    nearest = torch::minimum(nearest, (x - x[next]).pow(2).sum(1));
  }
  return x.index_select(0, torch::tensor(chosen, torch::kLong)).clone();
}

struct MixtureFit {
  torch::Tensor weights, means, covariances;
  double log_likelihood = -std::numeric_limits<double>::infinity();  ///< Σ over points
};

/// EM for a K-component full-covariance mixture; `floor` [Z,Z] is added to every covariance.
MixtureFit fit_mixture(const torch::Tensor& x, int64_t K, const torch::Tensor& floor, const LatentPriorOptions& o) {
  const int64_t S = x.size(0);
  auto gen = at::detail::createCPUGenerator(o.seed + static_cast<uint64_t>(K));
  // Hard assignments to the k-means++ seeds start the responsibilities.
  auto seeds = kmeans_plus_plus(x, K, gen);
  auto responsibilities = torch::one_hot(torch::cdist(x, seeds).argmin(1), K).to(torch::kDouble);  // [S,K]
  MixtureFit fit;
  double previous = -std::numeric_limits<double>::infinity();
  for (int it = 0; it < o.iterations; ++it) {
    // M step.
    auto counts = responsibilities.sum(0).clamp_min(1e-10);                  // [K]
    fit.weights = counts / static_cast<double>(S);
    fit.means = responsibilities.t().mm(x) / counts.unsqueeze(1);            // [K,Z]
    auto centred = x.unsqueeze(0) - fit.means.unsqueeze(1);                  // [K,S,Z]
    auto weighted = centred * responsibilities.t().unsqueeze(2);
    fit.covariances = weighted.transpose(1, 2).bmm(centred) / counts.view({K, 1, 1}) + floor.unsqueeze(0);
    // E step.
    auto L = torch::linalg_cholesky(fit.covariances);
    auto joint = component_log_densities(x, fit.means, L) + fit.weights.log().unsqueeze(0);  // [S,K]
    auto evidence = joint.logsumexp(1, true);
    responsibilities = (joint - evidence).exp();
    fit.log_likelihood = evidence.sum().item<double>();
    if (std::abs(fit.log_likelihood - previous) < o.tolerance * static_cast<double>(S)) break;
    previous = fit.log_likelihood;
  }
  return fit;
}

/// log N(z; μᵢ, diag σᵢ²) for every point and training posterior, without a [Q,S,Z] temporary.
/// @param[in] z [Q,Z] @param[in] mu [S,Z] @param[in] sigma [S,Z] @return [Q,S]
torch::Tensor posterior_log_densities(const torch::Tensor& z, const torch::Tensor& mu, const torch::Tensor& sigma) {
  auto precision = sigma.pow(-2);                                              // [S,Z]
  auto mahalanobis = z.pow(2).mm(precision.t()) - 2.0 * z.mm((mu * precision).t()) + (mu.pow(2) * precision).sum(1).unsqueeze(0);
  auto log_det = 2.0 * sigma.log().sum(1).unsqueeze(0);                        // [1,S]
  return -0.5 * (mahalanobis.clamp_min(0) + log_det + static_cast<double>(z.size(1)) * kLogTwoPi);
}

/// Free parameters of a K-component full-covariance mixture in Z dimensions.
double parameter_count(int64_t K, int64_t Z) { return static_cast<double>(K * (Z + Z * (Z + 1) / 2) + K - 1); }

}  // namespace

std::string to_string(LatentPriorKind kind) {
  switch (kind) {
    case LatentPriorKind::kStandardNormal: return "standard";
    case LatentPriorKind::kMixture: return "mixture";
    case LatentPriorKind::kPosterior: return "posterior";
  }
  return "?";
}

LatentPriorKind latent_prior_kind_from_string(const std::string& name) {
  for (const auto kind : {LatentPriorKind::kStandardNormal, LatentPriorKind::kMixture, LatentPriorKind::kPosterior})
    if (to_string(kind) == name) return kind;
  throw std::invalid_argument("latent prior: kind must be one of standard, mixture, posterior; got '" + name + "'");
}

void LatentPriorOptions::validate() const {
  if (kind == LatentPriorKind::kStandardNormal) throw std::invalid_argument("latent prior: a fitted prior's kind is posterior or mixture, got standard");
  if (components < 0) throw std::invalid_argument("latent prior: components must be >= 0 (0 = chosen by BIC), got " + std::to_string(components));
  if (max_components < 1) throw std::invalid_argument("latent prior: max_components must be >= 1, got " + std::to_string(max_components));
  if (iterations < 1) throw std::invalid_argument("latent prior: iterations must be >= 1");
  if (!(tolerance >= 0)) throw std::invalid_argument("latent prior: tolerance must be >= 0");
  if (!(regularisation > 0 && std::isfinite(regularisation))) throw std::invalid_argument("latent prior: regularisation must be positive");
}

LatentPrior::LatentPrior(torch::Tensor weights, torch::Tensor means, torch::Tensor covariances)
    : weights_(std::move(weights)), means_(std::move(means)), covariances_(std::move(covariances)) {
  cholesky_ = torch::linalg_cholesky(covariances_);
}

LatentPrior LatentPrior::standard_normal(int64_t latent_dim) {
  TORCH_CHECK(latent_dim > 0, "LatentPrior::standard_normal: latent_dim must be positive, got ", latent_dim);
  const auto f64 = torch::TensorOptions().dtype(torch::kDouble);
  LatentPrior p(torch::ones({1}, f64), torch::zeros({1, latent_dim}, f64), torch::eye(latent_dim, f64).unsqueeze(0));
  p.kind_ = LatentPriorKind::kStandardNormal;
  return p;
}

LatentPrior LatentPrior::fit(const torch::Tensor& mu, const torch::Tensor& sigma, const LatentPriorOptions& o, const torch::Tensor& betas) {
  o.validate();
  TORCH_CHECK(mu.dim() == 2 && mu.sizes() == sigma.sizes() && mu.size(0) >= 2, "LatentPrior::fit: expected mu and sigma [S,Z] with S >= 2, got ",
              mu.sizes(), " and ", sigma.sizes());
  auto x = mu.to(torch::kCPU, torch::kDouble).contiguous();
  TORCH_CHECK(torch::isfinite(x).all().item<bool>() && torch::isfinite(sigma).all().item<bool>(), "LatentPrior::fit: non-finite posteriors");
  const int64_t S = x.size(0), Z = x.size(1);
  // Each point stands for N(μᵢ, σᵢ²): the mean posterior variance widens every component; the
  // regularisation keeps a component of few points positive definite.
  auto posterior_variance = sigma.to(torch::kCPU, torch::kDouble).pow(2).mean(0);
  const double scale = x.var(0).mean().item<double>();
  auto floor = torch::diag(posterior_variance + o.regularisation * std::max(scale, 1e-12));
  MixtureFit best;
  double best_bic = std::numeric_limits<double>::infinity();
  std::vector<int64_t> candidates;
  if (o.components > 0) {
    candidates = {o.components};
  } else {
    for (int64_t K = 1; K <= o.max_components; K *= 2) candidates.push_back(K);
  }
  for (const int64_t K : candidates) {
    if (K > S) break;
    auto fit = fit_mixture(x, K, floor, o);
    const double bic = -2.0 * fit.log_likelihood + parameter_count(K, Z) * std::log(static_cast<double>(S));
    if (bic < best_bic) best_bic = bic, best = fit;
  }
  TORCH_CHECK(best.weights.defined(), "LatentPrior::fit: no mixture fitted (", S, " points, components ", o.components, ")");
  LatentPrior p(best.weights, best.means, best.covariances);
  p.fitted_on_ = S;
  p.chosen_by_bic_ = o.components == 0;
  p.posterior_mu_ = x;
  p.posterior_sigma_ = sigma.to(torch::kCPU, torch::kDouble).clamp_min(1e-12).contiguous();
  p.kind_ = o.kind;
  if (betas.defined()) {
    TORCH_CHECK(betas.dim() == 2 && betas.size(0) == S && torch::isfinite(betas).all().item<bool>(),
                "LatentPrior::fit: expected finite betas [", S, ",NB], got ", betas.sizes());
    p.betas_ = betas.to(torch::kCPU, torch::kFloat).contiguous();
  }
  return p;
}

LatentPrior LatentPrior::load(const std::string& path) {
  const NpzFile f = NpzFile::load(path);
  if (f.has("format") && f.string("format") != "motionspace.latent_prior.v1")
    throw ParseError(path, "format", "expected 'motionspace.latent_prior.v1', got '" + f.string("format") + "'");
  auto w = f.tensor("weights", torch::kDouble, {-1});
  const int64_t K = w.size(0);
  auto m = f.tensor("means", torch::kDouble, {K, -1});
  auto c = f.tensor("covariances", torch::kDouble, {K, m.size(1), m.size(1)});
  for (const auto& [key, t] : {std::pair<const char*, torch::Tensor>{"weights", w}, {"means", m}, {"covariances", c}})
    if (!torch::isfinite(t).all().item<bool>()) throw ParseError(path, key, "expected finite values, got NaN or Inf");
  if (K < 1 || (w < 0).any().item<bool>() || std::abs(w.sum().item<double>() - 1.0) > 1e-6)
    throw ParseError(path, "weights", "expected K >= 1 non-negative weights summing to 1");
  if (!torch::allclose(c, c.transpose(1, 2), 1e-6, 1e-9)) throw ParseError(path, "covariances", "expected symmetric matrices");
  const auto [L, info] = torch::linalg_cholesky_ex(c);
  if ((info != 0).any().item<bool>()) throw ParseError(path, "covariances", "expected positive definite matrices");
  LatentPrior p(w, m, c);
  if (f.has("posterior_mu")) {
    p.posterior_mu_ = f.tensor("posterior_mu", torch::kDouble, {-1, m.size(1)});
    p.posterior_sigma_ = f.tensor("posterior_sigma", torch::kDouble, {p.posterior_mu_.size(0), m.size(1)});
    if (!torch::isfinite(p.posterior_mu_).all().item<bool>()) throw ParseError(path, "posterior_mu", "expected finite values, got NaN or Inf");
    if (!(p.posterior_sigma_ > 0).all().item<bool>() || !torch::isfinite(p.posterior_sigma_).all().item<bool>())
      throw ParseError(path, "posterior_sigma", "expected finite positive values");
  }
  // Files written before the kind was kept hold a mixture or N(0, I).
  const bool standard = f.has("standard_normal") && f.scalar("standard_normal") != 0;
  try {
    p.kind_ = f.has("kind") ? latent_prior_kind_from_string(f.string("kind")) : standard ? LatentPriorKind::kStandardNormal : LatentPriorKind::kMixture;
  } catch (const std::invalid_argument& e) {
    throw ParseError(path, "kind", e.what());
  }
  if (p.kind_ == LatentPriorKind::kPosterior && !p.has_posteriors()) throw ParseError(path, "posterior_mu", "missing: the kind 'posterior' needs the training posteriors");
  p.fitted_on_ = f.has("fitted_on") ? static_cast<int64_t>(f.scalar("fitted_on")) : 0;
  p.chosen_by_bic_ = f.has("chosen_by_bic") && f.scalar("chosen_by_bic") != 0;
  if (f.has("betas")) {
    p.betas_ = f.tensor("betas", torch::kFloat, {-1, -1});
    if (!torch::isfinite(p.betas_).all().item<bool>()) throw ParseError(path, "betas", "expected finite values, got NaN or Inf");
    if (p.has_posteriors() && p.betas_.size(0) != p.posterior_mu_.size(0))
      throw ParseError(path, "betas", fmt::format("expected one body per training posterior ({}), got {}", p.posterior_mu_.size(0), p.betas_.size(0)));
  }
  return p;
}

void LatentPrior::save(const std::string& path) const {
  TORCH_CHECK(components() > 0, "LatentPrior::save: an empty prior");
  NpzWriter w;
  w.add_string("format", "motionspace.latent_prior.v1");
  w.add_string("kind", to_string(kind_));
  w.add("weights", weights_);
  w.add("means", means_);
  w.add("covariances", covariances_);
  w.add("standard_normal", torch::scalar_tensor(is_standard_normal() ? 1 : 0, torch::kLong));
  if (has_posteriors()) {
    w.add("posterior_mu", posterior_mu_);
    w.add("posterior_sigma", posterior_sigma_);
  }
  w.add("fitted_on", torch::scalar_tensor(fitted_on_, torch::kLong));
  w.add("chosen_by_bic", torch::scalar_tensor(chosen_by_bic_ ? 1 : 0, torch::kLong));
  if (has_betas()) w.add("betas", betas_);
  w.save(path);
}

LatentPrior LatentPrior::with_kind(LatentPriorKind kind) const {
  if (kind == LatentPriorKind::kPosterior && !has_posteriors())
    throw std::invalid_argument("latent prior: this prior keeps no training posteriors (refit it: `motionspace prior --model RUN`)");
  if (kind == LatentPriorKind::kMixture && is_standard_normal()) throw std::invalid_argument("latent prior: N(0, I) has no fitted mixture");
  if (kind == LatentPriorKind::kStandardNormal) {
    LatentPrior standard = standard_normal(latent_dim());
    standard.betas_ = betas_;
    return standard;
  }
  LatentPrior p = *this;
  p.kind_ = kind;
  return p;
}

torch::Tensor LatentPrior::sample(int64_t count, at::Generator& generator) const {
  TORCH_CHECK(components() > 0, "LatentPrior::sample: an empty prior");
  TORCH_CHECK(count >= 0, "LatentPrior::sample: count must be >= 0, got ", count);
  return sample_with_motions(count, generator).first;
}

std::pair<torch::Tensor, torch::Tensor> LatentPrior::sample_with_motions(int64_t count, at::Generator& generator) const {
  const int64_t Z = latent_dim();
  if (count == 0) return {torch::zeros({0, Z}), torch::zeros({0}, torch::kLong)};
  if (kind_ == LatentPriorKind::kPosterior) {
    auto motion = torch::randint(posterior_mu_.size(0), {count}, generator, torch::kLong);
    auto eps = torch::randn({count, Z}, generator, torch::kDouble);
    auto z = posterior_mu_.index_select(0, motion) + posterior_sigma_.index_select(0, motion) * eps;
    return {z.to(torch::kFloat), motion};
  }
  // N(0, I) draws exactly what `torch::randn` draws, so seeds keep their samples.
  if (is_standard_normal()) return {torch::randn({count, Z}, generator, torch::kFloat), torch::Tensor()};
  auto component = components() == 1 ? torch::zeros({count}, torch::kLong) : torch::multinomial(weights_, count, true, generator);
  auto eps = torch::randn({count, Z, 1}, generator, torch::kDouble);
  auto z = means_.index_select(0, component) + cholesky_.index_select(0, component).bmm(eps).squeeze(2);
  return {z.to(torch::kFloat), torch::Tensor()};
}

std::pair<torch::Tensor, torch::Tensor> LatentPrior::sample_with_betas(int64_t count, at::Generator& generator, at::Generator& body_generator) const {
  TORCH_CHECK(components() > 0, "LatentPrior::sample: an empty prior");
  TORCH_CHECK(count >= 0, "LatentPrior::sample: count must be >= 0, got ", count);
  auto [z, motion] = sample_with_motions(count, generator);
  if (!has_betas()) return {z, torch::Tensor()};
  if (motion.defined()) return {z, betas_.index_select(0, motion)};
  return {z, sample_betas(count, body_generator)};
}

torch::Tensor LatentPrior::log_prob(const torch::Tensor& z) const {
  TORCH_CHECK(z.dim() == 2 && z.size(1) == latent_dim(), "LatentPrior::log_prob: expected z [S,", latent_dim(), "], got ", z.sizes());
  const auto x = z.to(torch::kCPU, torch::kDouble);
  if (kind_ == LatentPriorKind::kPosterior)
    return posterior_log_densities(x, posterior_mu_, posterior_sigma_).logsumexp(1) - std::log(static_cast<double>(posterior_mu_.size(0)));
  auto joint = component_log_densities(x, means_, cholesky_) + weights_.log().unsqueeze(0);
  return joint.logsumexp(1);
}

torch::Tensor LatentPrior::sample_betas(int64_t count, at::Generator& generator) const {
  TORCH_CHECK(has_betas(), "LatentPrior::sample_betas: the prior keeps no training bodies");
  return betas_.index_select(0, torch::randint(betas_.size(0), {count}, generator, torch::kLong));
}

torch::Tensor LatentPrior::mean_betas() const {
  TORCH_CHECK(has_betas(), "LatentPrior::mean_betas: the prior keeps no training bodies");
  return betas_.mean(0);
}

std::string LatentPrior::description() const {
  if (is_standard_normal()) return "N(0, I)";
  if (kind_ == LatentPriorKind::kPosterior)
    return fmt::format("aggregate posterior of {} training motions (each draw one motion's N(mu, sigma^2), with its body)", posterior_mu_.size(0));
  return fmt::format("Gaussian mixture, {} component{}{}, full covariances, fitted on {} training posteriors", components(),
                     components() == 1 ? "" : "s", chosen_by_bic_ ? " (BIC)" : "", fitted_on_);
}

torch::Tensor latent_prototypes(const torch::Tensor& codes, int64_t count) {
  TORCH_CHECK(codes.dim() == 2 && codes.size(0) > 0 && count >= 1, "latent_prototypes: expected codes [S,Z] and count >= 1, got ", codes.sizes());
  return codes.index_select(0, farthest_point_sampling(codes, std::min(count, codes.size(0))).to(codes.device()));
}

torch::Tensor fit_beta_width(const torch::Tensor& betas, int64_t nb) {
  TORCH_CHECK(betas.dim() == 2 && nb >= 0, "fit_beta_width: expected betas [S,k] and nb >= 0, got ", betas.sizes(), " and ", nb);
  const int64_t k = betas.size(1);
  if (k >= nb) return betas.narrow(1, 0, nb).contiguous();
  return torch::cat({betas, torch::zeros({betas.size(0), nb - k}, betas.options())}, 1);
}

LatentPrior choose_prior(const LatentPrior& run_prior, const std::string& name) {
  if (name == "fitted") return run_prior;
  try {
    return run_prior.with_kind(latent_prior_kind_from_string(name));
  } catch (const std::invalid_argument& e) {
    if (name == "standard" || name == "mixture" || name == "posterior") throw;
    throw std::invalid_argument("prior: expected fitted, posterior, mixture or standard, got '" + name + "'");
  }
}

}  // namespace motionspace
