#pragma once
// Vessel centerline as a graph: nodes with position and radius, branches as polylines.

#include <Eigen/Core>

#include <string>
#include <vector>

namespace gwsim {

/// One centerline sample.
struct CenterlineNode {
  Eigen::Vector3d position_mm{0, 0, 0};
  double radius_mm = 0.0;  ///< distance to the wall (maximum inscribed sphere radius)
};

/// A branch: a polyline through node indices, from one graph node (end or bifurcation)
/// to another. Consecutive branches share the bifurcation node they meet at.
struct CenterlineBranch {
  std::vector<int> nodes;  ///< indices into Centerline::nodes, at least 2
  std::string name;        ///< optional label (e.g. "LCCA", "left iliac")
};

/// Centerline graph. Edges are the consecutive node pairs of each branch.
struct Centerline {
  std::vector<CenterlineNode> nodes;
  std::vector<CenterlineBranch> branches;

  /// Number of branch edges that touch each node.
  std::vector<int> node_degrees() const;
  /// Nodes of degree 1 (vessel ends).
  std::vector<int> end_nodes() const;
  /// Nodes of degree >= 3 (bifurcations).
  std::vector<int> bifurcation_nodes() const;
  /// Length of one branch (mm).
  double branch_length_mm(std::size_t branch) const;
  /// Sum of branch lengths (mm).
  double total_length_mm() const;
};

/// Closest point on a centerline to a query point.
struct CenterlinePoint {
  int branch = -1;            ///< branch index, -1 when the centerline is empty
  int segment = -1;           ///< segment index within the branch (between nodes s and s+1)
  double t = 0.0;             ///< position along that segment, 0..1
  Eigen::Vector3d position_mm{0, 0, 0};
  double radius_mm = 0.0;     ///< interpolated radius
  double distance_mm = 0.0;   ///< distance from the query point
  double arclength_mm = 0.0;  ///< distance from the branch start along it
};

/// Nearest point on any branch (brute force over segments; see geometry::CenterlineIndex
/// for repeated queries).
CenterlinePoint nearest_point(const Centerline& centerline, const Eigen::Vector3d& p_mm);

/// Resamples every branch at a fixed arclength step (mm), keeping branch end nodes shared.
/// Radii are interpolated linearly. Precondition: step_mm > 0 (else InvalidInputError).
Centerline resample(const Centerline& centerline, double step_mm);

/// Mean and maximum of the distances from each node of `from` to the polylines of `to` (mm).
struct CurveDistance {
  double mean_mm = 0.0;
  double max_mm = 0.0;
  double median_mm = 0.0;
};
CurveDistance distance_to(const Centerline& from, const Centerline& to);

}  // namespace gwsim
