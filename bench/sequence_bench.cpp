// Long motions as latent cycles (latent_sequence.h): encoding and decoding a walk of 1 or 10
// minutes at 120 fps (up to 72 000 frames), the functions `encode-sequence` and `decode-sequence` run.
#include <benchmark/benchmark.h>

#include <map>

#include "motionspace/body/body_spec.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/model/latent_prior.h"
#include "motionspace/model/latent_sequence.h"

namespace motionspace {
namespace {

BodyModel& body() {
  static BodyModel b = load_body("procedural");
  return b;
}

/// The linear conditional autoencoder (the model training starts from) on 120 synthetic cycles, n = 100.
Cvae& model() {
  static Cvae m = [] {
    SyntheticOptions o;
    o.count = 120;
    o.actions = {"walk", "run"};
    const auto data = anchor_dataset(synthesize_locomotion(*body(), o), *body());
    CvaeOptions options;
    options.latent_dim(32).hidden(32).num_anchors(100);
    Cvae cvae(options);
    cvae->set_stats(MotionStats::from_data(data.theta, data.gamma, data.tau, 32, data.betas.narrow(1, 0, 8)));
    cvae->eval();
    return cvae;
  }();
  return m;
}

/// A walk of `minutes` at 120 fps: a synthetic walk of 20 cycles tiled end to end, each copy
/// continuing from where the previous one ends (a 10-minute recording: 72 000 frames).
const RawMotion& recording(int minutes) {
  static std::map<int, RawMotion> cache;
  auto it = cache.find(minutes);
  if (it != cache.end()) return it->second;
  SyntheticOptions o;
  o.count = 1;
  o.fps = 120.0;
  o.actions = {"walk"};
  o.cycles = 20;
  auto tile = synthesize_locomotion(*body(), o).motions[0];
  tile.poses = tile.poses.cpu();
  tile.trans = tile.trans.cpu();
  tile.betas = tile.betas.cpu();
  const int64_t frames = static_cast<int64_t>(minutes) * 60 * 120, T = tile.num_frames();
  std::vector<torch::Tensor> poses = {tile.poses}, trans = {tile.trans};
  for (int64_t have = T; have < frames; have += T - 1) {
    auto shift = trans.back()[-1] - tile.trans[0];
    shift[1] = 0;
    poses.push_back(tile.poses.narrow(0, 1, T - 1));
    trans.push_back(tile.trans.narrow(0, 1, T - 1) + shift);
  }
  RawMotion m = tile;
  m.poses = torch::cat(poses).narrow(0, 0, frames).contiguous();
  m.trans = torch::cat(trans).narrow(0, 0, frames).contiguous();
  m.source_end = frames - 1;
  return cache.emplace(minutes, m).first->second;
}

/// The space's own templates, as encode-sequence makes them (`kSpaceTemplates` prototypes of the
/// prior fitted on the model's training posteriors).
const std::vector<CycleTemplate>& space_templates() {
  static const std::vector<CycleTemplate> t = [] {
    SyntheticOptions o;
    o.count = 120;
    o.actions = {"walk", "run"};
    const auto data = anchor_dataset(synthesize_locomotion(*body(), o), *body());
    torch::NoGradGuard no_grad;
    const auto [mu, log_var] = model()->encode(data.theta, data.gamma, data.tau);
    return space_cycle_templates(*model(), LatentPrior::fit(mu, (0.5 * log_var).exp(), {}, data.betas), kSpaceTemplates);
  }();
  return t;
}

/// Encoding with one cut of both feet's templates (arg 1: 0, "both"), with the cut chosen by fit
/// among the built-in templates (1, "best" without the space's own) and among them and the space's
/// own (2, "best" as encode-sequence runs it), same recording.
void BM_EncodeSequence(benchmark::State& state) {
  const auto& r = recording(static_cast<int>(state.range(0)));
  SequenceEncodingOptions o;
  o.cut = state.range(1) ? "best" : "both";
  if (state.range(1) == 2) o.space_templates = space_templates();  // made before the clock starts
  auto& cvae = *model();
  for (auto _ : state) benchmark::DoNotOptimize(encode_sequence(cvae, *body(), r, o).z);
  state.counters["frames"] = static_cast<double>(r.num_frames());
}
BENCHMARK(BM_EncodeSequence)->ArgNames({"minutes", "cut"})->ArgsProduct({{1, 10}, {0, 1, 2}})->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

/// Decoding with the blend (arg 1: blend ms) against without it (0), same sequence; with the blend,
/// its stance feet held by the legs (arg 2: 1, the default) or not (0).
void BM_DecodeSequence(benchmark::State& state) {
  const auto& r = recording(static_cast<int>(state.range(0)));
  static std::map<int, LatentSequence> sequences;
  if (!sequences.count(static_cast<int>(state.range(0)))) sequences[static_cast<int>(state.range(0))] = encode_sequence(*model(), *body(), r);
  SequenceDecodingOptions o;
  o.blend_seconds = static_cast<double>(state.range(1)) / 1000.0;
  o.plant_boundaries = state.range(2) != 0;
  for (auto _ : state) benchmark::DoNotOptimize(decode_sequence(*model(), *body(), sequences[static_cast<int>(state.range(0))], o).poses);
  state.counters["frames"] = static_cast<double>(r.num_frames());
}
BENCHMARK(BM_DecodeSequence)->ArgNames({"minutes", "blend_ms", "held"})->Args({1, 0, 0})->Args({1, 150, 0})->Args({1, 150, 1})->Args({10, 0, 0})
    ->Args({10, 150, 0})->Args({10, 150, 1})->Iterations(2)
    ->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace
}  // namespace motionspace
