#include <gwsim/navigation/wire.h>

#include <gwsim/core/error.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace gwsim::navigation {

namespace {

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

void require(bool ok, const std::string& field, const std::string& reason) {
  if (!ok) throw InvalidInputError(field, reason);
}

Eigen::Vector3d default_normal(const Eigen::Vector3d& d) {
  const Eigen::Vector3d a = std::abs(d.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return (a - a.dot(d) * d).normalized();
}

Eigen::Matrix3d joint_rotation(const SegmentFrame& parent, const Eigen::Vector2d& theta) {
  const Eigen::Vector3d omega = theta.x() * parent.col(0) + theta.y() * parent.col(1);
  const double angle = omega.norm();
  if (angle < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix();
}

}  // namespace

void validate(const WireProperties& p) {
  require(std::isfinite(p.segment_length_mm) && p.segment_length_mm > 0, "segment_length_mm", "must be > 0");
  require(std::isfinite(p.radius_mm) && p.radius_mm > 0, "radius_mm", "must be > 0");
  require(p.radius_mm < p.segment_length_mm * 10, "radius_mm", "must be < 10 segment lengths");
  require(std::isfinite(p.theta_max_rad) && p.theta_max_rad > 0 && p.theta_max_rad < std::numbers::pi,
          "theta_max_rad", "must be in (0, pi)");
  require(std::isfinite(p.stiffness) && p.stiffness >= 0, "stiffness", "must be >= 0");
  require(p.segment_count >= 2 && p.segment_count <= 100000, "segment_count", "must be in 2..100000");
  const TipProperties& t = p.tip;
  require(std::isfinite(t.angle_rad) && std::abs(t.angle_rad) <= 2 * std::numbers::pi, "tip.angle_rad",
          "must be finite, |angle| <= 2 pi");
  require(t.segments >= 1 && t.segments < p.segment_count, "tip.segments", "must be in 1..segment_count-1");
  require(std::isfinite(t.curvature_per_mm), "tip.curvature_per_mm", "must be finite");
  require(std::isfinite(t.length_mm) && t.length_mm >= 0, "tip.length_mm", "must be >= 0");
  require(std::abs(t.curvature_per_mm) * p.segment_length_mm < std::numbers::pi, "tip.curvature_per_mm",
          "bend per joint (curvature * l) must be < pi");
  if (t.shape == TipShape::Angled)
    require(std::abs(t.angle_rad) / t.segments < std::numbers::pi, "tip.angle_rad", "bend per joint must be < pi");
  const HomeSpringParameters& h = p.home_springs;
  require(std::isfinite(h.home_spring_stiffness) && h.home_spring_stiffness >= 0, "home_springs.home_spring_stiffness",
          "must be >= 0");
  require(std::isfinite(h.damping) && h.damping >= 0 && h.damping <= 1, "home_springs.damping", "must be in 0..1");
  require(std::isfinite(h.time_step_s) && h.time_step_s > 0, "home_springs.time_step_s", "must be > 0");
  require(h.max_iterations >= 0, "home_springs.max_iterations", "must be >= 0");
  require(std::isfinite(h.tolerance_mm) && h.tolerance_mm >= 0, "home_springs.tolerance_mm", "must be >= 0");
}

Guidewire make_guidewire(const WireProperties& properties, const Eigen::Vector3d& point_mm,
                         const Eigen::Vector3d& direction, double depth_mm, const Eigen::Vector3d& normal) {
  validate(properties);
  require(finite(point_mm), "insertion_point_mm", "must be finite");
  require(finite(direction) && direction.norm() > 1e-12, "insertion_direction", "must be a finite nonzero vector");
  require(finite(normal), "insertion_normal", "must be finite");
  require(std::isfinite(depth_mm) && depth_mm >= 0 && depth_mm <= wire_length_mm(properties), "insertion_depth_mm",
          "must be in 0..segment_count*segment_length_mm");
  Guidewire w;
  w.properties = properties;
  w.insertion_point_mm = point_mm;
  w.insertion_direction = direction.normalized();
  Eigen::Vector3d n = normal - normal.dot(w.insertion_direction) * w.insertion_direction;
  w.insertion_normal = n.norm() > 1e-9 ? Eigen::Vector3d(n.normalized()) : default_normal(w.insertion_direction);
  w.insertion_depth_mm = depth_mm;
  w.joint_angles_rad.assign(properties.segment_count, Eigen::Vector2d::Zero());
  const int f = first_free_joint(w);
  for (int i = std::max(f, 1); i < properties.segment_count; ++i) w.joint_angles_rad[i] = rest_angle(w, i);
  update_positions(w);
  return w;
}

std::vector<Eigen::Vector3d> forward_kinematics(const Guidewire& w, std::vector<SegmentFrame>* frames) {
  const int n = w.segment_count();
  const double l = w.properties.segment_length_mm;
  std::vector<Eigen::Vector3d> p(n + 1);
  if (frames) frames->resize(n);
  SegmentFrame f;
  f.col(2) = w.insertion_direction;
  f.col(0) = w.insertion_normal;
  f.col(1) = w.insertion_direction.cross(w.insertion_normal);
  p[0] = w.insertion_point_mm - (n * l - w.insertion_depth_mm) * w.insertion_direction;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d& th = w.joint_angles_rad[i];
    if (th.x() != 0.0 || th.y() != 0.0) f = joint_rotation(f, th) * f;
    if (frames) (*frames)[i] = f;
    p[i + 1] = p[i] + l * f.col(2);
  }
  return p;
}

void update_positions(Guidewire& w) { w.joint_positions_mm = forward_kinematics(w); }

std::vector<Eigen::Vector2d> angles_from_positions(const Guidewire& w, const std::vector<Eigen::Vector3d>& pos) {
  const int n = w.segment_count();
  require(static_cast<int>(pos.size()) == n + 1, "joint_positions_mm", "expected segment_count+1 points");
  std::vector<Eigen::Vector2d> out(n);
  SegmentFrame f;
  f.col(2) = w.insertion_direction;
  f.col(0) = w.insertion_normal;
  f.col(1) = w.insertion_direction.cross(w.insertion_normal);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d d = pos[i + 1] - pos[i];
    require(d.allFinite() && d.norm() > 1e-12, "joint_positions_mm", "coincident or non-finite points");
    const Eigen::Vector3d t = d.normalized();
    const Eigen::Vector3d axis = f.col(2).cross(t);
    const double s = axis.norm();
    const double angle = std::atan2(s, f.col(2).dot(t));
    if (s < 1e-15) {
      out[i].setZero();
      continue;
    }
    const Eigen::Vector3d omega = axis * (angle / s);
    out[i] = {omega.dot(f.col(0)), omega.dot(f.col(1))};
    f = joint_rotation(f, out[i]) * f;
  }
  return out;
}

double joint_arclength_mm(const Guidewire& w, int joint) {
  const double l = w.properties.segment_length_mm;
  return joint * l - (w.segment_count() * l - w.insertion_depth_mm);
}

namespace {
// Smallest joint index 0..N with arclength > 0 past P0, N+1 when none. A joint exactly at P0
// (up to rounding) counts as held in the sheath.
int first_joint_past(const Guidewire& w) {
  const int n = w.segment_count();
  const double l = w.properties.segment_length_mm;
  const double behind = n * l - w.insertion_depth_mm;
  int i = static_cast<int>(std::floor(behind / l)) + 1;
  i = std::clamp(i, 0, n + 1);
  while (i > 0 && (i - 1) * l > behind + 1e-9) --i;
  while (i <= n && i * l <= behind + 1e-9) ++i;
  return i;
}
}  // namespace

int first_free_joint(const Guidewire& w) { return std::min(first_joint_past(w), w.segment_count()); }

int first_inside_segment(const Guidewire& w) {
  const int f = first_joint_past(w);
  return f > w.segment_count() ? w.segment_count() : std::max(f - 1, 0);
}

double rest_bend_rad(const WireProperties& p, int joint) {
  const int from_tip = p.segment_count - joint;  // 1 for the last joint
  if (joint <= 0 || from_tip < 1) return 0.0;
  switch (p.tip.shape) {
    case TipShape::Straight: return 0.0;
    case TipShape::Angled: return from_tip <= p.tip.segments ? p.tip.angle_rad / p.tip.segments : 0.0;
    case TipShape::JShaped: {
      const int joints = static_cast<int>(std::lround(p.tip.length_mm / p.segment_length_mm));
      return from_tip <= joints ? p.tip.curvature_per_mm * p.segment_length_mm : 0.0;
    }
  }
  return 0.0;
}

Eigen::Vector2d rest_angle(const Guidewire& w, int joint) {
  const double b = rest_bend_rad(w.properties, joint);
  if (b == 0.0) return Eigen::Vector2d::Zero();
  // Twist 0: rotation vector b*e2 swings the tip toward +e1. Twist phi rotates it about t.
  return {-b * std::sin(w.twist_rad), b * std::cos(w.twist_rad)};
}

double twist_toward(const Guidewire& w, const Eigen::Vector3d& target) {
  if (!target.allFinite()) throw InvalidInputError("target_direction", "must be finite");
  const int n = w.segment_count();
  int first = -1;
  for (int j = 1; j < n && first < 0; ++j)
    if (rest_bend_rad(w.properties, j) != 0.0) first = j;
  if (first < 0) return 0.0;
  std::vector<SegmentFrame> frames;
  forward_kinematics(w, &frames);
  const SegmentFrame& f = frames[first - 1];
  // At twist phi the rest rotation vector b(-sin phi e1 + cos phi e2) swings t toward
  // cos phi e1 + sin phi e2 (see rest_angle).
  const double x = target.dot(f.col(0)), y = target.dot(f.col(1));
  if (std::hypot(x, y) < 1e-12 * std::max(1.0, target.norm())) return 0.0;
  double d = std::atan2(y, x) - w.twist_rad;
  d = std::remainder(d, 2 * std::numbers::pi);
  if (d <= -std::numbers::pi) d += 2 * std::numbers::pi;
  return d;
}

std::vector<double> joint_energies(const Guidewire& w) {
  std::vector<double> e(w.segment_count(), 0.0);
  for (int i = 1; i < w.segment_count(); ++i)
    e[i] = 0.5 * w.properties.stiffness * (w.joint_angles_rad[i] - rest_angle(w, i)).squaredNorm();
  return e;
}

double bending_energy(const Guidewire& w) {
  double s = 0;
  for (double e : joint_energies(w)) s += e;
  return s;
}

double max_free_joint_deviation(const Guidewire& w) {
  double m = 0;
  for (int i = std::max(first_free_joint(w), 1); i < w.segment_count(); ++i)
    m = std::max(m, (w.joint_angles_rad[i] - rest_angle(w, i)).norm());
  return m;
}

}  // namespace gwsim::navigation
