#pragma once
/// @file npz.h
/// numpy `.npz` archives (a zip of `.npy` files) read and written through libzip, so every file
/// motionspace writes opens with `numpy.load` and the `model.npz` files of SMPL/AMASS load here.
/// Supported dtypes: bool, (u)int8/16/32/64, float32/64, fixed-width unicode (`<U`) and bytes (`|S`);
/// little-endian, C or Fortran order. Object arrays (pickles) are reported as unsupported.
#include <torch/types.h>

#include <map>
#include <string>
#include <vector>

namespace motionspace {

/// One `.npy` entry as stored: dtype string, shape and raw C-order bytes.
struct NpyArray {
  std::string descr;           ///< numpy dtype string, e.g. "<f4", "<U12"
  std::vector<int64_t> shape;  ///< empty for a 0-d array
  std::string data;            ///< raw little-endian bytes in C order
  int64_t numel() const;
};

/// A loaded `.npz` archive. Accessors throw ParseError naming the file and the key.
class NpzFile {
 public:
  /// Reads every entry of the archive at `path`.
  static NpzFile load(const std::string& path);
  /// An archive held in memory (e.g. `NpzWriter::arrays()`); `path` names it in errors.
  static NpzFile from_arrays(std::string path, std::map<std::string, NpyArray> arrays);
  /// Every entry, by key.
  const std::map<std::string, NpyArray>& arrays() const { return arrays_; }

  const std::string& path() const { return path_; }
  bool has(const std::string& key) const { return arrays_.count(key) > 0; }
  std::vector<std::string> keys() const;
  const NpyArray& raw(const std::string& key) const;

  /// Numeric entry as a CPU tensor of the same dtype (uint32/uint64/uint16 widen to int64/int32).
  torch::Tensor tensor(const std::string& key) const;
  /// Numeric entry converted to `dtype`, checked against `shape` (-1 = any size) and, for floating
  /// dtypes, for NaN/Inf. Errors read "FILE: KEY: expected shape [*,24,3], got [10,23,3]".
  torch::Tensor tensor(const std::string& key, torch::ScalarType dtype, const std::vector<int64_t>& shape) const;
  /// String entry (any shape) flattened in C order.
  std::vector<std::string> strings(const std::string& key) const;
  /// A string entry holding exactly one string (0-d or one element).
  std::string string(const std::string& key) const;
  /// A numeric entry holding exactly one value.
  double scalar(const std::string& key) const;

 private:
  std::string path_;
  std::map<std::string, NpyArray> arrays_;
};

/// Builds an `.npz` archive in memory and writes it atomically.
class NpzWriter {
 public:
  /// Adds a tensor (any device, any layout; stored as C-order little-endian).
  void add(const std::string& key, const torch::Tensor& tensor);
  /// Adds a 1-d unicode array (numpy `<U`).
  void add_strings(const std::string& key, const std::vector<std::string>& values);
  /// Adds an array as stored bytes (any dtype numpy knows, e.g. "<u4"); the caller owns validity.
  void add_raw(const std::string& key, NpyArray array) { arrays_[key] = std::move(array); }
  /// Adds a 0-d unicode array (read back in numpy as `str(f[key])`).
  void add_string(const std::string& key, const std::string& value);
  /// Writes all entries to `path` (temporary file + rename). `compress` uses deflate as
  /// `numpy.savez_compressed` does.
  void save(const std::string& path, bool compress = false) const;
  /// The entries added so far, by key.
  const std::map<std::string, NpyArray>& arrays() const { return arrays_; }

 private:
  std::map<std::string, NpyArray> arrays_;
};

/// "[10,23,3]" for messages.
std::string shape_to_string(c10::IntArrayRef shape);
/// Checks `t` against `shape` (-1 = any); throws ParseError(file, key, "expected shape …, got …").
void require_shape(const torch::Tensor& t, const std::vector<int64_t>& shape, const std::string& file,
                   const std::string& key);
/// Throws ParseError(file, key, "contains NaN or Inf") for non-finite floating tensors.
void require_finite(const torch::Tensor& t, const std::string& file, const std::string& key);

/// Serialises one array in the `.npy` v1.0 format (exposed for tests).
std::string encode_npy(const NpyArray& array);
/// Parses one `.npy` blob; `file`/`key` only name it in errors.
NpyArray decode_npy(const std::string& blob, const std::string& file, const std::string& key);

}  // namespace motionspace
