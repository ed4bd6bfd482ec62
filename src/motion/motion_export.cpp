#include "motionspace/motion/motion_export.h"

#include <tiny_gltf.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/mesh_io.h"
#include "motionspace/io/npz.h"

namespace motionspace {
namespace {

/// Appends raw bytes of a CPU tensor to the buffer (4-byte aligned) and adds a view + accessor.
int add_accessor(tinygltf::Model& m, const torch::Tensor& t_in, int component, int type, int target, bool minmax = false) {
  auto t = t_in.contiguous().to(torch::kCPU);
  auto& buf = m.buffers[0].data;
  while (buf.size() % 4) buf.push_back(0);
  const size_t offset = buf.size();
  const size_t bytes = static_cast<size_t>(t.numel() * t.element_size());
  buf.resize(offset + bytes);
  std::memcpy(buf.data() + offset, t.data_ptr(), bytes);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = offset;
  view.byteLength = bytes;
  if (target) view.target = target;
  m.bufferViews.push_back(view);
  tinygltf::Accessor acc;
  acc.bufferView = static_cast<int>(m.bufferViews.size() - 1);
  acc.componentType = component;
  acc.type = type;
  const int64_t width = type == TINYGLTF_TYPE_SCALAR ? 1 : type == TINYGLTF_TYPE_VEC3 ? 3 : type == TINYGLTF_TYPE_VEC4 ? 4 : 16;
  acc.count = static_cast<size_t>(t.numel() / width);
  if (minmax) {
    auto f = t.to(torch::kDouble).view({-1, width});
    auto lo = std::get<0>(f.min(0)), hi = std::get<0>(f.max(0));
    for (int64_t i = 0; i < width; ++i) {
      acc.minValues.push_back(lo[i].item<double>());
      acc.maxValues.push_back(hi[i].item<double>());
    }
  }
  m.accessors.push_back(acc);
  return static_cast<int>(m.accessors.size() - 1);
}

constexpr double kRadiansToDegrees = 57.29577951308232;

/// SMPL's joints in depth-first order (children in index order): the order a BVH lists them in.
std::vector<int64_t> depth_first_joints() {
  std::vector<int64_t> order, open = {0};
  while (!open.empty()) {
    const int64_t j = open.back();
    open.pop_back();
    order.push_back(j);
    for (int64_t c = kSmplJoints - 1; c > j; --c)
      if (kSmplParents[static_cast<size_t>(c)] == j) open.push_back(c);
  }
  return order;
}

/// Adds 2π·k to each frame's angle so that no step between frames exceeds π (the rotation is the
/// same, and tools that interpolate the channels do not spin). @param[in] angle [T,K] @return [T,K]
torch::Tensor unwrap_columns(const torch::Tensor& angle) {
  if (angle.size(0) < 2) return angle.clone();
  auto step = angle.narrow(0, 1, angle.size(0) - 1) - angle.narrow(0, 0, angle.size(0) - 1);
  auto turns = torch::round(step / (2 * M_PI));
  return angle - 2 * M_PI * torch::cat({torch::zeros_like(angle.narrow(0, 0, 1)), turns.cumsum(0)});
}

/// The BVH hierarchy of the 24 SMPL joints in `order` with OFFSETs from the rest joints. @param[in] J_rest [24,3] in the file's unit
std::vector<BvhJoint> smpl_bvh_hierarchy(const std::vector<int64_t>& order, const torch::Tensor& J_rest) {
  std::vector<int64_t> position_of(kSmplJoints);
  for (size_t k = 0; k < order.size(); ++k) position_of[static_cast<size_t>(order[k])] = static_cast<int64_t>(k);
  auto offset_of = [&](int64_t j, int64_t parent) {
    auto d = (J_rest[j] - J_rest[parent]).to(torch::kDouble);
    return std::array<double, 3>{d[0].item<double>(), d[1].item<double>(), d[2].item<double>()};
  };
  const std::vector<BvhChannel> rotation = {BvhChannel::kZrotation, BvhChannel::kXrotation, BvhChannel::kYrotation};
  std::vector<BvhJoint> joints;
  int column = 0;
  for (const int64_t j : order) {
    BvhJoint joint;
    joint.name = kSmplJointNames[static_cast<size_t>(j)];
    const int parent = kSmplParents[static_cast<size_t>(j)];
    if (parent >= 0) {
      joint.parent = static_cast<int>(position_of[static_cast<size_t>(parent)]);
      joint.offset = offset_of(j, parent);
      joint.channels = rotation;
    } else {
      joint.channels = {BvhChannel::kXposition, BvhChannel::kYposition, BvhChannel::kZposition};
      joint.channels.insert(joint.channels.end(), rotation.begin(), rotation.end());
    }
    joint.first_channel = column;
    column += static_cast<int>(joint.channels.size());
    joints.push_back(joint);
  }
  return joints;
}

/// `hierarchy` with an End Site after each leaf, half the leaf's bone beyond it; parents reindexed.
std::vector<BvhJoint> with_end_sites(const std::vector<BvhJoint>& hierarchy) {
  std::vector<bool> has_child(hierarchy.size(), false);
  for (const auto& j : hierarchy)
    if (j.parent >= 0) has_child[static_cast<size_t>(j.parent)] = true;
  std::vector<BvhJoint> out;
  std::vector<int> new_index(hierarchy.size());
  for (size_t i = 0; i < hierarchy.size(); ++i) {
    BvhJoint joint = hierarchy[i];
    if (joint.parent >= 0) joint.parent = new_index[static_cast<size_t>(joint.parent)];
    new_index[i] = static_cast<int>(out.size());
    out.push_back(joint);
    if (has_child[i]) continue;
    BvhJoint end;
    end.name = joint.name + "_end";
    end.parent = new_index[i];
    end.end_site = true;
    for (int k = 0; k < 3; ++k) end.offset[static_cast<size_t>(k)] = 0.5 * joint.offset[static_cast<size_t>(k)];
    out.push_back(end);
  }
  return out;
}

}  // namespace

void BvhExportOptions::validate() const {
  if (unit != "m" && unit != "cm") throw std::invalid_argument("BvhExportOptions.unit: expected 'm' or 'cm', got '" + unit + "'");
}

BvhFile motion_to_bvh(BodyModelImpl& body, const RawMotion& motion, const BvhExportOptions& options) {
  options.validate();
  motion.validate("motion_to_bvh");
  TORCH_CHECK(body.num_joints() == kSmplJoints && motion.poses.size(1) == kSmplJoints, "motion_to_bvh: expected a 24-joint body and poses [T,24,3], got ",
              body.num_joints(), " joints and poses ", motion.poses.sizes());
  torch::NoGradGuard no_grad;
  const double scale = options.unit == "cm" ? 100.0 : 1.0;
  const int64_t T = motion.num_frames();
  auto betas = motion.betas.to(body.device()).unsqueeze(0).narrow(1, 0, std::min<int64_t>(motion.betas.size(0), body.num_betas()));
  auto J_rest = (body.rest_joints(betas)[0].to(torch::kCPU, torch::kDouble) * scale).contiguous();  // [24,3]
  const auto order = depth_first_joints();
  BvhFile bvh;
  bvh.joints = with_end_sites(smpl_bvh_hierarchy(order, J_rest));
  bvh.num_channels = 3 + 3 * kSmplJoints;
  bvh.num_frames = T;
  bvh.frame_time = 1.0 / motion.fps;
  // One row per frame: root position, then Z, X, Y angles per joint in file order.
  auto order_t = torch::tensor(order, torch::kLong);
  auto angles = matrix_to_euler_zxy(axis_angle_to_matrix(motion.poses.to(torch::kCPU, torch::kDouble).index_select(1, order_t)));  // [T,24,3]
  angles.select(2, 0).copy_(unwrap_columns(angles.select(2, 0)));
  angles.select(2, 2).copy_(unwrap_columns(angles.select(2, 2)));
  auto root = motion.trans.to(torch::kCPU, torch::kDouble) * scale + J_rest[0];  // [T,3]
  auto rows = torch::cat({root, (angles * kRadiansToDegrees).reshape({T, -1})}, 1).contiguous();
  bvh.frames.assign(rows.data_ptr<double>(), rows.data_ptr<double>() + rows.numel());
  return bvh;
}

void write_bvh(const std::string& path, BodyModelImpl& body, const RawMotion& motion, const BvhExportOptions& options) {
  save_bvh(path, motion_to_bvh(body, motion, options));
}

void write_amass_npz(const std::string& path, const AnchoredMotion& motion, double fps) {
  auto played = playback(motion, fps);
  const int64_t T = played.num_frames(), N = motion.num_anchors();
  auto anchor_R = rotation_6d_to_matrix(motion.theta.to(torch::kCPU));
  NpzWriter w;
  w.add("poses", played.poses.reshape({T, -1}).to(torch::kDouble));
  w.add("trans", played.trans.to(torch::kDouble));
  w.add("betas", motion.betas.to(torch::kDouble));
  w.add_string("gender", "neutral");
  w.add("mocap_framerate", torch::tensor(fps, torch::kDouble));
  w.add("anchor_tau", motion.tau.to(torch::kDouble));
  w.add("anchor_poses", matrix_to_axis_angle(anchor_R).reshape({N, -1}).to(torch::kDouble));
  w.add("anchor_trans", motion.gamma.to(torch::kDouble));
  w.add_string("up_axis", "y");
  w.add_string("label", motion.label);
  w.save(path);
}

namespace {

/// Node indices of the glb: 0 = the skeleton's root, 1 = the skinned mesh (a scene root too:
/// parent transforms do not apply to a skinned mesh), kFirstJointNode.. = the joints.
constexpr int kFirstJointNode = 2;

/// Appends the body shaped by β as mesh 0: positions, faces, and the four strongest skinning
/// influences per vertex. @param[in] betas [1,NB] on the body's device
void add_skinned_mesh(tinygltf::Model& m, BodyModelImpl& body, const torch::Tensor& betas) {
  auto v = body.shaped_vertices(betas)[0].to(torch::kCPU).contiguous();
  auto faces = body.faces().to(torch::kCPU, torch::kInt).contiguous();
  auto [top_weights, top_joints] = body.data().weights.topk(4, 1);
  auto weights = (top_weights / top_weights.sum(1, true).clamp_min(1e-12)).to(torch::kFloat).contiguous();
  // UNSIGNED_SHORT in glTF (values < 24); an unused influence (weight 0) names joint 0, as the
  // validator expects.
  auto joints = torch::where(weights > 0, top_joints, torch::zeros_like(top_joints)).to(torch::kShort).contiguous();
  tinygltf::Primitive primitive;
  primitive.attributes["POSITION"] = add_accessor(m, v, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER, true);
  primitive.attributes["JOINTS_0"] = add_accessor(m, joints, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_VEC4, TINYGLTF_TARGET_ARRAY_BUFFER);
  primitive.attributes["WEIGHTS_0"] = add_accessor(m, weights, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, TINYGLTF_TARGET_ARRAY_BUFFER);
  primitive.indices =
      add_accessor(m, faces.flatten(), TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  primitive.mode = TINYGLTF_MODE_TRIANGLES;
  tinygltf::Mesh mesh;
  mesh.name = "body";
  mesh.primitives.push_back(primitive);
  m.meshes.push_back(mesh);
}

/// Appends the root node, the mesh node and one node per joint at its local rest translation.
/// @param[in] J_rest [J,3] rest joints of the shaped body
void add_skeleton_nodes(tinygltf::Model& m, BodyModelImpl& body, const torch::Tensor& J_rest, const std::string& name) {
  const auto& parents = body.parents();
  const auto& names = body.joint_names();
  tinygltf::Node root, mesh_node;
  root.name = name;
  root.children = {kFirstJointNode};
  mesh_node.name = "body";
  mesh_node.mesh = 0;
  mesh_node.skin = 0;
  m.nodes.push_back(root);
  m.nodes.push_back(mesh_node);
  const int64_t J = J_rest.size(0);
  for (int64_t j = 0; j < J; ++j) {
    tinygltf::Node n;
    n.name = names[static_cast<size_t>(j)];
    auto offset = j == 0 ? J_rest[0] : J_rest[j] - J_rest[parents[static_cast<size_t>(j)]];
    n.translation = {offset[0].item<double>(), offset[1].item<double>(), offset[2].item<double>()};
    m.nodes.push_back(n);
  }
  for (int64_t j = 1; j < J; ++j)
    m.nodes[static_cast<size_t>(kFirstJointNode + parents[static_cast<size_t>(j)])].children.push_back(static_cast<int>(kFirstJointNode + j));
}

/// Appends skin 0: the joint nodes, with inverse bind matrices that translate by −J (column-major 4×4).
void add_skin(tinygltf::Model& m, const torch::Tensor& J_rest) {
  const int64_t J = J_rest.size(0);
  auto inverse_bind = torch::eye(4).repeat({J, 1, 1});
  inverse_bind.index_put_({torch::indexing::Slice(), torch::indexing::Slice(0, 3), 3}, -J_rest);
  tinygltf::Skin skin;
  skin.inverseBindMatrices = add_accessor(m, inverse_bind.transpose(1, 2).contiguous(), TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_MAT4, 0);
  for (int64_t j = 0; j < J; ++j) skin.joints.push_back(static_cast<int>(kFirstJointNode + j));
  skin.skeleton = kFirstJointNode;
  m.skins.push_back(skin);
}

/// One linear channel of `animation` from the key times accessor to `values` [N,…] on a node's `path`.
void add_channel(tinygltf::Model& m, tinygltf::Animation& animation, int times, const torch::Tensor& values, int type, int node, const std::string& path) {
  tinygltf::AnimationSampler sampler;
  sampler.input = times;
  sampler.output = add_accessor(m, values.contiguous(), TINYGLTF_COMPONENT_TYPE_FLOAT, type, 0);
  sampler.interpolation = "LINEAR";
  animation.samplers.push_back(sampler);
  tinygltf::AnimationChannel channel;
  channel.sampler = static_cast<int>(animation.samplers.size() - 1);
  channel.target_node = node;
  channel.target_path = path;
  animation.channels.push_back(channel);
}

/// Appends the animation: one key per anchor at τ (the decoded timing), a rotation per joint and
/// the root's translation.
void add_animation(tinygltf::Model& m, const AnchoredMotion& motion, const torch::Tensor& J_rest, const std::string& name) {
  auto q = matrix_to_quaternion(rotation_6d_to_matrix(motion.theta.to(torch::kCPU)));  // [N,J,4] (w,x,y,z)
  auto q_xyzw = torch::cat({q.narrow(2, 1, 3), q.narrow(2, 0, 1)}, 2);               // glTF order
  const int times = add_accessor(m, motion.tau.to(torch::kCPU, torch::kFloat), TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, 0, true);
  tinygltf::Animation animation;
  animation.name = motion.label.empty() ? name : motion.label;
  for (int64_t j = 0; j < J_rest.size(0); ++j)
    add_channel(m, animation, times, q_xyzw.select(1, j), TINYGLTF_TYPE_VEC4, static_cast<int>(kFirstJointNode + j), "rotation");
  add_channel(m, animation, times, motion.gamma.to(torch::kCPU) + J_rest[0], TINYGLTF_TYPE_VEC3, kFirstJointNode, "translation");
  m.animations.push_back(animation);
}

}  // namespace

void write_glb(const std::string& path, BodyModelImpl& body, const AnchoredMotion& motion, const std::string& name) {
  TORCH_CHECK(body.num_joints() == kSmplJoints, "write_glb: expected a 24-joint body, got ", body.num_joints());
  torch::NoGradGuard no_grad;
  auto betas = motion.betas.to(body.device()).unsqueeze(0).narrow(1, 0, std::min<int64_t>(motion.betas.size(0), body.num_betas()));
  auto J_rest = body.rest_joints(betas)[0].to(torch::kCPU).contiguous();  // [24,3]
  tinygltf::Model m;
  m.asset.version = "2.0";
  m.asset.generator = "motionspace";
  m.buffers.resize(1);
  add_skinned_mesh(m, body, betas);
  add_skeleton_nodes(m, body, J_rest, name);
  add_skin(m, J_rest);
  add_animation(m, motion, J_rest, name);
  tinygltf::Scene scene;
  scene.nodes = {0, 1};
  m.scenes.push_back(scene);
  m.defaultScene = 0;
  write_atomically(path, [&](const std::string& tmp) {
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToFile(&m, tmp, true, true, false, true)) throw std::runtime_error(tmp + ": cannot write glb");
  });
}

std::vector<std::string> write_motions(const std::string& dir, const std::string& prefix, const DecodedMotion& m, const torch::Tensor& betas,
                                       const std::vector<std::string>& labels, BodyModelImpl& body, const MotionOutputOptions& o) {
  std::filesystem::create_directories(dir);
  std::vector<std::string> wrote;
  const int64_t S = m.theta.size(0);
  for (int64_t s = 0; s < S; ++s) {
    AnchoredMotion a;
    a.theta = m.theta[s].to(torch::kCPU);
    a.gamma = m.gamma[s].to(torch::kCPU);
    a.tau = m.tau[s].to(torch::kCPU);
    a.betas = betas[s].to(torch::kCPU);
    a.label = s < static_cast<int64_t>(labels.size()) ? labels[static_cast<size_t>(s)] : "";
    char base[64];
    std::snprintf(base, sizeof base, "%s_%03lld", prefix.c_str(), static_cast<long long>(s));
    const std::string stem = (std::filesystem::path(dir) / base).string();
    write_amass_npz(stem + ".npz", a, o.fps);
    wrote.push_back(stem + ".npz");
    if (o.glb) {
      write_glb(stem + ".glb", body, a, base);
      wrote.push_back(stem + ".glb");
    }
    if (o.bvh) {
      write_bvh(stem + ".bvh", body, playback(a, o.fps), o.bvh_format);
      wrote.push_back(stem + ".bvh");
    }
    if (!o.meshes.empty()) {
      torch::NoGradGuard no_grad;
      const auto dev = body.device();
      auto V = anchor_meshes(body, a.theta.unsqueeze(0).to(dev), a.gamma.unsqueeze(0).to(dev),
                             a.betas.unsqueeze(0).narrow(1, 0, std::min<int64_t>(a.betas.size(0), body.num_betas())).to(dev))[0];
      std::filesystem::create_directories(stem + "_anchors");
      for (int64_t i = 0; i < V.size(0); ++i) {
        char n[32];
        std::snprintf(n, sizeof n, "anchor_%03lld.%s", static_cast<long long>(i), o.meshes.c_str());
        write_mesh((std::filesystem::path(stem + "_anchors") / n).string(), V[i], body.faces());
      }
      wrote.push_back(stem + "_anchors/");
    }
  }
  return wrote;
}

std::vector<std::string> write_recording(const std::string& dir, const std::string& stem, const RawMotion& motion, BodyModelImpl& body,
                                         bool glb, bool bvh) {
  std::filesystem::create_directories(dir);
  const auto frames = frames_as_anchors(motion);
  std::vector<std::string> wrote = {(std::filesystem::path(dir) / (stem + ".npz")).string()};
  write_amass_npz(wrote.back(), frames, motion.fps);
  if (glb) {
    wrote.push_back((std::filesystem::path(dir) / (stem + ".glb")).string());
    write_glb(wrote.back(), body, frames, stem);
  }
  if (bvh) {
    wrote.push_back((std::filesystem::path(dir) / (stem + ".bvh")).string());
    write_bvh(wrote.back(), body, motion);
  }
  return wrote;
}

}  // namespace motionspace
