// What a run folder holds for the commands that use a trained run: its configuration, its model,
// its sample prior and the record of its training data.
#include "motionspace/train/trainer.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <filesystem>

#include "checkpoint.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace checkpoint;
}  // namespace

void write_training_data_record(const std::string& run_dir, const std::string& data_path, int64_t anchors) {
  write_file_atomically((fs::path(run_dir) / "data.json").string(),
                        json{{"data", fs::absolute(data_path).string()}, {"anchors", anchors}}.dump(2) + "\n");
}

std::string read_training_data_record(const std::string& run_dir) {
  const std::string record = (fs::path(run_dir) / "data.json").string();
  if (!fs::exists(record)) throw ParseError(record, "", "the run does not record its training data (trained before this version?)");
  const auto j = json::parse(read_file(record), nullptr, false);
  if (j.is_discarded() || !j.contains("data") || !j["data"].is_string()) throw ParseError(record, "data", "missing key");
  return j["data"].get<std::string>();
}

TrainConfig read_run_config(const std::string& run_dir) {
  const std::string path = (fs::path(run_dir) / "last.pt").string();
  torch::serialize::InputArchive a;
  load_archive(a, path);
  const json meta = read_meta(a, path);
  try {
    return TrainConfig::from_json(meta["config"]);
  } catch (const std::invalid_argument& e) {
    throw ParseError(path, "config", e.what());
  }
}

TrainedModel load_trained_model(const std::string& run_dir, const std::string& which, torch::Device device) {
  const std::string path = (fs::path(run_dir) / (which + ".pt")).string();
  torch::serialize::InputArchive a;
  load_archive(a, path);
  const json meta = read_meta(a, path);
  TrainedModel t;
  try {
    t.config = TrainConfig::from_json(meta["config"]);
  } catch (const std::invalid_argument& e) {
    throw ParseError(path, "config", e.what());
  }
  t.model = Cvae(t.config.model);
  load_model_from(a, *t.model, path);
  t.model->to(device);
  t.model->eval();
  const fs::path prior = fs::path(run_dir) / "prior.npz";
  if (which == "best" && fs::exists(prior)) {
    t.prior = LatentPrior::load(prior.string());
    if (t.prior.latent_dim() != t.config.model.latent_dim())
      throw ParseError(prior.string(), "means", fmt::format("expected dim(z) = {} (the model's), got {}", t.config.model.latent_dim(), t.prior.latent_dim()));
  } else {
    t.prior = LatentPrior::standard_normal(t.config.model.latent_dim());
  }
  return t;
}

LatentPrior fit_run_prior(const std::string& run_dir, const AnchoredDataset& train_part, torch::Device device, const LatentPriorOptions& options) {
  fs::remove(fs::path(run_dir) / "prior.npz");  // a stale or corrupt one is replaced, never read
  TrainedModel t = load_trained_model(run_dir, "best", device);
  const auto [mu, sigma] = encode_dataset(*t.model, train_part, device);
  LatentPrior prior = LatentPrior::fit(mu, sigma, options, train_part.betas);
  prior.save((fs::path(run_dir) / "prior.npz").string());
  return prior;
}

}  // namespace motionspace
