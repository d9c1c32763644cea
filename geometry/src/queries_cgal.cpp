// AABB-tree queries: surface distance / closest point / ray hits / inside, nearest centerline
// point, and mesh-to-mesh distances.

#include "gwsim/geometry/queries.h"

#include "geometry_internal.h"

#include <gwsim/core/error.h>

#include <Eigen/Geometry>

#include <CGAL/AABB_segment_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>

#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace gwsim::geometry {
namespace {

// Distances and closest points are constructions: a double kernel is exact enough here and
// much faster than Epick's filtered constructions.
using K = CGAL::Simple_cartesian<double>;
using Point = K::Point_3;
using Triangle = K::Triangle_3;
using Segment = K::Segment_3;
using TriIter = std::vector<Triangle>::const_iterator;
using TriPrimitive = CGAL::AABB_triangle_primitive<K, TriIter>;
using TriTree = CGAL::AABB_tree<CGAL::AABB_traits<K, TriPrimitive>>;
using SegIter = std::vector<Segment>::const_iterator;
using SegPrimitive = CGAL::AABB_segment_primitive<K, SegIter>;
using SegTree = CGAL::AABB_tree<CGAL::AABB_traits<K, SegPrimitive>>;

Point to_cgal(const Eigen::Vector3d& p) { return {p.x(), p.y(), p.z()}; }
Eigen::Vector3d to_eigen(const Point& p) { return {p.x(), p.y(), p.z()}; }

}  // namespace

struct SurfaceDistance::Impl {
  std::vector<Triangle> triangles;
  std::vector<int> face_of;  // triangle -> input face (degenerate faces are skipped)
  TriTree tree;
  bool closed = false;
};

SurfaceDistance::SurfaceDistance(const TriangleMesh& mesh) : impl_(std::make_unique<Impl>()) {
  if (mesh.faces.empty()) throw InvalidInputError("mesh", "no faces to measure distances to");
  detail::validate_mesh(mesh, "mesh");
  impl_->triangles.reserve(mesh.faces.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& t = mesh.faces[f];
    Triangle tri(to_cgal(mesh.vertices[t[0]]), to_cgal(mesh.vertices[t[1]]), to_cgal(mesh.vertices[t[2]]));
    if (tri.is_degenerate()) continue;  // AABB queries need proper triangles
    impl_->triangles.push_back(tri);
    impl_->face_of.push_back(static_cast<int>(f));
  }
  if (impl_->triangles.empty()) throw InvalidInputError("mesh", "every face is degenerate");
  impl_->tree.insert(impl_->triangles.cbegin(), impl_->triangles.cend());
  impl_->tree.build();
  impl_->tree.accelerate_distance_queries();
  impl_->closed = analyze_topology(mesh).watertight();
}

SurfaceDistance::~SurfaceDistance() = default;
SurfaceDistance::SurfaceDistance(SurfaceDistance&&) noexcept = default;
SurfaceDistance& SurfaceDistance::operator=(SurfaceDistance&&) noexcept = default;

double SurfaceDistance::distance_mm(const Eigen::Vector3d& p_mm) const {
  return std::sqrt(impl_->tree.squared_distance(to_cgal(p_mm)));
}

SurfaceDistance::Closest SurfaceDistance::closest(const Eigen::Vector3d& p_mm) const {
  const auto [point, prim] = impl_->tree.closest_point_and_primitive(to_cgal(p_mm));
  Closest c;
  c.point_mm = to_eigen(point);
  c.face = impl_->face_of[static_cast<std::size_t>(prim - impl_->triangles.cbegin())];
  c.distance_mm = (c.point_mm - p_mm).norm();
  return c;
}

bool SurfaceDistance::inside(const Eigen::Vector3d& p_mm) const {
  // Parity of crossings along three fixed, irrational-ish directions; the majority vote
  // absorbs a ray that grazes an edge or vertex (counted twice or not at all).
  static const Eigen::Vector3d dirs[3] = {{0.5773502691896258, 0.5773502691896258, 0.5773502691896258},
                                          {-0.2672612419124244, 0.5345224838248488, 0.8017837257372732},
                                          {0.8164965809277261, -0.4082482904638631, 0.4082482904638631}};
  const Point o = to_cgal(p_mm);
  int votes = 0;
  for (const auto& d : dirs) {
    const K::Ray_3 ray(o, K::Vector_3(d.x(), d.y(), d.z()));
    if (impl_->tree.number_of_intersected_primitives(ray) % 2 == 1) ++votes;
  }
  return votes >= 2;
}

double SurfaceDistance::signed_distance_mm(const Eigen::Vector3d& p_mm) const {
  const double d = distance_mm(p_mm);
  return inside(p_mm) ? -d : d;
}

std::optional<SurfaceDistance::Hit> SurfaceDistance::first_hit(const Eigen::Vector3d& origin_mm,
                                                               const Eigen::Vector3d& direction) const {
  if (!(direction.norm() > 0) || !direction.allFinite() || !origin_mm.allFinite()) return std::nullopt;
  const K::Ray_3 ray(to_cgal(origin_mm), K::Vector_3(direction.x(), direction.y(), direction.z()));
  const auto hit = impl_->tree.first_intersection(ray);
  if (!hit) return std::nullopt;
  const Point* p = boost::get<Point>(&hit->first);
  if (p == nullptr) {  // the ray runs inside a triangle's plane: take the nearer segment end
    const Segment* s = boost::get<Segment>(&hit->first);
    if (s == nullptr) return std::nullopt;
    const Eigen::Vector3d a = to_eigen(s->source()), b = to_eigen(s->target());
    Hit h;
    h.point_mm = (a - origin_mm).norm() < (b - origin_mm).norm() ? a : b;
    h.face = impl_->face_of[static_cast<std::size_t>(hit->second - impl_->triangles.cbegin())];
    h.distance_mm = (h.point_mm - origin_mm).norm();
    return h;
  }
  Hit h;
  h.point_mm = to_eigen(*p);
  h.face = impl_->face_of[static_cast<std::size_t>(hit->second - impl_->triangles.cbegin())];
  h.distance_mm = (h.point_mm - origin_mm).norm();
  return h;
}

bool SurfaceDistance::closed() const { return impl_->closed; }
std::size_t SurfaceDistance::face_count() const { return impl_->triangles.size(); }

// ---------------------------------------------------------------------------------------------

struct CenterlineIndex::Impl {
  Centerline centerline;
  std::vector<Segment> segments;
  std::vector<std::pair<int, int>> segment_of;  // (branch, segment within branch)
  std::vector<std::vector<double>> arclength;   // per branch, at each node
  std::vector<std::pair<int, int>> point_nodes;  // zero-length segments (kept for completeness)
  SegTree tree;
};

CenterlineIndex::CenterlineIndex(const Centerline& centerline) : impl_(std::make_unique<Impl>()) {
  impl_->centerline = centerline;
  const auto& c = impl_->centerline;
  impl_->arclength.resize(c.branches.size());
  for (std::size_t b = 0; b < c.branches.size(); ++b) {
    const auto& nodes = c.branches[b].nodes;
    for (int idx : nodes)
      if (idx < 0 || std::size_t(idx) >= c.nodes.size())
        throw InvalidInputError("centerline", "branch node index out of range");
    auto& s = impl_->arclength[b];
    s.assign(nodes.size(), 0.0);
    for (std::size_t i = 0; i + 1 < nodes.size(); ++i) {
      const Eigen::Vector3d& p0 = c.nodes[nodes[i]].position_mm;
      const Eigen::Vector3d& p1 = c.nodes[nodes[i + 1]].position_mm;
      s[i + 1] = s[i] + (p1 - p0).norm();
      if ((p1 - p0).norm() > 0) {
        impl_->segments.emplace_back(to_cgal(p0), to_cgal(p1));
        impl_->segment_of.emplace_back(static_cast<int>(b), static_cast<int>(i));
      } else {
        impl_->point_nodes.emplace_back(static_cast<int>(b), static_cast<int>(i));
      }
    }
  }
  if (!impl_->segments.empty()) {
    impl_->tree.insert(impl_->segments.cbegin(), impl_->segments.cend());
    impl_->tree.build();
    impl_->tree.accelerate_distance_queries();
  }
}

CenterlineIndex::~CenterlineIndex() = default;
CenterlineIndex::CenterlineIndex(CenterlineIndex&&) noexcept = default;
CenterlineIndex& CenterlineIndex::operator=(CenterlineIndex&&) noexcept = default;

const Centerline& CenterlineIndex::centerline() const { return impl_->centerline; }

CenterlinePoint CenterlineIndex::nearest(const Eigen::Vector3d& p_mm) const {
  const auto& c = impl_->centerline;
  auto fill = [&](int b, int s, double t) {
    const auto& nodes = c.branches[b].nodes;
    const auto& n0 = c.nodes[nodes[s]];
    const auto& n1 = c.nodes[nodes[s + 1]];
    CenterlinePoint r;
    r.branch = b;
    r.segment = s;
    r.t = t;
    r.position_mm = (1 - t) * n0.position_mm + t * n1.position_mm;
    r.radius_mm = (1 - t) * n0.radius_mm + t * n1.radius_mm;
    r.distance_mm = (r.position_mm - p_mm).norm();
    const auto& s_arc = impl_->arclength[b];
    r.arclength_mm = s_arc[s] + t * (s_arc[s + 1] - s_arc[s]);
    return r;
  };
  CenterlinePoint best;
  if (!impl_->segments.empty()) {
    const auto [point, prim] = impl_->tree.closest_point_and_primitive(to_cgal(p_mm));
    const auto [b, s] = impl_->segment_of[static_cast<std::size_t>(prim - impl_->segments.cbegin())];
    const Eigen::Vector3d a = to_eigen(prim->source()), e = to_eigen(prim->target());
    const double t = std::clamp((to_eigen(point) - a).dot(e - a) / (e - a).squaredNorm(), 0.0, 1.0);
    best = fill(b, s, t);
  }
  for (const auto& [b, s] : impl_->point_nodes) {  // only matters for all-degenerate centerlines
    const auto r = fill(b, s, 0.0);
    if (best.branch < 0 || r.distance_mm < best.distance_mm) best = r;
  }
  return best;
}

// ---------------------------------------------------------------------------------------------

MeshDistance mesh_distance(const TriangleMesh& from, const TriangleMesh& to, const MeshDistanceOptions& options) {
  if (from.faces.empty()) throw InvalidInputError("from", "mesh has no faces");
  if (to.faces.empty()) throw InvalidInputError("to", "mesh has no faces");
  detail::validate_mesh(from, "from");
  const SurfaceDistance target(to);

  std::vector<double> d;
  std::vector<double> w;
  std::vector<double> vertex_d(from.vertices.size(), -1.0);
  auto vdist = [&](std::int32_t v) {
    if (vertex_d[v] < 0) vertex_d[v] = target.distance_mm(from.vertices[v]);
    return vertex_d[v];
  };
  if (options.area_weighted) {
    // Each face contributes its centroid (weight A/2) and its corners (A/6 each): exact for
    // linear functions, and every vertex is covered.
    for (const auto& f : from.faces) {
      const Eigen::Vector3d& a = from.vertices[f[0]];
      const Eigen::Vector3d& b = from.vertices[f[1]];
      const Eigen::Vector3d& c = from.vertices[f[2]];
      const double area = 0.5 * (b - a).cross(c - a).norm();
      d.push_back(target.distance_mm((a + b + c) / 3.0));
      w.push_back(area / 2.0);
      for (int k = 0; k < 3; ++k) {
        d.push_back(vdist(f[k]));
        w.push_back(area / 6.0);
      }
    }
  } else {
    std::vector<char> used(from.vertices.size(), 0);
    for (const auto& f : from.faces)
      for (int k = 0; k < 3; ++k) used[f[k]] = 1;
    for (std::size_t v = 0; v < from.vertices.size(); ++v)
      if (used[v]) {
        d.push_back(vdist(static_cast<std::int32_t>(v)));
        w.push_back(1.0);
      }
  }
  MeshDistance r;
  double wsum = 0, sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    wsum += w[i];
    sum += w[i] * d[i];
    sum2 += w[i] * d[i] * d[i];
    r.max_mm = std::max(r.max_mm, d[i]);
  }
  if (!(wsum > 0)) {  // all faces degenerate: fall back to plain averages
    wsum = double(d.size());
    sum = sum2 = 0;
    for (double x : d) {
      sum += x;
      sum2 += x * x;
    }
  }
  r.mean_mm = sum / wsum;
  r.rms_mm = std::sqrt(sum2 / wsum);
  r.samples = d.size();
  std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
  r.median_mm = d[d.size() / 2];
  return r;
}

}  // namespace gwsim::geometry
