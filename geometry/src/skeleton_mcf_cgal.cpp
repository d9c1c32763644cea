// CGAL part of centerline_from_surface: the mean-curvature-flow skeleton.
//
// Alone in its translation unit because of CGAL_ALLOCATOR, which must be defined before the first
// CGAL header: the skeletonisation's Polyhedron_3 items come from an address-ordered arena, so the
// skeleton does not depend on the process's heap history (address_ordered_arena.h says why).
// ArenaAllocator behaves exactly like std::allocator for every other type and outside the scope.

#include "address_ordered_arena.h"
#define CGAL_ALLOCATOR(T) gwsim::geometry::detail::ArenaAllocator<T>

#include "cgal_surface_mesh.h"
#include "geometry_internal.h"

#include <CGAL/Mean_curvature_flow_skeletonization.h>
#include <CGAL/Random.h>

#include <algorithm>

namespace gwsim::geometry::detail {

RawSkeleton mcf_skeleton(const TriangleMesh& closed_mesh, const McfParams& params) {
  using Skeletonization = CGAL::Mean_curvature_flow_skeletonization<CgalSurfaceMesh>;
  CgalSurfaceMesh sm = manifold_surface_mesh(closed_mesh, "surface");
  // The skeletonisation also draws from CGAL's global generator (spatial sorting): reseed it.
  CGAL::get_default_random() = CGAL::Random(1);
  // Address space only (committed as used). Measured peak: about 160 bytes a face (1 MB for the
  // 6,440-face BeamAdapter phantom); 4 KiB a face leaves room for heavy remeshing. Declared before
  // `mcs`, the arena outlives every item.
  const std::size_t reserve_bytes = std::max<std::size_t>(std::size_t{256} << 20, closed_mesh.faces.size() << 12);
  AddressOrderedArena arena(reserve_bytes);
  ArenaScope scope(arena);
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
    const CgalPoint& p = skeleton[v].point;
    out.points.emplace_back(p.x(), p.y(), p.z());
  }
  for (auto e : CGAL::make_range(edges(skeleton)))
    out.edges.push_back({static_cast<int>(source(e, skeleton)), static_cast<int>(target(e, skeleton))});
  return out;
}

}  // namespace gwsim::geometry::detail
