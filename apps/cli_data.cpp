// `motionspace synth | anchor | dataset info`: datasets in and out.
#include <nlohmann/json.hpp>

#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "cli.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace::cli {
namespace {

struct DataArgs {
  CommonOptions common;
  SyntheticOptions synth;
  std::string actions, body = "procedural", in, out, anchored_out;
  int anchors = 100;
};

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

void run_synth(DataArgs& a) {
  const auto dev = apply_common_options(a.common);
  a.synth.actions = split(a.actions);
  BodyModel body = load_body(a.body, dev);
  auto raw = synthesize_locomotion(*body, a.synth);
  raw.save(a.out);
  std::cout << "wrote " << a.out << " (" << raw.size() << " motions)\n";
  if (!a.anchored_out.empty()) {
    AnchoringOptions ao;
    ao.num_anchors = a.anchors;
    anchor_dataset(raw, *body, ao).save(a.anchored_out);
    std::cout << "wrote " << a.anchored_out << " (" << a.anchors << " anchors per motion)\n";
  }
}

void run_anchor(const DataArgs& a) {
  const auto dev = apply_common_options(a.common);
  BodyModel body = load_body(a.body, dev);
  auto raw = RawDataset::load(a.in);
  AnchoringOptions ao;
  ao.num_anchors = a.anchors;
  anchor_dataset(raw, *body, ao).save(a.out);
  std::cout << "wrote " << a.out << " (" << raw.size() << " motions, " << a.anchors << " anchors each)\n";
}

void run_info(const DataArgs& a) {
  const NpzFile f = NpzFile::load(a.in);
  const std::string format = f.has("format") ? f.string("format") : "";
  std::vector<std::string> labels;
  std::vector<double> durations;
  nlohmann::json j;
  j["file"] = a.in;
  j["format"] = format;
  if (format == "motionspace.raw.v1") {
    auto d = RawDataset::load(a.in);
    for (const auto& m : d.motions) {
      labels.push_back(m.label);
      durations.push_back(m.duration());
    }
    j["joints"] = d.motions[0].poses.size(1);
    j["betas"] = d.motions[0].betas.size(0);
  } else if (format == "motionspace.anchored.v1") {
    auto d = AnchoredDataset::load(a.in);
    labels = d.labels;
    auto last = d.tau.select(1, -1).contiguous();
    durations.assign(last.data_ptr<float>(), last.data_ptr<float>() + d.size());
    j["anchors"] = d.theta.size(1);
    j["joints"] = d.theta.size(2);
    j["betas"] = d.betas.size(1);
  } else {
    throw ParseError(a.in, "format", "expected motionspace.raw.v1 or motionspace.anchored.v1, got '" + format + "'");
  }
  std::map<std::string, std::vector<double>> per_label;
  for (size_t i = 0; i < labels.size(); ++i) per_label[labels[i]].push_back(durations[i]);
  j["motions"] = labels.size();
  for (const auto& [label, d] : per_label) {
    const double lo = *std::min_element(d.begin(), d.end()), hi = *std::max_element(d.begin(), d.end());
    double mean = 0;
    for (double x : d) mean += x / static_cast<double>(d.size());
    j["labels"][label] = {{"count", d.size()}, {"duration_s", {{"min", lo}, {"mean", mean}, {"max", hi}}}};
  }
  std::cout << j.dump(2) << "\n";
}

}  // namespace

void add_data_commands(CLI::App& app) {
  auto args = std::make_shared<DataArgs>();
  auto* synth = app.add_subcommand("synth", "write a synthetic locomotion dataset (raw motions, optionally anchored)");
  synth->add_option("--count", args->synth.count, "number of motions")->capture_default_str();
  synth->add_option("--seed", args->synth.seed, "random seed")->capture_default_str();
  synth->add_option("--fps", args->synth.fps, "frame rate")->capture_default_str();
  synth->add_option("--cycles", args->synth.cycles, "gait cycles per motion")->capture_default_str();
  std::string all_actions;
  for (const auto& name : synthetic_actions()) all_actions += (all_actions.empty() ? "" : ",") + name;
  synth->add_option("--actions", args->actions, "comma-separated subset of: " + all_actions);
  synth->add_option("--beta-std", args->synth.beta_std, "standard deviation of the drawn betas")->capture_default_str();
  synth->add_flag("!--no-coupling", args->synth.coupling, "disable the morphology-to-motion coupling");
  synth->add_option("--body", args->body, "body SPEC")->capture_default_str();
  synth->add_option("--out", args->out, "output raw dataset FILE.npz")->required();
  synth->add_option("--anchored-out", args->anchored_out, "also write the anchored dataset (chi, beta) here");
  synth->add_option("--anchors", args->anchors, "anchor frames n per motion")->capture_default_str();
  add_common_options(*synth, args->common);
  synth->callback([args] { run_synth(*args); });

  auto* anchor = app.add_subcommand("anchor", "resample raw motions to n anchor frames (chi, beta), canonicalised");
  anchor->add_option("--in", args->in, "raw dataset FILE.npz")->required();
  anchor->add_option("--out", args->out, "output anchored dataset FILE.npz")->required();
  anchor->add_option("--anchors", args->anchors, "anchor frames n per motion")->capture_default_str();
  anchor->add_option("--body", args->body, "body SPEC (its rest pelvis is used to canonicalise)")->capture_default_str();
  add_common_options(*anchor, args->common);
  anchor->callback([args] { run_anchor(*args); });

  auto* dataset = app.add_subcommand("dataset", "inspect dataset files");
  dataset->require_subcommand(1);
  auto* info = dataset->add_subcommand("info", "motions, labels and durations of a dataset npz (JSON)");
  info->add_option("file", args->in, "dataset FILE.npz")->required();
  info->callback([args] { run_info(*args); });
}

}  // namespace motionspace::cli
