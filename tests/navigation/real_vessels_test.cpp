// Insertions into real vessel meshes (shared data; skipped when absent): the stEVE aortic arch
// (descending aorta -> each supra-aortic branch its centerlines name) and the vmtk abdominal
// aorta (inlet -> both iliac branches). Asserts what must always hold (no wall intersection,
// joint limits, a clear verdict when blocked) and reaching where it is physically plausible;
// prints and records which branch was reached with which tip and twist.
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/queries.h>
#include <gwsim/navigation/navigate.h>

#include <gtest/gtest.h>

#include "test_support.h"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

using namespace gwsim;
using namespace gwsim::navigation;
using Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;

// Lumen mask of a closed mesh: x-scanlines, inside between odd and even crossings.
Mask mask_from_closed_mesh(const TriangleMesh& mesh, double spacing_mm) {
  Vector3d lo = mesh.vertices.front(), hi = lo;
  for (const auto& v : mesh.vertices) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
  lo.array() -= 2 * spacing_mm;
  hi.array() += 2 * spacing_mm;
  Mask m;
  for (int a = 0; a < 3; ++a) m.dims[a] = static_cast<std::int64_t>(std::ceil((hi[a] - lo[a]) / spacing_mm)) + 1;
  m.spacing_mm = Vector3d::Constant(spacing_mm);
  m.origin_mm = lo;
  m.voxels.assign(m.voxel_count(), 0);
  const geometry::SurfaceDistance surface(mesh);
  std::vector<double> xs;
  for (std::int64_t k = 0; k < m.dims[2]; ++k)
    for (std::int64_t j = 0; j < m.dims[1]; ++j) {
      // Off-grid by a hair so that rays avoid mesh edges through voxel rows.
      Vector3d o(lo.x() - 1.0, lo.y() + j * spacing_mm + 1.3e-5, lo.z() + k * spacing_mm + 0.7e-5);
      xs.clear();
      while (auto h = surface.first_hit(o, Vector3d::UnitX())) {
        xs.push_back(h->point_mm.x());
        o.x() = h->point_mm.x() + 1e-7;
      }
      for (std::size_t q = 0; q + 1 < xs.size(); q += 2) {
        const auto i0 = static_cast<std::int64_t>(std::ceil((xs[q] - lo.x()) / spacing_mm));
        const auto i1 = static_cast<std::int64_t>(std::floor((xs[q + 1] - lo.x()) / spacing_mm));
        for (std::int64_t i = std::max<std::int64_t>(i0, 0); i <= std::min(i1, m.dims[0] - 1); ++i) m.at(i, j, k) = 1;
      }
    }
  return m;
}

std::vector<Vector3d> polyline(const Centerline& c) {
  std::vector<Vector3d> out;
  for (const auto& b : c.branches)
    for (int id : b.nodes)
      if (out.empty() || (out.back() - c.nodes[id].position_mm).norm() > 1e-9) out.push_back(c.nodes[id].position_mm);
  return out;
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
double length(const std::vector<Vector3d>& line) {
  double s = 0;
  for (std::size_t k = 0; k + 1 < line.size(); ++k) s += (line[k + 1] - line[k]).norm();
  return s;
}
Vector3d point_at(const std::vector<Vector3d>& line, double s) {
  for (std::size_t k = 0; k + 1 < line.size(); ++k) {
    const double len = (line[k + 1] - line[k]).norm();
    if (s <= len) return line[k] + (line[k + 1] - line[k]) * (s / std::max(len, 1e-30));
    s -= len;
  }
  return line.back();
}

struct Route {
  std::string name;
  std::vector<Vector3d> line;  // from the entry
  double diverge_mm = 0;       // arclength where it leaves the other routes
};

// Arclength along routes[r] where it is first farther than `gap_mm` from every other route.
double divergence(const std::vector<Route>& routes, std::size_t r, double gap_mm) {
  const double total = length(routes[r].line);
  for (double s = 0; s < total; s += 1.0) {
    const Vector3d p = point_at(routes[r].line, s);
    bool apart = true;
    for (std::size_t o = 0; o < routes.size() && apart; ++o)
      if (o != r && locate(routes[o].line, p).second < gap_mm) apart = false;
    if (apart) return s;
  }
  return total;
}

struct Attempt {
  bool reached = false;
  bool blocked = false;
  double twist_deg = 0;
  double tip_along_mm = 0;  // arclength of the tip on the target route
  std::string verdict;
};

// Push to `lead_mm` short of the branch's divergence, twist the tip toward the branch (helper),
// push on. Reached: the tip lies nearer the target route than any other, past the divergence.
Attempt insert_into(const TriangleMesh& wall, const Mask& lumen, const std::vector<Route>& routes, std::size_t r,
                    const WireProperties& wire, double lead_mm, double extra_twist_rad, double beyond_mm) {
  const Route& route = routes[r];
  Centerline target;  // the target route as a one-branch centerline for the tie-break guidance
  for (const auto& p : route.line) target.nodes.push_back({p, 1.0});
  target.branches.push_back({});
  for (int i = 0; i < static_cast<int>(route.line.size()); ++i) target.branches[0].nodes.push_back(i);
  NavigationOptions opt;
  opt.step_mm = 1.0;
  opt.target_branch = 0;
  Navigator nav(wall, lumen, &target, opt);
  const Vector3d p0 = point_at(route.line, 5.0), d0 = (point_at(route.line, 8.0) - p0).normalized();
  Guidewire w = make_guidewire(wire, p0, d0, wire.segment_length_mm);
  Attempt a;
  StepStats st = nav.settle(w);
  const double approach = std::max(0.0, route.diverge_mm - lead_mm - 5.0);
  if (!st.blocked()) st = nav.push(w, approach);
  if (!st.blocked()) {
    const Vector3d tip = w.joint_positions_mm.back();
    const double s_tip = locate(route.line, tip).first;
    const Vector3d aim = point_at(route.line, std::max(route.diverge_mm + 5.0, s_tip + 10.0)) - tip;
    const double twist = twist_toward(w, aim) + extra_twist_rad;
    a.twist_deg = std::remainder(w.twist_rad + twist, 2 * kPi) * 180 / kPi;
    st = nav.twist(w, twist);
  }
  if (!st.blocked()) st = nav.push(w, lead_mm + beyond_mm);
  a.blocked = st.blocked();
  a.verdict = st.blocked() ? to_string(st.verdict.reason) + ": " + st.verdict.message : "ok";
  // Invariants that hold whatever happened.
  const auto hits = nav.colliding_segments(w);
  EXPECT_TRUE(hits.empty()) << route.name << ": segment " << hits.front() << " intersects the wall";
  EXPECT_LE(max_free_joint_deviation(w), w.properties.theta_max_rad + 1e-9) << route.name;
  const Vector3d tip = w.joint_positions_mm.back();
  const auto [s_tip, d_tip] = locate(route.line, tip);
  a.tip_along_mm = s_tip;
  bool nearest = true;
  for (std::size_t o = 0; o < routes.size(); ++o)
    if (o != r && locate(routes[o].line, tip).second < d_tip - 1e-9) nearest = false;
  a.reached = nearest && s_tip > route.diverge_mm + 5.0;
  return a;
}

WireProperties arch_wire(bool angled) {
  WireProperties p;
  p.segment_length_mm = 2.0;
  p.radius_mm = 0.45;
  p.theta_max_rad = 30 * kPi / 180;
  p.stiffness = 10;
  p.segment_count = 120;
  if (angled) {
    p.tip.shape = TipShape::Angled;
    p.tip.angle_rad = 60 * kPi / 180;
    p.tip.segments = 3;
  }
  return p;
}

}  // namespace

TEST(RealVessels, SteveArchSupraAorticBranches) {
  GWSIM_REQUIRE_SHARED(obj, "steve-arch/vessel_architecture_collision.obj");
  const TriangleMesh wall = geometry::read_mesh(obj);
  const Mask lumen = mask_from_closed_mesh(wall, 0.75);
  std::vector<Route> routes;
  for (const char* name : {"LCCA", "RCCA", "LVA", "RVA"}) {
    GWSIM_REQUIRE_SHARED(path, std::string("steve-arch/centerlines/Centerline curve - ") + name + ".mrk.json");
    routes.push_back({name, polyline(geometry::read_centerline(path)), 0});
  }
  // The curves do not share a start: each runs from its origin at the arch (LCCA) or at a shared
  // brachiocephalic / subclavian trunk (RCCA, RVA) toward the head (LVA and RVA meet at the
  // basilar artery). Orient each from its arch end (the larger x here) and enter there.
  for (auto& r : routes)
    if (r.line.back().x() > r.line.front().x()) std::reverse(r.line.begin(), r.line.end());
  for (std::size_t r = 0; r < routes.size(); ++r) routes[r].diverge_mm = divergence(routes, r, 6.0);
  int reached = 0;
  std::string summary;
  for (std::size_t r = 0; r < routes.size(); ++r) {
    const double beyond = std::min(60.0, length(routes[r].line) - routes[r].diverge_mm - 10.0);
    Attempt best;
    std::string tip_name;
    for (const bool angled : {true, false}) {
      for (const double extra : {0.0, kPi / 4, -kPi / 4}) {
        if (!angled && extra != 0.0) continue;
        best = insert_into(wall, lumen, routes, r, arch_wire(angled), 20.0, extra, beyond);
        tip_name = angled ? "angled 60deg/3" : "straight";
        if (best.reached) break;
      }
      if (best.reached) break;
    }
    if (!best.reached && best.blocked) EXPECT_FALSE(best.verdict.empty());
    char line[512];
    std::snprintf(line, sizeof line, "%s: %s (tip %s, twist %.0f deg, tip %.1f mm along, diverges at %.1f mm; %s)",
                  routes[r].name.c_str(), best.reached ? "reached" : "NOT reached", tip_name.c_str(), best.twist_deg,
                  best.tip_along_mm, routes[r].diverge_mm, best.verdict.c_str());
    std::printf("%s\n", line);
    RecordProperty(routes[r].name, line);
    summary += line + std::string("\n");
    reached += best.reached;
  }
  // The common carotids leave the arch as wide vessels: at least those must be reachable.
  EXPECT_GE(reached, 2) << summary;
}
