// Long motions as sequences of latent cycles: encode-sequence, decode-sequence, generate, eval sequence.
#include <nlohmann/json.hpp>

#include <filesystem>
#include <iostream>
#include <memory>
#include <set>

#include <fmt/format.h>

#include "cli.h"
#include "cli_eval.h"
#include "motionspace/analysis/plot.h"
#include "motionspace/analysis/sequence_quality.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/model/latent_sequence.h"

namespace motionspace::cli {
namespace fs = std::filesystem;
namespace {

struct SequenceArgs {
  CommonOptions common;
  std::string model, which = "best", data, seq, out, plan, betas, split = "all", motion = "0";
  SequenceEncodingOptions encoding;
  SequenceDecodingOptions decoding;
  SequenceGenerationOptions generation;
  ContinuityOptions continuity;
  bool glb = true, viewer = true;
};

/// The motion of a raw dataset picked by INDEX or by its source (file name or path).
RawMotion pick_recording(const RawDataset& raw, const std::string& path, const std::string& selector) {
  for (const auto& m : raw.motions)
    if (m.source == selector || fs::path(m.source).filename().string() == selector) return m;
  size_t used = 0;
  int64_t index = -1;
  try {
    index = std::stoll(selector, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != selector.size() || index < 0 || index >= static_cast<int64_t>(raw.size()))
    throw ParseError(path, "--motion", "expected an index in [0, " + std::to_string(raw.size()) + ") or a motion's source, got '" + selector + "'");
  return raw.motions[static_cast<size_t>(index)];
}

/// OUT/<stem>.npz (AMASS-style) and OUT/<stem>.glb of a continuous motion. @return the paths
std::vector<std::string> write_sequence_motion(const std::string& dir, const std::string& stem, const RawMotion& motion, BodyModelImpl& body, bool glb) {
  fs::create_directories(dir);
  const auto frames = frames_as_anchors(motion);
  std::vector<std::string> wrote = {(fs::path(dir) / (stem + ".npz")).string()};
  write_amass_npz(wrote.back(), frames, motion.fps);
  if (glb) {
    wrote.push_back((fs::path(dir) / (stem + ".glb")).string());
    write_glb(wrote.back(), body, frames, stem);
  }
  return wrote;
}

/// Continuity measured with the boundary region = the blend window (never narrower than 0.1 s),
/// so that no blended frame counts as within a cycle.
ContinuityOptions continuity_options(const SequenceArgs& a) {
  ContinuityOptions o = a.continuity;
  o.window_seconds = std::max(0.1, a.decoding.blend_seconds);
  return o;
}

nlohmann::json continuity_json(const SequenceContinuity& c) {
  return {{"boundaries", c.boundaries},
          {"velocity_jump_boundary_m_s", c.velocity_jump_boundary},
          {"velocity_jump_within_p99_m_s", c.velocity_jump_within},
          {"velocity_ratio", c.velocity_ratio()},
          {"acceleration_jump_boundary_m_s2", c.acceleration_jump_boundary},
          {"acceleration_jump_within_p99_m_s2", c.acceleration_jump_within},
          {"acceleration_ratio", c.acceleration_ratio()},
          {"root_velocity_jump_boundary_m_s", c.root_velocity_jump_boundary},
          {"root_velocity_jump_within_p99_m_s", c.root_velocity_jump_within},
          {"root_velocity_ratio", c.root_velocity_ratio()},
          {"skating_boundary", c.skating_boundary},
          {"skating_within", c.skating_within},
          {"skating_ratio", c.skating_ratio()}};
}

nlohmann::json sequence_json(const LatentSequence& s) {
  std::map<std::string, int64_t> counts;
  for (const auto& l : s.labels) ++counts[l];
  return {{"cycles", s.num_cycles()},
          {"frames", s.num_frames()},
          {"fps", s.fps},
          {"seconds", static_cast<double>(s.num_frames() - 1) / s.fps},
          {"partial", (s.kind != 0).sum().item<int64_t>()},
          {"labels", counts}};
}

/// Root path (x, z per frame, one series per cycle label) and horizontal speed over time (0.2 s mean), as figures.
void write_path_figures(const std::string& dir, const RawMotion& motion, const LatentSequence& s) {
  if (!gnuplot_available()) {
    std::cerr << "note: gnuplot not found: no figures (install gnuplot-nox)\n";
    return;
  }
  auto trans = motion.trans.to(torch::kDouble);
  std::map<std::string, PointSeries> by_label;
  for (int64_t c = 0; c < s.num_cycles(); ++c) {
    const std::string label = s.labels.empty() ? "cycle" : s.labels[static_cast<size_t>(c)];
    auto& series = by_label[label];
    series.name = label;
    for (int64_t f = s.boundaries[c].item<int64_t>(); f <= s.boundaries[c + 1].item<int64_t>(); ++f) {
      series.x.push_back(trans[f][0].item<double>());
      series.y.push_back(trans[f][2].item<double>());
    }
  }
  std::vector<PointSeries> groups;
  for (auto& [label, series] : by_label) groups.push_back(series);
  write_scatter_plot((fs::path(dir) / "root_path").string(), groups, "root path (seen from above)", "x (m)", "z (m)");
  const int64_t T = motion.num_frames(), w = std::max<int64_t>(1, std::llround(0.1 * motion.fps));
  std::vector<double> speed;
  for (int64_t f = 0; f < T; ++f) {
    const int64_t a = std::max<int64_t>(0, f - w), b = std::min<int64_t>(T - 1, f + w);
    auto d = trans[b] - trans[a];
    speed.push_back(b > a ? std::hypot(d[0].item<double>(), d[2].item<double>()) * motion.fps / static_cast<double>(b - a) : 0.0);
  }
  write_line_plot((fs::path(dir) / "speed").string(), {{"root speed", speed}}, "horizontal root speed", "time (s)", "m/s", 0.0, 1.0 / motion.fps);
}

void run_encode_sequence(const SequenceArgs& a) {
  const auto device = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, device);
  BodyModel body = load_body(tm.config.body, device);
  const RawDataset raw = RawDataset::load(a.data);
  const RawMotion recording = pick_recording(raw, a.data, a.motion);
  SequenceEncodingOptions options = a.encoding;
  options.cycles.anchoring.num_anchors = static_cast<int>(tm.config.model.num_anchors());
  const auto s = encode_sequence(*tm.model, *body, recording, options);
  s.save(a.out);
  std::cout << "wrote " << a.out << ": " << s.num_cycles() << " cycles (" << (s.kind != 0).sum().item<int64_t>() << " partial) over "
            << s.num_frames() << " frames at " << s.fps << " fps\n";
}

void run_decode_sequence(const SequenceArgs& a) {
  const auto device = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, device);
  BodyModel body = load_body(tm.config.body, device);
  const auto s = LatentSequence::load(a.seq);
  if (s.z.size(1) != tm.config.model.latent_dim())
    throw ParseError(a.seq, "z", "expected dim(z) = " + std::to_string(tm.config.model.latent_dim()) + " (the model's), got " + std::to_string(s.z.size(1)));
  const auto motion = decode_sequence(*tm.model, *body, s, a.decoding);
  nlohmann::json j = {{"sequence", sequence_json(s)}, {"blend_seconds", a.decoding.blend_seconds}};
  j["continuity"] = continuity_json(sequence_continuity(*body, motion, s.boundaries, continuity_options(a)));
  if (!a.data.empty()) {
    const RawDataset raw = RawDataset::load(a.data);
    const RawMotion recording = pick_recording(raw, a.data, a.motion);
    if (recording.num_frames() != motion.num_frames())
      throw ParseError(a.data, "--motion", "expected the recording of " + a.seq + " (" + std::to_string(motion.num_frames()) + " frames), got " +
                                               std::to_string(recording.num_frames()) + " frames");
    AnchoringOptions anchoring;
    anchoring.num_anchors = static_cast<int>(tm.config.model.num_anchors());
    const auto e = sequence_error(*tm.model, *body, recording, s, motion, anchoring);
    j["error"] = {{"whole_mm", e.whole_mm}, {"per_cycle_mm", e.per_cycle_mm}, {"ratio", e.ratio()}, {"frames", e.frames}};
    std::cout << e.brief_report() << "\n";
  }
  const auto wrote = write_sequence_motion(a.out, "sequence", motion, *body, a.glb);
  write_file_atomically((fs::path(a.out) / "metrics.json").string(), j.dump(2) + "\n");
  std::cout << "wrote " << wrote.front() << " (" << motion.num_frames() << " frames), metrics.json\n";
}

/// Contents for `generate`: μ of the labelled dataset grouped by label (the run's training split by default).
ContentLatents plan_contents(const SequenceArgs& a, TrainedModel& tm, BodyModelImpl& body, torch::Device device) {
  const int anchors = static_cast<int>(tm.config.model.num_anchors());
  AnchoredDataset data;
  if (!a.data.empty()) {
    data = load_anchored_or_raw(a.data, body, anchors);
  } else {
    const auto path = read_training_data_record(a.model);
    data = split_by_source(load_anchored_or_raw(path, body, anchors), tm.config, body).first;
  }
  auto [mu, sigma] = encode_dataset(*tm.model, data, device);
  return group_latents(mu, data.labels);
}

torch::Tensor plan_betas(const SequenceArgs& a, const TrainedModel& tm, int64_t nb) {
  auto betas = torch::zeros({nb});
  if (!a.betas.empty()) {
    const auto v = parse_numbers(a.betas, "--betas");
    if (static_cast<int64_t>(v.size()) > nb) throw ParseError("", "--betas", "at most " + std::to_string(nb) + " values, got " + std::to_string(v.size()));
    for (size_t i = 0; i < v.size(); ++i) betas[static_cast<int64_t>(i)] = v[i];
  } else if (tm.prior.has_betas()) {
    auto mean = tm.prior.mean_betas().to(torch::kCPU, torch::kFloat).reshape({-1});
    betas.narrow(0, 0, std::min(nb, mean.size(0))).copy_(mean.narrow(0, 0, std::min(nb, mean.size(0))));
  }
  return betas;
}

void run_generate(const SequenceArgs& a) {
  const auto plan = SequencePlan::parse(a.plan);  // before anything loads: a bad plan fails at once
  const auto device = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, device);
  BodyModel body = load_body(tm.config.body, device);
  const auto contents = plan_contents(a, tm, *body, device);
  const auto s = plan_sequence(*tm.model, plan, contents, plan_betas(a, tm, body->num_betas()), a.generation);
  const auto motion = decode_sequence(*tm.model, *body, s, a.decoding);
  const auto continuity = sequence_continuity(*body, motion, s.boundaries, continuity_options(a));
  nlohmann::json j = {{"plan", plan.to_string()}, {"sequence", sequence_json(s)}, {"continuity", continuity_json(continuity)}};
  fs::create_directories(a.out);
  s.save((fs::path(a.out) / "sequence.npz").string());
  const auto wrote = write_sequence_motion(a.out, "motion", motion, *body, a.glb || a.viewer);
  write_path_figures(a.out, motion, s);
  if (a.viewer && viewer_available()) write_viewer_site({{"plan " + plan.to_string(), wrote.back(), {}, ""}}, (fs::path(a.out) / "viewer").string());
  write_file_atomically((fs::path(a.out) / "metrics.json").string(), j.dump(2) + "\n");
  std::cout << "generated " << s.num_cycles() << " cycles, " << motion.num_frames() << " frames (" << motion.duration() << " s): " << continuity.brief_report()
            << "\nwrote " << a.out << "/{sequence.npz, motion.npz" << (a.glb || a.viewer ? ", motion.glb" : "") << ", metrics.json}\n";
}

/// Every held-out recording encoded whole, decoded, scored: whole-recording against per-cycle error, continuity.
void run_eval_sequence(const SequenceArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto device = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, device);
  BodyModel body = load_body(tm.config.body, device);
  const RawDataset raw = RawDataset::load(a.data);
  std::set<std::string> held_out;
  if (a.split == "validation") {
    const int anchors = static_cast<int>(tm.config.model.num_anchors());
    const auto cycles = split_by_source(load_anchored_or_raw(read_training_data_record(a.model), *body, anchors), tm.config, *body).second;
    held_out.insert(cycles.sources.begin(), cycles.sources.end());
  }
  SequenceEncodingOptions encoding = a.encoding;
  encoding.cycles.anchoring.num_anchors = static_cast<int>(tm.config.model.num_anchors());
  nlohmann::json rows = nlohmann::json::array();
  double whole = 0, per_cycle = 0, frames = 0, cycles = 0;
  std::map<std::string, std::vector<double>> ratios;  // per recording: ours, and the recording itself at the same boundaries
  double skating_boundary = 0, skating_within = 0;
  for (const auto& recording : raw.motions) {
    if (a.split == "validation" && !held_out.count(recording.source)) continue;
    LatentSequence s;
    try {
      s = encode_sequence(*tm.model, *body, recording, encoding);
    } catch (const ParseError& e) {
      std::cerr << "skipped " << recording.source << ": " << e.what() << "\n";
      continue;
    }
    const auto motion = decode_sequence(*tm.model, *body, s, a.decoding);
    const auto e = sequence_error(*tm.model, *body, recording, s, motion, encoding.cycles.anchoring);
    const auto c = sequence_continuity(*body, motion, s.boundaries, continuity_options(a));
    const auto reference = sequence_continuity(*body, recording, s.boundaries, continuity_options(a));  // the recording itself at the same boundaries
    rows.push_back({{"source", recording.source}, {"error", {{"whole_mm", e.whole_mm}, {"per_cycle_mm", e.per_cycle_mm}, {"ratio", e.ratio()}}},
                    {"sequence", sequence_json(s)}, {"continuity", continuity_json(c)}, {"recording_continuity", continuity_json(reference)}});
    std::cout << fs::path(recording.source).filename().string() << ": " << e.brief_report() << "\n";
    whole += e.whole_mm * static_cast<double>(e.frames);
    frames += static_cast<double>(e.frames);
    per_cycle += e.per_cycle_mm * static_cast<double>(e.cycles);
    cycles += static_cast<double>(e.cycles);
    for (const auto& [name, value] : {std::pair{"velocity", c.velocity_ratio()}, {"acceleration", c.acceleration_ratio()}, {"root_velocity", c.root_velocity_ratio()},
                                      {"recording_velocity", reference.velocity_ratio()}, {"recording_acceleration", reference.acceleration_ratio()},
                                      {"recording_root_velocity", reference.root_velocity_ratio()}})
      ratios[name].push_back(value);
    skating_boundary += c.skating_boundary;
    skating_within += c.skating_within;
  }
  if (rows.empty()) throw ParseError(a.data, "", "no recording to evaluate (split '" + a.split + "')");
  const double n = static_cast<double>(rows.size());
  nlohmann::json j = {{"recordings", rows.size()},
                      {"whole_mm", whole / frames},
                      {"per_cycle_mm", per_cycle / std::max(1.0, cycles)},
                      {"ratio", (whole / frames) / std::max(1e-9, per_cycle / std::max(1.0, cycles))},

                      {"skating_boundary", skating_boundary / n},
                      {"skating_within", skating_within / n},
                      {"blend_seconds", a.decoding.blend_seconds},
                      {"per_recording", rows}};
  for (auto& [name, values] : ratios) {
    std::sort(values.begin(), values.end());
    j["continuity_" + name + "_ratio"] = {{"median", values[values.size() / 2]}, {"max", values.back()}};
  }
  auto median_of = [&](const std::string& name) { return j["continuity_" + name + "_ratio"]["median"].get<double>(); };
  std::cout << fmt::format("{} recordings, {} frames: whole-recording {:.1f} mm per vertex, per cycle {:.1f} mm ({:.2f}×); boundary jumps against the "
                           "within-cycle p99 (median over recordings; the recording itself in brackets): velocity {:.2f}× ({:.2f}×), acceleration "
                           "{:.2f}× ({:.2f}×), root velocity {:.2f}× ({:.2f}×); skating {:.3f} at boundaries vs {:.3f} mid-cycle\n",
                           rows.size(), frames, j["whole_mm"].get<double>(), j["per_cycle_mm"].get<double>(), j["ratio"].get<double>(), median_of("velocity"),
                           median_of("recording_velocity"), median_of("acceleration"), median_of("recording_acceleration"), median_of("root_velocity"),
                           median_of("recording_root_velocity"), skating_boundary / n, skating_within / n);
  write_metrics(j, a.out, t0);
}

void add_encoding_options(CLI::App* c, SequenceArgs& a) {
  c->add_option("--threshold", a.encoding.cycles.threshold, "DTW distance below which a subsequence is a cycle")->capture_default_str();
  c->add_option("--partial-iterations", a.encoding.partial_iterations, "Adam steps fitting each partial cycle's z")->check(CLI::NonNegativeNumber)->capture_default_str();
}
void add_decoding_options(CLI::App* c, SequenceArgs& a) {
  c->add_option("--blend", a.decoding.blend_seconds, "seconds either side of a boundary over which the poses are blended")->check(CLI::NonNegativeNumber)->capture_default_str();
}

}  // namespace

void add_sequence_commands(CLI::App& app) {
  auto a = std::make_shared<SequenceArgs>();
  auto add_model = [&](CLI::App* c) {
    c->add_option("--model", a->model, "run folder of a trained model")->required();
    c->add_option("--checkpoint", a->which, "best | phase1_best | last")->capture_default_str();
    add_common_options(*c, a->common);
  };
  auto* enc = app.add_subcommand("encode-sequence", "encode a whole recording as consecutive latent cycles (SEQ.npz: z, betas, boundaries, offsets, fps)");
  add_model(enc);
  enc->add_option("--data", a->data, "raw dataset FILE.npz (motionspace import)")->required();
  enc->add_option("--motion", a->motion, "which recording: INDEX or its source")->capture_default_str();
  enc->add_option("--out", a->out, "output SEQ.npz")->required();
  add_encoding_options(enc, *a);
  enc->callback([a] { run_encode_sequence(*a); });

  auto* dec = app.add_subcommand("decode-sequence", "decode SEQ.npz into one continuous motion (npz + glb), with its continuity; --data: its error against the recording");
  add_model(dec);
  dec->add_option("--seq", a->seq, "SEQ.npz from encode-sequence or generate")->required();
  dec->add_option("--out", a->out, "output folder")->required();
  dec->add_option("--data", a->data, "the raw dataset of the recording, to report the error against it");
  dec->add_option("--motion", a->motion, "which recording of --data: INDEX or its source")->capture_default_str();
  dec->add_flag("!--no-glb", a->glb, "no glb");
  add_decoding_options(dec, *a);
  dec->callback([a] { run_decode_sequence(*a); });

  auto* gen = app.add_subcommand("generate", "generate one continuous motion from a plan of contents and cycle counts, e.g. --plan walk:3,walk-turn-left:1,run:4");
  add_model(gen);
  gen->add_option("--plan", a->plan, "content:count,… (contents are the labelled dataset's per-cycle labels)")->required();
  gen->add_option("--data", a->data, "labelled dataset whose latents each content draws from (default: the run's training split)");
  gen->add_option("--transition-cycles", a->generation.transition_cycles, "cycles between two contents, z interpolated")->check(CLI::NonNegativeNumber)->capture_default_str();
  gen->add_option("--fps", a->generation.fps, "frame rate of the motion")->check(CLI::PositiveNumber)->capture_default_str();
  gen->add_option("--seed", a->generation.seed, "which latent of each content")->capture_default_str();
  gen->add_option("--betas", a->betas, "shape coefficients (default: the mean of the run's training bodies)");
  gen->add_option("--out", a->out, "output folder")->required();
  gen->add_flag("!--no-viewer", a->viewer, "no viewer site");
  add_decoding_options(gen, *a);
  gen->callback([a] { run_generate(*a); });

  auto* eval = app.get_subcommand("eval");
  auto* seq = eval->add_subcommand("sequence", "whole recordings encoded as latent cycles and decoded: whole-recording vs per-cycle error, boundary continuity");
  add_model(seq);
  seq->add_option("--data", a->data, "raw dataset FILE.npz of whole recordings")->required();
  seq->add_option("--split", a->split, "all | validation (the recordings whose cycles the run held out)")->check(CLI::IsMember({"all", "validation"}))->capture_default_str();
  seq->add_option("--out", a->out, "output folder (metrics.json)")->required();
  add_encoding_options(seq, *a);
  add_decoding_options(seq, *a);
  seq->callback([a] { run_eval_sequence(*a); });
}

}  // namespace motionspace::cli
