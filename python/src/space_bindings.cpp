// motionspace.MotionSpace (a trained run: encode, decode, sample, interpolate, complete) and train.
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>

#include "bindings.h"
#include "option_kwargs.h"
#include "space.h"
#include "motionspace/analysis/generation.h"
#include "motionspace/analysis/generation_study.h"
#include "motionspace/analysis/morphology_study.h"
#include "motionspace/analysis/structure_study.h"
#include "motionspace/analysis/motion_quality.h"
#include "motionspace/analysis/structure.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/complete/completion.h"
#include "motionspace/complete/sequence_completion.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/io/point_cloud.h"
#include "motionspace/motion/foot_planting.h"
#include "motionspace/motion/motion.h"
#include "motionspace/motion/motion_export.h"
#include "motionspace/train/trainer.h"

namespace motionspace::python {
namespace {

MotionSpace load_space(const std::string& run_dir, const std::string& which, const py::object& device) {
  MotionSpace s;
  s.run_dir = run_dir;
  s.device = to_device(device);
  s.trained = load_trained_model(run_dir, which, s.device);
  s.body = load_body(s.trained.config.body, s.device);
  return s;
}

py::dict motion_dict(const DecodedMotion& m, const torch::Tensor& betas) {
  py::dict d;
  d["theta"] = m.theta;
  d["gamma"] = m.gamma;
  d["tau"] = m.tau;
  if (betas.defined()) d["betas"] = betas;
  return d;
}

DecodedMotion motion_from(const py::dict& d) {
  for (const char* key : {"theta", "gamma", "tau"})
    if (!d.contains(key)) throw py::value_error(std::string("motion: missing key '") + key + "' (expected theta [S,N,J,6], gamma [S,N,3], tau [S,N])");
  return {d["theta"].cast<torch::Tensor>(), d["gamma"].cast<torch::Tensor>(), d["tau"].cast<torch::Tensor>()};
}

/// β [S,NB of `body`] from None (zeros), a tensor [NB] (repeated) or [S,k] (zero-padded).
torch::Tensor betas_for(const BodyModelImpl& body, const py::object& betas, int64_t count) {
  const int64_t nb = body.num_betas();
  const auto device = body.device();
  if (betas.is_none()) return torch::zeros({count, nb}, torch::TensorOptions().device(device));
  torch::Tensor b = betas.cast<torch::Tensor>().to(device, torch::kFloat);
  if (b.dim() == 1) b = b.unsqueeze(0).expand({count, b.size(0)});
  if (b.dim() != 2 || b.size(0) != count || b.size(1) > nb)
    throw py::value_error("betas: expected [" + std::to_string(nb) + "] or [" + std::to_string(count) + ",k<=" + std::to_string(nb) + "], got " +
                          shape_to_string(b.sizes()));
  return fit_beta_width(b, nb);
}
}  // namespace

/// The same for a trained space, whose default body is the mean of its training bodies (zeros
/// for a run that keeps none): β = 0 may be far from every body the decoder was trained on.
torch::Tensor betas_for(const MotionSpace& s, const py::object& betas, int64_t count) {
  if (!betas.is_none() || !s.trained.prior.has_betas()) return betas_for(*s.body, betas, count);
  const torch::Tensor mean = s.trained.prior.mean_betas();
  return betas_for(*s.body, py::cast(fit_beta_width(mean.unsqueeze(0), s.body->num_betas())[0]), count);
}

/// An anchored dataset argument: a dict (as load_dataset gives) or a path (raw files are anchored).
AnchoredDataset to_anchored(MotionSpace& s, const py::object& data) {
  if (py::isinstance<py::dict>(data)) {
    const NpzFile file = dict_to_npz(data.cast<py::dict>(), "dataset");
    if (file.has("format") && file.string("format") == "motionspace.raw.v1")
      return anchor_dataset(RawDataset::from_npz(file), *s.body, AnchoringOptions{static_cast<int>(s.num_anchors())});
    return AnchoredDataset::from_npz(file);
  }
  return load_anchored_or_raw(py::str(data).cast<std::string>(), *s.body, static_cast<int>(s.num_anchors()));
}

namespace {

py::tuple encode(MotionSpace& s, const py::object& data_or_theta, const py::object& gamma, const py::object& tau) {
  if (gamma.is_none()) {
    const auto [mu, sigma] = encode_dataset(*s.trained.model, to_anchored(s, data_or_theta), s.device);
    return py::make_tuple(mu, sigma);
  }
  const auto [mu, logvar] = s.trained.model->encode(data_or_theta.cast<torch::Tensor>().to(s.device), gamma.cast<torch::Tensor>().to(s.device),
                                                    tau.cast<torch::Tensor>().to(s.device));
  return py::make_tuple(mu, (0.5 * logvar).exp());
}

py::dict decode(MotionSpace& s, const torch::Tensor& z, const py::object& betas) {
  if (z.dim() != 2 || z.size(1) != s.latent_dim())
    throw py::value_error("decode: z: expected [S," + std::to_string(s.latent_dim()) + "], got " + shape_to_string(z.sizes()));
  const torch::Tensor b = betas_for(s, betas, z.size(0));
  return motion_dict(s.trained.model->decode(z.to(s.device), b), b);
}

/// `plant_feet` on a motion dict: the same dict with the planted theta and gamma.
py::dict planted(MotionSpace& s, const py::dict& motion, const py::object& floor_y) {
  const DecodedMotion m = motion_from(motion);
  if (!motion.contains("betas")) throw py::value_error("plant_feet: motion: missing key 'betas'");
  FootPlantingOptions o;
  if (!floor_y.is_none()) o.floor_y = floor_y.cast<double>();
  py::dict out(motion);
  const DecodedMotion p = plant_feet(*s.body, m, motion["betas"].cast<torch::Tensor>(), o);
  out["theta"] = p.theta;
  out["gamma"] = p.gamma;
  return out;
}

py::dict sample(MotionSpace& s, int64_t count, const py::object& betas, uint64_t seed, const std::string& prior, bool plant) {
  const LatentPrior p = choose_prior(s.trained.prior, prior);
  auto generator = at::detail::createCPUGenerator(seed);
  // Without a body, training bodies drawn as `motionspace sample` draws them (the seed + 7).
  auto body_generator = at::detail::createCPUGenerator(seed + 7);
  auto [z, drawn] = p.sample_with_betas(count, generator, body_generator);
  py::object b = betas;
  if (betas.is_none() && drawn.defined()) b = py::cast(fit_beta_width(drawn, s.body->num_betas()));
  torch::NoGradGuard no_grad;
  py::dict d = decode(s, z.to(s.device), b);
  d["z"] = z.to(s.device);
  return plant ? planted(s, d, py::none()) : d;
}

/// A motion of `d` given by index or by selector ("run", "walk:exhausted": `select_motion`).
int64_t motion_index(const AnchoredDataset& d, const py::object& which, const std::string& name) {
  if (py::isinstance<py::str>(which)) return select_motion(d, which.cast<std::string>(), name);
  return which.cast<int64_t>();
}

py::dict interpolate(MotionSpace& s, const py::object& data, const py::object& source_motion, const py::object& target_motion, int64_t steps) {
  const AnchoredDataset d = to_anchored(s, data);
  const int64_t source = motion_index(d, source_motion, "source"), target = motion_index(d, target_motion, "target");
  if (source < 0 || source >= d.size() || target < 0 || target >= d.size())
    throw py::value_error("interpolate: source and target must be motion indices in [0," + std::to_string(d.size()) + ")");
  if (steps < 2) throw py::value_error("interpolate: steps must be >= 2, got " + std::to_string(steps));
  const auto idx = torch::tensor({source, target}, torch::kLong);
  const auto [m, betas] = interpolate_motions(*s.trained.model, d.theta.index_select(0, idx).to(s.device), d.gamma.index_select(0, idx).to(s.device),
                                              d.tau.index_select(0, idx).to(s.device), d.betas.index_select(0, idx).to(s.device), steps);
  py::dict out = motion_dict(m, betas);
  out["k"] = torch::linspace(0, 1, steps);
  return out;
}

py::dict plausibility_dict(const Plausibility& p) {
  py::dict d;
  for (const auto& [key, field] : Plausibility::fields()) d[key.c_str()] = p.*field;
  return d;
}

/// `eval plausibility`'s measures of one motion dict (per motion, both samplings).
py::dict plausibility_of(MotionSpace& s, const py::dict& motion, const py::object& betas, const py::object& floor_y, double fps) {
  const DecodedMotion m = motion_from(motion);
  const py::object b = betas.is_none() && motion.contains("betas") ? py::object(motion["betas"]) : betas;
  const torch::Tensor bt = betas_for(s, b, m.theta.size(0));
  PlausibilityOptions o;
  o.fps = fps;
  o.floor_y = floor_y.is_none() ? estimate_floor(*s.body, m, bt) : floor_y.cast<double>();
  const PlausibilityReport r = plausibility(*s.body, m, bt, o);
  py::dict d;
  d["playback"] = plausibility_dict(r.playback);
  d["anchors"] = plausibility_dict(r.anchors);
  d["floor_y"] = o.floor_y;
  return d;
}

/// `eval generation`'s scores of samples against real motions in the feature space of `train`.
py::dict generation_of(const py::dict& train, const py::dict& real, const py::dict& samples, int64_t feature_dims, int64_t neighbours) {
  GenerationOptions o;
  o.feature_dims = feature_dims;
  o.neighbours = neighbours;
  const GenerationScore g = generation_score(motion_from(train), motion_from(real), motion_from(samples), o);
  auto percentiles = [](const Percentiles& p) { return py::make_tuple(p.p10, p.p50, p.p90); };
  auto stats = [&](const MotionStatistics& m) {
    py::dict d;
    d["duration_s"] = percentiles(m.duration_s);
    d["displacement_m"] = percentiles(m.displacement_m);
    d["pelvis_range_m"] = percentiles(m.pelvis_range_m);
    return d;
  };
  py::dict d;
  d["fid"] = g.fid;
  d["reference_fid"] = g.reference_fid;
  d["precision"] = g.precision;
  d["recall"] = g.recall;
  d["reference_precision"] = g.reference_precision;
  d["reference_recall"] = g.reference_recall;
  d["diversity"] = g.diversity;
  d["data_diversity"] = g.data_diversity;
  d["nearest_train"] = g.nearest_train;
  d["data_nearest_train"] = g.data_nearest_train;
  d["nearest_train_ratio"] = g.data_nearest_train > 1e-9 ? py::object(py::float_(g.nearest_train / g.data_nearest_train)) : py::object(py::none());
  d["samples"] = stats(g.samples);
  d["data"] = stats(g.data);
  return d;
}

torch::Tensor meshes(MotionSpace& s, const py::dict& motion, const py::object& betas) {
  const DecodedMotion m = motion_from(motion);
  const py::object b = betas.is_none() && motion.contains("betas") ? py::object(motion["betas"]) : betas;
  return anchor_meshes(*s.body, m.theta.to(s.device), m.gamma.to(s.device), betas_for(s, b, m.theta.size(0)));
}

/// Writes a motion dict on `body` as the CLI writes motions (`write_motions`). @return the paths
std::vector<std::string> write_on(BodyModelImpl& body, const std::string& out, const py::dict& motion, const py::object& betas,
                                  const std::string& prefix, bool glb, const std::string& mesh_format, double fps, bool bvh,
                                  const std::string& bvh_unit) {
  const DecodedMotion m = motion_from(motion);
  const py::object b = betas.is_none() && motion.contains("betas") ? py::object(motion["betas"]) : betas;
  MotionOutputOptions o;
  o.glb = glb;
  o.meshes = mesh_format;
  o.fps = fps;
  o.bvh = bvh;
  o.bvh_format.unit = bvh_unit;
  if (!mesh_format.empty() && mesh_format != "obj" && mesh_format != "ply") throw py::value_error("write: meshes must be '', 'obj' or 'ply', got '" + mesh_format + "'");
  o.bvh_format.validate();  // std::invalid_argument: a ValueError in Python
  torch::NoGradGuard no_grad;
  return write_motions(out, prefix, {m.theta.detach(), m.gamma.detach(), m.tau.detach()}, betas_for(body, b, m.theta.size(0)).cpu(), {}, body, o);
}

std::vector<std::string> write(MotionSpace& s, const std::string& out, const py::dict& motion, const py::object& betas, const std::string& prefix,
                               bool glb, const std::string& mesh_format, double fps, bool bvh, const std::string& bvh_unit) {
  return write_on(*s.body, out, motion, betas, prefix, glb, mesh_format, fps, bvh, bvh_unit);
}

/// `out` given: writes the motions of `d` as `write` does (npz + glb per motion) and lists the files in d["files"].
py::dict written_if_asked(MotionSpace& s, py::dict d, const py::object& out, const std::string& prefix) {
  if (!out.is_none()) d["files"] = write(s, py::str(out), d, py::none(), prefix, true, "", 30.0, false, "m");
  return d;
}

}  // namespace

/// The completion's candidate starts from the run's training motions (as `motionspace complete`).
void add_candidate_starts(MotionSpace& s, const py::object& train_data, int64_t count, CompletionInput& in) {
  if (count <= 0) return;
  std::string path;
  if (train_data.is_none()) {
    try {
      path = read_training_data_record(s.run_dir);
    } catch (const ParseError&) {
      return;  // no record: z = 0 and random draws, as the CLI without --train
    }
  }
  const AnchoredDataset all = train_data.is_none() ? load_anchored_or_raw(path, *s.body, static_cast<int>(s.num_anchors())) : to_anchored(s, train_data);
  add_training_starts(*s.trained.model, split_by_source(all, s.trained.config, *s.body).first, count, s.device, in);
}

/// The observations as `motionspace complete` reads them, from tensors or from its files: scans
/// (a list of [P_f,3], or paths: point clouds, an npz with points + offsets, AMASS-style markers),
/// markers ([F,K,3] with marker_vertices, or an AMASS-style npz / CSV path), times ([F] or a path).
Observations observations(const MotionSpace& s, const py::object& scans, const py::object& markers, const py::object& marker_vertices,
                          const py::object& times, const py::object& frames) {
  Observations obs;
  if (!scans.is_none()) {
    const bool paths = is_path(scans) || (py::len(scans) > 0 && is_path(scans.cast<py::list>()[0]));
    if (paths) {
      std::vector<std::string> files;
      if (is_path(scans)) files.push_back(py::str(scans));
      else
        for (const auto& f : scans) files.push_back(py::str(f));
      auto sequence = load_scans(files);
      obs.scans = std::move(sequence.scans);
      obs.scan_times = std::move(sequence.times);
    } else {
      for (const auto& scan : scans) obs.scans.push_back(scan.cast<torch::Tensor>().to(torch::kCPU, torch::kFloat).contiguous());
    }
  }
  if (!markers.is_none()) {
    if (is_path(markers)) {
      obs.markers = load_markers(py::str(markers), s.body->num_vertices());
    } else {
      if (marker_vertices.is_none()) throw py::value_error("complete: markers need marker_vertices [K] (the body vertex of each marker)");
      obs.markers.positions = markers.cast<torch::Tensor>().to(torch::kCPU, torch::kFloat).contiguous();
      obs.markers.vertex_ids = marker_vertices.cast<torch::Tensor>().to(torch::kLong);
    }
  }
  if (!times.is_none()) obs.times = is_path(times) ? load_times(py::str(times)) : times.cast<std::vector<double>>();
  if (!frames.is_none()) obs.frames = frames.cast<std::vector<int64_t>>();
  return obs;
}

namespace {

py::dict complete(MotionSpace& s, const py::object& scans, const py::object& markers, const py::object& marker_vertices,
                  const py::object& frames, const py::object& times, const py::object& train_data, int64_t candidates, CompletionOptions o,
                  const py::object& callback) {
  CompletionInput in = observed_input(observations(s, scans, markers, marker_vertices, times, frames), s.num_anchors());
  add_candidate_starts(s, train_data, candidates, in);
  o.validate();
  o.callback = [&callback](const CompletionProgress& p) {
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();  // Ctrl-C
    if (callback.is_none()) return CallbackReturn::kContinue;
    const py::object answer = callback(py::dict(py::arg("start") = p.start, py::arg("starts") = p.starts, py::arg("start_loss") = p.start_loss,
                                                py::arg("best_loss") = p.best_loss, py::arg("seconds") = p.seconds));
    return !answer.is_none() && !answer.cast<bool>() ? CallbackReturn::kStop : CallbackReturn::kContinue;
  };
  CompletionResult r;
  {
    py::gil_scoped_release release;
    r = complete_motion(*s.trained.model, *s.body, in, o);
  }
  py::dict out = motion_dict(r.motion, r.betas.unsqueeze(0));
  out["z"] = r.z;
  out["yaw"] = r.yaw;
  out["translation"] = r.translation;
  out["vertices"] = r.vertices;
  out["residual_mm"] = r.residual_mm;
  out["loss"] = r.loss_total;
  out["seconds"] = r.seconds;
  out["stopped"] = r.stopped;
  out["report"] = r.brief_report();
  return out;
}

nlohmann::json to_json(const py::object& value) {
  const std::string text = py::module_::import("json").attr("dumps")(value).cast<std::string>();
  return nlohmann::json::parse(text);
}

/// The training callback's work with the GIL held: Ctrl-C check, then the user's callback.
CallbackReturn report_step(const TrainProgress& p, const py::object& callback) {
  if (PyErr_CheckSignals() != 0) throw py::error_already_set();
  if (callback.is_none()) return CallbackReturn::kContinue;
  py::dict report(py::arg("phase") = p.phase, py::arg("epoch") = p.epoch, py::arg("epochs") = p.epochs, py::arg("step") = p.step,
                  py::arg("steps_per_epoch") = p.steps_per_epoch, py::arg("loss") = p.loss, py::arg("seconds_remaining") = p.seconds_remaining,
                  py::arg("end_of_epoch") = p.end_of_epoch);
  if (p.end_of_epoch) report["val_mm"] = p.val_mm, report["best_mm"] = p.best_mm, report["epoch_seconds"] = p.epoch_seconds;
  const py::object answer = callback(report);
  return !answer.is_none() && !answer.cast<bool>() ? CallbackReturn::kStop : CallbackReturn::kContinue;
}

py::dict summary_dict(const TrainSummary& summary) {
  return py::dict(py::arg("interrupted") = summary.interrupted, py::arg("seconds") = summary.seconds,
                  py::arg("best_val_mm_phase1") = summary.best_val_mm_phase1, py::arg("best_val_mm_phase2") = summary.best_val_mm_phase2,
                  py::arg("step_ms_phase1") = summary.step_ms_phase1, py::arg("step_ms_phase2") = summary.step_ms_phase2,
                  py::arg("train_motions") = summary.train_motions, py::arg("val_motions") = summary.val_motions,
                  py::arg("report") = summary.brief_report());
}

py::dict train_space(const py::object& config, const py::object& data, const std::string& out, const py::object& callback, bool resume,
                     const py::object& device, const py::kwargs& options) {
  TrainConfig c = config.is_none() ? TrainConfig{} : TrainConfig::from_json(to_json(config));
  read_kwargs(TrainConfig::table(), options, c, "train");  // over the config, as `train --config` with flags
  c.validate();
  TrainRunOptions run;
  run.run_dir = out;
  run.resume = resume;
  run.device = to_device(device);
  BodyModel body = load_body(c.body, run.device);
  const bool from_file = !py::isinstance<py::dict>(data);
  const AnchoredDataset d = from_file ? load_anchored_or_raw(py::str(data).cast<std::string>(), *body, static_cast<int>(c.model.num_anchors()))
                                      : AnchoredDataset::from_npz(dict_to_npz(data.cast<py::dict>(), "training data"));
  bool interrupted_by_signal = false;
  std::unique_ptr<py::error_already_set> callback_error;  // raised after last.pt is saved
  run.callback = [&](const TrainProgress& p) {
    py::gil_scoped_acquire gil;
    try {
      return report_step(p, callback);
    } catch (py::error_already_set& e) {  // Ctrl-C (here or inside the callback), or the callback raised
      if (e.matches(PyExc_KeyboardInterrupt)) interrupted_by_signal = true;
      else callback_error = std::make_unique<py::error_already_set>(std::move(e));
      return CallbackReturn::kStop;
    }
  };
  TrainSummary summary;
  {
    py::gil_scoped_release release;
    summary = train(d, *body, c, run);
  }
  if (from_file) write_training_data_record(out, py::str(data).cast<std::string>(), c.model.num_anchors());
  if (callback_error) throw std::move(*callback_error);
  if (interrupted_by_signal) {
    PyErr_SetString(PyExc_KeyboardInterrupt, ("training interrupted; " + out + "/last.pt saved, train(..., resume=True) continues").c_str());
    throw py::error_already_set();
  }
  return summary_dict(summary);
}

/// MotionSpace: loading, encoding, decoding, sampling, interpolating, measuring and writing.
void def_space_methods(py::class_<MotionSpace>& space_class) {
  space_class.def_static("load", &load_space, py::arg("run"), py::arg("which") = "best", py::arg("device") = "cpu",
                  "Loads RUN/WHICH.pt (best, phase1_best or last) in eval mode and the body it was trained with.")
      .def_property_readonly("latent_dim", &MotionSpace::latent_dim)
      .def_property_readonly("num_anchors", &MotionSpace::num_anchors)
      .def_property_readonly("body", [](const MotionSpace& s) { return s.body.ptr(); })
      .def_property_readonly("config", [](const MotionSpace& s) { return py::module_::import("json").attr("loads")(s.trained.config.to_json().dump()); })
      .def("encode", &encode, py::arg("data"), py::arg("gamma") = py::none(), py::arg("tau") = py::none(), R"doc(
E(χ): (mu [S,Z], sigma [S,Z]) of a dataset (dict or path) or of tensors theta [S,N,J,6], gamma [S,N,3], tau [S,N].)doc")
      .def(
          "decode",
          [](MotionSpace& s, const torch::Tensor& z, const py::object& betas, const py::object& out) {
            return written_if_asked(s, decode(s, z, betas), out, "decoded");
          },
          py::arg("z"), py::arg("betas") = py::none(), py::arg("out") = py::none(), R"doc(
D(z, β): a motion dict theta [S,N,J,6], gamma [S,N,3], tau [S,N], betas [S,NB]; z [S,Z], betas None
(the mean body), [NB] or [S,k]. Differentiable (wrap in torch.no_grad() when not needed). With
`out`, also writes OUT/decoded_000.npz + .glb … (as the CLI) and lists them in "files".)doc")
      .def(
          "sample",
          [](MotionSpace& s, int64_t count, const py::object& betas, uint64_t seed, const py::object& out, const std::string& prior, bool plant) {
            return written_if_asked(s, sample(s, count, betas, seed, prior, plant), out, "sample");
          },
          py::arg("count") = 8, py::arg("betas") = py::none(), py::arg("seed") = 0, py::arg("out") = py::none(), py::arg("prior") = "fitted",
          py::arg("plant_feet") = false,
          "z drawn from the run's fitted prior (prior='fitted', RUN/prior.npz as fitted: for new runs the aggregate posterior; N(0, I) "
          "for a run without one), from one training motion's posterior N(mu, sigma^2) with that motion's body (prior='posterior'), "
          "from the Gaussian mixture over the training mu (prior='mixture') or from N(0, I) (prior='standard'), decoded: a motion "
          "dict with z [S,Z]; with `out`, written as `motionspace sample` writes it; "
          "plant_feet=True as `sample --plant-feet` (see plant_feet).")
      .def("plant_feet", &planted, py::arg("motion"), py::arg("floor_y") = py::none(),
           "The motion dict with its root translation (gamma) and its hips', knees' and ankles' rotations re-fitted so that "
           "stance feet do not slide and touch the floor (each motion's own, or floor_y); the other joints and the timestamps "
           "kept. A post-process (docs/plausibility.md).")
      .def(
          "interpolate",
          [](MotionSpace& s, const py::object& data, const py::object& source, const py::object& target, int64_t steps, const py::object& out) {
            return written_if_asked(s, interpolate(s, data, source, target, steps), out, "interp");
          },
          py::arg("data"), py::arg("source"), py::arg("target"), py::arg("steps") = 7, py::arg("out") = py::none(), R"doc(
Decodes ((1-k) z_s + k z_t, (1-k) β_s + k β_t) for `steps` k in [0, 1] between motions `source` and
`target` of a dataset (dict or path), each an index or a selector as the CLI's --from/--to ("run",
"walk:exhausted": the most typical match): a motion dict with k [steps] (Section 4.3); with `out`,
also written (npz + glb per step).)doc")
      .def("meshes", &meshes, py::arg("motion"), py::arg("betas") = py::none(), "The anchor meshes [S,N,V,3] of a motion dict.")
      .def("plausibility", &plausibility_of, py::arg("motion"), py::arg("betas") = py::none(), py::arg("floor_y") = py::none(), py::arg("fps") = 30.0,
           R"doc(
Foot plausibility of a motion dict, as `motionspace eval plausibility` measures it: a dict with
"playback" (at `fps`) and "anchors" (at τ), each of skating_ratio (GMD), foot_skate_cm_per_frame
(NeMF), penetration_freq, penetration_mm, float_mm, jerk, slip_cm_s, contact_fraction [S], and
"floor_y" (given, else the 10th percentile of the lowest foot vertex over the motions' anchors).)doc")
      .def_property_readonly("prior", [](const MotionSpace& s) { return s.trained.prior.description(); },
                             "What sample() draws z from by default: the run's aggregate posterior or fitted mixture (RUN/prior.npz), or N(0, I).")
      .def("write", &write, py::arg("out"), py::arg("motion"), py::arg("betas") = py::none(), py::arg("prefix") = "motion", py::arg("glb") = true,
           py::arg("meshes") = "", py::arg("fps") = 30.0, py::arg("bvh") = false, py::arg("bvh_unit") = "m", R"doc(
Writes OUT/PREFIX_000.npz (AMASS-style), .glb (animated, skinned), with bvh=True .bvh (the body's
skeleton, SMPL joint names, ZXY Euler angles, played back at fps; bvh_unit 'm' or 'cm') and
optionally every anchor mesh (meshes='obj' or 'ply') per motion, as the CLI does. Returns the paths.)doc");
}

/// MotionSpace.complete: Section 5, with the CLI's option table as keywords.
void def_complete(py::class_<MotionSpace>& space_class) {
  space_class.def(
          "complete",
          [](MotionSpace& s, const py::object& scans, const py::object& markers, const py::object& marker_vertices, const py::object& frames,
             const py::object& times, const py::object& train_data, int64_t candidates, const py::object& callback, const py::object& out,
             const py::kwargs& options) {
            CompletionOptions o;  // the CLI's options: the same table (CompletionOptions::table)
            read_kwargs(CompletionOptions::table(), options, o, "complete");
            return written_if_asked(s, complete(s, scans, markers, marker_vertices, frames, times, train_data, candidates, o, callback), out,
                                    "completed");
          },
          py::arg("scans") = py::none(), py::arg("markers") = py::none(), py::arg("marker_vertices") = py::none(), py::arg("frames") = py::none(),
          py::arg("times") = py::none(), py::arg("train_data") = py::none(), py::arg("candidates") = 32,
          py::arg("callback") = py::none(), py::arg("out") = py::none(), R"doc(
Completes sparse 4D input by optimising (z, β) and a rigid transform (Section 5), as `motionspace
complete`, with its options (same names, defaults and files): scans (list of [P_f,3], or paths as
--scans), markers ([F,K,3] with marker_vertices [K], or a path as --markers), times ([F] s, or a path). Frames
are the observed anchors (default: spread evenly), or, with times and no frames, each observation
is compared with the motion at its time. Starts include `candidates` prototypes of the run's
training motions (train_data, else the run's record). callback(dict) after each start; returning
False stops. Returns a motion dict with z, vertices [N,V,3], residual_mm, loss, seconds, report;
with `out`, the completed motion is also written (OUT/completed_000.npz + .glb). Every other
keyword is a field of motionspace.options("completion") (optimizer, iterations, lr, lr_final,
restarts, ...), checked and defaulted as the CLI's flags.)doc");
}

/// `visit(table)` on the option table named `set` ("completion", "sequence_completion", "train").
template <class Visit>
auto on_option_table(const std::string& set, const std::string& caller, Visit visit) {
  if (set == "completion") return visit(CompletionOptions::table());
  if (set == "sequence_completion") return visit(SequenceCompletionOptions::table());
  if (set == "train") return visit(TrainConfig::table());
  if (set == "sequence_encoding") return visit(SequenceEncodingOptions::table());
  if (set == "sequence_decoding") return visit(SequenceDecodingOptions::table());
  if (set == "sequence_generation") return visit(SequenceGenerationOptions::table());
  if (set == "structure") return visit(StructureStudyOptions::table());
  if (set == "generation") return visit(GenerationStudyOptions::table());
  if (set == "morphology") return visit(MorphologyStudyOptions::table());
  throw py::value_error(caller + ": expected completion, sequence_completion, sequence_encoding, sequence_decoding, sequence_generation, train, "
                        "structure, generation or morphology, got '" + set + "'");
}

/// options() and option_stub(): the option tables as Python sees them.
void bind_option_tables(py::module_& m) {
  m.def(
      "options", [](const std::string& set) { return on_option_table(set, "options", [](const auto& table) { return table_as_list(table); }); },
      py::arg("set"), R"doc(
The fields of an option set ("completion": space.complete's keywords and `complete`'s flags;
"sequence_completion": space.complete_sequence's keywords, `eval sequence-completion`'s flags and
`complete --sequence-*`; "sequence_encoding", "sequence_decoding", "sequence_generation": those of
encode_sequence, decode_sequence and generate and of the commands of those names; "train": the training configuration's keys, train()'s keywords and
`train`'s flags; "structure", "generation" (also plausibility's) and "morphology": the keywords of
motionspace.analysis and the flags of `eval`), each a dict with name, keyword, flag, type, default, min, max, range, choices
and help.)doc");
  m.def(
      "option_stub",
      [](const std::string& set) { return on_option_table(set, "option_stub", [](const auto& table) { return table.python_parameters(); }); },
      py::arg("set"), "The fields as the parameters of a stub's signature (what python/motionspace/__init__.pyi holds).");
}

/// write_motions, generation_score and train: the module's functions over motions and runs.
void bind_space_functions(py::module_& m) {
  m.def(
      "write_motions",
      [](const std::string& out, const py::dict& motion, const py::object& body, const py::object& betas, const std::string& prefix, bool glb,
         const std::string& meshes, double fps, bool bvh, const std::string& bvh_unit) {
        BodyModel b = to_body(body);
        return write_on(*b, out, motion, betas, prefix, glb, meshes, fps, bvh, bvh_unit);
      },
      py::arg("out"), py::arg("motion"), py::arg("body") = "procedural", py::arg("betas") = py::none(), py::arg("prefix") = "motion",
      py::arg("glb") = true, py::arg("meshes") = "", py::arg("fps") = 30.0, py::arg("bvh") = false, py::arg("bvh_unit") = "m", R"doc(
Writes a motion dict (theta [S,N,24,6], gamma [S,N,3], tau [S,N], betas) on any 24-joint body as the
CLI writes motions: OUT/PREFIX_000.npz (AMASS-style), .glb (animated, skinned: the four largest
skinning weights per vertex, renormalised, keys at the anchors' τ), with bvh=True .bvh, optionally
anchor meshes. Returns the paths.)doc");
  m.def("generation_score", &generation_of, py::arg("train"), py::arg("real"), py::arg("samples"), py::arg("feature_dims") = 32,
        py::arg("neighbours") = 3, R"doc(
Scores motion dicts of samples against real (held-out) motions as `motionspace eval generation`
does, in the feature space fitted on `train` (standardised χ, blocks at equal variance, principal
directions): fid, reference_fid (train vs real), precision, recall, diversity, data_diversity,
nearest_train, data_nearest_train, nearest_train_ratio (novelty: median distance to the nearest
training motion; the ratio None when real motions are training motions), and the (p10, p50, p90)
of duration_s, displacement_m, pelvis_range_m for "samples" and "data".)doc");
  m.def("train", &train_space, py::arg("config"), py::arg("data"), py::arg("out"), py::arg("callback") = py::none(), py::arg("resume") = false,
        py::arg("device") = "cpu", R"doc(
Trains a motion space (Section 3.3) on `data` (an anchored or raw dataset path, or an anchored
dict) with `config` (a dict of `train --config` keys, or None for the defaults) and over it every
other keyword, a field of motionspace.options("train") (epochs_phase1, kl_weight,
model_latent_dim, ...), writing the run folder `out`. callback(dict) after every step (phase, epoch, epochs, step, steps_per_epoch, loss
(NaN between reads), seconds_remaining, end_of_epoch; val_mm, best_mm, epoch_seconds at the end
of an epoch); returning False stops. Ctrl-C saves out/last.pt and raises KeyboardInterrupt;
resume=True continues exactly. Returns the summary as a dict.)doc");
}

}  // namespace

void bind_space(py::module_& m) {
  py::class_<MotionSpace> space_class(m, "MotionSpace", "A trained motion space (a run folder of `motionspace train` or `train`) with its body.");
  def_space_methods(space_class);
  def_complete(space_class);
  bind_option_tables(m);
  bind_space_functions(m);
  bind_sequence(space_class);
}

}  // namespace motionspace::python
