// The library's areas in their layer order (docs/architecture.md): a file may include its own
// area and the areas below it, never one above. The order lives here once; the picture in the docs
// draws it.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

/// Bottom to top. "base" is the top-level headers (callback, runtime, process, config) and
/// src/process, which every area may use.
const std::vector<std::string> kLayers = {"base", "io", "geometry", "body", "motion", "data", "model", "train", "analysis", "complete"};

int layer_of(const std::string& area) {
  for (size_t i = 0; i < kLayers.size(); ++i)
    if (kLayers[i] == area) return static_cast<int>(i);
  return -1;
}

/// The area a library file belongs to: the folder below include/motionspace/ or src/, "base"
/// for files directly there and for src/process.
std::string area_of(const fs::path& relative) {
  if (std::distance(relative.begin(), relative.end()) < 2) return "base";
  const std::string area = relative.begin()->string();
  return area == "process" ? "base" : area;
}

struct Violation {
  std::string file, line;
};

/// Every include of a motionspace header that climbs the layer order, and every file in an area
/// the order does not name, under `root`'s include/motionspace and src.
std::vector<Violation> climbing_includes(const fs::path& root) {
  static const std::regex kInclude(R"(^\s*#\s*include\s*"motionspace/(?:([a-z_]+)/)?[^"]+")");
  std::vector<Violation> found;
  for (const fs::path& top : {root / "include" / "motionspace", root / "src"}) {
    if (!fs::exists(top)) continue;
    for (const auto& entry : fs::recursive_directory_iterator(top)) {
      if (!entry.is_regular_file()) continue;
      const auto ext = entry.path().extension();
      if (ext != ".h" && ext != ".cpp") continue;
      const std::string file = fs::relative(entry.path(), root).string();
      const std::string own = area_of(fs::relative(entry.path(), top));
      if (layer_of(own) < 0) {
        found.push_back({file, "area '" + own + "' has no place in the layer order"});
        continue;
      }
      std::ifstream in(entry.path());
      std::string line;
      std::smatch m;
      while (std::getline(in, line)) {
        if (!std::regex_search(line, m, kInclude)) continue;
        const std::string used = m[1].matched ? m[1].str() : "base";
        if (layer_of(used) > layer_of(own) || layer_of(used) < 0) found.push_back({file, line});
      }
    }
  }
  return found;
}

std::string describe(const std::vector<Violation>& violations) {
  std::string s;
  for (const auto& v : violations) s += "  " + v.file + ": " + v.line + "\n";
  return s;
}

void write(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << text;
}

}  // namespace

TEST(Architecture, NoIncludeClimbsTheLayerOrder) {
  const auto violations = climbing_includes(MOTIONSPACE_SOURCE_DIR);
  EXPECT_TRUE(violations.empty()) << "includes that climb the layer order base < io < geometry < body < motion < data < model < "
                                     "train < analysis < complete (docs/architecture.md):\n"
                                  << describe(violations);
}

TEST(Architecture, TheCheckFindsAClimbingIncludeAndAnUnplacedArea) {
  const fs::path root = fs::temp_directory_path() / "motionspace_layers_test";
  fs::remove_all(root);
  write(root / "src/body/skin.cpp", "#include \"motionspace/body/skin.h\"\n#include \"motionspace/geometry/rotation.h\"\n");
  write(root / "include/motionspace/body/skin.h", "#pragma once\n#include \"motionspace/runtime.h\"\n");
  EXPECT_TRUE(climbing_includes(root).empty()) << describe(climbing_includes(root));

  write(root / "include/motionspace/io/npz.h", "#pragma once\n  #include \"motionspace/model/cvae.h\"  // climbs\n");
  write(root / "src/extras/thing.cpp", "#include \"motionspace/io/npz.h\"\n");
  const auto violations = climbing_includes(root);
  ASSERT_EQ(violations.size(), 2u) << describe(violations);
  const std::string text = describe(violations);
  EXPECT_NE(text.find("include/motionspace/io/npz.h:   #include \"motionspace/model/cvae.h\""), std::string::npos) << text;
  EXPECT_NE(text.find("src/extras/thing.cpp: area 'extras'"), std::string::npos) << text;
  fs::remove_all(root);
}
