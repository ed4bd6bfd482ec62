// Datasets as dicts of tensors (the npz layout of motion_dataset.h) and the importers.
#include <filesystem>

#include "bindings.h"
#include "motionspace/data/amass_import.h"
#include "motionspace/data/bvh_retarget.h"
#include "motionspace/data/cycle_extraction.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/io/parse_error.h"

namespace motionspace::python {
namespace {

constexpr const char* kRawFormat = "motionspace.raw.v1";
constexpr const char* kAnchoredFormat = "motionspace.anchored.v1";

std::string format_of(const NpzFile& file) { return file.has("format") ? file.string("format") : ""; }

/// Validates entries as the dataset loaders do. @return the format
std::string validate_dataset(const NpzFile& file) {
  const std::string format = format_of(file);
  if (format == kRawFormat) RawDataset::from_npz(file);
  else if (format == kAnchoredFormat) AnchoredDataset::from_npz(file);
  else throw ParseError(file.path(), "format", std::string("expected '") + kRawFormat + "' or '" + kAnchoredFormat + "', got '" + format + "'");
  return format;
}


std::vector<std::string> to_paths(const py::object& files) {
  if (is_path(files))
    return {py::str(files).cast<std::string>()};
  std::vector<std::string> out;
  for (const auto& f : files) out.push_back(py::str(f).cast<std::string>());
  return out;
}

py::dict raw_dict(const RawDataset& d) { return npz_to_dict(NpzFile::from_arrays("", d.to_npz().arrays())); }
py::dict anchored_dict(const AnchoredDataset& d) { return npz_to_dict(NpzFile::from_arrays("", d.to_npz().arrays())); }

}  // namespace

RawDataset to_raw(const py::object& data) {
  if (is_path(data))
    return RawDataset::load(py::str(data).cast<std::string>());
  return RawDataset::from_npz(dict_to_npz(data.cast<py::dict>(), "raw dataset"));
}

namespace {

/// load_dataset, save_dataset.
void bind_dataset_files(py::module_& m) {
  m.def(
      "load_dataset",
      [](const py::object& path) {
        const NpzFile file = NpzFile::load(py::str(path).cast<std::string>());
        validate_dataset(file);
        return npz_to_dict(file);
      },
      py::arg("path"), R"doc(
A motionspace dataset file (raw or anchored) as a dict of its entries: tensors, lists of str, and
'format'. Raw: poses [ΣT,J,3], trans [ΣT,3], offsets [S+1], fps [S], betas [S,NB], labels, sources,
source_start, source_end; anchored: theta [S,N,J,6], gamma [S,N,3], tau [S,N], betas [S,NB], …;
optional attr_NAME [S] and tattr_NAME (lists of str). Validated as the CLI validates it.)doc");
  m.def(
      "save_dataset",
      [](const py::object& path, const py::dict& data) {
        const std::string target = py::str(path).cast<std::string>();
        const NpzFile file = dict_to_npz(data, target);
        if (validate_dataset(file) == kRawFormat) RawDataset::from_npz(file).save(target);
        else AnchoredDataset::from_npz(file).save(target);
      },
      py::arg("path"), py::arg("data"), "Validates a dataset dict (as load_dataset returns) and writes it atomically as npz.");
}

/// import_bvh, import_amass: recordings onto a body.
void bind_importers(py::module_& m) {
  m.def(
      "import_bvh",
      [](const py::object& files, const py::object& body, double scale, const std::string& up, double fps, int iterations, bool fit_betas,
         const std::string& map_path) {
        RetargetOptions o;
        o.scale = scale;
        o.up = up;
        o.fps = fps;
        o.iterations = iterations;
        o.fit_betas = fit_betas;
        o.validate();
        const auto paths = to_paths(files);
        BodyModel b = to_body(body);
        RawDataset d;
        {
          py::gil_scoped_release release;  // the fits run on worker threads
          d = import_bvh(paths, *b, o, map_path);
        }
        return raw_dict(d);
      },
      py::arg("files"), py::arg("body") = "procedural", py::arg("scale") = 0.0, py::arg("up") = "y", py::arg("fps") = 0.0,
      py::arg("iterations") = 150, py::arg("fit_betas") = true, py::arg("map") = "", R"doc(
Retargets BVH files onto `body` (as `motionspace import bvh`): a raw dataset dict. scale: metres
per file unit (0 = detect), up: the file's up axis, fps: resample (0 = keep), map: a JSON joint
map file as --map (default: detect bandai, cmu, mixamo).)doc");
  m.def(
      "import_amass",
      [](const py::object& files, const py::object& body, double fps, const std::string& up) {
        AmassImportOptions o;
        o.fps = fps;
        o.up = up;
        o.validate();
        const auto paths = to_paths(files);
        BodyModel b = to_body(body);
        return raw_dict(import_amass(paths, *b, o));
      },
      py::arg("files"), py::arg("body") = "procedural", py::arg("fps") = 0.0, py::arg("up") = "auto",
      "AMASS-style npz files (poses, trans, betas, mocap_framerate) as a raw dataset dict.");
}

/// extract_cycles, anchor_dataset, synthesize_locomotion: datasets from datasets, or made.
void bind_dataset_builders(py::module_& m) {
  m.def(
      "extract_cycles",
      [](const py::object& raw, const py::object& body, int anchors, double threshold, double min_duration, double max_duration) {
        CycleExtractionOptions o;
        o.anchoring.num_anchors = anchors;
        o.threshold = threshold;
        o.min_duration = min_duration;
        o.max_duration = max_duration;
        o.validate();
        const RawDataset r = to_raw(raw);
        BodyModel b = to_body(body);
        return anchored_dict(extract_cycles(r, *b, {}, o).dataset);
      },
      py::arg("raw"), py::arg("body") = "procedural", py::arg("anchors") = 100, py::arg("threshold") = 0.8, py::arg("min_duration") = 0.3,
      py::arg("max_duration") = 3.0, R"doc(
The gait cycles of a raw dataset (dict or path), each resampled to `anchors` anchors (Section 4.1):
an anchored dataset dict with provenance, labels by what each cycle does (gait, travel direction,
turn; `label_by_motion`), the file's label as text attribute `file_label`, and attributes.)doc");
  m.def(
      "anchor_dataset",
      [](const py::object& raw, const py::object& body, int anchors) {
        AnchoringOptions o;
        o.num_anchors = anchors;
        const RawDataset r = to_raw(raw);
        BodyModel b = to_body(body);
        return anchored_dict(anchor_dataset(r, *b, o));
      },
      py::arg("raw"), py::arg("body") = "procedural", py::arg("anchors") = 100, "Every motion of a raw dataset as one anchored motion.");
  m.def(
      "synthesize_locomotion",
      [](int count, uint64_t seed, int cycles, const py::object& body) {
        SyntheticOptions o;
        o.count = count;
        o.seed = seed;
        o.cycles = cycles;
        o.validate();
        BodyModel b = to_body(body);
        return raw_dict(synthesize_locomotion(*b, o));
      },
      py::arg("count") = 200, py::arg("seed") = 0, py::arg("cycles") = 1, py::arg("body") = "procedural",
      "Procedural locomotion (the demo's data) as a raw dataset dict.");
}

}  // namespace

void bind_data(py::module_& m) {
  bind_dataset_files(m);
  bind_importers(m);
  bind_dataset_builders(m);
}

}  // namespace motionspace::python
