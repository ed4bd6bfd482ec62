#include "motionspace/model/cvae.h"

#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/serialize/archive.h>

#include <sstream>

#include "test_util.h"

namespace motionspace {
namespace {

CvaeOptions small(const std::string& arch) {
  return CvaeOptions().latent_dim(16).beta_dim(8).num_anchors(20).hidden(64).architecture(arch);
}

TEST(Cvae, DecodedTimestampsAreValidForBothArchitectures) {
  for (const std::string arch : {"mlp", "conv"}) {
    torch::manual_seed(0);
    Cvae model(small(arch));
    MotionStats st = MotionStats::from_data(torch::randn({10, 20, 24, 6}), torch::randn({10, 20, 3}),
                                            torch::linspace(0, 1, 20).unsqueeze(0) * torch::linspace(0.6, 1.4, 10).unsqueeze(1));
    model->set_stats(st);
    // Wild latent vectors still decode to valid timing within the data's duration range.
    auto z = 10 * torch::randn({32, 16});
    auto m = model->decode(z, torch::randn({32, 10}));
    EXPECT_EQ(m.theta.sizes(), (std::vector<int64_t>{32, 20, 24, 6})) << arch;
    EXPECT_EQ(m.gamma.sizes(), (std::vector<int64_t>{32, 20, 3})) << arch;
    EXPECT_EQ(m.tau.select(1, 0).abs().max().item<double>(), 0.0) << arch;
    EXPECT_TRUE((m.tau.diff(1, 1) > 0).all().item<bool>()) << arch;
    auto d = m.tau.select(1, -1);
    EXPECT_GE(d.min().item<double>(), 0.6 - 1e-5) << arch;
    EXPECT_LE(d.max().item<double>(), 1.4 + 1e-5) << arch;
    // Encoder → (μ, log σ²) of the latent size; training mode samples, eval mode uses μ.
    auto out = model->forward(torch::randn({4, 20, 24, 6}), torch::randn({4, 20, 3}), m.tau.narrow(0, 0, 4), torch::zeros({4, 10}));
    EXPECT_EQ(out.mu.sizes(), (std::vector<int64_t>{4, 16}));
    EXPECT_GT((out.z - out.mu).abs().max().item<double>(), 0.0);
    model->eval();
    auto ev = model->forward(torch::randn({4, 20, 24, 6}), torch::randn({4, 20, 3}), m.tau.narrow(0, 0, 4), torch::zeros({4, 10}));
    EXPECT_TRUE(torch::equal(ev.z, ev.mu));
    EXPECT_TRUE(model->last_shared_weight().requires_grad());
  }
}

TEST(Cvae, TimestampsAreEvenlySpacedUnlessFree) {
  // The data's anchors are sampled evenly in time (Section 3.1), so by default the decoder keeps
  // them so and decodes the duration alone; "free" decodes one increment per anchor.
  MotionStats st = MotionStats::from_data(torch::randn({10, 20, 24, 6}), torch::randn({10, 20, 3}),
                                          torch::linspace(0, 1, 20).unsqueeze(0) * torch::linspace(0.6, 1.4, 10).unsqueeze(1));
  auto spacing_spread = [&](const std::string& timestamps) {
    torch::manual_seed(0);
    Cvae model(small("mlp").timestamps(timestamps));
    model->set_stats(st);
    auto m = model->decode(10 * torch::randn({32, 16}), torch::randn({32, 10}));
    auto steps = m.tau.diff(1, 1) / (m.tau.select(1, -1).unsqueeze(1) / 19.0);  // 1 where evenly spaced
    EXPECT_TRUE((m.tau.diff(1, 1) > 0).all().item<bool>()) << timestamps;
    return (steps - 1).abs().max().item<double>();
  };
  EXPECT_LT(spacing_spread("uniform"), 1e-5);
  EXPECT_GT(spacing_spread("free"), 0.01);
  EXPECT_EQ(CvaeOptions().timestamps(), "uniform");
  EXPECT_THROW(small("mlp").timestamps("warped").validate(), std::invalid_argument);
}

TEST(Cvae, SharedLayerTapGivesEachTermsGradientNormFromOneBackward) {
  for (const std::string arch : {"residual", "mlp", "conv"}) {
    torch::manual_seed(1);
    Cvae model(small(arch));
    MotionStats st = MotionStats::from_data(torch::randn({30, 20, 24, 6}), torch::randn({30, 20, 3}),
                                            torch::linspace(0, 1, 20).unsqueeze(0) * torch::linspace(0.6, 1.4, 30).unsqueeze(1),
                                            arch == "residual" ? 8 : 0);
    model->set_stats(st);
    {
      torch::NoGradGuard no_grad;  // the residual model's heads start at zero: give them a gradient to pass on
      for (auto& p : model->parameters()) p.add_(0.05 * torch::randn_like(p));
    }
    model->set_tap_shared_layer(true);
    model->train();
    auto z = torch::randn({6, 16});
    auto betas = torch::randn({6, 8});
    auto m = model->decode(z, betas);
    std::vector<torch::Tensor> L = {m.theta.sin().pow(2).sum(), (m.gamma - 1).pow(2).sum(), m.tau.pow(2).sum()};
    const std::vector<double> w = {2.0, 0.5, 1.5};
    auto W = model->last_shared_weight();
    auto norm_of = [&](const torch::Tensor& loss) { return torch::autograd::grad({loss}, {W}, {}, true)[0].norm().item<double>(); };
    const double ref0 = norm_of(w[0] * L[0]), ref1 = norm_of(w[1] * L[1]), ref2 = norm_of(w[2] * L[2]);
    const double ref01 = norm_of(w[0] * L[0] + w[1] * L[1]);
    (w[0] * L[0] + w[1] * L[1] + w[2] * L[2]).backward();  // the step's one backward
    const auto& g = model->shared_layer_tap().head_gradients;
    auto norms = model->shared_gradient_norms({g[0], g[1], g[2], g[0] + g[1]});
    EXPECT_NEAR(norms[0].item<double>(), ref0, 1e-4 * ref0) << arch;
    EXPECT_NEAR(norms[1].item<double>(), ref1, 1e-4 * ref1) << arch;
    EXPECT_NEAR(norms[2].item<double>(), ref2, 1e-4 * ref2) << arch;
    EXPECT_NEAR(norms[3].item<double>(), ref01, 1e-4 * ref01) << arch;  // a term read through two heads (phase 2's L_spatial)
    EXPECT_GT(ref2, 0.0) << arch;
    // Recording changes no value.
    model->eval();
    torch::NoGradGuard no_grad;
    auto plain = model->decode(z, betas);
    EXPECT_TRUE(torch::allclose(plain.theta, m.theta.detach())) << arch;
    EXPECT_TRUE(torch::allclose(plain.tau, m.tau.detach())) << arch;
  }
}

TEST(Cvae, InitialisationIsReproducibleFromTheSeed) {
  torch::manual_seed(42);
  Cvae a(small("mlp"));
  torch::manual_seed(42);
  Cvae b(small("mlp"));
  auto pa = a->parameters(), pb = b->parameters();
  ASSERT_EQ(pa.size(), pb.size());
  for (size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(torch::equal(pa[i], pb[i]));
  EXPECT_THROW(Cvae(small("transformer")), std::invalid_argument);
}

TEST(Cvae, LoadsTheEarlierSingleHeadCheckpointLayout) {
  torch::manual_seed(3);
  Cvae model(small("residual"));
  std::vector<torch::Tensor> weights, biases;
  {
    torch::NoGradGuard no_grad;
    for (const char* name : {"head_theta", "head_gamma", "head_time"}) {
      auto& head = *model->named_children()[name];
      for (auto& p : head.parameters()) p.normal_(0, 0.1);
      weights.push_back(head.named_parameters()["weight"]);
      biases.push_back(head.named_parameters()["bias"]);
    }
  }
  // The earlier layout: the three output layers stacked as one `head`.
  torch::serialize::OutputArchive old_layout, old_head;
  for (const auto& p : model->named_parameters(/*recurse=*/false)) old_layout.write(p.key(), p.value());
  for (const auto& b : model->named_buffers(/*recurse=*/false)) old_layout.write(b.key(), b.value(), /*is_buffer=*/true);
  for (const auto& child : model->named_children()) {
    if (child.key().rfind("head_", 0) == 0) continue;
    torch::serialize::OutputArchive child_archive;
    child.value()->save(child_archive);
    old_layout.write(child.key(), child_archive);
  }
  old_head.write("weight", torch::cat(weights, 0));
  old_head.write("bias", torch::cat(biases, 0));
  old_layout.write("head", old_head);
  std::stringstream bytes;
  old_layout.save_to(bytes);

  torch::manual_seed(4);
  Cvae loaded(small("residual"));
  torch::serialize::InputArchive in;
  in.load_from(bytes);
  loaded->load(in);
  model->eval();
  loaded->eval();
  auto z = torch::randn({3, 16});
  auto betas = torch::randn({3, 8});
  auto a = model->decode(z, betas), b = loaded->decode(z, betas);
  EXPECT_TRUE(torch::allclose(a.theta, b.theta));
  EXPECT_TRUE(torch::allclose(a.gamma, b.gamma));
  EXPECT_TRUE(torch::allclose(a.tau, b.tau));
  EXPECT_GT(a.theta.abs().max().item<double>(), 0.0);
}

TEST(Cvae, KlDivergence) {
  EXPECT_NEAR(kl_divergence(torch::zeros({3, 8}), torch::zeros({3, 8})).item<double>(), 0.0, 1e-9);
  // KL(N(1, 1) ‖ N(0, 1)) = 1/2 per dimension.
  EXPECT_NEAR(kl_divergence(torch::ones({2, 4}), torch::zeros({2, 4})).item<double>(), 2.0, 1e-6);
  EXPECT_GT(kl_divergence(torch::zeros({1, 4}), torch::full({1, 4}, 1.0)).item<double>(), 0.0);
}

}  // namespace
}  // namespace motionspace
