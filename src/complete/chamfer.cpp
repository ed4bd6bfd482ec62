#include "motionspace/complete/chamfer.h"

#include <ATen/Parallel.h>
#include <torch/autograd.h>
#include <nanoflann.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <stdexcept>
#include <vector>

namespace motionspace {
namespace {

/// nanoflann's view of a contiguous [P,3] float buffer.
struct Cloud {
  const float* data = nullptr;
  size_t n = 0;
  size_t kdtree_get_point_count() const { return n; }
  float kdtree_get_pt(size_t i, size_t d) const { return data[3 * i + d]; }
  template <class B>
  bool kdtree_get_bbox(B&) const { return false; }
};
using Tree3 = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud>, Cloud, 3, uint32_t>;

torch::Tensor check_points(const torch::Tensor& p, const char* what) {
  TORCH_CHECK(p.dim() == 2 && p.size(1) == 3, what, ": expected points [P,3], got ", p.sizes());
  return p;
}

/// Points per cell the grid aims at for points filling its box (see PointGrid::build).
constexpr double kGridPointsPerCell = 1.0;
/// Empty cells the grid adds on each side of the points' box.
constexpr int64_t kGridPadding = 2;

/// The 26 neighbours of a cell, faces first, then edges, then corners: the nearest boxes first.
constexpr int kNeighbourOffsets[26][3] = {
    {-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1},
    {-1, -1, 0}, {-1, 1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 0, -1}, {-1, 0, 1}, {1, 0, -1}, {1, 0, 1}, {0, -1, -1}, {0, -1, 1}, {0, 1, -1}, {0, 1, 1},
    {-1, -1, -1}, {-1, -1, 1}, {-1, 1, -1}, {-1, 1, 1}, {1, -1, -1}, {1, -1, 1}, {1, 1, -1}, {1, 1, 1}};

/// Exact nearest neighbours near the data on a uniform grid of cubic cells, built in O(N) by a
/// counting sort. Scans and meshes sample a body's surface, so a query near it finds its nearest
/// point among the 27 cells around its own and can prove it: every point outside them is at least
/// a cell's width plus the query's distance to its own cell's faces away. Rebuilding the grid for
/// every step's mesh costs a fraction of a k-d tree build. A query it cannot settle (far from the
/// data, or in a sparse region) is left to the caller's tree.
class PointGrid {
 public:
  /// @param[in] xyz N points, contiguous x,y,z @param[in] n N ≥ 1
  PointGrid(const float* xyz, int64_t n) { build(xyz, n); }
  /// Whether the cells are balanced enough for the grid to beat a tree (clustered data with far
  /// outliers puts most points in a few cells).
  bool balanced() const { return max_cell_count_ <= kMaxCellCount; }
  /// The nearest point when it lies provably within the cells around q. @param[in] q [3]
  /// @param[out] index its index @return false when the tree must decide
  bool nearest(const float* q, uint32_t& index) const;

 private:
  static constexpr int64_t kMaxCellCount = 256;
  void build(const float* xyz, int64_t n);
  int64_t cell_of(float v, int axis) const { return static_cast<int64_t>(std::floor((v - origin_[axis]) * inv_h_)); }
  /// Scans the points of cell (x, y, z) for one closer than `best` (squared).
  void scan_cell(int64_t x, int64_t y, int64_t z, const float* q, float& best, uint32_t& best_slot) const {
    const size_t cell = static_cast<size_t>((x * dims_[1] + y) * dims_[2] + z);
    const uint32_t end = cell_start_[cell + 1];
    for (uint32_t s = cell_start_[cell]; s < end; ++s) {
      const float dx = sorted_x_[s] - q[0], dy = sorted_y_[s] - q[1], dz = sorted_z_[s] - q[2];
      const float d2 = dx * dx + dy * dy + dz * dz;
      best_slot = d2 < best ? s : best_slot;  // branch-free: the winner changes unpredictably
      best = std::min(d2, best);
    }
  }

  float origin_[3] = {0, 0, 0};
  float h_ = 1, inv_h_ = 1;
  int64_t dims_[3] = {1, 1, 1};
  std::vector<uint32_t> cell_start_;                   // [cells + 1]
  std::vector<float> sorted_x_, sorted_y_, sorted_z_;  // [N] each: the points in cell order
  std::vector<uint32_t> sorted_index_;                 // [N] their indices
  int64_t max_cell_count_ = 0;
};

void PointGrid::build(const float* xyz, int64_t n) {
  float lo[3], hi[3];
  for (int a = 0; a < 3; ++a) lo[a] = hi[a] = xyz[a];
  for (int64_t i = 1; i < n; ++i)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], xyz[3 * i + a]);
      hi[a] = std::max(hi[a], xyz[3 * i + a]);
    }
  const float extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-6f});
  // Cell size: kGridPointsPerCell points per cell were the points spread through the box's volume;
  // on a surface most cells are empty and the rest hold more. At most ~N / kGridPointsPerCell cells.
  double volume = 1;
  for (int a = 0; a < 3; ++a) volume *= std::max<double>(hi[a] - lo[a], extent * 1e-3);
  h_ = static_cast<float>(std::max(std::cbrt(volume * kGridPointsPerCell / static_cast<double>(n)), extent / 1024.0));
  inv_h_ = 1.0f / h_;
  // Empty cells around the box, so that queries just outside it (a scan's noise, a mesh a few
  // cm off) are still settled by the grid.
  int64_t cells = 1;
  for (int a = 0; a < 3; ++a) {
    origin_[a] = lo[a] - static_cast<float>(kGridPadding) * h_;
    dims_[a] = std::max<int64_t>(1, static_cast<int64_t>((hi[a] - lo[a]) * inv_h_) + 1) + 2 * kGridPadding;
    cells *= dims_[a];
  }
  std::vector<uint32_t> cell(static_cast<size_t>(n));
  cell_start_.assign(static_cast<size_t>(cells + 1), 0);
  for (int64_t i = 0; i < n; ++i) {
    int64_t c[3];
    for (int a = 0; a < 3; ++a) c[a] = std::clamp<int64_t>(cell_of(xyz[3 * i + a], a), 0, dims_[a] - 1);
    cell[static_cast<size_t>(i)] = static_cast<uint32_t>((c[0] * dims_[1] + c[1]) * dims_[2] + c[2]);
    ++cell_start_[cell[static_cast<size_t>(i)] + 1];
  }
  for (int64_t c = 0; c < cells; ++c) {
    max_cell_count_ = std::max<int64_t>(max_cell_count_, cell_start_[static_cast<size_t>(c + 1)]);
    cell_start_[static_cast<size_t>(c + 1)] += cell_start_[static_cast<size_t>(c)];
  }
  sorted_x_.resize(static_cast<size_t>(n));
  sorted_y_.resize(static_cast<size_t>(n));
  sorted_z_.resize(static_cast<size_t>(n));
  sorted_index_.resize(static_cast<size_t>(n));
  std::vector<uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (int64_t i = 0; i < n; ++i) {
    const uint32_t slot = fill[cell[static_cast<size_t>(i)]]++;
    sorted_index_[slot] = static_cast<uint32_t>(i);
    sorted_x_[slot] = xyz[3 * i];
    sorted_y_[slot] = xyz[3 * i + 1];
    sorted_z_[slot] = xyz[3 * i + 2];
  }
}

bool PointGrid::nearest(const float* q, uint32_t& index) const {
  int64_t c[3];
  float gap2[3][3];                                  // [axis][below, own, above]: squared distance from q to that slab
  float margin = std::numeric_limits<float>::max();  // distance from q to its own cell's faces
  for (int a = 0; a < 3; ++a) {
    const float t = (q[a] - origin_[a]) * inv_h_;
    if (!(t >= 0.0f && t < static_cast<float>(dims_[a]))) return false;  // outside the grid (or NaN)
    c[a] = std::min(static_cast<int64_t>(t), dims_[a] - 1);
    const float below = q[a] - (origin_[a] + static_cast<float>(c[a]) * h_), above = h_ - below;
    margin = std::min({margin, below, above});
    gap2[a][0] = c[a] > 0 ? below * below : std::numeric_limits<float>::max();
    gap2[a][1] = 0;
    gap2[a][2] = c[a] + 1 < dims_[a] ? above * above : std::numeric_limits<float>::max();
  }
  float best = std::numeric_limits<float>::max();
  uint32_t best_slot = 0;
  scan_cell(c[0], c[1], c[2], q, best, best_slot);
  for (const auto& o : kNeighbourOffsets) {  // a neighbour whose box is farther than the best so far can't hold a closer point
    const float bound = gap2[0][o[0] + 1] + gap2[1][o[1] + 1] + gap2[2][o[2] + 1];
    if (bound < best) scan_cell(c[0] + o[0], c[1] + o[1], c[2] + o[2], q, best, best_slot);
  }
  // Every point outside the 27 cells is at least a cell plus the margin away (a cell off the
  // grid's edge holds none); the slack covers float rounding of the cell boundaries.
  const float reach = (h_ + std::max(margin, 0.0f)) * (1.0f - 1e-4f);
  if (!(best <= reach * reach)) return false;
  index = sorted_index_[best_slot];
  return true;
}

/// Up to this many query–reference pairs `nearest_neighbors` compares them all: below it a grid
/// costs more to build than the comparisons (docs/completion.md).
constexpr int64_t kDensePairs = int64_t{1} << 14;

/// Exact nearest neighbours on the device, in chunks of queries (memory Q_chunk·R).
torch::Tensor nearest_on_device(const torch::Tensor& reference, const torch::Tensor& queries) {
  const int64_t Q = queries.size(0), R = reference.size(0);
  const int64_t chunk = std::max<int64_t>(1, (int64_t{1} << 26) / std::max<int64_t>(R, 1));
  std::vector<torch::Tensor> out;
  auto ref = reference.detach().to(torch::kFloat);
  for (int64_t s = 0; s < Q; s += chunk)
    out.push_back(torch::cdist(queries.detach().narrow(0, s, std::min(chunk, Q - s)).to(torch::kFloat), ref).argmin(1));
  return out.empty() ? torch::zeros({0}, queries.options().dtype(torch::kLong)) : torch::cat(out);
}

}  // namespace

/// The search structures: a uniform grid for the queries near the points, and a k-d tree, built at
/// the first query the grid cannot settle (far from the points, or all of them where the grid's
/// cells are unbalanced).
struct PointIndex::Search {
  Cloud cloud;
  std::unique_ptr<PointGrid> grid;
  mutable std::once_flag tree_built;
  mutable std::unique_ptr<Tree3> tree;
  uint32_t nearest(const float* q) const {
    uint32_t idx = 0;
    if (grid && grid->nearest(q, idx)) return idx;
    std::call_once(tree_built, [this] {
      tree = std::make_unique<Tree3>(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
      tree->buildIndex();
    });
    float d2 = 0;
    tree->knnSearch(q, 1, &idx, &d2);
    return idx;
  }
};

PointIndex::PointIndex(const torch::Tensor& points) {
  points_ = check_points(points, "PointIndex").detach();
  size_ = points_.size(0);
  cpu_ = points_.to(torch::kCPU, torch::kFloat).contiguous();
  TORCH_CHECK(torch::isfinite(cpu_).all().item<bool>(), "PointIndex: points must be finite");
  if (size_ > 0 && points_.device().is_cpu()) {
    search_ = std::make_unique<Search>();
    search_->cloud = {cpu_.data_ptr<float>(), static_cast<size_t>(size_)};
    search_->grid = std::make_unique<PointGrid>(cpu_.data_ptr<float>(), size_);
    if (!search_->grid->balanced()) search_->grid.reset();
  }
}
PointIndex::~PointIndex() = default;
PointIndex::PointIndex(PointIndex&&) noexcept = default;
PointIndex& PointIndex::operator=(PointIndex&&) noexcept = default;

torch::Tensor PointIndex::nearest(const torch::Tensor& queries) const {
  check_points(queries, "PointIndex::nearest");
  if (size_ == 0) throw std::invalid_argument("PointIndex::nearest: the index is empty");
  if (!search_) return nearest_on_device(points_, queries.to(points_.device()));
  auto q = queries.detach().to(torch::kCPU, torch::kFloat).contiguous();
  const int64_t Q = q.size(0);
  auto out = torch::empty({Q}, torch::kLong);
  const float* qp = q.data_ptr<float>();
  int64_t* op = out.data_ptr<int64_t>();
  at::parallel_for(0, Q, 256, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) op[i] = search_->nearest(qp + 3 * i);
  });
  return out.to(queries.device());
}

torch::Tensor nearest_neighbors(const torch::Tensor& reference, const torch::Tensor& queries) {
  check_points(reference, "nearest_neighbors");
  check_points(queries, "nearest_neighbors");
  TORCH_CHECK(reference.size(0) > 0, "nearest_neighbors: empty reference set");
  // Few pairs (e.g. 100 scan points against a mesh): every distance at once is exact and cheaper
  // than building an index; many pairs: a PointIndex on the CPU.
  if (!reference.device().is_cpu() || reference.size(0) * queries.size(0) <= kDensePairs)
    return nearest_on_device(reference, queries.to(reference.device()));
  return PointIndex(reference).nearest(queries);
}

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

/// Correspondences of one observed frame: nearest scan point of each queried vertex, nearest
/// vertex of each scan point.
struct FrameMatches {
  torch::Tensor to_scan;  // [S] int64 into the scan
  torch::Tensor to_mesh;  // [P] int64 into the mesh
};

/// Exact nearest neighbours of D frames in both directions: on the CPU frames in parallel (each
/// frame's search then runs inline; one frame searches its queries in parallel instead), on CUDA
/// frame after frame on the device.
/// @param[in] meshes [D,V,3] detached @param[in] queried [D,S,3] the mesh → scan vertices
std::vector<FrameMatches> match_frames(const torch::Tensor& meshes, const torch::Tensor& queried, const std::vector<const PointIndex*>& scans,
                                       double* search_seconds) {
  const auto t0 = std::chrono::steady_clock::now();
  const int64_t D = meshes.size(0);
  std::vector<FrameMatches> matches(static_cast<size_t>(D));
  auto search = [&](int64_t d) {
    const auto& scan = *scans[static_cast<size_t>(d)];
    matches[static_cast<size_t>(d)] = {scan.nearest(queried[d]), nearest_neighbors(meshes[d], scan.points())};
  };
  if (meshes.device().is_cpu() && D > 1) {
    at::parallel_for(0, D, 1, [&](int64_t b, int64_t e) {
      for (int64_t d = b; d < e; ++d) search(d);
    });
  } else {
    for (int64_t d = 0; d < D; ++d) search(d);
  }
  if (search_seconds) *search_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return matches;
}

/// Both Chamfer directions of D frames on the CPU in float: the searches, then value and gradient
/// in one pass over the correspondences (the gradient of a squared distance to a fixed nearest
/// point is 2·residual), instead of a graph of gathers, powers and scatters per direction.
/// Forward: Md [D,V,3] float CPU → [D,2] (mesh → scan mean over the queried vertices, scan → mesh
/// mean over the points); backward: the saved per-term gradients [D,V,3] times the output's.
struct ChamferFramesCpu : torch::autograd::Function<ChamferFramesCpu> {
  /// `subset` by pointer: autograd would record an undefined tensor argument as an input.
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& Md, const std::vector<const PointIndex*>& scans,
                               const torch::Tensor* subset_or_all, double* search_seconds) {
    const auto& subset = *subset_or_all;
    const auto M = Md.detach().contiguous();
    const int64_t D = M.size(0), V = M.size(1);
    const auto queried = subset.defined() ? M.index_select(1, subset).contiguous() : M;
    const auto matches = match_frames(M, queried, scans, search_seconds);
    auto terms = torch::zeros({D, 2}, M.options().dtype(torch::kDouble));
    auto grad_m2s = torch::zeros_like(M), grad_s2m = torch::zeros_like(M);
    const int64_t* subset_index = subset.defined() ? subset.data_ptr<int64_t>() : nullptr;
    double* term_values = terms.data_ptr<double>();
    at::parallel_for(0, D, 1, [&](int64_t b, int64_t e) {
      for (int64_t d = b; d < e; ++d) {
        const auto& scan = *scans[static_cast<size_t>(d)];
        const float* mesh = M.data_ptr<float>() + d * V * 3;
        const float* points = scan.cpu_points().data_ptr<float>();
        float* g_m2s = grad_m2s.data_ptr<float>() + d * V * 3;
        float* g_s2m = grad_s2m.data_ptr<float>() + d * V * 3;
        const auto& fm = matches[static_cast<size_t>(d)];
        const int64_t S = fm.to_scan.size(0), P = fm.to_mesh.size(0);
        const int64_t* to_scan = fm.to_scan.data_ptr<int64_t>();
        const int64_t* to_mesh = fm.to_mesh.data_ptr<int64_t>();
        double sum_m2s = 0, sum_s2m = 0;
        for (int64_t i = 0; i < S; ++i) {  // mesh → scan: the vertex moves towards its point
          const int64_t v = subset_index ? subset_index[i] : i;
          const float* p = points + 3 * to_scan[i];
          for (int a = 0; a < 3; ++a) {
            const float r = mesh[3 * v + a] - p[a];
            sum_m2s += static_cast<double>(r) * r;
            g_m2s[3 * v + a] += 2.0f * r / static_cast<float>(S);
          }
        }
        for (int64_t k = 0; k < P; ++k) {  // scan → mesh: the nearest vertex moves towards the point
          const int64_t v = to_mesh[k];
          for (int a = 0; a < 3; ++a) {
            const float r = mesh[3 * v + a] - points[3 * k + a];
            sum_s2m += static_cast<double>(r) * r;
            g_s2m[3 * v + a] += 2.0f * r / static_cast<float>(P);
          }
        }
        term_values[2 * d] = sum_m2s / static_cast<double>(S);
        term_values[2 * d + 1] = sum_s2m / static_cast<double>(P);
      }
    });
    ctx->saved_data["grad_m2s"] = grad_m2s;
    ctx->saved_data["grad_s2m"] = grad_s2m;
    return terms.to(torch::kFloat);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_terms) {
    const auto g = grad_terms[0].unsqueeze(-1).unsqueeze(-1);  // [D,2,1,1]
    auto grad = ctx->saved_data["grad_m2s"].toTensor() * g.select(1, 0) + ctx->saved_data["grad_s2m"].toTensor() * g.select(1, 1);
    return {grad, torch::Tensor(), torch::Tensor(), torch::Tensor()};
  }
};

/// Both directions of D frames [D,2] (mesh → scan, scan → mesh), differentiable in Md [D,V,3]:
/// the fused CPU kernel for float CPU meshes, gathers on the device otherwise.
torch::Tensor chamfer_terms(const torch::Tensor& Md, const std::vector<const PointIndex*>& scans, const torch::Tensor& subset, double* search_seconds) {
  const auto dev = Md.device();
  auto subset_here = subset.defined() ? subset.to(dev, torch::kLong).contiguous() : subset;
  if (dev.is_cpu() && Md.scalar_type() == torch::kFloat) return ChamferFramesCpu::apply(Md, scans, &subset_here, search_seconds);
  const int64_t D = Md.size(0);
  const auto Ms = subset_here.defined() ? Md.index_select(1, subset_here) : Md;  // [D,S,3]
  const auto matches = match_frames(Md.detach(), Ms.detach(), scans, search_seconds);
  std::vector<torch::Tensor> terms;
  for (int64_t d = 0; d < D; ++d) {
    const auto P = scans[static_cast<size_t>(d)]->points().to(dev, Md.scalar_type());
    const auto& fm = matches[static_cast<size_t>(d)];
    terms.push_back(torch::stack({(Ms[d] - P.index_select(0, fm.to_scan)).pow(2).sum(1).mean(),
                                  (P - Md[d].index_select(0, fm.to_mesh)).pow(2).sum(1).mean()}));
  }
  return torch::stack(terms);
}

}  // namespace

ChamferTerms chamfer(const torch::Tensor& mesh_vertices, const PointIndex& scan) {
  check_points(mesh_vertices, "chamfer");
  ChamferTerms t;
  if (scan.size() == 0) {
    t.scan_to_mesh = (mesh_vertices * 0).sum();
    t.mesh_to_scan = t.scan_to_mesh;
    return t;
  }
  auto terms = chamfer_terms(mesh_vertices.unsqueeze(0), {&scan}, {}, &t.search_seconds);
  t.mesh_to_scan = terms[0][0];
  t.scan_to_mesh = terms[0][1];
  return t;
}

torch::Tensor chamfer_frames(const torch::Tensor& meshes, const std::vector<PointIndex>& scans, double* search_seconds, bool coverage_weighted,
                             const torch::Tensor& mesh_to_scan_vertices) {
  TORCH_CHECK(meshes.dim() == 3 && meshes.size(2) == 3 && meshes.size(0) == static_cast<int64_t>(scans.size()),
              "chamfer_frames: expected meshes [", scans.size(), ",V,3], got ", meshes.sizes());
  const int64_t F = meshes.size(0), V = meshes.size(1);
  const auto dev = meshes.device();
  // 1. The frames with points.
  std::vector<int64_t> dense, counts;
  std::vector<const PointIndex*> observed;
  for (int64_t f = 0; f < F; ++f) {
    const auto& scan = scans[static_cast<size_t>(f)];
    if (scan.size() == 0) continue;
    dense.push_back(f);
    counts.push_back(scan.size());
    observed.push_back(&scan);
  }
  auto out = (meshes.sum({1, 2}) * 0);  // [F], in the graph even when nothing is observed
  if (dense.empty()) return out;
  const auto dense_index = torch::tensor(dense, torch::kLong).to(dev);
  const auto Md = static_cast<int64_t>(dense.size()) == F ? meshes : meshes.index_select(0, dense_index);  // [D,V,3]
  // 2. Both directions per frame [D,2].
  auto terms = chamfer_terms(Md, observed, mesh_to_scan_vertices, search_seconds);
  auto m2s = terms.select(1, 0), s2m = terms.select(1, 1);
  if (coverage_weighted) m2s = m2s * (torch::tensor(counts, torch::kDouble).to(dev, m2s.scalar_type()) / static_cast<double>(V)).clamp_max(1.0);
  return out.index_add(0, dense_index, (m2s + s2m).to(out.scalar_type()));
}

ChamferTerms chamfer_brute_force(const torch::Tensor& mesh_vertices, const torch::Tensor& scan_points) {
  check_points(mesh_vertices, "chamfer_brute_force");
  check_points(scan_points, "chamfer_brute_force");
  ChamferTerms t;
  if (scan_points.size(0) == 0) {
    t.scan_to_mesh = (mesh_vertices * 0).sum();
    t.mesh_to_scan = t.scan_to_mesh;
    return t;
  }
  auto d2 = (mesh_vertices.unsqueeze(1) - scan_points.unsqueeze(0)).pow(2).sum(-1);  // [V,P]
  t.mesh_to_scan = std::get<0>(d2.min(1)).mean();
  t.scan_to_mesh = std::get<0>(d2.min(0)).mean();
  return t;
}

double chamfer_distance_m(const torch::Tensor& a, const torch::Tensor& b) {
  check_points(a, "chamfer_distance_m");
  check_points(b, "chamfer_distance_m");
  TORCH_CHECK(a.size(0) > 0 && b.size(0) > 0, "chamfer_distance_m: both point sets must be non-empty");
  torch::NoGradGuard no_grad;
  auto ab = (a - b.index_select(0, nearest_neighbors(b, a))).norm(2, 1).mean();
  auto ba = (b - a.index_select(0, nearest_neighbors(a, b))).norm(2, 1).mean();
  return 0.5 * (ab + ba).item<double>();
}

}  // namespace motionspace
