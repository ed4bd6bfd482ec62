#pragma once
// Helpers shared by the tests.
#include <torch/types.h>

#include <filesystem>
#include <random>
#include <string>

#include "motionspace/body/body_model.h"
#include "motionspace/body/body_spec.h"

namespace motionspace::test {

/// A fresh, empty temporary folder per call.
inline std::string temp_dir(const std::string& name) {
  static std::mt19937_64 rng(std::random_device{}());
  auto p = std::filesystem::temp_directory_path() / ("motionspace-test-" + name + "-" + std::to_string(rng()));
  std::filesystem::create_directories(p);
  return p.string();
}

/// The procedural body, built once for the whole test run.
inline BodyModel& procedural_body() {
  static BodyModel body(load_body_data("procedural"));
  return body;
}

/// Maximum absolute difference.
inline double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.to(torch::kDouble) - b.to(torch::kDouble)).abs().max().item<double>();
}

}  // namespace motionspace::test
