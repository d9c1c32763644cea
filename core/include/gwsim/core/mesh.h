#pragma once
// A thin indexed triangle mesh (millimetres). CGAL conversions live in geometry/src only.

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace gwsim {

/// Indexed triangle soup / surface. Faces index `vertices`; orientation is counter-clockwise
/// seen from outside for a closed, consistently oriented surface (outward normals).
struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;            ///< positions (mm)
  std::vector<std::array<std::int32_t, 3>> faces;   ///< vertex indices

  /// Optional per-vertex scalar arrays written by writers that support them (VTP, PLY).
  struct ScalarArray {
    std::string name;
    std::vector<double> values;  ///< one value per vertex
  };
  std::vector<ScalarArray> vertex_arrays;
};

/// Axis-aligned bounding box (mm).
struct Box3 {
  Eigen::Vector3d min{0, 0, 0};
  Eigen::Vector3d max{0, 0, 0};
  Eigen::Vector3d extent() const { return max - min; }
};

/// Bounding box of the mesh's vertices. Empty mesh: a zero box at the origin.
Box3 bounding_box(const TriangleMesh& mesh);

/// Total surface area (mm^2).
double surface_area(const TriangleMesh& mesh);

/// Signed enclosed volume (mm^3) by the divergence theorem: positive for a closed surface
/// with outward normals. Meaningless for open surfaces.
double enclosed_volume(const TriangleMesh& mesh);

/// Edge statistics of a mesh: watertight means every edge has exactly two faces;
/// consistently oriented means those two faces traverse it in opposite directions.
struct MeshTopology {
  std::size_t vertex_count = 0;
  std::size_t face_count = 0;
  std::size_t edge_count = 0;
  std::size_t boundary_edges = 0;      ///< edges with one face
  std::size_t non_manifold_edges = 0;  ///< edges with more than two faces
  std::size_t misoriented_edges = 0;   ///< two-face edges traversed twice the same way
  std::size_t boundary_loops = 0;      ///< closed loops of boundary edges (open ends)
  std::size_t components = 0;          ///< face-connected components
  long euler_characteristic = 0;       ///< V - E + F over referenced vertices
  bool watertight() const { return boundary_edges == 0 && non_manifold_edges == 0; }
  bool consistently_oriented() const { return misoriented_edges == 0; }
};

MeshTopology analyze_topology(const TriangleMesh& mesh);

/// The point of triangle abc nearest to p (Ericson, Real-Time Collision Detection 5.1.5); a
/// degenerate triangle gives a point of its edges.
Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c);

}  // namespace gwsim
