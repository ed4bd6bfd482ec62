#include "motionspace/data/amass_import.h"

#include <algorithm>
#include <stdexcept>

#include "motionspace/body/body_model.h"
#include "motionspace/data/file_labels.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {

void AmassImportOptions::validate() const {
  if (!(fps >= 0) || !std::isfinite(fps)) throw std::invalid_argument("amass import: fps must be >= 0, got " + std::to_string(fps));
  if (up != "auto" && up != "y" && up != "z") throw std::invalid_argument("amass import: up must be auto, y or z, got '" + up + "'");
}

RawMotion load_amass(const std::string& path, BodyModelImpl& body, const AmassImportOptions& options, std::string* gender) {
  options.validate();
  const NpzFile f = NpzFile::load(path);
  // 1. Arrays, checked.
  if (!f.has("poses")) throw ParseError(path, "poses", "missing key (expected an AMASS npz with poses [T,72|156|165])");
  auto poses = f.tensor("poses", torch::kFloat, {-1, -1});
  const int64_t T = poses.size(0), D = poses.size(1);
  if (D != 72 && D != 156 && D != 165)
    throw ParseError(path, "poses", "expected 72 (SMPL), 156 (SMPL-H) or 165 (SMPL-X) values per frame, got " + std::to_string(D));
  if (T < 1) throw ParseError(path, "poses", "no frames");
  if (!f.has("trans")) throw ParseError(path, "trans", "missing key (expected trans [T,3])");
  auto trans = f.tensor("trans", torch::kFloat, {T, 3});
  auto betas = f.has("betas") ? f.tensor("betas", torch::kFloat, {-1}) : torch::zeros({0});
  double fps = 0;
  if (f.has("mocap_framerate")) fps = f.scalar("mocap_framerate");
  else if (f.has("mocap_frame_rate")) fps = f.scalar("mocap_frame_rate");
  else throw ParseError(path, "mocap_framerate", "missing key (neither mocap_framerate nor mocap_frame_rate)");
  if (!(fps > 0) || !std::isfinite(fps)) throw ParseError(path, f.has("mocap_framerate") ? "mocap_framerate" : "mocap_frame_rate", "expected a positive frame rate, got " + std::to_string(fps));
  if (gender) *gender = f.has("gender") ? f.string("gender") : "";
  std::string up = options.up;
  if (up == "auto") up = f.has("up_axis") ? f.string("up_axis") : "z";
  if (up != "y" && up != "z") throw ParseError(path, "up_axis", "expected 'y' or 'z', got '" + up + "'");
  // 2. SMPL 24-joint layout.
  auto aa = poses.view({T, D / 3, 3});
  RawMotion m;
  m.poses = D == 72 ? aa.clone() : torch::cat({aa.narrow(1, 0, 22), torch::zeros({T, 2, 3})}, 1);
  m.trans = trans;
  m.betas = betas;
  m.fps = fps;
  m.source = path;
  m.label = labels_from_file_name(path).label;
  m.source_start = 0;
  m.source_end = T - 1;
  m.validate(path);
  // 3. Z up → Y up about the pelvis.
  if (up == "z") {
    torch::NoGradGuard no_grad;
    auto Rc = z_up_to_y_up();
    const int64_t nb = std::min<int64_t>(betas.size(0), body.num_betas());
    auto b = torch::zeros({1, body.num_betas()});
    if (nb > 0) b.narrow(1, 0, nb).copy_(betas.narrow(0, 0, nb));
    auto J0 = body.rest_joints(b.to(body.device()))[0][0].to(torch::kCPU);  // [3]
    auto R0 = torch::matmul(Rc, axis_angle_to_matrix(m.poses.select(1, 0)));
    m.poses.select(1, 0).copy_(matrix_to_axis_angle(R0));
    m.trans = torch::matmul(m.trans + J0, Rc.t()) - J0;
  }
  if (options.fps > 0) m = resample(m, options.fps);
  return m;
}

RawDataset import_amass(const std::vector<std::string>& files, BodyModelImpl& body, const AmassImportOptions& options) {
  if (files.empty()) throw std::invalid_argument("import amass: no input files");
  RawDataset ds;
  int64_t nb = 0;
  for (const auto& file : files) {
    std::string gender;
    ds.motions.push_back(load_amass(file, body, options, &gender));
    ds.text_attributes["gender"].push_back(gender);
    nb = std::max<int64_t>(nb, ds.motions.back().betas.size(0));
  }
  for (auto& m : ds.motions)
    if (m.betas.size(0) < nb) m.betas = torch::cat({m.betas, torch::zeros({nb - m.betas.size(0)})});
  return ds;
}

}  // namespace motionspace
