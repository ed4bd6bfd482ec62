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

namespace motionspace {
namespace {

// ---------------------------------------------------------------------------------------------
// Small vector helpers (geometry construction only; all evaluation later is tensor code).
struct V3 {
  double x = 0, y = 0, z = 0;
};
V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V3 operator*(double s, V3 a) { return {s * a.x, s * a.y, s * a.z}; }
double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
double norm(V3 a) { return std::sqrt(dot(a, a)); }
V3 mirror(V3 a) { return {-a.x, a.y, a.z}; }

// 3x3 matrix, row-major.
struct M3 {
  std::array<double, 9> m{};
};
V3 operator*(const M3& A, V3 v) {
  return {A.m[0] * v.x + A.m[1] * v.y + A.m[2] * v.z, A.m[3] * v.x + A.m[4] * v.y + A.m[5] * v.z,
          A.m[6] * v.x + A.m[7] * v.y + A.m[8] * v.z};
}

enum Joint : int {
  kPelvis, kLHip, kRHip, kSpine1, kLKnee, kRKnee, kSpine2, kLAnkle, kRAnkle, kSpine3, kLFoot, kRFoot,
  kNeck, kLCollar, kRCollar, kHead, kLShoulder, kRShoulder, kLElbow, kRElbow, kLWrist, kRWrist, kLHand, kRHand
};

constexpr double kGroundY = -1.19;  // sole height in the rest pose

/// Rest joint locations of the template (SMPL-like proportions, metres, left = +X). Right side mirrored.
std::array<V3, kSmplJoints> rest_joints() {
  std::array<V3, kSmplJoints> J{};
  J[kPelvis] = {0.0, -0.22, 0.0};
  J[kLHip] = {0.085, -0.31, 0.0};
  J[kSpine1] = {0.0, -0.11, -0.01};
  J[kLKnee] = {0.105, -0.70, 0.01};
  J[kSpine2] = {0.0, 0.02, -0.01};
  J[kLAnkle] = {0.11, -1.10, -0.035};
  J[kSpine3] = {0.0, 0.08, 0.0};
  J[kLFoot] = {0.12, -1.165, 0.09};
  J[kNeck] = {0.0, 0.29, -0.02};
  J[kLCollar] = {0.07, 0.21, -0.01};
  J[kHead] = {0.0, 0.37, 0.02};
  J[kLShoulder] = {0.18, 0.23, -0.02};
  J[kLElbow] = {0.44, 0.22, -0.03};
  J[kLWrist] = {0.69, 0.22, -0.03};
  J[kLHand] = {0.775, 0.215, -0.03};
  for (auto [l, r] : std::initializer_list<std::pair<int, int>>{{kLHip, kRHip}, {kLKnee, kRKnee}, {kLAnkle, kRAnkle},
                                                                {kLFoot, kRFoot}, {kLCollar, kRCollar}, {kLShoulder, kRShoulder},
                                                                {kLElbow, kRElbow}, {kLWrist, kRWrist}, {kLHand, kRHand}})
    J[static_cast<size_t>(r)] = mirror(J[static_cast<size_t>(l)]);
  return J;
}

/// End point of each joint's bone segment (its child, or a tip for leaves).
std::array<V3, kSmplJoints> bone_ends(const std::array<V3, kSmplJoints>& J) {
  std::array<V3, kSmplJoints> E{};
  E[kPelvis] = {0.0, -0.16, 0.0};
  E[kSpine1] = J[kSpine2];
  E[kSpine2] = J[kSpine3];
  E[kSpine3] = J[kNeck];
  E[kNeck] = J[kHead];
  E[kHead] = {0.0, 0.53, 0.02};
  const std::array<std::pair<int, V3>, 7> left = {{{kLHip, J[kLKnee]}, {kLKnee, J[kLAnkle]}, {kLAnkle, J[kLFoot]},
                                                   {kLFoot, V3{0.125, -1.17, 0.15}}, {kLCollar, J[kLShoulder]},
                                                   {kLShoulder, J[kLElbow]}, {kLElbow, J[kLWrist]}}};
  for (const auto& [j, e] : left) {
    E[static_cast<size_t>(j)] = e;
    E[static_cast<size_t>(j + 1)] = mirror(e);  // in SMPL order the right joint follows the left one
  }
  E[kLWrist] = J[kLHand];
  E[kRWrist] = J[kRHand];
  E[kLHand] = {0.875, 0.215, -0.03};
  E[kRHand] = mirror(E[kLHand]);
  return E;
}

// ---------------------------------------------------------------------------------------------
// 1. Signed distance field.
struct Primitive {
  bool ellipsoid = true;
  V3 a, b;             // ellipsoid: centre a, radii b; cone: end points a, b
  double ra = 0, rb = 0;
  int owner = 0;       // joint that owns the part (for skinning)
  double blend = 0.02; // smooth-min radius with the rest of the body
  bool sole = false;   // clipped by the ground plane (feet)
};

double primitive_distance(const Primitive& p, V3 q) {
  double d;
  if (p.ellipsoid) {
    const V3 r = p.b, l = q - p.a;
    const double k0 = norm({l.x / r.x, l.y / r.y, l.z / r.z});
    const double k1 = norm({l.x / (r.x * r.x), l.y / (r.y * r.y), l.z / (r.z * r.z)});
    d = k1 > 1e-12 ? k0 * (k0 - 1.0) / k1 : -std::min({r.x, r.y, r.z});
  } else {
    const V3 ba = p.b - p.a;
    const double t = std::clamp(dot(q - p.a, ba) / dot(ba, ba), 0.0, 1.0);
    d = norm(q - (p.a + t * ba)) - (p.ra + t * (p.rb - p.ra));
  }
  if (p.sole) d = std::max(d, kGroundY - q.y);
  return d;
}

double smooth_min(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - 0.25 * h * h * k;
}

std::vector<Primitive> body_primitives(const std::array<V3, kSmplJoints>& J) {
  std::vector<Primitive> P;
  auto ell = [&](V3 c, V3 r, int owner, double blend = 0.03) {
    Primitive p;
    p.a = c; p.b = r; p.owner = owner; p.blend = blend;
    P.push_back(p);
  };
  auto cone = [&](V3 a, double ra, V3 b, double rb, int owner, double blend = 0.025, bool sole = false) {
    Primitive p;
    p.ellipsoid = false; p.a = a; p.b = b; p.ra = ra; p.rb = rb; p.owner = owner; p.blend = blend; p.sole = sole;
    P.push_back(p);
  };
  // Torso.
  ell({0.0, -0.235, 0.0}, {0.165, 0.115, 0.115}, kPelvis, 0.04);
  ell({0.0, -0.09, 0.015}, {0.145, 0.14, 0.11}, kSpine1, 0.05);
  ell({0.0, 0.04, 0.0}, {0.15, 0.12, 0.105}, kSpine2, 0.05);
  ell({0.0, 0.15, -0.005}, {0.165, 0.13, 0.11}, kSpine3, 0.05);
  // Neck and head.
  cone({0.0, 0.22, -0.02}, 0.062, {0.0, 0.38, 0.0}, 0.05, kNeck, 0.04);
  ell({0.0, 0.445, 0.015}, {0.078, 0.1, 0.095}, kHead, 0.03);
  ell({0.0, 0.39, 0.045}, {0.06, 0.05, 0.06}, kHead, 0.03);
  ell({0.0, 0.43, 0.105}, {0.014, 0.024, 0.02}, kHead, 0.012);
  for (int side = 0; side < 2; ++side) {
    auto s = [&](V3 v) { return side == 0 ? v : mirror(v); };
    const int o = side;  // right joints follow left ones in SMPL order
    // Buttocks and chest.
    ell(s({0.075, -0.30, -0.055}), {0.085, 0.1, 0.075}, kPelvis, 0.04);
    ell(s({0.075, 0.15, 0.06}), {0.075, 0.065, 0.05}, kSpine3, 0.04);
    // Shoulder girdle, deltoid, arm, hand.
    cone(s({0.02, 0.235, -0.02}), 0.065, J[static_cast<size_t>(kLShoulder + o)], 0.055, kLCollar + o, 0.04);
    ell(s({0.19, 0.225, -0.02}), {0.07, 0.06, 0.058}, kLShoulder + o, 0.035);
    cone(J[static_cast<size_t>(kLShoulder + o)], 0.056, J[static_cast<size_t>(kLElbow + o)], 0.042, kLShoulder + o, 0.03);
    cone(J[static_cast<size_t>(kLElbow + o)], 0.041, J[static_cast<size_t>(kLWrist + o)], 0.029, kLElbow + o, 0.02);
    ell(s({0.75, 0.218, -0.03}), {0.055, 0.021, 0.047}, kLWrist + o, 0.015);
    ell(s({0.83, 0.215, -0.03}), {0.055, 0.017, 0.045}, kLHand + o, 0.015);
    cone(s({0.715, 0.212, 0.0}), 0.018, s({0.775, 0.208, 0.05}), 0.016, kLWrist + o, 0.012);
    // Leg and foot.
    cone(J[static_cast<size_t>(kLHip + o)], 0.092, J[static_cast<size_t>(kLKnee + o)], 0.058, kLHip + o, 0.02);
    cone(J[static_cast<size_t>(kLKnee + o)], 0.056, J[static_cast<size_t>(kLAnkle + o)], 0.037, kLKnee + o, 0.02);
    ell(s({0.105, -0.83, -0.025}), {0.05, 0.12, 0.05}, kLKnee + o, 0.03);
    cone(s({0.11, -1.15, -0.065}), 0.042, s({0.125, -1.158, 0.135}), 0.034, kLAnkle + o, 0.025, true);
  }
  return P;
}

struct Field {
  std::vector<Primitive> prims;
  double operator()(V3 q) const {
    double d = primitive_distance(prims[0], q);
    for (size_t i = 1; i < prims.size(); ++i) d = smooth_min(d, primitive_distance(prims[i], q), prims[i].blend);
    return d;
  }
  V3 gradient(V3 q) const {
    const double e = 1e-4;
    return {((*this)({q.x + e, q.y, q.z}) - (*this)({q.x - e, q.y, q.z})) / (2 * e),
            ((*this)({q.x, q.y + e, q.z}) - (*this)({q.x, q.y - e, q.z})) / (2 * e),
            ((*this)({q.x, q.y, q.z + e}) - (*this)({q.x, q.y, q.z - e})) / (2 * e)};
  }
  int owner(V3 q) const {
    int best = 0;
    double bd = 1e30;
    for (const auto& p : prims) {
      const double d = primitive_distance(p, q);
      if (d < bd) { bd = d; best = p.owner; }
    }
    return best;
  }
};

// ---------------------------------------------------------------------------------------------
// 2. Surface nets.
struct Mesh {
  std::vector<V3> v;
  std::vector<std::array<int64_t, 3>> f;
};

/// The sampling grid around the body: nodes at lo + (i, j, k)·h, cells between them.
struct Grid {
  V3 lo{-0.95, kGroundY - 0.03, -0.20}, hi{0.95, 0.58, 0.22};
  double h;
  int nx, ny, nz;
  explicit Grid(double spacing)
      : h(spacing),
        nx(static_cast<int>(std::ceil((hi.x - lo.x) / h)) + 1),
        ny(static_cast<int>(std::ceil((hi.y - lo.y) / h)) + 1),
        nz(static_cast<int>(std::ceil((hi.z - lo.z) / h)) + 1) {}
  V3 node(int i, int j, int k) const { return V3{lo.x + i * h, lo.y + j * h, lo.z + k * h}; }
  size_t node_id(int i, int j, int k) const { return (static_cast<size_t>(k) * ny + j) * nx + i; }
  size_t cell_id(int i, int j, int k) const { return (static_cast<size_t>(k) * (ny - 1) + j) * (nx - 1) + i; }
  size_t cells() const { return static_cast<size_t>(nx - 1) * (ny - 1) * (nz - 1); }
};

/// The field at every node, without exact zeros: every crossing is a strict sign change.
std::vector<double> sample_field(const Field& field, const Grid& g) {
  std::vector<double> f(static_cast<size_t>(g.nx) * g.ny * g.nz);
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const double d = field(g.node(i, j, k));
        f[g.node_id(i, j, k)] = d == 0.0 ? 1e-9 : d;
      }
  return f;
}

/// One vertex per cell the surface crosses, at the mean of its edges' crossings. @return the
/// vertex of each cell (−1 where none), the vertices added to `mesh`
std::vector<int64_t> cell_vertices(const std::vector<double>& f, const Grid& g, Mesh& mesh) {
  static const int kEdges[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3}, {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  std::vector<int64_t> cell_vertex(g.cells(), -1);
  for (int k = 0; k < g.nz - 1; ++k)
    for (int j = 0; j < g.ny - 1; ++j)
      for (int i = 0; i < g.nx - 1; ++i) {
        double c[8];
        V3 p[8];
        int inside = 0;
        for (int q = 0; q < 8; ++q) {
          const int di = q & 1, dj = (q >> 1) & 1, dk = (q >> 2) & 1;
          c[q] = f[g.node_id(i + di, j + dj, k + dk)];
          p[q] = g.node(i + di, j + dj, k + dk);
          inside += c[q] < 0;
        }
        if (inside == 0 || inside == 8) continue;
        V3 sum{};
        int n = 0;
        for (const auto& e : kEdges) {
          const double a = c[e[0]], b = c[e[1]];
          if ((a < 0) == (b < 0)) continue;
          const double t = a / (a - b);
          sum = sum + (p[e[0]] + t * (p[e[1]] - p[e[0]]));
          ++n;
        }
        cell_vertex[g.cell_id(i, j, k)] = static_cast<int64_t>(mesh.v.size());
        mesh.v.push_back((1.0 / n) * sum);
      }
  return cell_vertex;
}

/// The quad a, b, c, d (counter-clockwise, or reversed with `flip`) as two triangles split along
/// its shorter diagonal.
void add_quad(Mesh& mesh, int64_t a, int64_t b, int64_t c, int64_t d, bool flip) {
  if (flip) std::swap(b, d);
  if (norm(mesh.v[static_cast<size_t>(a)] - mesh.v[static_cast<size_t>(c)]) <= norm(mesh.v[static_cast<size_t>(b)] - mesh.v[static_cast<size_t>(d)])) {
    mesh.f.push_back({a, b, c});
    mesh.f.push_back({a, c, d});
  } else {
    mesh.f.push_back({a, b, d});
    mesh.f.push_back({b, c, d});
  }
}

/// Surface nets (Gibson 1998): a vertex per crossed cell, a quad of the four cells around every
/// grid edge the surface crosses, facing out of the body.
Mesh surface_nets(const Field& field, double h) {
  const Grid g(h);
  const auto f = sample_field(field, g);
  Mesh mesh;
  const auto cell_vertex = cell_vertices(f, g, mesh);
  auto vertex = [&](int i, int j, int k) { return cell_vertex[g.cell_id(i, j, k)]; };
  for (int k = 1; k < g.nz - 1; ++k)
    for (int j = 1; j < g.ny - 1; ++j)
      for (int i = 1; i < g.nx - 1; ++i) {
        const bool in0 = f[g.node_id(i, j, k)] < 0;
        // Edge along +x: cells sharing it lie at (i, j-1..j, k-1..k); CCW seen from +x in (y, z).
        if (in0 != (f[g.node_id(i + 1, j, k)] < 0)) add_quad(mesh, vertex(i, j - 1, k - 1), vertex(i, j, k - 1), vertex(i, j, k), vertex(i, j - 1, k), !in0);
        // Edge along +y: CCW seen from +y in (z, x).
        if (in0 != (f[g.node_id(i, j + 1, k)] < 0)) add_quad(mesh, vertex(i - 1, j, k - 1), vertex(i - 1, j, k), vertex(i, j, k), vertex(i, j, k - 1), !in0);
        // Edge along +z: CCW seen from +z in (x, y).
        if (in0 != (f[g.node_id(i, j, k + 1)] < 0)) add_quad(mesh, vertex(i - 1, j - 1, k), vertex(i, j - 1, k), vertex(i, j, k), vertex(i - 1, j, k), !in0);
      }
  return mesh;
}

std::vector<std::vector<int64_t>> vertex_neighbours(const Mesh& m) {
  std::vector<std::set<int64_t>> s(m.v.size());
  for (const auto& t : m.f)
    for (int e = 0; e < 3; ++e) {
      s[static_cast<size_t>(t[e])].insert(t[(e + 1) % 3]);
      s[static_cast<size_t>(t[(e + 1) % 3])].insert(t[e]);
    }
  std::vector<std::vector<int64_t>> n(m.v.size());
  for (size_t i = 0; i < s.size(); ++i) n[i].assign(s[i].begin(), s[i].end());
  return n;
}

void relax(Mesh& m, const Field& field, const std::vector<std::vector<int64_t>>& nb, int iterations) {
  auto project = [&](V3 p) {
    for (int it = 0; it < 3; ++it) {
      const V3 g = field.gradient(p);
      const double g2 = dot(g, g);
      if (g2 < 1e-12) break;
      p = p - (field(p) / g2) * g;
    }
    return p;
  };
  for (auto& p : m.v) p = project(p);
  for (int it = 0; it < iterations; ++it) {
    std::vector<V3> next(m.v.size());
    for (size_t i = 0; i < m.v.size(); ++i) {
      V3 c{};
      for (auto j : nb[i]) c = c + m.v[static_cast<size_t>(j)];
      c = (1.0 / static_cast<double>(std::max<size_t>(nb[i].size(), 1))) * c;
      next[i] = project(m.v[i] + 0.5 * (c - m.v[i]));
    }
    m.v.swap(next);
  }
}

// ---------------------------------------------------------------------------------------------
// 3. Skinning weights.
double segment_distance(V3 q, V3 a, V3 b) {
  const V3 ba = b - a;
  const double t = std::clamp(dot(q - a, ba) / dot(ba, ba), 0.0, 1.0);
  return norm(q - (a + t * ba));
}

bool is_left(int j) { return std::string(kSmplJointNames[static_cast<size_t>(j)]).rfind("left_", 0) == 0; }
bool is_right(int j) { return std::string(kSmplJointNames[static_cast<size_t>(j)]).rfind("right_", 0) == 0; }

/// Joints within two tree hops of `owner`, never those of the opposite side.
std::array<bool, kSmplJoints> allowed_joints(int owner) {
  std::array<int, kSmplJoints> dist;
  dist.fill(99);
  dist[static_cast<size_t>(owner)] = 0;
  for (int round = 0; round < 2; ++round)
    for (int j = 1; j < kSmplJoints; ++j) {
      auto& dj = dist[static_cast<size_t>(j)];
      auto& dp = dist[static_cast<size_t>(kSmplParents[static_cast<size_t>(j)])];
      dj = std::min(dj, dp + 1);
      dp = std::min(dp, dj + 1);
    }
  std::array<bool, kSmplJoints> ok{};
  for (int j = 0; j < kSmplJoints; ++j)
    ok[static_cast<size_t>(j)] = dist[static_cast<size_t>(j)] <= 2 && !(is_left(owner) && is_right(j)) && !(is_right(owner) && is_left(j));
  return ok;
}

std::vector<std::array<double, kSmplJoints>> skinning_weights(const Mesh& m, const Field& field,
                                                              const std::array<V3, kSmplJoints>& J,
                                                              const std::array<V3, kSmplJoints>& E,
                                                              const std::vector<std::vector<int64_t>>& nb, int smoothing) {
  const size_t V = m.v.size();
  std::vector<std::array<bool, kSmplJoints>> allowed(V);
  std::vector<std::array<double, kSmplJoints>> W(V);
  for (size_t i = 0; i < V; ++i) {
    allowed[i] = allowed_joints(field.owner(m.v[i]));
    double sum = 0;
    for (int j = 0; j < kSmplJoints; ++j) {
      const double d = segment_distance(m.v[i], J[static_cast<size_t>(j)], E[static_cast<size_t>(j)]);
      const double w = allowed[i][static_cast<size_t>(j)] ? 1.0 / (std::pow(d, 4) + 1e-10) : 0.0;
      W[i][static_cast<size_t>(j)] = w;
      sum += w;
    }
    for (auto& w : W[i]) w /= sum;
  }
  for (int it = 0; it < smoothing; ++it) {
    auto next = W;
    for (size_t i = 0; i < V; ++i) {
      double sum = 0;
      for (int j = 0; j < kSmplJoints; ++j) {
        double avg = 0;
        for (auto n : nb[i]) avg += W[static_cast<size_t>(n)][static_cast<size_t>(j)];
        avg /= static_cast<double>(std::max<size_t>(nb[i].size(), 1));
        double w = allowed[i][static_cast<size_t>(j)] ? 0.5 * W[i][static_cast<size_t>(j)] + 0.5 * avg : 0.0;
        next[i][static_cast<size_t>(j)] = w;
        sum += w;
      }
      for (auto& w : next[i]) w /= sum;
    }
    W.swap(next);
  }
  // Drop negligible weights (< 1e-3) and renormalise, as SMPL's sparse weights are.
  for (auto& row : W) {
    double sum = 0;
    for (auto& w : row) {
      if (w < 1e-3) w = 0;
      sum += w;
    }
    for (auto& w : row) w /= sum;
  }
  return W;
}

// ---------------------------------------------------------------------------------------------
// 4. Joint regressor: minimum-norm affine vertex weights reproducing each rest joint.
torch::Tensor joint_regressor(const Mesh& m, const std::array<V3, kSmplJoints>& J) {
  const int64_t V = static_cast<int64_t>(m.v.size());
  auto R = torch::zeros({kSmplJoints, V}, torch::kDouble);
  for (int j = 0; j < kSmplJoints; ++j) {
    const V3 c = J[static_cast<size_t>(j)];
    double dmin = 1e30;
    for (const auto& v : m.v) dmin = std::min(dmin, norm(v - c));
    std::vector<int64_t> idx;
    for (double r = 1.25 * dmin + 0.01; idx.size() < 12; r *= 1.2) {
      idx.clear();
      for (int64_t i = 0; i < V; ++i)
        if (norm(m.v[static_cast<size_t>(i)] - c) < r) idx.push_back(i);
    }
    const int64_t k = static_cast<int64_t>(idx.size());
    auto A = torch::ones({4, k}, torch::kDouble);
    for (int64_t q = 0; q < k; ++q) {
      const V3 v = m.v[static_cast<size_t>(idx[static_cast<size_t>(q)])];
      A[0][q] = v.x; A[1][q] = v.y; A[2][q] = v.z;
    }
    auto b = torch::tensor({c.x, c.y, c.z, 1.0}, torch::kDouble);
    auto u = torch::full({k}, 1.0 / static_cast<double>(k), torch::kDouble);
    // w = u + Aᵀ (A Aᵀ)⁻¹ (b − A u)
    auto lam = at::linalg_solve(torch::matmul(A, A.t()) + 1e-12 * torch::eye(4, torch::kDouble),
                                (b - torch::matmul(A, u)).unsqueeze(1));
    auto w = u + torch::matmul(A.t(), lam).squeeze(1);
    R.index_put_({j, torch::tensor(idx)}, w);
  }
  return R;
}

// ---------------------------------------------------------------------------------------------
// 5. Semantic shape deformations and their PCA.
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
