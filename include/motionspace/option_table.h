#pragma once
/// @file option_table.h
/// One definition per option set: each field's name, type, range and help, with its default
/// read from a default-constructed set (in the manner of ceres' Options and LibTorch's
/// `TORCH_ARG`). The JSON reader and writer, the CLI flags (apps/cli_options.h), the Python
/// keyword arguments (python/src/bindings.h) and the `.pyi` stub are all made from the table, so a
/// new option is one line and no surface can keep another default (docs/architecture.md, Options).
#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace motionspace {

enum class OptionKind { kBool, kInteger, kNumber, kString, kChoice };

/// What a field is, apart from where it lives.
struct OptionSpec {
  std::string name;      ///< JSON key (nested sets with dots: "gradnorm.alpha")
  std::string help;
  OptionKind kind = OptionKind::kNumber;
  double min = -std::numeric_limits<double>::infinity();  ///< inclusive range of numbers and integers
  double max = std::numeric_limits<double>::infinity();
  bool min_open = false, max_open = false;  ///< the bound itself excluded
  std::vector<std::string> choices;  ///< kChoice: the accepted strings
  std::string flag;     ///< CLI flag without dashes (empty: `name` with '_' and '.' as '-'); a boolean's flag sets the opposite of its default
  std::string keyword;  ///< Python keyword (empty: `name` with '.' as '_')

  /// Inclusive range; `bounds` "[]", "(]", "[)" or "()" says which ends are excluded.
  OptionSpec& range(double lo, double hi, const char* bounds = "[]") {
    min = lo, max = hi, min_open = bounds[0] == '(', max_open = bounds[1] == ')';
    return *this;
  }
  OptionSpec& at_least(double lo) { return range(lo, max, max_open ? "[)" : "[]"); }
  OptionSpec& above(double lo) { return range(lo, max, max_open ? "()" : "(]"); }
  /// A string field that accepts only these values.
  OptionSpec& one_of(std::vector<std::string> values) { kind = OptionKind::kChoice, choices = std::move(values); return *this; }
  OptionSpec& cli(std::string f) { flag = std::move(f); return *this; }
  OptionSpec& python(std::string k) { keyword = std::move(k); return *this; }

  std::string cli_flag() const;        ///< "--kl-weight", "--no-rigid"
  std::string python_keyword() const;  ///< "kl_weight"
  std::string python_type() const;     ///< "bool", "int", "float", "str"
  std::string range_text() const;      ///< "[0, 1)", "(0, inf)"
  std::string choices_text() const;    ///< "adam | lbfgs"
  /// Checks a value against the kind and range. @return the value as stored (integers as int64 or
  /// uint64, numbers as double) @throws std::invalid_argument "<where>: <name>: expected …, got …"
  /// (without "<where>: " when `where` is empty)
  nlohmann::json checked(const nlohmann::json& value, const std::string& where) const;
  /// Parses a command-line string as this field's value (then `checked`).
  nlohmann::json parse(const std::string& text, const std::string& where) const;
};

/// Where a field named "gradnorm.alpha" sits in a JSON object: "/gradnorm/alpha".
std::string json_pointer_of(const std::string& dotted_name);

/// A value as Python writes its literal (True, 0.0001, "lbfgs"), for stubs and help.
std::string python_literal(const nlohmann::json& value);

/// Every field of the option set `Options`, in order.
template <class Options>
class OptionTable {
 public:
  struct Field {
    OptionSpec spec;
    std::function<nlohmann::json(const Options&)> get;
    std::function<void(Options&, const nlohmann::json&)> set;  ///< the value already `checked`
  };

  /// A field stored in a data member. Integers get their type's range unless a narrower one is set.
  template <class T>
  OptionSpec& add(std::string name, T Options::*member, std::string help) {
    return add_accessor<T>(std::move(name), [member](const Options& o) { return o.*member; }, [member](Options& o, T v) { o.*member = v; },
                           std::move(help));
  }

  /// A field behind accessors (`TORCH_ARG` members, nested sets): get(o) → T, set(o, T).
  template <class T, class Get, class Set>
  OptionSpec& add_accessor(std::string name, Get get, Set set, std::string help) {
    Field f;
    f.spec.name = std::move(name);
    f.spec.help = std::move(help);
    f.spec.kind = kind_of<T>();
    if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>)
      f.spec.range(static_cast<double>(std::numeric_limits<T>::min()), static_cast<double>(std::numeric_limits<T>::max()));
    f.get = [get](const Options& o) { return nlohmann::json(static_cast<T>(get(o))); };
    f.set = [set](Options& o, const nlohmann::json& v) { set(o, v.get<T>()); };
    fields_.push_back(std::move(f));
    return fields_.back().spec;
  }

  /// An enum field written as one of `names`.
  template <class E>
  OptionSpec& add_choice(std::string name, E Options::*member, std::vector<std::pair<std::string, E>> names, std::string help) {
    Field f;
    f.spec.name = std::move(name);
    f.spec.help = std::move(help);
    f.spec.kind = OptionKind::kChoice;
    for (const auto& n : names) f.spec.choices.push_back(n.first);
    f.get = [member, names](const Options& o) {
      for (const auto& n : names)
        if (n.second == o.*member) return nlohmann::json(n.first);
      return nlohmann::json("");
    };
    f.set = [member, names](Options& o, const nlohmann::json& v) {
      for (const auto& n : names)
        if (n.first == v.get<std::string>()) o.*member = n.second;
    };
    fields_.push_back(std::move(f));
    return fields_.back().spec;
  }

  /// Every field of a nested option set stored in `member`, named "prefix.field".
  template <class Sub>
  void nest(const std::string& prefix, Sub Options::*member, const OptionTable<Sub>& sub) {
    for (const auto& f : sub.fields()) {
      Field g;
      g.spec = f.spec;
      g.spec.name = prefix + "." + f.spec.name;
      if (!f.spec.flag.empty()) g.spec.flag = prefix + "-" + f.spec.flag;
      if (!f.spec.keyword.empty()) g.spec.keyword = prefix + "_" + f.spec.keyword;
      g.get = [member, get = f.get](const Options& o) { return get(o.*member); };
      g.set = [member, set = f.set](Options& o, const nlohmann::json& v) { set(o.*member, v); };
      fields_.push_back(std::move(g));
    }
  }

  const std::vector<Field>& fields() const { return fields_; }

  /// Checks every field's current value against its type and range (what `validate()` of the set
  /// calls before its checks across fields). @throws std::invalid_argument naming `where` and the field
  void check_all(const Options& o, const std::string& where) const {
    for (const auto& f : fields_) f.spec.checked(f.get(o), where);
  }

  /// The field named `name` (JSON key), or null.
  const Field* find(const std::string& name) const {
    for (const auto& f : fields_)
      if (f.spec.name == name) return &f;
    return nullptr;
  }

  /// Sets one field from a value, checked. @throws std::invalid_argument naming `where` and the field
  void set(Options& o, const Field& f, const nlohmann::json& value, const std::string& where) const { f.set(o, f.spec.checked(value, where)); }

  /// The fields as the parameters of a Python signature, as the `.pyi` stub writes them:
  /// "name: type = default, …" with the defaults of a default-constructed set.
  std::string python_parameters() const {
    const Options defaults{};
    std::string s;
    for (const auto& f : fields_)
      s += (s.empty() ? "" : ", ") + f.spec.python_keyword() + ": " + f.spec.python_type() + " = " + python_literal(f.get(defaults));
    return s;
  }

  /// All fields as JSON, nested objects for dotted names.
  nlohmann::json to_json(const Options& o) const {
    nlohmann::json j = nlohmann::json::object();
    for (const auto& f : fields_) j[nlohmann::json::json_pointer(json_pointer_of(f.spec.name))] = f.get(o);
    return j;
  }

  /// Reads the keys present in `j` over `o`: unknown keys, wrong types and values out of range are
  /// errors ("<where>: unknown key 'gradnorm.beta'", "<where>: batch_size: expected an integer in
  /// [1, …], got 0").
  void read_json(const nlohmann::json& j, Options& o, const std::string& where) const {
    check_keys(j, "", where);
    for (const auto& f : fields_) {
      const nlohmann::json::json_pointer at(json_pointer_of(f.spec.name));
      if (j.contains(at)) set(o, f, j.at(at), where);
    }
  }

 private:
  template <class T>
  static constexpr OptionKind kind_of() {
    if constexpr (std::is_same_v<T, bool>) return OptionKind::kBool;
    else if constexpr (std::is_integral_v<T>) return OptionKind::kInteger;
    else if constexpr (std::is_floating_point_v<T>) return OptionKind::kNumber;
    else return OptionKind::kString;
  }

  /// Every key of `j` (an object) below `prefix` must name a field or a nested set of fields.
  void check_keys(const nlohmann::json& j, const std::string& prefix, const std::string& where) const {
    if (!j.is_object())
      throw std::invalid_argument(where + ": " + (prefix.empty() ? std::string("the file") : prefix.substr(0, prefix.size() - 1)) +
                                  ": expected a JSON object");
    for (const auto& item : j.items()) {
      const std::string key = prefix + item.key();
      if (find(key)) continue;
      bool nested = false;
      for (const auto& f : fields_) nested = nested || f.spec.name.rfind(key + ".", 0) == 0;
      if (!nested) throw std::invalid_argument(where + ": unknown key '" + key + "'");
      check_keys(item.value(), key + ".", where);
    }
  }

  std::vector<Field> fields_;
};

}  // namespace motionspace
