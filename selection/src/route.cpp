#include <gwsim/core/error.h>
#include <gwsim/selection/route.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <queue>

namespace gwsim::selection {

Entry entry_at_end(const Centerline& centerline, int end_node, double inset_mm) {
  const auto degrees = centerline.node_degrees();
  if (end_node < 0 || end_node >= static_cast<int>(degrees.size()) || degrees[end_node] != 1)
    throw InvalidInputError("--entry-end", "node " + std::to_string(end_node) + " is not a centerline end node");
  for (const auto& branch : centerline.branches) {
    const auto& ids = branch.nodes;
    const bool at_front = ids.front() == end_node, at_back = ids.back() == end_node;
    if (!at_front && !at_back) continue;
    const CenterlineNode& end = centerline.nodes[end_node];
    const double inset = inset_mm >= 0 ? inset_mm : std::max(end.radius_mm, 0.5);
    // Walk `inset` along the branch from the end; the direction is the chord from the end to a
    // point a little further in, which smooths over resampling noise.
    Eigen::Vector3d prev = end.position_mm, point = prev;
    double walked = 0.0;
    Eigen::Vector3d ahead = prev;
    const int n = static_cast<int>(ids.size());
    for (int s = 1; s < n; ++s) {
      const Eigen::Vector3d q = centerline.nodes[ids[at_front ? s : n - 1 - s]].position_mm;
      const double len = (q - prev).norm();
      if (walked + len >= inset && walked < inset) point = prev + (q - prev) * ((inset - walked) / std::max(len, 1e-12));
      walked += len;
      prev = q;
      ahead = q;
      if (walked >= inset + 2.0 * std::max(end.radius_mm, 1.0)) break;
    }
    if (walked < inset) point = 0.5 * (end.position_mm + ahead);
    Entry e;
    e.point_mm = point;
    e.direction = (ahead - end.position_mm).normalized();
    return e;
  }
  throw InvalidInputError("--entry-end", "node " + std::to_string(end_node) + " is on no branch");
}

std::string describe(const Target& target) {
  char buf[160];
  switch (target.kind) {
    case Target::Kind::EndNode:
      return target.end_node < 0 ? std::string("the farthest end") : "end node " + std::to_string(target.end_node);
    case Target::Kind::BranchName: return "branch " + target.branch_name;
    case Target::Kind::Point:
      std::snprintf(buf, sizeof buf, "point (%.1f, %.1f, %.1f) mm", target.point_mm.x(), target.point_mm.y(),
                    target.point_mm.z());
      return buf;
  }
  return "?";
}

Centerline attach_curve(const Centerline& graph, const std::vector<Eigen::Vector3d>& curve_in, const std::string& name,
                        const std::function<double(const Eigen::Vector3d&)>& radius_at, double max_gap_mm, int* end_node) {
  if (curve_in.size() < 2) throw InvalidInputError("curve", name + ": needs at least 2 points");
  if (graph.nodes.empty() || graph.branches.empty()) throw InvalidInputError("curve", "the centerline is empty");
  auto nearest_node = [&](const Eigen::Vector3d& p) {
    int best = 0;
    for (int i = 1; i < static_cast<int>(graph.nodes.size()); ++i)
      if ((graph.nodes[i].position_mm - p).squaredNorm() < (graph.nodes[best].position_mm - p).squaredNorm()) best = i;
    return best;
  };
  const std::vector<Eigen::Vector3d>& curve = curve_in;
  const int join = nearest_node(curve.front());
  const double gap = (graph.nodes[join].position_mm - curve.front()).norm();
  if (gap > max_gap_mm)
    throw InvalidInputError("curve", name + ": its first point is " + std::to_string(gap) + " mm from the centerline (limit " +
                                         std::to_string(max_gap_mm) + " mm)");
  Centerline out = graph;
  // Split the branch that passes through the join node, so the join is a graph node.
  for (std::size_t br = 0; br < out.branches.size(); ++br) {
    auto& ids = out.branches[br].nodes;
    const auto it = std::find(ids.begin() + 1, ids.end() - 1, join);
    if (ids.size() < 3 || it == ids.end() - 1) continue;
    CenterlineBranch tail;
    tail.name = out.branches[br].name;
    tail.nodes.assign(it, ids.end());
    ids.erase(it + 1, ids.end());
    out.branches.push_back(std::move(tail));
    break;
  }
  CenterlineBranch added;
  added.name = name;
  added.nodes.push_back(join);
  for (const auto& p : curve) {
    if ((p - out.nodes[added.nodes.back()].position_mm).norm() < 1e-6) continue;
    added.nodes.push_back(static_cast<int>(out.nodes.size()));
    out.nodes.push_back({p, std::max(0.0, radius_at(p))});
  }
  if (added.nodes.size() < 2) throw InvalidInputError("curve", name + ": all its points coincide with the join");
  if (end_node) *end_node = added.nodes.back();
  out.branches.push_back(std::move(added));
  return out;
}

int widest_end_node(const Centerline& cl) {
  const auto degrees = cl.node_degrees();
  int best = -1;
  double widest = -1.0;
  for (const auto& b : cl.branches) {
    double r = 0;
    for (int n : b.nodes) r += cl.nodes[n].radius_mm;
    r /= static_cast<double>(b.nodes.size());
    for (int end : {b.nodes.front(), b.nodes.back()})
      if (degrees[end] == 1 && r > widest) {
        widest = r;
        best = end;
      }
  }
  return best;
}

int nearest_end_node(const Centerline& cl, const Eigen::Vector3d& p) {
  int best = -1;
  for (int e : cl.end_nodes())
    if (best < 0 || (cl.nodes[e].position_mm - p).norm() < (cl.nodes[best].position_mm - p).norm()) best = e;
  return best;
}

namespace {

struct Paths {
  std::map<int, double> dist;  // node -> path length from the entry
  std::map<int, int> via;      // node -> branch it was reached through
};

// Dijkstra over the graph whose vertices are branch end points (a tree in practice; the loops
// of a maze or a circle of Willis are handled too).
Paths shortest_paths(const Centerline& cl, int entry) {
  std::map<int, std::vector<int>> incident;
  for (std::size_t b = 0; b < cl.branches.size(); ++b) {
    incident[cl.branches[b].nodes.front()].push_back(static_cast<int>(b));
    incident[cl.branches[b].nodes.back()].push_back(static_cast<int>(b));
  }
  Paths p;
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  p.dist[entry] = 0.0;
  queue.push({0.0, entry});
  while (!queue.empty()) {
    const auto [d, node] = queue.top();
    queue.pop();
    if (d > p.dist[node]) continue;
    for (int b : incident[node]) {
      const auto& ids = cl.branches[b].nodes;
      const int other = ids.front() == node ? ids.back() : ids.front();
      const double nd = d + cl.branch_length_mm(b);
      if (!p.dist.count(other) || nd < p.dist[other]) {
        p.dist[other] = nd;
        p.via[other] = b;
        queue.push({nd, other});
      }
    }
  }
  return p;
}

}  // namespace

Route plan_route(const Centerline& cl, int entry_node, const Target& target) {
  const auto degrees = cl.node_degrees();
  if (entry_node < 0 || entry_node >= static_cast<int>(degrees.size()) || degrees[entry_node] != 1)
    throw InvalidInputError("entry", "node " + std::to_string(entry_node) + " is not a centerline end node");
  if (!(target.tolerance_mm > 0) || !std::isfinite(target.tolerance_mm))
    throw InvalidInputError("target", "tolerance_mm must be > 0");
  if (!(target.end_inset_mm >= 0) || !std::isfinite(target.end_inset_mm))
    throw InvalidInputError("target", "end_inset_mm must be >= 0");
  const Paths paths = shortest_paths(cl, entry_node);

  // The node the route leads to, and (Point targets) the goal on the route.
  int to = -1;
  std::optional<CenterlinePoint> goal_point;
  switch (target.kind) {
    case Target::Kind::EndNode: {
      if (target.end_node < 0) {
        double best = -1.0;  // the longest path a wire pushed from the entry can follow
        for (const auto& [node, d] : paths.dist)
          if (node != entry_node && degrees[node] == 1 && d > best) {
            best = d;
            to = node;
          }
        if (to < 0) throw InvalidInputError("target", "the centerline has no end node reachable from the entry");
      } else {
        to = target.end_node;
        if (to >= static_cast<int>(degrees.size()) || degrees[to] != 1)
          throw InvalidInputError("target", "node " + std::to_string(to) + " is not a centerline end node");
      }
      break;
    }
    case Target::Kind::BranchName: {
      int branch = -1;
      for (std::size_t b = 0; b < cl.branches.size(); ++b)
        if (cl.branches[b].name == target.branch_name) branch = static_cast<int>(b);
      if (branch < 0) {
        std::string names;
        for (const auto& b : cl.branches)
          if (!b.name.empty()) names += (names.empty() ? "" : ", ") + b.name;
        throw InvalidInputError("target", "no centerline branch is named \"" + target.branch_name + "\"" +
                                              (names.empty() ? " (the centerline names none)" : " (names: " + names + ")"));
      }
      // The branch's end farther along the graph from the entry.
      const auto& ids = cl.branches[branch].nodes;
      const auto d = [&](int n) { return paths.dist.count(n) ? paths.dist.at(n) : -1.0; };
      to = d(ids.front()) > d(ids.back()) ? ids.front() : ids.back();
      break;
    }
    case Target::Kind::Point: {
      if (!target.point_mm.allFinite()) throw InvalidInputError("target", "point must be finite");
      const CenterlinePoint q = nearest_point(cl, target.point_mm);
      if (q.branch < 0) throw InvalidInputError("target", "the centerline is empty");
      if (q.distance_mm > std::max(q.radius_mm, 0.0) + target.tolerance_mm)
        throw InvalidInputError("target", describe(target) + " is " + std::to_string(q.distance_mm) +
                                              " mm from the centerline: not inside the vessel");
      const auto& ids = cl.branches[q.branch].nodes;
      const auto d = [&](int n) { return paths.dist.count(n) ? paths.dist.at(n) : -1.0; };
      to = d(ids.front()) > d(ids.back()) ? ids.front() : ids.back();
      goal_point = q;
      break;
    }
  }
  if (to == entry_node) throw InvalidInputError("target", describe(target) + " is the entry itself");
  if (!paths.dist.count(to))
    throw InvalidInputError("target", describe(target) + " cannot be reached from the entry through the centerline");

  Route route;
  route.entry_node = entry_node;
  route.target_node = to;
  route.tolerance_mm = target.tolerance_mm;
  for (int node = to; node != entry_node;) {
    const int b = paths.via.at(node);
    route.branches.push_back(b);
    const auto& ids = cl.branches[b].nodes;
    node = ids.front() == node ? ids.back() : ids.front();
  }
  std::reverse(route.branches.begin(), route.branches.end());
  int at = entry_node;
  double s = 0.0;
  route.points = {cl.nodes[at].position_mm};
  route.arclength_mm = {0.0};
  route.radius_mm = {cl.nodes[at].radius_mm};
  route.point_branch = {route.branches.front()};
  std::optional<double> goal_s;
  for (std::size_t k = 0; k < route.branches.size(); ++k) {
    const int b = route.branches[k];
    auto ids = cl.branches[b].nodes;
    const bool reversed = ids.front() != at;
    if (reversed) std::reverse(ids.begin(), ids.end());
    for (std::size_t i = 1; i < ids.size(); ++i) {
      const Eigen::Vector3d& p = cl.nodes[ids[i]].position_mm;
      const double step = (p - route.points.back()).norm();
      if (goal_point && goal_point->branch == b) {
        // The goal's segment in the branch's own order is (segment, segment + 1).
        const int n = static_cast<int>(ids.size());
        const int seg_here = reversed ? n - 2 - goal_point->segment : goal_point->segment;
        if (static_cast<int>(i) - 1 == seg_here) {
          const double t = reversed ? 1.0 - goal_point->t : goal_point->t;
          goal_s = s + t * step;
        }
      }
      s += step;
      route.points.push_back(p);
      route.arclength_mm.push_back(s);
      route.radius_mm.push_back(cl.nodes[ids[i]].radius_mm);
      route.point_branch.push_back(b);
    }
    at = ids.back();
    if (k + 1 < route.branches.size()) route.fork_arclength_mm.push_back(s);
  }
  route.goal_arclength_mm = goal_s ? *goal_s : std::max(0.0, s - target.end_inset_mm);
  route.goal_mm = route_point(route, route.goal_arclength_mm);
  return route;
}

Eigen::Vector3d route_point(const Route& route, double s) {
  const auto& a = route.arclength_mm;
  if (a.empty()) return Eigen::Vector3d::Zero();
  if (s <= 0) return route.points.front();
  if (s >= a.back()) return route.points.back();
  const std::size_t i = static_cast<std::size_t>(std::upper_bound(a.begin(), a.end(), s) - a.begin());
  const double t = (s - a[i - 1]) / std::max(a[i] - a[i - 1], 1e-12);
  return route.points[i - 1] + t * (route.points[i] - route.points[i - 1]);
}

RouteProjection project_to_route(const Route& route, const Eigen::Vector3d& p) {
  RouteProjection best{0.0, std::numeric_limits<double>::infinity()};
  if (route.points.size() == 1) return {0.0, (p - route.points.front()).norm()};
  for (std::size_t i = 0; i + 1 < route.points.size(); ++i) {
    const Eigen::Vector3d a = route.points[i], ab = route.points[i + 1] - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    const double d = (p - (a + t * ab)).norm();
    if (d < best.distance_mm)
      best = {route.arclength_mm[i] + t * (route.arclength_mm[i + 1] - route.arclength_mm[i]), d};
  }
  return best;
}

Narrowest narrowest_point(const Route& route, double from_mm, double to_mm) {
  Narrowest n{std::numeric_limits<double>::infinity(), 0.0, -1};
  for (std::size_t i = 0; i < route.points.size(); ++i) {
    const double s = route.arclength_mm[i];
    if (s < from_mm || s > to_mm) continue;
    if (route.radius_mm[i] < n.radius_mm) n = {route.radius_mm[i], s, route.point_branch[i]};
  }
  if (n.branch < 0) n.radius_mm = 0.0;
  return n;
}

Narrowest first_narrower(const Route& route, double radius_mm, double from_mm, double to_mm) {
  for (std::size_t i = 0; i < route.points.size(); ++i) {
    const double s = route.arclength_mm[i];
    if (s >= from_mm && s <= to_mm && route.radius_mm[i] <= radius_mm) return {route.radius_mm[i], s, route.point_branch[i]};
  }
  return {0.0, 0.0, -1};
}

}  // namespace gwsim::selection
