#pragma once
/// @file scan_simulation.h
/// Synthetic sparse observations for the completion benchmark (Table 1 protocol): points drawn
/// uniformly over a mesh's surface area with noise, and markers on fixed, well-spread vertices.
#include <torch/types.h>

#include <cstdint>

#include "motionspace/geometry/farthest_point_sampling.h"

namespace motionspace {

/// `count` points uniformly distributed over the surface area of a triangle mesh (faces drawn
/// with probability ∝ area, then uniform barycentric coordinates), plus isotropic Gaussian noise.
/// @param[in] vertices [V,3] @param[in] faces [F,3] int64 @param[in] noise_std metres
/// @return [count,3] on the vertices' device (count = 0 gives an empty [0,3])
torch::Tensor sample_surface(const torch::Tensor& vertices, const torch::Tensor& faces, int64_t count, double noise_std = 0.0,
                             uint64_t seed = 0);

/// `count` vertex indices spread over a mesh by farthest-point sampling, starting from the vertex
/// nearest the centroid: a fixed, deterministic marker placement. @param[in] vertices [V,3] @return [count] int64
torch::Tensor spread_vertices(const torch::Tensor& vertices, int64_t count);

}  // namespace motionspace
