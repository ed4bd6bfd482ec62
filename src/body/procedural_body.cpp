// The procedural body (docs/procedural-body.md): skeleton, field, mesh, rig and shape space
// assembled into a body model.
#include "motionspace/body/procedural_body.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

#include "motionspace/body/smpl_skeleton.h"
#include "procedural_parts.h"

namespace motionspace {
namespace procedural {
namespace {

// Semantic shape deformations, whose PCA is the shape space.
constexpr int kSemantic = 10;
const std::array<const char*, kSemantic> kSemanticNames = {"stature",       "leg_length", "arm_length",     "torso_length",
                                                           "weight",        "limb_girth", "shoulder_width", "hip_width",
                                                           "female_male",   "head_size"};

struct BoneScale {
  double l = 1, gx = 1, gz = 1;  // along the bone axis; radial (x / z for the vertical torso bones)
};

/// Vertices after the semantic deformation `s` (units of one population standard deviation).
std::vector<V3> deform(const std::vector<V3>& v, const std::vector<std::array<double, kSmplJoints>>& W,
                       const std::array<V3, kSmplJoints>& J, const std::array<V3, kSmplJoints>& E,
                       const std::array<double, kSemantic>& s) {
  std::array<BoneScale, kSmplJoints> b{};
  const double fem = s[8];
  auto both = [&](int left, auto fn) { fn(b[static_cast<size_t>(left)]); fn(b[static_cast<size_t>(left + 1)]); };
  // Leg / arm / torso length.
  for (int j : {kLHip, kLKnee}) both(j, [&](BoneScale& x) { x.l *= 1 + 0.04 * s[1]; });
  for (int j : {kLShoulder, kLElbow, kLWrist, kLHand}) both(j, [&](BoneScale& x) { x.l *= 1 + 0.04 * s[2]; });
  for (int j : {kPelvis, kSpine1, kSpine2, kSpine3, kNeck}) b[static_cast<size_t>(j)].l *= 1 + 0.04 * s[3];
  // Weight: torso girth (belly most), limbs and neck a little.
  b[kPelvis].gx *= 1 + 0.06 * s[4]; b[kPelvis].gz *= 1 + 0.07 * s[4];
  b[kSpine1].gx *= 1 + 0.08 * s[4]; b[kSpine1].gz *= 1 + 0.12 * s[4];
  b[kSpine2].gx *= 1 + 0.07 * s[4]; b[kSpine2].gz *= 1 + 0.10 * s[4];
  b[kSpine3].gx *= 1 + 0.05 * s[4]; b[kSpine3].gz *= 1 + 0.06 * s[4];
  b[kNeck].gx *= 1 + 0.06 * s[4]; b[kNeck].gz *= 1 + 0.06 * s[4];
  // Limb girth (and weight, and the female/male axis).
  for (int j : {kLHip, kLKnee, kLShoulder, kLElbow, kLCollar})
    both(j, [&](BoneScale& x) { const double g = (1 + 0.08 * s[5]) * (1 + 0.05 * s[4]) * (1 - 0.03 * fem); x.gx *= g; x.gz *= g; });
  // Shoulder width, hip width, female/male proportions.
  both(kLCollar, [&](BoneScale& x) { x.l *= (1 + 0.10 * s[6]) * (1 - 0.06 * fem); });
  b[kSpine3].gx *= (1 + 0.03 * s[6]) * (1 - 0.03 * fem);
  b[kPelvis].gx *= (1 + 0.06 * s[7]) * (1 + 0.05 * fem);
  b[kSpine2].gx *= 1 - 0.05 * fem;
  // Head size.
  b[kHead].l *= 1 + 0.05 * s[9]; b[kHead].gx *= 1 + 0.05 * s[9]; b[kHead].gz *= 1 + 0.05 * s[9];
  const double global = (1 + 0.045 * s[0]) * (1 - 0.03 * fem);

  // Linear part of each bone transform: S = l·aaᵀ + g·(I − aaᵀ) (torso, head: diag(gx, l, gz)).
  std::array<M3, kSmplJoints> S{};
  for (int j = 0; j < kSmplJoints; ++j) {
    const auto& bs = b[static_cast<size_t>(j)];
    const bool vertical = j == kPelvis || j == kSpine1 || j == kSpine2 || j == kSpine3 || j == kNeck || j == kHead;
    if (vertical) {
      S[static_cast<size_t>(j)].m = {bs.gx, 0, 0, 0, bs.l, 0, 0, 0, bs.gz};
      continue;
    }
    V3 a = E[static_cast<size_t>(j)] - J[static_cast<size_t>(j)];
    a = (1.0 / norm(a)) * a;
    const double aa[3] = {a.x, a.y, a.z};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        S[static_cast<size_t>(j)].m[static_cast<size_t>(3 * r + c)] = bs.l * aa[r] * aa[c] + bs.gx * ((r == c) - aa[r] * aa[c]);
  }
  // New joint locations top-down: c'_j = c'_p + S_p (c_j − c_p).
  std::array<V3, kSmplJoints> Jn{};
  Jn[0] = J[0];
  for (int j = 1; j < kSmplJoints; ++j) {
    const int p = kSmplParents[static_cast<size_t>(j)];
    Jn[static_cast<size_t>(j)] = Jn[static_cast<size_t>(p)] + S[static_cast<size_t>(p)] * (J[static_cast<size_t>(j)] - J[static_cast<size_t>(p)]);
  }
  std::vector<V3> out(v.size());
  for (size_t i = 0; i < v.size(); ++i) {
    V3 q{};
    for (int j = 0; j < kSmplJoints; ++j) {
      const double w = W[i][static_cast<size_t>(j)];
      if (w == 0) continue;
      q = q + w * (Jn[static_cast<size_t>(j)] + S[static_cast<size_t>(j)] * (v[i] - J[static_cast<size_t>(j)]));
    }
    out[i] = J[0] + global * (q - J[0]);
  }
  return out;
}

}  // namespace
}  // namespace procedural

using namespace procedural;

void ProceduralBodyOptions::validate() const {
  if (!(resolution >= 0.006 && resolution <= 0.03))
    throw std::invalid_argument("procedural body: resolution must be in [0.006, 0.03] m, got " + std::to_string(resolution));
  if (relax_iterations < 0 || relax_iterations > 100) throw std::invalid_argument("procedural body: relax_iterations must be in [0, 100]");
  if (weight_smoothing < 0 || weight_smoothing > 200) throw std::invalid_argument("procedural body: weight_smoothing must be in [0, 200]");
}

std::vector<std::string> procedural_semantic_names() { return {kSemanticNames.begin(), kSemanticNames.end()}; }

BodyModelData make_procedural_body(const ProceduralBodyOptions& options) {
  options.validate();
  // 1. Skeleton and field.
  const auto J = rest_joints();
  const auto E = bone_ends(J);
  Field field{body_primitives(J)};
  // 2. Mesh.
  Mesh mesh = surface_nets(field, options.resolution);
  const auto nb = vertex_neighbours(mesh);
  relax(mesh, field, nb, options.relax_iterations);
  const int64_t V = static_cast<int64_t>(mesh.v.size());
  // 3. Skinning weights.
  const auto W = skinning_weights(mesh, field, J, E, nb, options.weight_smoothing);
  // 4. Regressor.
  BodyModelData d;
  d.kind = "procedural";
  d.J_regressor = joint_regressor(mesh, J).to(torch::kFloat);
  // 5. Shape space: central differences of the semantic deformation, then PCA.
  auto D = torch::zeros({V * 3, kSemantic}, torch::kDouble);
  auto acc = D.accessor<double, 2>();
  for (int k = 0; k < kSemantic; ++k) {
    std::array<double, kSemantic> sp{}, sm{};
    sp[static_cast<size_t>(k)] = 1.0;
    sm[static_cast<size_t>(k)] = -1.0;
    const auto vp = deform(mesh.v, W, J, E, sp), vm = deform(mesh.v, W, J, E, sm);
    for (int64_t i = 0; i < V; ++i) {
      const V3 dv = 0.5 * (vp[static_cast<size_t>(i)] - vm[static_cast<size_t>(i)]);
      acc[3 * i][k] = dv.x; acc[3 * i + 1][k] = dv.y; acc[3 * i + 2][k] = dv.z;
    }
  }
  auto [U, Sv, Vh] = at::linalg_svd(D, false);
  // Sign: the largest loading of each component is positive.
  auto loadings = Vh.clone();  // [K,K], row i = semantic mix of component i
  for (int i = 0; i < kSemantic; ++i) {
    const auto row = loadings[i];
    const int64_t big = row.abs().argmax().item<int64_t>();
    if (row[big].item<double>() < 0) {
      loadings[i] = -row;
      U.select(1, i).neg_();
    }
  }
  d.shapedirs = (U * Sv.unsqueeze(0)).view({V, 3, kSemantic}).to(torch::kFloat).contiguous();
  for (int i = 0; i < kSemantic; ++i) {
    std::vector<std::pair<double, int>> mix;
    for (int k = 0; k < kSemantic; ++k) mix.push_back({loadings[i][k].item<double>(), k});
    std::sort(mix.begin(), mix.end(), [](auto a, auto b) { return std::abs(a.first) > std::abs(b.first); });
    std::ostringstream name;
    name.precision(2);
    name << std::fixed;
    for (int q = 0; q < 3; ++q) name << (q ? " " : "") << (mix[q].first >= 0 ? "+" : "") << mix[q].first << "*" << kSemanticNames[static_cast<size_t>(mix[q].second)];
    d.shape_names.push_back(name.str());
  }
  // 6. Pack.
  d.v_template = torch::empty({V, 3}, torch::kFloat);
  auto vt = d.v_template.accessor<float, 2>();
  for (int64_t i = 0; i < V; ++i) {
    vt[i][0] = static_cast<float>(mesh.v[static_cast<size_t>(i)].x);
    vt[i][1] = static_cast<float>(mesh.v[static_cast<size_t>(i)].y);
    vt[i][2] = static_cast<float>(mesh.v[static_cast<size_t>(i)].z);
  }
  d.weights = torch::empty({V, kSmplJoints}, torch::kFloat);
  auto wt = d.weights.accessor<float, 2>();
  for (int64_t i = 0; i < V; ++i)
    for (int j = 0; j < kSmplJoints; ++j) wt[i][j] = static_cast<float>(W[static_cast<size_t>(i)][static_cast<size_t>(j)]);
  d.faces = torch::empty({static_cast<int64_t>(mesh.f.size()), 3}, torch::kLong);
  auto ft = d.faces.accessor<int64_t, 2>();
  for (size_t i = 0; i < mesh.f.size(); ++i)
    for (int c = 0; c < 3; ++c) ft[static_cast<int64_t>(i)][c] = mesh.f[i][static_cast<size_t>(c)];
  d.parents.assign(kSmplParents.begin(), kSmplParents.end());
  d.joint_names.assign(kSmplJointNames.begin(), kSmplJointNames.end());
  d.validate();
  return d;
}

}  // namespace motionspace
