#include <gwsim/core/mesh.h>

#include <gtest/gtest.h>

#include "box_mesh.h"

#include <cmath>
#include <cstdint>
#include <limits>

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

TEST(Mesh, ClosestPointOnTriangleInEveryRegion) {
  const Eigen::Vector3d a(0, 0, 0), b(2, 0, 0), c(0, 2, 0);
  auto closest = [&](const Eigen::Vector3d& p) { return closest_point_on_triangle(p, a, b, c); };
  // Above the face, beyond each vertex, beyond each edge.
  EXPECT_EQ(closest({0.5, 0.5, 3}), Eigen::Vector3d(0.5, 0.5, 0));
  EXPECT_EQ(closest({-1, -1, 1}), a);
  EXPECT_EQ(closest({3, -1, 0}), b);
  EXPECT_EQ(closest({-1, 3, 0}), c);
  EXPECT_EQ(closest({1, -1, 2}), Eigen::Vector3d(1, 0, 0));
  EXPECT_EQ(closest({-1, 1, 0}), Eigen::Vector3d(0, 1, 0));
  EXPECT_LT((closest({2, 2, 0}) - Eigen::Vector3d(1, 1, 0)).norm(), 1e-15);
  // Against dense barycentric sampling: never farther than the best sample, and on the triangle.
  std::uint64_t seed = 7;
  auto u = [&seed] {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(seed >> 11) / 9007199254740992.0;
  };
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3d p(4 * u() - 1, 4 * u() - 1, 2 * u() - 1);
    const Eigen::Vector3d q = closest(p);
    double best = std::numeric_limits<double>::infinity();
    for (int i = 0; i <= 100; ++i)
      for (int j = 0; i + j <= 100; ++j) best = std::min(best, (a + (b - a) * (i / 100.0) + (c - a) * (j / 100.0) - p).norm());
    EXPECT_LE((q - p).norm(), best + 1e-12) << trial;
    EXPECT_GT((q - p).norm(), best - 0.03) << trial;  // the sampling's resolution
    EXPECT_NEAR(q.z(), 0.0, 1e-15);
    EXPECT_GE(q.x(), -1e-15);
    EXPECT_GE(q.y(), -1e-15);
    EXPECT_LE(q.x() + q.y(), 2 + 1e-12);
  }
}
