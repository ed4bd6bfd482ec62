#include "motionspace/body/body_spec.h"

#include <map>
#include <mutex>

#include "motionspace/body/makehuman.h"
#include "motionspace/body/procedural_body.h"
#include "motionspace/body/smpl_npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {

BodyModelData load_body_data(const std::string& spec) {
  if (spec == "procedural") {
    static std::once_flag once;
    static BodyModelData cached;
    std::call_once(once, [] { cached = make_procedural_body(); });
    return cached;
  }
  if (spec.rfind("smpl:", 0) == 0) return load_smpl_npz(spec.substr(5));
  if (spec.rfind("makehuman:", 0) == 0) {
    // Built from the assets once per folder and process (a few seconds).
    static std::mutex mutex;
    static std::map<std::string, BodyModelData> cache;
    std::lock_guard<std::mutex> lock(mutex);
    const std::string dir = spec.substr(10);
    auto it = cache.find(dir);
    if (it == cache.end()) it = cache.emplace(dir, build_makehuman_body(dir)).first;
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
