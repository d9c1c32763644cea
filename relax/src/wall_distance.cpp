// WallDistance implementations: callable, triangle mesh (closest point), centerline tube.

#include <gwsim/relax/relax.h>

#include <gwsim/core/error.h>
#include <gwsim/geometry/queries.h>

#include <Eigen/Geometry>

#include <cmath>

namespace gwsim::relax {

Eigen::Matrix3d WallDistance::hessian(const Eigen::Vector3d& p) const {
  constexpr double h = 1e-4;
  Eigen::Matrix3d H;
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3d q = p, gp, gm;
    q(a) += h;
    evaluate(q, &gp);
    q(a) = p(a) - h;
    evaluate(q, &gm);
    H.col(a) = (gp - gm) / (2 * h);
  }
  return 0.5 * (H + H.transpose());
}

CallableWallDistance CallableWallDistance::from_value(Value value, double gradient_step_mm) {
  if (!value) throw InvalidInputError("wall distance", "empty callable");
  if (!(std::isfinite(gradient_step_mm) && gradient_step_mm > 0))
    throw InvalidInputError("gradient_step_mm", "must be > 0");
  CallableWallDistance w;
  w.value_ = std::move(value);
  w.step_mm_ = gradient_step_mm;
  return w;
}

CallableWallDistance CallableWallDistance::from_value_and_gradient(ValueAndGradient function) {
  if (!function) throw InvalidInputError("wall distance", "empty callable");
  CallableWallDistance w;
  w.value_and_gradient_ = std::move(function);
  return w;
}

double CallableWallDistance::evaluate(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  if (value_and_gradient_) return value_and_gradient_(p, gradient);
  const double v = value_(p);
  if (gradient) {
    for (int a = 0; a < 3; ++a) {
      Eigen::Vector3d q = p;
      q(a) += step_mm_;
      const double plus = value_(q);
      q(a) = p(a) - step_mm_;
      (*gradient)(a) = (plus - value_(q)) / (2 * step_mm_);
    }
  }
  return v;
}

// ---------------------------------------------------------------------------------------------
struct MeshWallDistance::Impl {
  geometry::SurfaceDistance surface;
  std::vector<Eigen::Vector3d> face_normals;  // unit, pointing out of the lumen
  MeshSign sign;
  Impl(const TriangleMesh& mesh, MeshSign s) : surface(mesh), sign(s) {
    face_normals.resize(mesh.faces.size());
    double volume6 = 0;  // signed volume: > 0 when the faces wind outward
    for (std::size_t i = 0; i < mesh.faces.size(); ++i) {
      const auto& f = mesh.faces[i];
      const Eigen::Vector3d& a = mesh.vertices[f[0]];
      const Eigen::Vector3d& b = mesh.vertices[f[1]];
      const Eigen::Vector3d& c = mesh.vertices[f[2]];
      const Eigen::Vector3d n = (b - a).cross(c - a);
      face_normals[i] = n.norm() > 0 ? Eigen::Vector3d(n.normalized()) : Eigen::Vector3d::Zero();
      volume6 += a.dot(b.cross(c));
    }
    if (volume6 < 0)
      for (auto& n : face_normals) n = -n;
  }
};

MeshWallDistance::MeshWallDistance(const TriangleMesh& mesh, MeshSign sign)
    : impl_(std::make_unique<Impl>(mesh, sign)) {}
MeshWallDistance::~MeshWallDistance() = default;
MeshWallDistance::MeshWallDistance(MeshWallDistance&&) noexcept = default;
MeshWallDistance& MeshWallDistance::operator=(MeshWallDistance&&) noexcept = default;

double MeshWallDistance::evaluate(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  const geometry::SurfaceDistance::Closest c = impl_->surface.closest(p);
  const Eigen::Vector3d diff = p - c.point_mm;
  const double dist = diff.norm();
  const Eigen::Vector3d& n = impl_->face_normals[static_cast<std::size_t>(c.face)];
  double sign;
  if (impl_->sign == MeshSign::InsideTest) sign = impl_->surface.inside(p) ? -1.0 : 1.0;
  else sign = diff.dot(n) < 0 ? -1.0 : 1.0;
  if (gradient) *gradient = dist > 1e-12 ? Eigen::Vector3d(sign * diff / dist) : n;
  return sign * dist;
}

// ---------------------------------------------------------------------------------------------
struct CenterlineWallDistance::Impl {
  geometry::CenterlineIndex index;
  explicit Impl(const Centerline& c) : index(c) {}
};

CenterlineWallDistance::CenterlineWallDistance(const Centerline& centerline) {
  if (centerline.branches.empty()) throw InvalidInputError("centerline", "has no branches");
  for (const auto& node : centerline.nodes)
    if (!(std::isfinite(node.radius_mm) && node.radius_mm > 0))
      throw InvalidInputError("centerline", "every node needs a radius > 0");
  impl_ = std::make_unique<Impl>(centerline);
}
CenterlineWallDistance::~CenterlineWallDistance() = default;
CenterlineWallDistance::CenterlineWallDistance(CenterlineWallDistance&&) noexcept = default;
CenterlineWallDistance& CenterlineWallDistance::operator=(CenterlineWallDistance&&) noexcept = default;

double CenterlineWallDistance::evaluate(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  const CenterlinePoint c = impl_->index.nearest(p);
  const Eigen::Vector3d diff = p - c.position_mm;
  const double dist = diff.norm();
  if (gradient) *gradient = dist > 1e-12 ? Eigen::Vector3d(diff / dist) : Eigen::Vector3d::Zero();
  return dist - c.radius_mm;
}

}  // namespace gwsim::relax
