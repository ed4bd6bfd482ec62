// Generating from a plan: contents and cycle counts, their latents, the transitions between them.
#include "motionspace/model/latent_sequence.h"

#include <algorithm>
#include <fmt/format.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/optim/adam.h>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "motionspace/body/body_model.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/motion/foot_planting.h"


namespace motionspace {

const OptionTable<SequenceGenerationOptions>& SequenceGenerationOptions::table() {
  static const OptionTable<SequenceGenerationOptions> t = [] {
    OptionTable<SequenceGenerationOptions> t;
    using O = SequenceGenerationOptions;
    t.add("transition_cycles", &O::transition_cycles, "cycles between two contents, z interpolated").at_least(0);
    t.add("fps", &O::fps, "frame rate of the motion").above(0);
    t.add("seed", &O::seed, "which latent of each content");
    return t;
  }();
  return t;
}

void SequenceGenerationOptions::validate() const { table().check_all(*this, "generate"); }

SequencePlan SequencePlan::parse(const std::string& text) {
  SequencePlan plan;
  std::stringstream items(text);
  std::string item;
  auto trim = [](std::string x) {
    const auto a = x.find_first_not_of(" \t"), b = x.find_last_not_of(" \t");
    return a == std::string::npos ? std::string() : x.substr(a, b - a + 1);
  };
  while (std::getline(items, item, ',')) {
    item = trim(item);
    const auto colon = item.rfind(':');
    if (colon == std::string::npos || colon == 0) throw ParseError("", "--plan", "expected 'content:count,…' (e.g. walk:3,run:2), got '" + item + "'");
    const std::string name = trim(item.substr(0, colon)), count_text = trim(item.substr(colon + 1));
    size_t used = 0;
    long long count = 0;
    try {
      count = std::stoll(count_text, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != count_text.size()) throw ParseError("", "--plan", "expected a whole number of cycles after '" + name + ":', got '" + count_text + "'");
    if (count <= 0) throw ParseError("", "--plan", "expected a positive cycle count for '" + name + "', got " + std::to_string(count));
    plan.steps.emplace_back(name, count);
  }
  if (plan.steps.empty()) throw ParseError("", "--plan", "expected 'content:count,…' (e.g. walk:3,run:2), got an empty plan");
  return plan;
}

std::string SequencePlan::to_string() const {
  std::string text;
  for (const auto& [name, count] : steps) text += (text.empty() ? "" : ",") + name + ":" + std::to_string(count);
  return text;
}

ContentLatents group_latents(const torch::Tensor& mu, const std::vector<std::string>& labels) {
  TORCH_CHECK(mu.dim() == 2 && mu.size(0) == static_cast<int64_t>(labels.size()), "group_latents: expected mu [S,Z] and S labels, got ", mu.sizes(), ", ", labels.size());
  std::map<std::string, std::vector<int64_t>> rows;
  for (size_t i = 0; i < labels.size(); ++i) rows[labels[i]].push_back(static_cast<int64_t>(i));
  ContentLatents out;
  for (const auto& [label, r] : rows) out[label] = mu.index_select(0, torch::tensor(r, torch::kLong).to(mu.device()));
  return out;
}

LatentSequence plan_sequence(CvaeImpl& model, const SequencePlan& plan, const ContentLatents& contents, const torch::Tensor& betas,
                             const SequenceGenerationOptions& options) {
  options.validate();
  std::string known;
  for (const auto& [label, z] : contents) known += (known.empty() ? "" : ", ") + label;
  std::mt19937_64 rng(options.seed);
  // 1. One latent per step, drawn among its content's.
  std::vector<torch::Tensor> step_z;
  for (const auto& [name, count] : plan.steps) {
    const auto it = contents.find(name);
    if (it == contents.end() || it->second.size(0) == 0) throw ParseError("", "--plan", "unknown content '" + name + "'; known: " + known);
    // A typical cycle of the content: one of the tenth of its latents nearest their mean.
    const auto& latents = it->second;
    auto nearest = torch::argsort((latents - latents.mean(0, true)).norm(2, 1));
    const int64_t typical = std::max<int64_t>(1, latents.size(0) / 10);
    std::uniform_int_distribution<int64_t> pick(0, typical - 1);
    step_z.push_back(latents[nearest[pick(rng)].item<int64_t>()].to(torch::kCPU, torch::kFloat));
  }
  // 2. Cycles: each step's, with transitions interpolated in z between steps.
  LatentSequence s;
  std::vector<torch::Tensor> z;
  for (size_t k = 0; k < plan.steps.size(); ++k) {
    if (k > 0)
      for (int64_t t = 1; t <= options.transition_cycles; ++t) {
        const double a = static_cast<double>(t) / static_cast<double>(options.transition_cycles + 1);
        z.push_back((1.0 - a) * step_z[k - 1] + a * step_z[k]);
        s.labels.push_back(plan.steps[k - 1].first + ">" + plan.steps[k].first);
      }
    for (int64_t c = 0; c < plan.steps[k].second; ++c) {
      z.push_back(step_z[k]);
      s.labels.push_back(plan.steps[k].first);
    }
  }
  s.z = torch::stack(z);
  const int64_t C = s.z.size(0);
  s.betas = betas.to(torch::kCPU, torch::kFloat).reshape({-1});
  // 3. Boundaries from the decoded durations.
  torch::NoGradGuard no_grad;
  model.eval();
  const auto device = model.parameters().empty() ? torch::Device(torch::kCPU) : model.parameters().front().device();
  auto tau_end = model.decode(s.z.to(device), s.betas.to(device).unsqueeze(0).expand({C, -1})).tau.select(1, -1).to(torch::kCPU, torch::kDouble);
  auto frames = torch::round(tau_end * options.fps).clamp_min(1).to(torch::kLong);
  s.boundaries = torch::cat({torch::zeros({1}, torch::kLong), frames.cumsum(0)});
  s.offsets = torch::zeros({C, 3}, torch::kDouble);
  s.kind = torch::zeros({C}, torch::kLong);
  s.fps = options.fps;
  s.chained = true;
  s.source = "plan: " + plan.to_string();
  s.validate(s.source);
  return s;
}

}  // namespace motionspace

