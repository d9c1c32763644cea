#pragma once
// The one conversion between gwsim's TriangleMesh and CGAL's Surface_mesh, for geometry's CGAL
// translation units only (CGAL never reaches a public header).

#include <gwsim/core/error.h>
#include <gwsim/core/mesh.h>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>

#include <array>
#include <optional>
#include <vector>

namespace gwsim::geometry::detail {

using CgalKernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalPoint = CgalKernel::Point_3;
using CgalSurfaceMesh = CGAL::Surface_mesh<CgalPoint>;

/// The mesh as a Surface_mesh, or nothing when it is not an oriented manifold (a face cannot be
/// added). Vertex i of `mesh` is vertex i of the result.
inline std::optional<CgalSurfaceMesh> try_to_surface_mesh(const TriangleMesh& mesh) {
  CgalSurfaceMesh sm;
  std::vector<CgalSurfaceMesh::Vertex_index> v;
  v.reserve(mesh.vertices.size());
  for (const auto& p : mesh.vertices) v.push_back(sm.add_vertex(CgalPoint(p.x(), p.y(), p.z())));
  for (const auto& f : mesh.faces)
    if (sm.add_face(v[f[0]], v[f[1]], v[f[2]]) == CgalSurfaceMesh::null_face()) return std::nullopt;
  return sm;
}

/// try_to_surface_mesh, or InvalidInputError(what, ...) when the mesh is not an oriented manifold.
inline CgalSurfaceMesh manifold_surface_mesh(const TriangleMesh& mesh, const char* what) {
  auto sm = try_to_surface_mesh(mesh);
  if (!sm) throw InvalidInputError(what, "not an oriented manifold triangle surface (a face could not be added)");
  return std::move(*sm);
}

/// Back to an indexed mesh (garbage collected first; non-triangle faces are dropped).
inline TriangleMesh from_surface_mesh(CgalSurfaceMesh& sm) {
  if (sm.has_garbage()) sm.collect_garbage();
  TriangleMesh out;
  out.vertices.reserve(sm.number_of_vertices());
  for (auto vi : sm.vertices()) {
    const CgalPoint& p = sm.point(vi);
    out.vertices.emplace_back(p.x(), p.y(), p.z());
  }
  out.faces.reserve(sm.number_of_faces());
  for (auto fi : sm.faces()) {
    std::array<std::int32_t, 3> tri{};
    int k = 0;
    for (auto vi : CGAL::vertices_around_face(sm.halfedge(fi), sm)) {
      if (k < 3) tri[k] = static_cast<std::int32_t>(vi.idx());
      ++k;
    }
    if (k == 3) out.faces.push_back(tri);
  }
  return out;
}

}  // namespace gwsim::geometry::detail
