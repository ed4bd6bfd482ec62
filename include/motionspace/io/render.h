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
  /// Optional [P,3] points to frame instead of the drawn meshes, so several pictures share one
  /// camera and scale (e.g. panels to compare step lengths or body sizes).
  torch::Tensor frame_points;
  /// Throws std::invalid_argument on non-positive sizes.
  void validate() const;
};

/// An RGBA picture, rows top to bottom.
struct Image {
  int width = 0, height = 0;
  std::vector<unsigned char> rgba;  ///< [height·width·4]
};

/// True when this build has OSMesa.
bool render_available();

/// Renders all meshes into one picture. Throws std::runtime_error when OSMesa is not available in this build.
Image render_image(const std::vector<RenderMesh>& meshes, const RenderOptions& options = {});
/// Renders all meshes into one picture and writes a PNG atomically (`render_image` + `write_png`).
void render_png(const std::string& path, const std::vector<RenderMesh>& meshes, const RenderOptions& options = {});
/// Writes a PNG atomically.
void write_png(const std::string& path, const Image& image);
/// Lays pictures out in a grid, row by row, `columns` per row, `gap` pixels apart on `background`;
/// cells take the largest width and height and pictures are centred in them.
Image tile_images(const std::vector<Image>& images, int columns, int gap = 8, std::array<float, 3> background = {1.0f, 1.0f, 1.0f});
/// Perceptually uniform colour map (viridis: dark blue → green → yellow), used for frame time
/// and for heat maps. @param[in] t [K] values, clamped to [0, 1] @return [K,3] RGB in [0, 1]
torch::Tensor colormap(const torch::Tensor& t);
/// The anchor meshes of one motion overlaid in one scene, `count` of them evenly spread over the
/// anchors, each coloured by its frame time τ/τₙ (`colormap`), as in the paper's Fig. 4.
/// @param[in] vertices [N,V,3] @param[in] tau [N] @param[in] faces [F,3] @param[in] count ≥ 1
std::vector<RenderMesh> time_coded_meshes(const torch::Tensor& vertices, const torch::Tensor& tau, const torch::Tensor& faces, int count = 6);

/// Per-vertex normals (area-weighted face normals). @param[in] vertices [V,3] @param[in] faces [F,3] @return [V,3]
torch::Tensor vertex_normals(const torch::Tensor& vertices, const torch::Tensor& faces);

}  // namespace motionspace
