// Every field of an option set reaches each surface from its one table (option_table.h): the JSON
// writer, the CLI's flags (with the same default), and the Python stub's signature.
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <memory>
#include <regex>
#include <sstream>
#include <string>

#include "motionspace/complete/completion.h"
#include "motionspace/analysis/generation_study.h"
#include "motionspace/analysis/morphology_study.h"
#include "motionspace/analysis/structure_study.h"
#include "motionspace/complete/sequence_completion.h"
#include "motionspace/model/latent_sequence.h"
#include "motionspace/train/trainer.h"

using namespace motionspace;

namespace {

std::string command_output(const std::string& command) {
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(::popen((command + " 2>&1").c_str(), "r"), ::pclose);
  std::string out;
  std::array<char, 4096> buffer{};
  while (pipe && std::fgets(buffer.data(), buffer.size(), pipe.get())) out += buffer.data();
  return out;
}

std::string escaped(const std::string& text) { return std::regex_replace(text, std::regex(R"([.^$|()\[\]{}*+?\\])"), R"(\$&)"); }

/// A field's flag after `prefix` ("--no-fit-betas" → "--no-sequence-fit-betas").
std::string prefixed_flag(const OptionSpec& spec, const std::string& prefix) {
  const std::string flag = spec.cli_flag();
  if (prefix.empty()) return flag;
  return flag.rfind("--no-", 0) == 0 ? "--no-" + prefix + flag.substr(5) : "--" + prefix + flag.substr(2);
}

/// Each field has its flag in `help` (named after `prefix`), and a valued flag shows the table's default.
template <class Options>
void expect_flags_with_defaults(const OptionTable<Options>& table, const std::string& help, const std::set<std::string>& skip,
                                const std::string& prefix = "") {
  const Options defaults{};
  for (const auto& f : table.fields()) {
    if (skip.count(f.spec.name)) continue;
    const nlohmann::json value = f.get(defaults);
    const std::string flag = prefixed_flag(f.spec, prefix);
    if (f.spec.kind == OptionKind::kBool) {
      EXPECT_TRUE(std::regex_search(help, std::regex(R"((^|\s))" + escaped(flag) + R"((?=[\s{,]|$))"))) << f.spec.name << ": no " << flag << " in\n" << help;
      continue;
    }
    const std::string shown = value.is_string() ? value.get<std::string>() : value.dump();
    EXPECT_TRUE(std::regex_search(help, std::regex(R"((^|\s))" + escaped(flag) + R"( [A-Z]+=)" + escaped(shown) + R"(\s)")))
        << f.spec.name << ": no '" << flag << " TYPE=" << shown << "' in\n"
        << help;
  }
}

/// The stub with every parameter list on one line.
std::string flat_stub() {
  std::ifstream in(std::string(MOTIONSPACE_SOURCE_DIR) + "/python/motionspace/__init__.pyi");
  std::stringstream s;
  s << in.rdbuf();
  return std::regex_replace(s.str(), std::regex(R"(,\s*\n\s*)"), ", ");
}


}  // namespace

TEST(OptionSurfaces, TrainConfigJsonAndFlagsCarryEveryFieldWithItsDefault) {
  const TrainConfig defaults;
  const auto j = defaults.to_json();
  for (const auto& f : TrainConfig::table().fields()) {
    const nlohmann::json::json_pointer pointer(json_pointer_of(f.spec.name));
    ASSERT_TRUE(j.contains(pointer)) << f.spec.name;
    EXPECT_EQ(j.at(pointer), f.get(defaults)) << f.spec.name;
  }
  // What the JSON holds reads back to the same set, and every flag is there with that default.
  EXPECT_EQ(TrainConfig::from_json(j).to_json(), j);
  expect_flags_with_defaults(TrainConfig::table(), command_output(std::string(MOTIONSPACE_CLI_PATH) + " train --help"), {"body"});
}

TEST(OptionSurfaces, CompletionFlagsAndPythonStubCarryEveryFieldWithItsDefault) {
  expect_flags_with_defaults(CompletionOptions::table(), command_output(std::string(MOTIONSPACE_CLI_PATH) + " complete --help"), {});
  // bench completion shares them, its own --seed apart.
  const std::string bench = command_output(std::string(MOTIONSPACE_CLI_PATH) + " bench completion --help");
  for (const auto& f : CompletionOptions::table().fields())
    if (f.spec.kind != OptionKind::kBool) {
      EXPECT_NE(bench.find(f.spec.cli_flag() + " "), std::string::npos) << f.spec.name;
    }
  // The stub's signature of MotionSpace.complete holds the keywords with the same defaults, in order.
  EXPECT_NE(flat_stub().find(CompletionOptions::table().python_parameters()), std::string::npos)
      << "python/motionspace/__init__.pyi: MotionSpace.complete should hold\n  " << CompletionOptions::table().python_parameters()
      << "\n(motionspace._motionspace.option_stub('completion') prints it)";
}

TEST(OptionSurfaces, SequenceCompletionFlagsAndPythonStubCarryEveryFieldWithItsDefault) {
  const auto& table = SequenceCompletionOptions::table();
  expect_flags_with_defaults(table, command_output(std::string(MOTIONSPACE_CLI_PATH) + " eval sequence-completion --help"), {});
  expect_flags_with_defaults(table, command_output(std::string(MOTIONSPACE_CLI_PATH) + " complete --help"), {}, "sequence-");
  EXPECT_NE(flat_stub().find(table.python_parameters()), std::string::npos)
      << "python/motionspace/__init__.pyi: MotionSpace.complete_sequence should hold\n  " << table.python_parameters()
      << "\n(motionspace._motionspace.option_stub('sequence_completion') prints it)";
  // The defaults are the set's own: the cut's threshold 1.2, each cycle's 100 evaluations.
  const SequenceCompletionOptions defaults;
  EXPECT_EQ(table.find("threshold")->get(defaults), 1.2);
  EXPECT_EQ(table.find("cycle_iterations")->get(defaults), 100);
  SequenceCompletionOptions o;
  EXPECT_THROW(table.read_json({{"blend", -0.1}}, o, "t"), std::invalid_argument);
  table.read_json({{"blend", 0.2}, {"frame_iterations", 7}}, o, "t");
  EXPECT_EQ(o.decoding.blend_seconds, 0.2);
  EXPECT_EQ(o.frame_fit.iterations, 7);
}

/// `motionspace ARGS --help`.
std::string help_of(const std::string& args) { return command_output(std::string(MOTIONSPACE_CLI_PATH) + " " + args + " --help"); }

TEST(OptionSurfaces, AnalysisAndSequenceFlagsCarryEveryFieldWithItsDefault) {
  expect_flags_with_defaults(StructureStudyOptions::table(), help_of("eval structure"), {});
  expect_flags_with_defaults(StructureStudyOptions::table(), help_of("report"), {}, "structure-");
  for (const char* command : {"eval generation", "eval plausibility", "report"}) {
    SCOPED_TRACE(command);
    expect_flags_with_defaults(GenerationStudyOptions::table(), help_of(command), {});
  }
  // An empty default shows no value: the selector of z*'s motion is checked for its flag alone.
  expect_flags_with_defaults(MorphologyStudyOptions::table(), help_of("eval morphology"), {"motion"});
  EXPECT_NE(help_of("eval morphology").find("--motion"), std::string::npos);
  for (const char* command : {"encode-sequence", "eval sequence"}) {
    SCOPED_TRACE(command);
    expect_flags_with_defaults(SequenceEncodingOptions::table(), help_of(command), {});
  }
  for (const char* command : {"decode-sequence", "generate", "eval sequence"}) {
    SCOPED_TRACE(command);
    expect_flags_with_defaults(SequenceDecodingOptions::table(), help_of(command), {});
  }
  expect_flags_with_defaults(SequenceGenerationOptions::table(), help_of("generate"), {});
}

TEST(OptionSurfaces, TrainConfigReachesThePythonStub) {
  EXPECT_NE(flat_stub().find(TrainConfig::table().python_parameters()), std::string::npos)
      << "python/motionspace/__init__.pyi: train should hold\n  " << TrainConfig::table().python_parameters()
      << "\n(motionspace._motionspace.option_stub('train') prints it)";
}

TEST(OptionSurfaces, ValuesAreCheckedAgainstTheTable) {
  TrainConfig c;
  EXPECT_THROW(TrainConfig::table().read_json({{"batch_size", 0}}, c, "t"), std::invalid_argument);
  EXPECT_THROW(TrainConfig::table().read_json({{"gradnorm", {{"beta", 1}}}}, c, "t"), std::invalid_argument);
  EXPECT_THROW(TrainConfig::table().read_json({{"lr", "fast"}}, c, "t"), std::invalid_argument);
  EXPECT_THROW(TrainConfig::table().read_json({{"model", {{"architecture", "rnn"}}}}, c, "t"), std::invalid_argument);
  try {
    TrainConfig::table().read_json({{"lr_final_fraction", 0.0}}, c, "train config");
    FAIL() << "lr_final_fraction 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "train config: lr_final_fraction: expected a number in (0, 1], got 0.0");
  }
  TrainConfig::table().read_json({{"gradnorm", {{"alpha", 2}}}, {"seed", 7}, {"model", {{"hidden", 64}}}}, c, "t");
  EXPECT_EQ(c.gradnorm.alpha, 2.0);
  EXPECT_EQ(c.seed, 7u);
  EXPECT_EQ(c.model.hidden(), 64);
  const auto* iterations = CompletionOptions::table().find("iterations");
  ASSERT_NE(iterations, nullptr);
  EXPECT_THROW(iterations->spec.parse("12x", "--iterations"), std::invalid_argument);
  EXPECT_THROW(iterations->spec.parse("0", "--iterations"), std::invalid_argument);
  EXPECT_EQ(iterations->spec.parse("12", "--iterations"), 12);
  EXPECT_EQ(python_literal(1e-4), "0.0001");
  EXPECT_EQ(python_literal(1.0), "1.0");
  EXPECT_EQ(python_literal(true), "True");
}
