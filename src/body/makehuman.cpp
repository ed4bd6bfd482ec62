#include "motionspace/body/makehuman.h"

#include <torch/linalg.h>
#include <zlib.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <charconv>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <map>
#include <functional>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>

#include "motionspace/body/lbs.h"
#include "motionspace/body/smpl_skeleton.h"
#include "motionspace/geometry/rotation.h"
#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {
namespace fs = std::filesystem;

constexpr double kDecimetre = 0.1;  // MakeHuman units → metres

/// The whole content of a gzip file.
std::string read_gzip(const std::string& path) {
  gzFile f = gzopen(path.c_str(), "rb");
  if (!f) throw ParseError(path, "", "cannot open file");
  std::string out;
  std::array<char, 1 << 16> buf{};
  int n = 0;
  while ((n = gzread(f, buf.data(), static_cast<unsigned>(buf.size()))) > 0) out.append(buf.data(), static_cast<size_t>(n));
  const bool failed = n < 0;
  gzclose(f);
  if (failed) throw ParseError(path, "", "corrupt gzip data");
  return out;
}

/// Splits text into lines and whitespace-separated tokens, calling `fn(line_number, tokens)`.
template <typename Fn>
void for_each_line(const std::string& text, Fn&& fn) {
  std::istringstream in(text);
  std::string line;
  int64_t n = 0;
  std::vector<std::string_view> tok;
  while (std::getline(in, line)) {
    ++n;
    tok.clear();
    std::string_view s(line);
    size_t i = 0;
    while (i < s.size()) {
      while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
      const size_t b = i;
      while (i < s.size() && !std::isspace(static_cast<unsigned char>(s[i]))) ++i;
      if (i > b) tok.push_back(s.substr(b, i - b));
    }
    if (!tok.empty() && tok[0][0] != '#') fn(n, tok);
  }
}

double to_number(std::string_view t, const std::string& path, int64_t line) {
  double v = 0;
  const char* b = t.data();
  if (!t.empty() && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, t.data() + t.size(), v);
  if (ec != std::errc() || p != t.data() + t.size() || !std::isfinite(v))
    throw ParseError(path, "line " + std::to_string(line), "expected a finite number, got '" + std::string(t.substr(0, 30)) + "'");
  return v;
}

/// The base mesh: all vertices and, per group, its faces (0-based vertex indices).
struct BaseMesh {
  torch::Tensor vertices;  // [V_all,3] MakeHuman units
  std::map<std::string, std::vector<std::vector<int64_t>>> groups;
};

BaseMesh read_base_obj(const std::string& path) {
  BaseMesh m;
  std::vector<float> v;
  std::string group = "default";
  for_each_line(read_file(path), [&](int64_t line, const std::vector<std::string_view>& t) {
    if (t[0] == "v") {
      if (t.size() < 4) throw ParseError(path, "line " + std::to_string(line), "expected 'v x y z'");
      for (int k = 1; k <= 3; ++k) v.push_back(static_cast<float>(to_number(t[static_cast<size_t>(k)], path, line)));
    } else if (t[0] == "g") {
      group = t.size() > 1 ? std::string(t[1]) : "default";
    } else if (t[0] == "f") {
      std::vector<int64_t> f;
      for (size_t k = 1; k < t.size(); ++k) {
        const auto slash = t[k].find('/');
        const double idx = to_number(t[k].substr(0, slash), path, line);
        const int64_t nv = static_cast<int64_t>(v.size() / 3);
        const int64_t i = idx < 0 ? nv + static_cast<int64_t>(idx) : static_cast<int64_t>(idx) - 1;
        if (i < 0 || i >= nv) throw ParseError(path, "line " + std::to_string(line), "face index " + std::to_string(static_cast<int64_t>(idx)) + " outside [1," + std::to_string(nv) + "]");
        f.push_back(i);
      }
      if (f.size() < 3) throw ParseError(path, "line " + std::to_string(line), "a face needs at least 3 vertices");
      m.groups[group].push_back(std::move(f));
    }
  });
  if (v.empty()) throw ParseError(path, "", "no vertices");
  m.vertices = torch::tensor(v).view({-1, 3});
  return m;
}

/// A target file: vertex offsets, dense [V_all,3].
torch::Tensor read_target(const std::string& path, int64_t V) {
  auto d = torch::zeros({V, 3});
  auto a = d.accessor<float, 2>();
  for_each_line(read_gzip(path), [&](int64_t line, const std::vector<std::string_view>& t) {
    if (t.size() < 4) throw ParseError(path, "line " + std::to_string(line), "expected 'index dx dy dz'");
    const double i = to_number(t[0], path, line);
    if (i < 0 || i >= static_cast<double>(V) || i != std::floor(i))
      throw ParseError(path, "line " + std::to_string(line), "vertex index " + std::string(t[0]) + " outside [0," + std::to_string(V) + ")");
    for (int k = 0; k < 3; ++k) a[static_cast<int64_t>(i)][k] = static_cast<float>(to_number(t[static_cast<size_t>(k) + 1], path, line));
  });
  return d;
}

/// Piecewise-linear weights of a modifier value over its targets (MakeHuman's macro parts).
/// @param[in] x value in [0,1] @param[in] knots values at which each target has weight 1
std::vector<double> modifier_weights(double x, const std::vector<double>& knots) {
  std::vector<double> w(knots.size(), 0.0);
  if (x <= knots.front()) {
    w.front() = 1.0;
    return w;
  }
  for (size_t i = 0; i + 1 < knots.size(); ++i) {
    if (x <= knots[i + 1]) {
      const double t = (x - knots[i]) / (knots[i + 1] - knots[i]);
      w[i] = 1.0 - t;
      w[i + 1] = t;
      return w;
    }
  }
  w.back() = 1.0;
  return w;
}

/// One macro setting of a sampled body.
struct Macro {
  double gender, age, muscle, weight, height, proportions;
  std::array<double, 3> race;  // african, asian, caucasian
};

/// A combined macro target and how its weight follows from the modifiers.
struct MacroTarget {
  std::string file;
  int gender, age, muscle, weight;  // indices into the modifier weight vectors (−1 = not involved)
  int extra_kind = 0;               // 0 none, 1 height, 2 proportions, 3 race
  int extra = 0;                    // which side / race
};

const std::vector<std::string> kGenders = {"female", "male"};
const std::vector<std::string> kAges = {"baby", "child", "young", "old"};
const std::vector<double> kAgeKnots = {0.0, 0.1875, 0.5, 1.0};
const std::vector<std::string> kLevels3m = {"minmuscle", "averagemuscle", "maxmuscle"};
const std::vector<std::string> kLevels3w = {"minweight", "averageweight", "maxweight"};
const std::vector<double> kThreeKnots = {0.0, 0.5, 1.0};
const std::vector<std::string> kRaces = {"african", "asian", "caucasian"};

/// Weight of a combined target for one macro setting (product over its modifiers).
double target_weight(const MacroTarget& t, const Macro& m) {
  const auto g = modifier_weights(m.gender, {0.0, 1.0});
  const auto a = modifier_weights(m.age, kAgeKnots);
  double w = g[static_cast<size_t>(t.gender)] * a[static_cast<size_t>(t.age)];
  if (t.extra_kind == 3) return w * m.race[static_cast<size_t>(t.extra)];
  w *= modifier_weights(m.muscle, kThreeKnots)[static_cast<size_t>(t.muscle)] * modifier_weights(m.weight, kThreeKnots)[static_cast<size_t>(t.weight)];
  if (t.extra_kind == 1) {  // minheight below 0.5, maxheight above
    w *= t.extra == 0 ? std::max(0.0, 1.0 - 2.0 * m.height) : std::max(0.0, 2.0 * m.height - 1.0);
  } else if (t.extra_kind == 2) {  // uncommon below 0.5, ideal above
    w *= t.extra == 0 ? std::max(0.0, 1.0 - 2.0 * m.proportions) : std::max(0.0, 2.0 * m.proportions - 1.0);
  }
  return w;
}

/// Every combined macro target an adult sample can use (ages child, young, old).
std::vector<MacroTarget> macro_targets(const std::string& dir) {
  std::vector<MacroTarget> out;
  auto add = [&](const std::string& rel, MacroTarget t) {
    t.file = (fs::path(dir) / rel).string();
    if (!fs::exists(t.file)) throw ParseError(t.file, "", "missing macro target");
    out.push_back(t);
  };
  for (int g = 0; g < 2; ++g)
    for (int a = 1; a < 4; ++a) {
      add(kRaces[0] + "-" + kGenders[static_cast<size_t>(g)] + "-" + kAges[static_cast<size_t>(a)] + ".target.gz", {"", g, a, -1, -1, 3, 0});
      add(kRaces[1] + "-" + kGenders[static_cast<size_t>(g)] + "-" + kAges[static_cast<size_t>(a)] + ".target.gz", {"", g, a, -1, -1, 3, 1});
      add(kRaces[2] + "-" + kGenders[static_cast<size_t>(g)] + "-" + kAges[static_cast<size_t>(a)] + ".target.gz", {"", g, a, -1, -1, 3, 2});
      for (int mu = 0; mu < 3; ++mu)
        for (int we = 0; we < 3; ++we) {
          const std::string base = kGenders[static_cast<size_t>(g)] + "-" + kAges[static_cast<size_t>(a)] + "-" + kLevels3m[static_cast<size_t>(mu)] + "-" + kLevels3w[static_cast<size_t>(we)];
          add("universal-" + base + ".target.gz", {"", g, a, mu, we, 0, 0});
          add("height/" + base + "-minheight.target.gz", {"", g, a, mu, we, 1, 0});
          add("height/" + base + "-maxheight.target.gz", {"", g, a, mu, we, 1, 1});
          add("proportions/" + base + "-uncommonproportions.target.gz", {"", g, a, mu, we, 2, 0});
          add("proportions/" + base + "-idealproportions.target.gz", {"", g, a, mu, we, 2, 1});
        }
    }
  return out;
}

/// game_engine bone whose head is each SMPL joint; SMPL's hands at the middle finger's base.
const std::array<const char*, kSmplJoints> kJointBones = {
    "pelvis", "thigh_l", "thigh_r", "spine_01", "calf_l", "calf_r", "spine_02", "foot_l", "foot_r", "spine_03", "ball_l", "ball_r",
    "neck_01", "clavicle_l", "clavicle_r", "head", "upperarm_l", "upperarm_r", "lowerarm_l", "lowerarm_r", "hand_l", "hand_r",
    "middle_01_l", "middle_01_r"};

/// SMPL joint whose weights a game_engine bone's weights join.
int bone_to_joint(const std::string& bone) {
  for (int j = 0; j < 22; ++j)
    if (bone == kJointBones[static_cast<size_t>(j)]) return j;
  for (const char* f : {"thumb", "index", "middle", "ring", "pinky"})
    if (bone.rfind(f, 0) == 0) return bone.back() == 'l' ? 22 : 23;
  if (bone == "Root") return 0;
  return -1;
}

}  // namespace

void MakeHumanOptions::validate() const {
  auto fail = [](const std::string& m) { throw std::invalid_argument("makehuman: " + m); };
  if (shape_dims < 1) fail("shape_dims must be >= 1");
  if (samples < shape_dims + 2) fail("samples must exceed shape_dims + 1");
  if (heldout < 1) fail("heldout must be >= 1");
  if (!(age_min >= 0.1875 && age_max <= 1.0 && age_min < age_max)) fail("need 0.1875 <= age_min < age_max <= 1 (child to old)");
  if (regressor_vertices < 4) fail("regressor_vertices must be >= 4");
}

std::string MakeHumanReport::brief_report() const {
  double first = 0, all = 0;
  for (size_t k = 0; k < explained_variance.size(); ++k) {
    all += explained_variance[k];
    if (k == 0) first = explained_variance[k];
  }
  return fmt::format("makehuman body: {} vertices, {} faces ({} boundary edges in {} loops); {} shape components explain {:.2f} % "
                     "of the sampled variance (first {:.1f} %); held-out bodies: PCA error mean {:.2f} mm, max {:.2f} mm; "
                     "joint regressor error {:.2f} mm; built in {:.1f} s",
                     vertices, faces, boundary_edges, boundary_loops, explained_variance.size(), 100 * all, 100 * first, heldout_pca_mm,
                     heldout_pca_max_mm, regressor_mm, seconds);
}

namespace {

/// The base mesh's "body" group: its vertices (in file order) and triangles.
struct BodyGroup {
  std::vector<int64_t> body_of;        ///< [V_all] index among the body vertices, −1 outside
  std::vector<int64_t> body_vertices;  ///< [V] base-mesh index of each body vertex
  torch::Tensor faces;                 ///< [F,3] over the body vertices
  int64_t size() const { return static_cast<int64_t>(body_vertices.size()); }
};

/// Step 1: the body group's vertices and triangles.
BodyGroup body_group(const BaseMesh& base, const std::string& obj) {
  if (!base.groups.count("body")) throw ParseError(obj, "g body", "no 'body' group");
  BodyGroup g;
  g.body_of.assign(static_cast<size_t>(base.vertices.size(0)), -1);
  for (const auto& f : base.groups.at("body"))
    for (int64_t i : f)
      if (g.body_of[static_cast<size_t>(i)] < 0) {
        g.body_of[static_cast<size_t>(i)] = g.size();
        g.body_vertices.push_back(i);
      }
  // Keep the file's vertex order (the body vertices come first in HM08).
  std::sort(g.body_vertices.begin(), g.body_vertices.end());
  for (size_t k = 0; k < g.body_vertices.size(); ++k) g.body_of[static_cast<size_t>(g.body_vertices[k])] = static_cast<int64_t>(k);
  std::vector<int64_t> tri;
  for (const auto& f : base.groups.at("body"))
    for (size_t k = 1; k + 1 < f.size(); ++k)
      tri.insert(tri.end(), {g.body_of[static_cast<size_t>(f[0])], g.body_of[static_cast<size_t>(f[k])], g.body_of[static_cast<size_t>(f[k + 1])]});
  g.faces = torch::tensor(tri, torch::kLong).view({-1, 3});
  return g;
}

/// One random setting of the macro modifiers.
Macro draw_macro(std::mt19937_64& rng, const MakeHumanOptions& options) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  Macro m;
  m.gender = U(rng);
  m.age = options.age_min + (options.age_max - options.age_min) * U(rng);
  m.muscle = 0.1 + 0.8 * U(rng);
  m.weight = 0.1 + 0.8 * U(rng);
  // Height: MakeHuman's extreme height targets give 1.3 m and 2.4 m (young male); σ = 0.06 of
  // the modifier is about ±9 cm of stature, near the spread of adult statures within a sex.
  m.height = std::clamp(0.5 + 0.06 * N(rng), 0.0, 1.0);
  m.proportions = 0.25 + 0.75 * U(rng);
  std::gamma_distribution<double> G(1.0, 1.0);  // race fractions ~ Dirichlet(1,1,1)
  double sum = 0;
  for (double& r : m.race) sum += (r = G(rng));
  for (double& r : m.race) r /= sum;
  return m;
}

/// Step 2: bodies sampled over the macro modifiers (training, then held-out samples).
/// @return every base-mesh vertex of every sample [S,V_all,3], metres
torch::Tensor sample_macro_bodies(const BaseMesh& base, const std::string& macro_dir, const MakeHumanOptions& options) {
  const int64_t V_all = base.vertices.size(0);
  const auto targets = macro_targets(macro_dir);
  auto D = torch::empty({static_cast<int64_t>(targets.size()), V_all * 3});
  for (size_t t = 0; t < targets.size(); ++t) D[static_cast<int64_t>(t)].copy_(read_target(targets[t].file, V_all).view({-1}));
  const int64_t S = options.samples + options.heldout;
  std::mt19937_64 rng(options.seed);
  auto Wt = torch::zeros({S, static_cast<int64_t>(targets.size())}, torch::kDouble);
  auto wa = Wt.accessor<double, 2>();
  for (int64_t s = 0; s < S; ++s) {
    const Macro m = draw_macro(rng, options);
    for (size_t t = 0; t < targets.size(); ++t) wa[s][static_cast<int64_t>(t)] = target_weight(targets[t], m);
  }
  // [S,T] × [T,V_all·3] -> [S,V_all,3]
  return ((base.vertices.view({1, -1}) + torch::matmul(Wt.to(torch::kFloat), D)) * kDecimetre).view({S, V_all, 3});
}

/// Step 3: the averaging matrix [24,V_all] that places each joint where the rig puts its bone head.
torch::Tensor rig_joint_selector(const std::string& rig_path, const BaseMesh& base, const std::string& obj) {
  const int64_t V_all = base.vertices.size(0);
  const auto rig = nlohmann::json::parse(read_file(rig_path), nullptr, false);
  if (rig.is_discarded() || !rig.is_object()) throw ParseError(rig_path, "", "invalid JSON");
  auto Jsel = torch::zeros({kSmplJoints, V_all});
  for (int j = 0; j < kSmplJoints; ++j) {
    const std::string bone = kJointBones[static_cast<size_t>(j)];
    if (!rig.contains(bone) || !rig[bone].contains("head")) throw ParseError(rig_path, bone, "missing bone (expected the game_engine rig)");
    const auto& head = rig[bone]["head"];
    std::vector<int64_t> idx;
    const std::string strategy = head.value("strategy", "");
    if (strategy == "CUBE") {
      const std::string cube = head.value("cube_name", "");
      if (!base.groups.count(cube)) throw ParseError(obj, "g " + cube, "joint cube of bone '" + bone + "' not in the base mesh");
      for (const auto& f : base.groups.at(cube)) idx.insert(idx.end(), f.begin(), f.end());
      std::sort(idx.begin(), idx.end());
      idx.erase(std::unique(idx.begin(), idx.end()), idx.end());
    } else if (strategy == "MEAN") {
      for (const auto& i : head.at("vertex_indices")) idx.push_back(i.get<int64_t>());
    } else {
      throw ParseError(rig_path, bone + ".head.strategy", "expected CUBE or MEAN, got '" + strategy + "'");
    }
    for (int64_t i : idx) {
      if (i < 0 || i >= V_all) throw ParseError(rig_path, bone, "vertex index outside the base mesh");
      Jsel[j][i] = 1.0f / static_cast<float>(idx.size());
    }
  }
  return Jsel;
}

/// Step 4: the rig's skinning weights merged onto the 24 joints, normalised. @return W [V,24]
torch::Tensor skinning_weights(const std::string& weights_path, const BodyGroup& body, int64_t V_all) {
  const auto wj = nlohmann::json::parse(read_file(weights_path), nullptr, false);
  if (wj.is_discarded() || !wj.contains("weights")) throw ParseError(weights_path, "weights", "missing key");
  auto W = torch::zeros({body.size(), kSmplJoints});
  auto a = W.accessor<float, 2>();
  for (const auto& [bone, list] : wj["weights"].items()) {
    const int j = bone_to_joint(bone);
    if (j < 0) throw ParseError(weights_path, "weights." + bone, "bone not mapped to an SMPL joint");
    for (const auto& e : list) {
      const int64_t i = e.at(0).get<int64_t>();
      if (i < 0 || i >= V_all) throw ParseError(weights_path, "weights." + bone, "vertex index outside the base mesh");
      if (body.body_of[static_cast<size_t>(i)] >= 0) a[body.body_of[static_cast<size_t>(i)]][j] += e.at(1).get<float>();
    }
  }
  auto wsum = W.sum(1, true);
  if ((wsum <= 0).any().item<bool>()) throw ParseError(weights_path, "weights", "some body vertices have no weight");
  return W / wsum;
}

/// Step 5: A-pose → T-pose, shoulders, elbows and wrists turned so each arm bone points along ±X.
/// @param[in] X_A [S,V,3] @param[in] J_A [S,24,3] @return {X_T [S,V,3], J_T [S,24,3]}
std::pair<torch::Tensor, torch::Tensor> to_t_pose(const torch::Tensor& X_A, const torch::Tensor& J_A, const torch::Tensor& W,
                                                  const std::vector<int64_t>& parents) {
  const int64_t S = X_A.size(0);
  auto R = torch::eye(3).expand({S, kSmplJoints, 3, 3}).clone();
  for (int side = 0; side < 2; ++side) {
    auto target = torch::tensor({side == 0 ? 1.0f : -1.0f, 0.0f, 0.0f}).expand({S, 3});
    const int chain[3] = {16 + side, 18 + side, 20 + side}, child[3] = {18 + side, 20 + side, 22 + side};
    auto Gp = torch::eye(3).expand({S, 3, 3});  // collar and spine stay at rest
    for (int k = 0; k < 3; ++k) {
      auto a = torch::matmul(Gp, (J_A.select(1, child[k]) - J_A.select(1, chain[k])).unsqueeze(-1)).squeeze(-1);
      auto G = torch::matmul(rotation_between(a, target), Gp);
      R.select(1, chain[k]).copy_(torch::matmul(Gp.transpose(-1, -2), G));
      Gp = G;
    }
  }
  auto rt = rigid_transform(R, J_A, parents);
  return {skin(X_A, W, rt.A), rt.posed_joints};
}

/// Step 6: PCA of the T-posed training samples (template and scaled shape directions in `d`);
/// the held-out samples measure it.
void fit_shape_space(const torch::Tensor& X_T, const MakeHumanOptions& options, BodyModelData& d, MakeHumanReport& rep) {
  const int64_t St = options.samples, K = options.shape_dims, V = X_T.size(1);
  auto Xtr = X_T.narrow(0, 0, St).reshape({St, -1}).to(torch::kDouble);
  auto Xho = X_T.narrow(0, St, options.heldout).reshape({options.heldout, -1}).to(torch::kDouble);
  auto mean = Xtr.mean(0);
  auto [Uu, Sv, Vh] = torch::linalg::svd(Xtr - mean, /*full_matrices=*/false, c10::nullopt);
  auto var = Sv.pow(2);
  auto frac = (var / var.sum()).narrow(0, 0, K).to(torch::kCPU);
  auto comps = Vh.narrow(0, 0, K);  // [K,V·3]
  auto std_k = Sv.narrow(0, 0, K) / std::sqrt(static_cast<double>(St - 1));
  auto c = torch::matmul(Xho - mean, comps.t());
  auto err = ((mean + torch::matmul(c, comps)) - Xho).view({options.heldout, V, 3}).norm(2, -1) * 1000.0;
  rep.heldout_pca_mm = err.mean().item<double>();
  rep.heldout_pca_max_mm = err.max().item<double>();
  d.v_template = mean.view({V, 3}).to(torch::kFloat).contiguous();
  d.shapedirs = (comps * std_k.unsqueeze(1)).t().reshape({V, 3, K}).to(torch::kFloat).contiguous();
  for (int64_t k = 0; k < K; ++k) {
    rep.explained_variance.push_back(frac[k].item<double>());
    d.shape_names.push_back(fmt::format("pc{} ({:.1f} % of the sampled variance)", k + 1, 100 * frac[k].item<double>()));
  }
}

/// Step 7: the joint regressor, affine weights over the nearest body vertices of each joint, least
/// squares over the training samples; the held-out samples measure it. @return [24,V]
torch::Tensor fit_joint_regressor(const torch::Tensor& X_T, const torch::Tensor& J_T, const MakeHumanOptions& options, MakeHumanReport& rep) {
  const int64_t St = options.samples, V = X_T.size(1);
  auto Jreg = torch::zeros({kSmplJoints, V});
  auto Xs = X_T.narrow(0, 0, St).to(torch::kDouble), Js = J_T.narrow(0, 0, St).to(torch::kDouble);
  auto Jmean = Js.mean(0);  // [24,3]
  auto Vmean = Xs.mean(0);  // [V,3]
  const int64_t n = options.regressor_vertices;
  const double lambda = 1e4 * static_cast<double>(St), ridge = 1e-6 * static_cast<double>(St);
  for (int j = 0; j < kSmplJoints; ++j) {
    auto nn = std::get<1>((Vmean - Jmean[j]).norm(2, -1).topk(n, 0, /*largest=*/false));  // [n]
    auto A = Xs.index_select(1, nn).permute({0, 2, 1}).reshape({St * 3, n});          // rows (s,c), cols k
    auto b = Js.select(1, j).reshape({St * 3});
    auto ones = torch::ones({n}, torch::kDouble);
    auto M = torch::matmul(A.t(), A) + ridge * torch::eye(n, torch::kDouble) + lambda * torch::outer(ones, ones);
    auto rhs = torch::matmul(A.t(), b) + lambda * ones;
    auto w = torch::linalg::solve(M, rhs, /*left=*/true);
    Jreg[j].index_put_({nn}, w.to(torch::kFloat));
  }
  auto pred = torch::einsum("jv,svc->sjc", {Jreg, X_T.narrow(0, St, options.heldout)});
  rep.regressor_mm = (pred - J_T.narrow(0, St, options.heldout)).norm(2, -1).mean().item<double>() * 1000.0;
  return Jreg;
}

/// Step 8: the mesh boundary (holes) into the report: edges used by one triangle, and their loops.
void measure_boundary(const torch::Tensor& faces, int64_t V, MakeHumanReport& rep) {
  std::map<std::pair<int64_t, int64_t>, int> edges;
  auto fa = faces.accessor<int64_t, 2>();
  for (int64_t f = 0; f < faces.size(0); ++f)
    for (int k = 0; k < 3; ++k) {
      int64_t a = fa[f][k], b = fa[f][(k + 1) % 3];
      ++edges[{std::min(a, b), std::max(a, b)}];
    }
  std::vector<int64_t> parent(static_cast<size_t>(V));
  for (int64_t i = 0; i < V; ++i) parent[static_cast<size_t>(i)] = i;
  std::function<int64_t(int64_t)> find = [&](int64_t x) {
    return parent[static_cast<size_t>(x)] == x ? x : parent[static_cast<size_t>(x)] = find(parent[static_cast<size_t>(x)]);
  };
  std::set<int64_t> loop_vertices;
  for (const auto& [e, count] : edges)
    if (count == 1) {
      ++rep.boundary_edges;
      parent[static_cast<size_t>(find(e.first))] = find(e.second);
      loop_vertices.insert(e.first);
      loop_vertices.insert(e.second);
    }
  std::set<int64_t> roots;
  for (int64_t v : loop_vertices) roots.insert(find(v));
  rep.boundary_loops = static_cast<int64_t>(roots.size());
}

}  // namespace

BodyModelData build_makehuman_body(const std::string& assets, const MakeHumanOptions& options, MakeHumanReport* report) {
  options.validate();
  const auto t0 = std::chrono::steady_clock::now();
  torch::NoGradGuard no_grad;
  MakeHumanReport rep;
  const std::string obj = (fs::path(assets) / "3dobjs" / "base.obj").string();
  const std::string rig_path = (fs::path(assets) / "rigs" / "standard" / "rig.game_engine.json").string();
  const std::string weights_path = (fs::path(assets) / "rigs" / "standard" / "weights.game_engine.json").string();
  const std::string macro_dir = (fs::path(assets) / "targets" / "macrodetails").string();

  // 1.–5. The body group, sampled bodies, their joints and weights, in the T-pose.
  const BaseMesh base = read_base_obj(obj);
  const BodyGroup body = body_group(base, obj);
  BodyModelData d;
  d.kind = "makehuman";
  d.weights = skinning_weights(weights_path, body, base.vertices.size(0));
  d.parents.assign(kSmplParents.begin(), kSmplParents.end());
  torch::Tensor X_T, J_T;  // [S,V,3], [S,24,3]
  {  // the A-pose samples (hundreds of MB) only until the T-pose
    const auto X_all = sample_macro_bodies(base, macro_dir, options);                              // [S,V_all,3]
    const auto J_A = torch::einsum("jv,svc->sjc", {rig_joint_selector(rig_path, base, obj), X_all});  // [S,24,3]
    const auto X_A = X_all.index_select(1, torch::tensor(body.body_vertices, torch::kLong)).contiguous();  // [S,V,3]
    std::tie(X_T, J_T) = to_t_pose(X_A, J_A, d.weights, d.parents);
  }
  // 6.–7. Shape space and joint regressor.
  fit_shape_space(X_T, options, d, rep);
  d.J_regressor = fit_joint_regressor(X_T, J_T, options, rep);
  d.faces = body.faces;
  for (const char* name : kSmplJointNames) d.joint_names.emplace_back(name);
  d.validate();
  // 8. Report.
  measure_boundary(body.faces, body.size(), rep);
  rep.vertices = body.size();
  rep.faces = body.faces.size(0);
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (report) *report = rep;
  return d;
}

}  // namespace motionspace
