#pragma once
// Internal interfaces between geometry's plain C++ sources and its CGAL translation units
// (surface_cgal.cpp, skeleton_cgal.cpp, queries_cgal.cpp). Not installed, no CGAL types.

#include <gwsim/core/mesh.h>

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace gwsim::geometry::detail {

/// A scalar image in a local frame: the sample (i, j, k) sits at (i, j, k) * spacing_mm.
struct FloatGrid {
  std::array<int, 3> dims{0, 0, 0};
  Eigen::Vector3d spacing_mm{1, 1, 1};
  std::vector<float> values;  ///< i fastest
};

/// A grid edge that crosses the iso-value: Mesh_3 starts from the exact crossing on it.
struct IsoSeed {
  Eigen::Vector3d inside_mm;
  Eigen::Vector3d outside_mm;
};

struct Mesh3Params {
  double iso_value = 0.5;
  double facet_angle_deg = 30.0;
  double facet_size_mm = 1.0;
  double facet_distance_mm = 0.1;
  std::size_t max_vertices = 0;
  std::uint32_t seed = 1;
};

/// Boundary of {value > iso} as a closed, manifold, outward triangle mesh (local frame).
/// `seeds` should reach every component. Returns an empty mesh when nothing was found.
TriangleMesh mesh_iso_surface(const FloatGrid& grid, const std::vector<IsoSeed>& seeds, const Mesh3Params& params);

/// CGAL isotropic remeshing of a manifold triangle mesh (orientation kept).
TriangleMesh remesh_isotropic(const TriangleMesh& mesh, double edge_mm, int iterations, int relaxation_steps);

/// Skeleton curve graph of a closed mesh.
struct RawSkeleton {
  std::vector<Eigen::Vector3d> points;
  std::vector<std::array<int, 2>> edges;
};

struct McfParams {
  double quality_speed_tradeoff = 0.1;
  double medially_centered_speed_tradeoff = 0.2;
  double min_edge_length_mm = 0.0;
  int max_iterations = 500;
};

/// Fills every hole of a manifold mesh (PMP::triangulate_hole). Throws InvalidInputError
/// when a hole has more than max_hole_edges edges or the mesh is not a manifold surface.
TriangleMesh close_holes(const TriangleMesh& mesh, std::size_t max_hole_edges, std::size_t* holes_filled);

/// CGAL::Mean_curvature_flow_skeletonization of a closed triangle mesh.
RawSkeleton mcf_skeleton(const TriangleMesh& closed_mesh, const McfParams& params);

// ---- plain helpers (mesh_detail.cpp) ----

/// Throws InvalidInputError(what, ...) for bad indices, degenerate index triples or
/// non-finite coordinates.
void validate_mesh(const TriangleMesh& mesh, const std::string& what);

/// Face-connected (through edges) component of each face; `count` receives the number.
std::vector<int> face_components(const TriangleMesh& mesh, std::size_t* count);

/// The faces with keep[f] != 0, vertices compacted (vertex arrays dropped).
TriangleMesh keep_faces(const TriangleMesh& mesh, const std::vector<char>& keep);

/// Only the component with the largest area.
TriangleMesh largest_component(const TriangleMesh& mesh);

/// Cuts the mesh with the plane n.x = d, keeping the side n.x >= d. Faces are split along
/// the plane so the cut is exact; vertices closer than snap_mm to the plane move onto it.
TriangleMesh clip_by_plane(const TriangleMesh& mesh, const Eigen::Vector3d& n, double d, double snap_mm);

}  // namespace gwsim::geometry::detail
