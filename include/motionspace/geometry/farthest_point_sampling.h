#pragma once
/// @file farthest_point_sampling.h
/// A well-spread subset of a point set: marker vertices on a body, latent codes that cover a space.
#include <torch/types.h>

#include <cstdint>

namespace motionspace {

/// `count` indices of points spread over a set by farthest-point sampling (Euclidean, any
/// dimension), starting from the point nearest the centroid. @param[in] points [P,D] @return [count] int64
torch::Tensor farthest_point_sampling(const torch::Tensor& points, int64_t count);

}  // namespace motionspace
