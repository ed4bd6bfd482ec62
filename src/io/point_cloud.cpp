#include "motionspace/io/point_cloud.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "motionspace/io/atomic_file.h"
#include "motionspace/io/mesh_io.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {

namespace fs = std::filesystem;

std::string lower_extension(const std::string& path) {
  auto e = fs::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

bool is_scan_file(const fs::path& p) {
  const auto e = lower_extension(p.string());
  return e == ".ply" || e == ".obj" || e == ".xyz" || e == ".txt" || e == ".pts" || e == ".npz";
}

/// Numbers of each non-empty, non-comment line (commas count as spaces). With `header`, a first
/// line that does not start with a number is skipped (a CSV header).
std::vector<std::pair<int, std::vector<double>>> number_lines(const std::string& path, bool header = false) {
  std::istringstream in(read_file(path));
  std::vector<std::pair<int, std::vector<double>>> out;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::replace(line.begin(), line.end(), ',', ' ');
    if (header && out.empty()) {
      const auto first = line.find_first_not_of(" \t\r");
      if (first != std::string::npos && std::isalpha(static_cast<unsigned char>(line[first]))) {
        header = false;
        continue;
      }
    }
    std::istringstream ls(line);
    std::vector<double> v;
    std::string tok;
    while (ls >> tok) {
      char* end = nullptr;
      const double x = std::strtod(tok.c_str(), &end);
      if (end == tok.c_str() || *end != '\0') throw ParseError(path, "line " + std::to_string(lineno), "expected a number, got '" + tok + "'");
      v.push_back(x);
    }
    if (!v.empty()) out.emplace_back(lineno, std::move(v));
  }
  return out;
}

void require_finite_points(const torch::Tensor& p, const std::string& path, const std::string& where) {
  if (p.numel() > 0 && !torch::isfinite(p).all().item<bool>()) throw ParseError(path, where, "points must be finite (got NaN or Inf)");
}

}  // namespace

torch::Tensor load_point_cloud(const std::string& path) {
  if (!fs::exists(path)) throw ParseError(path, "", "no such file");
  const auto ext = lower_extension(path);
  torch::Tensor p;
  if (ext == ".ply" || ext == ".obj") {
    p = read_mesh(path).vertices.to(torch::kFloat);
    if (p.numel() == 0) p = torch::zeros({0, 3});
    require_finite_points(p, path, ext == ".ply" ? "element vertex" : "v");
  } else if (ext == ".npz") {
    p = NpzFile::load(path).tensor("points", torch::kFloat, {-1, 3});
  } else if (ext == ".xyz" || ext == ".txt" || ext == ".pts") {
    std::vector<float> v;
    for (const auto& [lineno, nums] : number_lines(path)) {
      if (nums.size() < 3) throw ParseError(path, "line " + std::to_string(lineno), "expected x y z, got " + std::to_string(nums.size()) + " numbers");
      for (int k = 0; k < 3; ++k) {
        if (!std::isfinite(nums[static_cast<size_t>(k)])) throw ParseError(path, "line " + std::to_string(lineno), "points must be finite (got NaN or Inf)");
        v.push_back(static_cast<float>(nums[static_cast<size_t>(k)]));
      }
    }
    p = torch::tensor(v, torch::kFloat).view({-1, 3});
  } else {
    throw ParseError(path, "", "unknown scan format '" + ext + "' (expected .ply, .obj, .xyz, .txt, .pts or .npz)");
  }
  return p.contiguous();
}

namespace {

/// T frames of unlabelled points from AMASS-style `markers [T,K,3]` (NaN: not seen), appended to `seq`.
void append_unlabelled_markers(const NpzFile& f, const std::string& path, ScanSequence& seq) {
  auto raw = f.tensor("markers").to(torch::kFloat);
  require_shape(raw, {-1, -1, 3}, path, "markers");
  if (torch::isinf(raw).any().item<bool>()) throw ParseError(path, "markers", "Inf is not a position (NaN marks a missing marker)");
  auto seen = torch::isfinite(raw).all(2);  // [T,K]
  for (int64_t t = 0; t < raw.size(0); ++t) seq.scans.push_back(raw[t].index({seen[t]}).contiguous());
  if (!f.has("mocap_framerate")) return;
  const double fps = f.scalar("mocap_framerate");
  if (!(fps > 0)) throw ParseError(path, "mocap_framerate", "expected a positive frame rate, got " + std::to_string(fps));
  if (!seq.times.empty() || seq.scans.size() != static_cast<size_t>(raw.size(0)))
    throw ParseError(path, "mocap_framerate", "a file with a frame rate must be the only scan input");
  for (int64_t t = 0; t < raw.size(0); ++t) seq.times.push_back(static_cast<double>(t) / fps);
}

}  // namespace

ScanSequence load_scans(const std::vector<std::string>& paths) {
  ScanSequence seq;
  auto& out = seq.scans;
  for (const auto& path : paths) {
    if (fs::is_directory(path)) {
      std::vector<fs::path> files;
      for (const auto& e : fs::directory_iterator(path))
        if (e.is_regular_file() && is_scan_file(e.path())) files.push_back(e.path());
      std::sort(files.begin(), files.end());
      if (files.empty()) throw ParseError(path, "", "the folder holds no scan (.ply, .obj, .xyz, .txt, .pts, .npz)");
      for (const auto& f : files) out.push_back(load_point_cloud(f.string()));
      continue;
    }
    if (lower_extension(path) == ".npz" && fs::exists(path)) {
      auto f = NpzFile::load(path);
      if (f.has("offsets")) {
        auto pts = f.tensor("points", torch::kFloat, {-1, 3});
        auto off = f.tensor("offsets", torch::kLong, {-1});
        const int64_t T = off.size(0) - 1;
        if (T < 1 || off[0].item<int64_t>() != 0 || off[-1].item<int64_t>() != pts.size(0) || (off.diff() < 0).any().item<bool>())
          throw ParseError(path, "offsets", "expected [T+1] non-decreasing offsets from 0 to " + std::to_string(pts.size(0)));
        for (int64_t t = 0; t < T; ++t) out.push_back(pts.narrow(0, off[t].item<int64_t>(), off[t + 1].item<int64_t>() - off[t].item<int64_t>()).contiguous());
        continue;
      }
      if (f.has("markers") && !f.has("vids")) {
        append_unlabelled_markers(f, path, seq);
        continue;
      }
    }
    out.push_back(load_point_cloud(path));
  }
  if (out.empty()) throw ParseError("", "--scans", "no scans given");
  if (!seq.times.empty() && seq.times.size() != out.size()) throw ParseError("", "--scans", "a file with a frame rate must be the only scan input");
  return seq;
}

void save_point_cloud(const std::string& path, const torch::Tensor& points) {
  TORCH_CHECK(points.dim() == 2 && points.size(1) == 3, "save_point_cloud: expected points [P,3], got ", points.sizes());
  write_mesh(path, points, torch::zeros({0, 3}, torch::kLong));
}

/// Frames a marker CSV may index (about 2.3 hours at 120 fps): a larger index is corrupt input,
/// not a reason to allocate.
constexpr double kMaxMarkerFrames = 1e6;

Markers load_markers(const std::string& path, int64_t num_vertices) {
  if (!fs::exists(path)) throw ParseError(path, "", "no such file");
  Markers m;
  if (lower_extension(path) == ".npz") {
    auto f = NpzFile::load(path);
    if (!f.has("markers")) throw ParseError(path, "markers", "missing key (expected markers [T,K,3] and vids [K])");
    auto raw = f.tensor("markers").to(torch::kFloat);
    require_shape(raw, {-1, -1, 3}, path, "markers");
    if (torch::isinf(raw).any().item<bool>()) throw ParseError(path, "markers", "Inf is not a position (NaN marks a missing marker)");
    m.vertex_ids = f.tensor("vids", torch::kLong, {raw.size(1)});
    m.observed = torch::isfinite(raw).all(2);
    m.positions = torch::nan_to_num(raw, 0.0);
  } else {
    const auto rows = number_lines(path, true);
    std::map<std::pair<int64_t, int64_t>, std::array<float, 3>> obs;
    std::vector<int64_t> vids;
    int64_t T = 0;
    for (const auto& [lineno, v] : rows) {
      if (v.size() != 5) throw ParseError(path, "line " + std::to_string(lineno), "expected frame,vertex,x,y,z, got " + std::to_string(v.size()) + " numbers");
      if (v[0] < 0 || v[0] != std::floor(v[0]) || v[1] < 0 || v[1] != std::floor(v[1]))
        throw ParseError(path, "line " + std::to_string(lineno), "frame and vertex must be non-negative integers");
      // Bounds before the casts: a frame index sizes the [T,K,3] array.
      if (v[0] >= kMaxMarkerFrames)
        throw ParseError(path, "line " + std::to_string(lineno), fmt::format("frame {} is beyond the {} frames a marker file may hold", v[0], kMaxMarkerFrames));
      if (v[1] >= static_cast<double>(num_vertices > 0 ? num_vertices : std::numeric_limits<int32_t>::max()))
        throw ParseError(path, "line " + std::to_string(lineno),
                         fmt::format("vertex {} is outside [0, {}) (the body's vertices)", v[1], num_vertices > 0 ? num_vertices : std::numeric_limits<int32_t>::max()));
      for (int k = 2; k < 5; ++k)
        if (!std::isfinite(v[static_cast<size_t>(k)])) throw ParseError(path, "line " + std::to_string(lineno), "positions must be finite");
      const int64_t t = static_cast<int64_t>(v[0]), vid = static_cast<int64_t>(v[1]);
      if (std::find(vids.begin(), vids.end(), vid) == vids.end()) vids.push_back(vid);
      obs[{t, vid}] = {static_cast<float>(v[2]), static_cast<float>(v[3]), static_cast<float>(v[4])};
      T = std::max(T, t + 1);
    }
    if (vids.empty()) throw ParseError(path, "", "no marker rows (expected a header frame,vertex,x,y,z and one row per observation)");
    const int64_t K = static_cast<int64_t>(vids.size());
    m.positions = torch::zeros({T, K, 3});
    m.observed = torch::zeros({T, K}, torch::kBool);
    m.vertex_ids = torch::tensor(vids, torch::kLong);
    for (const auto& [key, p] : obs) {
      const int64_t k = std::find(vids.begin(), vids.end(), key.second) - vids.begin();
      for (int c = 0; c < 3; ++c) m.positions[key.first][k][c] = p[static_cast<size_t>(c)];
      m.observed[key.first][k] = true;
    }
  }
  if (num_vertices > 0 && m.vertex_ids.numel() > 0) {
    const auto outside = torch::nonzero((m.vertex_ids < 0).logical_or(m.vertex_ids >= num_vertices)).flatten();
    if (outside.numel() > 0) {
      const int64_t k = outside[0].item<int64_t>();
      throw ParseError(path, "vids", fmt::format("element {} is {}, outside [0, {}) (the body's vertices)", k, m.vertex_ids[k].item<int64_t>(), num_vertices));
    }
  }
  return m;
}

std::vector<double> load_times(const std::string& path) {
  if (!fs::exists(path)) throw ParseError(path, "", "no such file");
  std::vector<double> t;
  if (lower_extension(path) == ".npz") {
    auto v = NpzFile::load(path).tensor("times", torch::kDouble, {-1});
    t.assign(v.data_ptr<double>(), v.data_ptr<double>() + v.numel());
  } else {
    for (const auto& [lineno, nums] : number_lines(path)) t.insert(t.end(), nums.begin(), nums.end());
  }
  if (t.empty()) throw ParseError(path, "times", "no timestamps");
  for (size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) throw ParseError(path, "times", fmt::format("timestamps must be finite (entry {}: {})", i, t[i]));
    if (i > 0 && !(t[i] > t[i - 1]))
      throw ParseError(path, "times", "timestamps must increase strictly (entry " + std::to_string(i) + ": " + std::to_string(t[i]) + ")");
  }
  return t;
}

}  // namespace motionspace
