// Every input with which a fuzz target (tests/fuzz/) once crashed, hung or ran out of memory is
// kept in tests/fuzz/regressions/TARGET/; each must now be refused with a ParseError.
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <map>

#include "motionspace/io/atomic_file.h"
#include "motionspace/io/mesh_io.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/io/point_cloud.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;

TEST(FuzzRegressions, EveryInputThatOnceCrashedIsAParseErrorNow) {
  const std::map<std::string, std::function<void(const std::string&)>> loaders = {
      {"npy",
       [](const std::string& p) {  // decoded, then read as a numeric array (as the fuzz target does)
         (void)NpzFile::from_arrays(p, {{"x", decode_npy(read_file(p), p, "x")}}).tensor("x");
       }},
      {"npz",
       [](const std::string& p) {
         const auto f = NpzFile::load(p);
         for (const auto& k : f.keys()) (void)f.tensor(k);
       }},
      {"ply", [](const std::string& p) { (void)read_mesh(p); }},
  };
  const fs::path root = fs::path(MOTIONSPACE_SOURCE_DIR) / "tests/fuzz/regressions";
  int found = 0;
  for (const auto& target : fs::directory_iterator(root)) {
    const std::string name = target.path().filename().string();
    ASSERT_TRUE(loaders.count(name)) << "no loader for regression folder " << name;
    for (const auto& input : fs::directory_iterator(target.path())) {
      ++found;
      EXPECT_THROW(loaders.at(name)(input.path().string()), ParseError) << input.path();
    }
  }
  EXPECT_GE(found, 4);
}

}  // namespace
}  // namespace motionspace
