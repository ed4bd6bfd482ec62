#include "motionspace/body/body_spec.h"

#include <mutex>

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
  if (spec.size() > 4 && spec.compare(spec.size() - 4, 4, ".npz") == 0) return load_smpl_npz(spec);
  throw ParseError("", "--body", "unknown body SPEC '" + spec + "': expected 'procedural' or 'smpl:PATH.npz'");
}

BodyModel load_body(const std::string& spec, torch::Device device) {
  BodyModel model(load_body_data(spec));
  model->to(device);
  return model;
}

}  // namespace motionspace
