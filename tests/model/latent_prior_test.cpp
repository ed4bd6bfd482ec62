// The latent prior `sample` draws from: the training posteriors themselves, or a Gaussian mixture fitted to them.
#include <gtest/gtest.h>

#include <ATen/CPUGeneratorImpl.h>

#include <filesystem>

#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/model/latent_prior.h"
#include "test_util.h"

namespace motionspace {
namespace {

/// Two well separated Gaussian clusters in 6 dimensions, 300 and 100 points.
std::pair<torch::Tensor, torch::Tensor> two_clusters() {
  auto gen = at::detail::createCPUGenerator(3);
  auto a = torch::randn({300, 6}, gen, torch::kDouble) * 0.5;
  auto b = torch::randn({100, 6}, gen, torch::kDouble) * torch::tensor({1.0, 0.2, 0.2, 0.2, 0.2, 0.2}, torch::kDouble) + 8.0;
  auto mu = torch::cat({a, b});
  return {mu, torch::full_like(mu, 0.01)};
}

LatentPriorOptions mixture_options() {
  LatentPriorOptions o;
  o.kind = LatentPriorKind::kMixture;
  return o;
}

TEST(LatentPrior, BicFindsTwoClustersAndSamplesMatchThem) {
  auto [mu, sigma] = two_clusters();
  const LatentPrior p = LatentPrior::fit(mu, sigma, mixture_options());
  ASSERT_EQ(p.components(), 2) << p.description();
  auto w = std::get<0>(p.weights().sort());
  EXPECT_NEAR(w[0].item<double>(), 0.25, 0.01);
  auto gen = at::detail::createCPUGenerator(1);
  auto z = p.sample(20000, gen).to(torch::kDouble);
  ASSERT_EQ(z.sizes(), (std::vector<int64_t>{20000, 6}));
  EXPECT_NEAR(z.mean().item<double>(), mu.mean().item<double>(), 0.05);
  auto far = z.select(1, 0) > 4.0;
  EXPECT_NEAR(far.to(torch::kDouble).mean().item<double>(), 0.25, 0.015);
  // The far cluster's spread along its first axis (1.0) and across it (0.2) is kept.
  auto zb = z.index({far}), data_b = mu.narrow(0, 300, 100);
  EXPECT_NEAR(zb.select(1, 0).std().item<double>(), data_b.select(1, 0).std().item<double>(), 0.04);
  EXPECT_NEAR(zb.select(1, 3).std().item<double>(), data_b.select(1, 3).std().item<double>(), 0.01);
  // Points of the data are likely, the empty space between the clusters is not.
  auto between = torch::full({1, 6}, 4.0, torch::kDouble);
  EXPECT_GT(p.log_prob(mu.narrow(0, 0, 1)).item<double>(), p.log_prob(between).item<double>() + 20.0);
}

TEST(LatentPrior, OneComponentIsTheSampleCovarianceWidenedByThePosteriors) {
  auto gen = at::detail::createCPUGenerator(5);
  auto mu = torch::randn({2000, 3}, gen, torch::kDouble) * torch::tensor({2.0, 1.0, 0.5}, torch::kDouble) + 1.0;
  auto sigma = torch::full_like(mu, 0.3);
  LatentPriorOptions o = mixture_options();
  o.components = 1;
  const LatentPrior p = LatentPrior::fit(mu, sigma, o);
  auto expected = torch::cov(mu.t()) * (1999.0 / 2000.0) + torch::eye(3, torch::kDouble) * 0.09;
  EXPECT_LT((p.covariances()[0] - expected).abs().max().item<double>(), 5e-3);
  EXPECT_LT((p.means()[0] - mu.mean(0)).abs().max().item<double>(), 1e-9);
}

TEST(LatentPrior, StandardNormalDrawsWhatRandnDraws) {
  const LatentPrior p = LatentPrior::standard_normal(4);
  EXPECT_TRUE(p.is_standard_normal());
  auto g1 = at::detail::createCPUGenerator(9), g2 = at::detail::createCPUGenerator(9);
  EXPECT_TRUE(torch::equal(p.sample(5, g1), torch::randn({5, 4}, g2, torch::kFloat)));
  EXPECT_NEAR(p.log_prob(torch::zeros({1, 4})).item<double>(), -2.0 * std::log(2 * M_PI), 1e-9);
}

TEST(LatentPrior, PosteriorDrawsTrainingPosteriorsWithTheirBodies) {
  auto gen = at::detail::createCPUGenerator(4);
  auto mu = torch::randn({50, 5}, gen, torch::kDouble) * 3.0;
  auto sigma = torch::rand({50, 5}, gen, torch::kDouble) * 0.05 + 0.01;
  auto betas = torch::arange(50, torch::kFloat).unsqueeze(1).repeat({1, 2});  // body i = (i, i)
  const LatentPrior p = LatentPrior::fit(mu, sigma, {}, betas);
  ASSERT_EQ(p.kind(), LatentPriorKind::kPosterior);
  EXPECT_NE(p.description().find("aggregate posterior of 50"), std::string::npos) << p.description();
  auto g1 = at::detail::createCPUGenerator(8), g2 = at::detail::createCPUGenerator(9);
  auto [z, b] = p.sample_with_betas(4000, g1, g2);
  ASSERT_EQ(b.sizes(), (std::vector<int64_t>{4000, 2}));
  // Each draw is N(μᵢ, σᵢ²) of the training motion whose body it carries.
  auto motion = b.select(1, 0).to(torch::kLong);
  auto standardised = (z.to(torch::kDouble) - mu.index_select(0, motion)) / sigma.index_select(0, motion);
  EXPECT_NEAR(standardised.mean().item<double>(), 0.0, 0.02);
  EXPECT_NEAR(standardised.std().item<double>(), 1.0, 0.02);
  EXPECT_GT(std::get<0>(at::_unique(motion)).numel(), 45);
  // log q(z) is the mean of the posteriors' densities: high at a training μ, low between them.
  auto at_mu = p.log_prob(mu.narrow(0, 0, 1)), between = p.log_prob(0.5 * (mu.narrow(0, 0, 1) + mu.narrow(0, 1, 1)));
  EXPECT_NEAR(at_mu.item<double>(),
              (-0.5 * 5 * std::log(2 * M_PI) - sigma[0].log().sum().item<double>() - std::log(50.0)), 0.05);
  EXPECT_GT(at_mu.item<double>(), between.item<double>() + 100.0);
  // The mixture and N(0, I) stay reachable; N(0, I) keeps the bodies and draws what randn draws.
  EXPECT_EQ(p.with_kind(LatentPriorKind::kMixture).kind(), LatentPriorKind::kMixture);
  const LatentPrior standard = choose_prior(p, "standard");
  EXPECT_TRUE(standard.is_standard_normal() && standard.has_betas());
  auto g3 = at::detail::createCPUGenerator(2), g4 = at::detail::createCPUGenerator(2);
  EXPECT_TRUE(torch::equal(standard.sample(3, g3), torch::randn({3, 5}, g4, torch::kFloat)));
  EXPECT_THROW(choose_prior(p, "flow"), std::invalid_argument);
  EXPECT_THROW(LatentPrior::standard_normal(3).with_kind(LatentPriorKind::kPosterior), std::invalid_argument);
}

TEST(LatentPrior, SavesLoadsAndRejectsBadFiles) {
  auto [mu, sigma] = two_clusters();
  const LatentPrior p = LatentPrior::fit(mu, sigma);
  const std::string dir = test::temp_dir("prior");
  const std::string path = dir + "/prior.npz";
  p.save(path);
  const LatentPrior q = LatentPrior::load(path);
  EXPECT_EQ(q.components(), p.components());
  EXPECT_EQ(q.description(), p.description());
  auto g1 = at::detail::createCPUGenerator(2), g2 = at::detail::createCPUGenerator(2);
  EXPECT_TRUE(torch::equal(p.sample(10, g1), q.sample(10, g2)));
  EXPECT_EQ(q.kind(), LatentPriorKind::kPosterior);
  auto g5 = at::detail::createCPUGenerator(2), g6 = at::detail::createCPUGenerator(2);
  EXPECT_TRUE(torch::equal(p.with_kind(LatentPriorKind::kMixture).sample(10, g5), q.with_kind(LatentPriorKind::kMixture).sample(10, g6)));
  // NaN, a non-positive-definite covariance, weights that do not sum to one.
  auto write = [&](const std::string& name, const torch::Tensor& w, const torch::Tensor& m, const torch::Tensor& c) {
    NpzWriter out;
    out.add("weights", w);
    out.add("means", m);
    out.add("covariances", c);
    out.save(dir + "/" + name);
    return dir + "/" + name;
  };
  auto eye = torch::eye(2, torch::kDouble).unsqueeze(0);
  auto nan = torch::zeros({1, 2}, torch::kDouble);
  nan[0][1] = std::nan("");
  EXPECT_THROW(LatentPrior::load(write("nan.npz", torch::ones({1}, torch::kDouble), nan, eye)), ParseError);
  EXPECT_THROW(LatentPrior::load(write("npd.npz", torch::ones({1}, torch::kDouble), torch::zeros({1, 2}, torch::kDouble), -eye)), ParseError);
  EXPECT_THROW(LatentPrior::load(write("w.npz", torch::full({1}, 0.5, torch::kDouble), torch::zeros({1, 2}, torch::kDouble), eye)), ParseError);
  // A file of a mixture alone (as written before the posteriors were kept) loads as a mixture.
  const LatentPrior old = LatentPrior::load(write("old.npz", torch::ones({1}, torch::kDouble), torch::zeros({1, 2}, torch::kDouble), eye));
  EXPECT_EQ(old.kind(), LatentPriorKind::kMixture);
  EXPECT_FALSE(old.has_posteriors());
  EXPECT_THROW(choose_prior(old, "posterior"), std::invalid_argument);
  NpzWriter bad;
  bad.add_string("kind", "posterior");
  bad.add("weights", torch::ones({1}, torch::kDouble));
  bad.add("means", torch::zeros({1, 2}, torch::kDouble));
  bad.add("covariances", eye);
  bad.save(dir + "/no_posteriors.npz");
  EXPECT_THROW(LatentPrior::load(dir + "/no_posteriors.npz"), ParseError);
  EXPECT_THROW(LatentPrior::fit(mu, sigma, [] { LatentPriorOptions o; o.regularisation = 0; return o; }()), std::invalid_argument);
}

}  // namespace
}  // namespace motionspace
