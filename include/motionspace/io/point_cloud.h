#pragma once
/// @file point_cloud.h
/// Sparse 4D input for completion (Section 5): per-frame unordered point clouds, markers and
/// timestamps. Every loader checks counts and finiteness and throws ParseError naming the file and
/// the position (line, npz key, element).
#include <torch/types.h>

#include <string>
#include <vector>

namespace motionspace {

/// One scan: `.ply` (ASCII or binary little-endian; the vertex x/y/z, faces ignored), `.obj` (`v`
/// lines), `.xyz`/`.txt`/`.pts` (three numbers per line, more columns ignored, `#` comments) or
/// `.npz` (`points [P,3]`). P = 0 is allowed (an empty frame). @return [P,3] float32
torch::Tensor load_point_cloud(const std::string& path);

/// A scan sequence and, where the file records them, its frame times.
struct ScanSequence {
  std::vector<torch::Tensor> scans;  ///< one [P_t,3] tensor per frame, in order
  std::vector<double> times;         ///< seconds per frame when the input gives a frame rate, else empty
};

/// A scan sequence. Each path is a file (one frame) or a directory (its scan files, sorted by
/// name, one frame each); an `.npz` holding `points [ΣP,3]` and `offsets [T+1]` is T frames; an
/// AMASS-style mocap `.npz` holding `markers [T,K,3]` without `vids` is T frames of unlabelled
/// points (NaN = a marker not seen in that frame), its `mocap_framerate` giving the times t/fps.
ScanSequence load_scans(const std::vector<std::string>& paths);

/// Writes a scan as binary little-endian PLY (atomically), e.g. for the completion benchmark.
void save_point_cloud(const std::string& path, const torch::Tensor& points);

/// Markers on the body: positions per frame of K markers sitting on known vertices.
struct Markers {
  torch::Tensor positions;   ///< [T,K,3] metres
  torch::Tensor vertex_ids;  ///< [K] int64 body vertices the markers sit on
  torch::Tensor observed;    ///< [T,K] bool: false where a marker is missing (NaN in the file)
  int64_t num_frames() const { return positions.defined() ? positions.size(0) : 0; }
};

/// AMASS-style npz (`markers [T,K,3]`, `vids [K]`; NaN marks a missing marker, Inf is rejected) or
/// CSV with a header `frame,vertex,x,y,z` and one row per observed marker (frames 0-based).
/// Vertex indices are checked against `num_vertices` when it is > 0.
Markers load_markers(const std::string& path, int64_t num_vertices = 0);

/// Timestamps (s) of the given frames: `.npz` (`times [T]`) or text (one number per line or
/// comma-separated, `#` comments). Must be finite and strictly increasing.
std::vector<double> load_times(const std::string& path);

}  // namespace motionspace
