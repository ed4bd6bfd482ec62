// The Python module: exceptions, conversions shared by the bindings, and the module definition.
#include <c10/util/Exception.h>

#include <stdexcept>

#include "bindings.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/config.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/runtime.h"

namespace motionspace::python {
namespace {

std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

/// A file that cannot be opened or does not exist is an OSError; anything else wrong in the input
/// a ValueError. Both carry the CLI's one-line message.
bool is_file_problem(const ParseError& e) {
  const std::string& m = e.message();
  for (const char* phrase : {"cannot open", "not found", "does not exist", "No such file", "cannot read"})
    if (m.find(phrase) != std::string::npos) return true;
  return false;
}

void translate_exceptions() {
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const ParseError& e) {
      PyErr_SetString(is_file_problem(e) ? PyExc_OSError : PyExc_ValueError, first_line(e.what()).c_str());
    } catch (const c10::Error& e) {
      PyErr_SetString(PyExc_ValueError, first_line(e.what_without_backtrace()).c_str());
    }
  });
}

}  // namespace

torch::Device to_device(const py::object& device) {
  if (device.is_none()) return torch::kCPU;
  if (py::isinstance<py::str>(device)) {
    try {
      return parse_device(device.cast<std::string>());
    } catch (const std::invalid_argument& e) {
      throw py::value_error(std::string("device: ") + e.what());
    }
  }
  return torch::python::detail::py_object_to_device(device);
}

bool is_path(const py::object& x) { return py::isinstance<py::str>(x) || py::isinstance(x, py::module_::import("pathlib").attr("Path")); }

BodyModel to_body(const py::object& body, torch::Device device) {
  if (py::isinstance<py::str>(body)) return load_body(body.cast<std::string>(), device);
  return BodyModel(body.cast<std::shared_ptr<BodyModelImpl>>());
}

py::dict npz_to_dict(const NpzFile& file) {
  py::dict out;
  for (const auto& [key, array] : file.arrays()) {
    const bool text = !array.descr.empty() && (array.descr[1] == 'U' || array.descr[1] == 'S');
    if (!text) out[py::str(key)] = file.tensor(key);
    else if (array.shape.empty()) out[py::str(key)] = file.string(key);
    else out[py::str(key)] = file.strings(key);
  }
  return out;
}

NpzFile dict_to_npz(const py::dict& entries, const std::string& name) {
  NpzWriter writer;
  py::module_ torch_module = py::module_::import("torch");
  for (const auto& [key_object, value] : entries) {
    const std::string key = py::str(key_object);
    if (py::isinstance<py::str>(value)) {
      writer.add_string(key, value.cast<std::string>());
    } else if (py::isinstance<py::list>(value) && py::len(value) > 0 && py::isinstance<py::str>(value.cast<py::list>()[0])) {
      writer.add_strings(key, value.cast<std::vector<std::string>>());
    } else {
      torch::Tensor t = THPVariable_Check(value.ptr()) ? value.cast<torch::Tensor>()
                                                        : torch_module.attr("as_tensor")(value).cast<torch::Tensor>();
      writer.add(key, t.detach().cpu().contiguous());
    }
  }
  return NpzFile::from_arrays(name, writer.arrays());
}

}  // namespace motionspace::python

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  namespace mp = motionspace::python;
  m.doc() = "motionspace: a structured latent space of 4D human body motion (Marsot et al., 3DV 2022)";
  m.attr("__version__") = motionspace::kVersion;
  mp::translate_exceptions();
  mp::bind_body(m);
  mp::bind_data(m);
  mp::bind_space(m);
  mp::bind_analysis(m);
}
