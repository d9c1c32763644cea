// CGAL part of surface_from_mask: Mesh_3 surface of a gray image, isotropic remeshing.
// This is the heaviest translation unit of gwsim (Mesh_3 + PMP): keep it to these two jobs.

#include "cgal_surface_mesh.h"
#include "geometry_internal.h"

#include <gwsim/core/error.h>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Image_3.h>
#include <CGAL/ImageIO.h>
#include <CGAL/Labeled_mesh_domain_3.h>
#include <CGAL/Mesh_complex_3_in_triangulation_3.h>
#include <CGAL/Mesh_criteria_3.h>
#include <CGAL/Mesh_error_code.h>
#include <CGAL/Mesh_triangulation_3.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Random.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/refine_mesh_3.h>

#include <cstring>
#include <unordered_map>

namespace gwsim::geometry::detail {
namespace {

using K = CgalKernel;
using Domain = CGAL::Labeled_mesh_domain_3<K>;
using Tr = CGAL::Mesh_triangulation_3<Domain, CGAL::Default, CGAL::Sequential_tag>::type;
using C3t3 = CGAL::Mesh_complex_3_in_triangulation_3<Tr>;
using Criteria = CGAL::Mesh_criteria_3<Tr>;
using Point = CgalPoint;
using SurfaceMesh = CgalSurfaceMesh;

Point to_cgal(const Eigen::Vector3d& p) { return {p.x(), p.y(), p.z()}; }

// Indexed mesh -> Surface_mesh. A soup that is not a clean manifold is repaired through
// orient_polygon_soup (duplicates non-manifold vertices) rather than failing.
SurfaceMesh to_surface_mesh(const TriangleMesh& mesh) {
  if (auto sm = try_to_surface_mesh(mesh)) return std::move(*sm);
  std::vector<Point> points;
  for (const auto& p : mesh.vertices) points.push_back(to_cgal(p));
  std::vector<std::array<std::size_t, 3>> polygons;
  for (const auto& f : mesh.faces)
    polygons.push_back({std::size_t(f[0]), std::size_t(f[1]), std::size_t(f[2])});
  CGAL::Polygon_mesh_processing::orient_polygon_soup(points, polygons);
  SurfaceMesh repaired;
  CGAL::Polygon_mesh_processing::polygon_soup_to_polygon_mesh(points, polygons, repaired);
  return repaired;
}

}  // namespace

TriangleMesh mesh_iso_surface(const FloatGrid& grid, const std::vector<IsoSeed>& seeds, const Mesh3Params& params) {
  const std::size_t n = std::size_t(grid.dims[0]) * std::size_t(grid.dims[1]) * std::size_t(grid.dims[2]);
  if (n == 0 || grid.values.size() != n) throw InvalidInputError("mesh_iso_surface", "grid size mismatch");

  _image* raw = _createImage(std::size_t(grid.dims[0]), std::size_t(grid.dims[1]), std::size_t(grid.dims[2]), 1,
                             grid.spacing_mm.x(), grid.spacing_mm.y(), grid.spacing_mm.z(), 4, WK_FLOAT, SGN_SIGNED);
  if (raw == nullptr) throw InvalidInputError("mesh_iso_surface", "could not allocate the image");
  std::memcpy(raw->data, grid.values.data(), n * sizeof(float));
  CGAL::Image_3 image(raw);  // owns raw

  CGAL::Random rng(static_cast<unsigned int>(params.seed));
  CGAL::get_default_random() = CGAL::Random(static_cast<unsigned int>(params.seed));  // spatial sorting
  namespace p = CGAL::parameters;
  Domain domain = Domain::create_gray_image_mesh_domain(image, p::iso_value = params.iso_value,
                                                        p::value_outside = 0.0f, p::p_rng = &rng);

  // Facet criteria only: the volume inside is never refined (no cell criteria).
  Criteria criteria(p::facet_angle = params.facet_angle_deg, p::facet_size = params.facet_size_mm,
                    p::facet_distance = params.facet_distance_mm);

  // Start from exact surface crossings spread over every component: the default
  // initialisation shoots random rays from the box centre and can miss whole branches.
  C3t3 c3t3;
  Tr& tr = c3t3.triangulation();
  auto intersect = domain.construct_intersection_object();
  for (const auto& s : seeds) {
    const auto hit = intersect(K::Segment_3(to_cgal(s.inside_mm), to_cgal(s.outside_mm)));
    if (std::get<2>(hit) == 0) continue;
    const Tr::Weighted_point wp(std::get<0>(hit));
    if (tr.dimension() == 3) {
      // A point hidden by the regular triangulation would upset the mesher.
      Tr::Locate_type lt;
      int li = 0, lj = 0;
      const Tr::Cell_handle c = tr.locate(wp, lt, li, lj);
      if (lt == Tr::VERTEX) continue;
      if (tr.side_of_power_sphere(c, wp, true) != CGAL::ON_BOUNDED_SIDE) continue;
    }
    const Tr::Vertex_handle v = tr.insert(wp);
    if (v == Tr::Vertex_handle()) continue;
    c3t3.set_dimension(v, 2);
    c3t3.set_index(v, std::get<1>(hit));
  }
  if (tr.dimension() != 3) return {};

  CGAL::Mesh_error_code error = CGAL::CGAL_MESH_3_NO_ERROR;
  CGAL::refine_mesh_3(c3t3, domain, criteria, p::no_perturb(), p::no_exude(), p::manifold(),
                      p::mesh_3_options(p::maximal_number_of_vertices = params.max_vertices,
                                        p::pointer_to_error_code = &error));
  if (error != CGAL::CGAL_MESH_3_NO_ERROR)
    throw InvalidInputError("max_mesh_vertices",
                            "surface meshing stopped at the vertex limit (" + std::to_string(params.max_vertices) +
                                "); use a coarser facet size or raise the limit");

  // Boundary facets of the inside subdomain, oriented away from the inside cell.
  TriangleMesh out;
  std::unordered_map<Tr::Vertex_handle, std::int32_t> index;
  auto vertex_index = [&](Tr::Vertex_handle v) {
    auto [it, inserted] = index.try_emplace(v, static_cast<std::int32_t>(out.vertices.size()));
    if (inserted) {
      const auto& bp = tr.point(v).point();
      out.vertices.emplace_back(bp.x(), bp.y(), bp.z());
    }
    return it->second;
  };
  for (auto fit = c3t3.facets_in_complex_begin(); fit != c3t3.facets_in_complex_end(); ++fit) {
    Tr::Cell_handle c = fit->first;
    int i = fit->second;
    if (!c3t3.is_in_complex(c)) {  // look from the inside cell
      const Tr::Cell_handle m = c->neighbor(i);
      i = m->index(c);
      c = m;
    }
    std::array<Tr::Vertex_handle, 3> v{c->vertex((i + 1) & 3), c->vertex((i + 2) & 3), c->vertex((i + 3) & 3)};
    const Point& p0 = tr.point(v[0]).point();
    const Point& p1 = tr.point(v[1]).point();
    const Point& p2 = tr.point(v[2]).point();
    const Point& apex = tr.point(c->vertex(i)).point();  // the inside cell is finite
    // Outward: the inside cell's fourth vertex lies on the negative side.
    if (CGAL::orientation(p0, p1, p2, apex) == CGAL::POSITIVE) std::swap(v[1], v[2]);
    out.faces.push_back({vertex_index(v[0]), vertex_index(v[1]), vertex_index(v[2])});
  }
  return out;
}

TriangleMesh remesh_isotropic(const TriangleMesh& mesh, double edge_mm, int iterations, int relaxation_steps) {
  SurfaceMesh sm = to_surface_mesh(mesh);
  namespace PMP = CGAL::Polygon_mesh_processing;
  PMP::isotropic_remeshing(faces(sm), edge_mm, sm,
                           CGAL::parameters::number_of_iterations(static_cast<unsigned int>(std::max(1, iterations)))
                               .number_of_relaxation_steps(static_cast<unsigned int>(std::max(0, relaxation_steps))));
  return from_surface_mesh(sm);
}

}  // namespace gwsim::geometry::detail
