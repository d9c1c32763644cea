// CGAL part of centerline_from_surface: hole filling and the mean-curvature-flow skeleton.

#include "cgal_surface_mesh.h"
#include "geometry_internal.h"

#include <gwsim/core/error.h>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Mean_curvature_flow_skeletonization.h>
#include <CGAL/Polygon_mesh_processing/triangulate_hole.h>
#include <CGAL/Random.h>
#include <CGAL/Surface_mesh.h>

#include <unordered_set>

namespace gwsim::geometry::detail {
namespace {

using K = CgalKernel;
using Point = CgalPoint;
using SurfaceMesh = CgalSurfaceMesh;

SurfaceMesh to_surface_mesh(const TriangleMesh& mesh, const char* what) {
  auto sm = try_to_surface_mesh(mesh);
  if (!sm) throw InvalidInputError(what, "not an oriented manifold triangle surface (a face could not be added)");
  return std::move(*sm);
}

}  // namespace

TriangleMesh close_holes(const TriangleMesh& mesh, std::size_t max_hole_edges, std::size_t* holes_filled) {
  SurfaceMesh sm = to_surface_mesh(mesh, "surface");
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

RawSkeleton mcf_skeleton(const TriangleMesh& closed_mesh, const McfParams& params) {
  using Skeletonization = CGAL::Mean_curvature_flow_skeletonization<SurfaceMesh>;
  SurfaceMesh sm = to_surface_mesh(closed_mesh, "surface");
  // The skeletonisation draws from CGAL's global generator (spatial sorting): reseed it so the
  // result does not depend on what ran before in the process.
  CGAL::get_default_random() = CGAL::Random(1);
  Skeletonization mcs(sm);
  mcs.set_quality_speed_tradeoff(params.quality_speed_tradeoff);
  mcs.set_medially_centered_speed_tradeoff(params.medially_centered_speed_tradeoff);
  if (params.min_edge_length_mm > 0) mcs.set_min_edge_length(params.min_edge_length_mm);
  if (params.max_iterations > 0) mcs.set_max_iterations(static_cast<std::size_t>(params.max_iterations));
  mcs.set_is_medially_centered(true);
  Skeletonization::Skeleton skeleton;
  mcs(skeleton);

  RawSkeleton out;
  for (auto v : CGAL::make_range(vertices(skeleton))) {
    const Point& p = skeleton[v].point;
    out.points.emplace_back(p.x(), p.y(), p.z());
  }
  for (auto e : CGAL::make_range(edges(skeleton)))
    out.edges.push_back({static_cast<int>(source(e, skeleton)), static_cast<int>(target(e, skeleton))});
  return out;
}

}  // namespace gwsim::geometry::detail
