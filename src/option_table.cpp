#include "motionspace/option_table.h"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

namespace motionspace {
namespace {

std::string with(std::string text, char from, char to) {
  for (auto& c : text)
    if (c == from) c = to;
  return text;
}

/// A number as Python's repr writes it: the shortest text that reads back, with a ".0" on
/// integral values so that it stays a float.
std::string python_float(double x) {
  if (std::isinf(x)) return x > 0 ? "float('inf')" : "-float('inf')";
  std::string s = fmt::format("{}", x);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}

}  // namespace

std::string OptionSpec::range_text() const {
  auto bound = [&](double b) {
    if (std::isinf(b)) return std::string(b > 0 ? "inf" : "-inf");
    return kind == OptionKind::kInteger ? fmt::format("{:.0f}", b) : fmt::format("{}", b);
  };
  return (min_open || std::isinf(min) ? "(" : "[") + bound(min) + ", " + bound(max) + (max_open || std::isinf(max) ? ")" : "]");
}

std::string OptionSpec::choices_text() const {
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : " | ") + c;
  return list;
}

std::string json_pointer_of(const std::string& dotted_name) { return "/" + with(dotted_name, '.', '/'); }

std::string OptionSpec::cli_flag() const { return "--" + (flag.empty() ? with(with(name, '_', '-'), '.', '-') : flag); }

std::string OptionSpec::python_keyword() const { return keyword.empty() ? with(name, '.', '_') : keyword; }

std::string OptionSpec::python_type() const {
  switch (kind) {
    case OptionKind::kBool: return "bool";
    case OptionKind::kInteger: return "int";
    case OptionKind::kNumber: return "float";
    default: return "str";
  }
}

nlohmann::json OptionSpec::checked(const nlohmann::json& value, const std::string& where) const {
  auto fail = [&](const std::string& expected) {
    throw std::invalid_argument((where.empty() ? "" : where + ": ") + name + ": expected " + expected + ", got " + value.dump().substr(0, 40));
  };
  const bool bounded = std::isfinite(min) || std::isfinite(max);
  switch (kind) {
    case OptionKind::kBool:
      if (!value.is_boolean()) fail("true or false");
      return value;
    case OptionKind::kInteger: {
      // Compared as long double: int64 and uint64 limits are exact there, unlike in double.
      if (!value.is_number_integer()) fail(bounded ? "an integer in " + range_text() : "an integer");
      const long double v = value.is_number_unsigned() ? static_cast<long double>(value.get<uint64_t>()) : static_cast<long double>(value.get<int64_t>());
      const long double lo = static_cast<long double>(min), hi = static_cast<long double>(max);
      if (v < lo || v > hi || (min_open && v == lo) || (max_open && v == hi)) fail("an integer in " + range_text());
      return value;
    }
    case OptionKind::kNumber: {
      if (!value.is_number()) fail("a number");
      const double v = value.get<double>();
      if (!std::isfinite(v)) fail("a finite number");
      if (v < min || v > max || (min_open && v == min) || (max_open && v == max)) fail("a number in " + range_text());
      return v;
    }
    case OptionKind::kString:
      if (!value.is_string()) fail("a string");
      return value;
    case OptionKind::kChoice:
      if (value.is_string())
        for (const auto& c : choices)
          if (c == value.get<std::string>()) return value;
      fail(choices_text());
  }
  return value;
}

nlohmann::json OptionSpec::parse(const std::string& text, const std::string& where) const {
  auto fail = [&](const std::string& expected) {
    throw std::invalid_argument((where.empty() ? "" : where + ": ") + name + ": expected " + expected + ", got '" + text + "'");
  };
  switch (kind) {
    case OptionKind::kBool:
      if (text == "true" || text == "1") return checked(true, where);
      if (text == "false" || text == "0") return checked(false, where);
      fail("true or false");
      return {};
    case OptionKind::kInteger:
    case OptionKind::kNumber: {
      nlohmann::json value;
      size_t used = 0;
      try {  // stoll/stoull/stod throw std::invalid_argument or std::out_of_range
        if (kind == OptionKind::kNumber) value = std::stod(text, &used);
        else if (!text.empty() && text[0] == '-') value = std::stoll(text, &used);
        else value = std::stoull(text, &used);
      } catch (const std::logic_error&) {
        used = 0;
      }
      if (used == 0 || used != text.size()) fail(kind == OptionKind::kInteger ? "an integer" : "a number");
      return checked(value, where);
    }
    default: return checked(text, where);
  }
}

std::string python_literal(const nlohmann::json& value) {
  if (value.is_boolean()) return value.get<bool>() ? "True" : "False";
  if (value.is_number_integer()) return value.dump();
  if (value.is_number()) return python_float(value.get<double>());
  if (value.is_string()) return "\"" + value.get<std::string>() + "\"";
  return "None";
}

}  // namespace motionspace
