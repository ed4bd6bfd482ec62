#include "motionspace/complete/chamfer.h"

#include <ATen/Parallel.h>
#include <nanoflann.hpp>

#include <chrono>
#include <stdexcept>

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

/// Up to this many query–reference pairs `nearest_neighbors` compares them all (measured faster than a tree).
constexpr int64_t kDensePairs = int64_t{1} << 19;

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

struct PointIndex::Tree {
  Cloud cloud;
  std::unique_ptr<Tree3> index;
};

PointIndex::PointIndex(const torch::Tensor& points) {
  points_ = check_points(points, "PointIndex").detach();
  size_ = points_.size(0);
  cpu_ = points_.to(torch::kCPU, torch::kFloat).contiguous();
  TORCH_CHECK(torch::isfinite(cpu_).all().item<bool>(), "PointIndex: points must be finite");
  if (size_ > 0 && points_.device().is_cpu()) {
    tree_ = std::make_unique<Tree>();
    tree_->cloud = {cpu_.data_ptr<float>(), static_cast<size_t>(size_)};
    tree_->index = std::make_unique<Tree3>(3, tree_->cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
    tree_->index->buildIndex();
  }
}
PointIndex::~PointIndex() = default;
PointIndex::PointIndex(PointIndex&&) noexcept = default;
PointIndex& PointIndex::operator=(PointIndex&&) noexcept = default;

torch::Tensor PointIndex::nearest(const torch::Tensor& queries) const {
  check_points(queries, "PointIndex::nearest");
  if (size_ == 0) throw std::invalid_argument("PointIndex::nearest: the index is empty");
  if (!tree_) return nearest_on_device(points_, queries.to(points_.device()));
  auto q = queries.detach().to(torch::kCPU, torch::kFloat).contiguous();
  const int64_t Q = q.size(0);
  auto out = torch::empty({Q}, torch::kLong);
  const float* qp = q.data_ptr<float>();
  int64_t* op = out.data_ptr<int64_t>();
  at::parallel_for(0, Q, 256, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      uint32_t idx = 0;
      float d2 = 0;
      tree_->index->knnSearch(qp + 3 * i, 1, &idx, &d2);
      op[i] = idx;
    }
  });
  return out.to(queries.device());
}

torch::Tensor nearest_neighbors(const torch::Tensor& reference, const torch::Tensor& queries) {
  check_points(reference, "nearest_neighbors");
  check_points(queries, "nearest_neighbors");
  TORCH_CHECK(reference.size(0) > 0, "nearest_neighbors: empty reference set");
  // Few pairs (e.g. 100 scan points against a mesh): every distance at once is exact and cheaper
  // than building a tree; many pairs: a k-d tree on the CPU.
  if (!reference.device().is_cpu() || reference.size(0) * queries.size(0) <= kDensePairs)
    return nearest_on_device(reference, queries.to(reference.device()));
  return PointIndex(reference).nearest(queries);
}

ChamferTerms chamfer(const torch::Tensor& mesh_vertices, const PointIndex& scan) {
  check_points(mesh_vertices, "chamfer");
  ChamferTerms t;
  if (scan.size() == 0) {
    t.scan_to_mesh = (mesh_vertices * 0).sum();
    t.mesh_to_scan = t.scan_to_mesh;
    return t;
  }
  const auto& P = scan.points();
  // Mesh → scan: the scan's tree is built once; scan → mesh: a tree over this iteration's vertices.
  const auto t0 = std::chrono::steady_clock::now();
  auto to_scan = scan.nearest(mesh_vertices);                 // [V]
  auto to_mesh = nearest_neighbors(mesh_vertices, P);          // [P]
  t.search_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  t.mesh_to_scan = (mesh_vertices - P.index_select(0, to_scan)).pow(2).sum(1).mean();
  t.scan_to_mesh = (P - mesh_vertices.index_select(0, to_mesh)).pow(2).sum(1).mean();
  return t;
}

torch::Tensor chamfer_frames(const torch::Tensor& meshes, const std::vector<PointIndex>& scans, double* search_seconds, bool coverage_weighted,
                             const torch::Tensor& mesh_to_scan_vertices) {
  TORCH_CHECK(meshes.dim() == 3 && meshes.size(2) == 3 && meshes.size(0) == static_cast<int64_t>(scans.size()),
              "chamfer_frames: expected meshes [", scans.size(), ",V,3], got ", meshes.sizes());
  const int64_t F = meshes.size(0), V = meshes.size(1);
  const auto dev = meshes.device();
  // 1. The frames with points, and their scans concatenated: S [ΣP,3], frame of each point.
  std::vector<int64_t> dense, offsets{0};
  std::vector<torch::Tensor> pts, owner;
  for (int64_t f = 0; f < F; ++f) {
    const auto& sc = scans[static_cast<size_t>(f)];
    if (sc.size() == 0) continue;
    dense.push_back(f);
    pts.push_back(sc.points().to(dev, meshes.scalar_type()));
    owner.push_back(torch::full({sc.size()}, static_cast<int64_t>(dense.size() - 1), torch::TensorOptions().dtype(torch::kLong).device(dev)));
    offsets.push_back(offsets.back() + sc.size());
  }
  auto out = (meshes.sum({1, 2}) * 0);  // [F], in the graph even when nothing is observed
  if (dense.empty()) return out;
  const int64_t D = static_cast<int64_t>(dense.size());
  auto S = torch::cat(pts), frame_of = torch::cat(owner);  // [ΣP,3], [ΣP]
  auto Md = meshes.index_select(0, torch::tensor(dense, torch::kLong).to(dev));  // [D,V,3]
  // The vertices of the mesh → scan direction: all, or the given subset [D,S,3].
  auto Ms = mesh_to_scan_vertices.defined() ? Md.index_select(1, mesh_to_scan_vertices.to(dev)) : Md;
  const int64_t S_count = Ms.size(1);
  // 2. Exact nearest neighbours: on the CPU frames in parallel (each frame's search then runs
  //    inline), on CUDA frame after frame on the device.
  const auto t0 = std::chrono::steady_clock::now();
  auto Mq = Md.detach().contiguous(), Msq = Ms.detach().contiguous();
  std::vector<torch::Tensor> to_scan(static_cast<size_t>(D)), to_mesh(static_cast<size_t>(D));
  auto search = [&](int64_t d) {
    const auto& sc = scans[static_cast<size_t>(dense[static_cast<size_t>(d)])];
    to_scan[static_cast<size_t>(d)] = sc.nearest(Msq[d]) + offsets[static_cast<size_t>(d)];        // [S] into the scans
    to_mesh[static_cast<size_t>(d)] = nearest_neighbors(Mq[d], sc.points()) + d * V;               // [P_d] into Md
  };
  if (dev.is_cpu()) {
    at::parallel_for(0, D, 1, [&](int64_t b, int64_t e) {
      for (int64_t d = b; d < e; ++d) search(d);
    });
  } else {
    for (int64_t d = 0; d < D; ++d) search(d);
  }
  auto i_scan = torch::cat(to_scan), i_mesh = torch::cat(to_mesh);
  if (search_seconds) *search_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // 3. Both directions as batched ops: mesh → scan per vertex, scan → mesh per point.
  auto m2s = (Ms - S.index_select(0, i_scan).reshape({D, S_count, 3})).pow(2).sum(-1).mean(1);  // [D]
  auto d2 = (S - Md.reshape({-1, 3}).index_select(0, i_mesh)).pow(2).sum(-1);           // [ΣP]
  auto counts = torch::tensor(std::vector<int64_t>(offsets.begin() + 1, offsets.end()), torch::kLong) -
                torch::tensor(std::vector<int64_t>(offsets.begin(), offsets.end() - 1), torch::kLong);
  auto s2m = torch::zeros({D}, d2.options()).index_add(0, frame_of, d2) / counts.to(dev, d2.scalar_type());
  if (coverage_weighted) m2s = m2s * (counts.to(dev, m2s.scalar_type()) / static_cast<double>(V)).clamp_max(1.0);
  return out.index_add(0, torch::tensor(dense, torch::kLong).to(dev), m2s + s2m);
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
