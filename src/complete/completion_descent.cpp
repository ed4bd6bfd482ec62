// The descents of one start (Section 5.1): Adam with GradNorm's weights, or L-BFGS with a
// strong-Wolfe line search on the scaled terms.
#include "completion_problem.h"

#include <torch/csrc/autograd/autograd.h>
#include <torch/optim/adam.h>
#include <torch/optim/lbfgs.h>

#include <cmath>
#include <limits>

#include "motionspace/train/gradnorm.h"

namespace motionspace::completion_detail {
namespace {

/// The variables a descent moves: z, and β and the rigid transform where they are fitted.
std::vector<torch::Tensor> variables(const CompletionProblem& pb, const StartState& s) {
  std::vector<torch::Tensor> params{s.z};
  if (pb.options.fit_betas) params.push_back(s.beta);
  if (pb.options.rigid) params.push_back(s.yaw), params.push_back(s.trans);
  return params;
}

/// Relative convergence over a sliding window of the (unweighted) data loss, read from the
/// device once per window.
class ConvergenceTest {
 public:
  explicit ConvergenceTest(double tolerance) : tolerance_(tolerance) {}
  /// @return true when the loss of `step` (0-based) fell by less than the tolerance since the last window
  bool converged(int step, const torch::Tensor& data_loss) {
    if (tolerance_ <= 0 || (step + 1) % CompletionOptions::kConvergenceWindow != 0) return false;
    const double now = data_loss.item<double>();
    const bool flat = std::isfinite(last_) && last_ - now < tolerance_ * std::abs(last_);
    last_ = now;
    return flat;
  }

 private:
  double tolerance_;
  double last_ = std::numeric_limits<double>::quiet_NaN();
};

/// GradNorm's Gᵢ = ‖∇_z (wᵢ Lᵢ)‖ with z as the shared layer: one pass per term (the step's
/// backward gives only their sum, and no network layer separates the terms here).
torch::Tensor weighted_gradient_norms_on_z(const std::vector<torch::Tensor>& losses, const torch::Tensor& weights, const torch::Tensor& z) {
  std::vector<torch::Tensor> norms;
  for (size_t i = 0; i < losses.size(); ++i) {
    auto g = torch::autograd::grad({losses[i]}, {z}, {}, /*retain_graph=*/true, /*create_graph=*/false, /*allow_unused=*/true)[0];
    norms.push_back(g.defined() ? weights[static_cast<int64_t>(i)] * g.norm() : torch::zeros({}, z.options()));
  }
  return torch::stack(norms).detach();
}

/// The start's final data terms, by `CompletionTerm`.
void record_terms(const CompletionProblem& pb, const std::vector<torch::Tensor>& losses, StartState& s) {
  for (size_t q = 0; q < losses.size(); ++q) s.terms[static_cast<size_t>(pb.terms[q])] = losses[q].item<double>();
}

}  // namespace

void descend_adam(const CompletionProblem& pb, StartState& s, int first, int count) {
  const auto& o = pb.options;
  torch::optim::Adam adam(variables(pb, s), torch::optim::AdamOptions(o.lr));
  GradNormOptions gno;
  gno.enabled = o.adaptive_weights && pb.terms.size() > 1;
  gno.min_weight = 1e-3;  // the completion's measurements (docs/completion.md) were taken with this floor
  GradNorm gradnorm(static_cast<int>(pb.terms.size()), gno, pb.fopt.device());
  ConvergenceTest convergence(o.tolerance);
  for (int it = first; it < first + count; ++it) {
    const auto t0 = Clock::now();
    auto [m, M] = pb.meshes_at(s.z, s.beta, s.yaw, s.trans);
    const auto losses = pb.data_terms(m, M);
    if (gno.enabled) gradnorm.update(losses, weighted_gradient_norms_on_z(losses, gradnorm.weights().to(s.z.device()), s.z));
    auto data = gno.enabled ? gradnorm.weighted_sum(losses) : sum_of(losses);
    auto loss = data + pb.prior(s.z, s.beta);
    adam.zero_grad();
    loss.backward();
    const double progress = o.iterations > 1 ? static_cast<double>(it) / (o.iterations - 1) : 1.0;
    for (auto& g : adam.param_groups())
      static_cast<torch::optim::AdamOptions&>(g.options()).lr(o.lr * (o.lr_final_fraction + (1 - o.lr_final_fraction) * 0.5 * (1 + std::cos(M_PI * progress))));
    adam.step();
    s.step_seconds += since(t0);
    ++s.steps;
    // The terms are read at the last step only (a host copy every step would sync a CUDA device).
    const bool last = it + 1 == first + count || convergence.converged(it - first, sum_of(losses).detach());
    if (last) {
      record_terms(pb, losses, s);
      break;
    }
  }
  s.weights = gradnorm.weights().to(torch::kCPU);
  if (!gno.enabled) s.weights = torch::ones({static_cast<int64_t>(pb.terms.size())});
}

void descend_lbfgs(const CompletionProblem& pb, StartState& s, int evaluations) {
  const auto& o = pb.options;
  const double n_terms = static_cast<double>(pb.terms.size());
  torch::optim::LBFGSOptions lo(1.0);
  lo.max_iter(evaluations).max_eval(evaluations).history_size(20).line_search_fn("strong_wolfe");
  lo.tolerance_change(o.tolerance > 0 ? o.tolerance * 1e-2 : 1e-12).tolerance_grad(1e-9);
  torch::optim::LBFGS lbfgs(variables(pb, s), lo);
  auto closure = [&] {
    const auto t0 = Clock::now();
    lbfgs.zero_grad();
    auto [m, M] = pb.meshes_at(s.z, s.beta, s.yaw, s.trans);
    const auto losses = pb.data_terms(m, M);
    if (s.term_scale.empty()) {  // the start's first evaluation fixes the scaling
      for (const auto& l : losses) s.term_scale.push_back(1.0 / l.detach().clamp_min(1e-12));
      s.prior_scale = n_terms / sum_of(losses).detach().clamp_min(1e-12);  // the prior keeps its ratio to the raw sum
    }
    auto weighted = losses[0] * s.term_scale[0];
    for (size_t q = 1; q < losses.size(); ++q) weighted = weighted + losses[q] * s.term_scale[q];
    auto loss = weighted / n_terms + pb.prior(s.z, s.beta) * s.prior_scale;
    loss.backward();
    s.step_seconds += since(t0);
    ++s.steps;
    return loss;
  };
  lbfgs.step(closure);
  // The terms where L-BFGS left the variables: the strong-Wolfe search may end on a point it
  // evaluated before its last evaluation.
  torch::NoGradGuard ng;
  auto [m, M] = pb.meshes_at(s.z, s.beta, s.yaw, s.trans);
  record_terms(pb, pb.data_terms(m, M), s);
  s.weights = (torch::stack(s.term_scale) / (s.prior_scale * n_terms)).to(torch::kCPU);  // relative to the raw sum's unit weights
}

}  // namespace motionspace::completion_detail
