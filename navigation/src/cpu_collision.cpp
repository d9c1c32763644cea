// CPU exact collision: cylinder (flat caps) vs triangles through an AABB tree (paper section 1.3
// done exactly on the CPU; the GL backend is the paper's conservative method).
#include "cpu_collision.h"

#include <gwsim/core/error.h>
#include <gwsim/core/mesh.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace gwsim::navigation::detail {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kLeaf = 4;  // triangles per BVH leaf

float down(double v) {
  float f = static_cast<float>(v);
  return static_cast<double>(f) > v ? std::nextafter(f, -std::numeric_limits<float>::infinity()) : f;
}
float up(double v) {
  float f = static_cast<float>(v);
  return static_cast<double>(f) < v ? std::nextafter(f, std::numeric_limits<float>::infinity()) : f;
}

// 2-D distance from the origin to segment pq.
inline double origin_segment_distance2(double px, double py, double qx, double qy) {
  const double dx = qx - px, dy = qy - py;
  const double dd = dx * dx + dy * dy;
  double t = dd > 0 ? -(px * dx + py * dy) / dd : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  const double x = px + t * dx, y = py + t * dy;
  return x * x + y * y;
}

// Minimal bounding sphere of a triangle.
void triangle_sphere(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c, double* out) {
  const Eigen::Vector3d ab = b - a, ac = c - a, bc = c - b;
  Eigen::Vector3d center;
  // An obtuse or right (or degenerate) triangle: the longest edge's midpoint.
  const double dab = ab.squaredNorm(), dac = ac.squaredNorm(), dbc = bc.squaredNorm();
  const Eigen::Vector3d n = ab.cross(ac);
  const double n2 = n.squaredNorm();
  if (dab >= dac + dbc) center = 0.5 * (a + b);
  else if (dac >= dab + dbc) center = 0.5 * (a + c);
  else if (dbc >= dab + dac) center = 0.5 * (b + c);
  else if (n2 <= 1e-30 * std::max({dab, dac, dbc}) * std::max({dab, dac, dbc})) {
    center = dab >= dac && dab >= dbc ? 0.5 * (a + b) : dac >= dbc ? 0.5 * (a + c) : 0.5 * (b + c);
  } else {
    center = a + (dac * n.cross(ab) + dab * ac.cross(n)) / (2.0 * n2);
  }
  double r = std::max({(a - center).norm(), (b - center).norm(), (c - center).norm()});
  r = r * (1 + 1e-12) + 1e-12;
  out[0] = center.x();
  out[1] = center.y();
  out[2] = center.z();
  out[3] = r;
}

}  // namespace

CylinderQuery CylinderQuery::make(const SegmentVolume& seg) {
  CylinderQuery q;
  q.s = seg.start_mm;
  q.e = seg.end_mm;
  const Eigen::Vector3d d = q.e - q.s;
  q.len = d.norm();
  q.r = seg.radius_mm;
  if (!d.allFinite() || !q.s.allFinite() || !(q.len > 1e-12))
    throw InvalidInputError("segment", "zero-length or non-finite segment");
  if (!(q.r > 0) || !std::isfinite(q.r)) throw InvalidInputError("segment.radius_mm", "must be > 0");
  q.u = d / q.len;
  const Eigen::Vector3d a = std::abs(q.u.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  q.w1 = (a - a.dot(q.u) * q.u).normalized();
  q.w2 = q.u.cross(q.w1);
  q.ball = seg.rounded_end;
  for (int k = 0; k < 3; ++k) {
    // Cap disks extend r*sqrt(1-u_k^2) along axis k beyond the end points.
    const double ext = q.r * std::sqrt(std::max(0.0, 1.0 - q.u[k] * q.u[k]));
    q.lo[k] = down(std::min({q.s[k] - ext, q.e[k] - (q.ball ? q.r : ext)}));
    q.hi[k] = up(std::max({q.s[k] + ext, q.e[k] + (q.ball ? q.r : ext)}));
  }
  return q;
}

double axis_distance(const CylinderQuery& q, const double* tri) {
  // Each vertex as (height along axis, x, y in the _|_ plane), relative to the start.
  double h[3], x[3], y[3];
  for (int k = 0; k < 3; ++k) {
    const double vx = tri[3 * k] - q.s.x(), vy = tri[3 * k + 1] - q.s.y(), vz = tri[3 * k + 2] - q.s.z();
    h[k] = vx * q.u.x() + vy * q.u.y() + vz * q.u.z();
  }
  if ((h[0] < 0 && h[1] < 0 && h[2] < 0) || (h[0] > q.len && h[1] > q.len && h[2] > q.len)) return kInf;
  for (int k = 0; k < 3; ++k) {
    const double vx = tri[3 * k] - q.s.x(), vy = tri[3 * k + 1] - q.s.y(), vz = tri[3 * k + 2] - q.s.z();
    x[k] = vx * q.w1.x() + vy * q.w1.y() + vz * q.w1.z();
    y[k] = vx * q.w2.x() + vy * q.w2.y() + vz * q.w2.z();
  }
  // Clip the triangle to the slab 0 <= h <= len (Sutherland-Hodgman; interpolation is linear so
  // it commutes with the projection).
  double ph[8], px[8], py[8];
  int n = 3;
  for (int k = 0; k < 3; ++k) ph[k] = h[k], px[k] = x[k], py[k] = y[k];
  const bool need_clip = std::min({h[0], h[1], h[2]}) < 0 || std::max({h[0], h[1], h[2]}) > q.len;
  if (need_clip) {
    for (int plane = 0; plane < 2; ++plane) {
      double oh[8], ox[8], oy[8];
      int m = 0;
      for (int i = 0; i < n; ++i) {
        const int j = (i + 1) % n;
        // Signed inside-ness: >= 0 keeps.
        const double di = plane == 0 ? ph[i] : q.len - ph[i];
        const double dj = plane == 0 ? ph[j] : q.len - ph[j];
        if (di >= 0) oh[m] = ph[i], ox[m] = px[i], oy[m] = py[i], ++m;
        if ((di >= 0) != (dj >= 0)) {
          const double t = di / (di - dj);
          oh[m] = ph[i] + t * (ph[j] - ph[i]);
          ox[m] = px[i] + t * (px[j] - px[i]);
          oy[m] = py[i] + t * (py[j] - py[i]);
          ++m;
        }
      }
      n = m;
      if (n == 0) return kInf;
      for (int i = 0; i < n; ++i) ph[i] = oh[i], px[i] = ox[i], py[i] = oy[i];
    }
  }
  // Origin inside the (convex, possibly degenerate) projected polygon -> the axis pierces it.
  double area2 = 0, scale = 0;
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    area2 += px[i] * py[j] - px[j] * py[i];
    scale = std::max({scale, std::abs(px[i]), std::abs(py[i])});
  }
  if (n >= 3 && std::abs(area2) > 1e-14 * scale * scale) {
    bool pos = true, neg = true;
    for (int i = 0; i < n; ++i) {
      const int j = (i + 1) % n;
      // cross(q_j - q_i, origin - q_i)
      const double c = (px[j] - px[i]) * (-py[i]) - (py[j] - py[i]) * (-px[i]);
      pos = pos && c >= 0;
      neg = neg && c <= 0;
    }
    if (pos || neg) return 0.0;
  }
  double best = kInf;
  if (n == 1) return std::sqrt(px[0] * px[0] + py[0] * py[0]);
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    best = std::min(best, origin_segment_distance2(px[i], py[i], px[j], py[j]));
  }
  return std::sqrt(best);
}

bool volume_hits(const CylinderQuery& q, const double* tri) {
  if (axis_distance(q, tri) < q.r) return true;
  if (!q.ball) return false;
  const Eigen::Vector3d a(tri[0], tri[1], tri[2]), b(tri[3], tri[4], tri[5]), c(tri[6], tri[7], tri[8]);
  return (closest_point_on_triangle(q.e, a, b, c) - q.e).squaredNorm() < q.r * q.r;
}

TriangleBvh::TriangleBvh(const TriangleMesh& mesh) {
  const std::size_t nf = mesh.faces.size();
  if (nf == 0) throw InvalidInputError("mesh", "no triangles");
  if (nf > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max() / 2))
    throw InvalidInputError("mesh", "too many triangles");
  for (const auto& v : mesh.vertices)
    if (!v.allFinite()) throw InvalidInputError("mesh", "non-finite vertex");
  std::vector<Eigen::Vector3d> centroid(nf);
  std::vector<std::array<Eigen::Vector3d, 3>> tv(nf);
  for (std::size_t f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      const auto idx = mesh.faces[f][k];
      if (idx < 0 || static_cast<std::size_t>(idx) >= mesh.vertices.size())
        throw InvalidInputError("mesh", "face " + std::to_string(f) + " has an out-of-range vertex index");
      tv[f][k] = mesh.vertices[idx];
    }
    centroid[f] = (tv[f][0] + tv[f][1] + tv[f][2]) / 3.0;
  }
  std::vector<std::int32_t> order(nf);
  std::iota(order.begin(), order.end(), 0);
  // Recursive median split on the longest centroid axis: depth O(log n), depth-first layout
  // (left child right after its parent).
  struct Builder {
    TriangleBvh& self;
    std::vector<std::int32_t>& order;
    const std::vector<Eigen::Vector3d>& centroid;
    const std::vector<std::array<Eigen::Vector3d, 3>>& tv;
    void build(std::int32_t begin, std::int32_t end) {
      const std::int32_t me = static_cast<std::int32_t>(self.nodes_.size());
      self.nodes_.push_back({});
      Eigen::Vector3d lo = Eigen::Vector3d::Constant(kInf), hi = -lo, clo = lo, chi = -lo;
      for (std::int32_t i = begin; i < end; ++i) {
        for (const auto& v : tv[order[i]]) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
        clo = clo.cwiseMin(centroid[order[i]]);
        chi = chi.cwiseMax(centroid[order[i]]);
      }
      for (int k = 0; k < 3; ++k) self.nodes_[me].lo[k] = down(lo[k]), self.nodes_[me].hi[k] = up(hi[k]);
      const std::int32_t count = end - begin;
      int axis = 0;
      (chi - clo).maxCoeff(&axis);
      if (count <= kLeaf || !(chi[axis] - clo[axis] > 0)) {
        self.nodes_[me].right_or_first = begin;
        self.nodes_[me].count = count;
        return;
      }
      const std::int32_t mid = begin + count / 2;
      std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                       [&](std::int32_t a, std::int32_t b) { return centroid[a][axis] < centroid[b][axis]; });
      build(begin, mid);
      const std::int32_t right = static_cast<std::int32_t>(self.nodes_.size());
      build(mid, end);
      self.nodes_[me].right_or_first = right;
      self.nodes_[me].count = 0;
    }
  };
  nodes_.reserve(nf);
  Builder{*this, order, centroid, tv}.build(0, static_cast<std::int32_t>(nf));
  tri_.resize(9 * nf);
  sphere_.resize(4 * nf);
  for (std::size_t i = 0; i < nf; ++i) {
    const auto& t = tv[order[i]];
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 3; ++c) tri_[9 * i + 3 * k + c] = t[k][c];
    triangle_sphere(t[0], t[1], t[2], &sphere_[4 * i]);
  }
}

inline bool TriangleBvh::triangle_hits(const CylinderQuery& q, std::int32_t t) const {
  // Paper's prefilter: the triangle's bounding sphere must come within r of the segment.
  const double* sp = &sphere_[4 * static_cast<std::size_t>(t)];
  const double cx = sp[0] - q.s.x(), cy = sp[1] - q.s.y(), cz = sp[2] - q.s.z();
  double h = cx * q.u.x() + cy * q.u.y() + cz * q.u.z();
  h = std::clamp(h, 0.0, q.len);
  const double dx = cx - h * q.u.x(), dy = cy - h * q.u.y(), dz = cz - h * q.u.z();
  const double rr = q.r + sp[3];
  if (dx * dx + dy * dy + dz * dz > rr * rr) return false;
  return volume_hits(q, &tri_[9 * static_cast<std::size_t>(t)]);
}

bool TriangleBvh::leaf_hits(const CylinderQuery& q, std::int32_t first, std::int32_t count) const {
  for (std::int32_t t = first; t < first + count; ++t)
    if (triangle_hits(q, t)) return true;
  return false;
}

bool TriangleBvh::collides(const CylinderQuery& q) const {
  std::int32_t stack[128];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const Node& n = nodes_[stack[--sp]];
    if (n.lo[0] > q.hi[0] || n.hi[0] < q.lo[0] || n.lo[1] > q.hi[1] || n.hi[1] < q.lo[1] || n.lo[2] > q.hi[2] ||
        n.hi[2] < q.lo[2])
      continue;
    if (n.count > 0) {
      if (leaf_hits(q, n.right_or_first, n.count)) return true;
      continue;
    }
    const std::int32_t self = static_cast<std::int32_t>(&n - nodes_.data());
    stack[sp++] = n.right_or_first;
    stack[sp++] = self + 1;
  }
  return false;
}

void TriangleBvh::gather_ball(const Eigen::Vector3d& c, double radius, std::vector<std::int32_t>& out) const {
  out.clear();
  std::int32_t stack[128];
  int sp = 0;
  stack[sp++] = 0;
  const double r2 = radius * radius;
  while (sp > 0) {
    const std::int32_t idx = stack[--sp];
    const Node& n = nodes_[idx];
    double d2 = 0;
    for (int k = 0; k < 3; ++k) {
      const double v = c[k] < n.lo[k] ? n.lo[k] - c[k] : c[k] > n.hi[k] ? c[k] - n.hi[k] : 0.0;
      d2 += v * v;
    }
    if (d2 > r2) continue;
    if (n.count > 0) {
      for (std::int32_t t = n.right_or_first; t < n.right_or_first + n.count; ++t) {
        const double* s = &sphere_[4 * static_cast<std::size_t>(t)];
        const double dx = s[0] - c.x(), dy = s[1] - c.y(), dz = s[2] - c.z();
        const double rr = radius + s[3];
        if (dx * dx + dy * dy + dz * dz <= rr * rr) out.push_back(t);
      }
      continue;
    }
    stack[sp++] = n.right_or_first;
    stack[sp++] = idx + 1;
  }
}

bool TriangleBvh::collides_subset(const CylinderQuery& q, const std::vector<std::int32_t>& subset) const {
  for (std::int32_t t : subset)
    if (triangle_hits(q, t)) return true;
  return false;
}

}  // namespace gwsim::navigation::detail

namespace gwsim::navigation {

double cylinder_axis_triangle_distance_mm(const Eigen::Vector3d& start, const Eigen::Vector3d& end,
                                          const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c) {
  if (!((end - start).norm() > 1e-12)) return std::numeric_limits<double>::infinity();
  const auto q = detail::CylinderQuery::make({start, end, 1.0});
  const double tri[9] = {a.x(), a.y(), a.z(), b.x(), b.y(), b.z(), c.x(), c.y(), c.z()};
  return detail::axis_distance(q, tri);
}

bool collides_brute_force(const TriangleMesh& mesh, const SegmentVolume& segment) {
  const auto q = detail::CylinderQuery::make(segment);
  for (const auto& f : mesh.faces) {
    const auto& a = mesh.vertices.at(f[0]);
    const auto& b = mesh.vertices.at(f[1]);
    const auto& c = mesh.vertices.at(f[2]);
    const double tri[9] = {a.x(), a.y(), a.z(), b.x(), b.y(), b.z(), c.x(), c.y(), c.z()};
    if (detail::volume_hits(q, tri)) return true;
  }
  return false;
}

}  // namespace gwsim::navigation
