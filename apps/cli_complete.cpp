// `motionspace complete`: motion completion from sparse 4D input (Section 5.1, Eq. 5–6).
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>

#include <fmt/format.h>

#include "cli.h"
#include "cli_options.h"
#include "cli_eval.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/complete/completion.h"
#include "motionspace/complete/sequence_completion.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/io/point_cloud.h"
#include "motionspace/process.h"

namespace motionspace::cli {
namespace {

namespace fs = std::filesystem;

struct CompleteArgs {
  CommonOptions common;
  std::string model, which = "best", times, markers, frames, out, train;
  int64_t candidates = 32;
  std::vector<std::string> scans;
  CompletionOptions options;
  bool sequence = false;               // a long recording as a latent sequence
  SequenceCompletionOptions sequence_options;
  MotionOutputOptions output;
};

/// "4,9,14" or "start:stop:step" (stop exclusive) → anchor indices.
std::vector<int64_t> parse_frames(const std::string& text) {
  std::vector<int64_t> out;
  if (text.find(':') != std::string::npos) {
    auto v = parse_numbers([&] { std::string t = text; std::replace(t.begin(), t.end(), ':', ','); return t; }(), "--frames");
    if (v.size() < 2 || v.size() > 3 || (v.size() == 3 && v[2] < 1))
      throw ParseError("", "--frames", "expected start:stop[:step] with step >= 1, got '" + text + "'");
    for (double i = v[0]; i < v[1]; i += v.size() == 3 ? v[2] : 1.0) out.push_back(static_cast<int64_t>(i));
  } else {
    for (double v : parse_numbers(text, "--frames")) {
      if (v != std::floor(v)) throw ParseError("", "--frames", fmt::format("expected integer anchor indices, got {}", v));
      out.push_back(static_cast<int64_t>(v));
    }
  }
  return out;
}

/// `complete --sequence`: a recording of many cycles fitted by a latent sequence; writes
/// OUT/sequence.npz, OUT/motion.npz (+ .glb) and OUT/completion.json.
void run_complete_sequence(const CompleteArgs& a, CvaeImpl& model, BodyModelImpl& body, const CompletionInput& in) {
  if (!in.at_times) throw ParseError("", "--sequence", "expected a recording: observations with --times (or a file with a frame rate), without --frames");
  StopOnSignals stop;  // Ctrl-C: the joint fit ends with its current values, which are written
  SequenceCompletionOptions options = a.sequence_options;
  options.encoding.cycles.anchoring.num_anchors = static_cast<int>(model.options().num_anchors());
  options.stop = &stop.requested();
  if (::isatty(STDERR_FILENO))
    options.callback = [](const SequenceCompletionProgress& p) {
      std::fprintf(stderr, "\r[complete --sequence] step %d/%d, data %.3e m², continuity %.3e m², %.0f s   %s", p.iteration, p.iterations, p.data_loss,
                   p.continuity_loss, p.seconds, p.iteration == p.iterations ? "\n" : "");
      return CallbackReturn::kContinue;
    };
  SequenceCompletionResult r;
  try {
    r = complete_sequence(model, body, in, options);
  } catch (const std::invalid_argument& e) {
    throw ParseError("", "input", e.what());
  }
  std::cout << r.brief_report() << "\n";
  if (r.stopped) std::cout << "note: stopped before the last step; the fit so far is written\n";
  fs::create_directories(a.out);
  const std::string seq = (fs::path(a.out) / "sequence.npz").string();
  r.sequence.save(seq);
  auto files = write_recording(a.out, "motion", r.motion, body, a.output.glb);
  files.insert(files.begin(), seq);
  nlohmann::json res = nlohmann::json::array();
  for (const double v : r.residual_mm) res.push_back(std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr));
  nlohmann::json j = {{"command", "complete --sequence"},
                      {"model", a.model},
                      {"frames", r.motion.num_frames()},
                      {"fps", r.sequence.fps},
                      {"cycles", r.sequence.num_cycles()},
                      {"boundaries", std::vector<int64_t>(r.sequence.boundaries.data_ptr<int64_t>(), r.sequence.boundaries.data_ptr<int64_t>() + r.sequence.boundaries.numel())},
                      {"labels", r.sequence.labels},
                      {"data_loss_m2", {{"start", r.data_loss_start}, {"end", r.data_loss}}},
                      {"continuity_m2", {{"start", r.continuity_start}, {"end", r.continuity}}},
                      {"residual_mm_mean", mean_finite(r.residual_mm)},
                      {"residual_mm", res},
                      {"iterations", r.iterations},
                      {"seconds", {{"frame_fit", r.frame_fit_seconds}, {"encoding", r.encoding_seconds}, {"joint_fit", r.fit_seconds}, {"total", r.seconds}}},
                      {"files", files}};
  const std::string report = (fs::path(a.out) / "completion.json").string();
  write_file_atomically(report, j.dump(2) + "\n");
  for (const auto& f : files) std::cout << "  " << f << "\n";
  std::cout << "  " << report << "\n";
}

/// OUT/viewer/: the completed motion with the observed points over it, each observed frame shown
/// at its time in the completed motion (its anchor's τ̂, or its recording time). @return index.html
std::string write_completion_viewer(const std::string& out, const std::vector<std::string>& files, const CompletionInput& in, const CompletionResult& r) {
  constexpr int64_t kMaxPoints = 4000;  // per frame, enough to see a scan
  nlohmann::json frames = nlohmann::json::array();
  for (int64_t f = 0; f < in.num_observed(); ++f) {
    std::vector<torch::Tensor> parts;
    if (!in.scans.empty() && in.scans[static_cast<size_t>(f)].size(0) > 0) {
      const auto& scan = in.scans[static_cast<size_t>(f)];
      parts.push_back(scan.size(0) > kMaxPoints ? scan.index_select(0, torch::linspace(0, scan.size(0) - 1, kMaxPoints).to(torch::kLong)) : scan);
    }
    if (in.markers.defined()) {
      auto m = in.markers[f];
      parts.push_back(in.marker_observed.defined() ? m.index({in.marker_observed[f]}) : m);
    }
    const auto points = parts.empty() ? torch::zeros({0, 3}) : torch::cat(parts).to(torch::kCPU, torch::kFloat).contiguous();
    const double t = in.at_times ? in.times[static_cast<size_t>(f)] - in.times[0] : r.motion.tau[0][in.frames[static_cast<size_t>(f)]].item<double>();
    frames.push_back({{"t", t}, {"p", std::vector<float>(points.data_ptr<float>(), points.data_ptr<float>() + points.numel())}});
  }
  const std::string points_file = (fs::path(out) / "observed_points.json").string();
  write_file_atomically(points_file, nlohmann::json{{"frames", frames}}.dump() + "\n");
  std::string glb;
  for (const auto& f : files)
    if (fs::path(f).extension() == ".glb") glb = f;
  const fs::path site = fs::path(out) / "viewer";
  write_viewer_site({{"completed", glb, {}, points_file}}, site.string());
  return (site / "index.html").string();
}

/// The observations of --scans, --markers, --times and --frames, named by their flags.
Observations load_observations(const CompleteArgs& a, int64_t num_vertices) {
  Observations obs;
  obs.scans_name = "--scans", obs.markers_name = "--markers", obs.times_name = "--times", obs.frames_name = "--frames";
  if (!a.scans.empty()) {
    auto seq = load_scans(a.scans);
    obs.scans = std::move(seq.scans);
    obs.scan_times = std::move(seq.times);  // from a scan file with a frame rate
  }
  if (!a.markers.empty()) obs.markers = load_markers(a.markers, num_vertices);
  if (!a.times.empty()) obs.times = load_times(a.times);
  if (!a.frames.empty()) obs.frames = parse_frames(a.frames);
  if (a.sequence && (!obs.frames.empty() || (obs.times.empty() && obs.scan_times.empty())))
    throw ParseError("", "--sequence", "expected a recording: observations at --times (or scans from a file with a frame rate), without --frames");
  return obs;
}

/// Candidate starts: prototypes of the training motions' latent codes, when the run records its data.
void add_run_starts(const CompleteArgs& a, TrainedModel& trained, BodyModelImpl& body, torch::Device dev, CompletionInput& in) {
  if (a.candidates <= 0) return;
  EvalArgs ea;
  ea.model = a.model;
  ea.train = a.train;
  std::string path;
  try {
    path = training_data_path(ea);
  } catch (const ParseError&) {
    std::cout << "note: the run does not record its training data (pass --train DATA.npz): starting from z = 0 and random draws\n";
    return;
  }
  const int num_anchors = static_cast<int>(trained.config.model.num_anchors());
  add_training_starts(*trained.model, split_by_source(load_anchored_or_raw(path, body, num_anchors), trained.config, body).first, a.candidates, dev, in);
}

/// `complete_motion` with Ctrl-C (the best start so far is kept) and progress on a terminal.
CompletionResult complete_with_progress(const CompleteArgs& a, CvaeImpl& model, BodyModelImpl& body, const CompletionInput& in) {
  StopOnSignals stop;
  CompletionOptions options = a.options;
  options.stop = &stop.requested();
  if (::isatty(STDERR_FILENO))
    options.callback = [](const CompletionProgress& p) {
      std::fprintf(stderr, "\r[complete] start %d/%d, best data loss %.3e, %.0f s   %s", p.start + 1, p.starts, p.best_loss, p.seconds,
                   p.start + 1 == p.starts ? "\n" : "");
      return CallbackReturn::kContinue;
    };
  try {
    return complete_motion(model, body, in, options);
  } catch (const std::invalid_argument& e) {
    throw ParseError("", "input", e.what());
  }
}

/// OUT/completion.json: what was observed, the final losses and weights, the residual per observed
/// frame, the motion's times, β, the rigid alignment and the optimisation's cost.
nlohmann::json completion_json(const CompleteArgs& a, const CompletionInput& in, const CompletionResult& r, const std::vector<std::string>& files) {
  nlohmann::json j;
  j["command"] = "complete";
  j["model"] = a.model;
  j["observed_frames"] = in.frames;
  if (in.at_times) j["observed_times_s"] = in.times;
  j["terms"] = {{"dense", !in.scans.empty()}, {"markers", in.markers.defined()}, {"time", !in.times.empty() && !in.at_times}};
  j["final_losses"] = {{"dense_m2", r.loss_dense}, {"markers_m2", r.loss_mocap}, {"time_s2", r.loss_time}};
  j["weights"] = {{"dense", r.weight(CompletionTerm::kDense)}, {"markers", r.weight(CompletionTerm::kMarkers)}, {"time", r.weight(CompletionTerm::kTime)}};
  nlohmann::json residuals = nlohmann::json::array();
  for (size_t f = 0; f < r.residual_mm.size(); ++f)
    residuals.push_back({{"frame", f}, {in.at_times ? "time_s" : "anchor", in.at_times ? nlohmann::json(in.times[f]) : nlohmann::json(in.frames[f])},
                         {"points", in.scans.empty() ? 0 : in.scans[f].size(0)},
                         {"residual_mm", std::isfinite(r.residual_mm[f]) ? nlohmann::json(r.residual_mm[f]) : nlohmann::json(nullptr)}});
  j["residuals"] = residuals;
  std::vector<double> tau(r.motion.tau.size(1));
  for (size_t i = 0; i < tau.size(); ++i) tau[i] = r.motion.tau[0][static_cast<int64_t>(i)].item<double>();
  j["anchor_times_s"] = tau;
  j["betas"] = std::vector<double>(r.betas.data_ptr<float>(), r.betas.data_ptr<float>() + r.betas.numel());
  j["rigid"] = {{"yaw_rad", r.yaw}, {"translation_m", {r.translation[0].item<double>(), r.translation[1].item<double>(), r.translation[2].item<double>()}}};
  j["iterations"] = r.iterations;
  j["starts"] = r.starts;
  j["best_start"] = r.best_start;
  j["seconds"] = r.seconds;
  j["step_ms"] = 1000.0 * r.step_seconds;
  j["search_share"] = r.seconds > 0 ? r.search_seconds / r.seconds : 0.0;
  j["files"] = files;
  return j;
}

void run_complete(const CompleteArgs& a) {
  const auto dev = apply_common_options(a.common);
  a.options.validate();
  // 1. Model, body, observations: the observed anchors, or a recording compared at its times.
  auto trained = load_trained_model(a.model, a.which, dev);
  BodyModel body = load_body(trained.config.body, dev);
  CompletionInput in = observed_input(load_observations(a, body->num_vertices()), trained.config.model.num_anchors());
  // 2. Candidate starts.
  add_run_starts(a, trained, *body, dev, in);
  if (a.sequence) return run_complete_sequence(a, *trained.model, *body, in);
  // 3. Optimise, write the motion and the residuals.
  const CompletionResult r = complete_with_progress(a, *trained.model, *body, in);
  std::cout << r.brief_report();
  if (r.stopped) std::cout << "note: stopped before every start was descended; the best so far is written\n";
  fs::create_directories(a.out);
  const auto files = write_motions(a.out, "completed", r.motion, r.betas.unsqueeze(0), {"completed"}, *body, a.output);
  nlohmann::json j = completion_json(a, in, r, files);
  if (viewer_available()) j["viewer"] = write_completion_viewer(a.out, files, in, r);
  const std::string report = (fs::path(a.out) / "completion.json").string();
  write_file_atomically(report, j.dump(2) + "\n");
  for (const auto& f : files) std::cout << "  " << f << "\n";
  std::cout << "  " << report << "\n";
}

}  // namespace

void add_completion_flags(CLI::App* c, CompletionOptions& o, const std::set<std::string>& skip) {
  add_table_flags(c, CompletionOptions::table(), o, skip);
}

void add_complete_commands(CLI::App& app) {
  auto a = std::make_shared<CompleteArgs>();
  auto* c = app.add_subcommand("complete", "complete a motion from sparse 4D input: scans, markers, timestamps at some anchors (Section 5)");
  c->add_option("--model", a->model, "run folder")->required();
  c->add_option("--checkpoint", a->which, "best | last | phase1_best")->capture_default_str();
  c->add_option("--scans", a->scans, "scans, one per observed frame: FILES or DIRS (.ply .obj .xyz .txt .pts .npz), one npz with points + offsets, or AMASS-style mocap npz (markers [T,K,3] without vids: unlabelled points, times from mocap_framerate)");
  c->add_option("--markers", a->markers, "markers: AMASS-style npz (markers [T,K,3], vids [K]; NaN = missing) or CSV frame,vertex,x,y,z");
  c->add_option("--times", a->times, "timestamps of the observed frames (s): text or npz 'times'; without --frames, a recording at any frame rate, each frame compared with the motion at its time");
  c->add_option("--frames", a->frames, "anchor index of each observed frame: 4,9,14 or start:stop:step (default: spread evenly)");
  c->add_option("--out", a->out, "output folder")->required();
  c->add_option("--train", a->train, "training data whose motions seed the starts (default: the run's, from RUN/data.json)");
  c->add_option("--candidates", a->candidates, "prototypes of the training motions tried as starts (0: z = 0 and random draws)")->capture_default_str();
  add_completion_flags(c, a->options);
  c->add_flag("--sequence", a->sequence, "a recording of many cycles (markers or points at --times): fitted by a sequence of latent cycles, optimised jointly with continuity at the boundaries");
  add_table_flags(c, SequenceCompletionOptions::table(), a->sequence_options, {}, "sequence-");  // --sequence-iterations, --sequence-blend, …
  add_output_options(c, a->output);
  add_common_options(*c, a->common);
  c->callback([a] { run_complete(*a); });
}

}  // namespace motionspace::cli
