// Motion completion (Section 5.1): every start descended, coarse then fine, and the best kept.
#include "motionspace/complete/completion.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <tuple>

#include "completion_problem.h"
#include "motionspace/model/latent_prior.h"
#include "motionspace/motion/motion.h"

namespace motionspace {
namespace {

using namespace completion_detail;

StartState initial_state(const CompletionProblem& pb, const StartGuess& guess, const torch::Tensor& beta0) {
  StartState s;
  s.z = guess.z.clone().requires_grad_(true);
  s.beta = beta0.clone().requires_grad_(pb.options.fit_betas);
  s.yaw = guess.yaw.clone().requires_grad_(pb.options.rigid);
  s.trans = pb.centred_translation(s.z, s.beta, s.yaw).requires_grad_(pb.options.rigid);
  return s;
}

/// The result's variables and terms from start `start`'s final state `s` (data loss `total`).
void keep_start(const CompletionProblem& pb, const StartState& s, int start, double total, CompletionResult& best) {
  best.loss_total = total;
  best.loss_dense = s.terms[static_cast<size_t>(CompletionTerm::kDense)];
  best.loss_mocap = s.terms[static_cast<size_t>(CompletionTerm::kMarkers)];
  best.loss_time = s.terms[static_cast<size_t>(CompletionTerm::kTime)];
  best.best_start = start;
  best.z = s.z.detach().to(torch::kCPU).squeeze(0);
  best.betas = s.beta.detach().to(torch::kCPU).squeeze(0);
  best.yaw = s.yaw.item<double>();
  best.translation = s.trans.detach().to(torch::kCPU);
  best.weights = torch::zeros({kCompletionTerms});
  for (size_t q = 0; q < pb.terms.size(); ++q) best.weights[static_cast<int64_t>(pb.terms[q])] = s.weights[static_cast<int64_t>(q)].item<float>();
  best.iterations = s.steps;
}

/// The completed motion on every anchor from the best start's variables, with its residuals.
void finish_result(const CompletionProblem& pb, CompletionResult& best) {
  torch::NoGradGuard no_grad;
  const auto dev = pb.fopt.device();
  auto z = best.z.to(dev).unsqueeze(0), beta = best.betas.to(dev).unsqueeze(0);
  auto m = apply_rigid(pb.body, pb.decoder.decode(z, beta), beta, torch::full({1}, best.yaw, pb.fopt), best.translation.to(dev));
  best.motion = {m.theta.to(torch::kCPU), m.gamma.to(torch::kCPU), m.tau.to(torch::kCPU)};
  auto V = anchor_meshes(pb.body, m.theta, m.gamma, beta)[0];  // [N,V,3]
  auto observed = pb.observed_meshes(m, beta);                 // [F,V,3]
  best.residual_mm = pb.obs.residual_mm(observed);
  best.vertices = V.to(torch::kCPU);
  best.observed_vertices = observed.to(torch::kCPU);
}

}  // namespace

CompletionResult complete_motion(CvaeImpl& model, BodyModelImpl& body, const CompletionInput& in, const CompletionOptions& o) {
  const bool was_training = model.is_training();
  model.eval();
  for (auto& p : model.parameters()) p.set_requires_grad(false);
  struct Restore {  // also when the completion throws
    CvaeImpl& m;
    bool training;
    ~Restore() {
      for (auto& p : m.parameters()) p.set_requires_grad(true);
      m.train(training);
    }
  } restore{model, was_training};
  return complete_motion(MotionDecoder::from_cvae(model, body.num_betas()), body, in, o);
}

CompletionResult complete_motion(const MotionDecoder& decoder, BodyModelImpl& body, const CompletionInput& in, const CompletionOptions& o) {
  const auto t_start = Clock::now();
  o.validate();
  TORCH_CHECK(decoder.decode && decoder.latent_dim > 0, "complete_motion: the decoder is empty");
  const int64_t Z = decoder.latent_dim, k = std::min<int64_t>(decoder.beta_dim, body.num_betas());
  const auto dev = body.device();
  const auto fopt = torch::TensorOptions().dtype(torch::kFloat).device(dev);
  // 1. Observations on the device, and which of (dense, mocap, time) are present.
  const int64_t N = [&] {
    torch::NoGradGuard ng;
    return decoder.decode(torch::zeros({1, Z}, fopt), torch::zeros({1, k}, fopt)).tau.size(1);
  }();
  in.validate(N, body.num_vertices());
  ObservationTerms obs(in, dev, o.coverage_weighted);
  if (!obs.has_dense() && !obs.has_mocap() && !obs.has_time())
    throw std::invalid_argument("completion: nothing observed (all scans empty, no marker observed)");
  CompletionProblem pb{decoder, body, obs, o, torch::tensor(in.frames, torch::kLong).to(dev), present_terms(obs), fopt, {}};
  if (in.at_times) pb.sample_times = offsets_from_first(in.times, fopt);
  // Coarse to fine: the same problem through a subset of the observed frames and of the points of dense scans.
  const auto coarse_input = coarse_input_of(in, o);
  const bool coarse = coarse_input.has_value();
  ObservationTerms coarse_obs = coarse ? ObservationTerms(*coarse_input, dev, o.coverage_weighted) : ObservationTerms(CompletionInput{}, dev);
  CompletionProblem pb_coarse{decoder, body, coarse ? coarse_obs : obs, o, coarse ? torch::tensor(coarse_input->frames, torch::kLong).to(dev) : pb.I,
                              pb.terms, fopt, coarse && in.at_times ? offsets_from_first(coarse_input->times, fopt) : pb.sample_times};
  const int coarse_iterations = coarse ? std::min(o.iterations - 1, static_cast<int>(std::lround(o.coarse_fraction * o.iterations))) : 0;
  // 2. The starts, from the mean shape or the given one.
  auto beta0 = torch::zeros({1, k}, fopt);
  if (in.initial_betas.defined()) {
    const int64_t given = std::min<int64_t>(k, in.initial_betas.size(0));
    beta0.narrow(1, 0, given).copy_(in.initial_betas.narrow(0, 0, given));
  }
  const auto starts = choose_starts(pb_coarse, coarse ? *coarse_input : in, beta0);
  // 3. Descend from each; keep the start whose data terms end lowest (unweighted: the same units for every start).
  CompletionResult best;
  best.loss_total = std::numeric_limits<double>::infinity();
  int total_steps = 0;
  double step_time = 0;
  for (int start = 0; start < static_cast<int>(starts.size()); ++start) {
    auto s = initial_state(pb, starts[static_cast<size_t>(start)], beta0);
    for (const auto& [problem, first, count] : {std::tuple{&pb_coarse, 0, coarse_iterations}, std::tuple{&pb, coarse_iterations, o.iterations - coarse_iterations}}) {
      if (count == 0) continue;
      if (o.optimizer == CompletionOptimizer::kLbfgs) descend_lbfgs(*problem, s, count);
      else descend_adam(*problem, s, first, count);
    }
    total_steps += s.steps;
    step_time += s.step_seconds;
    const double total = s.terms[0] + s.terms[1] + s.terms[2];  // by CompletionTerm; 0 where absent
    if (total < best.loss_total) keep_start(pb, s, start, total, best);
    const CompletionProgress progress{start, static_cast<int>(starts.size()), total, best.loss_total, since(t_start)};
    const bool callback_stop = o.callback && o.callback(progress) == CallbackReturn::kStop;
    if ((callback_stop || (o.stop && o.stop->load())) && start + 1 < static_cast<int>(starts.size())) {
      best.stopped = true;
      break;
    }
  }
  // 4. The completed motion on every anchor, and per-frame residuals.
  finish_result(pb, best);
  best.starts = static_cast<int>(starts.size());
  best.seconds = since(t_start);
  best.search_seconds = obs.search_seconds + (coarse ? coarse_obs.search_seconds : 0.0);
  best.step_seconds = total_steps > 0 ? step_time / total_steps : 0.0;
  return best;
}

void add_training_starts(CvaeImpl& model, const AnchoredDataset& train, int64_t count, torch::Device device, CompletionInput& input) {
  input.candidates = latent_prototypes(encode_dataset(model, train, device).first, count);
  input.initial_betas = train.betas.mean(0);
}

double mean_finite(const std::vector<double>& values) {
  double sum = 0;
  int n = 0;
  for (double v : values)
    if (std::isfinite(v)) sum += v, ++n;
  return n > 0 ? sum / n : 0.0;
}

std::string CompletionResult::brief_report() const {
  return fmt::format(
      "completion: {} starts x {} iterations (best: start {}), {:.1f} s ({:.0f} % in nearest-neighbour search, {:.1f} ms per step)\n"
      "  final terms: dense {:.3e} m², markers {:.3e} m², time {:.3e} s²; weights {:.2f} / {:.2f} / {:.2f}\n"
      "  duration {:.3f} s, yaw {:.3f} rad, mean residual over {} observed frames {:.1f} mm\n",
      starts, iterations, best_start, seconds, seconds > 0 ? 100.0 * search_seconds / seconds : 0.0, 1000.0 * step_seconds, loss_dense, loss_mocap,
      loss_time, weight(CompletionTerm::kDense), weight(CompletionTerm::kMarkers), weight(CompletionTerm::kTime), motion.tau[0][-1].item<double>(), yaw,
      residual_mm.size(), mean_finite(residual_mm));
}

}  // namespace motionspace
