#include "motionspace/data/pose_spec.h"

#include "motionspace/data/amass_import.h"
#include "motionspace/data/motion_dataset.h"
#include "motionspace/data/synthetic_locomotion.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {

std::pair<torch::Tensor, torch::Tensor> load_pose(const std::string& spec, BodyModelImpl& body, int64_t motion, int64_t frame) {
  const auto dev = body.device();
  auto zeros_trans = torch::zeros({1, 3}, torch::TensorOptions().device(dev));
  auto identity = torch::eye(3, torch::TensorOptions().device(dev)).expand({1, 24, 3, 3}).clone();
  if (spec == "tpose") return {identity, zeros_trans};
  if (spec == "apose") {
    auto aa = torch::zeros({24, 3});
    aa[16][2] = -0.8;  // left arm down 45°
    aa[17][2] = 0.8;
    return {axis_angle_to_matrix(aa).unsqueeze(0).to(dev), zeros_trans};
  }
  RawMotion m;
  if (spec == "walk" || spec == "run") {
    SyntheticOptions o;
    o.count = 1;
    o.actions = {spec};
    o.beta_std = 0.0;
    m = synthesize_locomotion(body, o).motions[0];
    if (frame < 0) frame = m.num_frames() / 4;
  } else {
    const NpzFile f = NpzFile::load(spec);
    if (f.has("format")) {
      auto ds = RawDataset::load(spec);
      if (motion < 0 || motion >= static_cast<int64_t>(ds.size()))
        throw ParseError(spec, "motion", "expected an index in [0," + std::to_string(ds.size()) + "), got " + std::to_string(motion));
      m = ds.motions[static_cast<size_t>(motion)];
    } else if (f.has("poses")) {
      m = load_amass(spec, body);
    } else {
      throw ParseError(spec, "poses", "missing key (expected a motionspace raw dataset or an AMASS-style npz)");
    }
    if (frame < 0) frame = 0;
  }
  if (frame >= m.num_frames()) throw ParseError(spec, "frame", "expected a frame in [0," + std::to_string(m.num_frames()) + "), got " + std::to_string(frame));
  if (m.poses.size(1) != 24) throw ParseError(spec, "poses", "expected 24 joints, got " + std::to_string(m.poses.size(1)));
  return {axis_angle_to_matrix(m.poses[frame].to(dev)).unsqueeze(0), m.trans[frame].to(dev).unsqueeze(0)};
}

}  // namespace motionspace
