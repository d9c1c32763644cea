// Headless renders of a tube fixture, checked pixel by pixel against where things project.
#include <gwsim/core/error.h>
#include <gwsim/render/gl_context.h>
#include <gwsim/render/render.h>

#include <gtest/gtest.h>

#include "test_support.h"

#include <cmath>
#include <cstring>
#include <iostream>
#include <fstream>

namespace {

using gwsim::render::Colour;
using gwsim::render::Image;

constexpr double kPi = 3.14159265358979323846;

#define GWSIM_REQUIRE_GL()                                                                          \
  do {                                                                                              \
    std::string why;                                                                                \
    if (!gwsim::render::gl_available(&why)) GTEST_SKIP() << "no headless OpenGL 4.5 context: " << why; \
  } while (0)

// A straight open tube along +z (radius r, z in [0, length]) by sweeping circles.
gwsim::TriangleMesh tube_mesh(double radius, double length, int sides, int rings) {
  gwsim::TriangleMesh m;
  for (int i = 0; i <= rings; ++i) {
    for (int k = 0; k < sides; ++k) {
      const double phi = 2 * kPi * k / sides;
      m.vertices.emplace_back(radius * std::cos(phi), radius * std::sin(phi), length * i / rings);
    }
  }
  for (int i = 0; i < rings; ++i) {
    for (int k = 0; k < sides; ++k) {
      const int a = i * sides + k, b = i * sides + (k + 1) % sides;
      m.faces.push_back({a, b, a + sides});
      m.faces.push_back({b, b + sides, a + sides});
    }
  }
  return m;
}

// Pixel of a world point in a front view (looking +y, x right, z up) fitted to a box
// [xmin,xmax] x [zmin,zmax] with margin m: the fit documented in render.h (symmetric about the
// box centre, the larger of the two extents fills the view less the margin).
struct FrontProjection {
  double cx, cz, half;  // centre and half-height (= half-width, square views) in mm
  int size_px;
  double px(double x) const { return size_px / 2.0 + (x - cx) / half * size_px / 2.0; }
  double py(double z) const { return size_px / 2.0 - (z - cz) / half * size_px / 2.0; }
};

bool near_colour(const Colour& a, const Colour& b, double tol) {
  return std::abs(a.r - b.r) <= tol && std::abs(a.g - b.g) <= tol && std::abs(a.b - b.b) <= tol;
}

::testing::AssertionResult is_background(const Image& img, int x, int y) {
  const Colour c = img.at(x, y);
  if (near_colour(c, {1, 1, 1}, 0.01)) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "pixel (" << x << "," << y << ") = " << c.r << "," << c.g << "," << c.b
                                       << " is not the white background";
}

TEST(GlContext, OpensHeadless45Core) {
  GWSIM_REQUIRE_GL();
  gwsim::render::GlContext context;
  EXPECT_TRUE(context.is_current());
  EXPECT_FALSE(context.renderer().empty());
  EXPECT_EQ(context.version().rfind("4.", 0), 0u) << context.version();
  EXPECT_FALSE(context.platform().empty());
  std::cout << "[ info ] GL " << context.version() << " on " << context.renderer() << " via EGL "
            << context.platform() << " platform\n";
  gwsim::render::GlContext second;  // a second context shares the display
  EXPECT_TRUE(second.is_current());
  EXPECT_FALSE(context.is_current());
  context.make_current();
  EXPECT_TRUE(context.is_current());
}

class TubeRender : public ::testing::Test {
 protected:
  void SetUp() override {
    GWSIM_REQUIRE_GL();
    gwsim::render::SceneMesh wall;
    wall.mesh = tube_mesh(5.0, 40.0, 48, 40);
    wall.colour = {0.9, 0.2, 0.2};
    wall.opacity = 0.4;
    scene.meshes.push_back(wall);
    gwsim::render::SceneWire inside;  // on the axis, seen through the wall
    inside.joints_mm = {{0, 0, 5}, {0, 0, 20}, {0, 0, 35}};
    inside.radius_mm = 1.0;
    inside.colour = {0.0, 0.9, 0.0};
    scene.wires.push_back(inside);
    gwsim::render::SceneWire outside;  // beside the tube, nothing in front of it
    outside.joints_mm = {{10, 0, 5}, {10, 0, 20}, {10, 0, 35}};
    outside.radius_mm = 1.0;
    outside.segment_colours = {{0.0, 0.0, 1.0}, {1.0, 0.8, 0.0}};
    scene.wires.push_back(outside);
    options.width_px = options.height_px = 200;
    options.margin_fraction = 0.05;
    options.views = {gwsim::render::front_view()};
    options.views[0].caption.clear();
    // Bounds: x in [-5, 11], z in [0, 40]; the z extent (40) decides the fit.
    proj = {3.0, 20.0, 20.0 / (1 - 2 * 0.05), 200};
  }
  gwsim::render::Scene scene;
  gwsim::render::RenderOptions options;
  FrontProjection proj{};
};

TEST_F(TubeRender, WallWireAndBackgroundWhereTheyProject) {
  const Image img = gwsim::render::render_scene(scene, options);
  ASSERT_EQ(img.width, 200);
  ASSERT_EQ(img.height, 200);
  const int y_mid = static_cast<int>(proj.py(27.0));  // upper segment, away from the joints
  // Wall only (between the axis wire and the wall silhouette): a red tint over white.
  for (double x : {-3.5, 3.5}) {
    const Colour c = img.at(static_cast<int>(proj.px(x)), y_mid);
    EXPECT_GT(c.r, c.g + 0.15) << "wall at x=" << x;
    EXPECT_LT(c.g, 0.9) << "wall at x=" << x;
    EXPECT_NEAR(c.g, c.b, 0.05) << "wall at x=" << x;
  }
  // The wire inside: green dominates, tinted by the wall in front.
  {
    const Colour c = img.at(static_cast<int>(proj.px(0.0)), y_mid);
    EXPECT_GT(c.g, c.r + 0.1);
    EXPECT_GT(c.g, c.b + 0.2);
  }
  // The outside wire with per-segment colours: yellow above z=20, blue below.
  {
    const Colour top = img.at(static_cast<int>(proj.px(10.0)), y_mid);
    EXPECT_GT(top.r, 0.5);
    EXPECT_GT(top.g, 0.4);
    EXPECT_LT(top.b, 0.2);
    const Colour bottom = img.at(static_cast<int>(proj.px(10.0)), static_cast<int>(proj.py(12.0)));
    EXPECT_GT(bottom.b, 0.5);
    EXPECT_LT(bottom.r, 0.2);
    EXPECT_LT(bottom.g, 0.2);
  }
  // Background: between the tube and the outside wire, beyond the tube's ends, the corners.
  EXPECT_TRUE(is_background(img, static_cast<int>(proj.px(7.5)), y_mid));
  EXPECT_TRUE(is_background(img, static_cast<int>(proj.px(0.0)), static_cast<int>(proj.py(41.5))));
  EXPECT_TRUE(is_background(img, static_cast<int>(proj.px(0.0)), static_cast<int>(proj.py(-1.5))));
  EXPECT_TRUE(is_background(img, 1, 1));
  EXPECT_TRUE(is_background(img, 198, 198));
  // The silhouette edges sit at x = +-5: just inside is wall, just outside background.
  EXPECT_FALSE(is_background(img, static_cast<int>(std::floor(proj.px(-4.6))), y_mid));
  EXPECT_TRUE(is_background(img, static_cast<int>(std::floor(proj.px(-5.6))), y_mid));
}

TEST_F(TubeRender, TopViewShowsTheRingAndAGridOfViews) {
  options.views = {gwsim::render::front_view(), gwsim::render::side_view(), gwsim::render::top_view()};
  options.columns = 3;
  const Image img = gwsim::render::render_scene(scene, options);
  ASSERT_EQ(img.width, 600);
  ASSERT_EQ(img.height, 200);
  // Top view (third tile, looking -z, anterior (-y) up, so +x is image left): the tube is a
  // disk about the tube axis; the bounding box x in [-5, 11], y in [-5, 5] is fitted by x.
  const double half = 8.0 / (1 - 2 * 0.05);
  auto top_px = [&](double x, double y) {
    return std::pair<int, int>(400 + static_cast<int>(100 - (x - 3.0) / half * 100), static_cast<int>(100 + y / half * 100));
  };
  const auto [ix, iy] = top_px(0.0, 3.0);  // an open tube seen end-on: nothing between wire and wall
  EXPECT_TRUE(is_background(img, ix, iy));
  const auto [sx, sy] = top_px(5.3, 0.0);  // beyond the wall circle
  EXPECT_TRUE(is_background(img, sx, sy));
  // Side view (second tile, looking -x, +y to the right): the wall beside the axis.
  const Colour side_wall = img.at(200 + 100 + static_cast<int>(3.5 / proj.half * 100), static_cast<int>(proj.py(27.0)));
  EXPECT_GT(side_wall.r, side_wall.g + 0.15);
  const auto [ax, ay] = top_px(0.0, 0.0);  // the axis wire, seen end-on
  const Colour wire = img.at(ax, ay);
  EXPECT_GT(wire.g, wire.r);
  const auto [bx, by] = top_px(-1.0, 7.5);  // outside the tube, inside the tile
  EXPECT_TRUE(is_background(img, bx, by));
  // Captions are drawn into each tile's top-left corner (black on white).
  int dark = 0;
  for (int y = 0; y < 30; ++y) {
    for (int x = 0; x < 80; ++x) dark += img.at(200 + x, y).r < 0.5 ? 1 : 0;
  }
  EXPECT_GT(dark, 10) << "no caption in the side view tile";
}

TEST_F(TubeRender, PerspectiveViewKeepsTheSceneInFrame) {
  options.views[0].perspective = true;
  const Image img = gwsim::render::render_scene(scene, options);
  // The wire on the axis is at the image centre column, the frame border is background.
  const Colour c = img.at(static_cast<int>(proj.px(0.0)), 100);
  EXPECT_GT(c.g, c.r);
  for (int i = 0; i < 200; i += 10) {
    EXPECT_TRUE(is_background(img, i, 0));
    EXPECT_TRUE(is_background(img, i, 199));
  }
}

TEST_F(TubeRender, WritesAPng) {
  const auto path = gwsim::test::scratch_dir() / "sub" / "tube.png";
  gwsim::render::render_scene_png(path, scene, options);
  std::ifstream in(path, std::ios::binary);
  ASSERT_TRUE(in.good());
  unsigned char header[24] = {};
  in.read(reinterpret_cast<char*>(header), 24);
  const unsigned char signature[8] = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a};
  EXPECT_EQ(std::memcmp(header, signature, 8), 0);
  auto be32 = [&](int at) { return (header[at] << 24) | (header[at + 1] << 16) | (header[at + 2] << 8) | header[at + 3]; };
  EXPECT_EQ(be32(16), 200);  // IHDR width
  EXPECT_EQ(be32(20), 200);  // IHDR height
}

TEST_F(TubeRender, RejectsInvalidInput) {
  auto bad = scene;
  bad.wires[1].segment_colours.pop_back();
  EXPECT_THROW(gwsim::render::render_scene(bad, options), gwsim::InvalidInputError);
  bad = scene;
  bad.meshes[0].mesh.faces.push_back({0, 1, 1 << 30});
  EXPECT_THROW(gwsim::render::render_scene(bad, options), gwsim::InvalidInputError);
  bad = scene;
  bad.wires[0].joints_mm[1].x() = std::nan("");
  EXPECT_THROW(gwsim::render::render_scene(bad, options), gwsim::InvalidInputError);
  auto opts = options;
  opts.views[0].up = opts.views[0].direction * 2.0;
  EXPECT_THROW(gwsim::render::render_scene(scene, opts), gwsim::InvalidInputError);
  opts = options;
  opts.width_px = 0;
  EXPECT_THROW(gwsim::render::render_scene(scene, opts), gwsim::InvalidInputError);
  opts = options;
  opts.views.clear();
  EXPECT_THROW(gwsim::render::render_scene(scene, opts), gwsim::InvalidInputError);
}

TEST(Render, EmptySceneIsBackground) {
  GWSIM_REQUIRE_GL();
  gwsim::render::RenderOptions options;
  options.width_px = 64;
  options.height_px = 48;
  options.background = {0.0, 0.0, 0.0};
  options.views[0].caption.clear();
  const Image img = gwsim::render::render_scene({}, options);
  ASSERT_EQ(img.width, 64);
  ASSERT_EQ(img.height, 48);
  for (std::uint8_t v : img.rgb) ASSERT_EQ(v, 0);
}

TEST(Render, HeatColourRamp) {
  EXPECT_TRUE(near_colour(gwsim::render::heat_colour(0.0), {0, 0, 1}, 1e-12));
  EXPECT_TRUE(near_colour(gwsim::render::heat_colour(1.0), {1, 0, 0}, 1e-12));
  EXPECT_TRUE(near_colour(gwsim::render::heat_colour(7.0), {1, 0, 0}, 1e-12));
  EXPECT_TRUE(near_colour(gwsim::render::heat_colour(0.5), {0, 0.8, 0}, 1e-12));
  const std::vector<double> values{2.0, 4.0, 3.0};
  const auto colours = gwsim::render::heat_colours(values, 2.0, 4.0);
  ASSERT_EQ(colours.size(), 3u);
  EXPECT_TRUE(near_colour(colours[0], {0, 0, 1}, 1e-12));
  EXPECT_TRUE(near_colour(colours[1], {1, 0, 0}, 1e-12));
  EXPECT_TRUE(near_colour(colours[2], {0, 0.8, 0}, 1e-12));
}

}  // namespace
