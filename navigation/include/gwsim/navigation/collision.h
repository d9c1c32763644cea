#pragma once
// Collision detection between wire segments and the vessel wall (paper section 1.3).
//
// Two backends behind one interface:
//  - "gl":  the paper's method (Lombardo et al. 1999): each segment is an orthographic camera
//           looking along its axis, near plane at its start, far plane at its end, the view volume
//           its bounding square prism of side 2r; the vessel mesh is rendered into a tiny
//           framebuffer and any fragment drawn means the wall enters the segment's volume.
//           Headless through EGL + Mesa (OpenGL 4.5 core). Conservative by construction.
//  - "cpu": an exact test of the segment's cylinder (radius r, flat caps) against the triangles
//           through a bounding-volume hierarchy, with the paper's bounding-sphere prefilter.
//
// Semantics (both backends): the segment's volume is the closed cylinder of radius r between the
// two cap planes through start and end (flat caps, not a capsule), so the GL prism (side 2r,
// near plane at start, far plane at end) contains it: GL hits are a superset of CPU hits.
// A triangle collides when some point of it lies strictly within distance r of the axis, between
// the cap planes. Touching at exactly r is not a collision. A segment with rounded_end (the wire's
// tip) also holds the ball of radius r about its end: a triangle strictly within r of the end
// point collides too (the GL prism then reaches r beyond the end, and still contains the volume).

#include <gwsim/core/mesh.h>

#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace gwsim::navigation {

/// One rigid wire segment: a cylinder of radius radius_mm from start_mm to end_mm.
struct SegmentVolume {
  Eigen::Vector3d start_mm{0, 0, 0};
  Eigen::Vector3d end_mm{0, 0, 1};
  double radius_mm = 0.5;
  bool rounded_end = false;  ///< also the ball of radius_mm about end_mm (a rounded tip)
};

/// Smallest distance (mm) from the axis of the segment [start, end] to the part of triangle abc
/// between the two cap planes (planes through start and end, normal to the axis); +infinity when
/// no part of the triangle lies between them. The cylinder of radius r collides with the
/// triangle iff the result is < r. Exact up to rounding (clips the triangle to the slab, then
/// takes the 2-D distance from the axis to the projected convex polygon).
/// Precondition: start != end (a zero-length segment returns +infinity).
double cylinder_axis_triangle_distance_mm(const Eigen::Vector3d& start, const Eigen::Vector3d& end,
                                          const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c);

/// Reference answer: tests every triangle of `mesh` (no acceleration). For tests and checks.
bool collides_brute_force(const TriangleMesh& mesh, const SegmentVolume& segment);

enum class CollisionBackend { Cpu, Gl };
/// "cpu" / "gl"; parse_collision_backend throws InvalidInputError("backend", ...) otherwise.
std::string to_string(CollisionBackend backend);
CollisionBackend parse_collision_backend(const std::string& name);

/// Thrown by make_collision_detector(Gl) when no EGL display / GL 4.5 context can be had.
class GlUnavailableError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Tests wire segments against a fixed vessel mesh (uploaded / indexed once).
class CollisionDetector {
 public:
  virtual ~CollisionDetector() = default;
  /// "cpu" or "gl".
  virtual std::string name() const = 0;
  /// True when the vessel wall (any triangle) enters the segment's volume.
  virtual bool collides(const SegmentVolume& segment) = 0;
  /// Batch form: hits[i] = collides(segments[i]); backends submit many at once where they can.
  virtual void collides(std::span<const SegmentVolume> segments, std::vector<std::uint8_t>& hits) {
    hits.resize(segments.size());
    for (std::size_t i = 0; i < segments.size(); ++i) hits[i] = collides(segments[i]) ? 1 : 0;
  }
};

/// Options of the GL backend.
struct GlCollisionOptions {
  int framebuffer_px = 16;        ///< render target side (pixels); 1x1 misses real hits
  bool conservative = true;       ///< also draw triangle edges / enlarge prism by a pixel
  int max_batch = 256;            ///< segments per submission
};

/// Builds a detector for `mesh`. Throws GlUnavailableError for Gl when EGL/GL cannot be opened
/// (or the GL backend is not compiled in), InvalidInputError for an empty mesh, an out-of-range
/// face index or non-finite vertices. The CPU detector builds its BVH here (once); collides()
/// throws InvalidInputError for a zero-length or non-finite segment or a radius <= 0.
std::unique_ptr<CollisionDetector> make_collision_detector(CollisionBackend backend, const TriangleMesh& mesh,
                                                           const GlCollisionOptions& gl_options = {});

}  // namespace gwsim::navigation
