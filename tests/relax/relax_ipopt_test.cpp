// gwsim's relaxation against an independent IPOPT solve of the same problem.

#include <gwsim/relax/relax.h>

#include <gwsim/segmentation/phantom.h>

#include "ipopt_reference.h"
#include "relax_fixtures.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

using namespace gwsim;
using Eigen::Vector3d;

namespace {

navigation::WireProperties props(int segments) { return relax::fixtures::test_wire(segments, 1e-6, 500); }

void compare(const navigation::Guidewire& wire, const relax::WallDistance& wall, const char* name) {
  const relax::RelaxResult g = relax::relax(wire, wall);
  const auto ip = relax::ipopt_reference::solve(wire, wall);
  std::printf("%s: gwsim %s E=%.8g (%.2f ms, %d it) | IPOPT status %d E=%.8g (%.2f ms, %d it) | E0=%.6g\n", name,
              relax::to_string(g.status).c_str(), g.energy_after_nmm, g.time_ms, g.iterations, ip.status,
              ip.energy_nmm, ip.time_ms, ip.iterations, g.energy_before_nmm);
  ASSERT_TRUE(ip.solved) << "IPOPT status " << ip.status;
  EXPECT_NE(g.status, relax::RelaxStatus::LineSearchFailed);
  EXPECT_LE(std::abs(g.energy_after_nmm - ip.energy_nmm), 0.005 * ip.energy_nmm);
  EXPECT_LE(relax::max_wall_violation_mm(ip.wire, wall, 20), 1e-4) << "IPOPT result leaves the lumen";
  EXPECT_LE(relax::max_wall_violation_mm(g.wire, wall, 20), 1e-5);
}

}  // namespace

TEST(RelaxIpopt, TorusFromCentreline) {
  const double R = 30, rho = 3;
  const auto wire = relax::fixtures::wire_along(props(60), relax::fixtures::torus_path(R, [](double) { return 0.0; }));
  compare(wire, relax::fixtures::torus_wall(R, rho), "torus-60");
}

TEST(RelaxIpopt, TorusWavyStart) {
  const double R = 30, rho = 3;
  const auto wire = relax::fixtures::wire_along(props(60), relax::fixtures::torus_path(R, [](double s) {
    return 1.5 * std::sin(s / 4.0) * std::min(1.0, s / 6);
  }));
  compare(wire, relax::fixtures::torus_wall(R, rho), "torus-wavy-60");
}

TEST(RelaxIpopt, HelixTube) {
  // A 3-D curved tube (helix, radius 12 mm, pitch 25 mm, lumen 2.5 mm) through its centerline.
  segmentation::TubeBranch b;
  const double a = 12, c = 25 / (2 * M_PI);
  auto helix = [&](double t) { return Vector3d(a * std::cos(t), a * std::sin(t), c * t); };
  for (int k = 0; k <= 400; ++k) {
    b.axis_mm.push_back(helix(k * 0.01));
    b.radius_mm.push_back(2.5);
  }
  segmentation::TubeModel tube{{b}};
  const relax::CenterlineWallDistance wall(tube.centerline());
  const double speed = std::hypot(a, c);
  const auto wire = relax::fixtures::wire_along(props(40), [&](double s) { return helix(s / speed); });
  compare(wire, wall, "helix-40");
}

// The bench fixture at 300 segments: dozens of joints slide along the wall of a 3-D curved tube
// whose wall (a tube around a polyline) has a crease at every centerline node on the inner side.
TEST(RelaxIpopt, LongHelix300Converges) {
  // The bench fixture (bench_relax.cpp): helix radius 20 mm, pitch 30 mm, lumen 2.5 mm; the start
  // follows the axis pushed 1 mm outward, so dozens of joints end up on the wall.
  const double a = 20, c = 30 / (2 * M_PI);
  auto helix = [&](double t) { return Vector3d(a * std::cos(t), a * std::sin(t), c * t); };
  const int segments = 300;
  const double speed = std::hypot(a, c);
  segmentation::TubeBranch b;
  for (double t = 0; t <= (segments + 20) / speed; t += 0.01) {
    b.axis_mm.push_back(helix(t));
    b.radius_mm.push_back(2.5);
  }
  segmentation::TubeModel tube{{b}};
  const relax::CenterlineWallDistance wall(tube.centerline());
  auto p = props(segments);
  p.home_springs.max_iterations = 1000;
  const auto wire = relax::fixtures::wire_along(p, [&](double s) {
    const double t = s / speed;
    return Vector3d(helix(t) + std::min(1.0, s / 5.0) * Vector3d(std::cos(t), std::sin(t), 0));
  });
  const relax::RelaxResult g = relax::relax(wire, wall);
  EXPECT_EQ(g.status, relax::RelaxStatus::Converged);
  EXPECT_LE(g.max_length_error, 1e-9);
  EXPECT_LE(relax::max_wall_violation_mm(g.wire, wall, 200), 1e-5) << "crease peaks between samples";
  EXPECT_LE(g.energy_after_nmm, g.energy_before_nmm);
  compare(wire, wall, "helix-300");
}
