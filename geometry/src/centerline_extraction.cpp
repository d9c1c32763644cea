// centerline_from_surface: MCF skeleton (skeleton_cgal.cpp) -> clean centerline graph.
// Chains between skeleton nodes of degree != 2 become branches; spurs are pruned, close
// bifurcations merged, branches smoothed, ends prolonged to the vessel ends, radii measured.

#include "gwsim/geometry/centerline_extraction.h"

#include "geometry_internal.h"
#include "gwsim/geometry/queries.h"

#include <gwsim/core/error.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <set>

namespace gwsim::geometry {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

void validate(const CenterlineOptions& o) {
  auto finite_pos = [](double x) { return x > 0 && std::isfinite(x); };
  auto finite_nonneg = [](double x) { return x >= 0 && std::isfinite(x); };
  if (!finite_pos(o.step_mm)) throw InvalidInputError("step_mm", "must be a positive number of millimetres");
  if (!finite_nonneg(o.spur_length_factor)) throw InvalidInputError("spur_length_factor", "must be >= 0");
  if (!finite_nonneg(o.min_branch_length_mm)) throw InvalidInputError("min_branch_length_mm", "must be >= 0");
  if (!finite_nonneg(o.merge_factor)) throw InvalidInputError("merge_factor", "must be >= 0");
  if (o.smoothing_iterations < 0 || o.smoothing_iterations > 10000)
    throw InvalidInputError("smoothing_iterations", "must be in [0, 10000]");
  if (!(o.smoothing_weight >= 0 && o.smoothing_weight <= 1)) throw InvalidInputError("smoothing_weight", "must be in [0, 1]");
  if (!finite_pos(o.quality_speed_tradeoff)) throw InvalidInputError("quality_speed_tradeoff", "must be > 0");
  if (!finite_pos(o.medially_centered_speed_tradeoff))
    throw InvalidInputError("medially_centered_speed_tradeoff", "must be > 0");
  if (!finite_nonneg(o.min_edge_length_mm)) throw InvalidInputError("min_edge_length_mm", "must be >= 0");
  if (o.max_iterations <= 0) throw InvalidInputError("max_iterations", "must be > 0");
}

// The skeleton as key nodes (degree != 2) joined by polylines.
struct Graph {
  struct Node {
    Eigen::Vector3d p;
    double radius = 0;
    bool alive = true;
  };
  struct Branch {
    int a = -1, b = -1;                  // key nodes at the front / back
    std::vector<Eigen::Vector3d> pts;    // front to back, pts.front() at a, pts.back() at b
    bool alive = true;
    double ext_front_mm = 0, ext_back_mm = 0;  // prolonged end pieces
  };
  std::vector<Node> nodes;
  std::vector<Branch> branches;

  int degree(int n) const {
    int d = 0;
    for (const auto& br : branches)
      if (br.alive) d += (br.a == n) + (br.b == n);
    return d;
  }
  static double length(const std::vector<Eigen::Vector3d>& pts) {
    double l = 0;
    for (std::size_t i = 1; i < pts.size(); ++i) l += (pts[i] - pts[i - 1]).norm();
    return l;
  }
  // Joins the two branches at a node of degree 2 into one.
  void dissolve(int n) {
    std::vector<int> at;
    for (int i = 0; i < int(branches.size()); ++i)
      if (branches[i].alive && (branches[i].a == n || branches[i].b == n)) at.push_back(i);
    if (at.size() != 2 || at[0] == at[1]) return;
    Branch& x = branches[at[0]];
    Branch& y = branches[at[1]];
    if (x.a == x.b || y.a == y.b) return;  // loops stay as they are
    // Orient x to end at n and y to start at n.
    if (x.a == n) {
      std::reverse(x.pts.begin(), x.pts.end());
      std::swap(x.a, x.b);
      std::swap(x.ext_front_mm, x.ext_back_mm);
    }
    if (y.b == n) {
      std::reverse(y.pts.begin(), y.pts.end());
      std::swap(y.a, y.b);
      std::swap(y.ext_front_mm, y.ext_back_mm);
    }
    x.pts.insert(x.pts.end(), y.pts.begin() + 1, y.pts.end());
    x.b = y.b;
    x.ext_back_mm = y.ext_back_mm;
    y.alive = false;
    nodes[n].alive = false;
  }
};

Graph build_graph(const detail::RawSkeleton& sk, const SurfaceDistance& wall) {
  const int nv = static_cast<int>(sk.points.size());
  std::vector<std::set<int>> adj(nv);
  for (const auto& e : sk.edges)
    if (e[0] != e[1] && e[0] >= 0 && e[1] >= 0 && e[0] < nv && e[1] < nv) {
      adj[e[0]].insert(e[1]);
      adj[e[1]].insert(e[0]);
    }
  // Largest connected piece (by vertex count) only.
  std::vector<int> comp(nv, -1);
  int best = -1;
  std::size_t best_size = 0;
  for (int s = 0, id = 0; s < nv; ++s) {
    if (comp[s] >= 0 || adj[s].empty()) continue;
    std::vector<int> stack{s};
    comp[s] = id;
    std::size_t size = 0;
    while (!stack.empty()) {
      const int v = stack.back();
      stack.pop_back();
      ++size;
      for (int w : adj[v])
        if (comp[w] < 0) {
          comp[w] = id;
          stack.push_back(w);
        }
    }
    if (size > best_size) {
      best_size = size;
      best = id;
    }
    ++id;
  }
  Graph g;
  if (best < 0) return g;
  std::vector<int> key(nv, -1);
  auto make_key = [&](int v) {
    if (key[v] < 0) {
      key[v] = static_cast<int>(g.nodes.size());
      g.nodes.push_back({sk.points[v], wall.distance_mm(sk.points[v]), true});
    }
    return key[v];
  };
  for (int v = 0; v < nv; ++v)
    if (comp[v] == best && adj[v].size() != 2) make_key(v);
  if (g.nodes.empty()) {  // a pure cycle: cut it anywhere
    for (int v = 0; v < nv; ++v)
      if (comp[v] == best) {
        make_key(v);
        break;
      }
  }
  std::set<std::pair<int, int>> used;  // directed skeleton edges already walked
  for (int v = 0; v < nv; ++v) {
    if (key[v] < 0) continue;
    for (int w0 : adj[v]) {
      if (used.count({v, w0})) continue;
      Graph::Branch br;
      br.a = key[v];
      br.pts.push_back(sk.points[v]);
      int prev = v, cur = w0;
      used.insert({v, w0});
      while (true) {
        br.pts.push_back(sk.points[cur]);
        if (key[cur] >= 0) break;
        int next = -1;
        for (int w : adj[cur])
          if (w != prev) next = w;
        used.insert({cur, next});
        prev = cur;
        cur = next;
      }
      used.insert({cur, prev});
      br.b = key[cur];
      g.branches.push_back(std::move(br));
    }
  }
  return g;
}

// Removes terminal branches shorter than factor x the wall distance at their junction,
// shortest first, re-joining branches where a junction becomes an ordinary point.
std::size_t prune_spurs(Graph& g, const CenterlineOptions& o) {
  std::size_t pruned = 0;
  while (true) {
    int victim = -1;
    double victim_len = std::numeric_limits<double>::infinity();
    for (int i = 0; i < int(g.branches.size()); ++i) {
      const auto& br = g.branches[i];
      if (!br.alive || br.a == br.b) continue;
      const int da = g.degree(br.a), db = g.degree(br.b);
      int junction = -1;
      if (da == 1 && db >= 3) junction = br.b;
      if (db == 1 && da >= 3) junction = br.a;
      if (junction < 0) continue;
      const double len = Graph::length(br.pts);
      const double limit = std::max(o.spur_length_factor * g.nodes[junction].radius, o.min_branch_length_mm);
      if (len < limit && len < victim_len) {
        victim = i;
        victim_len = len;
      }
    }
    if (victim < 0) break;
    auto& br = g.branches[victim];
    const int tip = g.degree(br.a) == 1 ? br.a : br.b;
    const int junction = tip == br.a ? br.b : br.a;
    br.alive = false;
    g.nodes[tip].alive = false;
    ++pruned;
    if (g.degree(junction) == 2) g.dissolve(junction);
  }
  return pruned;
}

// Collapses internal branches shorter than factor x the larger junction radius.
std::size_t merge_bifurcations(Graph& g, const CenterlineOptions& o) {
  std::size_t merged = 0;
  bool changed = true;
  while (changed) {
    changed = false;
    for (int i = 0; i < int(g.branches.size()); ++i) {
      auto& br = g.branches[i];
      if (!br.alive || br.a == br.b) continue;
      if (g.degree(br.a) < 3 || g.degree(br.b) < 3) continue;
      const double len = Graph::length(br.pts);
      if (len >= o.merge_factor * std::max(g.nodes[br.a].radius, g.nodes[br.b].radius)) continue;
      const int keep = br.a, gone = br.b;
      const Eigen::Vector3d mid = br.pts[br.pts.size() / 2];
      br.alive = false;
      g.nodes[gone].alive = false;
      g.nodes[keep].p = mid;
      g.nodes[keep].radius = std::max(g.nodes[keep].radius, g.nodes[gone].radius);
      for (auto& other : g.branches) {
        if (!other.alive) continue;
        if (other.a == gone) other.a = keep;
        if (other.b == gone) other.b = keep;
        if (other.a == keep) other.pts.front() = mid;
        if (other.b == keep) other.pts.back() = mid;
      }
      ++merged;
      changed = true;
      if (g.degree(keep) == 2) g.dissolve(keep);
      break;
    }
  }
  return merged;
}

std::vector<Eigen::Vector3d> resample_polyline(const std::vector<Eigen::Vector3d>& pts, double step) {
  const double len = Graph::length(pts);
  const int pieces = std::max(1, static_cast<int>(std::lround(len / step)));
  std::vector<Eigen::Vector3d> out{pts.front()};
  std::size_t seg = 0;
  double seg_start = 0;
  for (int k = 1; k < pieces; ++k) {
    const double target = len * k / pieces;
    while (seg + 2 < pts.size() && seg_start + (pts[seg + 1] - pts[seg]).norm() < target) {
      seg_start += (pts[seg + 1] - pts[seg]).norm();
      ++seg;
    }
    const double span = (pts[seg + 1] - pts[seg]).norm();
    const double t = span > 0 ? std::clamp((target - seg_start) / span, 0.0, 1.0) : 0.0;
    out.push_back(pts[seg] + t * (pts[seg + 1] - pts[seg]));
  }
  out.push_back(pts.back());
  return out;
}

void smooth_polyline(std::vector<Eigen::Vector3d>& pts, int iterations, double weight) {
  if (pts.size() < 3) return;
  std::vector<Eigen::Vector3d> next = pts;
  for (int it = 0; it < iterations; ++it) {
    for (std::size_t i = 1; i + 1 < pts.size(); ++i)
      next[i] = (1 - weight) * pts[i] + weight * 0.5 * (pts[i - 1] + pts[i + 1]);
    std::swap(pts, next);
  }
}

// Moves each interior point, within the plane normal to the branch, to the local maximum of
// the wall distance (the centre of the largest inscribed sphere there): the MCF skeleton is
// only approximately medial. Pattern search with shrinking steps; displacement bounded by
// half the starting radius so a point cannot jump into a neighbouring lobe.
void recenter_polyline(std::vector<Eigen::Vector3d>& pts, const SurfaceDistance& wall) {
  if (pts.size() < 3) return;
  std::vector<Eigen::Vector3d> out = pts;
  for (std::size_t i = 1; i + 1 < pts.size(); ++i) {
    const Eigen::Vector3d t = pts[i + 1] - pts[i - 1];
    if (t.norm() < 1e-12) continue;
    const Eigen::Vector3d tn = t.normalized();
    Eigen::Vector3d u = tn.unitOrthogonal();
    Eigen::Vector3d v = tn.cross(u);
    const Eigen::Vector3d start = pts[i];
    Eigen::Vector3d p = start;
    double best = wall.distance_mm(p);
    const double limit = 0.5 * best;
    double h = 0.25 * best;
    const Eigen::Vector3d dirs[8] = {u, -u, v, -v, (u + v).normalized(), (u - v).normalized(), (-u + v).normalized(),
                                     (-u - v).normalized()};
    for (int it = 0; it < 60 && h > 0.01; ++it) {
      bool moved = false;
      for (const auto& d : dirs) {
        const Eigen::Vector3d q = p + h * d;
        if ((q - start).norm() > limit) continue;
        const double dq = wall.distance_mm(q);
        if (dq > best + 1e-9) {
          best = dq;
          p = q;
          moved = true;
          break;
        }
      }
      if (!moved) h *= 0.5;
    }
    out[i] = p;
  }
  pts = std::move(out);
}

// Prolongs a terminal end along the direction of the branch's last stretch to the surface.
double extend_end(std::vector<Eigen::Vector3d>& pts, bool at_back, double radius, double step,
                  const SurfaceDistance& closed_wall) {
  if (pts.size() < 2) return 0;
  if (!at_back) std::reverse(pts.begin(), pts.end());
  const Eigen::Vector3d end = pts.back();
  // Direction over about one radius (at least two samples) back from the end.
  const double look = std::max(radius, 2.0 * step);
  Eigen::Vector3d from = pts.front();
  double acc = 0;
  for (std::size_t i = pts.size() - 1; i > 0; --i) {
    acc += (pts[i] - pts[i - 1]).norm();
    from = pts[i - 1];
    if (acc >= look) break;
  }
  double added = 0;
  const Eigen::Vector3d dir = end - from;
  if (dir.norm() > 1e-9) {
    const auto hit = closed_wall.first_hit(end, dir.normalized());
    const double max_extension = 3.0 * radius + step;
    if (hit && hit->distance_mm > 0.25 * step && hit->distance_mm <= max_extension) {
      pts.push_back(hit->point_mm);
      added = hit->distance_mm;
    }
  }
  if (!at_back) std::reverse(pts.begin(), pts.end());
  return added;
}

}  // namespace

Centerline centerline_from_surface(const TriangleMesh& surface, const CenterlineOptions& options,
                                   CenterlineReport* report) {
  const auto t_start = Clock::now();
  validate(options);
  if (surface.faces.empty()) throw InvalidInputError("surface", "mesh has no faces");
  detail::validate_mesh(surface, "surface");
  const MeshTopology topo = analyze_topology(surface);
  if (topo.non_manifold_edges > 0) throw InvalidInputError("surface", "mesh has non-manifold edges");
  if (topo.misoriented_edges > 0) throw InvalidInputError("surface", "mesh is not consistently oriented");
  CenterlineReport rep;

  // Closed copy for the skeleton and the end prolongation; radii use the real wall.
  TriangleMesh closed = detail::keep_faces(surface, std::vector<char>(surface.faces.size(), 1));
  if (topo.boundary_edges > 0) closed = detail::close_holes(closed, options.max_hole_edges, &rep.holes_filled);
  // The skeleton contracts the surface along its normals: an inward-wound mesh (some OBJ exports)
  // would grow a skeleton outside the vessel.
  if (enclosed_volume(closed) < 0)
    for (auto& f : closed.faces) std::swap(f[1], f[2]);
  detail::McfParams mp;
  mp.quality_speed_tradeoff = options.quality_speed_tradeoff;
  mp.medially_centered_speed_tradeoff = options.medially_centered_speed_tradeoff;
  mp.min_edge_length_mm = options.min_edge_length_mm;
  mp.max_iterations = options.max_iterations;
  const detail::RawSkeleton sk = detail::mcf_skeleton(closed, mp);
  rep.seconds_skeleton = seconds_since(t_start);
  rep.skeleton_vertices = sk.points.size();
  rep.skeleton_edges = sk.edges.size();

  const SurfaceDistance wall(surface);
  const SurfaceDistance closed_wall(closed);
  Graph g = build_graph(sk, wall);
  rep.spurs_pruned = prune_spurs(g, options);
  rep.bifurcations_merged = merge_bifurcations(g, options);
  rep.spurs_pruned += prune_spurs(g, options);  // a merge can expose new spurs

  // Resample, smooth, prolong the ends.
  for (auto& br : g.branches) {
    if (!br.alive) continue;
    br.pts = resample_polyline(br.pts, std::min(options.step_mm, 0.5 * std::max(Graph::length(br.pts), 1e-9)));
    br.pts.front() = g.nodes[br.a].p;
    br.pts.back() = g.nodes[br.b].p;
    if (options.recenter) recenter_polyline(br.pts, wall);
    smooth_polyline(br.pts, options.smoothing_iterations, options.smoothing_weight);
  }
  if (options.extend_ends) {
    for (auto& br : g.branches) {
      if (!br.alive || br.a == br.b) continue;
      if (g.degree(br.a) == 1) {
        br.ext_front_mm = extend_end(br.pts, false, g.nodes[br.a].radius, options.step_mm, closed_wall);
        g.nodes[br.a].p = br.pts.front();
      }
      if (g.degree(br.b) == 1) {
        br.ext_back_mm = extend_end(br.pts, true, g.nodes[br.b].radius, options.step_mm, closed_wall);
        g.nodes[br.b].p = br.pts.back();
      }
    }
  }

  // Assemble, resample uniformly, measure radii.
  Centerline raw;
  std::vector<int> node_index(g.nodes.size(), -1);
  auto key_node = [&](int k) {
    if (node_index[k] < 0) {
      node_index[k] = static_cast<int>(raw.nodes.size());
      raw.nodes.push_back({g.nodes[k].p, 0.0});
    }
    return node_index[k];
  };
  std::vector<std::pair<double, double>> extension;
  for (const auto& br : g.branches) {
    if (!br.alive || br.pts.size() < 2) continue;
    CenterlineBranch cb;
    cb.nodes.push_back(key_node(br.a));
    for (std::size_t i = 1; i + 1 < br.pts.size(); ++i) {
      cb.nodes.push_back(static_cast<int>(raw.nodes.size()));
      raw.nodes.push_back({br.pts[i], 0.0});
    }
    cb.nodes.push_back(key_node(br.b));
    raw.branches.push_back(std::move(cb));
    extension.emplace_back(br.ext_front_mm, br.ext_back_mm);
  }
  Centerline out = raw.branches.empty() ? raw : resample(raw, options.step_mm);
  for (auto& n : out.nodes) n.radius_mm = wall.distance_mm(n.position_mm);
  // On prolonged pieces the wall distance shrinks to zero at the cap: carry the radius of
  // the first node inside the skeleton's own extent instead.
  for (std::size_t b = 0; b < out.branches.size() && b < extension.size(); ++b) {
    const auto& nodes = out.branches[b].nodes;
    std::vector<double> s(nodes.size(), 0.0);
    for (std::size_t i = 1; i < nodes.size(); ++i)
      s[i] = s[i - 1] + (out.nodes[nodes[i]].position_mm - out.nodes[nodes[i - 1]].position_mm).norm();
    const double total = s.back();
    const auto [front, back] = extension[b];
    if (front > 0) {
      std::size_t inner = 0;
      while (inner + 1 < nodes.size() && s[inner] < front - 1e-9) ++inner;
      for (std::size_t i = 0; i < inner; ++i) out.nodes[nodes[i]].radius_mm = out.nodes[nodes[inner]].radius_mm;
    }
    if (back > 0) {
      std::size_t inner = nodes.size() - 1;
      while (inner > 0 && s[inner] > total - back + 1e-9) --inner;
      for (std::size_t i = inner + 1; i < nodes.size(); ++i) out.nodes[nodes[i]].radius_mm = out.nodes[nodes[inner]].radius_mm;
    }
  }

  rep.branches = out.branches.size();
  rep.ends = out.end_nodes().size();
  rep.bifurcations = out.bifurcation_nodes().size();
  rep.total_length_mm = out.total_length_mm();
  rep.seconds_total = seconds_since(t_start);
  if (report) *report = rep;
  return out;
}

}  // namespace gwsim::geometry
