#pragma once
// Python keyword arguments of an option set, made from its table (motionspace/option_table.h):
// the keywords, their checks and defaults are the C++ ones, and `options(name)` lists them.
#include <pybind11/pybind11.h>

#include <string>

#include "motionspace/option_table.h"

namespace motionspace::python {
namespace py = pybind11;

/// A Python scalar as JSON (bool before int: a bool is an int in Python); a NumPy or 0-d tensor
/// scalar through its `item()`.
inline nlohmann::json scalar_to_json(const py::handle& value, const std::string& keyword) {
  if (py::hasattr(value, "dtype") && py::hasattr(value, "item") && !py::isinstance<py::str>(value)) {
    const py::object item = value.attr("item")();
    if (!py::hasattr(item, "dtype")) return scalar_to_json(item, keyword);
  }
  if (py::isinstance<py::bool_>(value)) return value.cast<bool>();
  if (py::isinstance<py::int_>(value)) {
    const auto v = value.cast<py::int_>();
    if (py::bool_(v < py::int_(0))) return v.cast<int64_t>();
    return v.cast<uint64_t>();
  }
  if (py::isinstance<py::float_>(value)) return value.cast<double>();
  if (py::isinstance<py::str>(value)) return value.cast<std::string>();
  throw py::type_error(keyword + ": expected a bool, int, float or str, got " + std::string(py::str(value.get_type().attr("__name__"))));
}

/// Sets every field of `options` named by a keyword in `kwargs` (checked by the table; ValueError
/// naming `where` and the field); a keyword the table does not know is a TypeError.
template <class Options>
void read_kwargs(const OptionTable<Options>& table, const py::kwargs& kwargs, Options& options, const std::string& where) {
  for (const auto& item : kwargs) {
    const std::string keyword = item.first.cast<std::string>();
    const typename OptionTable<Options>::Field* field = nullptr;
    for (const auto& f : table.fields())
      if (f.spec.python_keyword() == keyword) field = &f;
    if (!field) throw py::type_error(where + "() got an unexpected keyword argument '" + keyword + "'");
    table.set(options, *field, scalar_to_json(item.second, keyword), where);
  }
}

/// The keywords of `kwargs` that name a field of `table`, taken out of it: for a function whose
/// keywords are the fields of two sets, the first set's (the rest then read as the second's).
template <class Options>
py::kwargs take_kwargs(const OptionTable<Options>& table, py::kwargs& kwargs) {
  py::kwargs taken;
  for (const auto& f : table.fields()) {
    const std::string keyword = f.spec.python_keyword();
    if (kwargs.contains(keyword)) taken[py::str(keyword)] = kwargs.attr("pop")(keyword);
  }
  return taken;
}

/// The table as a list of dicts: name, keyword, flag, type, default, min, max, choices, help.
template <class Options>
py::list table_as_list(const OptionTable<Options>& table) {
  const Options defaults{};
  py::list fields;
  auto to_py = [](const nlohmann::json& v) -> py::object {
    if (v.is_boolean()) return py::bool_(v.get<bool>());
    if (v.is_number_unsigned()) return py::int_(v.get<uint64_t>());
    if (v.is_number_integer()) return py::int_(v.get<int64_t>());
    if (v.is_number()) return py::float_(v.get<double>());
    return py::str(v.get<std::string>());
  };
  for (const auto& f : table.fields()) {
    py::dict d;
    d["name"] = f.spec.name;
    d["keyword"] = f.spec.python_keyword();
    d["flag"] = f.spec.cli_flag();
    d["type"] = f.spec.python_type();
    d["default"] = to_py(f.get(defaults));
    d["min"] = f.spec.min;
    d["max"] = f.spec.max;
    d["range"] = f.spec.range_text();
    d["choices"] = f.spec.choices;
    d["help"] = f.spec.help;
    fields.append(d);
  }
  return fields;
}

}  // namespace motionspace::python
