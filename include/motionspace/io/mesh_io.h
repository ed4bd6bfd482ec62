#pragma once
/// @file mesh_io.h
/// Triangle meshes out (and in, for tests and scans): Wavefront OBJ and binary little-endian PLY.
#include <torch/types.h>

#include <string>

namespace motionspace {

/// Writes one mesh atomically; the format follows the extension (.obj or .ply).
/// @param[in] path      output file
/// @param[in] vertices  [V,3] (any device)
/// @param[in] faces     [F,3] integer indices
/// @param[in] colors    optional [V,3] in [0,1] (PLY only: uchar red/green/blue properties)
void write_mesh(const std::string& path, const torch::Tensor& vertices, const torch::Tensor& faces,
                const torch::Tensor& colors = {});

/// A mesh read back (vertices [V,3] float, faces [F,3] int64).
struct MeshData {
  torch::Tensor vertices, faces;
};
/// Reads OBJ (v/f lines, polygons fan-triangulated) or PLY (ASCII or binary little-endian, vertex
/// x/y/z float/double, face list). Throws ParseError with the line or element on malformed input.
MeshData read_mesh(const std::string& path);

}  // namespace motionspace
