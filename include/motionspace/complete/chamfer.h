#pragma once
/// @file chamfer.h
/// Bidirectional Chamfer distance between meshes and unordered point clouds (Section 5.1, Eq. 5),
/// with exact nearest neighbours. On the CPU a uniform grid, rebuilt in O(N) for every step's
/// mesh, settles each query near the data from the 27 cells around it; the rest (far from the
/// data, or data whose cells are unbalanced) go to a k-d tree (nanoflann, Debian
/// `libnanoflann-dev`) built on first need. Both are exact up to float rounding. Correspondences
/// are found without gradients; the distances to them are differentiable in the mesh vertices
/// (the standard ICP-style Chamfer gradient), computed on the CPU in one pass with the values.
///
/// On CUDA the search runs on the device by chunked exact distances (no host copies in the
/// optimisation loop); on the CPU queries run in parallel over threads (frames, or one frame's
/// queries).
#include <torch/types.h>

#include <memory>
#include <vector>

namespace motionspace {

/// A search index over a fixed point set (e.g. one scan), reusable for many queries.
class PointIndex {
 public:
  /// @param[in] points [P,3] (any device; the index is built on a CPU copy). P = 0 is allowed.
  explicit PointIndex(const torch::Tensor& points);
  ~PointIndex();
  PointIndex(PointIndex&&) noexcept;
  PointIndex& operator=(PointIndex&&) noexcept;
  /// Index of the nearest point for every query. @param[in] queries [Q,3] @return [Q] int64 on the queries' device
  /// @throws std::invalid_argument when the index is empty
  torch::Tensor nearest(const torch::Tensor& queries) const;
  int64_t size() const { return size_; }
  /// The points, on the device they were given on. [P,3]
  const torch::Tensor& points() const { return points_; }
  /// The points as contiguous float on the CPU. [P,3]
  const torch::Tensor& cpu_points() const { return cpu_; }

 private:
  struct Search;
  std::unique_ptr<Search> search_;
  torch::Tensor points_, cpu_;
  int64_t size_ = 0;
};

/// Exact nearest neighbours of `queries` among `reference`: every pair for few pairs or on CUDA
/// (chunked), a PointIndex on the CPU otherwise. @param[in] reference [R,3], R ≥ 1 @param[in] queries [Q,3] @return [Q] int64
torch::Tensor nearest_neighbors(const torch::Tensor& reference, const torch::Tensor& queries);

/// The two directions of a Chamfer distance (mean squared distances, m²), differentiable in the mesh.
struct ChamferTerms {
  torch::Tensor scan_to_mesh;  ///< mean over scan points of the squared distance to the nearest mesh vertex
  torch::Tensor mesh_to_scan;  ///< mean over mesh vertices of the squared distance to the nearest scan point
  double search_seconds = 0;   ///< time spent finding the nearest neighbours (both directions)
  torch::Tensor total() const { return scan_to_mesh + mesh_to_scan; }
};

/// Bidirectional Chamfer between mesh vertices [V,3] (requires grad as needed) and a scan given
/// by its index. An empty scan gives zero terms that still belong to the graph (no NaN).
ChamferTerms chamfer(const torch::Tensor& mesh_vertices, const PointIndex& scan);

/// Chamfer of F meshes against F scans at once (the completion's dense term): the searches run
/// in parallel over frames, the distances as a few batched ops. Frames whose scan is empty give 0.
/// @param[in] meshes [F,V,3] @param[in] scans F indices @param[out] search_seconds time in the searches (optional)
/// @param[in] coverage_weighted weight each frame's mesh → scan term by min(1, P_f / V): a sparse
///   scan leaves most vertices far from any point (about the points' spacing), a floor that pulls
///   the mesh towards the few points; dense scans keep both directions in full
/// @param[in] mesh_to_scan_vertices optional [S] vertex indices: the mesh → scan term is the mean
///   over these vertices only (an unbiased estimate of the mean over all V when they are drawn at
///   random), which saves most queries when that term weighs little (sparse scans, coverage weighted)
/// @return [F] per-frame totals scan_to_mesh + mesh_to_scan (m²), differentiable in the meshes
torch::Tensor chamfer_frames(const torch::Tensor& meshes, const std::vector<PointIndex>& scans, double* search_seconds = nullptr,
                             bool coverage_weighted = false, const torch::Tensor& mesh_to_scan_vertices = {});

/// The same by comparing every pair (O(P·V) memory and time): the reference the fast version is
/// tested and benchmarked against.
ChamferTerms chamfer_brute_force(const torch::Tensor& mesh_vertices, const torch::Tensor& scan_points);

/// Mean Euclidean Chamfer distance (m) between two point sets, symmetric: ½(mean_a d(a, B) + mean_b d(b, A)),
/// no gradients; the evaluation measure of the completion benchmark (Table 1). [A,3], [B,3], both non-empty.
double chamfer_distance_m(const torch::Tensor& a, const torch::Tensor& b);

}  // namespace motionspace
