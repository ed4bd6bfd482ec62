#include "motionspace/train/fused_adam.h"

#include <ATen/Parallel.h>
#include <c10/util/C++17.h>

#include <cmath>

namespace motionspace {
namespace {

struct AdamScalars {
  float beta1, beta2, step_size, inv_sqrt_bias2, eps, scale;
};

/// m ← β₁m + (1−β₁)g, v ← β₂v + (1−β₂)g², p ← p − step_size · m / (√v / √(1−β₂ᵗ) + ε), g scaled
/// first, on elements [begin, end). Compiled for AVX-512 and AVX2 besides the baseline, the CPU's
/// best picked at load time: the baseline's SSE2 square roots and divisions bound this loop.
__attribute__((target_clones("avx512f", "avx2", "default"))) void update_span(float* p, const float* g, float* m, float* v, int64_t begin,
                                                                               int64_t end, const AdamScalars& s) {
#pragma omp simd
  for (int64_t i = begin; i < end; ++i) {
    const float gi = g[i] * s.scale;
    const float mi = s.beta1 * m[i] + (1.0f - s.beta1) * gi;
    const float vi = s.beta2 * v[i] + (1.0f - s.beta2) * gi * gi;
    m[i] = mi;
    v[i] = vi;
    p[i] -= s.step_size * mi / (std::sqrt(vi) * s.inv_sqrt_bias2 + s.eps);
  }
}

void fused_update(float* p, const float* g, float* m, float* v, int64_t n, const AdamScalars& s) {
  at::parallel_for(0, n, 1 << 15, [&](int64_t begin, int64_t end) { update_span(p, g, m, v, begin, end, s); });
}

bool fusable(const torch::Tensor& p, const torch::Tensor& g, const torch::optim::AdamParamState& st) {
  auto ok = [](const torch::Tensor& t) { return t.device().is_cpu() && t.scalar_type() == torch::kFloat && t.is_contiguous(); };
  return ok(p) && ok(g) && ok(st.exp_avg()) && ok(st.exp_avg_sq());
}

}  // namespace

torch::Tensor FusedAdam::step(LossClosure closure) {
  torch::Tensor loss;
  if (closure) {
    at::AutoGradMode enable_grad(true);
    loss = closure();
  }
  step_scaled(torch::ones({}));
  return loss;
}

void FusedAdam::step_scaled(const torch::Tensor& gradient_scale) {
  torch::NoGradGuard no_grad;
  bool scale_read = false;
  float scale = 1.0f;
  for (auto& group : param_groups_) {
    const auto& o = static_cast<const torch::optim::AdamOptions&>(group.options());
    const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
    for (auto& p : group.params()) {
      if (!p.grad().defined()) continue;
      // State as torch::optim::Adam keys and creates it, so checkpoints stay interchangeable.
      const auto key = c10::guts::to_string(p.unsafeGetTensorImpl());
      if (!state_.count(key)) {
        auto st = std::make_unique<torch::optim::AdamParamState>();
        st->step(0);
        st->exp_avg(torch::zeros_like(p, torch::MemoryFormat::Preserve));
        st->exp_avg_sq(torch::zeros_like(p, torch::MemoryFormat::Preserve));
        if (o.amsgrad()) st->max_exp_avg_sq(torch::zeros_like(p, torch::MemoryFormat::Preserve));
        state_[key] = std::move(st);
      }
      auto& st = static_cast<torch::optim::AdamParamState&>(*state_[key]);
      st.step(st.step() + 1);
      const double bias1 = 1 - std::pow(beta1, static_cast<double>(st.step())), bias2 = 1 - std::pow(beta2, static_cast<double>(st.step()));
      const double step_size = o.lr() / bias1;
      const auto& g = p.grad();
      if (fusable(p, g, st) && !o.amsgrad() && o.weight_decay() == 0) {
        if (!scale_read) {
          scale = gradient_scale.item<float>();
          scale_read = true;
        }
        const AdamScalars s{static_cast<float>(beta1), static_cast<float>(beta2), static_cast<float>(step_size),
                            static_cast<float>(1 / std::sqrt(bias2)), static_cast<float>(o.eps()), scale};
        fused_update(p.data_ptr<float>(), g.data_ptr<float>(), st.exp_avg().data_ptr<float>(), st.exp_avg_sq().data_ptr<float>(), p.numel(), s);
        continue;
      }
      // The tensor operations of torch::optim::Adam (the scale stays on the device).
      auto grad = g * gradient_scale.to(g.device());
      if (o.weight_decay() != 0) grad = grad.add(p, o.weight_decay());
      st.exp_avg().mul_(beta1).add_(grad, 1 - beta1);
      st.exp_avg_sq().mul_(beta2).addcmul_(grad, grad, 1 - beta2);
      torch::Tensor denom;
      if (o.amsgrad()) {
        torch::max_out(st.max_exp_avg_sq(), st.exp_avg_sq(), st.max_exp_avg_sq());
        denom = (st.max_exp_avg_sq().sqrt() / std::sqrt(bias2)).add_(o.eps());
      } else {
        denom = (st.exp_avg_sq().sqrt() / std::sqrt(bias2)).add_(o.eps());
      }
      p.addcdiv_(st.exp_avg(), denom, -step_size);
    }
  }
}

void FusedAdam::clear_gradients() {
  for (auto& group : param_groups_)
    for (auto& p : group.params())
      if (p.grad().defined()) p.mutable_grad().reset();
}

torch::Tensor gradient_clip_scale(const std::vector<torch::Tensor>& params, double clip) {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> norms;
  for (const auto& p : params)
    if (p.grad().defined()) norms.push_back(p.grad().norm());
  if (clip <= 0 || norms.empty()) return torch::ones({}, params.empty() ? torch::TensorOptions() : params[0].options());
  auto total = torch::stack(norms).norm();
  return (clip / (total + 1e-6)).clamp_max(1.0);
}

}  // namespace motionspace
