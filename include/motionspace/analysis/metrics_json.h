#pragma once
/// @file metrics_json.h
/// Tensors as the values of the analyses' `metrics.json` (and of their Python dicts).
#include <torch/types.h>

#include <cstdint>
#include <vector>

namespace motionspace {

/// A tensor's values as doubles, flattened (CPU copy).
std::vector<double> to_doubles(const torch::Tensor& t);
/// The rows of an integer matrix. @param[in] M [R,C] @return R rows of C values
std::vector<std::vector<int64_t>> to_integer_rows(const torch::Tensor& M);

}  // namespace motionspace
