#include "motionspace/io/render.h"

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
  o.validate();
#if !MOTIONSPACE_HAVE_OSMESA
  throw std::runtime_error("render: this build has no OSMesa (install libosmesa6-dev and rebuild)");
#else
  // 1. Bounds of everything.
  std::vector<torch::Tensor> all;
  for (const auto& m : meshes) all.push_back(m.vertices.detach().to(torch::kCPU, torch::kFloat).reshape({-1, 3}));
  TORCH_CHECK(!all.empty(), "render_png: nothing to draw");
  auto cat = torch::cat(all, 0);
  auto lo = std::get<0>(cat.min(0)), hi = std::get<0>(cat.max(0));
  auto centre = ((lo + hi) * 0.5).contiguous();
  const float ground_y = lo[1].item<float>();
  const double radius = (hi - lo).norm().item<double>() * 0.5;
  // Camera rotation (elevation about X after azimuth about Y) to fit the view to what is drawn.
  const double az = -o.azimuth_deg * M_PI / 180.0, el = o.elevation_deg * M_PI / 180.0;
  auto Ry = torch::tensor({std::cos(az), 0.0, std::sin(az), 0.0, 1.0, 0.0, -std::sin(az), 0.0, std::cos(az)}).view({3, 3});
  auto Rx = torch::tensor({1.0, 0.0, 0.0, 0.0, std::cos(el), -std::sin(el), 0.0, std::sin(el), std::cos(el)}).view({3, 3});
  auto view = torch::matmul(cat - centre, torch::matmul(Rx, Ry).t().to(torch::kFloat));
  auto vlo = std::get<0>(view.min(0)), vhi = std::get<0>(view.max(0));
  const double cx = 0.5 * (vlo[0].item<double>() + vhi[0].item<double>()), cy = 0.5 * (vlo[1].item<double>() + vhi[1].item<double>());
  double hx = 0.5 * (vhi[0].item<double>() - vlo[0].item<double>()) * o.margin, hy = 0.5 * (vhi[1].item<double>() - vlo[1].item<double>()) * o.margin;
  const double aspect = static_cast<double>(o.width) / o.height;
  if (hx / hy > aspect) hy = hx / aspect; else hx = hy * aspect;
  // 2. Context.
  OSMesaContext ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 0, 0, nullptr);
  if (!ctx) throw std::runtime_error("render: OSMesaCreateContextExt failed");
  std::vector<unsigned char> buffer(static_cast<size_t>(o.width) * o.height * 4);
  if (!OSMesaMakeCurrent(ctx, buffer.data(), GL_UNSIGNED_BYTE, o.width, o.height)) {
    OSMesaDestroyContext(ctx);
    throw std::runtime_error("render: OSMesaMakeCurrent failed");
  }
  glViewport(0, 0, o.width, o.height);
  glClearColor(o.background[0], o.background[1], o.background[2], 1.0f);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glEnable(GL_DEPTH_TEST);
  glMatrixMode(GL_PROJECTION);
  glLoadIdentity();
  glOrtho(cx - hx, cx + hx, cy - hy, cy + hy, -4 * radius - 1, 4 * radius + 1);
  glMatrixMode(GL_MODELVIEW);
  glLoadIdentity();
  // 3. Light fixed to the camera (upper left, in eye space).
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
  glTranslated(-centre[0].item<double>(), -centre[1].item<double>(), -centre[2].item<double>());
  // 4. Ground.
  if (o.ground) {
    const float c0 = centre[0].item<float>(), c2 = centre[2].item<float>(), r = static_cast<float>(radius * 1.1);
    const int n = 12;
    glNormal3f(0, 1, 0);
    glBegin(GL_QUADS);
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < n; ++k) {
        const float g = ((i + k) % 2) ? 0.86f : 0.93f;
        glColor3f(g, g, g);
        const float x0 = c0 - r + 2 * r * i / n, x1 = c0 - r + 2 * r * (i + 1) / n;
        const float z0 = c2 - r + 2 * r * k / n, z1 = c2 - r + 2 * r * (k + 1) / n;
        glVertex3f(x0, ground_y - 1e-3f, z0); glVertex3f(x0, ground_y - 1e-3f, z1);
        glVertex3f(x1, ground_y - 1e-3f, z1); glVertex3f(x1, ground_y - 1e-3f, z0);
      }
    glEnd();
  }
  // 5. Meshes.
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
  OSMesaDestroyContext(ctx);
  // 6. PNG (OSMesa's rows run bottom-up).
  write_atomically(path, [&](const std::string& tmp) {
    stbi_flip_vertically_on_write(1);
    if (!stbi_write_png(tmp.c_str(), o.width, o.height, 4, buffer.data(), o.width * 4))
      throw std::runtime_error(tmp + ": cannot write PNG");
  });
#endif
}

}  // namespace motionspace
