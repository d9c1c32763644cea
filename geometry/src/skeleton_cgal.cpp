// CGAL part of centerline_from_surface: hole filling (the skeleton is in skeleton_mcf_cgal.cpp).

#include "cgal_surface_mesh.h"
#include "geometry_internal.h"

#include <gwsim/core/error.h>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/triangulate_hole.h>
#include <CGAL/Surface_mesh.h>

#include <unordered_set>

namespace gwsim::geometry::detail {

using SurfaceMesh = CgalSurfaceMesh;

TriangleMesh close_holes(const TriangleMesh& mesh, std::size_t max_hole_edges, std::size_t* holes_filled) {
  SurfaceMesh sm = manifold_surface_mesh(mesh, "surface");
  std::vector<SurfaceMesh::Halfedge_index> holes;
  std::unordered_set<std::uint32_t> seen;
  for (auto h : sm.halfedges()) {
    if (!sm.is_border(h) || seen.count(h.idx())) continue;
    std::size_t edges = 0;
    for (auto hh : CGAL::halfedges_around_face(h, sm)) {
      seen.insert(hh.idx());
      ++edges;
    }
    if (edges > max_hole_edges)
      throw InvalidInputError("surface", "an open end has " + std::to_string(edges) +
                                             " boundary edges (more than max_hole_edges)");
    holes.push_back(h);
  }
  for (auto h : holes) {
    std::vector<SurfaceMesh::Face_index> new_faces;
    std::vector<SurfaceMesh::Vertex_index> new_vertices;
    // Refined so the cap's triangles match the surface's density (the skeleton contracts it).
    CGAL::Polygon_mesh_processing::triangulate_and_refine_hole(sm, h, std::back_inserter(new_faces),
                                                               std::back_inserter(new_vertices));
  }
  if (holes_filled) *holes_filled = holes.size();
  return from_surface_mesh(sm);
}

}  // namespace gwsim::geometry::detail
