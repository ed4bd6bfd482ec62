#include "motionspace/io/mesh_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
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

MeshData read_ply(const std::string& path, const std::string& text) {
  std::istringstream in(text);
  std::string line, format;
  std::vector<PlyElement> elements;
  int lineno = 0;
  if (!std::getline(in, line) || line.rfind("ply", 0) != 0) throw ParseError(path, "line 1", "expected 'ply'");
  ++lineno;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string w;
    ls >> w;
    if (w == "format") ls >> format;
    else if (w == "element") {
      PlyElement e;
      ls >> e.name >> e.count;
      if (!ls || e.count < 0) throw ParseError(path, "line " + std::to_string(lineno), "malformed element line");
      elements.push_back(e);
    } else if (w == "property") {
      if (elements.empty()) throw ParseError(path, "line " + std::to_string(lineno), "property before element");
      PlyProperty p;
      std::string t;
      ls >> t;
      if (t == "list") ls >> p.count_type >> p.type >> p.name;
      else { p.type = t; ls >> p.name; }
      if (!ls || type_size(p.type) == 0 || (!p.count_type.empty() && type_size(p.count_type) == 0))
        throw ParseError(path, "line " + std::to_string(lineno), "unsupported property '" + line + "'");
      elements.back().props.push_back(p);
    } else if (w == "end_header") break;
  }
  if (format != "ascii" && format != "binary_little_endian")
    throw ParseError(path, "header", "unsupported PLY format '" + format + "' (ascii or binary_little_endian)");
  std::vector<float> verts;
  std::vector<int64_t> faces;
  const bool binary = format == "binary_little_endian";
  size_t pos = static_cast<size_t>(in.tellg());
  if (in.tellg() < 0) pos = text.size();
  for (const auto& e : elements) {
    int ix = -1, iy = -1, iz = -1, iface = -1;
    for (size_t k = 0; k < e.props.size(); ++k) {
      if (e.props[k].name == "x") ix = static_cast<int>(k);
      if (e.props[k].name == "y") iy = static_cast<int>(k);
      if (e.props[k].name == "z") iz = static_cast<int>(k);
      if (e.props[k].name == "vertex_indices" || e.props[k].name == "vertex_index") iface = static_cast<int>(k);
    }
    if (e.name == "vertex" && (ix < 0 || iy < 0 || iz < 0)) throw ParseError(path, "element vertex", "needs x, y and z properties");
    // Every row of an element with properties takes at least a byte: a larger count is corrupt
    // (and a row without properties reads nothing, so a huge count would only spin).
    if (e.props.empty() ? e.count > 0 : e.count > static_cast<int64_t>(text.size() - std::min(pos, text.size())))
      throw ParseError(path, "element " + e.name, fmt::format("{} rows cannot fit in the file's {} bytes", e.count, text.size()));
    for (int64_t r = 0; r < e.count; ++r) {
      std::vector<double> vals(e.props.size(), 0.0);
      std::vector<int64_t> list;
      for (size_t k = 0; k < e.props.size(); ++k) {
        const auto& p = e.props[k];
        auto read_one = [&](const std::string& t) -> double {
          if (binary) {
            const int sz = type_size(t);
            if (pos + static_cast<size_t>(sz) > text.size()) throw ParseError(path, "element " + e.name, "truncated binary data");
            const double v = read_binary(text.data() + pos, t);
            pos += static_cast<size_t>(sz);
            return v;
          }
          // ASCII: parse the next token.
          while (pos < text.size() && std::isspace(static_cast<unsigned char>(text[pos]))) ++pos;
          size_t end = pos;
          while (end < text.size() && !std::isspace(static_cast<unsigned char>(text[end]))) ++end;
          if (end == pos) throw ParseError(path, "element " + e.name, "truncated ASCII data");
          char* stop = nullptr;
          const std::string tok = text.substr(pos, end - pos);
          const double v = std::strtod(tok.c_str(), &stop);
          if (stop == tok.c_str()) throw ParseError(path, "element " + e.name, "bad number '" + tok + "'");
          pos = end;
          return v;
        };
        if (p.count_type.empty()) {
          vals[k] = read_one(p.type);
        } else {
          const double n = read_one(p.count_type);
          if (!(n >= 0 && n <= 1e6) || n != std::floor(n)) throw ParseError(path, "element " + e.name, "bad list length");
          for (int q = 0; q < static_cast<int>(n); ++q) {
            const double v = read_one(p.type);
            if (static_cast<int>(k) != iface) continue;
            if (!(std::abs(v) < 9e18)) throw ParseError(path, "element " + e.name, "bad vertex index");  // NaN too, before the cast
            list.push_back(static_cast<int64_t>(v));
          }
        }
      }
      if (e.name == "vertex") {
        verts.push_back(static_cast<float>(vals[static_cast<size_t>(ix)]));
        verts.push_back(static_cast<float>(vals[static_cast<size_t>(iy)]));
        verts.push_back(static_cast<float>(vals[static_cast<size_t>(iz)]));
      } else if (e.name == "face") {
        for (size_t q = 2; q < list.size(); ++q) {
          faces.push_back(list[0]); faces.push_back(list[q - 1]); faces.push_back(list[q]);
        }
      }
    }
  }
  MeshData m;
  m.vertices = torch::from_blob(verts.data(), {static_cast<int64_t>(verts.size() / 3), 3}, torch::kFloat).clone();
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
