#include "motionspace/io/mesh_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <limits>

#include "motionspace/io/parse_error.h"
#include "motionspace/io/render.h"
#include <stb_image.h>
#include "test_util.h"

namespace motionspace {
namespace {

TEST(MeshIo, ObjAndPlyRoundTrip) {
  const auto dir = test::temp_dir("mesh");
  auto& body = test::procedural_body();
  const auto& v = body->data().v_template;
  for (const char* ext : {".obj", ".ply"}) {
    const std::string path = dir + "/body" + ext;
    write_mesh(path, v, body->faces(), std::string(ext) == ".ply" ? torch::rand_like(v) : torch::Tensor());
    auto m = read_mesh(path);
    EXPECT_LT(test::max_abs_diff(m.vertices, v), 1e-6) << ext;
    EXPECT_TRUE(torch::equal(m.faces, body->faces())) << ext;
  }
  // No temporary files left behind.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 2);
}

TEST(MeshIo, AsciiPlyAndErrors) {
  const auto dir = test::temp_dir("ply");
  std::ofstream(dir + "/a.ply") << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                                   "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
  auto m = read_mesh(dir + "/a.ply");
  EXPECT_EQ(m.vertices.size(0), 3);
  EXPECT_EQ(m.faces.size(0), 1);
  std::ofstream(dir + "/b.obj") << "v 0 0 0\nv 1 0\n";
  try {
    read_mesh(dir + "/b.obj");
    FAIL();
  } catch (const ParseError& e) {
    EXPECT_EQ(e.position(), "line 2");
  }
  EXPECT_THROW(write_mesh(dir + "/x.stl", m.vertices, m.faces), std::invalid_argument);
}

// A fuzzer finding (tests/fuzz/regressions/ply/): a list length or index that is NaN was cast to
// an integer (undefined behaviour) instead of being refused.
TEST(MeshIo, NanListLengthsAndIndicesAreParseErrors) {
  const auto dir = test::temp_dir("plynan");
  const std::string header = "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
                             "element face 1\nproperty list float int vertex_indices\nend_header\n";
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::ofstream(dir + "/nan.ply", std::ios::binary) << header << std::string(reinterpret_cast<const char*>(&nan), 4);
  EXPECT_THROW(read_mesh(dir + "/nan.ply"), ParseError);
}

TEST(Render, WritesAPictureOfTheBody) {
  if (!render_available()) GTEST_SKIP() << "built without OSMesa";
  const auto dir = test::temp_dir("render");
  auto& body = test::procedural_body();
  RenderOptions o;
  o.width = 160;
  o.height = 200;
  render_png(dir + "/b.png", {RenderMesh{body->data().v_template, body->faces()}}, o);
  std::ifstream in(dir + "/b.png", std::ios::binary);
  std::string head(8, '\0');
  in.read(head.data(), 8);
  EXPECT_EQ(head, std::string("\x89PNG\r\n\x1a\n", 8));
  int w = 0, h = 0, n = 0;
  unsigned char* px = stbi_load((dir + "/b.png").c_str(), &w, &h, &n, 3);
  ASSERT_NE(px, nullptr);
  EXPECT_EQ(w, 160);
  EXPECT_EQ(h, 200);
  // The centre column crosses the torso (shaded, not background white); the top-left corner is background.
  int body_pixels = 0;
  for (int y = 0; y < h; ++y) {
    const unsigned char* p = px + 3 * (y * w + w / 2);
    body_pixels += (p[0] < 240 || p[1] < 240 || p[2] < 240);
  }
  EXPECT_GT(body_pixels, h / 3);
  EXPECT_EQ(px[0], 255);
  stbi_image_free(px);
}

}  // namespace
}  // namespace motionspace
