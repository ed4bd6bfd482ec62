#pragma once
// Helpers shared by the tests.
#include <torch/types.h>

#include <filesystem>
#include <cstdlib>
#include <random>
#include <vector>
#include <string>

#include "motionspace/body/body_model.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/model/cvae.h"

namespace motionspace::test {

/// A fresh, empty temporary folder per call, removed when the test program ends (set
/// MOTIONSPACE_KEEP_TEST_DIRS to keep them for inspection).
inline std::string temp_dir(const std::string& name) {
  struct Cleanup {
    std::vector<std::filesystem::path> dirs;
    ~Cleanup() {
      if (std::getenv("MOTIONSPACE_KEEP_TEST_DIRS")) return;
      std::error_code ec;
      for (const auto& d : dirs) std::filesystem::remove_all(d, ec);
    }
  };
  static Cleanup cleanup;
  static std::mt19937_64 rng(std::random_device{}());
  auto p = std::filesystem::temp_directory_path() / ("motionspace-test-" + name + "-" + std::to_string(rng()));
  std::filesystem::create_directories(p);
  cleanup.dirs.push_back(p);
  return p.string();
}

/// The linear conditional autoencoder the residual model starts from (`MotionStats::from_data`),
/// fitted to `data` in eval mode: a motion space in seconds, without training.
inline Cvae linear_motion_space(const AnchoredDataset& data, int64_t latent_dim = 32, int64_t beta_dim = 8) {
  CvaeOptions o;
  o.latent_dim(latent_dim).beta_dim(beta_dim).hidden(32).num_anchors(data.theta.size(1));
  Cvae model(o);
  model->set_stats(MotionStats::from_data(data.theta, data.gamma, data.tau, latent_dim, data.betas.narrow(1, 0, beta_dim)));
  model->eval();
  return model;
}

/// The procedural body, built once for the whole test run.
inline BodyModel& procedural_body() {
  static BodyModel body(load_body_data("procedural"));
  return body;
}

/// A folder of the shared data: `$MOTIONSPACE_SHARED_DATA/<name>`, else `shared/data/<name>` next
/// to the repository or next to any folder above it (a clone may sit deeper than `../`); empty
/// when absent, so tests can GTEST_SKIP with a message.
inline std::string shared_data(const std::string& name) {
  namespace fs = std::filesystem;
  std::vector<fs::path> roots;
  if (const char* env = std::getenv("MOTIONSPACE_SHARED_DATA")) roots.emplace_back(env);
  for (fs::path p = fs::absolute(MOTIONSPACE_SOURCE_DIR); !p.empty(); p = p.parent_path()) {
    roots.push_back(p.parent_path() / "shared" / "data");
    if (p == p.parent_path()) break;
  }
  for (const auto& r : roots)
    if (fs::is_directory(r / name)) return (r / name).string();
  return "";
}

/// Generalised winding number (Van Oosterom–Strackee solid angles) of points w.r.t. a triangle
/// mesh: 1 inside a closed surface, 0 outside.
/// @param[in] points [P,3] @param[in] v [V,3] @param[in] f [F,3] @return [P]
inline torch::Tensor winding_number(const torch::Tensor& points, const torch::Tensor& v, const torch::Tensor& f) {
  auto vd = v.to(torch::kDouble);
  auto a = vd.index_select(0, f.select(1, 0)).unsqueeze(0) - points.to(torch::kDouble).unsqueeze(1);  // [P,F,3]
  auto b = vd.index_select(0, f.select(1, 1)).unsqueeze(0) - points.to(torch::kDouble).unsqueeze(1);
  auto c = vd.index_select(0, f.select(1, 2)).unsqueeze(0) - points.to(torch::kDouble).unsqueeze(1);
  auto la = a.norm(2, -1), lb = b.norm(2, -1), lc = c.norm(2, -1);
  auto det = (a * torch::cross(b, c, -1)).sum(-1);
  auto den = la * lb * lc + (a * b).sum(-1) * lc + (b * c).sum(-1) * la + (c * a).sum(-1) * lb;
  return (2.0 * torch::atan2(det, den)).sum(1) / (4.0 * 3.14159265358979323846);
}

/// Maximum absolute difference.
inline double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.to(torch::kDouble) - b.to(torch::kDouble)).abs().max().item<double>();
}

}  // namespace motionspace::test
