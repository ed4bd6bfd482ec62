#include "motionspace/body/body_spec.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>

#include "motionspace/body/makehuman.h"
#include "motionspace/body/procedural_body.h"
#include "motionspace/body/smpl_npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {

/// `$XDG_CACHE_HOME/motionspace/makehuman-<key>.npz` (or ~/.cache/…), the key hashing the assets'
/// folder and the modification times and sizes of the files the build reads and of this program;
/// empty when there is no cache folder to use.
std::string makehuman_cache_file(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path base;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) base = x;
  else if (const char* h = std::getenv("HOME"); h && *h) base = fs::path(h) / ".cache";
  else return "";
  std::string key = fs::absolute(dir, ec).string();
  for (const char* rel : {"3dobjs/base.obj", "rigs/standard/rig.game_engine.json", "rigs/standard/weights.game_engine.json", "targets/macrodetails"}) {
    const auto p = fs::path(dir) / rel;
    key += "|" + std::to_string(fs::last_write_time(p, ec).time_since_epoch().count());
    if (fs::is_regular_file(p, ec)) key += ":" + std::to_string(fs::file_size(p, ec));
  }
  key += "|" + std::to_string(fs::last_write_time(fs::read_symlink("/proc/self/exe", ec), ec).time_since_epoch().count());
  uint64_t h = 1469598103934665603ull;  // FNV-1a
  for (unsigned char c : key) h = (h ^ c) * 1099511628211ull;
  fs::create_directories(base / "motionspace", ec);
  if (ec) return "";
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return (base / "motionspace" / ("makehuman-" + std::string(hex) + ".npz")).string();
}

}  // namespace

BodyModelData load_body_data(const std::string& spec) {
  if (spec == "procedural") {
    static std::once_flag once;
    static BodyModelData cached;
    std::call_once(once, [] { cached = make_procedural_body(); });
    return cached;
  }
  if (spec.rfind("smpl:", 0) == 0) return load_smpl_npz(spec.substr(5));
  if (spec.rfind("makehuman:", 0) == 0) {
    // Built from the assets once per folder and process, and kept in the user's cache folder
    // (keyed by the assets' and this program's modification times) for the next process.
    static std::mutex mutex;
    static std::map<std::string, BodyModelData> cache;
    std::lock_guard<std::mutex> lock(mutex);
    const std::string dir = spec.substr(10);
    auto it = cache.find(dir);
    if (it == cache.end()) {
      const std::string file = makehuman_cache_file(dir);
      BodyModelData d;
      bool cached = false;
      if (!file.empty() && std::filesystem::exists(file)) {
        try {
          d = load_smpl_npz(file);
          d.kind = "makehuman";
          cached = true;
        } catch (const std::exception&) {
          cached = false;  // a damaged cache file is rebuilt
        }
      }
      if (!cached) {
        d = build_makehuman_body(dir);
        if (!file.empty()) {
          try {
            save_body_model_npz(d, file);
          } catch (const std::exception&) {
            // a read-only cache folder only costs the next process a rebuild
          }
        }
      }
      it = cache.emplace(dir, std::move(d)).first;
    }
    return it->second;
  }
  if (spec.size() > 4 && spec.compare(spec.size() - 4, 4, ".npz") == 0) return load_smpl_npz(spec);
  throw ParseError("", "--body", "unknown body SPEC '" + spec + "': expected 'procedural', 'smpl:PATH.npz', 'makehuman:ASSETS_DIR' or 'MODEL.npz'");
}

BodyModel load_body(const std::string& spec, torch::Device device) {
  BodyModel model(load_body_data(spec));
  model->to(device);
  return model;
}

}  // namespace motionspace
