#include <gwsim/core/mesh.h>

#include <gtest/gtest.h>

#include "box_mesh.h"

#include <cmath>

using namespace gwsim;

namespace {
TriangleMesh unit_cube() { return gwsim::test::box_mesh(1, 1, 1); }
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
