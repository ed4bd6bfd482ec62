// A training run's configuration: its option table, JSON form and checks.
#include "motionspace/train/trainer.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <set>
#include <stdexcept>

namespace motionspace {
namespace {
using json = nlohmann::json;
}  // namespace

const OptionTable<TrainConfig>& TrainConfig::table() {
  static const OptionTable<TrainConfig> t = [] {
    OptionTable<TrainConfig> t;
    using C = TrainConfig;
    t.nest("model", &C::model, CvaeOptions::table());
    t.add("epochs_phase1", &C::epochs_phase1, "epochs on the parameter loss").at_least(0);
    t.add("epochs_phase2", &C::epochs_phase2, "epochs on the vertex loss").at_least(0);
    t.add("batch_size", &C::batch_size, "motions per step").at_least(1);
    t.add("lr", &C::lr, "Adam learning rate at the start of phase 1").above(0);
    t.add("lr_phase2", &C::lr_phase2, "Adam learning rate at the start of phase 2").above(0);
    t.add("lr_final_fraction", &C::lr_final_fraction, "cosine decay to lr times this at the end of each phase").range(0, 1, "(]");
    t.add("kl_weight", &C::kl_weight, "weight of the KL term (Section 3.3)").at_least(0);
    t.add("kl_squared", &C::kl_squared, "the paper's squared KL instead of the standard KL");
    t.nest("gradnorm", &C::gradnorm, GradNormOptions::table());
    t.add("val_fraction", &C::val_fraction, "share of source files held out for validation").range(0, 1, "()");
    t.add("seed", &C::seed, "initialisation, split, shuffling and epsilon");
    t.add("spatial_vertices", &C::spatial_vertices, "vertices in the phase-2 vertex loss (0: all)").at_least(0);
    t.add("grad_clip", &C::grad_clip, "global gradient-norm clip (0: off)").at_least(0);
    t.add("morphology_init", &C::morphology_init, "start from the linear conditional autoencoder (false: plain PCA)").cli("no-morphology-init");
    t.add("init_components", &C::init_components, "principal directions of the linear start, at most dim z (0: dim z)").at_least(0);
    t.add("augment_mirror", &C::augment_mirror, "also train on every training motion's left-right mirror image");
    t.add("contact_weight", &C::contact_weight, "phase 2: weight of the foot-contact term (0: off, the paper's loss)").at_least(0);
    t.add("skate_weight", &C::skate_weight, "phase 2: weight of the foot-skate term on mixed decodes (0: off, the paper's loss)").at_least(0);
    t.add("stance_weight", &C::stance_weight, "phase 2: weight of the stance term on reconstructions, feet down where the data's are (0: off, the paper's loss)").at_least(0);
    t.add("body", &C::body, "body SPEC the run is trained with");
    return t;
  }();
  return t;
}

void TrainConfig::validate() const {
  table().check_all(*this, "train config");
  auto fail = [](const std::string& m) { throw std::invalid_argument("train config: " + m); };
  if (epochs_phase1 + epochs_phase2 == 0) fail("epochs_phase1 and epochs_phase2 are both 0");
  if ((contact_weight > 0 || skate_weight > 0 || stance_weight > 0) && model.num_joints() < 12)
    fail("contact_weight, skate_weight and stance_weight need the SMPL joint layout (ankles 7, 8 and feet 10, 11)");
}

json TrainConfig::to_json() const { return table().to_json(*this); }

TrainConfig TrainConfig::from_json(const json& j) {
  TrainConfig c;
  table().read_json(j, c, "train config");
  c.validate();
  return c;
}

namespace {
/// "a.b: x vs y" for every leaf where `a` and `b` differ.
void collect_differences(const json& a, const json& b, const std::string& prefix, std::vector<std::string>& out) {
  if (a.is_object() && b.is_object()) {
    std::set<std::string> keys;
    for (const auto& [k, v] : a.items()) keys.insert(k);
    for (const auto& [k, v] : b.items()) keys.insert(k);
    for (const auto& k : keys)
      collect_differences(a.contains(k) ? a[k] : json(), b.contains(k) ? b[k] : json(), prefix.empty() ? k : prefix + "." + k, out);
  } else if (a != b) {
    out.push_back(fmt::format("{} {} vs {}", prefix, a.dump(), b.dump()));
  }
}
}  // namespace

std::string config_differences(const TrainConfig& run, const TrainConfig& given) {
  std::vector<std::string> parts;
  collect_differences(run.to_json(), given.to_json(), "", parts);
  std::string text;
  for (const auto& p : parts) text += (text.empty() ? "" : ", ") + p;
  return text.empty() ? "" : text + " (the run's vs now)";
}

}  // namespace motionspace
