// Insertions into real vessel meshes (shared data; skipped when absent): the stEVE aortic arch
// (descending aorta -> over the arch -> each supra-aortic branch its centerlines name). A route
// follows the vessel's own centerline graph along the aorta, then the branch's curve; the wire
// (angled tip) is pushed along it as an operator would: the tip kept turned toward the lumen
// ahead, pulled back and turned when blocked, and at each fork on the way twisted toward the next
// branch (twist_toward a point 5 mm into it, trying nearby twists when that fails), then pushed
// on. A small catalogue of wires is tried per branch, as one takes another wire when one does
// not go.
// Asserts what must always hold (no wall intersection after cancellation, every joint inside the
// surface, joint limits, a clear verdict when blocked) and reaching where it is physically
// plausible; prints and records which branch was reached, with which wire, tip and twists, or
// where and why the wire stopped.
#include <gwsim/geometry/centerline_extraction.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/mesh_mask.h>
#include <gwsim/geometry/queries.h>
#include <gwsim/navigation/navigate.h>
#include <gwsim/render/render.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/segment.h>

#include <gtest/gtest.h>

#include "test_support.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <numbers>
#include <queue>
#include <string>
#include <vector>

using namespace gwsim;
using namespace gwsim::navigation;
using Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180;

// ---- polylines --------------------------------------------------------------------------------

double length(const std::vector<Vector3d>& line) {
  double s = 0;
  for (std::size_t k = 0; k + 1 < line.size(); ++k) s += (line[k + 1] - line[k]).norm();
  return s;
}
// Arclength of the point of `line` nearest to p, and the distance to it.
std::pair<double, double> locate(const std::vector<Vector3d>& line, const Vector3d& p) {
  double best = 1e300, at = 0, s = 0;
  for (std::size_t k = 0; k + 1 < line.size(); ++k) {
    const Vector3d ab = line[k + 1] - line[k];
    const double len = ab.norm();
    const double t = std::clamp((p - line[k]).dot(ab) / std::max(len * len, 1e-30), 0.0, 1.0);
    const double d = (line[k] + t * ab - p).norm();
    if (d < best) best = d, at = s + t * len;
    s += len;
  }
  return {at, best};
}
Vector3d point_at(const std::vector<Vector3d>& line, double s) {
  s = std::max(s, 0.0);
  for (std::size_t k = 0; k + 1 < line.size(); ++k) {
    const double len = (line[k + 1] - line[k]).norm();
    if (s <= len) return line[k] + (line[k + 1] - line[k]) * (s / std::max(len, 1e-30));
    s -= len;
  }
  return line.back();
}
std::vector<Vector3d> branch_polyline(const Centerline& c, std::size_t b) {
  std::vector<Vector3d> out;
  for (int id : c.branches[b].nodes) out.push_back(c.nodes[id].position_mm);
  return out;
}

// ---- routes on the centerline graph -------------------------------------------------------------

struct Fork {
  double at_mm = 0;       // arclength of the bifurcation node along the route
  int next_branch = -1;   // the branch the route takes there
};
struct Route {
  std::string name;
  std::vector<Vector3d> line;      // entry end -> target
  std::vector<int> branches;       // centerline branches traversed, in order
  std::vector<double> branch_start_mm;  // arclength where each starts
  std::vector<Fork> forks;         // bifurcations passed, in order
  int target_branch = -1;
};

// Shortest path (Dijkstra over the nodes, edge = consecutive branch nodes) from `from` to
// `to`, as the sequence of (branch, reversed) traversed. Empty when unreachable.
std::vector<std::pair<int, bool>> graph_path(const Centerline& c, int from, int to) {
  // Work on the branch graph: vertices are graph nodes (ends / bifurcations).
  std::map<int, std::vector<std::pair<int, bool>>> out;  // node -> (branch, reversed)
  for (std::size_t b = 0; b < c.branches.size(); ++b) {
    out[c.branches[b].nodes.front()].push_back({static_cast<int>(b), false});
    out[c.branches[b].nodes.back()].push_back({static_cast<int>(b), true});
  }
  std::map<int, double> dist;
  std::map<int, std::pair<int, bool>> via;
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  dist[from] = 0;
  queue.push({0, from});
  while (!queue.empty()) {
    const auto [d, n] = queue.top();
    queue.pop();
    if (d > dist[n]) continue;
    for (const auto& [b, rev] : out[n]) {
      const int m = rev ? c.branches[b].nodes.front() : c.branches[b].nodes.back();
      const double dm = d + c.branch_length_mm(b);
      if (!dist.count(m) || dm < dist[m]) dist[m] = dm, via[m] = {b, rev}, queue.push({dm, m});
    }
  }
  std::vector<std::pair<int, bool>> path;
  if (!dist.count(to)) return path;
  for (int n = to; n != from;) {
    const auto [b, rev] = via[n];
    path.push_back({b, rev});
    n = rev ? c.branches[b].nodes.back() : c.branches[b].nodes.front();
  }
  std::reverse(path.begin(), path.end());
  return path;
}

double graph_distance(const Centerline& c, int from, int to) {
  double d = 0;
  const auto path = graph_path(c, from, to);
  if (path.empty() && from != to) return std::numeric_limits<double>::infinity();
  for (const auto& [b, rev] : path) d += c.branch_length_mm(b);
  return d;
}

// The route from end node `entry_end` through `target_branch` to its far end.
Route make_route(const Centerline& c, const std::string& name, int entry_end, int target_branch) {
  const auto& tb = c.branches[target_branch];
  const double d_front = graph_distance(c, entry_end, tb.nodes.front());
  const double d_back = graph_distance(c, entry_end, tb.nodes.back());
  const bool rev = d_back < d_front;
  auto path = graph_path(c, entry_end, rev ? tb.nodes.back() : tb.nodes.front());
  path.push_back({target_branch, rev});
  Route r;
  r.name = name;
  r.target_branch = target_branch;
  const auto degrees = c.node_degrees();
  for (const auto& [b, rv] : path) {
    auto ids = c.branches[b].nodes;
    if (rv) std::reverse(ids.begin(), ids.end());
    const double start = length(r.line);
    if (!r.line.empty() && degrees[ids.front()] >= 3) r.forks.push_back({start, b});
    r.branches.push_back(b);
    r.branch_start_mm.push_back(start);
    for (int id : ids)
      if (r.line.empty() || (r.line.back() - c.nodes[id].position_mm).norm() > 1e-9) r.line.push_back(c.nodes[id].position_mm);
  }
  return r;
}

// ---- the insertion --------------------------------------------------------------------------------

struct Insertion {
  Guidewire wire;
  bool blocked = false;
  std::string verdict = "ok";
  std::vector<double> twists_deg;  // twist applied at each fork passed (offset included)
  int forks_passed = 0;
  std::string stopped_at;          // where the fork sequence failed, if it did
  double seconds = 0;
};

struct Aim {
  double route_mm;  // push until the tip is this far along the route
};

// How the operator pushes: in pieces of at most 10 mm; before each piece, with steer_ahead_mm > 0,
// the shaped tip is turned toward the lumen that far ahead along the route when it points more
// than 15 deg away from it (what one does under fluoroscopy: keep the angled tip pointing along
// the vessel, not into its wall). With recover, when a piece is blocked or the tip stops
// advancing along the route for two pieces (it buckles or folds back in a wide lumen), the wire
// is pulled back to 6 mm before where the tip last advanced, the tip turned by 90, -90, then
// 180 deg, and pushed on: at most three such recoveries at one place.
struct PushStyle {
  double steer_ahead_mm = 0;
  bool recover = false;
};

// Pushes in pieces until the tip lies `target_mm` along the route (or blocked / no progress /
// wire used up). Returns the last stats.
StepStats push_to(Navigator& nav, Guidewire& w, const Route& route, double target_mm, double limit_depth_mm,
                  const PushStyle& style) {
  StepStats st;
  int stalls = 0, recoveries = 0;
  double best_s = locate(route.line, w.joint_positions_mm.back()).first, best_depth = w.insertion_depth_mm;
  for (int it = 0; it < 200; ++it) {
    const double s_tip = locate(route.line, w.joint_positions_mm.back()).first;
    if (s_tip >= target_mm) break;
    const double left = limit_depth_mm - w.insertion_depth_mm;
    if (left <= 1e-6) break;
    const double piece = std::min({left, std::max(1.0, target_mm - s_tip), 10.0});
    if (style.steer_ahead_mm > 0) {
      const Vector3d tip = w.joint_positions_mm.back();
      const double turn = twist_toward(w, point_at(route.line, s_tip + style.steer_ahead_mm) - tip);
      if (std::abs(turn) > 15 * kDeg) {
        const Guidewire keep = w;
        if (nav.twist(w, turn).blocked()) w = keep;
      }
    }
    const Guidewire before = w;
    st = nav.push(w, piece);
    const double s_new = locate(route.line, w.joint_positions_mm.back()).first;
    if (s_new > best_s + 0.2) {
      if (s_new > best_s + 5.0) recoveries = 0;
      best_s = s_new, best_depth = w.insertion_depth_mm, stalls = 0;
    } else {
      ++stalls;
    }
    if (std::getenv("GWSIM_REAL_DEBUG")) {
      const auto [sd, dd] = locate(route.line, w.joint_positions_mm.back());
      std::printf("  push %.1f: depth %.1f tip %.1f mm along the route, %.1f from it; collisions %d, AP %d %s\n", piece,
                  w.insertion_depth_mm, sd, dd, st.collisions, st.ap_events, st.verdict.message.c_str());
    }
    if (st.limit_reached) break;
    if (style.recover && (st.blocked() || stalls >= 2) && recoveries < 3) {
      if (st.blocked()) w = before;
      const StepStats back = nav.pull(w, std::max(0.0, w.insertion_depth_mm - best_depth) + 6.0);
      const double turns_deg[] = {90.0, -90.0, 180.0};
      const Guidewire keep = w;
      if (back.blocked() || nav.twist(w, turns_deg[recoveries] * kDeg).blocked()) w = keep;
      ++recoveries;
      stalls = 0;
      st = StepStats{};
      continue;
    }
    if (st.blocked()) break;
    if (stalls >= 4) break;  // the tip does not advance along the route (buckling in a wide lumen)
  }
  return st;
}

// Route as a one-branch centerline: the Navigator's tie-break follows its tangent and, with
// target_branch 0, prefers candidates near it.
Centerline route_centerline(const Route& r) {
  Centerline c;
  c.branches.push_back({});
  c.branches[0].name = r.name;
  for (const auto& p : r.line) {
    c.branches[0].nodes.push_back(static_cast<int>(c.nodes.size()));
    c.nodes.push_back({p, 0.0});
  }
  return c;
}

struct InsertOptions {
  double entry_mm = 0;          // route arclength of the insertion point
  double lead_mm = 4;           // twist this far before a fork
  double check_mm = 10;         // success: the tip is this far past the fork ...
  double near_mm = 4;           // ... and at most this far from the route
  double aim_mm = 5;            // twist toward the route point this far past the fork
  double end_mm = 0;            // push until the tip is here along the route
  std::vector<double> offsets_deg{0, 45, -45, 90, -90, 135, -135, 180};
  PushStyle push;
};

Insertion insert(Navigator& nav, const Route& route, const WireProperties& props,
                 const InsertOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  Insertion out;
  const Vector3d p0 = point_at(route.line, o.entry_mm);
  const Vector3d d0 = (point_at(route.line, o.entry_mm + 4.0) - p0).normalized();
  Guidewire w = make_guidewire(props, p0, d0, props.segment_length_mm);
  StepStats st = nav.settle(w);
  const double limit = wire_length_mm(props) - props.segment_length_mm;
  for (std::size_t f = 0; f < route.forks.size() && !st.blocked(); ++f) {
    const Fork& fork = route.forks[f];
    if (fork.at_mm <= o.entry_mm + 1.0) continue;
    st = push_to(nav, w, route, fork.at_mm - o.lead_mm, limit, o.push);
    if (st.blocked()) break;
    const Guidewire before = w;
    bool passed = false;
    Guidewire best = w;
    double best_twist = 0;
    for (const double offset : o.offsets_deg) {
      w = before;
      const Vector3d tip = w.joint_positions_mm.back();
      const double twist = twist_toward(w, point_at(route.line, fork.at_mm + o.aim_mm) - tip) + offset * kDeg;
      st = nav.twist(w, twist);
      if (!st.blocked()) st = push_to(nav, w, route, fork.at_mm + o.check_mm, limit, o.push);
      const Vector3d t = w.joint_positions_mm.back();
      const auto [s_t, d_t] = locate(route.line, t);
      passed = !st.blocked() && s_t >= fork.at_mm + 0.5 * o.check_mm && d_t <= o.near_mm;
      best_twist = std::remainder(before.twist_rad + twist, 2 * kPi) / kDeg;
      best = w;
      if (passed) break;
    }
    w = best;
    out.twists_deg.push_back(best_twist);
    if (!passed) {
      char at[160];
      std::snprintf(at, sizeof at, "fork %zu of %zu (%.0f mm along the route, into branch %d)", f + 1,
                    route.forks.size(), fork.at_mm, fork.next_branch);
      out.stopped_at = at;
      break;
    }
    ++out.forks_passed;
  }
  if (out.stopped_at.empty() && !st.blocked()) st = push_to(nav, w, route, o.end_mm, limit, o.push);
  out.blocked = st.blocked();
  if (st.blocked()) out.verdict = to_string(st.verdict.reason) + ": " + st.verdict.message;
  out.wire = w;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

WireProperties angled_wire(int segments, double tip_deg, double theta_max_deg = 30) {
  WireProperties p;
  p.segment_length_mm = 2.0;
  p.radius_mm = 0.45;  // 0.035"
  p.theta_max_rad = theta_max_deg * kDeg;
  p.stiffness = 10;
  p.segment_count = segments;
  p.tip.shape = TipShape::Angled;
  p.tip.angle_rad = tip_deg * kDeg;
  p.tip.segments = 3;
  return p;
}

TriangleMesh outward(TriangleMesh m) {
  if (enclosed_volume(m) < 0)
    for (auto& f : m.faces) std::swap(f[1], f[2]);
  return m;
}

}  // namespace

// Knobs for looking into it: GWSIM_REAL_PNG=1 renders each final wire (front and top views) into
// the test's scratch folder; GWSIM_REAL_TARGET=1 adds the route as target branch;
// GWSIM_REAL_SHIFT=<mm> moves the entry along the route (sensitivity); GWSIM_REAL_TRIALS=1
// prints every wire tried; GWSIM_REAL_DEBUG=1 prints every push piece.
TEST(RealVessels, SteveArchFromTheDescendingAortaIntoTheSupraAorticBranches) {
  GWSIM_REQUIRE_SHARED(obj, "steve-arch/vessel_architecture_collision.obj");
  const auto t0 = std::chrono::steady_clock::now();
  const TriangleMesh wall = geometry::read_mesh(obj);
  // The file is wound inward; the skeleton needs outward normals (collision tests and the mask's
  // crossing parity do not care).
  ASSERT_LT(enclosed_volume(wall), 0);
  geometry::CenterlineReport report;
  const Centerline graph = geometry::centerline_from_surface(outward(wall), {}, &report);
  const Mask lumen = geometry::mask_from_closed_mesh(wall, 0.75);
  const geometry::SurfaceDistance surface(wall);  // exact inside test for the invariants
  const double prep_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  struct Curve {
    std::string name;
    std::vector<Vector3d> line;
    int target_branch = -1;
  };
  std::vector<Curve> curves;
  for (const char* name : {"LCCA", "RCCA", "LVA", "RVA"}) {
    GWSIM_REQUIRE_SHARED(path, std::string("steve-arch/centerlines/Centerline curve - ") + name + ".mrk.json");
    const Centerline cc = geometry::read_centerline(path);
    ASSERT_EQ(cc.branches.size(), 1u) << name;
    curves.push_back({name, branch_polyline(cc, 0), -1});
  }
  // Target branch: the graph branch nearest to most points of the curve's distal half.
  for (auto& cv : curves) {
    std::map<int, int> votes;
    const double len = length(cv.line);
    for (double s = 0.5 * len; s <= len; s += 2.0) ++votes[nearest_point(graph, point_at(cv.line, s)).branch];
    cv.target_branch = std::max_element(votes.begin(), votes.end(), [](auto& a, auto& b) { return a.second < b.second; })->first;
    std::printf("%s votes:", cv.name.c_str());
    for (auto [b, n] : votes) std::printf(" %d:%d", b, n);
    std::printf("\n");
  }
  // Entry end: the vessel end farthest along the graph from every target (the far end of the
  // descending aorta).
  int entry_end = -1;
  double entry_score = -1;
  for (int e : graph.end_nodes()) {
    double nearest = std::numeric_limits<double>::infinity();
    for (const auto& cv : curves)
      for (int n : {graph.branches[cv.target_branch].nodes.front(), graph.branches[cv.target_branch].nodes.back()})
        nearest = std::min(nearest, graph_distance(graph, e, n));
    if (std::isfinite(nearest) && nearest > entry_score) entry_score = nearest, entry_end = e;
  }
  ASSERT_GE(entry_end, 0);
  std::vector<Route> routes;
  for (const auto& cv : curves) routes.push_back(make_route(graph, cv.name, entry_end, cv.target_branch));
  // Where the routes part: the first fork at which some route takes another branch.
  double part_mm = length(routes[0].line);
  for (const auto& r : routes)
    for (std::size_t f = 0; f < r.forks.size() && f < routes[0].forks.size(); ++f)
      if (r.forks[f].next_branch != routes[0].forks[f].next_branch) {
        part_mm = std::min(part_mm, r.forks[f].at_mm);
        break;
      }
  std::printf("steve-arch: %zu triangles, centerline %zu branches / %zu ends in %.2f s, mask %lld x %lld x %lld, prep %.2f s\n",
              wall.faces.size(), report.branches, report.ends, report.seconds_total, (long long)lumen.dims[0],
              (long long)lumen.dims[1], (long long)lumen.dims[2], prep_s);
  std::printf("entry end node %d at (%.0f %.0f %.0f), %.0f mm from the nearest target; routes part %.0f mm along\n",
              entry_end, graph.nodes[entry_end].position_mm.x(), graph.nodes[entry_end].position_mm.y(),
              graph.nodes[entry_end].position_mm.z(), entry_score, part_mm);
  for (const auto& r : routes) {
    std::printf("  graph route %s: %.0f mm, target branch %d, forks:", r.name.c_str(), length(r.line), r.target_branch);
    for (const auto& f : r.forks) std::printf(" %.0f->%d", f.at_mm, f.next_branch);
    std::printf("\n");
  }
  // Enter in the descending aorta: 10 mm into the widest branch the routes share.
  double entry_mm = 0, widest = 0;
  for (std::size_t k = 0; k < routes[0].branches.size() && routes[0].branch_start_mm[k] < part_mm; ++k) {
    const auto& ids = graph.branches[routes[0].branches[k]].nodes;
    const double r_mid = graph.nodes[ids[ids.size() / 2]].radius_mm;
    if (r_mid > widest) widest = r_mid, entry_mm = routes[0].branch_start_mm[k] + 10.0;
  }
  // The skeleton of the thin supra-aortic vessels of this coarse mesh (3.6k triangles) wanders
  // (many nodes outside the lumen), the curves do not: the route follows the graph along the
  // aorta to the curve's origin, then the curve. Forks on the way: the curve's origin and every
  // graph bifurcation within 5 mm of the curve.
  std::vector<Vector3d> prefix;
  for (const auto& p : routes[0].line)
    if (locate(routes[0].line, p).first <= part_mm + 30.0) prefix.push_back(p);
  const auto bifurcations = graph.bifurcation_nodes();
  std::vector<Route> hybrid;
  for (auto& cv : curves) {
    if (locate(prefix, cv.line.back()).second < locate(prefix, cv.line.front()).second)
      std::reverse(cv.line.begin(), cv.line.end());
    const double s_join = locate(prefix, cv.line.front()).first;
    Route h;
    h.name = cv.name;
    for (const auto& p : prefix)
      if (locate(prefix, p).first < s_join - 1.0) h.line.push_back(p);
    h.line.insert(h.line.end(), cv.line.begin(), cv.line.end());
    const double s0 = locate(h.line, cv.line.front()).first;
    h.forks.push_back({s0, -1});
    std::vector<double> at;
    for (int n : bifurcations) {
      const auto [s_c, d_c] = locate(cv.line, graph.nodes[n].position_mm);
      if (d_c <= 5.0 && s_c > 3.0) at.push_back(s0 + s_c);
    }
    std::sort(at.begin(), at.end());
    for (double a : at)
      if (a - h.forks.back().at_mm > 4.0) h.forks.push_back({a, -1});
    hybrid.push_back(h);
  }
  // Where each curve leaves the others (RCCA and RVA share the brachiocephalic trunk).
  std::vector<double> diverge(curves.size(), 0.0);
  for (std::size_t r = 0; r < curves.size(); ++r)
    for (double s = 0; s < length(curves[r].line); s += 1.0) {
      const Vector3d p = point_at(curves[r].line, s);
      bool apart = true;
      for (std::size_t o = 0; o < curves.size(); ++o)
        if (o != r && locate(curves[o].line, p).second < 4.0) apart = false;
      if (apart) {
        diverge[r] = s;
        break;
      }
    }

  // A small catalogue of angled 0.035" wires tried in turn for each branch (a physician takes
  // another wire when one does not go): theta_max per 2 mm joint 15 deg first (smallest bend
  // radius l / theta_max = 7.6 mm, so the body cannot prolapse in the 20-25 mm aorta, where 30
  // deg (3.8 mm) folds back on itself), then 12 and 18; tip 60 or 45 deg over 3 joints; the tip
  // steered toward the route 10 or 20 mm ahead; twisted toward each fork 4 or 10 mm before it;
  // and when none of these goes, all again from a sheath placed 6 mm further in (the wire's
  // path in a wide lumen is sensitive to where it starts: a small change of the start gives
  // another sequence of wall contacts).
  struct Trial {
    double entry_offset_mm, theta_max_deg, tip_deg, steer_ahead_mm, lead_mm;
  };
  std::vector<Trial> catalogue;
  for (const double entry_offset : {0.0, 6.0})
    for (const double theta : {15.0, 12.0, 18.0})
      for (const double tip : {60.0, 45.0})
        for (const double ahead : {10.0, 20.0})
          for (const double lead : {4.0, 10.0}) catalogue.push_back({entry_offset, theta, tip, ahead, lead});
  const bool png = std::getenv("GWSIM_REAL_PNG") != nullptr;
  const auto png_dir = png ? gwsim::test::scratch_dir() : std::filesystem::path();
  std::map<std::string, bool> reached_by_name;
  std::string summary;
  for (std::size_t r = 0; r < hybrid.size(); ++r) {
    const Route& route = hybrid[r];
    const Centerline guide = route_centerline(route);
    NavigationOptions nopt;
    nopt.step_mm = 1.0;
    nopt.target_branch = std::getenv("GWSIM_REAL_TARGET") ? 0 : -1;
    Navigator nav(wall, lumen, &guide, nopt);
    InsertOptions io;
    const double shift = std::getenv("GWSIM_REAL_SHIFT") ? std::atof(std::getenv("GWSIM_REAL_SHIFT")) : 0.0;
    io.push.recover = true;
    const double s0 = route.forks.front().at_mm;
    io.end_mm = s0 + std::min(std::max(diverge[r], 10.0) + 30.0, length(curves[r].line) - 5.0);
    Insertion best;
    Trial used{};
    bool ok = false;
    int tried = 0;
    double s_c = 0, d_c = 0, seconds = 0;
    for (const Trial& t : catalogue) {
      ++tried;
      io.entry_mm = entry_mm + shift + t.entry_offset_mm;
      io.push.steer_ahead_mm = t.steer_ahead_mm;
      io.lead_mm = t.lead_mm;
      best = insert(nav, route, angled_wire(200, t.tip_deg, t.theta_max_deg), io);
      used = t;
      seconds += best.seconds;
      const Vector3d tip = best.wire.joint_positions_mm.back();
      std::tie(s_c, d_c) = locate(curves[r].line, tip);
      bool nearest = true;
      for (std::size_t o = 0; o < curves.size(); ++o)
        if (o != r && locate(curves[o].line, tip).second < d_c - 1e-9) nearest = false;
      ok = nearest && d_c <= 5.0 && s_c >= std::max(10.0, diverge[r] + 5.0);
      // Invariants that hold whatever happened: clear of the wall (exact test), every joint past
      // the insertion point in the lumen, joint limits, a verdict when blocked.
      const auto hits = nav.colliding_segments(best.wire);
      EXPECT_TRUE(hits.empty()) << route.name << ": segment " << hits.front() << " intersects the wall";
      for (int j = first_free_joint(best.wire); j <= best.wire.segment_count(); ++j)
        EXPECT_LT(surface.signed_distance_mm(best.wire.joint_positions_mm[j]), 0.0) << route.name << ": joint " << j << " outside the lumen";
      EXPECT_LE(max_free_joint_deviation(best.wire), best.wire.properties.theta_max_rad + 1e-9) << route.name;
      EXPECT_EQ(best.wire.segment_count(), 200);
      if (best.blocked) {
        EXPECT_NE(best.verdict.find(": blocked at segment "), std::string::npos) << best.verdict;
      }
      if (std::getenv("GWSIM_REAL_TRIALS"))
        std::printf("  %s wire %d: depth %.0f, forks %d/%zu, tip %.1f along the curve %.1f from it, stopped [%s] %s\n",
                    route.name.c_str(), tried, best.wire.insertion_depth_mm, best.forks_passed, route.forks.size(), s_c, d_c,
                    best.stopped_at.c_str(), best.verdict.substr(0, 90).c_str());
      if (ok) break;
    }
    if (png) {
      render::Scene scene;
      scene.meshes.push_back({wall, {0.85, 0.25, 0.25}, 0.2});
      scene.centerlines.push_back({guide, {0.1, 0.3, 0.9}, 2});
      scene.wires.push_back({best.wire.joint_positions_mm, 0.8, {0, 0, 0}, {}});
      render::RenderOptions ro;
      ro.views = {render::front_view(), render::top_view()};
      ro.columns = 1;
      ro.width_px = 1200;
      ro.height_px = 600;
      render::render_scene_png(png_dir / (route.name + ".png"), scene, ro);
    }
    std::string twists;
    for (double t : best.twists_deg) twists += (twists.empty() ? "" : ",") + std::to_string(static_cast<int>(std::lround(t)));
    char line[1000];
    std::snprintf(line, sizeof line,
                  "%s: %s (wire %d of %zu: theta_max %.0f deg per 2 mm, tip angled %.0f deg over 3 joints, steered %.0f mm "
                  "ahead, twisted %.0f mm before each fork; entry %.0f mm along the route in the descending aorta, r %.1f mm; depth %.0f mm; forks passed "
                  "%d/%zu, twists at the forks [%s] deg, final twist %.0f deg; tip %.1f mm along the curve, %.1f mm from it, "
                  "curve leaves the others at %.0f mm; %s%s%s; %.2f s, %.2f s for all wires tried)",
                  route.name.c_str(), ok ? "reached" : "NOT reached", tried, catalogue.size(), used.theta_max_deg,
                  used.tip_deg, used.steer_ahead_mm, used.lead_mm, io.entry_mm, widest, best.wire.insertion_depth_mm, best.forks_passed,
                  route.forks.size(), twists.c_str(), std::remainder(best.wire.twist_rad, 2 * kPi) / kDeg, s_c, d_c,
                  diverge[r], best.stopped_at.empty() ? "" : ("stopped at " + best.stopped_at + "; ").c_str(),
                  best.blocked ? "then blocked: " : "", best.verdict.c_str(), best.seconds, seconds);
    std::printf("%s\n", line);
    RecordProperty(route.name, line);
    summary += line + std::string("\n");
    reached_by_name[route.name] = ok;
  }
  // With an angled tip steered along the lumen both common carotids are reachable from the
  // descending aorta (the vertebrals, off the subclavians, are reported, not required).
  EXPECT_TRUE(reached_by_name["LCCA"]) << summary;
  EXPECT_TRUE(reached_by_name["RCCA"]) << summary;
}
