// Exact CPU collision: the cylinder-triangle primitive and the BVH against brute force.
#include <gwsim/core/error.h>
#include <gwsim/navigation/collision.h>
#include <gwsim/segmentation/phantom.h>

#include <gtest/gtest.h>

#include "test_support.h"
#include "tube_mesh.h"

#include <cmath>
#include <limits>
#include <random>

using namespace gwsim;
using namespace gwsim::navigation;
using Eigen::Vector3d;

namespace {

// Reference by sampling: smallest axis distance over dense barycentric samples lying in the slab.
double sampled_axis_distance(const Vector3d& s, const Vector3d& e, const Vector3d& a, const Vector3d& b,
                             const Vector3d& c, int n = 300) {
  const Vector3d u = (e - s).normalized();
  const double len = (e - s).norm();
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= n; ++i)
    for (int j = 0; i + j <= n; ++j) {
      const Vector3d p = a + (b - a) * (double(i) / n) + (c - a) * (double(j) / n);
      const double h = (p - s).dot(u);
      if (h < 0 || h > len) continue;
      best = std::min(best, (p - s - h * u).norm());
    }
  return best;
}

}  // namespace

TEST(CylinderTriangle, KnownAnswers) {
  const Vector3d s(0, 0, 0), e(0, 0, 2);
  // Triangle pierced by the axis.
  EXPECT_DOUBLE_EQ(cylinder_axis_triangle_distance_mm(s, e, {-1, -1, 1}, {1, -1, 1}, {0, 2, 1}), 0.0);
  // Triangle in the plane x = 0.7 spanning the slab: distance 0.7.
  EXPECT_NEAR(cylinder_axis_triangle_distance_mm(s, e, {0.7, -1, -1}, {0.7, 1, -1}, {0.7, 0, 3}), 0.7, 1e-12);
  // Wholly beyond the far cap.
  EXPECT_TRUE(std::isinf(cylinder_axis_triangle_distance_mm(s, e, {0, 0, 2.1}, {1, 0, 2.2}, {0, 1, 2.3})));
  // Crossing the far cap plane only away from the axis: the clipped part counts, the rest does not.
  // Triangle from (0.3,0,1.5) up to z=3: the part with z <= 2 is within 0.3 of the axis.
  EXPECT_NEAR(cylinder_axis_triangle_distance_mm(s, e, {0.3, -0.1, 1.5}, {0.3, 0.1, 1.5}, {0.3, 0, 3}), 0.3, 1e-12);
  // Touching exactly at r is not a collision (strict <).
  TriangleMesh m;
  m.vertices = {{0.5, -1, -1}, {0.5, 1, -1}, {0.5, 0, 3}};
  m.faces = {{0, 1, 2}};
  EXPECT_FALSE(collides_brute_force(m, {s, e, 0.5}));
  EXPECT_TRUE(collides_brute_force(m, {s, e, 0.5000001}));
  // A capsule would hit this triangle beyond the flat cap; the cylinder does not.
  m.vertices = {{-1, -1, 2.2}, {1, -1, 2.2}, {0, 2, 2.2}};
  EXPECT_FALSE(collides_brute_force(m, {s, e, 0.5}));
  // A rounded end (the tip) holds the ball of radius r about the end: 0.2 beyond it collides,
  // exactly r beyond does not, and nothing changes behind the start.
  EXPECT_TRUE(collides_brute_force(m, {s, e, 0.5, true}));
  EXPECT_FALSE(collides_brute_force(m, {s, e, 0.2, true}));
  EXPECT_TRUE(collides_brute_force(m, {s, e, 0.2000001, true}));
  m.vertices = {{-1, -1, -0.2}, {1, -1, -0.2}, {0, 2, -0.2}};
  EXPECT_FALSE(collides_brute_force(m, {s, e, 0.5, true}));
  // Off to the side of the end: within r of the end point only through the ball (its nearest
  // vertex 0.375 from the axis line, 0.5 beyond the cap: 0.625 from the end, exactly in binary).
  m.vertices = {{0.375, 0, 2.5}, {0.375, 0.125, 2.625}, {0.375, -0.125, 2.625}};
  EXPECT_FALSE(collides_brute_force(m, {s, e, 0.625, true}));
  EXPECT_TRUE(collides_brute_force(m, {s, e, 0.63, true}));
  EXPECT_FALSE(collides_brute_force(m, {s, e, 0.63, false}));
}

TEST(CylinderTriangle, MatchesDenseSampling) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  int finite = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Vector3d s(u(rng), u(rng), u(rng)), e(u(rng), u(rng), u(rng));
    if ((e - s).norm() < 0.3) continue;
    const Vector3d a(u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng)), c(u(rng), u(rng), u(rng));
    const double exact = cylinder_axis_triangle_distance_mm(s, e, a, b, c);
    const double sampled = sampled_axis_distance(s, e, a, b, c);
    if (std::isinf(exact)) {
      EXPECT_TRUE(std::isinf(sampled)) << trial;
      continue;
    }
    ++finite;
    // Exact is a lower bound of the samples, and samples converge to it.
    EXPECT_LE(exact, sampled + 1e-12) << trial;
    if (!std::isinf(sampled)) {
      EXPECT_NEAR(exact, sampled, 0.03) << trial;
    }
  }
  EXPECT_GT(finite, 100);
}

TEST(CpuCollision, BvhAgreesWithBruteForceOnATube) {
  const auto model = segmentation::torus_tube(20.0, 2.0, 1.5, 64);
  const TriangleMesh mesh = test::sweep_tube_mesh(model.branches[0], 48, 0.5);
  auto det = make_collision_detector(CollisionBackend::Cpu, mesh);
  EXPECT_EQ(det->name(), "cpu");
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> ang(0.0, 1.5), off(-2.6, 2.6), dir(-1, 1), len(0.5, 3.0), rad(0.1, 1.0);
  int hits = 0, total = 0, rounded_only = 0;
  std::vector<SegmentVolume> batch;
  for (int i = 0; i < 2000; ++i) {
    const double a = ang(rng);
    const Vector3d c(20 * std::cos(a) + off(rng), 20 * std::sin(a) + off(rng), off(rng));
    Vector3d d(dir(rng), dir(rng), dir(rng));
    if (d.norm() < 1e-3) continue;
    d.normalize();
    const SegmentVolume seg{c, c + len(rng) * d, rad(rng), i % 3 == 0};  // every third a rounded tip
    const bool bf = collides_brute_force(mesh, seg);
    EXPECT_EQ(det->collides(seg), bf) << i;
    hits += bf;
    ++total;
    batch.push_back(seg);
    // The rounded end only adds to the flat-capped cylinder.
    if (!seg.rounded_end) {
      SegmentVolume rounded = seg;
      rounded.rounded_end = true;
      if (bf) {
        EXPECT_TRUE(det->collides(rounded)) << i;
      }
      EXPECT_EQ(det->collides(rounded), collides_brute_force(mesh, rounded)) << i;
      rounded_only += !bf && collides_brute_force(mesh, rounded);
    }
  }
  EXPECT_GT(rounded_only, 10);  // some segments hit the wall with their end's ball alone
  EXPECT_GT(hits, total / 10);
  EXPECT_LT(hits, total * 9 / 10);
  std::vector<std::uint8_t> flags;
  det->collides(batch, flags);
  ASSERT_EQ(flags.size(), batch.size());
  for (std::size_t i = 0; i < batch.size(); ++i) EXPECT_EQ(flags[i] != 0, collides_brute_force(mesh, batch[i]));
}

TEST(CpuCollision, BvhAgreesWithBruteForceOnATriangleSoup) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-10, 10), small(-1, 1);
  TriangleMesh mesh;
  for (int t = 0; t < 3000; ++t) {
    const Vector3d c(u(rng), u(rng), u(rng));
    for (int k = 0; k < 3; ++k) mesh.vertices.push_back(c + Vector3d(small(rng), small(rng), small(rng)));
    mesh.faces.push_back({3 * t, 3 * t + 1, 3 * t + 2});
  }
  auto det = make_collision_detector(CollisionBackend::Cpu, mesh);
  int hits = 0;
  for (int i = 0; i < 1000; ++i) {
    const Vector3d s(u(rng), u(rng), u(rng)), d(small(rng), small(rng), small(rng));
    if (d.norm() < 1e-3) continue;
    const SegmentVolume seg{s, s + 3 * d, 0.4};
    const bool bf = collides_brute_force(mesh, seg);
    EXPECT_EQ(det->collides(seg), bf) << i;
    hits += bf;
  }
  EXPECT_GT(hits, 20);
}

TEST(CpuCollision, StraightSegmentsInsideATubeAreClearAndThoseCrossingItAreNot) {
  const auto model = segmentation::straight_tube(30.0, 2.0);
  const TriangleMesh mesh = test::sweep_tube_mesh(model.branches[0], 32, 1.0);
  auto det = make_collision_detector(CollisionBackend::Cpu, mesh);
  // On the axis with r = 1.5 < inscribed radius 2*cos(pi/32).
  EXPECT_FALSE(det->collides({{0, 0, 5}, {0, 0, 25}, 1.5}));
  EXPECT_TRUE(det->collides({{0, 0, 5}, {0, 0, 25}, 2.01}));
  EXPECT_TRUE(det->collides({{0, 0, 10}, {3, 0, 10}, 0.1}));  // pierces the wall
  EXPECT_TRUE(det->collides({{0, 0, 25}, {0, 0, 31}, 0.1}));  // through the end cap
}

TEST(CpuCollision, InvalidInput) {
  EXPECT_THROW(make_collision_detector(CollisionBackend::Cpu, TriangleMesh{}), InvalidInputError);
  TriangleMesh bad;
  bad.vertices = {{0, 0, 0}, {1, 0, 0}};
  bad.faces = {{0, 1, 2}};
  EXPECT_THROW(make_collision_detector(CollisionBackend::Cpu, bad), InvalidInputError);
  bad.vertices.push_back({0, 1, 0});
  auto det = make_collision_detector(CollisionBackend::Cpu, bad);
  EXPECT_THROW(det->collides({{0, 0, 0}, {0, 0, 0}, 0.5}), InvalidInputError);
  EXPECT_THROW(det->collides({{0, 0, 0}, {0, 0, 1}, 0.0}), InvalidInputError);
  EXPECT_EQ(parse_collision_backend("gl"), CollisionBackend::Gl);
  EXPECT_THROW(parse_collision_backend("vulkan"), InvalidInputError);
}

TEST(GlCollision, ConservativeAgainstCpuWhenAvailable) {
  const auto model = segmentation::straight_tube(30.0, 2.0);
  const TriangleMesh mesh = test::sweep_tube_mesh(model.branches[0], 32, 1.0);
  std::unique_ptr<CollisionDetector> gl;
  try {
    gl = make_collision_detector(CollisionBackend::Gl, mesh);
  } catch (const GlUnavailableError& e) {
    GTEST_SKIP() << "GL backend unavailable: " << e.what();
  }
  EXPECT_EQ(gl->name(), "gl");
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-2.5, 2.5), z(2, 28);
  for (int i = 0; i < 200; ++i) {
    const Vector3d s(u(rng), u(rng), z(rng)), d(u(rng), u(rng), u(rng));
    if (d.norm() < 0.2) continue;
    const SegmentVolume seg{s, s + d.normalized() * 2.0, 0.45, i % 2 == 0};
    if (collides_brute_force(mesh, seg)) {
      EXPECT_TRUE(gl->collides(seg)) << i;  // GL >= cylinder (and its rounded end)
    }
  }
}
