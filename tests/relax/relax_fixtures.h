#pragma once
// Shared fixtures of the relax tests and bench: analytic torus wall, wires laid along a path or
// a centerline route.

#include <gwsim/core/centerline.h>
#include <gwsim/navigation/wire.h>
#include <gwsim/relax/relax.h>
#include <gwsim/selection/route.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

namespace gwsim::relax::fixtures {

/// Full torus around the z axis: core circle radius R in the xy-plane, lumen radius rho.
/// Signed distance |q - core(q)| - rho with its exact gradient.
inline double torus_distance(double R, double rho, const Eigen::Vector3d& p, Eigen::Vector3d* g) {
  const double s = std::hypot(p.x(), p.y());
  const double a = s - R;
  const double d = std::hypot(a, p.z());
  if (g) {
    if (d < 1e-15 || s < 1e-15) g->setZero();
    else *g = Eigen::Vector3d(a / d * p.x() / s, a / d * p.y() / s, p.z() / d);
  }
  return d - rho;
}

inline CallableWallDistance torus_wall(double R, double rho) {
  return CallableWallDistance::from_value_and_gradient(
      [R, rho](const Eigen::Vector3d& p, Eigen::Vector3d* g) { return torus_distance(R, rho, p, g); });
}

/// A wire of `props` whose segment 0 starts at path(0) along path's start tangent (depth = whole
/// wire, so only segment 0 is held), each later joint aimed at path(arclength): lengths exact.
inline navigation::Guidewire wire_along(const navigation::WireProperties& props,
                                        const std::function<Eigen::Vector3d(double)>& path) {
  const double l = props.segment_length_mm;
  const Eigen::Vector3d p0 = path(0.0);
  const Eigen::Vector3d d0 = (path(1e-4) - p0).normalized();
  navigation::Guidewire w = navigation::make_guidewire(props, p0, d0, navigation::wire_length_mm(props));
  std::vector<Eigen::Vector3d> pos(props.segment_count + 1);
  pos[0] = p0;
  pos[1] = p0 + l * d0;
  for (int i = 1; i < props.segment_count; ++i) pos[i + 1] = pos[i] + l * (path((i + 1) * l) - pos[i]).normalized();
  w.joint_angles_rad = navigation::angles_from_positions(w, pos);
  w.joint_angles_rad[0].setZero();
  navigation::update_positions(w);
  return w;
}

/// Circle of radius R in the xy-plane from angle 0, arclength s, pushed `offset(s)` outward.
inline std::function<Eigen::Vector3d(double)> torus_path(double R, std::function<double(double)> offset) {
  return [R, offset](double s) {
    const double phi = s / R;
    return Eigen::Vector3d((R + offset(s)) * std::cos(phi), (R + offset(s)) * std::sin(phi), 0.0);
  };
}

/// The wire of the relaxation tests and bench: l = 1 mm, r = 0.4 mm, theta_max 0.35 rad, k = 10,
/// home springs of stiffness 1, with the solver's step tolerance and iteration cap given.
inline navigation::WireProperties test_wire(int segments, double tolerance_mm, int max_iterations) {
  navigation::WireProperties p;
  p.segment_length_mm = 1.0;
  p.radius_mm = 0.4;
  p.theta_max_rad = 0.35;
  p.stiffness = 10.0;
  p.segment_count = segments;
  p.home_springs.home_spring_stiffness = 1.0;
  p.home_springs.tolerance_mm = tolerance_mm;
  p.home_springs.max_iterations = max_iterations;
  return p;
}

/// The longest route from the free end of the widest branch (as gwsim reproduce picks its entry),
/// as a polyline of centerline nodes.
inline std::vector<Eigen::Vector3d> longest_route(const Centerline& cl) {
  return selection::plan_route(cl, selection::widest_end_node(cl), selection::Target{}).points;
}

/// A wire of `segments` laid along the polyline `route` (0.9 of its length), EI = 10 N*mm^2.
inline navigation::Guidewire wire_on_route(const std::vector<Eigen::Vector3d>& route, int segments) {
  std::vector<double> s(route.size(), 0.0);
  for (std::size_t i = 1; i < route.size(); ++i) s[i] = s[i - 1] + (route[i] - route[i - 1]).norm();
  navigation::WireProperties p = test_wire(segments, 1e-6, 1000);
  p.segment_length_mm = 0.9 * s.back() / segments;
  p.stiffness = 10.0 / p.segment_length_mm;
  auto at = [route, s](double arc) {
    const auto it = std::upper_bound(s.begin(), s.end(), arc);
    const std::size_t i = std::clamp<std::size_t>(static_cast<std::size_t>(it - s.begin()), 1, s.size() - 1);
    const double u = std::clamp((arc - s[i - 1]) / std::max(s[i] - s[i - 1], 1e-12), 0.0, 1.0);
    return Eigen::Vector3d((1 - u) * route[i - 1] + u * route[i]);
  };
  return wire_along(p, at);
}

}  // namespace gwsim::relax::fixtures
