// Long motions as sequences of latent cycles on motionspace.MotionSpace (latent_sequence.h).
#include <filesystem>

#include "motionspace/analysis/sequence_quality.h"
#include "motionspace/complete/sequence_completion.h"
#include "motionspace/model/latent_sequence.h"
#include "motionspace/motion/motion_export.h"
#include "option_kwargs.h"
#include "space.h"

namespace motionspace::python {
namespace {
namespace fs = std::filesystem;

py::dict sequence_dict(const LatentSequence& s) { return npz_to_dict(NpzFile::from_arrays("", s.to_npz().arrays())); }

LatentSequence sequence_from(const py::object& seq) {
  if (is_path(seq)) return LatentSequence::load(py::str(seq).cast<std::string>());
  return LatentSequence::from_npz(dict_to_npz(seq.cast<py::dict>(), "sequence"));
}

/// A continuous motion as a dict: poses [T,24,3] axis-angle, trans [T,3], betas [NB], fps.
py::dict frames_dict(const RawMotion& m) {
  py::dict d;
  d["poses"] = m.poses;
  d["trans"] = m.trans;
  d["betas"] = m.betas;
  d["fps"] = m.fps;
  return d;
}

RawMotion frames_from(const py::dict& d) {
  for (const char* key : {"poses", "trans", "fps"})
    if (!d.contains(key)) throw py::value_error(std::string("motion: missing key '") + key + "' (expected poses [T,24,3], trans [T,3], fps, betas)");
  RawMotion m;
  m.poses = d["poses"].cast<torch::Tensor>().to(torch::kCPU, torch::kFloat);
  m.trans = d["trans"].cast<torch::Tensor>().to(torch::kCPU, torch::kFloat);
  m.fps = d["fps"].cast<double>();
  m.betas = d.contains("betas") ? d["betas"].cast<torch::Tensor>().to(torch::kCPU, torch::kFloat).reshape({-1}) : torch::zeros({0});
  m.validate("motion");
  return m;
}

/// The recording argument: a raw dataset (dict or path) and which motion of it.
RawMotion recording_from(const py::object& data, int64_t index) {
  if (py::isinstance<py::dict>(data) && data.cast<py::dict>().contains("poses") && !data.cast<py::dict>().contains("offsets"))
    return frames_from(data.cast<py::dict>());
  const RawDataset raw = to_raw(data);
  if (index < 0 || index >= static_cast<int64_t>(raw.size()))
    throw py::index_error("motion: expected an index in [0, " + std::to_string(raw.size()) + "), got " + std::to_string(index));
  return raw.motions[static_cast<size_t>(index)];
}

py::dict continuity_dict(const SequenceContinuity& c) {
  py::dict d;
  d["boundaries"] = c.boundaries;
  d["velocity_jump_boundary"] = c.velocity_jump_boundary;
  d["velocity_jump_within"] = c.velocity_jump_within;
  d["velocity_ratio"] = c.velocity_ratio();
  d["acceleration_jump_boundary"] = c.acceleration_jump_boundary;
  d["acceleration_jump_within"] = c.acceleration_jump_within;
  d["acceleration_ratio"] = c.acceleration_ratio();
  d["root_velocity_jump_boundary"] = c.root_velocity_jump_boundary;
  d["root_velocity_jump_within"] = c.root_velocity_jump_within;
  d["root_velocity_ratio"] = c.root_velocity_ratio();
  d["skating_boundary"] = c.skating_boundary;
  d["skating_within"] = c.skating_within;
  d["skating_own"] = c.skating_own;
  d["skating_own_ratio"] = c.skating_own_ratio();
  d["skating_ratio"] = c.skating_ratio();
  return d;
}

py::dict encode_sequence_of(MotionSpace& s, const py::object& recording, int64_t motion, int64_t space_templates, const py::kwargs& options) {
  if (space_templates < 0) throw py::value_error("encode_sequence: space_templates: expected >= 0, got " + std::to_string(space_templates));
  SequenceEncodingOptions o;  // the CLI's options: the same table (SequenceEncodingOptions::table)
  read_kwargs(SequenceEncodingOptions::table(), options, o, "encode_sequence");
  o.cycles.anchoring.num_anchors = static_cast<int>(s.num_anchors());
  if (o.uses_space_templates() && space_templates > 0)
    o.space_templates = space_cycle_templates(*s.trained.model, s.trained.prior, space_templates, o.cycles.analysis_fps);
  if (o.cut == "space" && o.space_templates.empty())
    throw py::value_error("encode_sequence: cut: 'space' needs the space's own cycles, got none (" +
                          std::string(space_templates == 0 ? "space_templates=0" : "the run's checkpoint has no fitted prior: `motionspace prior --model RUN`") + ")");
  const RawMotion r = recording_from(recording, motion);
  LatentSequence sequence;
  {
    py::gil_scoped_release no_gil;  // the partial cycles' fit runs LibTorch's autograd engine
    sequence = encode_sequence(*s.trained.model, *s.body, r, o);
  }
  return sequence_dict(sequence);
}

py::dict decode_sequence_of(MotionSpace& s, const py::object& seq, const py::object& out, const py::kwargs& options) {
  SequenceDecodingOptions o;  // the CLI's options: the same table (SequenceDecodingOptions::table)
  read_kwargs(SequenceDecodingOptions::table(), options, o, "decode_sequence");
  const LatentSequence sequence = sequence_from(seq);
  if (sequence.z.size(1) != s.latent_dim())
    throw py::value_error("decode_sequence: z: expected dim " + std::to_string(s.latent_dim()) + ", got " + std::to_string(sequence.z.size(1)));
  const RawMotion m = decode_sequence(*s.trained.model, *s.body, sequence, o);
  if (!out.is_none()) write_recording(py::str(out).cast<std::string>(), "sequence", m, *s.body);
  return frames_dict(m);
}

py::dict generate_of(MotionSpace& s, const std::string& plan_text, const py::object& data, const py::object& betas, const py::object& out,
                     py::kwargs options) {
  SequenceGenerationOptions g;  // the CLI's options: generate's and decode-sequence's tables
  read_kwargs(SequenceGenerationOptions::table(), take_kwargs(SequenceGenerationOptions::table(), options), g, "generate");
  SequenceDecodingOptions o;
  read_kwargs(SequenceDecodingOptions::table(), options, o, "generate");
  const auto plan = SequencePlan::parse(plan_text);
  AnchoredDataset labelled = data.is_none() ? split_by_source(load_anchored_or_raw(read_training_data_record(s.run_dir), *s.body, static_cast<int>(s.num_anchors())),
                                                              s.trained.config, *s.body).first
                                            : to_anchored(s, data);
  auto [mu, sigma] = encode_dataset(*s.trained.model, labelled, s.device);
  const auto sequence = plan_sequence(*s.trained.model, plan, group_latents(mu, labelled.labels), betas_for(s, betas, 1)[0], g);
  const RawMotion m = decode_sequence(*s.trained.model, *s.body, sequence, o);
  if (!out.is_none()) {
    const std::string dir = py::str(out).cast<std::string>();
    write_recording(dir, "motion", m, *s.body);
    sequence.save((fs::path(dir) / "sequence.npz").string());
  }
  py::dict d;
  d["sequence"] = sequence_dict(sequence);
  d["motion"] = frames_dict(m);
  return d;
}

py::dict complete_sequence_of(MotionSpace& s, const py::object& scans, const py::object& markers, const py::object& marker_vertices,
                              const py::object& times, const py::object& train_data, int64_t candidates, const py::object& out,
                              const py::kwargs& options) {
  SequenceCompletionOptions o;  // the CLI's options: the same table (SequenceCompletionOptions::table)
  read_kwargs(SequenceCompletionOptions::table(), options, o, "complete_sequence");
  CompletionInput in = observed_input(observations(s, scans, markers, marker_vertices, times, py::none()), s.num_anchors());
  add_candidate_starts(s, train_data, candidates, in);
  o.encoding.cycles.anchoring.num_anchors = static_cast<int>(s.num_anchors());
  o.callback = [](const SequenceCompletionProgress&) {
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();  // Ctrl-C
    return CallbackReturn::kContinue;
  };
  SequenceCompletionResult r;
  {
    py::gil_scoped_release no_gil;  // the fits run LibTorch's autograd engine
    r = complete_sequence(*s.trained.model, *s.body, in, o);
  }
  if (!out.is_none()) {
    const std::string dir = py::str(out).cast<std::string>();
    write_recording(dir, "motion", r.motion, *s.body);
    r.sequence.save((fs::path(dir) / "sequence.npz").string());
  }
  py::dict d;
  d["sequence"] = sequence_dict(r.sequence);
  d["motion"] = frames_dict(r.motion);
  d["frame_fit"] = frames_dict(r.frame_fit);
  d["residual_mm"] = r.residual_mm;
  d["data_loss"] = py::make_tuple(r.data_loss_start, r.data_loss);
  d["continuity"] = py::make_tuple(r.continuity_start, r.continuity);
  d["seconds"] = r.seconds;
  d["report"] = r.brief_report();
  return d;
}

}  // namespace

void bind_sequence(py::class_<MotionSpace>& space) {
  // Every keyword past the named ones is a field of the functions' option tables (motionspace.options(...)).
  space.def("encode_sequence", &encode_sequence_of, py::arg("recording"), py::arg("motion") = 0, py::arg("space_templates") = kSpaceTemplates, R"doc(
Encodes a whole recording (a raw dataset dict or path and the index `motion` of it, or a dict with
poses [T,24,3], trans [T,3], fps, betas) as consecutive latent cycles, as `motionspace
encode-sequence`: the DTW cycle search cuts every frame into cycles (partial ones at both ends
kept), each encoded to μ. `cut`: the templates that cut it, "best" (of the left-foot-first, the
right-foot-first, both and the space's own, by how well the space reconstructs the full cycles),
"both", "left", "right" or "space". `space_templates`: how many of the space's own cycles (latent
prototypes of its prior, decoded) may cut it; 0 for the built-in walks only. Returns the SEQ dict: z [C,Z], betas, boundaries [C+1] (frames),
offsets [C,3] (heading, x, z), kind [C] (0 full, 1 leading, 2 trailing partial), labels, fps. The other
keywords (threshold, partial_iterations, cut, ...) are motionspace.options("sequence_encoding").)doc")
      .def("decode_sequence", &decode_sequence_of, py::arg("sequence"), py::kw_only(), py::arg("out") = py::none(), R"doc(
Decodes a SEQ dict or path into one continuous motion at its frame rate, as `motionspace
decode-sequence`: poses [T,24,3], trans [T,3], betas, fps. The poses are blended over `blend`
seconds either side of each boundary; within that window a generated sequence's feet are planted
and a recording's stance feet held by its legs, its path kept (plant_boundaries=False as
`--no-plant-boundaries` keeps them as the blend leaves them; hold_seconds as `--hold-seconds`;
plant_recordings=True as `--plant-recordings` plants a recording's as a plan's); plant_feet=True as `--plant-feet`
(the root and the legs of the whole motion re-fitted so that stance feet do not slide). With
`out`, writes OUT/sequence.npz (AMASS-style) and .glb. The keywords are
motionspace.options("sequence_decoding").)doc")
      .def("generate", &generate_of, py::arg("plan"), py::arg("data") = py::none(), py::arg("betas") = py::none(), py::kw_only(), py::arg("out") = py::none(), R"doc(
One continuous motion from a plan "walk:3,walk-turn-left:1,run:4", as `motionspace generate`:
contents are the per-cycle labels of `data` (default: the run's training split), counts are
cycles, `transition_cycles` cycles between two contents interpolate z; plant_feet and
plant_boundaries as in decode_sequence. Returns {"sequence": SEQ
dict, "motion": poses/trans/betas/fps}; with `out`, writes OUT/motion.npz, .glb and sequence.npz. The
keywords are motionspace.options("sequence_generation") and ("sequence_decoding").)doc")
      .def("complete_sequence", &complete_sequence_of, py::arg("scans") = py::none(), py::arg("markers") = py::none(), py::arg("marker_vertices") = py::none(),
           py::arg("times") = py::none(), py::arg("train_data") = py::none(), py::arg("candidates") = 32, py::kw_only(), py::arg("out") = py::none(), R"doc(
Completes a recording of many cycles (markers [T,K,3] with marker_vertices [K] and/or scans, at
evenly spaced `times` [T], or the files `complete` reads), as `motionspace complete --sequence`:
a per-frame fit cuts it into cycles, each cycle is completed alone, then every z, β and the
placements are fitted jointly through the decoded sequence with continuity at the boundaries.
Returns {"sequence": SEQ dict, "motion": poses/trans/betas/fps, "frame_fit": the per-frame poses,
"residual_mm" [T], "data_loss", "continuity" (start, end), "seconds", "report"}; with `out`,
writes OUT/motion.npz, .glb and sequence.npz. Every other keyword is a field of
motionspace.options("sequence_completion") (iterations, lr, continuity_weight, blend, ...),
checked and defaulted as the flags of `eval sequence-completion`.)doc")
      .def(
          "sequence_continuity",
          [](MotionSpace& s, const py::dict& motion, const torch::Tensor& boundaries, double window, const py::object& unblended) {
            ContinuityOptions o;
            o.window_seconds = window;
            const RawMotion own = unblended.is_none() ? RawMotion{} : frames_from(unblended.cast<py::dict>());
            return continuity_dict(sequence_continuity(*s.body, frames_from(motion), boundaries, o, own));
          },
          py::arg("motion"), py::arg("boundaries"), py::arg("window") = ContinuityOptions{}.window_seconds, py::arg("unblended") = py::none(), R"doc(
Continuity of a motion (poses/trans/betas/fps dict) across cycle boundaries [C+1] (frames): the
largest joint-velocity, -acceleration and root-velocity jump near a boundary against the 99th
percentile within cycles, and GMD's skating ratio around boundaries and mid-cycle. Given
`unblended` (the same sequence decoded with blend=0.0, plant_feet=False, plant_boundaries=False),
also "skating_own": the cycles' own skating where they meet, the same windows with the step across
each seam standing still (NaN otherwise).)doc")
      .def(
          "sequence_error",
          [](MotionSpace& s, const py::object& recording, const py::object& seq, const py::dict& decoded, int64_t motion) {
            AnchoringOptions a;
            a.num_anchors = static_cast<int>(s.num_anchors());
            const auto e = sequence_error(*s.trained.model, *s.body, recording_from(recording, motion), sequence_from(seq), frames_from(decoded), a);
            py::dict d;
            d["whole_mm"] = e.whole_mm;
            d["per_cycle_mm"] = e.per_cycle_mm;
            d["ratio"] = e.ratio();
            d["frames"] = e.frames;
            return d;
          },
          py::arg("recording"), py::arg("sequence"), py::arg("decoded"), py::arg("motion") = 0, R"doc(
Mean per-vertex error (mm) of a decoded sequence against its recording over every frame, and the
per-cycle error of the same full cycles through the cycle space alone (Section 4.2).)doc");
}

}  // namespace motionspace::python
