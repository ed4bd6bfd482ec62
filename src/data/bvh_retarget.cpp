#include "motionspace/data/bvh_retarget.h"

#include <torch/linalg.h>
#include <torch/optim/adam.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <exception>
#include <filesystem>
#include <fmt/format.h>
#include <functional>
#include <map>
#include <optional>
#include <stdexcept>
#include <thread>

#include "motionspace/body/body_model.h"
#include "motionspace/body/lbs.h"
#include "motionspace/data/file_labels.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"
#include "motionspace/runtime.h"

namespace motionspace {
namespace {

constexpr double kPi = 3.14159265358979323846;


/// Strips a namespace prefix ("mixamorig:Hips" → "Hips").
std::string base_name(const std::string& name) {
  const auto p = name.rfind(':');
  return p == std::string::npos ? name : name.substr(p + 1);
}

/// Kabsch: the rotation R with R·a_k ≈ b_tk. @param[in] a [K,3] @param[in] b [T,K,3] @return [T,3,3]
torch::Tensor kabsch(const torch::Tensor& a, const torch::Tensor& b) {
  // [K,3] × [T,K,3] -> H [T,3,3] = Σ_k a_k b_kᵀ
  auto H = torch::einsum("ki,tkj->tij", {a, b});
  auto [U, S, Vh] = torch::linalg::svd(H, /*full_matrices=*/false, /*driver=*/c10::nullopt);
  auto V = Vh.transpose(-1, -2);
  auto d = torch::linalg::det(torch::matmul(V, U.transpose(-1, -2))).sign();
  auto D = torch::ones({b.size(0), 3}, b.options());
  D.select(1, 2).copy_(d);
  return torch::matmul(V * D.unsqueeze(1), U.transpose(-1, -2));
}

/// Chain child used to orient each SMPL joint in the rotation transfer (−1: none).
constexpr std::array<int, kSmplJoints> kPrimaryChild = {-1, 4,  5,  6,  7,  8,  9,  10, 11, 12, -1, -1,
                                                        15, 16, 17, -1, 18, 19, 20, 21, 22, 23, -1, -1};

}  // namespace

BvhKinematics bvh_forward_kinematics(const BvhFile& bvh, double scale, const std::string& up) {
  TORCH_CHECK(scale > 0 && std::isfinite(scale), "bvh_forward_kinematics: scale must be positive, got ", scale);
  TORCH_CHECK(up == "y" || up == "z", "bvh_forward_kinematics: up must be 'y' or 'z', got '", up, "'");
  const int64_t T = bvh.num_frames, C = bvh.num_channels, J = static_cast<int64_t>(bvh.joints.size());
  auto frames = torch::from_blob(const_cast<double*>(bvh.frames.data()), {T, C}, torch::kDouble).to(torch::kFloat);
  std::vector<torch::Tensor> G(static_cast<size_t>(J)), p(static_cast<size_t>(J));
  auto eye = torch::eye(3).expand({T, 3, 3});
  // One joint at a time (parents first), every frame at once.
  for (int64_t j = 0; j < J; ++j) {
    const auto& joint = bvh.joints[static_cast<size_t>(j)];
    auto t = torch::tensor({joint.offset[0], joint.offset[1], joint.offset[2]}, torch::kFloat).expand({T, 3}).clone();
    auto R = eye;
    for (size_t k = 0; k < joint.channels.size(); ++k) {
      const int ch = static_cast<int>(joint.channels[k]);
      auto v = frames.select(1, joint.first_channel + static_cast<int64_t>(k));
      if (ch < 3) {
        t.select(1, ch).copy_(v);  // a position channel replaces that OFFSET component
      } else {
        auto aa = torch::zeros({T, 3});
        aa.select(1, ch - 3).copy_(v * static_cast<float>(kPi / 180.0));
        R = torch::matmul(R, axis_angle_to_matrix(aa));  // R = R_c1 · R_c2 · R_c3 in file order
      }
    }
    t = t * static_cast<float>(scale);
    if (joint.parent < 0) {
      G[static_cast<size_t>(j)] = R;
      p[static_cast<size_t>(j)] = t;
    } else {
      const auto& Gp = G[static_cast<size_t>(joint.parent)];
      G[static_cast<size_t>(j)] = torch::matmul(Gp, R);
      p[static_cast<size_t>(j)] = p[static_cast<size_t>(joint.parent)] + torch::matmul(Gp, t.unsqueeze(-1)).squeeze(-1);
    }
  }
  BvhKinematics out;
  out.positions = torch::stack(p, 1);
  out.rotations = torch::stack(G, 1);
  if (up == "z") {
    auto Rc = z_up_to_y_up();
    out.positions = torch::matmul(out.positions, Rc.t());
    out.rotations = torch::matmul(Rc, out.rotations);
  }
  for (const auto& j : bvh.joints) out.names.push_back(j.name);
  return out;
}

double detect_bvh_scale(const BvhFile& bvh, const std::string& up) {
  auto pos = bvh_forward_kinematics(bvh, 1.0, up).positions;  // [T,J,3]
  auto y = pos.select(2, 1);
  const double h = (std::get<0>(y.max(1)) - std::get<0>(y.min(1))).median().item<double>();
  if (!(h > 0) || !std::isfinite(h)) throw ParseError(bvh.path, "", "cannot detect units: the skeleton has no vertical extent (pass a scale)");
  double best = 1.0, best_distance = std::numeric_limits<double>::infinity();
  for (const auto& unit : bvh_units()) {
    const double distance = std::abs(std::log(unit.metres * h / kHumanJointHeightM));
    if (distance < best_distance) best = unit.metres, best_distance = distance;
  }
  return best;
}

const std::vector<BvhUnit>& bvh_units() {
  static const std::vector<BvhUnit> kUnits = {
      {"m", 1.0}, {"CMU unit (1/0.45 in)", 0.0254 / 0.45}, {"inch", 0.0254}, {"cm", 0.01}, {"mm", 0.001}};
  return kUnits;
}

std::string bvh_unit_name(double metres_per_unit) {
  for (const auto& unit : bvh_units())
    if (std::abs(unit.metres / metres_per_unit - 1) < 1e-9) return unit.name;
  return "custom";
}

// ---------------------------------------------------------------------------------------------
// Skeleton maps.

int SkeletonMap::num_mapped() const {
  return static_cast<int>(std::count_if(bvh_joint.begin(), bvh_joint.end(), [](const std::string& s) { return !s.empty(); }));
}

const std::vector<std::pair<std::string, std::array<std::vector<std::string>, kSmplJoints>>>& SkeletonMap::builtin() {
  using C = std::vector<std::string>;
  static const std::vector<std::pair<std::string, std::array<C, kSmplJoints>>> kMaps = {
      // Bandai Namco Research Motion Dataset (joint_Root, Hips, Spine, Chest, …, UpperLeg_L, …).
      {"bandai",
       {C{"Hips"}, C{"UpperLeg_L"}, C{"UpperLeg_R"}, C{"Spine"}, C{"LowerLeg_L"}, C{"LowerLeg_R"}, C{}, C{"Foot_L"},
        C{"Foot_R"}, C{"Chest"}, C{"Toes_L"}, C{"Toes_R"}, C{"Neck"}, C{"Shoulder_L"}, C{"Shoulder_R"}, C{"Head"},
        C{"UpperArm_L"}, C{"UpperArm_R"}, C{"LowerArm_L"}, C{"LowerArm_R"}, C{"Hand_L"}, C{"Hand_R"}, C{}, C{}}},
      // CMU mocap as BVH (cgspeed: LHipJoint, LeftUpLeg, LeftLeg…; other conversions: LeftHip,
      // LeftKnee, LeftAnkle…). Collars are resolved before shoulders so "LeftShoulder" is the
      // collar when "LeftArm" exists and the shoulder otherwise.
      {"cmu",
       {C{"Hips"}, C{"LeftUpLeg", "LeftHip"}, C{"RightUpLeg", "RightHip"}, C{"LowerBack"}, C{"LeftLeg", "LeftKnee"},
        C{"RightLeg", "RightKnee"}, C{"Spine"}, C{"LeftFoot", "LeftAnkle"}, C{"RightFoot", "RightAnkle"}, C{"Spine1"},
        C{"LeftToeBase", "LeftToe"}, C{"RightToeBase", "RightToe"}, C{"Neck"}, C{"LeftCollar", "LeftShoulder"},
        C{"RightCollar", "RightShoulder"}, C{"Head"}, C{"LeftArm", "LeftUpArm", "LeftShoulder"},
        C{"RightArm", "RightUpArm", "RightShoulder"}, C{"LeftForeArm", "LeftElbow"}, C{"RightForeArm", "RightElbow"},
        C{"LeftHand", "LeftWrist"}, C{"RightHand", "RightWrist"}, C{}, C{}}},
      // Mixamo ("mixamorig:" prefixes are ignored).
      {"mixamo",
       {C{"Hips"}, C{"LeftUpLeg"}, C{"RightUpLeg"}, C{"Spine"}, C{"LeftLeg"}, C{"RightLeg"}, C{"Spine1"}, C{"LeftFoot"},
        C{"RightFoot"}, C{"Spine2"}, C{"LeftToeBase"}, C{"RightToeBase"}, C{"Neck"}, C{"LeftShoulder"}, C{"RightShoulder"},
        C{"Head"}, C{"LeftArm"}, C{"RightArm"}, C{"LeftForeArm"}, C{"RightForeArm"}, C{"LeftHand"}, C{"RightHand"}, C{}, C{}}},
  };
  return kMaps;
}

SkeletonMap resolve_skeleton_map(const std::string& name, const std::array<std::vector<std::string>, kSmplJoints>& candidates,
                                 const std::vector<std::string>& bvh_names) {
  SkeletonMap m;
  m.name = name;
  std::vector<bool> used(bvh_names.size(), false);
  // Collars (13, 14) before shoulders (16, 17), see the CMU map.
  std::array<int, kSmplJoints> order{};
  for (int j = 0; j < kSmplJoints; ++j) order[static_cast<size_t>(j)] = j;
  std::stable_sort(order.begin(), order.end(), [](int a, int b) { return (a == 13 || a == 14) && !(b == 13 || b == 14); });
  for (int j : order) {
    for (const auto& cand : candidates[static_cast<size_t>(j)]) {
      bool found = false;
      for (size_t k = 0; k < bvh_names.size() && !found; ++k) {
        if (used[k] || base_name(bvh_names[k]) != base_name(cand)) continue;
        m.bvh_joint[static_cast<size_t>(j)] = bvh_names[k];
        used[k] = true;
        found = true;
      }
      if (found) break;
    }
  }
  return m;
}

std::array<std::vector<std::string>, kSmplJoints> SkeletonMap::candidates_from_json(const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw ParseError(path, "", std::string("invalid JSON: ") + e.what());
  }
  if (!j.is_object()) throw ParseError(path, "", "expected an object {\"pelvis\": \"Hips\", …}");
  std::array<std::vector<std::string>, kSmplJoints> candidates;
  for (const auto& [key, value] : j.items()) {
    const int idx = smpl_joint_index(key);
    if (idx < 0) throw ParseError(path, key, "unknown SMPL joint name (expected pelvis, left_hip, …, right_hand)");
    auto& c = candidates[static_cast<size_t>(idx)];
    if (value.is_string()) {
      c.push_back(value.get<std::string>());
    } else if (value.is_array() && !value.empty() && value[0].is_string()) {
      for (const auto& v : value)
        if (v.is_string()) c.push_back(v.get<std::string>());
    } else {
      throw ParseError(path, key, "expected a joint name or a list of names");
    }
  }
  return candidates;
}

std::string SkeletonMap::json_name(const std::string& path) { return "json:" + std::filesystem::path(path).filename().string(); }

SkeletonMap SkeletonMap::from_json(const std::string& path) {
  const auto candidates = candidates_from_json(path);
  SkeletonMap m;
  m.name = json_name(path);
  for (size_t j = 0; j < candidates.size(); ++j)
    if (!candidates[j].empty()) m.bvh_joint[j] = candidates[j][0];
  return m;
}

SkeletonMap detect_skeleton_map(const BvhFile& bvh) {
  const auto names = bvh.joint_names();
  SkeletonMap best;
  for (const auto& [name, cands] : SkeletonMap::builtin()) {
    auto m = resolve_skeleton_map(name, cands, names);
    if (m.num_mapped() > best.num_mapped()) best = m;
  }
  static const int kRequired[] = {0, 1, 2, 4, 5, 7, 8, 16, 17, 18, 19, 20, 21};
  std::string missing;
  for (int r : kRequired)
    if (best.bvh_joint[static_cast<size_t>(r)].empty()) missing += std::string(missing.empty() ? "" : ", ") + kSmplJointNames[static_cast<size_t>(r)];
  if (!missing.empty()) {
    std::string have;
    for (size_t i = 0; i < names.size() && i < 30; ++i) have += (i ? " " : "") + names[i];
    throw ParseError(bvh.path, "HIERARCHY",
                     "no built-in skeleton map (bandai, cmu, mixamo) covers " + missing + "; joints in the file: " + have +
                         " — pass --map MAP.json");
  }
  return best;
}

// ---------------------------------------------------------------------------------------------
// The fit.

void RetargetOptions::validate() const {
  auto fail = [](const std::string& m) { throw std::invalid_argument("retarget: " + m); };
  if (!(scale >= 0) || !std::isfinite(scale)) fail("scale must be >= 0 (0 = detect)");
  if (up != "y" && up != "z") fail("up must be 'y' or 'z', got '" + up + "'");
  if (iterations < 0) fail("iterations must be >= 0");
  if (!(lr > 0) || !(lr_betas > 0)) fail("learning rates must be positive");
  if (!(smooth_weight >= 0) || !(pose_prior >= 0) || !(beta_prior >= 0)) fail("weights must be >= 0");
  if (!(fps >= 0) || !std::isfinite(fps)) fail("fps must be >= 0");
  if (num_betas < 0) fail("num_betas must be >= 0");
  if (frames_per_batch < 1) fail("frames_per_batch must be >= 1");
  for (double b : betas)
    if (!std::isfinite(b)) fail("betas must be finite");
}

std::string RetargetResult::brief_report() const {
  return fmt::format("{}: map {}, {:.4g} m/unit ({}), {} frames at {:.4g} fps, joint error mean {:.1f} mm (initialisation {:.1f}), max {:.1f} mm, {:.2f} s",
                     motion.source, map_name, scale, bvh_unit_name(scale), motion.num_frames(), motion.fps, mean_mm, init_mean_mm, max_mm, seconds);
}

namespace {

/// The observed joint positions of all files, frames concatenated (step 1 of `retarget_bvh`).
struct RetargetTargets {
  std::vector<int64_t> smpl_ids;            ///< [M] SMPL joints the map observes
  std::array<int64_t, kSmplJoints> slot{};  ///< SMPL joint → its column in P (−1: unobserved)
  torch::Tensor P;                          ///< [ΣT,M,3] target joint positions (m)
  torch::Tensor seg;                        ///< [ΣT] file of each frame
  torch::Tensor w;                          ///< [ΣT] 1/T_f: every file weighs as if fitted alone
  torch::Tensor ids;                        ///< smpl_ids as a tensor on the device
  std::vector<int64_t> offsets{0};          ///< [F+1] first frame of each file
  int64_t frames() const { return P.size(0); }
  int64_t num_files() const { return static_cast<int64_t>(offsets.size()) - 1; }
  /// [ΣT] → [F]: the per-file mean of a per-frame quantity.
  torch::Tensor per_file_mean(const torch::Tensor& x) const {
    return torch::zeros({num_files()}, x.options()).index_add_(0, seg, x * w);
  }
};

RetargetTargets gather_targets(const std::vector<const BvhFile*>& files, BodyModelImpl& body, const SkeletonMap& map,
                               const RetargetOptions& options, std::vector<RetargetResult>& res) {
  RetargetTargets t;
  for (int j = 0; j < kSmplJoints; ++j) {
    if (map.bvh_joint[static_cast<size_t>(j)].empty()) continue;
    if (j >= 22 && body.num_joints() != kSmplJoints) continue;  // SMPL hands exist only in 24-joint models
    t.smpl_ids.push_back(j);
  }
  for (int r : {0, 1, 2})
    if (map.bvh_joint[static_cast<size_t>(r)].empty())
      throw ParseError(files[0]->path, "HIERARCHY", std::string("the skeleton map must give ") + kSmplJointNames[static_cast<size_t>(r)]);
  std::vector<torch::Tensor> targets, segments, frame_weight;
  for (size_t f = 0; f < files.size(); ++f) {
    const BvhFile& bvh = *files[f];
    res[f].map_name = map.name;
    res[f].scale = options.scale > 0 ? options.scale : detect_bvh_scale(bvh, options.up);
    auto kin = bvh_forward_kinematics(bvh, res[f].scale, options.up);
    std::vector<int64_t> bvh_ids;
    for (int64_t j : t.smpl_ids) {
      const auto& name = map.bvh_joint[static_cast<size_t>(j)];
      const int k = bvh.find(name);
      if (k < 0)
        throw ParseError(bvh.path, "HIERARCHY", "the skeleton map names joint '" + name + "' for " + kSmplJointNames[static_cast<size_t>(j)] + ", which the file does not have");
      bvh_ids.push_back(k);
    }
    targets.push_back(kin.positions.index_select(1, torch::tensor(bvh_ids, torch::kLong)));
    segments.push_back(torch::full({bvh.num_frames}, static_cast<int64_t>(f), torch::kLong));
    frame_weight.push_back(torch::full({bvh.num_frames}, 1.0 / static_cast<double>(bvh.num_frames)));
    t.offsets.push_back(t.offsets.back() + bvh.num_frames);
  }
  const auto dev = body.device();
  t.P = torch::cat(targets).to(dev);
  t.seg = torch::cat(segments).to(dev);
  t.w = torch::cat(frame_weight).to(dev);
  t.ids = torch::tensor(t.smpl_ids, torch::kLong).to(dev);
  t.slot.fill(-1);
  for (size_t m = 0; m < t.smpl_ids.size(); ++m) t.slot[static_cast<size_t>(t.smpl_ids[m])] = static_cast<int64_t>(m);
  return t;
}

/// Rest joints as a linear function of β (step 2): J(β) = J(0) + Σ_k β_k·Jdirs_k, so one small
/// regression per coefficient replaces shaping the mesh every iteration.
struct RestJointBasis {
  torch::Tensor J_zero;  ///< [J,3]
  torch::Tensor J_dirs;  ///< [NB,J,3]
  /// @param[in] b [F,NB] @return [F,J,3]
  torch::Tensor operator()(const torch::Tensor& b) const { return J_zero + torch::einsum("fk,kjc->fjc", {b, J_dirs}); }
};

RestJointBasis rest_joint_basis(BodyModelImpl& body, int64_t NB) {
  torch::NoGradGuard no_grad;
  auto basis = torch::cat({torch::zeros({1, NB}), torch::eye(NB)}).to(body.device());
  auto Jb = body.rest_joints(basis);  // [NB+1,J,3]
  return {Jb[0], Jb.narrow(0, 1, NB) - Jb[0]};
}

/// [...,J,3] → [...,24,3] (SMPL-H/X: the hand joints at the wrists).
torch::Tensor as24(const torch::Tensor& Jr) {
  return Jr.size(-2) == kSmplJoints ? Jr : torch::cat({Jr.narrow(-2, 0, 22), Jr.narrow(-2, 20, 2)}, -2);
}

/// The initialisation of the fit: local and global rotations [ΣT,24,3,3] and translation [ΣT,3].
struct RetargetPose {
  torch::Tensor R, G, trans;
};

/// Step 3, rotation transfer: the global orientation of each joint turns its rest bone onto the
/// observed one, joint by joint down the tree, every frame at once. @param[in] Jr [24,3] rest joints
RetargetPose transfer_rotations(const RetargetTargets& t, const torch::Tensor& Jr) {
  torch::NoGradGuard no_grad;
  const auto& P = t.P;
  const auto& slot = t.slot;
  std::vector<torch::Tensor> a_list, b_list;
  for (int j : {1, 2, 9, 12, 3}) {
    if (slot[static_cast<size_t>(j)] < 0) continue;
    a_list.push_back(Jr[j] - Jr[0]);
    b_list.push_back(P.select(1, slot[static_cast<size_t>(j)]) - P.select(1, slot[0]));
    if (a_list.size() == 3) break;
  }
  std::vector<torch::Tensor> G(kSmplJoints), pos(kSmplJoints), local(kSmplJoints);
  G[0] = kabsch(torch::stack(a_list), torch::stack(b_list, 1));
  pos[0] = P.select(1, slot[0]);
  local[0] = G[0];
  auto eye = torch::eye(3, P.options()).expand({t.frames(), 3, 3});
  for (int j = 1; j < kSmplJoints; ++j) {
    const int p = kSmplParents[static_cast<size_t>(j)];
    pos[static_cast<size_t>(j)] = pos[static_cast<size_t>(p)] + torch::matmul(G[static_cast<size_t>(p)], (Jr[j] - Jr[p]).view({3, 1})).squeeze(-1);
    int c = kPrimaryChild[static_cast<size_t>(j)];
    while (c >= 0 && slot[static_cast<size_t>(c)] < 0) c = kPrimaryChild[static_cast<size_t>(c)];
    if (c < 0) {  // nothing observed below this joint: keep the rest pose
      G[static_cast<size_t>(j)] = G[static_cast<size_t>(p)];
      local[static_cast<size_t>(j)] = eye;
      continue;
    }
    // Rest bone direction, turned by the parent, against the observed direction.
    auto a = torch::matmul(G[static_cast<size_t>(p)], (Jr[c] - Jr[j]).view({3, 1})).squeeze(-1);
    auto b = P.select(1, slot[static_cast<size_t>(c)]) - pos[static_cast<size_t>(j)];
    auto S = rotation_between(a, b);
    G[static_cast<size_t>(j)] = torch::matmul(S, G[static_cast<size_t>(p)]);
    local[static_cast<size_t>(j)] = torch::matmul(G[static_cast<size_t>(p)].transpose(-1, -2), G[static_cast<size_t>(j)]);
  }
  return {torch::stack(local, 1), torch::stack(G, 1), P.select(1, slot[0]) - Jr[0]};  // posed pelvis = J₀ + γ
}

/// Posed joints of all frames through the body's own kinematics, β per file. [ΣT,J,3]
torch::Tensor posed_joints(BodyModelImpl& body, const RestJointBasis& rest, const torch::Tensor& seg, const torch::Tensor& b,
                           const torch::Tensor& R, const torch::Tensor& tr) {
  auto Rf = R.size(1) == body.num_joints() ? R : body.expand_smpl_rotations(R);
  return rigid_transform(Rf, rest(b).index_select(0, seg), body.parents()).posed_joints + tr.unsqueeze(1);
}

/// The fitted variables: global orientations (6D) [ΣT,24,6], translation [ΣT,3], β [F,NB].
struct RetargetVariables {
  torch::Tensor sixd, trans, betas;
};

std::vector<int64_t> parents_with_root_at_itself() {
  std::vector<int64_t> par24(kSmplParents.begin(), kSmplParents.end());
  par24[0] = 0;
  return par24;
}

/// Step 4: optimise γ, β and the joints' global orientations G (6D) together; the loss is a sum of
/// independent per-file losses. With global orientations the joints are a fixed linear map of the
/// rotated bones, p_j = J₀ + γ + Σ_{k ∈ path(j)} G_{par(k)}·(J_k − J_par(k)), so one iteration is a
/// handful of batched ops instead of a chain of 23 products; the local rotations
/// R_j = G_par(j)ᵀ·G_j follow at the end (the problem is the same, reparameterised).
RetargetVariables fit_global_orientations(const RetargetTargets& t, const RestJointBasis& rest, const RetargetPose& init,
                                          const torch::Tensor& betas0, const RetargetOptions& options) {
  const auto dev = t.P.device();
  const int64_t T = t.frames();
  auto par_idx = torch::tensor(parents_with_root_at_itself(), torch::kLong).to(dev);
  auto path = torch::zeros({kSmplJoints, kSmplJoints});  // path[j][k] = 1 when k is j or above it
  for (int j = 0; j < kSmplJoints; ++j)
    for (int k = j; k >= 0; k = kSmplParents[static_cast<size_t>(k)]) path[j][k] = 1.0f;
  path = path.index_select(0, t.ids.to(torch::kCPU)).to(dev);  // [M,24]: only the mapped joints
  auto is_root = (torch::arange(kSmplJoints, t.P.options()) == 0).view({1, kSmplJoints, 1});
  auto fast_joints = [&](const torch::Tensor& b, const torch::Tensor& G, const torch::Tensor& tr) {  // [ΣT,M,3]
    auto Jr = as24(rest(b)).index_select(0, t.seg);                               // [ΣT,24,3]
    auto bones = Jr - Jr.index_select(1, par_idx) * (1 - is_root.to(Jr.dtype()));  // bone 0 = J₀
    auto Gp = G.index_select(1, par_idx);                                          // [ΣT,24,3,3]
    auto rotated = torch::where(is_root, bones, (Gp * bones.unsqueeze(-2)).sum(-1));
    // [M,24] × [ΣT,24,3] -> [ΣT,M,3]
    return torch::einsum("mk,tkc->tmc", {path, rotated}) + tr.unsqueeze(1);
  };
  torch::AutoGradMode enable_grad(true);  // also when called under a NoGradGuard
  RetargetVariables v{matrix_to_rotation_6d(init.G).detach().clone().set_requires_grad(true),
                      init.trans.detach().clone().set_requires_grad(true), betas0.clone().set_requires_grad(options.fit_betas)};
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(std::vector<torch::Tensor>{v.sixd, v.trans}, std::make_unique<torch::optim::AdamOptions>(options.lr));
  if (options.fit_betas) groups.emplace_back(std::vector<torch::Tensor>{v.betas}, std::make_unique<torch::optim::AdamOptions>(options.lr_betas));
  torch::optim::Adam opt(std::move(groups), torch::optim::AdamOptions(options.lr));
  // Second differences only inside a file.
  torch::Tensor acc_weight;
  if (T >= 3) acc_weight = (t.seg.narrow(0, 0, T - 2) == t.seg.narrow(0, 2, T - 2)).to(torch::kFloat) * t.w.narrow(0, 1, T - 2);
  for (int it = 0; it < options.iterations; ++it) {
    if (it == static_cast<int>(0.7 * options.iterations)) {  // the last 30 % at a tenth of the rate
      for (auto& g : opt.param_groups()) {
        auto& o = static_cast<torch::optim::AdamOptions&>(g.options());
        o.lr(o.lr() * 0.1);
      }
    }
    opt.zero_grad();
    auto G = rotation_6d_to_matrix(v.sixd);
    auto loss = ((fast_joints(v.betas, G, v.trans) - t.P).pow(2).sum(-1).mean(1) * t.w).sum();
    if (T >= 3 && options.smooth_weight > 0) {
      auto acc = v.sixd.narrow(0, 2, T - 2) - 2 * v.sixd.narrow(0, 1, T - 2) + v.sixd.narrow(0, 0, T - 2);
      loss = loss + options.smooth_weight * 1e-4 * (acc.pow(2).sum({1, 2}) * acc_weight).sum();
    }
    // ‖R_j − I‖² = ‖G_j − G_par(j)‖² for orthogonal G.
    auto dev_rest = (G - G.index_select(1, par_idx)).narrow(1, 1, kSmplJoints - 1);
    loss = loss + options.pose_prior * (dev_rest.pow(2).sum({1, 2, 3}) * t.w).sum();
    if (options.fit_betas) loss = loss + options.beta_prior * v.betas.pow(2).sum();
    loss.backward();
    opt.step();
  }
  return v;
}

/// Step 5: local rotations from the fit, joint errors and the raw motion of each file.
void fill_results(const std::vector<const BvhFile*>& files, BodyModelImpl& body, const RetargetTargets& t, const RestJointBasis& rest,
                  const RetargetVariables& v, const RetargetOptions& options, double seconds, std::vector<RetargetResult>& res) {
  torch::NoGradGuard no_grad;
  auto par_idx = torch::tensor(parents_with_root_at_itself(), torch::kLong).to(t.P.device());
  auto G = rotation_6d_to_matrix(v.sixd);
  auto R = torch::matmul(G.index_select(1, par_idx).transpose(-1, -2), G);  // local R_j = G_parᵀ·G_j
  R.select(1, 0).copy_(G.select(1, 0));
  auto err = ((posed_joints(body, rest, t.seg, v.betas, R, v.trans).index_select(1, t.ids) - t.P).norm(2, -1) * 1000.0).to(torch::kCPU);  // [ΣT,M]
  auto aa = matrix_to_axis_angle(R).to(torch::kCPU);
  auto tr_cpu = v.trans.detach().to(torch::kCPU), b_cpu = v.betas.detach().to(torch::kCPU);
  for (size_t f = 0; f < files.size(); ++f) {
    auto& r = res[f];
    const BvhFile& bvh = *files[f];
    const int64_t b = t.offsets[f], n = t.offsets[f + 1] - b;
    auto e = err.narrow(0, b, n);
    r.mean_mm = e.mean().item<double>();
    r.max_mm = e.max().item<double>();
    auto per_joint = e.mean(0);
    for (size_t m = 0; m < t.smpl_ids.size(); ++m) r.joint_mean_mm[static_cast<size_t>(t.smpl_ids[m])] = per_joint[static_cast<int64_t>(m)].item<double>();
    RawMotion& out = r.motion;
    out.fps = bvh.fps();
    out.poses = aa.narrow(0, b, n).contiguous();
    out.trans = tr_cpu.narrow(0, b, n).contiguous();
    out.betas = b_cpu[static_cast<int64_t>(f)].contiguous();
    out.source = std::filesystem::path(bvh.path).filename().string();
    out.label = labels_from_file_name(bvh.path).label;
    out.source_start = 0;
    out.source_end = n - 1;
    if (options.fps > 0) out = resample(out, options.fps);
    r.seconds = seconds;
  }
}

}  // namespace

std::vector<RetargetResult> retarget_bvh(const std::vector<const BvhFile*>& files, BodyModelImpl& body, const SkeletonMap& map,
                                         const RetargetOptions& options) {
  options.validate();
  const auto t0 = std::chrono::steady_clock::now();
  TORCH_CHECK(body.num_joints() >= 22, "retarget_bvh: the body model needs the SMPL joints 0–21, it has ", body.num_joints());
  TORCH_CHECK(!files.empty(), "retarget_bvh: no files");
  std::vector<RetargetResult> res(files.size());
  // 1. Target joint positions of all files; 2. rest joints linear in β, the given β to start from.
  const RetargetTargets targets = gather_targets(files, body, map, options, res);
  const int64_t NB = options.num_betas > 0 ? std::min<int64_t>(options.num_betas, body.num_betas()) : body.num_betas();
  const RestJointBasis rest = rest_joint_basis(body, NB);
  auto betas0 = torch::zeros({targets.num_files(), NB});
  for (int64_t i = 0; i < std::min<int64_t>(NB, static_cast<int64_t>(options.betas.size())); ++i) betas0.select(1, i).fill_(options.betas[static_cast<size_t>(i)]);
  betas0 = betas0.to(body.device());
  // 3. Rotation transfer (β₀ is the same for every file), and its error.
  const RetargetPose init = transfer_rotations(targets, as24(rest(betas0.narrow(0, 0, 1))[0]));
  {
    torch::NoGradGuard no_grad;
    auto e = (posed_joints(body, rest, targets.seg, betas0, init.R, init.trans).index_select(1, targets.ids) - targets.P).norm(2, -1).mean(1) * 1000.0;
    auto m = targets.per_file_mean(e).to(torch::kCPU);
    for (int64_t f = 0; f < targets.num_files(); ++f) res[static_cast<size_t>(f)].init_mean_mm = m[f].item<double>();
  }
  // 4. The fit; 5. errors and motions.
  const RetargetVariables fitted = fit_global_orientations(targets, rest, init, betas0, options);
  fill_results(files, body, targets, rest, fitted, options, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), res);
  return res;
}

RetargetResult retarget_bvh(const BvhFile& bvh, BodyModelImpl& body, const SkeletonMap& map, const RetargetOptions& options) {
  return retarget_bvh(std::vector<const BvhFile*>{&bvh}, body, map, options)[0];
}

namespace {

/// fn(0 … count − 1) on `workers` threads (this one among them); the first failing index's
/// exception is rethrown once all have run.
void parallel_for(size_t count, int workers, const std::function<void(size_t)>& fn) {
  std::vector<std::exception_ptr> errors(count);
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t i = next++; i < count; i = next++) {
      try {
        fn(i);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (int k = 1; k < std::min<int>(workers, static_cast<int>(count)); ++k) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

/// Files with the same joint map fitted together, in batches of about equal frame counts: at least
/// one per worker, and none much above `frames_per_batch`, so that one iteration's tensors stay in
/// cache (a batch of 50 000 frames fitted 35 % slower per frame than one of 7 000). @return file indices per batch
std::vector<std::vector<size_t>> fit_batches(const std::vector<BvhFile>& parsed, const std::vector<SkeletonMap>& maps, int workers,
                                             int64_t frames_per_batch) {
  std::vector<std::vector<size_t>> batches;
  std::map<std::array<std::string, kSmplJoints>, std::vector<size_t>> by_map;
  for (size_t i = 0; i < parsed.size(); ++i) by_map[maps[i].bvh_joint].push_back(i);
  for (auto& [key, idx] : by_map) {
    int64_t total = 0;
    for (size_t i : idx) total += parsed[i].num_frames;
    const int64_t wanted = std::max<int64_t>(workers, (total + frames_per_batch - 1) / frames_per_batch);
    std::vector<std::vector<size_t>> part(static_cast<size_t>(std::min<int64_t>(wanted, static_cast<int64_t>(idx.size()))));
    std::vector<int64_t> frames(part.size(), 0);
    // Longest files first, each to the batch with the fewest frames so far (LPT scheduling).
    std::stable_sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return parsed[a].num_frames > parsed[b].num_frames; });
    for (size_t i : idx) {
      const size_t k = static_cast<size_t>(std::min_element(frames.begin(), frames.end()) - frames.begin());
      part[k].push_back(i);
      frames[k] += parsed[i].num_frames;
    }
    for (auto& p : part) {
      std::sort(p.begin(), p.end());
      batches.push_back(std::move(p));
    }
  }
  return batches;
}

/// The fitted motions as a raw dataset, with the file name's style and take and the fit errors.
RawDataset imported_dataset(const std::vector<std::string>& files, const std::vector<RetargetResult>& results) {
  RawDataset ds;
  for (size_t i = 0; i < files.size(); ++i) {
    const auto lab = labels_from_file_name(files[i]);
    ds.text_attributes["style"].push_back(lab.style);
    ds.text_attributes["take"].push_back(lab.take);
    ds.attributes["fit_mean_mm"].push_back(results[i].mean_mm);
    ds.attributes["fit_max_mm"].push_back(results[i].max_mm);
    ds.motions.push_back(results[i].motion);
  }
  return ds;
}

}  // namespace

RawDataset import_bvh(const std::vector<std::string>& files, BodyModelImpl& body, const RetargetOptions& options,
                      const std::string& map_json, int jobs, std::vector<RetargetResult>* reports) {
  options.validate();
  if (files.empty()) throw std::invalid_argument("import bvh: no input files");
  // A user map's candidate lists are resolved per file.
  std::optional<std::array<std::vector<std::string>, kSmplJoints>> user_candidates;
  if (!map_json.empty()) user_candidates = SkeletonMap::candidates_from_json(map_json);
  const int workers = std::max(1, std::min<int>(jobs > 0 ? jobs : static_cast<int>(std::thread::hardware_concurrency()), static_cast<int>(files.size())));
  // 1. Parse and choose maps, in parallel.
  std::vector<BvhFile> parsed(files.size());
  std::vector<SkeletonMap> maps(files.size());
  parallel_for(files.size(), workers, [&](size_t i) {
    parsed[i] = load_bvh(files[i]);
    maps[i] = user_candidates ? resolve_skeleton_map(SkeletonMap::json_name(map_json), *user_candidates, parsed[i].joint_names())
                              : detect_skeleton_map(parsed[i]);
  });
  // 2. Fit the batches, in parallel, each on one BLAS thread when there are several.
  const auto batches = fit_batches(parsed, maps, workers, options.frames_per_batch);
  std::vector<RetargetResult> results(files.size());
  ScopedBlasThreads one_blas_thread(batches.size() > 1 ? 1 : std::max(1, blas_threads()));
  parallel_for(batches.size(), workers, [&](size_t k) {
    std::vector<const BvhFile*> group;
    for (size_t i : batches[k]) group.push_back(&parsed[i]);
    auto r = retarget_bvh(group, body, maps[batches[k][0]], options);
    for (size_t g = 0; g < batches[k].size(); ++g) results[batches[k][g]] = std::move(r[g]);
  });
  RawDataset ds = imported_dataset(files, results);
  if (reports) *reports = std::move(results);
  return ds;
}

}  // namespace motionspace
