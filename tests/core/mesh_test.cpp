#include <gwsim/core/mesh.h>

#include <gtest/gtest.h>

#include <cmath>

using namespace gwsim;

namespace {
TriangleMesh unit_cube() {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) m.vertices.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
  // Outward-oriented faces (counter-clockwise from outside).
  m.faces = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
             {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  return m;
}
}  // namespace

TEST(Mesh, CubeMeasures) {
  const auto cube = unit_cube();
  EXPECT_NEAR(surface_area(cube), 6.0, 1e-12);
  EXPECT_NEAR(enclosed_volume(cube), 1.0, 1e-12);
  const auto box = bounding_box(cube);
  EXPECT_EQ(box.extent(), Eigen::Vector3d(1, 1, 1));
}

TEST(Mesh, TopologyOfClosedOpenAndFlippedSurfaces) {
  auto cube = unit_cube();
  auto t = analyze_topology(cube);
  EXPECT_TRUE(t.watertight());
  EXPECT_TRUE(t.consistently_oriented());
  EXPECT_EQ(t.euler_characteristic, 2);
  EXPECT_EQ(t.components, 1u);
  EXPECT_EQ(t.boundary_loops, 0u);

  auto open = cube;
  open.faces.pop_back();
  open.faces.pop_back();  // remove the x=1 side: one hole
  t = analyze_topology(open);
  EXPECT_FALSE(t.watertight());
  EXPECT_EQ(t.boundary_edges, 4u);
  EXPECT_EQ(t.boundary_loops, 1u);

  auto flipped = cube;
  std::swap(flipped.faces[0][1], flipped.faces[0][2]);
  t = analyze_topology(flipped);
  EXPECT_TRUE(t.watertight());
  EXPECT_FALSE(t.consistently_oriented());
  EXPECT_EQ(t.misoriented_edges, 3u);
}
