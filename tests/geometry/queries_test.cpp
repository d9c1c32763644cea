// SurfaceDistance, CenterlineIndex and mesh_distance against closed-form answers.

#include <gwsim/core/error.h>
#include <gwsim/geometry/queries.h>
#include <gwsim/segmentation/phantom.h>

#include "box_mesh.h"
#include "sphere_mesh.h"
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <random>

namespace gwsim::geometry {
namespace {

using gwsim::test::box_mesh;

using gwsim::test::sphere_mesh;

TEST(SurfaceDistance, BoxDistancesClosestPointsAndInside) {
  const TriangleMesh box = box_mesh(2, 3, 4);
  ASSERT_GT(enclosed_volume(box), 0);
  const SurfaceDistance sd(box);
  EXPECT_TRUE(sd.closed());
  EXPECT_EQ(sd.face_count(), 12u);
  EXPECT_NEAR(sd.distance_mm({1, 1.5, 2}), 1.0, 1e-12);   // centre: nearest faces x = 0, 2
  EXPECT_NEAR(sd.distance_mm({5, 1, 1}), 3.0, 1e-12);
  EXPECT_NEAR(sd.distance_mm({3, 4, 5}), std::sqrt(3.0), 1e-12);  // corner region
  const auto c = sd.closest({1, 1, -2});
  EXPECT_NEAR((c.point_mm - Eigen::Vector3d(1, 1, 0)).norm(), 0, 1e-12);
  EXPECT_NEAR(c.distance_mm, 2.0, 1e-12);
  ASSERT_GE(c.face, 0);
  EXPECT_LE(std::abs(box.vertices[box.faces[c.face][0]].z()), 1e-12);  // a z = 0 face
  EXPECT_TRUE(sd.inside({1, 1.5, 2}));
  EXPECT_TRUE(sd.inside({0.01, 0.01, 0.01}));
  EXPECT_FALSE(sd.inside({-0.01, 1, 1}));
  EXPECT_FALSE(sd.inside({1, 1, 4.5}));
  // Grid points aligned with edges and vertices of the triangulation (degenerate rays).
  EXPECT_TRUE(sd.inside({1, 1, 1}));
  EXPECT_FALSE(sd.inside({2, 3, 8}));
  EXPECT_NEAR(sd.signed_distance_mm({1, 1.5, 2}), -1.0, 1e-12);
  EXPECT_NEAR(sd.signed_distance_mm({5, 1, 1}), 3.0, 1e-12);
}

TEST(SurfaceDistance, RayHitsTheFirstWall) {
  const SurfaceDistance sd(box_mesh(2, 3, 4));
  const auto hit = sd.first_hit({1, 1, 1}, {0, 0, 5});
  ASSERT_TRUE(hit.has_value());
  EXPECT_NEAR((hit->point_mm - Eigen::Vector3d(1, 1, 4)).norm(), 0, 1e-12);
  EXPECT_NEAR(hit->distance_mm, 3.0, 1e-12);
  const auto from_outside = sd.first_hit({-5, 1, 1}, {1, 0, 0});
  ASSERT_TRUE(from_outside.has_value());
  EXPECT_NEAR(from_outside->point_mm.x(), 0.0, 1e-12);
  EXPECT_FALSE(sd.first_hit({-5, 1, 1}, {-1, 0, 0}).has_value());
  EXPECT_FALSE(sd.first_hit({1, 1, 1}, {0, 0, 0}).has_value());
}

TEST(SurfaceDistance, InsideAgreesWithTheSphereEverywhere) {
  const TriangleMesh s = sphere_mesh(5.0, 24);
  const SurfaceDistance sd(s);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-7, 7);
  int checked = 0;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    const double r = p.norm();
    if (std::abs(r - 5.0) < 0.1) continue;  // the polygon differs from the sphere there
    EXPECT_EQ(sd.inside(p), r < 5.0) << p.transpose();
    ++checked;
  }
  EXPECT_GT(checked, 1500);
}

TEST(SurfaceDistance, RejectsEmptyAndBadMeshes) {
  EXPECT_THROW(SurfaceDistance(TriangleMesh{}), InvalidInputError);
  TriangleMesh bad = box_mesh(1, 1, 1);
  bad.faces[3][1] = 99;
  EXPECT_THROW(SurfaceDistance{bad}, InvalidInputError);
}

TEST(CenterlineIndex, MatchesBruteForceNearestPoint) {
  const auto model = segmentation::y_bifurcation(15.0, 12.0, 0.6, 3.0, 2.0, 16);
  Centerline c = model.centerline();
  for (std::size_t i = 0; i < c.nodes.size(); ++i) c.nodes[i].radius_mm = 1.0 + 0.1 * double(i);
  const CenterlineIndex index(c);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-12, 28);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d p(u(rng) * 0.5, u(rng) * 0.3, u(rng));
    const CenterlinePoint a = nearest_point(c, p);
    const CenterlinePoint b = index.nearest(p);
    ASSERT_NEAR(a.distance_mm, b.distance_mm, 1e-9);
    if (std::abs(a.distance_mm - b.distance_mm) < 1e-12 && a.branch == b.branch && a.segment == b.segment) {
      EXPECT_NEAR(a.t, b.t, 1e-9);
      EXPECT_NEAR(a.radius_mm, b.radius_mm, 1e-9);
      EXPECT_NEAR(a.arclength_mm, b.arclength_mm, 1e-9);
    }
  }
  EXPECT_EQ(CenterlineIndex(Centerline{}).nearest({0, 0, 0}).branch, -1);
  EXPECT_EQ(index.centerline().nodes.size(), c.nodes.size());
}

TEST(MeshDistance, ShiftedBoxAndConcentricSpheres) {
  const TriangleMesh a = box_mesh(2, 2, 2);
  const TriangleMesh same = box_mesh(2, 2, 2);
  const MeshDistance zero = mesh_distance(a, same);
  EXPECT_NEAR(zero.mean_mm, 0, 1e-12);
  EXPECT_NEAR(zero.max_mm, 0, 1e-12);
  // Spheres of radius 5 and 5.3 (fine polygons): about 0.3 mm apart everywhere.
  const TriangleMesh s1 = sphere_mesh(5.0, 48), s2 = sphere_mesh(5.3, 48);
  const MeshDistance d12 = mesh_distance(s1, s2);
  const MeshDistance d21 = mesh_distance(s2, s1);
  EXPECT_NEAR(d12.mean_mm, 0.3, 0.02);
  EXPECT_NEAR(d21.mean_mm, 0.3, 0.02);
  EXPECT_NEAR(d12.rms_mm, 0.3, 0.02);
  EXPECT_LE(d12.max_mm, 0.31);
  EXPECT_GE(d12.max_mm, d12.median_mm);
  MeshDistanceOptions vertices_only;
  vertices_only.area_weighted = false;
  const MeshDistance v = mesh_distance(s1, s2, vertices_only);
  EXPECT_EQ(v.samples, s1.vertices.size());
  EXPECT_NEAR(v.mean_mm, 0.3, 0.02);
  EXPECT_THROW(mesh_distance(TriangleMesh{}, s1), InvalidInputError);
  EXPECT_THROW(mesh_distance(s1, TriangleMesh{}), InvalidInputError);
}

}  // namespace
}  // namespace gwsim::geometry
