// The procedural body's mesh: surface nets of its distance field, relaxed onto the surface.
#include "procedural_parts.h"

#include <algorithm>
#include <set>

namespace motionspace::procedural {
namespace {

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

}  // namespace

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

}  // namespace motionspace::procedural
