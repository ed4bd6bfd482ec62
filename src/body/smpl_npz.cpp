#include "motionspace/body/smpl_npz.h"

#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {

std::vector<std::string> smpl_family_joint_names(int64_t num_joints) {
  std::vector<std::string> names(kSmplJointNames.begin(), kSmplJointNames.end());
  if (num_joints == 24) return names;
  if (num_joints != 52 && num_joints != 55) return {};
  names.resize(22);
  if (num_joints == 55) {
    names.push_back("jaw");
    names.push_back("left_eye_smplhf");
    names.push_back("right_eye_smplhf");
  }
  for (const char* side : {"left", "right"})
    for (const char* finger : {"index", "middle", "pinky", "ring", "thumb"})
      for (int k = 1; k <= 3; ++k) names.push_back(std::string(side) + "_" + finger + std::to_string(k));
  return names;
}

BodyModelData load_smpl_npz(const std::string& path, int num_betas) {
  const NpzFile f = NpzFile::load(path);
  for (const char* key : {"v_template", "shapedirs", "J_regressor", "weights", "kintree_table", "f"})
    if (!f.has(key)) {
      std::string hint = f.has(std::string(key)) ? "" : " (is this an SMPL-family model.npz?)";
      throw ParseError(path, key, "missing key" + hint);
    }
  BodyModelData d;
  // 1. Template and joint count.
  d.v_template = f.tensor("v_template", torch::kFloat, {-1, 3});
  const int64_t V = d.v_template.size(0);
  d.J_regressor = f.tensor("J_regressor", torch::kFloat, {-1, V});
  const int64_t J = d.J_regressor.size(0);
  if (J == 24) d.kind = "smpl";
  else if (J == 52) d.kind = "smplh";
  else if (J == 55) d.kind = "smplx";
  else throw ParseError(path, "J_regressor", "expected 24 (SMPL), 52 (SMPL-H) or 55 (SMPL-X) joints, got " + std::to_string(J));
  // 2. Shape space.
  auto shapedirs = f.tensor("shapedirs", torch::kFloat, {V, 3, -1});
  const int64_t available = shapedirs.size(2);
  if (available < 1) throw ParseError(path, "shapedirs", "expected at least one shape direction, got 0");
  int64_t nb = num_betas > 0 ? num_betas : std::min<int64_t>(16, available);
  if (nb > available)
    throw ParseError(path, "shapedirs", "asked for " + std::to_string(nb) + " betas, the model has " + std::to_string(available));
  d.shapedirs = shapedirs.narrow(2, 0, nb).contiguous();
  // 3. Skinning and kinematic tree.
  d.weights = f.tensor("weights", torch::kFloat, {V, J});
  auto kin = f.tensor("kintree_table", torch::kLong, {2, J});
  d.parents.resize(static_cast<size_t>(J));
  for (int64_t j = 0; j < J; ++j) {
    const int64_t p = kin[0][j].item<int64_t>();
    d.parents[static_cast<size_t>(j)] = j == 0 ? -1 : p;
    if (j > 0 && (p < 0 || p >= j))
      throw ParseError(path, "kintree_table", "parent of joint " + std::to_string(j) + " must be in [0," + std::to_string(j) + "), got " + std::to_string(p));
  }
  auto faces = f.tensor("f", torch::kLong, {-1, 3});
  if (faces.numel() > 0 && (faces.min().item<int64_t>() < 0 || faces.max().item<int64_t>() >= V))
    throw ParseError(path, "f", "face indices must be in [0," + std::to_string(V) + ")");
  d.faces = faces;
  // 4. Pose correctives, optional (all zeros, as written for models without them, counts as none).
  if (f.has("posedirs")) {
    auto pd = f.tensor("posedirs", torch::kFloat, {V, 3, (J - 1) * 9});
    if (pd.abs().max().item<float>() > 0) d.posedirs = pd.reshape({V * 3, (J - 1) * 9}).t().contiguous();  // [P,V*3]
  }
  d.joint_names = f.has("joint_names") ? f.strings("joint_names") : smpl_family_joint_names(J);
  if (static_cast<int64_t>(d.joint_names.size()) != J) d.joint_names = smpl_family_joint_names(J);
  if (f.has("kind")) d.kind = f.string("kind");
  if (f.has("shape_names")) {
    d.shape_names = f.strings("shape_names");
    d.shape_names.resize(static_cast<size_t>(nb));
  }
  try {
    d.validate();
  } catch (const std::invalid_argument& e) {
    throw ParseError(path, "", e.what());
  }
  return d;
}

void save_body_model_npz(const BodyModelData& d, const std::string& path) {
  d.validate();
  const int64_t V = d.num_vertices(), J = d.num_joints();
  NpzWriter w;
  w.add("v_template", d.v_template.to(torch::kDouble));
  w.add("shapedirs", d.shapedirs.to(torch::kDouble));
  auto posedirs = d.posedirs.defined() ? d.posedirs : torch::zeros({(J - 1) * 9, V * 3});
  w.add("posedirs", posedirs.t().reshape({V, 3, (J - 1) * 9}).to(torch::kDouble));
  w.add("J_regressor", d.J_regressor.to(torch::kDouble));
  w.add("weights", d.weights.to(torch::kDouble));
  auto kin = torch::empty({2, J}, torch::kLong);
  for (int64_t j = 0; j < J; ++j) {
    kin[0][j] = d.parents[static_cast<size_t>(j)];
    kin[1][j] = j;
  }
  w.add("kintree_table", kin);
  w.add("f", d.faces.to(torch::kLong));
  w.add_strings("joint_names", d.joint_names);
  if (!d.shape_names.empty()) w.add_strings("shape_names", d.shape_names);
  w.add_string("kind", d.kind);
  w.save(path);
}

}  // namespace motionspace
