#include <gwsim/relax/relax.h>

#include <gwsim/core/error.h>
#include <gwsim/navigation/wire.h>
#include <gwsim/segmentation/phantom.h>

#include <gwsim/geometry/queries.h>

#include "relax_fixtures.h"
#include "tube_mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <cstring>

using namespace gwsim;
using Eigen::Vector3d;

namespace {

navigation::WireProperties torus_props(int segments) { return relax::fixtures::test_wire(segments, 1e-7, 500); }

// The unit cube [0, 1]^3 as 12 triangles wound outward (mean edge (2 + sqrt 2) / 3).
TriangleMesh unit_cube() {
  TriangleMesh cube;
  for (int i = 0; i < 8; ++i) cube.vertices.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
  cube.faces = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  return cube;
}

}  // namespace

TEST(Relax, TorusSettlesOnOuterWall) {
  const double R = 30, rho = 3, r = 0.4;
  // Inserted tangent to the outer wall, 0.1 mm short of the contact radius R + rho - r, then laid
  // along the centreline: the relaxed wire must move out and hug the outer wall.
  const auto props = torus_props(200);
  const auto wire = relax::fixtures::wire_along(
      props, relax::fixtures::torus_path(R, [](double s) { return s < 5 ? 2.5 * (1 - s / 5) : 0.0; }));
  const auto wall = relax::fixtures::torus_wall(R, rho);
  const relax::RelaxResult res = relax::relax(wire, wall);
  EXPECT_EQ(res.status, relax::RelaxStatus::Converged);
  const double expected = 1.0 / (R + rho - r);
  for (int i = 80; i <= 120; ++i)  // the middle lies on the outer wall
    EXPECT_NEAR(std::hypot(res.wire.joint_positions_mm[i].x(), res.wire.joint_positions_mm[i].y()), R + rho - r, 1e-3);
  for (int i = 80; i < 120; ++i) {
    const Vector3d a = res.wire.joint_positions_mm[i] - res.wire.joint_positions_mm[i - 1];
    const Vector3d b = res.wire.joint_positions_mm[i + 1] - res.wire.joint_positions_mm[i];
    const double theta = std::atan2(a.cross(b).norm(), a.dot(b));
    EXPECT_NEAR(theta / props.segment_length_mm, expected, 0.02 * expected) << "joint " << i;
  }
}

namespace {

// Exact checks of a relaxed wire against the analytic tube.
void expect_invariants(const relax::RelaxResult& res, const navigation::Guidewire& input,
                       const segmentation::TubeModel& tube, double wall_tol_mm) {
  const auto& w = res.wire;
  const double l = w.properties.segment_length_mm, r = w.properties.radius_mm;
  EXPECT_LE(res.energy_after_nmm, res.energy_before_nmm * (1 + 1e-12));
  EXPECT_NEAR(res.energy_before_nmm, relax::relaxation_energy(input), 1e-9 * (1 + res.energy_before_nmm));
  EXPECT_NEAR(res.energy_after_nmm, relax::relaxation_energy(w), 1e-12 * (1 + res.energy_after_nmm));
  const int first = navigation::first_free_joint(w);
  for (int i = 0; i < w.segment_count(); ++i) {
    const Vector3d a = w.joint_positions_mm[i], b = w.joint_positions_mm[i + 1];
    EXPECT_NEAR((b - a).norm(), l, 1e-9 * l) << "segment " << i;
    if (i < first) {
      EXPECT_EQ(w.joint_angles_rad[i], input.joint_angles_rad[i]) << "sheath joint " << i << " moved";
      continue;
    }
    for (int k = 0; k <= 40; ++k) {
      const Vector3d q = a + (b - a) * (k / 40.0);
      EXPECT_LE(tube.signed_distance(q), -r + wall_tol_mm) << "segment " << i << " sample " << k;
    }
  }
  EXPECT_LE(navigation::max_free_joint_deviation(w), w.properties.theta_max_rad + relax::RelaxOptions{}.angle_tolerance_rad);
  for (int j = 0; j <= first; ++j)
    EXPECT_EQ(w.joint_positions_mm[j], navigation::forward_kinematics(input)[j]) << "fixed joint " << j;
}

navigation::Guidewire zigzag_in_straight_tube(int segments) {
  navigation::WireProperties p = torus_props(segments);
  navigation::Guidewire w = navigation::make_guidewire(p, Vector3d(0, 0, 1), Vector3d(0, 0, 1), segments * 1.0);
  for (int i = 1; i < segments; ++i)  // directions alternate +-0.12 rad: a planar zigzag
    w.joint_angles_rad[i] = {0.12 * (i == 1 ? 1 : 2) * (i % 2 ? 1 : -1), 0.0};
  navigation::update_positions(w);
  return w;
}

}  // namespace

TEST(Relax, ZigzagInStraightTubeRelaxesStraight) {
  const auto tube = segmentation::straight_tube(60, 2.0);
  const auto wall = relax::CallableWallDistance::from_value(
      [&tube](const Vector3d& p) { return tube.signed_distance(p); });
  const auto wire = zigzag_in_straight_tube(40);
  ASSERT_LT(relax::max_wall_violation_mm(wire, wall), 1e-12) << "fixture must start inside";
  relax::RelaxOptions o;
  o.step_tolerance_mm = 1e-9;
  const auto res = relax::relax(wire, wall, o);
  EXPECT_EQ(res.status, relax::RelaxStatus::Converged);
  EXPECT_GT(res.bending_energy_before_nmm, 1.0);
  EXPECT_LT(res.bending_energy_after_nmm, 1e-12);
  EXPECT_LT(res.energy_after_nmm, 1e-12);
  for (const auto& p : res.wire.joint_positions_mm) EXPECT_LT(std::hypot(p.x(), p.y()), 1e-6);
  expect_invariants(res, wire, tube, 1e-5);
}

TEST(Relax, InvariantsInTorusAndDeterministic) {
  const double R = 30, rho = 3;
  const auto tube = segmentation::torus_tube(R, rho, 3.0, 4096);  // polyline sag 4e-6 mm
  auto props = torus_props(50);
  const auto wire = relax::fixtures::wire_along(props, relax::fixtures::torus_path(R, [](double s) {
    return 1.5 * std::sin(s / 4.0) * std::min(1.0, s / 6);  // a wavy start inside the lumen
  }));
  const auto wall = relax::fixtures::torus_wall(R, rho);
  const auto a = relax::relax(wire, wall);
  const auto b = relax::relax(wire, wall);
  EXPECT_NE(a.status, relax::RelaxStatus::LineSearchFailed);
  EXPECT_LT(a.energy_after_nmm, a.energy_before_nmm);
  expect_invariants(a, wire, tube, 1e-5);
  ASSERT_EQ(a.wire.joint_positions_mm.size(), b.wire.joint_positions_mm.size());
  EXPECT_EQ(0, std::memcmp(a.wire.joint_positions_mm.data(), b.wire.joint_positions_mm.data(),
                           sizeof(Vector3d) * a.wire.joint_positions_mm.size()));
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.energy_after_nmm, b.energy_after_nmm);
}

TEST(Relax, NewtonStepsManyCapsLongAreDampedToTheCap) {
  // The bench's phantom/1000 wire: 1000 segments of 0.113 mm (r = 0.4 mm: the step cap is
  // 4 r = 1.6 mm) along the phantom's longest route. Some of its Newton steps follow the soft mode
  // of the chain, the wire sliding along the vessel, up to 130 caps long. Damped to the cap (the
  // default), the relaxation needs fewer iterations than with each such step cut to the cap
  // (16 and 22 when written), and ends no higher.
  const auto tube = segmentation::paper_phantom();
  const Centerline cl = tube.centerline();
  const auto wire = relax::fixtures::wire_on_route(relax::fixtures::longest_route(cl), 1000);
  const relax::CenterlineWallDistance wall(cl);
  relax::RelaxOptions cut;
  cut.long_step_damping_caps = 0;
  const auto damped = relax::relax(wire, wall);
  const auto plain = relax::relax(wire, wall, cut);
  EXPECT_EQ(damped.status, relax::RelaxStatus::Converged);
  EXPECT_EQ(plain.status, relax::RelaxStatus::Converged);
  expect_invariants(damped, wire, tube, 1e-5);
  EXPECT_LT(damped.iterations, plain.iterations);
  EXPECT_LE(damped.energy_after_nmm, plain.energy_after_nmm * (1 + 1e-6));
}

TEST(Relax, RelaxingARelaxedWireDoesNotRaiseItsEnergy) {
  // The barrier keeps contacts mu / z off the wall; a start that is already optimal must come
  // back no worse (the lowest-energy feasible iterate is returned).
  const double R = 30, rho = 3;
  const auto wire = relax::fixtures::wire_along(torus_props(50), relax::fixtures::torus_path(R, [](double s) {
    return 1.5 * std::sin(s / 4.0) * std::min(1.0, s / 6);
  }));
  const auto wall = relax::fixtures::torus_wall(R, rho);
  const auto first = relax::relax(wire, wall);
  ASSERT_EQ(first.status, relax::RelaxStatus::Converged);
  const auto again = relax::relax(first.wire, wall);
  EXPECT_NE(again.status, relax::RelaxStatus::LineSearchFailed);
  EXPECT_LE(again.energy_after_nmm, again.energy_before_nmm);
  EXPECT_NEAR(again.energy_after_nmm, first.energy_after_nmm, 1e-6 * first.energy_after_nmm);
  EXPECT_LE(relax::max_wall_violation_mm(again.wire, wall, 40), 1e-5);
}

TEST(Relax, ThetaMaxIsRespectedWhenItBinds) {
  // Inserted 0.3 rad off the axis of a straight tube, turning back at theta_max = 0.075 rad per
  // joint over 4 joints and just reaching the wall: any smoother turn would leave the lumen, so
  // the limit binds at the optimum.
  const auto tube = segmentation::straight_tube(60, 2.0);
  const auto wall = relax::CallableWallDistance::from_value(
      [&tube](const Vector3d& p) { return tube.signed_distance(p); });
  auto props = torus_props(30);
  props.theta_max_rad = 0.075;
  const double tilt = 0.3;
  const Vector3d d0(std::sin(tilt), 0, std::cos(tilt));
  const double excursion = std::sin(tilt) + std::sin(0.225) + std::sin(0.15) + std::sin(0.075);
  const Vector3d p0(1.6 - excursion - 1e-3, 0, 1);
  navigation::Guidewire wire = navigation::make_guidewire(props, p0, d0, 30.0, Vector3d(std::cos(tilt), 0, -std::sin(tilt)));
  for (int i = 1; i <= 4; ++i) wire.joint_angles_rad[i] = {0.0, -0.075};
  navigation::update_positions(wire);
  ASSERT_LT(relax::max_wall_violation_mm(wire, wall, 40), 1e-12);
  ASSERT_LE(navigation::max_free_joint_deviation(wire), props.theta_max_rad + 1e-12);
  const auto res = relax::relax(wire, wall);
  EXPECT_NE(res.status, relax::RelaxStatus::LineSearchFailed);
  EXPECT_GT(navigation::max_free_joint_deviation(res.wire), props.theta_max_rad - 1e-3);  // it binds
  expect_invariants(res, wire, tube, 1e-5);
}

TEST(Relax, ShapedTipCurlsBackTowardRest) {
  // A J tip straightened in a straight tube: relaxing lets it curl until the wall stops it.
  const auto tube = segmentation::straight_tube(60, 2.5);
  const auto wall = relax::CallableWallDistance::from_value(
      [&tube](const Vector3d& p) { return tube.signed_distance(p); });
  auto props = torus_props(30);
  props.tip.shape = navigation::TipShape::JShaped;
  props.tip.curvature_per_mm = 0.25;
  props.tip.length_mm = 6;
  navigation::Guidewire wire = navigation::make_guidewire(props, Vector3d(0, 0, 1), Vector3d(0, 0, 1), 30.0);
  for (auto& a : wire.joint_angles_rad) a.setZero();
  wire.twist_rad = 0.7;
  navigation::update_positions(wire);
  const auto res = relax::relax(wire, wall);
  EXPECT_NE(res.status, relax::RelaxStatus::LineSearchFailed);
  EXPECT_LT(res.energy_after_nmm, 0.5 * res.energy_before_nmm);
  expect_invariants(res, wire, tube, 1e-5);
}

TEST(Relax, ShapedTipHeldAtItsBendLimitRelaxesToRest) {
  // An angled tip (15 deg a joint, twisted out of plane) straightened to its bend limit
  // (theta_max = 10 deg short of rest), away from the wall: it relaxes to rest, starting with
  // every tip joint's limit binding.
  const auto tube = segmentation::straight_tube(60, 3.0);
  const auto wall = relax::CallableWallDistance::from_value(
      [&tube](const Vector3d& p) { return tube.signed_distance(p); });
  auto props = torus_props(30);
  props.theta_max_rad = 10 * M_PI / 180;
  props.tip.shape = navigation::TipShape::Angled;
  props.tip.angle_rad = 45 * M_PI / 180;
  props.tip.segments = 3;
  navigation::Guidewire wire = navigation::make_guidewire(props, Vector3d(0, 0, 1), Vector3d(0, 0, 1), 30.0);
  wire.twist_rad = 0.7;
  for (int i = 1; i < wire.segment_count(); ++i) {
    const Eigen::Vector2d rest = navigation::rest_angle(wire, i);
    wire.joint_angles_rad[i] = rest.norm() > 0 ? Eigen::Vector2d(rest - props.theta_max_rad * rest.normalized()) : rest;
  }
  navigation::update_positions(wire);
  ASSERT_NEAR(navigation::max_free_joint_deviation(wire), props.theta_max_rad, 1e-9);
  ASSERT_LT(relax::max_wall_violation_mm(wire, wall, 40), 0.0 + 1e-12);
  const auto res = relax::relax(wire, wall);
  EXPECT_EQ(res.status, relax::RelaxStatus::Converged);
  EXPECT_LT(res.energy_after_nmm, 1e-3 * res.energy_before_nmm);
  EXPECT_LT(navigation::max_free_joint_deviation(res.wire), 0.01);
  expect_invariants(res, wire, tube, 1e-5);
}

TEST(Relax, InfeasibleStartIsRestored) {
  const auto tube = segmentation::straight_tube(60, 2.0);
  const auto wall = relax::CallableWallDistance::from_value(
      [&tube](const Vector3d& p) { return tube.signed_distance(p); });
  auto props = torus_props(30);
  navigation::Guidewire wire = navigation::make_guidewire(props, Vector3d(0, 0, 1), Vector3d(0, 0, 1), 30.0);
  wire.joint_angles_rad[3] = {0.3, 0.0};  // runs into the wall after ~6 mm
  navigation::update_positions(wire);
  ASSERT_GT(relax::max_wall_violation_mm(wire, wall), 0.5);
  const auto res = relax::relax(wire, wall);
  EXPECT_EQ(res.status, relax::RelaxStatus::Converged);
  EXPECT_LE(res.max_wall_violation_mm, 1e-5);
  EXPECT_LE(relax::max_wall_violation_mm(res.wire, wall, 40), 1e-5);
}

TEST(Relax, NothingToRelaxAndInvalidInput) {
  const auto wall = relax::fixtures::torus_wall(30, 3);
  auto props = torus_props(10);
  navigation::Guidewire in_sheath = navigation::make_guidewire(props, Vector3d(30, 0, 0), Vector3d(0, 1, 0), 0.0);
  EXPECT_EQ(relax::relax(in_sheath, wall).status, relax::RelaxStatus::NothingToRelax);
  navigation::Guidewire bad = in_sheath;
  bad.joint_angles_rad.pop_back();
  EXPECT_THROW(relax::relax(bad, wall), InvalidInputError);
  bad = in_sheath;
  bad.joint_angles_rad[2].x() = std::nan("");
  EXPECT_THROW(relax::relax(bad, wall), InvalidInputError);
  relax::RelaxOptions o;
  o.wall_tolerance_mm = -1;
  EXPECT_THROW(relax::relax(in_sheath, wall, o), InvalidInputError);
  o = {};
  o.long_step_damping_caps = 0.5;  // would damp steps shorter than the cap less than the model does
  EXPECT_THROW(relax::relax(in_sheath, wall, o), InvalidInputError);
  EXPECT_THROW(relax::CallableWallDistance::from_value(nullptr), InvalidInputError);
}

TEST(Relax, CenterlineAndMeshWallDistancesAgreeWithTube) {
  const auto tube = segmentation::torus_tube(30, 3, 2.0, 256);
  const relax::CenterlineWallDistance cl(tube.centerline());
  // A closed triangulated torus patch would need the mesher; the centerline form is exact here.
  for (double phi = 0.2; phi < 1.8; phi += 0.2)
    for (double off = -2.5; off <= 2.5; off += 0.5) {
      const Vector3d p((30 + off) * std::cos(phi), (30 + off) * std::sin(phi), 0.3 * off);
      Vector3d g;
      EXPECT_NEAR(cl.evaluate(p, &g), tube.signed_distance(p), 1e-12);
      if (off != 0) {
        EXPECT_NEAR(g.norm(), 1.0, 1e-9);
      }
    }
}

TEST(Relax, MeshWallDistanceGridAgreesWithTheTree) {
  // The candidate-face grid must give the AABB tree's distance everywhere: near the wall, deep
  // inside, outside, and near_wall's clamp only below -depth.
  const auto tube = segmentation::paper_phantom();
  const TriangleMesh mesh = test::sdf_tube_mesh(tube, 0.5);
  const relax::MeshWallDistance wall(mesh);
  const geometry::SurfaceDistance tree(mesh);
  Vector3d lo, hi;
  tube.bounds(lo, hi);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int inside = 0;
  for (int i = 0; i < 6000; ++i) {
    const Vector3d p = lo + Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(hi - lo);
    Vector3d g;
    const double d = wall.evaluate(p, &g);
    ASSERT_NEAR(std::abs(d), tree.distance_mm(p), 1e-9) << p.transpose();
    inside += d < 0 ? 1 : 0;
    // The sign agrees with the analytic tube wherever the point is clearly off the faceted wall.
    if (std::abs(tube.signed_distance(p)) > 0.2) {
      EXPECT_EQ(d < 0, tube.signed_distance(p) < 0) << p.transpose();
    }
    const double near = wall.evaluate_near_wall(p, nullptr, 1.0);
    EXPECT_EQ(near, std::max(d, -1.0)) << p.transpose();
  }
  EXPECT_GT(inside, 100);
}

TEST(Relax, MeshWallDistanceFineCellsAgreeWithTheTreeInAnyOrder) {
  // Near the wall, where queries go through fine cells listed from their coarse cells' lists:
  // the tree's distance at every point, and the same value and gradient, bit for bit, from a
  // second wall queried in the opposite order (a cell's list must not depend on which query
  // made it).
  const auto tube = segmentation::paper_phantom();
  const TriangleMesh mesh = test::sdf_tube_mesh(tube, 0.5);
  const geometry::SurfaceDistance tree(mesh);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<std::size_t> pick(0, mesh.vertices.size() - 1);
  std::vector<Vector3d> points;
  for (int i = 0; i < 4000; ++i) points.push_back(mesh.vertices[pick(rng)] + 1.5 * Vector3d(u(rng), u(rng), u(rng)));
  const relax::MeshWallDistance forward(mesh), backward(mesh);
  std::vector<double> d(points.size()), near(points.size());
  std::vector<Vector3d> g(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    d[i] = forward.evaluate(points[i], &g[i]);
    ASSERT_NEAR(std::abs(d[i]), tree.distance_mm(points[i]), 1e-9) << points[i].transpose();
    near[i] = forward.evaluate_near_wall(points[i], nullptr, 0.3);
    EXPECT_EQ(near[i], std::max(d[i], -0.3)) << points[i].transpose();
  }
  for (std::size_t k = points.size(); k-- > 0;) {
    EXPECT_EQ(backward.evaluate_near_wall(points[k], nullptr, 0.3), near[k]) << points[k].transpose();
    Vector3d gb;
    EXPECT_EQ(backward.evaluate(points[k], &gb), d[k]) << points[k].transpose();
    EXPECT_EQ(gb, g[k]) << points[k].transpose();
  }
}

TEST(Relax, MeshWallDistanceAnswersAPointAlikeBeforeAndAfterItsCellIsListed) {
  // A fine cell answers from its coarse cell until its own list is made (at its ninth query):
  // the same value and gradient, bit for bit, either way, also deep inside, where coarse cells
  // answer from the tree (a point whose answer came from the tree at one query and from a list
  // at another got values a rounding apart, and a selection sweep's results depended on how its
  // jobs were spread over threads).
  segmentation::TubeBranch wide;  // wide against its mesh's edges: points 8 edges deep and more
  for (int i = 0; i <= 4; ++i) {
    wide.axis_mm.push_back(Vector3d(0, 0, 4.0 * i));
    wide.radius_mm.push_back(6.0);
  }
  const segmentation::TubeModel tube{{wide}};
  const TriangleMesh mesh = test::sdf_tube_mesh(tube, 0.5);
  Vector3d lo, hi;
  tube.bounds(lo, hi);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const relax::MeshWallDistance wall(mesh);
  int deep = 0, tested = 0;
  while (tested < 1000) {
    const Vector3d p = lo + Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(hi - lo);
    // Around 8 mean edges inside, where coarse cells go over to the tree, and nearer the wall.
    const double sd = tube.signed_distance(p);
    if (!(sd < -1.0 && sd > -6.0 && p.z() > 1.0 && p.z() < 15.0)) continue;
    ++tested;
    Vector3d g_first, g_later;
    const double first = wall.evaluate(p, &g_first);
    double later = first;
    for (int q = 0; q < 10; ++q) later = wall.evaluate(p, &g_later);
    ASSERT_EQ(later, first) << p.transpose();
    ASSERT_EQ(g_later, g_first) << p.transpose();
    deep += first < -4.0 ? 1 : 0;  // some 8 mean edges or more inside
  }
  EXPECT_GT(deep, 100);
}

TEST(Relax, MeshWallDistanceHessianSpreadsACreaseOverATenthOfAnEdge) {
  // Inside a unit cube (12 triangles, mean edge (2 + sqrt 2) / 3): zero on a face's flat part;
  // on the bisector of an edge, the jump of the gradient across the crease over twice the step.
  const relax::MeshWallDistance wall(unit_cube());
  const double step = 0.1 * (2 + std::sqrt(2.0)) / 3;
  EXPECT_NEAR(wall.evaluate(Vector3d(0.5, 0.3, 0.3), nullptr), -0.3, 1e-15);
  // Nearest the face y = 0, more than a step from any other face's tie.
  EXPECT_LT(wall.hessian(Vector3d(0.5, 0.2, 0.45)).norm(), 1e-12);
  EXPECT_LT(wall.hessian(Vector3d(0.35, 0.2, 0.5)).norm(), 1e-12);
  // On the bisector of the edge y = z = 0: the gradient turns from -e_y to -e_z.
  Eigen::Matrix3d expected;
  expected << 0, 0, 0, 0, 1, -1, 0, -1, 1;
  expected /= 2 * step;
  EXPECT_LT((wall.hessian(Vector3d(0.5, 0.3, 0.3)) - expected).norm(), 1e-9 / step);
  // Within half a step of the bisector both stencils still straddle the crease; a step and a
  // half away, none does.
  EXPECT_LT((wall.hessian(Vector3d(0.5, 0.3, 0.3 + 0.5 * step)) - expected).norm(), 1e-9 / step);
  EXPECT_LT(wall.hessian(Vector3d(0.5, 0.3, 0.3 + 1.5 * step)).norm(), 1e-12);
}

TEST(Relax, MeshWallCurvatureDepthFollowsTheMeshResolution) {
  // Three mean edges, in mm: twice the cube, twice the depth. Walls with a closed-form Hessian
  // keep their curvature everywhere.
  TriangleMesh cube = unit_cube();
  const double mean_edge = (2 + std::sqrt(2.0)) / 3;
  EXPECT_NEAR(relax::MeshWallDistance(cube).curvature_depth_mm(), 3 * mean_edge, 1e-12);
  for (auto& v : cube.vertices) v *= 2;
  EXPECT_NEAR(relax::MeshWallDistance(cube).curvature_depth_mm(), 6 * mean_edge, 1e-12);
  const relax::CenterlineWallDistance tube(segmentation::torus_tube(30, 3, 2.0, 256).centerline());
  EXPECT_EQ(tube.curvature_depth_mm(), std::numeric_limits<double>::infinity());
}

TEST(Relax, CenterlineWallDistanceIsTheTubeUnionAcrossAFork) {
  // A thin branch leaving a wide trunk: the distance is the union's (TubeModel's), continuous
  // across the fork, not the value of the nearest axis point (which jumps there).
  for (const auto& tube : {segmentation::y_bifurcation(40, 30, 0.6, 4.0, 1.5), segmentation::paper_phantom()}) {
    const relax::CenterlineWallDistance wall(tube.centerline());
    Vector3d lo, hi;
    tube.bounds(lo, hi);
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int i = 0; i < 4000; ++i) {
      const Vector3d p = lo + Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(hi - lo);
      EXPECT_NEAR(wall.signed_distance_mm(p), tube.signed_distance(p), 1e-12) << p.transpose();
    }
    // Far away too, on every side (the sphere hierarchy answers every query, near or far).
    const Vector3d far = hi + Vector3d(50, -20, 30);
    EXPECT_NEAR(wall.signed_distance_mm(far), tube.signed_distance(far), 1e-12);
    for (int i = 0; i < 2000; ++i) {
      const Vector3d p = lo - (hi - lo) + 3 * Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(hi - lo);
      Vector3d g;
      EXPECT_NEAR(wall.evaluate(p, &g), tube.signed_distance(p), 1e-12) << p.transpose();
    }
  }
}

TEST(Relax, CenterlineNeighbourhoodAnswersAsTheWholeTube) {
  // Queries through a neighbourhood must give the global search's value, gradient and Hessian bit
  // for bit anywhere in its ball (a fork, a taper, balls of several sizes, near and far from the
  // wall), and the global answer outside it; a WallDistance without its own keeps none.
  segmentation::TubeBranch taper;
  for (int i = 0; i <= 30; ++i) {
    taper.axis_mm.push_back(Vector3d(0.2 * std::sin(0.3 * i), 0, i));
    taper.radius_mm.push_back(3.0 - 0.05 * i);
  }
  // And a steep cone (one segment, radius slope 0.8: its capsule value changes faster than 1 mm
  // per mm) between straight pieces.
  segmentation::TubeBranch cone;
  cone.axis_mm = {Vector3d(0, 0, -4), Vector3d(0, 0, 0), Vector3d(0, 0, 5), Vector3d(0, 0, 9)};
  cone.radius_mm = {1.0, 1.0, 5.0, 5.0};
  const std::vector<segmentation::TubeModel> tubes{segmentation::y_bifurcation(40, 30, 0.6, 4.0, 1.5),
                                                   segmentation::paper_phantom(), segmentation::TubeModel{{taper}},
                                                   segmentation::TubeModel{{cone}}};
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int covered = 0, candidates = 0, hoods = 0, with_feature = 0, unclamped_without = 0;
  for (const auto& tube : tubes) {
    const relax::CenterlineWallDistance wall(tube.centerline());
    Vector3d lo, hi;
    tube.bounds(lo, hi);
    relax::WallNeighbourhood hood;
    Vector3d centre = lo;
    for (int c = 0; c < 300; ++c) {
      // Every other ball a little way from the last (as a relaxation re-gathers along the wire):
      // the old candidates hint at the new ones, and the result must not depend on them.
      centre = c % 2 ? Vector3d(centre + Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5))
                     : Vector3d(lo + Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(hi - lo));
      const double radius = 0.05 + 3.0 * u(rng);
      // The last ball's candidates, offered as another segment's neighbourhood would be (an
      // empty hood of its own, so that the search starts from them).
      const relax::WallNeighbourhood previous = hood;
      wall.gather(centre, radius, hood);
      relax::WallNeighbourhood fresh, from_previous;
      wall.gather(centre, radius, fresh);
      wall.gather(centre, radius, from_previous, &previous);
      ASSERT_EQ(hood.items, fresh.items);
      ASSERT_EQ(hood.keys_mm, fresh.keys_mm);
      ASSERT_EQ(hood.key_slope, fresh.key_slope);
      ASSERT_EQ(from_previous.items, fresh.items);
      ASSERT_EQ(from_previous.keys_mm, fresh.keys_mm);
      ASSERT_EQ(from_previous.key_slope, fresh.key_slope);
      ASSERT_FALSE(hood.items.empty());
      candidates += static_cast<int>(hood.items.size());
      ++hoods;
      for (int q = 0; q < 40; ++q) {
        const Vector3d dir = Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized();
        const Vector3d p = centre + 1.2 * radius * std::cbrt(u(rng)) * dir;  // some outside the ball
        covered += hood.covers(p) ? 1 : 0;
        Vector3d g_hood, g_all;
        const double depth = q % 2 == 0 ? 1e9 : 1.0;
        const double d_hood = wall.evaluate_near_wall_in(hood, p, &g_hood, depth);
        const double d_all = wall.evaluate_near_wall(p, &g_all, depth);
        ASSERT_EQ(d_hood, d_all) << p.transpose() << " in ball " << centre.transpose() << " r " << radius;
        ASSERT_EQ(g_hood, g_all) << p.transpose();
        ASSERT_EQ(wall.hessian_in(hood, p), wall.hessian(p)) << p.transpose();
        // The nearest segment a query reports: the Hessian at that point without a search.
        int feature = -2;
        Vector3d g_feature;
        ASSERT_EQ(wall.evaluate_near_wall_in(hood, p, &g_feature, depth, &feature), d_all);
        ASSERT_EQ(g_feature, g_all);
        ASSERT_GE(feature, -1);
        if (feature >= 0) ++with_feature;
        if (feature < 0 && d_all > -depth && hood.covers(p)) ++unclamped_without;
        ASSERT_EQ(wall.hessian_in(hood, p, feature), wall.hessian(p)) << p.transpose();
      }
    }
    EXPECT_THROW(wall.hessian_in(hood, lo, static_cast<int>(tube.centerline().nodes.size()) + 5), std::invalid_argument);
  }
  EXPECT_GT(covered, 20000);
  // Every query inside its ball and above -depth names its segment.
  EXPECT_GT(with_feature, 15000);
  EXPECT_EQ(unclamped_without, 0);
  // Candidates are few (the point of a neighbourhood), not the whole tube.
  EXPECT_LT(candidates / hoods, 60);
  const auto plain = relax::CallableWallDistance::from_value([](const Vector3d& p) { return p.norm() - 3; });
  relax::WallNeighbourhood none;
  plain.gather(Vector3d::Zero(), 1.0, none);
  EXPECT_FALSE(none.covers(Vector3d::Zero()));
  EXPECT_EQ(plain.evaluate_near_wall_in(none, Vector3d(1, 0, 0), nullptr, 5.0), -2.0);
  int feature = 7;
  EXPECT_EQ(plain.evaluate_near_wall_in(none, Vector3d(1, 0, 0), nullptr, 5.0, &feature), -2.0);
  EXPECT_EQ(feature, -1);
}

TEST(Relax, CenterlineWallDistanceGradientFollowsATaper) {
  // A straight tube whose radius shrinks from 3 to 1.5 mm over 30 mm (a stenosis-like taper): the
  // gradient must be that of the value, radius slope included (central differences).
  segmentation::TubeBranch b;
  for (int i = 0; i <= 30; ++i) {
    b.axis_mm.push_back(Vector3d(0, 0, i));
    b.radius_mm.push_back(3.0 - 0.05 * i);
  }
  const relax::CenterlineWallDistance wall(segmentation::TubeModel{{b}}.centerline());
  for (double z : {5.3, 12.7, 21.1})
    for (double x : {-1.0, 0.4, 1.2}) {
      const Vector3d p(x, 0.3, z);
      Vector3d g;
      wall.evaluate(p, &g);
      for (int a = 0; a < 3; ++a) {
        Vector3d hp = p, hm = p;
        hp(a) += 1e-6;
        hm(a) -= 1e-6;
        EXPECT_NEAR(g(a), (wall.signed_distance_mm(hp) - wall.signed_distance_mm(hm)) / 2e-6, 1e-6) << "axis " << a;
      }
      EXPECT_GT(g.z(), 0.04);  // narrowing toward +z: the wall comes nearer along +z
    }
}

TEST(Relax, WallSlopeBoundsHoldAndAreTight) {
  // CenterlineWallDistance::max_slope is sqrt(1 + k^2) for the steepest radius slope k, and it
  // (and a neighbourhood's key_slope inside its ball) bounds how fast the wall value changes:
  // the segment search rules out peaks with it. A long cone of slope 0.5 (1 to 3 mm over 4 mm)
  // and a short one of slope 3 (1 to 4 mm over 1 mm), between straight pieces; each probed along
  // the gradient, where the value changes fastest.
  struct Cone {
    double k, length;
  };
  for (const Cone cone_shape : {Cone{0.5, 4.0}, Cone{3.0, 1.0}}) {
    const double k = cone_shape.k, len = cone_shape.length;
    segmentation::TubeBranch cone;
    cone.axis_mm = {Vector3d(0, 0, -4), Vector3d(0, 0, 0), Vector3d(0, 0, len), Vector3d(0, 0, len + 4)};
    cone.radius_mm = {1.0, 1.0, 1.0 + k * len, 1.0 + k * len};
    const relax::CenterlineWallDistance wall(segmentation::TubeModel{{cone}}.centerline());
    EXPECT_DOUBLE_EQ(wall.max_slope(), std::sqrt(1 + k * k));
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    double steepest = 0;
    for (int c = 0; c < 2000; ++c) {
      const double z = len * u(rng), rho = (1.0 + k * z) * (0.3 + 0.9 * u(rng));
      const Vector3d p(rho, 0, z);
      relax::WallNeighbourhood hood;
      wall.gather(p, 0.5, hood);
      EXPECT_LE(hood.key_slope, wall.max_slope());
      Vector3d g;
      const double d = wall.evaluate(p, &g);
      const Vector3d p2 = p + 1e-4 * g.normalized();
      const double slope = std::abs(wall.signed_distance_mm(p2) - d) / (p2 - p).norm();
      steepest = std::max(steepest, slope);
      EXPECT_LE(slope, hood.key_slope * (1 + 1e-6)) << p.transpose();
    }
    EXPECT_LE(steepest, wall.max_slope() * (1 + 1e-6));
    // Tight for the long cone: near its narrow end the value changes faster than a distance, as
    // fast as the bound. (The short one lies inside the ball at its wide end, nearer everywhere:
    // the union changes no faster than a distance there, and the bound is loose.)
    if (k < 1) EXPECT_GT(steepest, 0.999 * wall.max_slope());
    else EXPECT_LT(steepest, 1 + 1e-6);
  }
  const relax::MeshWallDistance mesh(test::sdf_tube_mesh(segmentation::straight_tube(10.0, 2.0), 0.5));
  EXPECT_EQ(mesh.max_slope(), 1.0);
  const auto plain = relax::CallableWallDistance::from_value([](const Vector3d& p) { return p.norm() - 3; });
  EXPECT_EQ(plain.max_slope(), 1.5);
  EXPECT_EQ(relax::CallableWallDistance::from_value([](const Vector3d& p) { return p.norm() - 3; }, 1e-6, 4.0).max_slope(), 4.0);
  EXPECT_THROW(relax::CallableWallDistance::from_value([](const Vector3d& p) { return p.norm(); }, 1e-6, 0.5), InvalidInputError);
  EXPECT_THROW(relax::CallableWallDistance::from_value_and_gradient(
                   [](const Vector3d& p, Vector3d*) { return p.norm(); }, std::nan("")),
               InvalidInputError);
}

// The segment search rules peaks out with the wall's slope bound: a wall whose value changes by
// 3 mm per mm declares it, and a narrow bump between the three first samples of a 0.5 mm segment,
// 1 um past r, is then found; with the default bound (1.5) the segment is not searched at all.
TEST(Relax, ReportedWallViolationUsesTheWallsSlopeBound) {
  const double r = 0.2, past_mm = 1e-3;
  auto value = [&](const Vector3d& p, Vector3d* g) {
    // A tent of slope 3 at x = 0.14 over a floor 0.6 below r, and a bowl across.
    const double tent = -r + past_mm - 3 * std::abs(p.x() - 0.14);
    const bool on_tent = tent > -0.6;
    if (g) *g = Vector3d(on_tent ? (p.x() < 0.14 ? 3.0 : -3.0) : 0.0, p.y(), p.z());
    return std::max(tent, -0.6) + 0.5 * (p.y() * p.y() + p.z() * p.z());
  };
  auto props = relax::fixtures::test_wire(3, 1e-6, 100);
  props.segment_length_mm = 0.5;
  props.radius_mm = r;
  // Straight along x from x = -0.5: segment 0 is held, segment 1 spans x = 0..0.5 (the tent's top
  // at s = 0.28, its foot inside the sample at s = 1/2).
  const auto wire = relax::fixtures::wire_along(props, [](double s) { return Vector3d(s - 0.5, 0, 0); });
  ASSERT_EQ(navigation::first_free_joint(wire), 1);
  relax::RelaxOptions o;
  o.max_iterations = 0;  // the start as it is: what the search reports of it
  const auto steep = relax::CallableWallDistance::from_value_and_gradient(value, 3.0);
  EXPECT_NEAR(relax::relax(wire, steep, o).max_wall_violation_mm, past_mm, 1e-7);
  const auto understated = relax::CallableWallDistance::from_value_and_gradient(value);
  EXPECT_EQ(relax::relax(wire, understated, o).max_wall_violation_mm, 0.0) << "the default bound rules the tent out";
}

// The segment search finds a peak of the wall value that lies between two of its samples which
// both rise (the value rises, falls and rises again inside one sample interval, as under a wire
// on a faceted mesh): the reported violation is that peak's. Along x the wall value is
// min(A, B, D): A a rising line, B a parabola whose valley lies between the samples at x = 0.75
// and 1 and which rises at 1, D a falling line that takes over just past 1; A meets B at x = 0.8,
// 1 um past r. Even samples every 1/16 of a segment (0.125 mm) miss it.
TEST(Relax, ReportedWallViolationFindsAPeakHiddenBetweenSamples) {
  auto phi = [](double x, double* slope) {
    const double a = 0.05 * (x - 0.8), b = -0.144 + 10 * (x - 0.92) * (x - 0.92), d = -0.079 - 2 * (x - 1.0);
    if (a <= b && a <= d) return *slope = 0.05, a;
    if (b <= d) return *slope = 20 * (x - 0.92), b;
    return *slope = -2.0, d;
  };
  const double r = 0.4, past_mm = 1e-3;
  // Its slope along the wire reaches 2.4 (B at x = 0.8): declared, as WallDistance::max_slope asks.
  const auto wall = relax::CallableWallDistance::from_value_and_gradient(
      [&](const Vector3d& p, Vector3d* g) {
        double slope = 0;
        const double v = phi(p.x(), &slope) + 0.5 * (p.y() * p.y() + p.z() * p.z()) - r + past_mm;
        if (g) *g = Vector3d(slope, p.y(), p.z());
        return v;
      },
      2.5);
  auto props = relax::fixtures::test_wire(3, 1e-6, 100);
  props.segment_length_mm = 2.0;
  props.radius_mm = r;
  // Straight along x from x = -2: segment 0 is held, segment 1 spans x = 0..2 (the peak at s = 0.4,
  // between the search's samples at s = 0.375 and 0.5).
  const auto wire = relax::fixtures::wire_along(props, [](double s) { return Vector3d(s - 2.0, 0, 0); });
  ASSERT_EQ(navigation::first_free_joint(wire), 1);
  ASSERT_NEAR(wire.joint_positions_mm[1].x(), 0.0, 1e-12);
  ASSERT_EQ(relax::max_wall_violation_mm(wire, wall, 16), 0.0) << "the samples alone must miss the peak";
  relax::RelaxOptions o;
  o.max_iterations = 0;  // the start as it is: what the search reports of it
  const relax::RelaxResult res = relax::relax(wire, wall, o);
  EXPECT_NEAR(res.max_wall_violation_mm, past_mm, 1e-7);
  // The independent check samples every micrometre: one sample lies within 1 um left of the
  // peak, on A (slope 0.05), so it reads the peak to 0.05 x 1 um. (The slope bound 2.5 x 0.5 um
  // would allow more than the peak itself.)
  EXPECT_NEAR(relax::fine_wall_violation_mm(wire, wall), past_mm, 0.05 * 1e-3);
  EXPECT_LE(relax::fine_wall_violation_mm(wire, wall), past_mm + 1e-12);
  EXPECT_THROW(relax::fine_wall_violation_mm(wire, wall, 0.0), InvalidInputError);
}
