#pragma once
// Spatial queries on a vessel surface and centerline (AABB trees), and surface comparison.
// Point-in-lumen through a mask is gwsim::is_inside (core/volume.h).

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>

#include <Eigen/Core>

#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

namespace gwsim::geometry {

/// Distance, closest point, ray hits and inside test against a triangle surface (mm).
/// Builds an AABB tree once; queries are const and thread-safe.
class SurfaceDistance {
 public:
  /// Throws InvalidInputError for a mesh without faces or with bad vertex indices.
  explicit SurfaceDistance(const TriangleMesh& mesh);
  ~SurfaceDistance();
  SurfaceDistance(SurfaceDistance&&) noexcept;
  SurfaceDistance& operator=(SurfaceDistance&&) noexcept;

  struct Closest {
    Eigen::Vector3d point_mm{0, 0, 0};
    int face = -1;
    double distance_mm = 0.0;
  };
  struct Hit {
    Eigen::Vector3d point_mm{0, 0, 0};
    int face = -1;
    double distance_mm = 0.0;  ///< from the ray origin
  };

  /// Unsigned distance to the surface.
  double distance_mm(const Eigen::Vector3d& p_mm) const;
  Closest closest(const Eigen::Vector3d& p_mm) const;
  /// Inside the closed surface (ray parity, majority of three rays). Meaningful only for
  /// closed() meshes.
  bool inside(const Eigen::Vector3d& p_mm) const;
  /// Negative inside, positive outside (closed meshes).
  double signed_distance_mm(const Eigen::Vector3d& p_mm) const;
  /// First surface crossing of the ray origin + t * direction, t > 0 (direction need not be
  /// unit). std::nullopt when the ray leaves without hitting the surface.
  std::optional<Hit> first_hit(const Eigen::Vector3d& origin_mm, const Eigen::Vector3d& direction) const;
  /// True when every edge has exactly two faces.
  bool closed() const;
  std::size_t face_count() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Nearest point on a centerline (same answer as gwsim::nearest_point, AABB-accelerated).
class CenterlineIndex {
 public:
  /// Keeps a copy of the centerline. An empty centerline answers branch = -1.
  explicit CenterlineIndex(const Centerline& centerline);
  ~CenterlineIndex();
  CenterlineIndex(CenterlineIndex&&) noexcept;
  CenterlineIndex& operator=(CenterlineIndex&&) noexcept;

  CenterlinePoint nearest(const Eigen::Vector3d& p_mm) const;
  const Centerline& centerline() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Distances from the surface `from` to the surface `to` (mm).
struct MeshDistance {
  double mean_mm = 0.0;
  double rms_mm = 0.0;
  double median_mm = 0.0;
  double max_mm = 0.0;
  std::size_t samples = 0;
};

struct MeshDistanceOptions {
  /// true: samples are the vertices and face centroids of `from`, weighted by area (mean and
  /// RMS are area averages); false: the vertices of `from`, unweighted.
  bool area_weighted = true;
};

/// One-sided distance from `from` to `to` (call it both ways for a symmetric comparison;
/// max both ways is the Hausdorff distance at the sample points).
/// Throws InvalidInputError when either mesh has no faces.
MeshDistance mesh_distance(const TriangleMesh& from, const TriangleMesh& to, const MeshDistanceOptions& options = {});

}  // namespace gwsim::geometry
