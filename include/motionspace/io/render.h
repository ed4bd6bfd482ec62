#pragma once
/// @file render.h
/// Headless rendering of triangle meshes to PNG through OSMesa (Mesa's off-screen OpenGL, from
/// Debian): no display and no GPU needed. Used for the pictures in docs/ and by the analysis
/// commands. Flat Lambert + ambient shading with per-vertex normals and per-vertex colours.
#include <torch/types.h>

#include <array>
#include <string>
#include <vector>

namespace motionspace {

/// One mesh to draw.
struct RenderMesh {
  torch::Tensor vertices;  ///< [V,3]
  torch::Tensor faces;     ///< [F,3]
  torch::Tensor colors;    ///< optional [V,3] in [0,1]; otherwise `color`
  std::array<float, 3> color{0.75f, 0.72f, 0.68f};
};

/// Camera and image options.
struct RenderOptions {
  int width = 800;              ///< pixels
  int height = 800;             ///< pixels
  double azimuth_deg = 30.0;    ///< rotation of the camera about +Y, 0 = looking at the body's front (from +Z)
  double elevation_deg = 10.0;  ///< camera above the horizon
  double margin = 1.08;         ///< framing around the bounding sphere
  bool ground = true;           ///< draw a ground plane at the lowest vertex
  std::array<float, 3> background{1.0f, 1.0f, 1.0f};
  /// Throws std::invalid_argument on non-positive sizes.
  void validate() const;
};

/// True when this build has OSMesa.
bool render_available();

/// Renders all meshes into one picture and writes a PNG atomically.
/// Throws std::runtime_error when OSMesa is not available in this build.
void render_png(const std::string& path, const std::vector<RenderMesh>& meshes, const RenderOptions& options = {});

/// Per-vertex normals (area-weighted face normals). @param[in] vertices [V,3] @param[in] faces [F,3] @return [V,3]
torch::Tensor vertex_normals(const torch::Tensor& vertices, const torch::Tensor& faces);

}  // namespace motionspace
