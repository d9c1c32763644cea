#pragma once
// Internal: the CPU exact collision structure (AABB tree over triangles in flat arrays, with
// per-triangle bounding spheres). Used by the "cpu" CollisionDetector and by the collision
// cancellation (which needs the bounding-sphere subset queries of paper section 1.4).

#include <gwsim/core/mesh.h>
#include <gwsim/navigation/collision.h>

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace gwsim::navigation::detail {

/// A segment cylinder prepared for many triangle tests.
struct CylinderQuery {
  Eigen::Vector3d s, e, u;  // start, end, unit axis
  double len = 0, r = 0;
  bool ball = false;        // the ball of radius r about e belongs to the volume (rounded end)
  Eigen::Vector3d w1, w2;   // basis of the plane _|_ u
  float lo[3], hi[3];       // conservative AABB of the volume
  /// Throws InvalidInputError for a zero-length / non-finite segment or radius <= 0.
  static CylinderQuery make(const SegmentVolume& seg);
};

/// Exact axis distance (see cylinder_axis_triangle_distance_mm); tri = 9 doubles a,b,c.
double axis_distance(const CylinderQuery& q, const double* tri);
/// Whether the triangle collides with the query's volume: strictly within r of the axis, or of
/// the end point when the end is rounded.
bool volume_hits(const CylinderQuery& q, const double* tri);

class TriangleBvh {
 public:
  /// Throws InvalidInputError for an empty mesh, bad face indices, non-finite vertices.
  explicit TriangleBvh(const TriangleMesh& mesh);

  bool collides(const CylinderQuery& q) const;
  bool collides(const SegmentVolume& seg) const { return collides(CylinderQuery::make(seg)); }

  /// Triangles (internal order) whose bounding sphere meets the ball (center, radius).
  void gather_ball(const Eigen::Vector3d& center, double radius, std::vector<std::int32_t>& out) const;
  /// Exact test against the listed triangles only (bounding-sphere prefilter first).
  bool collides_subset(const CylinderQuery& q, const std::vector<std::int32_t>& subset) const;

  std::size_t triangle_count() const { return sphere_.size() / 4; }

 private:
  struct Node {
    float lo[3];
    std::int32_t right_or_first;  // internal: right child index (left is this+1); leaf: first triangle
    float hi[3];
    std::int32_t count;           // 0 for internal nodes
  };
  bool leaf_hits(const CylinderQuery& q, std::int32_t first, std::int32_t count) const;
  bool triangle_hits(const CylinderQuery& q, std::int32_t t) const;

  std::vector<Node> nodes_;
  std::vector<double> tri_;     // 9 per triangle, BVH order
  std::vector<double> sphere_;  // 4 per triangle: center xyz, radius
};

}  // namespace gwsim::navigation::detail
