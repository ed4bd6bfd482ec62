// Long motions as sequences of latent cycles: encode-sequence, decode-sequence, generate, eval sequence,
// eval sequence-completion.
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <limits>
#include <iostream>
#include <memory>
#include <set>

#include <fmt/format.h>

#include "cli.h"
#include "cli_eval.h"
#include "cli_options.h"
#include "motionspace/analysis/plot.h"
#include "motionspace/analysis/sequence_quality.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/complete/completion_benchmark.h"
#include "motionspace/complete/sequence_completion.h"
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
  bool glb = true, viewer = true, bvh = false;
  int64_t space_templates = kSpaceTemplates;
  // eval sequence-completion
  double seconds = 10.0, noise = 0.002;
  bool whole_windows = false;
  int64_t markers = 16, recordings = 4, candidates = 32;
  SequenceCompletionOptions completion;
  CompletionOptions cycle_completion;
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

/// Continuity measured with the boundary region = the blend window (never narrower than 0.1 s),
/// so that no blended frame counts as within a cycle.
ContinuityOptions continuity_options(const SequenceArgs& a, const SequenceDecodingOptions& decoding) {
  ContinuityOptions o = a.continuity;
  o.window_seconds = std::max(0.1, decoding.blend_seconds);
  return o;
}
ContinuityOptions continuity_options(const SequenceArgs& a) { return continuity_options(a, a.decoding); }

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
          {"skating_ratio", c.skating_ratio()},
          {"skating_own", c.skating_own},
          {"skating_own_ratio", c.skating_own_ratio()}};
}

/// The continuity of `motion` (= decode_sequence of `s` with `a.decoding`), against the cycles' own too.
SequenceContinuity decoded_continuity(const SequenceArgs& a, CvaeImpl& model, BodyModelImpl& body, const LatentSequence& s, const RawMotion& motion) {
  return decoded_sequence_continuity(model, body, s, motion, a.decoding, continuity_options(a));
}

nlohmann::json sequence_json(const LatentSequence& s) {
  std::map<std::string, int64_t> counts;
  for (const auto& l : s.labels) ++counts[l];
  nlohmann::json j = {{"cycles", s.num_cycles()},
                      {"frames", s.num_frames()},
                      {"fps", s.fps},
                      {"seconds", static_cast<double>(s.num_frames() - 1) / s.fps},
                      {"partial", (s.kind != 0).sum().item<int64_t>()},
                      {"labels", counts}};
  if (!s.cut.empty()) j["cut"] = s.cut;  // the templates of a recording's cut
  return j;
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

/// `a.encoding` for the run `tm`: its anchor count, and its own cycles as templates (`space_cycle_templates`).
SequenceEncodingOptions encoding_for(const SequenceArgs& a, TrainedModel& tm) {
  SequenceEncodingOptions encoding = a.encoding;
  encoding.cycles.anchoring.num_anchors = static_cast<int>(tm.config.model.num_anchors());
  if (encoding.uses_space_templates() && a.space_templates > 0) encoding.space_templates = space_cycle_templates(*tm.model, tm.prior, a.space_templates, encoding.cycles.analysis_fps);
  if (a.encoding.cut == "space" && encoding.space_templates.empty())
    throw ParseError(a.model, "--cut", "the cut 'space' needs the space's own cycles, got none: " +
                                           (a.space_templates == 0 ? std::string("--space-templates 0")
                                                                   : "the " + a.which + " checkpoint has no fitted prior (`motionspace prior --model RUN` fits one for best.pt)"));
  return encoding;
}

/// The templates of a cut, in words.
std::string cut_description(const std::string& cut) {
  if (cut == "both") return "both feet's";
  if (cut == "space") return "the space's own";
  return cut + "-foot-first";
}

void run_encode_sequence(const SequenceArgs& a) {
  const auto device = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, device);
  BodyModel body = load_body(tm.config.body, device);
  const RawDataset raw = RawDataset::load(a.data);
  const RawMotion recording = pick_recording(raw, a.data, a.motion);
  const auto s = encode_sequence(*tm.model, *body, recording, encoding_for(a, tm));
  s.save(a.out);
  std::cout << "wrote " << a.out << ": " << s.num_cycles() << " cycles (" << (s.kind != 0).sum().item<int64_t>() << " partial) over "
            << s.num_frames() << " frames at " << s.fps << " fps, cut with " << cut_description(s.cut) << " templates\n";
}

void run_decode_sequence(const SequenceArgs& a) {
  const auto device = apply_common_options(a.common);
  auto tm = load_trained_model(a.model, a.which, device);
  BodyModel body = load_body(tm.config.body, device);
  const auto s = LatentSequence::load(a.seq);
  if (s.z.size(1) != tm.config.model.latent_dim())
    throw ParseError(a.seq, "z", "expected dim(z) = " + std::to_string(tm.config.model.latent_dim()) + " (the model's), got " + std::to_string(s.z.size(1)));
  const auto motion = decode_sequence(*tm.model, *body, s, a.decoding);
  nlohmann::json j = {{"sequence", sequence_json(s)}, {"blend_seconds", a.decoding.blend_seconds}, {"plant_feet", a.decoding.plant_feet},
                      {"plant_boundaries", a.decoding.plant_boundaries}, {"plant_recordings", a.decoding.plant_recordings}, {"hold_seconds", a.decoding.hold_seconds}};
  j["continuity"] = continuity_json(decoded_continuity(a, *tm.model, *body, s, motion));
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
  const auto wrote = write_recording(a.out, "sequence", motion, *body, a.glb, a.bvh);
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
  const auto continuity = decoded_continuity(a, *tm.model, *body, s, motion);
  nlohmann::json j = {{"plan", plan.to_string()}, {"sequence", sequence_json(s)}, {"plant_feet", a.decoding.plant_feet},
                      {"plant_boundaries", a.decoding.plant_boundaries}, {"plant_recordings", a.decoding.plant_recordings}, {"hold_seconds", a.decoding.hold_seconds}, {"continuity", continuity_json(continuity)}};
  fs::create_directories(a.out);
  s.save((fs::path(a.out) / "sequence.npz").string());
  const auto wrote = write_recording(a.out, "motion", motion, *body, a.glb || a.viewer, a.bvh);
  write_path_figures(a.out, motion, s);
  if (a.viewer && viewer_available()) write_viewer_site({{"plan " + plan.to_string(), wrote.at(1), {}, ""}}, (fs::path(a.out) / "viewer").string());
  write_file_atomically((fs::path(a.out) / "metrics.json").string(), j.dump(2) + "\n");
  std::cout << "generated " << s.num_cycles() << " cycles, " << motion.num_frames() << " frames (" << motion.duration() << " s): " << continuity.brief_report()
            << "\nwrote " << a.out << "/{sequence.npz, motion.npz" << (a.glb || a.viewer ? ", motion.glb" : "") << (a.bvh ? ", motion.bvh" : "") << ", metrics.json}\n";
}

/// What the sequence evaluations start from: the run, its body, the recordings, and the sources
/// of those whose cycles the run held out (empty for --split all).
struct SequenceEvaluation {
  torch::Device device = torch::kCPU;
  TrainedModel tm;
  BodyModel body{nullptr};
  RawDataset raw;
  std::set<std::string> held_out;
  bool skips(const RawMotion& recording, const std::string& split) const { return split == "validation" && !held_out.count(recording.source); }
};

SequenceEvaluation open_evaluation(const SequenceArgs& a) {
  SequenceEvaluation e;
  e.device = apply_common_options(a.common);
  e.tm = load_trained_model(a.model, a.which, e.device);
  e.body = load_body(e.tm.config.body, e.device);
  e.raw = RawDataset::load(a.data);
  if (a.split == "validation") {
    const int anchors = static_cast<int>(e.tm.config.model.num_anchors());
    const auto cycles = split_by_source(load_anchored_or_raw(read_training_data_record(a.model), *e.body, anchors), e.tm.config, *e.body).second;
    e.held_out.insert(cycles.sources.begin(), cycles.sources.end());
  }
  return e;
}

/// Every held-out recording encoded whole, decoded, scored: whole-recording against per-cycle error, continuity.
void run_eval_sequence(const SequenceArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  auto context = open_evaluation(a);
  auto& tm = context.tm;
  auto& body = context.body;
  const SequenceEncodingOptions encoding = encoding_for(a, tm);
  nlohmann::json rows = nlohmann::json::array();
  double whole = 0, per_cycle = 0, frames = 0, cycles = 0;
  std::map<std::string, std::vector<double>> ratios;  // per recording: ours, and the recording itself at the same boundaries
  double skating_boundary = 0, skating_within = 0, skating_recording = 0;
  double own_boundary = 0, own = 0, measured_own = 0;  // over the recordings whose own rate is measured
  for (const auto& recording : context.raw.motions) {
    if (context.skips(recording, a.split)) continue;
    LatentSequence s;
    try {
      s = encode_sequence(*tm.model, *body, recording, encoding);
    } catch (const ParseError& e) {
      std::cerr << "skipped " << recording.source << ": " << e.what() << "\n";
      continue;
    }
    const auto motion = decode_sequence(*tm.model, *body, s, a.decoding);
    const auto e = sequence_error(*tm.model, *body, recording, s, motion, encoding.cycles.anchoring);
    const auto c = decoded_continuity(a, *tm.model, *body, s, motion);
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
    skating_recording += reference.skating_boundary;
    if (!std::isnan(c.skating_own)) {
      own_boundary += c.skating_boundary;
      own += c.skating_own;
      ++measured_own;
    }
  }
  if (rows.empty()) throw ParseError(a.data, "", "no recording to evaluate (split '" + a.split + "')");
  const double n = static_cast<double>(rows.size());
  nlohmann::json j = {{"recordings", rows.size()},
                      {"whole_mm", whole / frames},
                      {"per_cycle_mm", per_cycle / std::max(1.0, cycles)},
                      {"ratio", (whole / frames) / std::max(1e-9, per_cycle / std::max(1.0, cycles))},
                      {"skating_boundary", skating_boundary / n},
                      {"skating_within", skating_within / n},
                      {"skating_own", measured_own > 0 ? own / measured_own : std::numeric_limits<double>::quiet_NaN()},
                      {"skating_own_boundary", measured_own > 0 ? own_boundary / measured_own : std::numeric_limits<double>::quiet_NaN()},
                      {"skating_own_ratio", own > 0 ? own_boundary / own : (own_boundary > 0 ? std::numeric_limits<double>::infinity() : 1.0)},
                      {"skating_own_recordings", static_cast<int64_t>(measured_own)},
                      {"skating_recording_boundary", skating_recording / n},
                      {"space_templates", a.space_templates},
                      {"plant_boundaries", a.decoding.plant_boundaries}, {"plant_recordings", a.decoding.plant_recordings}, {"hold_seconds", a.decoding.hold_seconds},
                      {"blend_seconds", a.decoding.blend_seconds},
                      {"plant_feet", a.decoding.plant_feet},
                      {"per_recording", rows}};
  for (auto& [name, values] : ratios) {
    std::sort(values.begin(), values.end());
    j["continuity_" + name + "_ratio"] = {{"median", values[values.size() / 2]}, {"max", values.back()}};
  }
  auto median_of = [&](const std::string& name) { return j["continuity_" + name + "_ratio"]["median"].get<double>(); };
  std::cout << fmt::format("{} recordings, {} frames: whole-recording {:.1f} mm per vertex, per cycle {:.1f} mm ({:.2f}×); boundary jumps against the "
                           "within-cycle p99 (median over recordings; the recording itself in brackets): velocity {:.2f}× ({:.2f}×), acceleration "
                           "{:.2f}× ({:.2f}×), root velocity {:.2f}× ({:.2f}×); skating {:.3f} at boundaries vs {:.3f} mid-cycle; {:.3f} at boundaries against the "
                           "cycles' own {:.3f} there ({:.2f}×, {} recordings); the recordings' {:.3f} there\n",
                           rows.size(), frames, j["whole_mm"].get<double>(), j["per_cycle_mm"].get<double>(), j["ratio"].get<double>(), median_of("velocity"),
                           median_of("recording_velocity"), median_of("acceleration"), median_of("recording_acceleration"), median_of("root_velocity"),
                           median_of("recording_root_velocity"), skating_boundary / n, skating_within / n, own_boundary / std::max(1.0, measured_own),
                           own / std::max(1.0, measured_own), own > 0 ? own_boundary / own : NAN, measured_own, skating_recording / n);
  write_metrics(j, a.out, t0);
}

/// Per frame, the mean distance (mm) of corresponding vertices. @param[in] a, b [T,V,3] @return [T] (NaN where either is)
torch::Tensor per_frame_vertex_mm(const torch::Tensor& a, const torch::Tensor& b) { return 1e3 * (a - b).norm(2, -1).mean(-1); }

/// Markers of a recording as a user's mocap gives them: `count` fixed vertices
/// (`benchmark_marker_vertices`) of the recorded meshes, with Gaussian noise, at the frame times.
CompletionInput simulated_marker_recording(BodyModelImpl& body, const torch::Tensor& meshes, double fps, int64_t count, double noise, uint64_t seed) {
  CompletionInput in;
  in.at_times = true;
  in.marker_vertices = benchmark_marker_vertices(body, count).to(torch::kCPU);
  auto generator = at::make_generator<at::CPUGeneratorImpl>(seed);
  auto clean = meshes.index_select(1, in.marker_vertices);
  in.markers = clean + noise * at::normal(0.0, 1.0, clean.sizes(), generator);
  for (int64_t t = 0; t < meshes.size(0); ++t) in.times.push_back(static_cast<double>(t) / fps);
  return in;
}

/// The first `seconds` of a recording (all of it when shorter).
RawMotion first_seconds(const RawMotion& full, double seconds) {
  RawMotion recording = full;
  const int64_t T = std::min<int64_t>(full.num_frames(), std::llround(seconds * full.fps) + 1);
  recording.poses = full.poses.narrow(0, 0, T);
  recording.trans = full.trans.narrow(0, 0, T);
  return recording;
}

/// OUT/completed/<stem>.npz: the recording, the per-frame fit and ours as one raw dataset, and the
/// markers and times as `complete --sequence --markers M --times T` reads them.
void write_completed_recording(const std::string& out, const RawMotion& recording, const SequenceCompletionResult& r, const CompletionInput& in) {
  fs::create_directories(fs::path(out) / "completed");
  RawDataset fits;
  fits.motions = {recording, r.frame_fit, r.motion};
  fits.motions[0].label = "recording";
  fits.motions[1].label = "frame_fit";
  fits.motions[2].label = "ours";
  const auto stem = (fs::path(out) / "completed" / fs::path(recording.source).stem()).string();
  fits.save(stem + ".npz");
  NpzWriter markers;
  markers.add("markers", in.markers.to(torch::kDouble));
  markers.add("vids", in.marker_vertices);
  markers.add("mocap_framerate", torch::tensor(recording.fps, torch::kDouble));
  markers.save(stem + "_markers.npz");
  NpzWriter times;
  times.add("times", torch::tensor(in.times, torch::kDouble));
  times.save(stem + "_times.npz");
}

/// The baseline on the same cut: every full cycle completed alone. @return per-frame meshes [T,V,3]
/// (NaN outside full cycles) and the seconds it took
std::pair<torch::Tensor, double> cycles_completed_alone(const SequenceArgs& a, CvaeImpl& model, BodyModelImpl& body, const CompletionInput& in,
                                                        const SequenceCompletionResult& r, const torch::Tensor& truth) {
  const auto start = std::chrono::steady_clock::now();
  auto alone = torch::full_like(truth, std::numeric_limits<float>::quiet_NaN());
  complete_each_cycle(model, body, in, r.sequence, a.cycle_completion, [&](int64_t c, const CompletionResult& done) {
    alone.narrow(0, r.sequence.boundaries[c].item<int64_t>(), done.observed_vertices.size(0)).copy_(done.observed_vertices);
  });
  return {alone, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()};
}

/// One recording's row: ours, the per-frame fit and each cycle alone against the recorded meshes,
/// the fit's losses and the output's continuity against the recording's.
nlohmann::json sequence_completion_row(const SequenceArgs& a, BodyModelImpl& body, const RawMotion& recording, const torch::Tensor& truth,
                                       const SequenceCompletionResult& r, const torch::Tensor& alone, double alone_seconds) {
  auto ours = per_frame_vertex_mm(frame_meshes(body, r.motion), truth), per_frame = per_frame_vertex_mm(frame_meshes(body, r.frame_fit), truth);
  auto each = per_frame_vertex_mm(alone, truth);
  // The window of the blend the completion decoded with (eval sequence-completion --blend).
  const auto continuity = sequence_continuity(body, r.motion, r.sequence.boundaries, continuity_options(a, a.completion.decoding));
  const auto reference = sequence_continuity(body, recording, r.sequence.boundaries, continuity_options(a, a.completion.decoding));
  auto covered = torch::isfinite(each);
  return {{"source", recording.source},
          {"frames", recording.num_frames()},
          {"cycles", r.sequence.num_cycles()},
          {"ours_mm", ours.mean().item<double>()},
          {"frame_fit_mm", per_frame.mean().item<double>()},
          {"full_cycle_frames", covered.sum().item<int64_t>()},
          {"ours_on_full_cycles_mm", ours.index({covered}).mean().item<double>()},
          {"cycles_alone_mm", each.index({covered}).mean().item<double>()},
          {"continuity_m2", {{"start", r.continuity_start}, {"end", r.continuity}}},
          {"data_loss_m2", {{"start", r.data_loss_start}, {"end", r.data_loss}}},
          {"output_continuity", continuity_json(continuity)},
          {"recording_continuity", continuity_json(reference)},
          {"seconds", r.seconds},
          {"cycles_alone_seconds", alone_seconds}};
}

/// The means over recordings, written and printed.
void write_sequence_completion_summary(const SequenceArgs& a, const nlohmann::json& rows, const std::map<std::string, double>& sums,
                                       std::chrono::steady_clock::time_point t0) {
  nlohmann::json j = {{"recordings", rows.size()}, {"seconds_per_recording", a.seconds}, {"markers", a.markers}, {"noise_m", a.noise}, {"per_recording", rows}};
  for (const auto& [key, sum] : sums) j[key] = sum / static_cast<double>(rows.size());
  std::cout << fmt::format("{} recordings of {:.0f} s, {} markers: ours {:.1f} mm; on full cycles ours {:.1f} mm against each cycle alone {:.1f} mm ({:.2f}×); "
                           "per-frame fit {:.1f} mm; {:.1f} s per recording (each cycle alone {:.1f} s)\n",
                           rows.size(), a.seconds, a.markers, j["ours_mm"].get<double>(), j["ours_on_full_cycles_mm"].get<double>(), j["cycles_alone_mm"].get<double>(),
                           j["ours_on_full_cycles_mm"].get<double>() / j["cycles_alone_mm"].get<double>(), j["frame_fit_mm"].get<double>(), j["seconds"].get<double>(),
                           j["cycles_alone_seconds"].get<double>());
  write_metrics(j, a.out, t0);
}

/// Held-out recordings (their first --seconds) as noisy markers, completed as one latent sequence
/// and, on the same cut, cycle by cycle alone; per-vertex error against the recorded meshes.
void run_eval_sequence_completion(const SequenceArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  auto context = open_evaluation(a);
  auto& model = *context.tm.model;
  auto& body = *context.body;
  const int anchors = static_cast<int>(context.tm.config.model.num_anchors());
  SequenceCompletionOptions options = a.completion;
  options.encoding.cycles.anchoring.num_anchors = anchors;
  const auto train = a.candidates > 0 ? split_by_source(load_anchored_or_raw(read_training_data_record(a.model), body, anchors), context.tm.config, body).first
                                       : AnchoredDataset{};
  nlohmann::json rows = nlohmann::json::array();
  std::map<std::string, double> sums;
  for (const auto& full : context.raw.motions) {
    if (static_cast<int64_t>(rows.size()) >= a.recordings) break;
    if (context.skips(full, a.split)) continue;
    if (a.whole_windows && full.duration() + 0.5 / full.fps < a.seconds) continue;
    const RawMotion recording = first_seconds(full, a.seconds);
    const auto truth = frame_meshes(body, recording);
    auto in = simulated_marker_recording(body, truth, recording.fps, a.markers, a.noise, rows.size());
    if (a.candidates > 0) add_training_starts(model, train, a.candidates, context.device, in);
    SequenceCompletionResult r;
    try {
      r = complete_sequence(model, body, in, options);
    } catch (const ParseError& e) {
      std::cerr << "skipped " << recording.source << ": " << e.what() << "\n";
      continue;
    }
    write_completed_recording(a.out, recording, r, in);
    const auto [alone, alone_seconds] = cycles_completed_alone(a, model, body, in, r, truth);
    const nlohmann::json row = sequence_completion_row(a, body, recording, truth, r, alone, alone_seconds);
    std::cout << "  " << r.brief_report() << "\n";
    std::cout << fmt::format("{}: {} frames, {} cycles: ours {:.1f} mm per vertex ({:.1f} s); on the {} frames of full cycles ours {:.1f} mm, each cycle alone "
                             "{:.1f} mm ({:.1f} s); per-frame fit {:.1f} mm\n",
                             fs::path(recording.source).filename().string(), recording.num_frames(), r.sequence.num_cycles(), row["ours_mm"].get<double>(),
                             r.seconds, row["full_cycle_frames"].get<int64_t>(), row["ours_on_full_cycles_mm"].get<double>(),
                             row["cycles_alone_mm"].get<double>(), alone_seconds, row["frame_fit_mm"].get<double>());
    for (const char* key : {"ours_mm", "frame_fit_mm", "ours_on_full_cycles_mm", "cycles_alone_mm", "seconds", "cycles_alone_seconds"}) sums[key] += row[key].get<double>();
    rows.push_back(row);
  }
  if (rows.empty()) throw ParseError(a.data, "", "no recording to complete (split '" + a.split + "')");
  write_sequence_completion_summary(a, rows, sums, t0);
}

void add_encoding_options(CLI::App* c, SequenceArgs& a) {
  add_table_flags(c, SequenceEncodingOptions::table(), a.encoding);
  c->add_option("--space-templates", a.space_templates, "cycles of the space's own (latent prototypes of its prior, decoded) that may cut the recording; 0: the built-in walks only")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
}

void add_decoding_options(CLI::App* c, SequenceArgs& a) { add_table_flags(c, SequenceDecodingOptions::table(), a.decoding); }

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
  dec->add_flag("--bvh", a->bvh, "also write sequence.bvh (SMPL joint names, ZXY Euler angles, metres)");
  add_decoding_options(dec, *a);
  dec->callback([a] { run_decode_sequence(*a); });

  auto* gen = app.add_subcommand("generate", "generate one continuous motion from a plan of contents and cycle counts, e.g. --plan walk:3,walk-turn-left:1,run:4");
  add_model(gen);
  gen->add_option("--plan", a->plan, "content:count,… (contents are the labelled dataset's per-cycle labels)")->required();
  gen->add_option("--data", a->data, "labelled dataset whose latents each content draws from (default: the run's training split)");
  add_table_flags(gen, SequenceGenerationOptions::table(), a->generation);
  gen->add_option("--betas", a->betas, "shape coefficients (default: the mean of the run's training bodies)");
  gen->add_option("--out", a->out, "output folder")->required();
  gen->add_flag("!--no-viewer", a->viewer, "no viewer site");
  gen->add_flag("--bvh", a->bvh, "also write motion.bvh (SMPL joint names, ZXY Euler angles, metres)");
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

  auto* sc = eval->add_subcommand("sequence-completion", "held-out recordings as noisy markers completed by one latent sequence, against completing each cycle alone");
  add_model(sc);
  sc->add_option("--data", a->data, "raw dataset FILE.npz of whole recordings")->required();
  sc->add_option("--split", a->split, "all | validation (the recordings whose cycles the run held out)")->check(CLI::IsMember({"all", "validation"}))->capture_default_str();
  sc->add_option("--recordings", a->recordings, "at most this many recordings")->check(CLI::PositiveNumber)->capture_default_str();
  sc->add_option("--seconds", a->seconds, "the first seconds of each recording")->check(CLI::PositiveNumber)->capture_default_str();
  sc->add_flag("--whole-windows", a->whole_windows, "only recordings at least --seconds long");
  sc->add_option("--markers", a->markers, "markers on fixed vertices")->check(CLI::Range(3, 1000))->capture_default_str();
  sc->add_option("--noise", a->noise, "Gaussian noise of the markers (m)")->check(CLI::NonNegativeNumber)->capture_default_str();
  add_table_flags(sc, SequenceCompletionOptions::table(), a->completion);
  sc->add_option("--candidates", a->candidates, "training prototypes as starts of each cycle alone")->check(CLI::NonNegativeNumber)->capture_default_str();
  sc->add_option("--out", a->out, "output folder (metrics.json)")->required();
  sc->callback([a] { run_eval_sequence_completion(*a); });
}

}  // namespace motionspace::cli
