// motionspace.analysis: the analyses of `motionspace eval` as library calls on a MotionSpace,
// returning what the command writes to metrics.json (the same library function and JSON).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <string>
#include <vector>

#include <pybind11/stl.h>

#include "motionspace/analysis/generation_study.h"
#include "motionspace/analysis/interpolation_study.h"
#include "motionspace/analysis/morphology_study.h"
#include "motionspace/analysis/reconstruction.h"
#include "motionspace/analysis/structure_study.h"
#include "option_kwargs.h"
#include "space.h"

namespace motionspace::python {
namespace {

/// A JSON value as the Python object json.loads gives for it.
py::object to_python(const nlohmann::json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

/// The run's training split: of `train` (a dataset or a path), else of the data its record names.
AnchoredDataset training_split(MotionSpace& s, const py::object& train) {
  const AnchoredDataset all = train.is_none() ? load_anchored_or_raw(read_training_data_record(s.run_dir), *s.body, static_cast<int>(s.num_anchors()))
                                              : to_anchored(s, train);
  return split_by_source(all, s.trained.config, *s.body).first;
}

/// The motions analysed: `data`, or with split "validation" only the sources the run held out of it.
AnchoredDataset evaluation_data(MotionSpace& s, const py::object& data, const std::string& split) {
  if (split != "all" && split != "validation") throw py::value_error("split: expected 'all' or 'validation', got '" + split + "'");
  AnchoredDataset d = to_anchored(s, data);
  if (split == "validation") d = split_by_source(d, s.trained.config, *s.body).second;
  if (d.size() == 0) throw py::value_error("data: no motions to evaluate (split '" + split + "')");
  return d;
}

py::object reconstruction(MotionSpace& s, const py::object& data, const py::object& train, const std::string& split) {
  const auto heldout = evaluation_data(s, data, split);
  const auto train_part = training_split(s, train);
  const auto comparison = [&] {
    py::gil_scoped_release unlocked;
    return compare_reconstruction(*s.body, s.run_dir, train_part, heldout, s.device);
  }();
  auto j = comparison.to_json(s.body->data().weights);
  j["report"] = comparison.brief_report();
  return to_python(j);
}

py::object structure(MotionSpace& s, const py::object& data, const py::object& train, const std::string& split, const py::kwargs& options) {
  StructureStudyOptions o;
  read_kwargs(StructureStudyOptions::table(), options, o, "structure");
  const auto studied = evaluation_data(s, data, split);
  const auto train_part = training_split(s, train);
  const int64_t k = s.trained.config.model.latent_dim() + s.trained.config.model.beta_dim();
  const auto study = [&] {
    py::gil_scoped_release unlocked;
    return study_structure(*s.trained.model, studied, train_part, k, s.device, o);
  }();
  auto j = study.to_json();
  j["report"] = study.brief_report();
  return to_python(j);
}

/// `eval generation` (which = "generation") or `eval plausibility` ("plausibility").
py::object generation(MotionSpace& s, const std::string& which, const py::object& data, const py::object& train, const std::string& split,
                      const py::kwargs& options) {
  GenerationStudyOptions o;
  read_kwargs(GenerationStudyOptions::table(), options, o, which);
  const auto studied = evaluation_data(s, data, split);
  const auto train_part = training_split(s, train);
  if (which != "generation" && which != "plausibility") throw py::value_error("which: expected 'generation' or 'plausibility', got '" + which + "'");
  const auto j = [&] {
    py::gil_scoped_release unlocked;
    auto result = nlohmann::json::object();
    if (which == "generation") {
      const auto study = study_generation(s.trained, *s.body, studied, train_part, o);
      result = study.to_json();
      result["report"] = study.brief_report();
    } else {
      const auto study = study_plausibility(s.trained, *s.body, studied, train_part, o);
      result = study.to_json();
      result["report"] = study.brief_report();
    }
    return result;
  }();
  return to_python(j);
}

py::object interpolation(MotionSpace& s, const py::object& data, const py::object& train, const std::string& split, const std::string& from,
                         const std::string& to, int64_t steps) {
  if (from.empty() != to.empty()) throw py::value_error("interpolation: give both source and target, or neither");
  const auto studied = evaluation_data(s, data, split);
  const int64_t k = s.trained.config.model.latent_dim() + s.trained.config.model.beta_dim();
  const PcaBaseline pca(training_split(s, train), k);
  const auto pairs = interpolation_pairs(studied, from, to, "data");
  const auto j = [&] {
    py::gil_scoped_release unlocked;
    const auto study = study_interpolation(*s.trained.model, pca, *s.body, studied, pairs, steps);
    auto result = study.to_json();
    result["report"] = study.brief_report();
    return result;
  }();
  return to_python(j);
}

py::object morphology(MotionSpace& s, const py::object& data, const std::string& split, const std::vector<int64_t>& components,
                      const py::kwargs& options) {
  MorphologyStudyOptions o;
  read_kwargs(MorphologyStudyOptions::table(), options, o, "morphology");
  const auto studied = evaluation_data(s, data, split);
  const int64_t available = std::min<int64_t>(s.trained.config.model.beta_dim(), s.body->num_betas());
  o.components.clear();
  for (const int64_t c : components) {
    if (c < 1 || c > available)
      throw py::value_error("components: expected 1-based component numbers in [1, " + std::to_string(available) + "] (the decoder's betas), got " +
                            std::to_string(c));
    o.components.push_back(c - 1);
  }
  const auto j = [&] {
    py::gil_scoped_release unlocked;
    const auto study = study_morphology(*s.trained.model, *s.body, studied, s.trained.config.model.beta_dim(), o);
    auto result = study.to_json();
    result["report"] = study.brief_report();
    return result;
  }();
  return to_python(j);
}

}  // namespace

void bind_analysis(py::module_& m) {
  // Every keyword past these is a field of the analysis' option table (motionspace.options(...)).
  m.def("analysis_morphology", &morphology, py::arg("space"), py::arg("data"), py::arg("split") = "all", py::arg("components") = std::vector<int64_t>{1, 2});
  m.def("analysis_interpolation", &interpolation, py::arg("space"), py::arg("data"), py::arg("train") = py::none(), py::arg("split") = "all",
        py::arg("source") = "", py::arg("target") = "", py::arg("steps") = 11);
  m.def("analysis_generation", &generation, py::arg("space"), py::arg("which"), py::arg("data"), py::arg("train") = py::none(),
        py::arg("split") = "all");
  m.def("analysis_reconstruction", &reconstruction, py::arg("space"), py::arg("data"), py::arg("train") = py::none(), py::arg("split") = "all");
  m.def("analysis_structure", &structure, py::arg("space"), py::arg("data"), py::arg("train") = py::none(), py::arg("split") = "all");
}

}  // namespace motionspace::python
