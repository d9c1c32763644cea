#include <gwsim/relax/relax.h>

#include <gwsim/core/error.h>
#include <gwsim/navigation/wire.h>
#include <gwsim/segmentation/phantom.h>

#include "relax_fixtures.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

using namespace gwsim;
using Eigen::Vector3d;

namespace {

navigation::WireProperties torus_props(int segments) {
  navigation::WireProperties p;
  p.segment_length_mm = 1.0;
  p.radius_mm = 0.4;
  p.theta_max_rad = 0.35;
  p.stiffness = 10.0;
  p.segment_count = segments;
  p.home_springs.home_spring_stiffness = 1.0;
  p.home_springs.tolerance_mm = 1e-7;
  p.home_springs.max_iterations = 500;
  return p;
}

}  // namespace

TEST(Relax, TorusSettlesOnOuterWall) {
  const double R = 30, rho = 3, r = 0.4;
  // Inserted tangent to the outer wall, 0.1 mm short of the contact radius R + rho - r, then laid
  // along the centreline: the relaxed wire must move out and hug the outer wall.
  const auto props = torus_props(80);
  const auto wire = relax::fixtures::wire_along(
      props, relax::fixtures::torus_path(R, [](double s) { return s < 5 ? 2.5 * (1 - s / 5) : 0.0; }));
  const auto wall = relax::fixtures::torus_wall(R, rho);
  const relax::RelaxResult res = relax::relax(wire, wall);
  std::printf("status %s it %d fact %d E %.6g -> %.6g time %.3f ms viol %.3g step %.3g\n",
              relax::to_string(res.status).c_str(), res.iterations, res.factorizations, res.energy_before_nmm,
              res.energy_after_nmm, res.time_ms, res.max_wall_violation_mm, res.last_step_mm);
  EXPECT_EQ(res.status, relax::RelaxStatus::Converged);
  const double expected = 1.0 / (R + rho - r);
  for (int i = 0; i <= 80; i += 5) std::printf("%d:%.4f ", i, std::hypot(res.wire.joint_positions_mm[i].x(), res.wire.joint_positions_mm[i].y()));
  std::printf("\n");
  for (int i = 20; i < 60; ++i) {
    const Vector3d a = res.wire.joint_positions_mm[i] - res.wire.joint_positions_mm[i - 1];
    const Vector3d b = res.wire.joint_positions_mm[i + 1] - res.wire.joint_positions_mm[i];
    const double theta = std::atan2(a.cross(b).norm(), a.dot(b));
    EXPECT_NEAR(theta / props.segment_length_mm, expected, 0.02 * expected) << "joint " << i;
  }
}
