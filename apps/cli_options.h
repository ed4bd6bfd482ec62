#pragma once
// The CLI's flags of an option set, made from its table (motionspace/option_table.h): one flag
// per field, named, typed, ranged and explained there, its default shown from the value the
// command starts with.
#include <CLI/CLI.hpp>

#include <set>
#include <string>

#include "motionspace/option_table.h"

namespace motionspace {

/// The flag of a field: a boolean's flag switches it away from the value the command starts with
/// (the table's own flag when that is the table's default, "--name" or "--no-name" otherwise).
inline std::string flag_of(const OptionSpec& spec, const nlohmann::json& current, const nlohmann::json& table_default) {
  if (spec.kind != OptionKind::kBool || current == table_default) return spec.cli_flag();
  OptionSpec plain = spec;
  plain.flag.clear();
  std::string flag = plain.cli_flag();
  return current.get<bool>() ? "--no-" + flag.substr(2) : flag;
}

/// "--name" as "--PREFIXname" ("--no-name" as "--no-PREFIXname"), for a set whose flags share a
/// command with another set's.
inline std::string with_prefix(const std::string& flag, const std::string& prefix) {
  if (prefix.empty()) return flag;
  const bool negated = flag.rfind("--no-", 0) == 0;
  return negated ? "--no-" + prefix + flag.substr(5) : "--" + prefix + flag.substr(2);
}

/// Adds a flag for every field of `table` except those in `skip`, each flag's name after `prefix`; each value given, checked by
/// the table (an error names the flag), goes to `sink(field, value)`. `shown` gives the defaults
/// the help shows and the direction of boolean flags.
template <class Options, class Sink>
void add_table_flags_to(CLI::App* command, const OptionTable<Options>& table, const Options& shown, Sink sink, const std::set<std::string>& skip,
                        const std::string& prefix = "") {
  const Options defaults{};
  for (const auto& field : table.fields()) {
    if (skip.count(field.spec.name)) continue;
    const nlohmann::json current = field.get(shown);
    const std::string flag = with_prefix(flag_of(field.spec, current, field.get(defaults)), prefix);
    if (field.spec.kind == OptionKind::kBool) {
      const bool value = !current.get<bool>();
      command->add_flag_callback(flag, [sink, &field, value] { sink(field, nlohmann::json(value)); },
                                 field.spec.help + (value ? "" : " (on unless this flag is given)"));
      continue;
    }
    std::string help = field.spec.help;
    if (field.spec.kind == OptionKind::kChoice) {
      help += " (" + field.spec.choices_text() + ")";
    } else if (field.spec.kind == OptionKind::kNumber && (std::isfinite(field.spec.min) || std::isfinite(field.spec.max))) {
      help += ", in " + field.spec.range_text();
    }
    command
        ->add_option_function<std::string>(
            flag,
            [sink, &field, flag](const std::string& text) {
              try {
                sink(field, field.spec.parse(text, ""));
              } catch (const std::invalid_argument& e) {  // "name: expected …" → "--flag: expected …"
                const std::string what = e.what();
                throw CLI::ValidationError(flag + what.substr(field.spec.name.size()));
              }
            },
            help)
        ->type_name(field.spec.kind == OptionKind::kInteger ? "INT" : field.spec.kind == OptionKind::kNumber ? "FLOAT" : "TEXT")
        ->default_str(current.is_string() ? current.get<std::string>() : current.dump());
  }
}

/// Flags that write into `options` (which must outlive the app), its values at the time shown as
/// defaults; `prefix` as in `add_table_flags_to`.
template <class Options>
void add_table_flags(CLI::App* command, const OptionTable<Options>& table, Options& options, const std::set<std::string>& skip = {},
                     const std::string& prefix = "") {
  add_table_flags_to(command, table, options, [&options](const auto& field, const nlohmann::json& v) { field.set(options, v); }, skip, prefix);
}

/// Flags that collect the values given into `overrides` (JSON keys as the table's, nested at the
/// dots), to be read over a configuration loaded later with `OptionTable::read_json`.
template <class Options>
void add_table_overrides(CLI::App* command, const OptionTable<Options>& table, nlohmann::json& overrides, const std::set<std::string>& skip = {}) {
  static const Options defaults{};
  add_table_flags_to(
      command, table, defaults,
      [&overrides](const auto& field, const nlohmann::json& v) {
        overrides[nlohmann::json::json_pointer(json_pointer_of(field.spec.name))] = v;
      },
      skip);
}

}  // namespace motionspace
