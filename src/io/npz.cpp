#include "motionspace/io/npz.h"

#include <zip.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <vector>

#include "motionspace/io/atomic_file.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {

constexpr char kNpyMagic[] = "\x93NUMPY";

struct DtypeInfo {
  char kind = 0;      // 'f','i','u','b','U','S'
  int64_t size = 0;   // bytes per element (U: 4 * chars)
};

DtypeInfo parse_descr(const std::string& descr, const std::string& file, const std::string& key) {
  if (descr.size() < 3) throw ParseError(file, key, "unsupported dtype '" + descr + "'");
  const char order = descr[0];
  if (order == '>') throw ParseError(file, key, "big-endian dtype '" + descr + "' is not supported; save it little-endian");
  if (order != '<' && order != '|' && order != '=') throw ParseError(file, key, "unsupported dtype '" + descr + "'");
  DtypeInfo info;
  info.kind = descr[1];
  try {
    info.size = std::stoll(descr.substr(2));
  } catch (...) {
    throw ParseError(file, key, "unsupported dtype '" + descr + "'");
  }
  if (info.size <= 0 || info.size > (1 << 20)) throw ParseError(file, key, "unsupported dtype '" + descr + "'");  // before the ×4
  if (info.kind == 'U') info.size *= 4;
  const std::string k(1, info.kind);
  if (std::string("fiubUS").find(info.kind) == std::string::npos)
    throw ParseError(file, key, "unsupported dtype '" + descr + "' (object arrays and pickles cannot be read)");
  if (info.size <= 0 || info.size > (1 << 20)) throw ParseError(file, key, "unsupported dtype '" + descr + "'");
  return info;
}

std::string find_value(const std::string& header, const std::string& name, const std::string& file,
                       const std::string& key) {
  const auto p = header.find("'" + name + "'");
  if (p == std::string::npos) throw ParseError(file, key, "npy header lacks '" + name + "'");
  auto colon = header.find(':', p);
  if (colon == std::string::npos) throw ParseError(file, key, "malformed npy header");
  return header.substr(colon + 1);
}

void append_utf8(std::string& out, uint32_t cp) {
  if (cp < 0x80) {
    out += static_cast<char>(cp);
  } else if (cp < 0x800) {
    out += static_cast<char>(0xC0 | (cp >> 6));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else if (cp < 0x10000) {
    out += static_cast<char>(0xE0 | (cp >> 12));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else {
    out += static_cast<char>(0xF0 | (cp >> 18));
    out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  }
}

std::vector<uint32_t> utf8_to_codepoints(const std::string& s) {
  std::vector<uint32_t> cps;
  for (size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    int len = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 ? 4 : 1;
    uint32_t cp = len == 1 ? c : len == 2 ? (c & 0x1F) : len == 3 ? (c & 0x0F) : (c & 0x07);
    for (int k = 1; k < len && i + k < s.size(); ++k) cp = (cp << 6) | (static_cast<unsigned char>(s[i + k]) & 0x3F);
    cps.push_back(cp);
    i += static_cast<size_t>(len);
  }
  return cps;
}

std::string descr_of(torch::ScalarType t) {
  switch (t) {
    case torch::kFloat: return "<f4";
    case torch::kDouble: return "<f8";
    case torch::kInt: return "<i4";
    case torch::kLong: return "<i8";
    case torch::kShort: return "<i2";
    case torch::kByte: return "|u1";
    case torch::kChar: return "|i1";
    case torch::kBool: return "|b1";
    default: throw std::invalid_argument(std::string("npz: cannot store tensors of dtype ") + c10::toString(t));
  }
}

}  // namespace

int64_t NpyArray::numel() const {
  int64_t n = 1;
  for (auto s : shape)
    if (s < 0 || __builtin_mul_overflow(n, s, &n)) return -1;  // a corrupt header's shape
  return n;
}

std::string shape_to_string(c10::IntArrayRef shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ",";
    s += shape[i] < 0 ? std::string("*") : std::to_string(shape[i]);
  }
  return s + "]";
}

void require_shape(const torch::Tensor& t, const std::vector<int64_t>& shape, const std::string& file,
                   const std::string& key) {
  bool ok = t.dim() == static_cast<int64_t>(shape.size());
  for (size_t i = 0; ok && i < shape.size(); ++i) ok = shape[i] < 0 || t.size(static_cast<int64_t>(i)) == shape[i];
  if (!ok) throw ParseError(file, key, "expected shape " + shape_to_string(shape) + ", got " + shape_to_string(t.sizes()));
}

void require_finite(const torch::Tensor& t, const std::string& file, const std::string& key) {
  if (t.is_floating_point() && t.numel() > 0 && !torch::isfinite(t).all().item<bool>())
    throw ParseError(file, key, "contains NaN or Inf");
}

std::string encode_npy(const NpyArray& a) {
  std::ostringstream h;
  h << "{'descr': '" << a.descr << "', 'fortran_order': False, 'shape': (";
  for (size_t i = 0; i < a.shape.size(); ++i) h << a.shape[i] << (a.shape.size() == 1 || i + 1 < a.shape.size() ? "," : "");
  h << "), }";
  std::string header = h.str();
  // Pad with spaces so that magic(6)+version(2)+len(2)+header+'\n' is a multiple of 64.
  const size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header += '\n';
  std::string out(kNpyMagic, 6);
  out += '\x01';
  out += '\x00';
  const auto len = static_cast<uint16_t>(header.size());
  out += static_cast<char>(len & 0xFF);
  out += static_cast<char>(len >> 8);
  out += header;
  out += a.data;
  return out;
}

namespace {

/// The npy header's extent: where its text starts and how long it is (versions 1, 2, 3).
std::pair<size_t, size_t> npy_header_extent(const std::string& blob, const std::string& file, const std::string& key) {
  if (blob.size() < 10 || blob.compare(0, 6, std::string(kNpyMagic, 6)) != 0)
    throw ParseError(file, key, "not an npy array (bad magic)");
  const int major = static_cast<unsigned char>(blob[6]);
  size_t header_len = 0, offset = 0;
  if (major == 1) {
    header_len = static_cast<unsigned char>(blob[8]) | (static_cast<size_t>(static_cast<unsigned char>(blob[9])) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (blob.size() < 12) throw ParseError(file, key, "truncated npy header");
    for (int i = 0; i < 4; ++i) header_len |= static_cast<size_t>(static_cast<unsigned char>(blob[8 + i])) << (8 * i);
    offset = 12;
  } else {
    throw ParseError(file, key, "unsupported npy version " + std::to_string(major));
  }
  if (offset + header_len > blob.size()) throw ParseError(file, key, "truncated npy header");
  return {offset, header_len};
}

/// The header's 'descr' string, e.g. "<f4".
std::string npy_descr(const std::string& header, const std::string& file, const std::string& key) {
  std::string v = find_value(header, "descr", file, key);
  const auto q0 = v.find('\'');
  const auto q1 = q0 == std::string::npos ? q0 : v.find('\'', q0 + 1);
  if (q1 == std::string::npos) throw ParseError(file, key, "unsupported dtype in header (structured arrays cannot be read)");
  return v.substr(q0 + 1, q1 - q0 - 1);
}

/// The header's shape; its byte strides (the product of the non-zero dimensions and the element
/// size) must fit in 64 bits, as the Fortran reorder views the data as bytes.
std::vector<int64_t> npy_shape(const std::string& header, int64_t element_size, const std::string& file, const std::string& key) {
  std::string v = find_value(header, "shape", file, key);
  const auto p0 = v.find('('), p1 = v.find(')');
  if (p0 == std::string::npos || p1 == std::string::npos || p1 < p0) throw ParseError(file, key, "malformed shape in npy header");
  std::stringstream ss(v.substr(p0 + 1, p1 - p0 - 1));
  std::vector<int64_t> shape;
  int64_t nonzero_product = std::max<int64_t>(element_size, 1);
  for (std::string item; std::getline(ss, item, ',');) {
    if (item.find_first_not_of(" ") == std::string::npos) continue;
    try {
      const long long d = std::stoll(item);
      if (d < 0) throw std::out_of_range("negative");
      shape.push_back(d);
      if (d > 0 && __builtin_mul_overflow(nonzero_product, static_cast<int64_t>(d), &nonzero_product)) throw std::out_of_range("too large");
    } catch (...) {
      throw ParseError(file, key, "malformed shape in npy header");
    }
  }
  return shape;
}

/// Fortran-ordered data reordered to C order in place, through torch (bytes views, so strings too).
void fortran_to_c_order(NpyArray& a, int64_t element_size) {
  const int64_t n = a.numel();
  std::vector<int64_t> reversed(a.shape.rbegin(), a.shape.rend());
  std::vector<int64_t> byte_shape = reversed;
  byte_shape.push_back(element_size);
  auto elements = torch::from_blob(a.data.data(), {n, element_size}, torch::kByte).view(byte_shape);
  std::vector<int64_t> perm;
  for (int64_t d = static_cast<int64_t>(reversed.size()) - 1; d >= 0; --d) perm.push_back(d);
  perm.push_back(static_cast<int64_t>(reversed.size()));
  auto c = elements.permute(perm).contiguous();
  a.data.assign(reinterpret_cast<const char*>(c.data_ptr()), a.data.size());
}

}  // namespace

NpyArray decode_npy(const std::string& blob, const std::string& file, const std::string& key) {
  const auto [offset, header_len] = npy_header_extent(blob, file, key);
  const std::string header = blob.substr(offset, header_len);
  NpyArray a;
  a.descr = npy_descr(header, file, key);
  const DtypeInfo info = parse_descr(a.descr, file, key);
  const bool fortran = find_value(header, "fortran_order", file, key).find("True") <
                       find_value(header, "fortran_order", file, key).find(',');
  a.shape = npy_shape(header, info.size, file, key);
  // The data: as many bytes as the shape needs, checked before they are multiplied out.
  const int64_t n = a.numel();
  const size_t start = offset + header_len;
  if (n < 0 || static_cast<uint64_t>(n) > (blob.size() - start) / static_cast<size_t>(std::max<int64_t>(info.size, 1)))
    throw ParseError(file, key, "shape " + shape_to_string(a.shape) + " needs more data than the entry's " + std::to_string(blob.size() - start) + " bytes");
  const size_t bytes = static_cast<size_t>(n) * static_cast<size_t>(info.size);
  if (blob.size() - start < bytes)
    throw ParseError(file, key, "truncated data: expected " + std::to_string(bytes) + " bytes, got " + std::to_string(blob.size() - start));
  a.data = blob.substr(start, bytes);
  if (fortran && a.shape.size() > 1 && n > 0) fortran_to_c_order(a, info.size);
  return a;
}

NpzFile NpzFile::from_arrays(std::string path, std::map<std::string, NpyArray> arrays) {
  NpzFile f;
  f.path_ = std::move(path);
  f.arrays_ = std::move(arrays);
  return f;
}

NpzFile NpzFile::load(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw ParseError(path, "", "is a directory, expected an npz file");
  int err = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_RDONLY, &err);
  if (!z) {
    zip_error_t ze;
    zip_error_init_with_code(&ze, err);
    std::string msg = zip_error_strerror(&ze);
    zip_error_fini(&ze);
    throw ParseError(path, "", "cannot open as npz archive: " + msg);
  }
  NpzFile f;
  f.path_ = path;
  const zip_int64_t count = zip_get_num_entries(z, 0);
  try {
    for (zip_int64_t i = 0; i < count; ++i) {
      zip_stat_t st;
      if (zip_stat_index(z, static_cast<zip_uint64_t>(i), 0, &st) != 0) throw ParseError(path, "", "corrupt zip directory");
      std::string name = st.name;
      if (name.size() < 4 || name.compare(name.size() - 4, 4, ".npy") != 0) continue;
      std::string key = name.substr(0, name.size() - 4);
      zip_file_t* zf = zip_fopen_index(z, static_cast<zip_uint64_t>(i), 0);
      if (!zf) throw ParseError(path, key, "cannot read entry");
      // Read in chunks: memory follows the data there is, not the size the directory claims.
      std::string blob;
      std::vector<char> chunk(1 << 20);
      zip_int64_t got = 0;
      while ((got = zip_fread(zf, chunk.data(), chunk.size())) > 0) blob.append(chunk.data(), static_cast<size_t>(got));
      zip_fclose(zf);
      if (got < 0 || blob.size() != static_cast<size_t>(st.size)) throw ParseError(path, key, "corrupt or truncated entry");
      f.arrays_.emplace(key, decode_npy(blob, path, key));
    }
  } catch (...) {
    zip_discard(z);
    throw;
  }
  zip_discard(z);
  return f;
}

std::vector<std::string> NpzFile::keys() const {
  std::vector<std::string> k;
  for (const auto& kv : arrays_) k.push_back(kv.first);
  return k;
}

const NpyArray& NpzFile::raw(const std::string& key) const {
  auto it = arrays_.find(key);
  if (it == arrays_.end()) throw ParseError(path_, key, "missing key");
  return it->second;
}

torch::Tensor NpzFile::tensor(const std::string& key) const {
  const NpyArray& a = raw(key);
  const DtypeInfo info = parse_descr(a.descr, path_, key);
  torch::ScalarType st;
  bool widen_unsigned = false;
  switch (info.kind) {
    case 'f': st = info.size == 4 ? torch::kFloat : info.size == 8 ? torch::kDouble : torch::kHalf; break;
    case 'i': st = info.size == 1 ? torch::kChar : info.size == 2 ? torch::kShort : info.size == 4 ? torch::kInt : torch::kLong; break;
    case 'u':
      if (info.size == 1) st = torch::kByte; else { st = info.size == 2 ? torch::kShort : info.size == 4 ? torch::kInt : torch::kLong; widen_unsigned = true; }
      break;
    case 'b': st = torch::kBool; break;
    default: throw ParseError(path_, key, "expected a numeric array, got dtype '" + a.descr + "'");
  }
  // The tensor views the data at the scalar type's size: any other element size (e.g. '<i6')
  // would read past the data.
  if (static_cast<int64_t>(c10::elementSize(st)) != info.size)
    throw ParseError(path_, key, "unsupported element size " + std::to_string(info.size) + " for dtype '" + a.descr + "'");
  auto t = torch::from_blob(const_cast<char*>(a.data.data()), a.shape, st).clone();
  if (widen_unsigned) {
    // Reinterpret the bits as unsigned and widen: uint16 -> int32, uint32/uint64 -> int64.
    if (info.size == 2) t = t.to(torch::kInt).bitwise_and(0xFFFF);
    else if (info.size == 4) t = t.to(torch::kLong).bitwise_and(static_cast<int64_t>(0xFFFFFFFFLL));
  }
  return t;
}

torch::Tensor NpzFile::tensor(const std::string& key, torch::ScalarType dtype, const std::vector<int64_t>& shape) const {
  auto t = tensor(key);
  if (t.scalar_type() == torch::kBool && dtype != torch::kBool) t = t.to(torch::kLong);
  if (c10::isFloatingType(dtype) || !c10::isFloatingType(t.scalar_type())) {
    t = t.to(dtype);
  } else {
    throw ParseError(path_, key, std::string("expected an integer array, got dtype '") + raw(key).descr + "'");
  }
  require_shape(t, shape, path_, key);
  require_finite(t, path_, key);
  return t;
}

std::vector<std::string> NpzFile::strings(const std::string& key) const {
  const NpyArray& a = raw(key);
  const DtypeInfo info = parse_descr(a.descr, path_, key);
  if (info.kind != 'U' && info.kind != 'S') throw ParseError(path_, key, "expected a string array, got dtype '" + a.descr + "'");
  std::vector<std::string> out;
  const int64_t n = a.numel();
  for (int64_t i = 0; i < n; ++i) {
    const char* p = a.data.data() + i * info.size;
    std::string s;
    if (info.kind == 'S') {
      s.assign(p, strnlen(p, static_cast<size_t>(info.size)));
    } else {
      for (int64_t c = 0; c < info.size / 4; ++c) {
        uint32_t cp = 0;
        std::memcpy(&cp, p + 4 * c, 4);
        if (cp == 0) break;
        append_utf8(s, cp);
      }
    }
    out.push_back(std::move(s));
  }
  return out;
}

std::string NpzFile::string(const std::string& key) const {
  auto v = strings(key);
  if (v.size() != 1) throw ParseError(path_, key, "expected one string, got " + std::to_string(v.size()));
  return v[0];
}

double NpzFile::scalar(const std::string& key) const {
  auto t = tensor(key);
  if (t.numel() != 1) throw ParseError(path_, key, "expected one value, got shape " + shape_to_string(t.sizes()));
  const double v = t.to(torch::kDouble).item<double>();
  if (!std::isfinite(v)) throw ParseError(path_, key, "contains NaN or Inf");
  return v;
}

void NpzWriter::add(const std::string& key, const torch::Tensor& tensor) {
  auto t = tensor.detach().to(torch::kCPU).contiguous();
  NpyArray a;
  a.descr = descr_of(t.scalar_type());
  a.shape.assign(t.sizes().begin(), t.sizes().end());
  a.data.assign(reinterpret_cast<const char*>(t.data_ptr()), static_cast<size_t>(t.numel() * t.element_size()));
  arrays_[key] = std::move(a);
}

void NpzWriter::add_strings(const std::string& key, const std::vector<std::string>& values) {
  std::vector<std::vector<uint32_t>> cps;
  size_t width = 1;
  for (const auto& v : values) {
    cps.push_back(utf8_to_codepoints(v));
    width = std::max(width, cps.back().size());
  }
  NpyArray a;
  a.descr = "<U" + std::to_string(width);
  a.shape = {static_cast<int64_t>(values.size())};
  a.data.assign(values.size() * width * 4, '\0');
  for (size_t i = 0; i < cps.size(); ++i)
    std::memcpy(a.data.data() + i * width * 4, cps[i].data(), cps[i].size() * 4);
  arrays_[key] = std::move(a);
}

void NpzWriter::add_string(const std::string& key, const std::string& value) {
  add_strings(key, {value});
  arrays_[key].shape.clear();
}

void NpzWriter::save(const std::string& path, bool compress) const {
  write_atomically(path, [&](const std::string& tmp) {
    int err = 0;
    zip_t* z = zip_open(tmp.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
    if (!z) throw std::runtime_error(tmp + ": cannot create npz archive");
    std::vector<std::string> blobs;
    blobs.reserve(arrays_.size());
    for (const auto& kv : arrays_) {
      blobs.push_back(encode_npy(kv.second));
      zip_source_t* src = zip_source_buffer(z, blobs.back().data(), blobs.back().size(), 0);
      const zip_int64_t idx = src ? zip_file_add(z, (kv.first + ".npy").c_str(), src, ZIP_FL_OVERWRITE | ZIP_FL_ENC_UTF_8) : -1;
      if (idx < 0) {
        if (src) zip_source_free(src);
        zip_discard(z);
        throw std::runtime_error(tmp + ": cannot add entry '" + kv.first + "'");
      }
      zip_set_file_compression(z, static_cast<zip_uint64_t>(idx), compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0);
    }
    if (zip_close(z) != 0) {
      std::string msg = zip_strerror(z);
      zip_discard(z);
      throw std::runtime_error(tmp + ": cannot write npz archive: " + msg);
    }
  });
}

}  // namespace motionspace
