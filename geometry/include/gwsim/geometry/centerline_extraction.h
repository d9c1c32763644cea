#pragma once
// Surface -> centerline graph (CGAL mean-curvature-flow skeleton, cleaned into branches).
// The paper navigates along the vessel centerline (Sec. 2.2); radii are wall distances.

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>

#include <cstddef>

namespace gwsim::geometry {

/// How centerline_from_surface turns a skeleton into a centerline. Lengths in mm.
struct CenterlineOptions {
  double step_mm = 0.5;  ///< resampling step of the output branches (> 0)
  /// A terminal branch shorter than spur_length_factor x the wall distance at its junction
  /// (and than min_branch_length_mm) is a spur of the skeleton and is removed.
  double spur_length_factor = 2.0;
  double min_branch_length_mm = 0.0;
  /// Bifurcations joined by a branch shorter than merge_factor x their radius become one node.
  double merge_factor = 1.0;
  /// Prolong terminal branches along their end direction up to the vessel end (cap or open
  /// end): the skeleton stops about a radius short of it, vmtk's centerlines do not.
  bool extend_ends = true;
  /// Move each branch point, in its normal plane, to the centre of the largest inscribed
  /// sphere nearby (the MCF skeleton is only approximately medial).
  bool recenter = true;
  /// Laplacian smoothing of each branch polyline (end nodes fixed), iterations and weight.
  int smoothing_iterations = 10;
  double smoothing_weight = 0.5;
  /// CGAL Mean_curvature_flow_skeletonization parameters (CGAL defaults where 0).
  double quality_speed_tradeoff = 0.1;
  double medially_centered_speed_tradeoff = 0.2;
  double min_edge_length_mm = 0.0;  ///< 0: CGAL's 0.2% of the bounding-box diagonal
  int max_iterations = 500;
  /// Open surfaces are closed (hole filling) before the skeleton; holes with more boundary
  /// edges than this are refused.
  std::size_t max_hole_edges = 5000;
};

/// What centerline_from_surface did.
struct CenterlineReport {
  std::size_t skeleton_vertices = 0;
  std::size_t skeleton_edges = 0;
  std::size_t holes_filled = 0;
  std::size_t spurs_pruned = 0;
  std::size_t bifurcations_merged = 0;
  std::size_t branches = 0;
  std::size_t ends = 0;
  std::size_t bifurcations = 0;
  double total_length_mm = 0.0;
  double seconds_skeleton = 0.0;  ///< hole filling + MCF skeleton
  double seconds_total = 0.0;
};

/// Centerline graph of a vessel surface (mm, the surface's frame): nodes of degree 1 are
/// vessel ends, of degree >= 3 bifurcations; each branch is resampled at step_mm and each
/// node's radius is its distance to the wall (on prolonged end pieces: the radius where the
/// skeleton ended). The surface must be a manifold triangle mesh, closed or with open ends.
/// Throws InvalidInputError for an empty or non-manifold mesh, bad indices or bad options.
Centerline centerline_from_surface(const TriangleMesh& surface, const CenterlineOptions& options = {},
                                   CenterlineReport* report = nullptr);

}  // namespace gwsim::geometry
