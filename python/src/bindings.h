#pragma once
// Shared pieces of the Python module `motionspace._motionspace` (python/motionspace/__init__.py
// re-exports it). Tensors cross as torch.Tensor without copies: the module links the LibTorch that
// Debian's python3-torch runs on.
#include <torch/extension.h>

#include <string>

#include "motionspace/body/body_model.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/io/npz.h"

namespace motionspace::python {
namespace py = pybind11;

void bind_body(py::module_& m);
void bind_data(py::module_& m);
void bind_space(py::module_& m);
void bind_analysis(py::module_& m);  ///< motionspace.analysis (analysis_bindings.cpp)

/// "cpu", "cuda:0" or a torch.device → a device (ValueError for anything else).
torch::Device to_device(const py::object& device);
/// Whether an argument names a file: a str or a pathlib.Path.
bool is_path(const py::object& x);
/// A body argument: a BodyModel, or a SPEC string loaded on `device`.
BodyModel to_body(const py::object& body, torch::Device device = torch::kCPU);
/// The entries of an npz archive as a dict: numeric arrays → tensors, string arrays → lists of
/// str, 0-d strings → str (as numpy.load gives them, tensors instead of arrays).
py::dict npz_to_dict(const NpzFile& file);
/// The inverse: tensors (or anything torch.as_tensor takes), str, lists of str. `name` names the
/// archive in errors.
NpzFile dict_to_npz(const py::dict& entries, const std::string& name);
/// A raw dataset argument: a dict (as load_dataset gives it) or a path.
RawDataset to_raw(const py::object& data);

}  // namespace motionspace::python
