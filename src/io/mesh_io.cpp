#include "motionspace/io/mesh_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <initializer_list>
#include <sstream>

#include "motionspace/io/atomic_file.h"
#include "motionspace/io/npz.h"
#include "motionspace/io/parse_error.h"

namespace motionspace {
namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && std::equal(suffix.rbegin(), suffix.rend(), s.rbegin(),
                                                 [](char a, char b) { return std::tolower(a) == std::tolower(b); });
}

int type_size(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

double read_binary(const char* p, const std::string& t) {
  if (t == "char" || t == "int8") return static_cast<double>(*reinterpret_cast<const int8_t*>(p));
  if (t == "uchar" || t == "uint8") return static_cast<double>(*reinterpret_cast<const uint8_t*>(p));
  auto get = [&](auto v) { std::memcpy(&v, p, sizeof(v)); return static_cast<double>(v); };
  if (t == "short" || t == "int16") return get(int16_t{});
  if (t == "ushort" || t == "uint16") return get(uint16_t{});
  if (t == "int" || t == "int32") return get(int32_t{});
  if (t == "uint" || t == "uint32") return get(uint32_t{});
  if (t == "float" || t == "float32") return get(float{});
  return get(double{});
}

struct PlyProperty {
  std::string name, type, count_type;  // count_type set for lists
};
struct PlyElement {
  std::string name;
  int64_t count = 0;
  std::vector<PlyProperty> props;
};

/// What a PLY header declares, and where its data start.
struct PlyHeader {
  std::string format;  ///< "ascii" or "binary_little_endian"
  std::vector<PlyElement> elements;
  size_t data_start = 0;
};

/// One `property …` line of the header into `element`.
void parse_ply_property(const std::string& path, int lineno, const std::string& line, std::istringstream& words, PlyElement& element) {
  PlyProperty p;
  std::string type;
  words >> type;
  if (type == "list") {
    words >> p.count_type >> p.type >> p.name;
  } else {
    p.type = type;
    words >> p.name;
  }
  if (!words || type_size(p.type) == 0 || (!p.count_type.empty() && type_size(p.count_type) == 0))
    throw ParseError(path, "line " + std::to_string(lineno), "unsupported property '" + line + "'");
  element.props.push_back(p);
}

PlyHeader parse_ply_header(const std::string& path, const std::string& text) {
  std::istringstream in(text);
  std::string line;
  PlyHeader h;
  int lineno = 0;
  if (!std::getline(in, line) || line.rfind("ply", 0) != 0) throw ParseError(path, "line 1", "expected 'ply'");
  ++lineno;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "format") {
      words >> h.format;
    } else if (keyword == "element") {
      PlyElement e;
      words >> e.name >> e.count;
      if (!words || e.count < 0) throw ParseError(path, "line " + std::to_string(lineno), "malformed element line");
      h.elements.push_back(e);
    } else if (keyword == "property") {
      if (h.elements.empty()) throw ParseError(path, "line " + std::to_string(lineno), "property before element");
      parse_ply_property(path, lineno, line, words, h.elements.back());
    } else if (keyword == "end_header") {
      break;
    }
  }
  if (h.format != "ascii" && h.format != "binary_little_endian")
    throw ParseError(path, "header", "unsupported PLY format '" + h.format + "' (ascii or binary_little_endian)");
  h.data_start = in.tellg() < 0 ? text.size() : static_cast<size_t>(in.tellg());
  return h;
}

/// Reads the values of a PLY body one at a time, binary or ASCII, naming the element in errors.
class PlyValueReader {
 public:
  PlyValueReader(const std::string& path, const std::string& text, size_t start, bool binary)
      : path_(path), text_(text), pos_(start), binary_(binary) {}
  /// The next value of `type` in element `element`.
  double next(const std::string& type, const std::string& element) { return binary_ ? next_binary(type, element) : next_ascii(element); }
  size_t position() const { return pos_; }

 private:
  double next_binary(const std::string& type, const std::string& element) {
    const int size = type_size(type);
    if (pos_ + static_cast<size_t>(size) > text_.size()) throw ParseError(path_, "element " + element, "truncated binary data");
    const double v = read_binary(text_.data() + pos_, type);
    pos_ += static_cast<size_t>(size);
    return v;
  }
  double next_ascii(const std::string& element) {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
    size_t end = pos_;
    while (end < text_.size() && !std::isspace(static_cast<unsigned char>(text_[end]))) ++end;
    if (end == pos_) throw ParseError(path_, "element " + element, "truncated ASCII data");
    char* stop = nullptr;
    const std::string token = text_.substr(pos_, end - pos_);
    const double v = std::strtod(token.c_str(), &stop);
    if (stop == token.c_str()) throw ParseError(path_, "element " + element, "bad number '" + token + "'");
    pos_ = end;
    return v;
  }
  const std::string& path_;
  const std::string& text_;
  size_t pos_;
  bool binary_;
};

/// Index of the last property of `e` with one of `names`, or −1.
int property_index(const PlyElement& e, std::initializer_list<const char*> names) {
  int found = -1;
  for (size_t k = 0; k < e.props.size(); ++k)
    for (const char* name : names)
      if (e.props[k].name == name) found = static_cast<int>(k);
  return found;
}

/// Reads every row of `e`, appending vertex positions to `vertices` and fan-triangulated faces to `faces`.
void read_ply_element(const std::string& path, const std::string& text, const PlyElement& e, PlyValueReader& reader, std::vector<float>& vertices,
                      std::vector<int64_t>& faces) {
  const int ix = property_index(e, {"x"}), iy = property_index(e, {"y"}), iz = property_index(e, {"z"});
  const int iface = property_index(e, {"vertex_indices", "vertex_index"});
  if (e.name == "vertex" && (ix < 0 || iy < 0 || iz < 0)) throw ParseError(path, "element vertex", "needs x, y and z properties");
  // Every row of an element with properties takes at least a byte: a larger count is corrupt
  // (and a row without properties reads nothing, so a huge count would only spin).
  const size_t pos = reader.position();
  if (e.props.empty() ? e.count > 0 : e.count > static_cast<int64_t>(text.size() - std::min(pos, text.size())))
    throw ParseError(path, "element " + e.name, fmt::format("{} rows cannot fit in the file's {} bytes", e.count, text.size()));
  for (int64_t r = 0; r < e.count; ++r) {
    std::vector<double> values(e.props.size(), 0.0);
    std::vector<int64_t> list;
    for (size_t k = 0; k < e.props.size(); ++k) {
      const auto& p = e.props[k];
      if (p.count_type.empty()) {
        values[k] = reader.next(p.type, e.name);
        continue;
      }
      const double n = reader.next(p.count_type, e.name);
      if (!(n >= 0 && n <= 1e6) || n != std::floor(n)) throw ParseError(path, "element " + e.name, "bad list length");
      for (int q = 0; q < static_cast<int>(n); ++q) {
        const double v = reader.next(p.type, e.name);
        if (static_cast<int>(k) != iface) continue;
        if (!(std::abs(v) < 9e18)) throw ParseError(path, "element " + e.name, "bad vertex index");  // NaN too, before the cast
        list.push_back(static_cast<int64_t>(v));
      }
    }
    if (e.name == "vertex") {
      for (const int i : {ix, iy, iz}) vertices.push_back(static_cast<float>(values[static_cast<size_t>(i)]));
    } else if (e.name == "face") {
      for (size_t q = 2; q < list.size(); ++q) faces.insert(faces.end(), {list[0], list[q - 1], list[q]});
    }
  }
}

MeshData read_ply(const std::string& path, const std::string& text) {
  const PlyHeader header = parse_ply_header(path, text);
  PlyValueReader reader(path, text, header.data_start, header.format == "binary_little_endian");
  std::vector<float> vertices;
  std::vector<int64_t> faces;
  for (const auto& e : header.elements) read_ply_element(path, text, e, reader, vertices, faces);
  MeshData m;
  m.vertices = torch::from_blob(vertices.data(), {static_cast<int64_t>(vertices.size() / 3), 3}, torch::kFloat).clone();
  m.faces = torch::from_blob(faces.data(), {static_cast<int64_t>(faces.size() / 3), 3}, torch::kLong).clone();
  return m;
}

MeshData read_obj(const std::string& path, const std::string& text) {
  std::istringstream in(text);
  std::string line;
  std::vector<float> verts;
  std::vector<int64_t> faces;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    std::istringstream ls(line);
    std::string w;
    ls >> w;
    if (w == "v") {
      double x, y, z;
      if (!(ls >> x >> y >> z)) throw ParseError(path, "line " + std::to_string(lineno), "expected 'v x y z'");
      verts.insert(verts.end(), {static_cast<float>(x), static_cast<float>(y), static_cast<float>(z)});
    } else if (w == "f") {
      std::vector<int64_t> idx;
      std::string tok;
      while (ls >> tok) {
        const int64_t i = std::strtoll(tok.c_str(), nullptr, 10);
        const int64_t nv = static_cast<int64_t>(verts.size() / 3);
        const int64_t k = i < 0 ? nv + i : i - 1;
        if (i == 0 || k < 0) throw ParseError(path, "line " + std::to_string(lineno), "bad face index '" + tok + "'");
        idx.push_back(k);
      }
      if (idx.size() < 3) throw ParseError(path, "line " + std::to_string(lineno), "a face needs at least 3 vertices");
      for (size_t q = 2; q < idx.size(); ++q) faces.insert(faces.end(), {idx[0], idx[q - 1], idx[q]});
    }
  }
  MeshData m;
  m.vertices = torch::from_blob(verts.data(), {static_cast<int64_t>(verts.size() / 3), 3}, torch::kFloat).clone();
  m.faces = torch::from_blob(faces.data(), {static_cast<int64_t>(faces.size() / 3), 3}, torch::kLong).clone();
  if (m.faces.numel() && m.faces.max().item<int64_t>() >= m.vertices.size(0))
    throw ParseError(path, "f", "face index beyond the vertex count");
  return m;
}

}  // namespace

void write_mesh(const std::string& path, const torch::Tensor& vertices, const torch::Tensor& faces, const torch::Tensor& colors) {
  TORCH_CHECK(vertices.dim() == 2 && vertices.size(1) == 3, "write_mesh: expected vertices [V,3], got ", vertices.sizes());
  TORCH_CHECK(faces.dim() == 2 && faces.size(1) == 3, "write_mesh: expected faces [F,3], got ", faces.sizes());
  auto v = vertices.detach().to(torch::kCPU, torch::kFloat).contiguous();
  auto f = faces.to(torch::kCPU, torch::kInt).contiguous();
  const int64_t V = v.size(0), F = f.size(0);
  std::string out;
  if (ends_with(path, ".obj")) {
    std::ostringstream s;
    s.precision(7);
    s << "# motionspace mesh: " << V << " vertices, " << F << " faces\n";
    auto va = v.accessor<float, 2>();
    for (int64_t i = 0; i < V; ++i) s << "v " << va[i][0] << ' ' << va[i][1] << ' ' << va[i][2] << '\n';
    auto fa = f.accessor<int, 2>();
    for (int64_t i = 0; i < F; ++i) s << "f " << fa[i][0] + 1 << ' ' << fa[i][1] + 1 << ' ' << fa[i][2] + 1 << '\n';
    out = s.str();
  } else if (ends_with(path, ".ply")) {
    const bool has_color = colors.defined();
    torch::Tensor c;
    if (has_color) {
      TORCH_CHECK(colors.sizes() == vertices.sizes(), "write_mesh: expected colors [V,3], got ", colors.sizes());
      c = (colors.detach().to(torch::kCPU, torch::kFloat).clamp(0, 1) * 255).round().to(torch::kByte).contiguous();
    }
    std::ostringstream h;
    h << "ply\nformat binary_little_endian 1.0\ncomment motionspace\nelement vertex " << V
      << "\nproperty float x\nproperty float y\nproperty float z\n";
    if (has_color) h << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    h << "element face " << F << "\nproperty list uchar int vertex_indices\nend_header\n";
    out = h.str();
    const float* vp = v.data_ptr<float>();
    for (int64_t i = 0; i < V; ++i) {
      out.append(reinterpret_cast<const char*>(vp + 3 * i), 12);
      if (has_color) out.append(reinterpret_cast<const char*>(c.data_ptr<uint8_t>() + 3 * i), 3);
    }
    const int* fp = f.data_ptr<int>();
    for (int64_t i = 0; i < F; ++i) {
      out += static_cast<char>(3);
      out.append(reinterpret_cast<const char*>(fp + 3 * i), 12);
    }
  } else {
    throw std::invalid_argument(path + ": unknown mesh format (expected .obj or .ply)");
  }
  write_file_atomically(path, out);
}

MeshData read_mesh(const std::string& path) {
  const std::string text = read_file(path);
  if (ends_with(path, ".ply")) return read_ply(path, text);
  if (ends_with(path, ".obj")) return read_obj(path, text);
  throw ParseError(path, "", "unknown mesh format (expected .obj or .ply)");
}

}  // namespace motionspace
