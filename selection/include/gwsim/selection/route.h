#pragma once
// Where a wire enters a vessel, where it should go, and the centerline route between the two:
// the path a physician would steer along, from the entry end through each bifurcation into the
// target branch.

#include <gwsim/core/centerline.h>

#include <Eigen/Core>

#include <functional>
#include <string>
#include <vector>

namespace gwsim::selection {

/// Where and how the wire enters (world, mm).
struct Entry {
  Eigen::Vector3d point_mm{0, 0, 0};
  Eigen::Vector3d direction{0, 0, 1};  ///< unit, into the vessel
};

/// An entry at centerline end node `end_node`: pointing into the vessel along its branch, moved
/// `inset_mm` inside (< 0: the node's radius, at least 0.5 mm). Throws InvalidInputError
/// ("--entry-end") when the node is not an end node.
Entry entry_at_end(const Centerline& centerline, int end_node, double inset_mm = -1.0);

/// What the wire should reach. Exactly one of the three forms.
struct Target {
  enum class Kind { EndNode, BranchName, Point };
  Kind kind = Kind::EndNode;
  int end_node = -1;                    ///< EndNode: a centerline end node (-1: the farthest end from the entry)
  std::string branch_name;              ///< BranchName: CenterlineBranch::name; its end away from the entry
  Eigen::Vector3d point_mm{0, 0, 0};    ///< Point: a place in the vessel
  double tolerance_mm = 5.0;            ///< the tip must end within this distance of the goal point
  double end_inset_mm = 4.0;            ///< EndNode / BranchName: the goal lies this far short of the end
};

/// "end node 7", "branch LCCA", "point (1, 2, 3) mm".
std::string describe(const Target& target);

/// The centerline path from the entry's end node to the target.
struct Route {
  int entry_node = -1;
  int target_node = -1;                 ///< end node (or branch end) the route leads to
  std::vector<int> branches;            ///< centerline branches in order from the entry
  std::vector<Eigen::Vector3d> points;  ///< polyline from the entry node to target_node (mm)
  std::vector<double> arclength_mm;     ///< arclength of each point from the entry node
  std::vector<double> radius_mm;        ///< lumen radius at each point (centerline node radius)
  std::vector<int> point_branch;        ///< centerline branch of each point (the one arriving at it)
  std::vector<double> fork_arclength_mm;  ///< arclength of the junction after branches[k], k < size-1
  double goal_arclength_mm = 0.0;       ///< where along the route the target is
  Eigen::Vector3d goal_mm{0, 0, 0};     ///< route point at goal_arclength_mm
  double tolerance_mm = 5.0;

  double length_mm() const { return arclength_mm.empty() ? 0.0 : arclength_mm.back(); }
};

/// `graph` with `curve` (a polyline, e.g. a 3D Slicer curve drawn along a target vessel that an
/// automatic centerline misses, drawn from its origin outward as 3D Slicer curves are) attached
/// as a new branch named `name`: the curve's first point is joined to the nearest graph node (a
/// branch passing through that node is split there, so the node becomes a bifurcation), and its
/// last point is a new end node. Node
/// radii along the curve come from `radius_at` (mm; e.g. the distance to the wall).
/// Returns the index of the new end node in `*end_node` when not null. Throws InvalidInputError
/// ("curve") for fewer than 2 points, an empty graph, or a curve whose first point is more than
/// `max_gap_mm` from every graph node.
Centerline attach_curve(const Centerline& graph, const std::vector<Eigen::Vector3d>& curve, const std::string& name,
                        const std::function<double(const Eigen::Vector3d&)>& radius_at, double max_gap_mm = 30.0,
                        int* end_node = nullptr);

/// The end node of the widest branch (mean node radius) among branches ending in an end node: the
/// inlet of a vessel tree whose trunk is its widest vessel (-1 when there is none).
int widest_end_node(const Centerline& centerline);

/// The end node of `centerline` nearest `p_mm` (-1 when there is none).
int nearest_end_node(const Centerline& centerline, const Eigen::Vector3d& p_mm);

/// Shortest path (by length, over the branch graph) from end node `entry_node` to `target`.
/// Throws InvalidInputError naming the target ("target") when it does not exist, is the entry
/// itself, or cannot be reached through the graph, and ("entry") when entry_node is not an end
/// node.
Route plan_route(const Centerline& centerline, int entry_node, const Target& target);

/// Point of the route at arclength `s_mm` (clamped to the route).
Eigen::Vector3d route_point(const Route& route, double s_mm);
/// Arclength of the route point nearest `p_mm`, and its distance (mm).
struct RouteProjection {
  double arclength_mm = 0.0;
  double distance_mm = 0.0;
};
RouteProjection project_to_route(const Route& route, const Eigen::Vector3d& p_mm);

/// Narrowest point of the route between arclengths `from_mm` and `to_mm`: radius and arclength.
struct Narrowest {
  double radius_mm = 0.0;
  double arclength_mm = 0.0;
  int branch = -1;  ///< centerline branch it lies on
};
Narrowest narrowest_point(const Route& route, double from_mm, double to_mm);
/// The first route point between `from_mm` and `to_mm` whose radius is at most `radius_mm` (where
/// a wire of that radius would stop); branch -1 when there is none.
Narrowest first_narrower(const Route& route, double radius_mm, double from_mm, double to_mm);

}  // namespace gwsim::selection
