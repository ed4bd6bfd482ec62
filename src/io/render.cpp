#include "motionspace/io/render.h"

#include <algorithm>
#include <cmath>
#include <math.h>
#include <stdexcept>

#include "motionspace/config.h"
#include "motionspace/io/atomic_file.h"

#if MOTIONSPACE_HAVE_OSMESA
#include <GL/gl.h>
#include <GL/osmesa.h>
#endif
#include <stb_image_write.h>

namespace motionspace {

void RenderOptions::validate() const {
  if (width <= 0 || height <= 0 || width > 8192 || height > 8192)
    throw std::invalid_argument("render: width and height must be in [1, 8192]");
  if (!(margin > 0)) throw std::invalid_argument("render: margin must be positive");
}

bool render_available() {
#if MOTIONSPACE_HAVE_OSMESA
  return true;
#else
  return false;
#endif
}

torch::Tensor vertex_normals(const torch::Tensor& vertices, const torch::Tensor& faces) {
  auto v = vertices.to(torch::kFloat);
  auto f = faces.to(torch::kLong);
  auto a = v.index_select(0, f.select(1, 0)), b = v.index_select(0, f.select(1, 1)), c = v.index_select(0, f.select(1, 2));
  auto fn = torch::cross(b - a, c - a, 1);  // [F,3], length = 2·area
  auto n = torch::zeros_like(v);
  for (int k = 0; k < 3; ++k) n.index_add_(0, f.select(1, k), fn);
  return n / n.norm(2, 1, true).clamp_min(1e-12);
}

void render_png(const std::string& path, const std::vector<RenderMesh>& meshes, const RenderOptions& o) {
  write_png(path, render_image(meshes, o));
}

void write_png(const std::string& path, const Image& image) {
  TORCH_CHECK(image.width > 0 && image.height > 0 && image.rgba.size() == static_cast<size_t>(image.width) * image.height * 4,
              "write_png: expected a ", image.width, "x", image.height, " RGBA buffer, got ", image.rgba.size(), " bytes");
  write_atomically(path, [&](const std::string& tmp) {
    stbi_flip_vertically_on_write(0);
    if (!stbi_write_png(tmp.c_str(), image.width, image.height, 4, image.rgba.data(), image.width * 4))
      throw std::runtime_error(tmp + ": cannot write PNG");
  });
}

Image tile_images(const std::vector<Image>& images, int columns, int gap, std::array<float, 3> background) {
  TORCH_CHECK(!images.empty() && columns >= 1 && gap >= 0, "tile_images: expected pictures, columns >= 1 and gap >= 0");
  int cw = 0, ch = 0;
  for (const auto& im : images) cw = std::max(cw, im.width), ch = std::max(ch, im.height);
  const int n = static_cast<int>(images.size()), cols = std::min(columns, n), rows = (n + cols - 1) / cols;
  Image out;
  out.width = cols * cw + (cols - 1) * gap;
  out.height = rows * ch + (rows - 1) * gap;
  out.rgba.resize(static_cast<size_t>(out.width) * out.height * 4);
  for (size_t p = 0; p < out.rgba.size(); p += 4) {
    for (int c = 0; c < 3; ++c) out.rgba[p + c] = static_cast<unsigned char>(std::lround(255 * std::clamp(background[c], 0.0f, 1.0f)));
    out.rgba[p + 3] = 255;
  }
  for (int i = 0; i < n; ++i) {
    const auto& im = images[static_cast<size_t>(i)];
    const int x0 = (i % cols) * (cw + gap) + (cw - im.width) / 2, y0 = (i / cols) * (ch + gap) + (ch - im.height) / 2;
    for (int y = 0; y < im.height; ++y)
      std::copy_n(im.rgba.begin() + static_cast<std::ptrdiff_t>(y) * im.width * 4, im.width * 4,
                  out.rgba.begin() + (static_cast<std::ptrdiff_t>(y0 + y) * out.width + x0) * 4);
  }
  return out;
}

torch::Tensor colormap(const torch::Tensor& t) {
  // Viridis sampled at 0, 1/8, …, 1 (matplotlib's table), linearly interpolated.
  static const float kStops[9][3] = {{0.267f, 0.005f, 0.329f}, {0.283f, 0.141f, 0.458f}, {0.254f, 0.265f, 0.530f},
                                     {0.207f, 0.372f, 0.553f}, {0.164f, 0.471f, 0.558f}, {0.128f, 0.567f, 0.551f},
                                     {0.135f, 0.659f, 0.518f}, {0.267f, 0.749f, 0.441f}, {0.993f, 0.906f, 0.144f}};
  auto stops = torch::from_blob(const_cast<float*>(&kStops[0][0]), {9, 3}, torch::kFloat).clone().to(t.device());
  auto x = t.to(torch::kFloat).clamp(0.0, 1.0) * 8.0;  // [K]
  auto i0 = x.floor().clamp_max(7.0).to(torch::kLong);
  auto w = (x - i0.to(torch::kFloat)).unsqueeze(-1);
  return stops.index_select(0, i0) * (1 - w) + stops.index_select(0, i0 + 1) * w;
}

std::vector<RenderMesh> time_coded_meshes(const torch::Tensor& vertices, const torch::Tensor& tau, const torch::Tensor& faces, int count) {
  TORCH_CHECK(vertices.dim() == 3 && vertices.size(2) == 3 && tau.dim() == 1 && tau.size(0) == vertices.size(0) && count >= 1,
              "time_coded_meshes: expected vertices [N,V,3] and tau [N], got ", vertices.sizes(), " and ", tau.sizes());
  const int64_t N = vertices.size(0);
  const double duration = std::max(tau[-1].item<double>() - tau[0].item<double>(), 1e-9);
  std::vector<RenderMesh> meshes;
  for (int k = 0; k < count; ++k) {
    const int64_t i = count == 1 ? 0 : k * (N - 1) / (count - 1);
    RenderMesh m;
    m.vertices = vertices[i];
    m.faces = faces;
    auto c = colormap(torch::full({1}, (tau[i].item<double>() - tau[0].item<double>()) / duration))[0];
    m.color = {c[0].item<float>(), c[1].item<float>(), c[2].item<float>()};
    meshes.push_back(m);
  }
  return meshes;
}

#if MOTIONSPACE_HAVE_OSMESA
namespace {

/// Where the camera looks and how much it sees: the orthographic box that fits what is drawn.
struct ViewBox {
  torch::Tensor centre;  ///< [3] of the points' bounding box
  float ground_y = 0;    ///< the lowest point
  double radius = 0;     ///< half the bounding box's diagonal
  double cx = 0, cy = 0, hx = 0, hy = 0;  ///< the view's centre and half extents in camera space
};

ViewBox fit_view(const std::vector<RenderMesh>& meshes, const RenderOptions& o) {
  std::vector<torch::Tensor> all;
  for (const auto& m : meshes) all.push_back(m.vertices.detach().to(torch::kCPU, torch::kFloat).reshape({-1, 3}));
  TORCH_CHECK(!all.empty(), "render_image: nothing to draw");
  auto points = o.frame_points.defined() ? o.frame_points.detach().to(torch::kCPU, torch::kFloat).reshape({-1, 3}) : torch::cat(all, 0);
  auto lo = std::get<0>(points.min(0)), hi = std::get<0>(points.max(0));
  ViewBox box;
  box.centre = ((lo + hi) * 0.5).contiguous();
  box.ground_y = lo[1].item<float>();
  box.radius = (hi - lo).norm().item<double>() * 0.5;
  // Camera rotation (elevation about X after azimuth about Y) to fit the view to what is drawn.
  const double az = -o.azimuth_deg * M_PI / 180.0, el = o.elevation_deg * M_PI / 180.0;
  auto Ry = torch::tensor({std::cos(az), 0.0, std::sin(az), 0.0, 1.0, 0.0, -std::sin(az), 0.0, std::cos(az)}).view({3, 3});
  auto Rx = torch::tensor({1.0, 0.0, 0.0, 0.0, std::cos(el), -std::sin(el), 0.0, std::sin(el), std::cos(el)}).view({3, 3});
  auto view = torch::matmul(points - box.centre, torch::matmul(Rx, Ry).t().to(torch::kFloat));
  auto vlo = std::get<0>(view.min(0)), vhi = std::get<0>(view.max(0));
  box.cx = 0.5 * (vlo[0].item<double>() + vhi[0].item<double>());
  box.cy = 0.5 * (vlo[1].item<double>() + vhi[1].item<double>());
  box.hx = 0.5 * (vhi[0].item<double>() - vlo[0].item<double>()) * o.margin;
  box.hy = 0.5 * (vhi[1].item<double>() - vlo[1].item<double>()) * o.margin;
  const double aspect = static_cast<double>(o.width) / o.height;
  if (box.hx / box.hy > aspect) box.hy = box.hx / aspect; else box.hx = box.hy * aspect;
  return box;
}

/// An OSMesa context drawing into its own RGBA buffer, destroyed with it.
class OffscreenContext {
 public:
  OffscreenContext(int width, int height) : buffer_(static_cast<size_t>(width) * height * 4) {
    context_ = OSMesaCreateContextExt(OSMESA_RGBA, 24, 0, 0, nullptr);
    if (!context_) throw std::runtime_error("render: OSMesaCreateContextExt failed");
    if (!OSMesaMakeCurrent(context_, buffer_.data(), GL_UNSIGNED_BYTE, width, height)) {
      OSMesaDestroyContext(context_);
      throw std::runtime_error("render: OSMesaMakeCurrent failed");
    }
  }
  ~OffscreenContext() { OSMesaDestroyContext(context_); }
  OffscreenContext(const OffscreenContext&) = delete;
  OffscreenContext& operator=(const OffscreenContext&) = delete;
  const std::vector<unsigned char>& buffer() const { return buffer_; }

 private:
  std::vector<unsigned char> buffer_;
  OSMesaContext context_ = nullptr;
};

/// Clears, sets the orthographic camera on `box` and a light fixed to the camera (upper left, in eye space).
void set_camera_and_light(const RenderOptions& o, const ViewBox& box) {
  glViewport(0, 0, o.width, o.height);
  glClearColor(o.background[0], o.background[1], o.background[2], 1.0f);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glEnable(GL_DEPTH_TEST);
  glMatrixMode(GL_PROJECTION);
  glLoadIdentity();
  glOrtho(box.cx - box.hx, box.cx + box.hx, box.cy - box.hy, box.cy + box.hy, -4 * box.radius - 1, 4 * box.radius + 1);
  glMatrixMode(GL_MODELVIEW);
  glLoadIdentity();
  glEnable(GL_LIGHTING);
  glEnable(GL_LIGHT0);
  const GLfloat light_pos[] = {-0.4f, 0.6f, 1.0f, 0.0f}, diffuse[] = {0.8f, 0.8f, 0.8f, 1.0f}, ambient[] = {0.28f, 0.28f, 0.28f, 1.0f};
  glLightfv(GL_LIGHT0, GL_POSITION, light_pos);
  glLightfv(GL_LIGHT0, GL_DIFFUSE, diffuse);
  glLightModelfv(GL_LIGHT_MODEL_AMBIENT, ambient);
  glLightModeli(GL_LIGHT_MODEL_TWO_SIDE, GL_TRUE);
  glEnable(GL_COLOR_MATERIAL);
  glColorMaterial(GL_FRONT_AND_BACK, GL_AMBIENT_AND_DIFFUSE);
  glEnable(GL_NORMALIZE);
  glRotated(o.elevation_deg, 1, 0, 0);
  glRotated(-o.azimuth_deg, 0, 1, 0);
  glTranslated(-box.centre[0].item<double>(), -box.centre[1].item<double>(), -box.centre[2].item<double>());
}

/// A 12 × 12 checkerboard just below the lowest point.
void draw_ground(const ViewBox& box) {
  const float c0 = box.centre[0].item<float>(), c2 = box.centre[2].item<float>(), r = static_cast<float>(box.radius * 1.1), y = box.ground_y - 1e-3f;
  const int n = 12;
  glNormal3f(0, 1, 0);
  glBegin(GL_QUADS);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < n; ++k) {
      const float g = ((i + k) % 2) ? 0.86f : 0.93f;
      glColor3f(g, g, g);
      const float x0 = c0 - r + 2 * r * i / n, x1 = c0 - r + 2 * r * (i + 1) / n;
      const float z0 = c2 - r + 2 * r * k / n, z1 = c2 - r + 2 * r * (k + 1) / n;
      glVertex3f(x0, y, z0); glVertex3f(x0, y, z1);
      glVertex3f(x1, y, z1); glVertex3f(x1, y, z0);
    }
  glEnd();
}

void draw_meshes(const std::vector<RenderMesh>& meshes) {
  glEnableClientState(GL_VERTEX_ARRAY);
  glEnableClientState(GL_NORMAL_ARRAY);
  glEnableClientState(GL_COLOR_ARRAY);
  for (const auto& m : meshes) {
    auto v = m.vertices.detach().to(torch::kCPU, torch::kFloat).contiguous();
    auto f = m.faces.to(torch::kCPU, torch::kInt).contiguous();
    auto n = vertex_normals(v, m.faces.to(torch::kCPU)).contiguous();
    auto c = m.colors.defined() ? m.colors.detach().to(torch::kCPU, torch::kFloat).contiguous()
                                : torch::tensor({m.color[0], m.color[1], m.color[2]}).expand({v.size(0), 3}).contiguous();
    glVertexPointer(3, GL_FLOAT, 0, v.data_ptr<float>());
    glNormalPointer(GL_FLOAT, 0, n.data_ptr<float>());
    glColorPointer(3, GL_FLOAT, 0, c.data_ptr<float>());
    glDrawElements(GL_TRIANGLES, static_cast<GLsizei>(f.numel()), GL_UNSIGNED_INT, f.data_ptr<int>());
  }
  glFinish();
}

/// The image of an OSMesa buffer, whose rows run bottom-up.
Image top_down(const std::vector<unsigned char>& buffer, int width, int height) {
  Image image;
  image.width = width;
  image.height = height;
  image.rgba.resize(buffer.size());
  const size_t row = static_cast<size_t>(width) * 4;
  for (int y = 0; y < height; ++y)
    std::copy_n(buffer.begin() + static_cast<std::ptrdiff_t>((height - 1 - y) * row), row, image.rgba.begin() + static_cast<std::ptrdiff_t>(y * row));
  return image;
}

}  // namespace
#endif

Image render_image(const std::vector<RenderMesh>& meshes, const RenderOptions& o) {
  o.validate();
#if !MOTIONSPACE_HAVE_OSMESA
  throw std::runtime_error("render: this build has no OSMesa (install libosmesa6-dev and rebuild)");
#else
  const ViewBox box = fit_view(meshes, o);
  OffscreenContext context(o.width, o.height);
  set_camera_and_light(o, box);
  if (o.ground) draw_ground(box);
  draw_meshes(meshes);
  return top_down(context.buffer(), o.width, o.height);
#endif
}

}  // namespace motionspace
