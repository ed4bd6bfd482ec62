#pragma once
/// @file shared_data.h
/// Where the benchmarks find the shared data sets (MPFB2, Bandai): $MOTIONSPACE_SHARED_DATA, or
/// shared/data next to the working directory or a folder above it, as the tests look.
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

namespace motionspace::bench {

/// The folder `name` of the shared data (e.g. "mpfb2"); empty when absent.
inline std::filesystem::path shared_data_folder(const std::string& name) {
  namespace fs = std::filesystem;
  std::vector<fs::path> roots;
  if (const char* env = std::getenv("MOTIONSPACE_SHARED_DATA")) roots.emplace_back(env);
  for (fs::path p = fs::current_path(); !p.empty(); p = p.parent_path()) {
    roots.push_back(p / "shared" / "data");
    if (p == p.parent_path()) break;
  }
  for (const auto& r : roots)
    if (fs::is_directory(r / name)) return r / name;
  return {};
}

}  // namespace motionspace::bench
