// Push / pull / twist with collision detection, cancellation and angular propagation
// (paper sections 1.3-1.4).
#include <gwsim/core/error.h>
#include <gwsim/navigation/navigate.h>

#include "cpu_collision.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <sstream>

namespace gwsim::navigation {

std::string to_string(BlockReason reason) {
  switch (reason) {
    case BlockReason::None: return "none";
    case BlockReason::NoInsideCandidate: return "no_inside_candidate";
    case BlockReason::WireThickerThanLumen: return "wire_thicker_than_lumen";
    case BlockReason::ThetaMaxTooSmall: return "theta_max_too_small";
  }
  return "unknown";
}

namespace {

constexpr double kPi = std::numbers::pi;
// Subsets larger than this are tested through the BVH instead (same exact answer, faster).
constexpr std::size_t kMaxLinearSubset = 384;

// Nearest-voxel lookup with the same rounding as core is_inside(), inverse affine precomputed.
struct MaskLookup {
  const Mask* mask = nullptr;
  Eigen::Matrix3d inv;
  Eigen::Vector3d origin;
  explicit MaskLookup(const Mask& m) : mask(&m), inv(m.index_to_world_linear().inverse()), origin(m.origin_mm) {}
  bool inside(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d c = inv * (p - origin);
    if (!c.allFinite()) return false;
    const double x = std::floor(c.x() + 0.5), y = std::floor(c.y() + 0.5), z = std::floor(c.z() + 0.5);
    if (x < 0 || y < 0 || z < 0 || x >= mask->dims[0] || y >= mask->dims[1] || z >= mask->dims[2]) return false;
    return mask->at(static_cast<std::int64_t>(x), static_cast<std::int64_t>(y), static_cast<std::int64_t>(z)) != 0;
  }
};

Eigen::Matrix3d rotation_of(const SegmentFrame& parent, const Eigen::Vector2d& theta) {
  const Eigen::Vector3d omega = theta.x() * parent.col(0) + theta.y() * parent.col(1);
  const double a = omega.norm();
  if (a < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, omega / a).toRotationMatrix();
}

// Joint angle that turns the parent frame's t onto `dir` (minimal rotation).
Eigen::Vector2d angle_to(const SegmentFrame& parent, const Eigen::Vector3d& dir) {
  const Eigen::Vector3d axis = parent.col(2).cross(dir);
  const double s = axis.norm();
  if (s < 1e-15) {
    if (parent.col(2).dot(dir) > 0) return Eigen::Vector2d::Zero();
    return {kPi, 0.0};
  }
  const double angle = std::atan2(s, parent.col(2).dot(dir));
  const Eigen::Vector3d omega = axis * (angle / s);
  return {omega.dot(parent.col(0)), omega.dot(parent.col(1))};
}

SegmentFrame sheath_frame(const Guidewire& w) {
  SegmentFrame f;
  f.col(0) = w.insertion_normal;
  f.col(1) = w.insertion_direction.cross(w.insertion_normal);
  f.col(2) = w.insertion_direction;
  return f;
}

}  // namespace

struct Navigator::Impl {
  detail::TriangleBvh bvh;
  std::unique_ptr<CollisionDetector> detector;  // only for backend Gl
  MaskLookup mask;
  const Centerline* centerline;
  NavigationOptions opt;

  // Scratch state of the wire being worked on (positions and frames kept in sync with angles).
  std::vector<Eigen::Vector3d> p;
  std::vector<SegmentFrame> frames;
  std::vector<std::int32_t> subset;
  std::vector<int> imprinted;  // body joints that inherited tip bend in the last shift()
  Guidewire saved;

  Impl(const TriangleMesh& wall, const Mask& lumen, const Centerline* cl, const NavigationOptions& o)
      : bvh(wall), mask(lumen), centerline(cl), opt(o) {
    if (lumen.empty() || lumen.voxels.size() != lumen.voxel_count())
      throw InvalidInputError("mask", "empty or inconsistent lumen mask");
    if (!(opt.step_mm > 0) || !std::isfinite(opt.step_mm)) throw InvalidInputError("step_mm", "must be > 0");
    if (!(opt.twist_step_rad > 0) || !std::isfinite(opt.twist_step_rad))
      throw InvalidInputError("twist_step_rad", "must be > 0");
    if (!(opt.ring_step_rad > 1e-4) || opt.ring_step_rad > 0.5)
      throw InvalidInputError("ring_step_rad", "must be in (1e-4, 0.5]");
    if (!(opt.max_search_angle_rad > 0) || opt.max_search_angle_rad > kPi)
      throw InvalidInputError("max_search_angle_rad", "must be in (0, pi]");
    if (opt.ap_max_joints < 0) throw InvalidInputError("ap_max_joints", "must be >= 0");
    if (opt.target_branch >= 0 && (!cl || opt.target_branch >= static_cast<int>(cl->branches.size())))
      throw InvalidInputError("target_branch", "no such centerline branch");
    if (opt.backend == CollisionBackend::Gl) detector = make_collision_detector(CollisionBackend::Gl, wall, opt.gl);
  }

  // ---- kinematics on the scratch arrays ----
  void full_fk(const Guidewire& w) { p = forward_kinematics(w, &frames); }
  // Recompute positions/frames of segments >= j after joint j changed.
  void fk_from(const Guidewire& w, int j) {
    const int n = w.segment_count();
    const double l = w.properties.segment_length_mm;
    SegmentFrame f = j == 0 ? sheath_frame(w) : frames[j - 1];
    for (int i = j; i < n; ++i) {
      const Eigen::Vector2d& th = w.joint_angles_rad[i];
      if (th.x() != 0.0 || th.y() != 0.0) f = rotation_of(f, th) * f;
      frames[i] = f;
      p[i + 1] = p[i] + l * f.col(2);
    }
  }

  bool rounded_end(const Guidewire& w, int i) const { return opt.rounded_tip && i == w.segment_count() - 1; }
  // Part of segment i past P0, or false when it lies wholly in the sheath.
  bool segment_volume(const Guidewire& w, const std::vector<Eigen::Vector3d>& pos, int i, SegmentVolume& out) const {
    const double s0 = joint_arclength_mm(w, i), s1 = joint_arclength_mm(w, i + 1);
    if (s1 <= 1e-9) return false;
    out.start_mm = s0 >= 0 ? pos[i] : w.insertion_point_mm;
    out.end_mm = pos[i + 1];
    out.radius_mm = w.properties.radius_mm;
    out.rounded_end = rounded_end(w, i);
    return (out.end_mm - out.start_mm).norm() > 1e-9;
  }
  bool exact_collides(const Guidewire& w, const std::vector<Eigen::Vector3d>& pos, int i) const {
    SegmentVolume v;
    return segment_volume(w, pos, i, v) && bvh.collides(v);
  }
  bool detect(const Guidewire& w, int i) {
    if (!detector) return exact_collides(w, p, i);
    SegmentVolume v;
    return segment_volume(w, p, i, v) && detector->collides(v);
  }
  bool end_inside(const Guidewire& w, const Eigen::Vector3d& end, const Eigen::Vector3d& dir) const {
    if (!mask.inside(end)) return false;
    if (!opt.require_mask_margin) return true;
    const Eigen::Vector3d a = std::abs(dir.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d u = dir.cross(a).normalized(), v = dir.cross(u);
    const double r = w.properties.radius_mm;
    return mask.inside(end + r * u) && mask.inside(end - r * u) && mask.inside(end + r * v) && mask.inside(end - r * v);
  }

  void clamp_joint(const Guidewire& w, Eigen::Vector2d& th, int j) const {
    const Eigen::Vector2d rest = rest_angle(w, j);
    const Eigen::Vector2d dev = th - rest;
    const double m = dev.norm(), lim = w.properties.theta_max_rad;
    if (m > lim) th = rest + dev * (lim / m);
  }

  // ---- candidate search (paper 1.4) ----
  struct Candidate {
    Eigen::Vector3d dir{0, 0, 1};
    Eigen::Vector2d theta{0, 0};
    double bend = 0;
    double score = 0;
  };
  struct Search {
    bool found = false;       // a clear candidate (smallest ring)
    bool within = false;      // ... and its bend <= theta_max
    Candidate best;
    bool any_inside = false;  // some candidate end point inside the mask
    int tested = 0;
    int subset = 0;
  };

  double tie_score(const Eigen::Vector3d& dir, const Eigen::Vector3d& end, const Eigen::Vector3d& guide,
                   double l) const {
    double s = dir.dot(guide);
    if (centerline && opt.use_centerline_guidance && opt.target_branch >= 0) {
      // Distance from the candidate end to the target branch polyline.
      const auto& br = centerline->branches[opt.target_branch];
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k + 1 < br.nodes.size(); ++k) {
        const Eigen::Vector3d a = centerline->nodes[br.nodes[k]].position_mm;
        const Eigen::Vector3d b = centerline->nodes[br.nodes[k + 1]].position_mm;
        const Eigen::Vector3d ab = b - a;
        const double t = std::clamp((end - a).dot(ab) / std::max(ab.squaredNorm(), 1e-30), 0.0, 1.0);
        best = std::min(best, (a + t * ab - end).norm());
      }
      s -= best / l;
    }
    return s;
  }

  // The guide direction for tie-breaks at segment n (see navigate.h).
  const SegmentFrame& prev_frame_of(int n) const { return frames[n - 1]; }
  Eigen::Vector3d guide_direction(const Guidewire& w, int n) const {
    const Eigen::Vector3d& c = p[n];
    const Eigen::Vector3d prev = frames[n - 1].col(2);
    if (centerline && opt.use_centerline_guidance && !centerline->branches.empty()) {
      const CenterlinePoint cp = nearest_point(*centerline, c);
      if (cp.branch >= 0) {
        const auto& br = centerline->branches[cp.branch];
        const Eigen::Vector3d a = centerline->nodes[br.nodes[cp.segment]].position_mm;
        const Eigen::Vector3d b = centerline->nodes[br.nodes[cp.segment + 1]].position_mm;
        Eigen::Vector3d t = b - a;
        if (t.norm() > 1e-12) {
          t.normalize();
          return t.dot(prev) >= 0 ? t : Eigen::Vector3d(-t);
        }
      }
    }
    // Body segment: follow the tip (the distal wire shows where the wire is heading).
    const int last = w.segment_count();
    if (n + 1 < last) {
      const Eigen::Vector3d to_tip = p[last] - c;
      if (to_tip.norm() > 1e-9) return to_tip.normalized();
    }
    // Tip segment: continue the previous joint's deformation (same bending plane and curvature),
    // which keeps a wire in a planar bend planar instead of escaping sideways.
    const Eigen::Vector2d carry = rest_angle(w, n) + (n >= 2 ? Eigen::Vector2d(w.joint_angles_rad[n - 1] - rest_angle(w, n - 1))
                                                             : Eigen::Vector2d::Zero());
    return rotation_of(prev_frame_of(n), carry) * prev;
  }

  Search search(const Guidewire& w, int n) {
    Search out;
    const double l = w.properties.segment_length_mm, r = w.properties.radius_mm;
    const double lim = w.properties.theta_max_rad;
    const Eigen::Vector3d c = p[n];
    const SegmentFrame& parent = frames[n - 1];
    const Eigen::Vector2d rest = rest_angle(w, n);
    const SegmentFrame rest_frame = rotation_of(parent, rest) * parent;
    const Eigen::Vector3d guide = guide_direction(w, n);

    const bool ball = rounded_end(w, n);
    bvh.gather_ball(c, (ball ? l + r : std::sqrt(l * l + r * r)) * (1 + 1e-9) + 1e-9, subset);
    out.subset = static_cast<int>(subset.size());
    const bool linear = subset.size() <= kMaxLinearSubset;

    const double step = opt.ring_step_rad;
    const int rings = static_cast<int>(std::ceil(opt.max_search_angle_rad / step - 1e-9));
    std::vector<Candidate> ring;
    for (int k = 0; k <= rings; ++k) {
      const double alpha = std::min(k * step, opt.max_search_angle_rad);
      const double sa = std::sin(alpha), ca = std::cos(alpha);
      const int m = k == 0 ? 1 : std::max(6, static_cast<int>(std::ceil(2 * kPi * sa / step)));
      ring.clear();
      for (int q = 0; q < m; ++q) {
        const double beta = 2 * kPi * q / m;
        Candidate cand;
        cand.dir = ca * rest_frame.col(2) + sa * (std::cos(beta) * rest_frame.col(0) + std::sin(beta) * rest_frame.col(1));
        const Eigen::Vector3d end = c + l * cand.dir;
        if (!end_inside(w, end, cand.dir)) continue;
        out.any_inside = true;
        cand.theta = angle_to(parent, cand.dir);
        cand.bend = (cand.theta - rest).norm();
        cand.score = tie_score(cand.dir, end, guide, l);
        ring.push_back(cand);
      }
      // Within the limit first, then by score.
      std::sort(ring.begin(), ring.end(), [&](const Candidate& a, const Candidate& b) {
        const bool wa = a.bend <= lim, wb = b.bend <= lim;
        if (wa != wb) return wa;
        return a.score > b.score;
      });
      auto clear = [&](const Eigen::Vector3d& dir) {
        ++out.tested;
        const auto q = detail::CylinderQuery::make({c, c + l * dir, r, ball});
        return !(linear ? bvh.collides_subset(q, subset) : bvh.collides(q));
      };
      for (std::size_t i = 0; i < ring.size(); ++i) {
        const Candidate& cand = ring[i];
        if (!clear(cand.dir)) continue;
        out.found = true;
        out.within = cand.bend <= lim;
        out.best = cand;
        if (out.within) return out;
        // The first clear ring lies beyond theta_max, but the rings are ring_step apart: the bend
        // that clears may lie between the last blocked ring and this one, within the limit.
        // Try each clear candidate of the ring pulled back onto the limit (along the arc from the
        // rest direction), best score first, before angular propagation is asked for.
        for (std::size_t j = i; j < ring.size(); ++j) {
          if (j != i && !clear(ring[j].dir)) continue;
          Candidate on_limit;
          if (limit_projection(parent, rest, rest_frame.col(2), ring[j].dir, lim, on_limit) &&
              end_inside(w, c + l * on_limit.dir, on_limit.dir) && clear(on_limit.dir)) {
            on_limit.score = tie_score(on_limit.dir, c + l * on_limit.dir, guide, l);
            out.within = true;
            out.best = on_limit;
            return out;
          }
        }
        return out;
      }
    }
    return out;
  }

  // The direction on the arc from `rest_dir` to `dir` whose bend from rest is theta_max (just
  // inside: bisection on the arc), as a candidate. False when the arc never leaves the limit.
  static bool limit_projection(const SegmentFrame& parent, const Eigen::Vector2d& rest, const Eigen::Vector3d& rest_dir,
                               const Eigen::Vector3d& dir, double lim, Candidate& out) {
    const double arc = std::atan2(rest_dir.cross(dir).norm(), rest_dir.dot(dir));
    if (!(arc > 1e-12)) return false;
    const Eigen::Vector3d axis = rest_dir.cross(dir).normalized();
    auto at = [&](double a) { return Eigen::Vector3d(Eigen::AngleAxisd(a, axis).toRotationMatrix() * rest_dir); };
    auto bend = [&](double a) { return (angle_to(parent, at(a)) - rest).norm(); };
    if (bend(arc) <= lim) return false;
    double lo = 0, hi = arc;
    for (int it = 0; it < 30; ++it) {
      const double mid = 0.5 * (lo + hi);
      (bend(mid) <= lim ? lo : hi) = mid;
    }
    out.dir = at(lo);
    out.theta = angle_to(parent, out.dir);
    out.bend = (out.theta - rest).norm();
    return out.bend <= lim;
  }

  void set_joint(Guidewire& w, int j, const Eigen::Vector2d& th) {
    w.joint_angles_rad[j] = th;
    fk_from(w, j);
  }
  // Sets joint n to the cancellation's choice and turns joint n+1 so that segment n+1 keeps its
  // world direction (within n+1's limit): the distal wire is carried along, not swung around.
  void place(Guidewire& w, int n, const Eigen::Vector2d& th) {
    const int last = w.segment_count() - 1;
    const Eigen::Vector3d distal = n < last ? Eigen::Vector3d(frames[n + 1].col(2)) : Eigen::Vector3d::Zero();
    w.joint_angles_rad[n] = th;
    if (n < last) {
      const SegmentFrame f = rotation_of(frames[n - 1], th) * frames[n - 1];
      Eigen::Vector2d next = angle_to(f, distal);
      clamp_joint(w, next, n + 1);
      w.joint_angles_rad[n + 1] = next;
    }
    fk_from(w, n);
  }

  BlockedVerdict verdict_for(const Guidewire& w, int n, BlockReason reason, double required) const {
    BlockedVerdict v;
    v.blocked = true;
    v.reason = reason;
    v.segment = n;
    v.position_mm = p[n];
    v.required_bend_rad = required;
    if (centerline && !centerline->branches.empty()) {
      const CenterlinePoint cp = nearest_point(*centerline, p[n]);
      v.nearest_branch = cp.branch;
      v.distance_to_centerline_mm = cp.distance_mm;
      if (cp.branch >= 0) v.nearest_branch_name = centerline->branches[cp.branch].name;
    }
    std::ostringstream os;
    os << "blocked at segment " << n << " (" << p[n].x() << ", " << p[n].y() << ", " << p[n].z() << ") mm: ";
    switch (reason) {
      case BlockReason::NoInsideCandidate: os << "no direction keeps the segment end inside the lumen"; break;
      case BlockReason::WireThickerThanLumen:
        os << "every direction inside the lumen hits the wall with radius " << w.properties.radius_mm << " mm";
        break;
      case BlockReason::ThetaMaxTooSmall:
        os << "the clear direction needs a bend of " << required * 180 / kPi << " deg > theta_max "
           << w.properties.theta_max_rad * 180 / kPi << " deg, even with angular propagation";
        break;
      case BlockReason::None: break;
    }
    if (v.nearest_branch >= 0)
      os << "; nearest centerline branch " << v.nearest_branch
         << (v.nearest_branch_name.empty() ? "" : " (" + v.nearest_branch_name + ")");
    v.message = os.str();
    return v;
  }

  // Segments a..b (inclusive) clear by the exact test.
  bool range_clear(const Guidewire& w, int a, int b) const {
    for (int i = a; i <= b; ++i)
      if (exact_collides(w, p, i)) return false;
    return true;
  }

  CancellationResult cancel(Guidewire& w, int n) {
    CancellationResult res;
    res.segment = n;
    const int f = std::max(first_free_joint(w), 1);
    if (n < f || n >= w.segment_count()) throw InvalidInputError("segment", "joint " + std::to_string(n) + " is not free");
    Search s = search(w, n);
    res.candidates_tested += s.tested;
    res.subset_triangles = s.subset;
    if (s.found && s.within) {
      place(w, n, s.best.theta);
      res.cancelled = true;
      res.bend_rad = s.best.bend;
      return res;
    }
    if (!s.found) {
      res.verdict = verdict_for(w, n, s.any_inside ? BlockReason::WireThickerThanLumen : BlockReason::NoInsideCandidate, 0);
      return res;
    }
    // Angular propagation: rotate joints n-1, n-2, ... about the missing rotation's axis.
    const std::vector<Eigen::Vector2d> original(w.joint_angles_rad.begin(), w.joint_angles_rad.end());
    const double lim = w.properties.theta_max_rad;
    const double required = s.best.bend;
    Candidate desired = s.best;
    const int lowest = std::max(f, n - opt.ap_max_joints);
    int moved = 0;
    for (int m = n - 1; m >= lowest; --m) {
      const Eigen::Vector2d rest_n = rest_angle(w, n);
      const Eigen::Vector2d dev = desired.theta - rest_n;
      const Eigen::Vector2d lim_theta = rest_n + dev * (lim * (1 - 1e-9) / dev.norm());
      const Eigen::Vector3d lim_dir = rotation_of(frames[n - 1], lim_theta) * frames[n - 1].col(2);
      Eigen::Vector3d axis = lim_dir.cross(desired.dir);
      const double beta = std::atan2(axis.norm(), lim_dir.dot(desired.dir));
      if (!(beta > 1e-9)) break;
      axis.normalize();
      // Largest rotation gamma <= beta of joint m's child direction about `axis` within m's limit.
      const SegmentFrame& parent_m = frames[m - 1];
      const Eigen::Vector3d t_m = frames[m].col(2);
      const Eigen::Vector2d rest_m = rest_angle(w, m);
      auto theta_for = [&](double gamma) {
        return angle_to(parent_m, Eigen::AngleAxisd(gamma, axis).toRotationMatrix() * t_m);
      };
      auto ok = [&](double gamma) { return (theta_for(gamma) - rest_m).norm() <= lim; };
      double gamma = beta;
      if (!ok(gamma)) {
        double lo = 0, hi = beta;
        for (int it = 0; it < 20; ++it) {
          const double mid = 0.5 * (lo + hi);
          (ok(mid) ? lo : hi) = mid;
        }
        gamma = lo;
      }
      if (gamma < 1e-6) continue;
      const Eigen::Vector2d before = w.joint_angles_rad[m];
      bool accepted = false;
      for (int tries = 0; tries < 3 && !accepted; ++tries, gamma *= 0.5) {
        set_joint(w, m, theta_for(gamma));
        accepted = range_clear(w, m, n - 1);
        // Every moved joint position must stay in the lumen too.
        for (int i = m + 1; accepted && i <= n; ++i) accepted = mask.inside(p[i]);
      }
      if (!accepted) {
        set_joint(w, m, before);
        continue;
      }
      ++moved;
      Search again = search(w, n);
      res.candidates_tested += again.tested;
      if (again.found && again.within) {
        place(w, n, again.best.theta);
        res.cancelled = true;
        res.bend_rad = again.best.bend;
        res.used_ap = true;
        res.ap_joints_moved = moved;
        return res;
      }
      if (!again.found) {  // this move closed the way: undo it, try further back
        set_joint(w, m, before);
        --moved;
        continue;
      }
      desired = again.best;
    }
    // Failed: restore.
    for (int i = lowest; i < n; ++i) w.joint_angles_rad[i] = original[i];
    fk_from(w, lowest);
    res.used_ap = true;
    res.verdict = verdict_for(w, n, BlockReason::ThetaMaxTooSmall, required);
    return res;
  }

  // Moves joint j toward its rest angle as far as the distal wire stays clear (bisection).
  // True when it moved.
  bool relax_joint(Guidewire& w, int j) {
    const int n = w.segment_count();
    {
      const Eigen::Vector2d cur = w.joint_angles_rad[j], target = rest_angle(w, j);
      if ((cur - target).norm() < 1e-6) return false;
      auto clear = [&](double s) {
        set_joint(w, j, cur + s * (target - cur));
        if (!range_clear(w, j, n - 1)) return false;
        for (int i = j + 1; i <= n; ++i)
          if (!mask.inside(p[i])) return false;
        return true;
      };
      double good = 0;
      if (clear(1.0)) {
        good = 1.0;
      } else {
        double lo = 0, hi = 1;
        for (int it = 0; it < 4; ++it) {
          const double mid = 0.5 * (lo + hi);
          (clear(mid) ? lo : hi) = mid;
        }
        good = lo;
      }
      set_joint(w, j, cur + good * (target - cur));
      return good > 0;
    }
  }

  // Tip shape recovery: shaped-tip joints toward rest as far as the distal wire stays clear.
  int recover_tip(Guidewire& w) {
    int moved = 0;
    for (int j = std::max(first_free_joint(w), 1); j < w.segment_count(); ++j)
      if (rest_bend_rad(w.properties, j) != 0.0 && relax_joint(w, j)) ++moved;
    return moved;
  }
  // Elastic recovery of the tip bend the body inherited in shift(), proximal first.
  void relax_imprints(Guidewire& w) {
    const int f = std::max(first_free_joint(w), 1);
    for (int j : imprinted)
      if (j >= f && j < w.segment_count()) relax_joint(w, j);
    imprinted.clear();
  }

  // Detect and cancel every collision, proximal to distal; then tip recovery.
  bool resolve(Guidewire& w, StepStats& st) {
    full_fk(w);
    const int n = w.segment_count();
    const int f = std::max(first_free_joint(w), 1);
    using Clock = std::chrono::steady_clock;
    for (int i = f; i < n; ++i) {
      const auto t0 = Clock::now();
      const bool hit = detect(w, i);
      st.detection_ms += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      if (!hit) continue;
      ++st.collisions;
      const auto t1 = Clock::now();
      CancellationResult c = cancel(w, i);
      st.cancellation_ms += std::chrono::duration<double, std::milli>(Clock::now() - t1).count();
      if (!c.cancelled) {
        st.verdict = c.verdict;
        return false;
      }
      ++st.cancellations;
      st.cancelled_segments.push_back(i);
      if (c.used_ap) ++st.ap_events, st.ap_joints_moved += c.ap_joints_moved, st.ap_segments.push_back(i);
    }
    relax_imprints(w);
    if (opt.recover_tip_shape && w.properties.tip.shape != TipShape::Straight) st.tip_recoveries += recover_tip(w);
    w.joint_positions_mm = p;
    return true;
  }

  // Follow-the-leader shift of the deformation (theta - rest) by `delta` mm of depth change.
  void shift(Guidewire& w, double delta) {
    const int n = w.segment_count();
    const double l = w.properties.segment_length_mm;
    std::vector<Eigen::Vector2d> dev(n);
    std::vector<double> sigma(n);
    for (int i = 0; i < n; ++i) {
      sigma[i] = joint_arclength_mm(w, i);
      dev[i] = (i == 0 || sigma[i] <= 0) ? Eigen::Vector2d::Zero() : Eigen::Vector2d(w.joint_angles_rad[i] - rest_angle(w, i));
    }
    auto field = [&](double s) -> Eigen::Vector2d {
      if (s <= 0) return Eigen::Vector2d::Zero();
      const double x = (s - sigma[0]) / l;
      const int i = static_cast<int>(std::floor(x));
      if (i < 0) return Eigen::Vector2d::Zero();
      const double t = x - i;
      if (i >= n) return Eigen::Vector2d::Zero();
      // The tip is a free end (no bending moment): the deformation falls to 0 there.
      const Eigen::Vector2d next_dev = i + 1 < n ? dev[i + 1] : Eigen::Vector2d::Zero();
      return (1 - t) * dev[i] + t * next_dev;
    };
    // The rest shape along the old configuration, for the path a body joint inherits from the tip.
    auto rest_field = [&](double s) -> Eigen::Vector2d {
      if (s <= 0) return Eigen::Vector2d::Zero();
      const double x = (s - sigma[0]) / l;
      const int i = static_cast<int>(std::floor(x));
      if (i < 1 || i >= n) return Eigen::Vector2d::Zero();
      const double t = x - i;
      const Eigen::Vector2d r1 = i + 1 < n ? rest_angle(w, i + 1) : Eigen::Vector2d::Zero();
      return (1 - t) * rest_angle(w, i) + t * r1;
    };
    std::vector<Eigen::Vector2d> next(n, Eigen::Vector2d::Zero());
    imprinted.clear();
    for (int i = 1; i < n; ++i) {
      next[i] = field(sigma[i] + delta);
      // Follow-the-leader for the body: a straight joint that moves into the place the shaped tip
      // had takes the path the tip drew there (its rest bend included), so a tip that points into
      // a side branch leads the body in after it. Elastic recovery (relax_imprints) then takes
      // back as much of it as the wall allows: in a free lumen the body straightens again.
      if (rest_bend_rad(w.properties, i) == 0.0 && sigma[i] + delta > 0) {
        const Eigen::Vector2d inherited = rest_field(sigma[i] + delta);
        if (inherited.squaredNorm() > 0) {
          next[i] += inherited;
          imprinted.push_back(i);
        }
      }
    }
    w.insertion_depth_mm = std::clamp(w.insertion_depth_mm + delta, 0.0, wire_length_mm(w.properties));
    for (int i = 1; i < n; ++i) {
      if (joint_arclength_mm(w, i) <= 1e-9) {
        w.joint_angles_rad[i].setZero();
        continue;
      }
      Eigen::Vector2d th = rest_angle(w, i) + next[i];
      clamp_joint(w, th, i);
      w.joint_angles_rad[i] = th;
    }
    w.joint_angles_rad[0].setZero();
  }

  void check_wire(const Guidewire& w) const {
    if (w.segment_count() != w.properties.segment_count || w.segment_count() < 2)
      throw InvalidInputError("wire", "joint_angles_rad size differs from properties.segment_count");
    if (!(w.insertion_depth_mm >= 0) || w.insertion_depth_mm > wire_length_mm(w.properties) + 1e-9)
      throw InvalidInputError("wire.insertion_depth_mm", "outside 0..wire length");
    if (std::abs(w.insertion_direction.norm() - 1) > 1e-6 || std::abs(w.insertion_normal.norm() - 1) > 1e-6 ||
        std::abs(w.insertion_direction.dot(w.insertion_normal)) > 1e-6)
      throw InvalidInputError("wire", "insertion_direction/insertion_normal must be orthonormal (use make_guidewire)");
  }

  StepStats move(Guidewire& w, double length, double sign) {
    check_wire(w);
    if (!std::isfinite(length) || length < 0) throw InvalidInputError("length_mm", "must be finite and >= 0");
    StepStats st;
    const double step = std::min(opt.step_mm, w.properties.segment_length_mm);
    double remaining = length;
    while (remaining > 1e-12) {
      const double room = sign > 0 ? wire_length_mm(w.properties) - w.insertion_depth_mm : w.insertion_depth_mm;
      double delta = std::min({step, remaining, room});
      if (delta <= 1e-12) {
        st.limit_reached = true;
        break;
      }
      saved = w;
      shift(w, sign * delta);
      if (!resolve(w, st)) {
        w = saved;
        break;
      }
      remaining -= delta;
      st.moved_mm += sign * delta;
      ++st.substeps;
    }
    update_positions(w);
    return st;
  }

  StepStats rotate(Guidewire& w, double angle) {
    check_wire(w);
    if (!std::isfinite(angle)) throw InvalidInputError("angle_rad", "must be finite");
    StepStats st;
    double remaining = angle;
    while (std::abs(remaining) > 1e-12) {
      const double d = std::clamp(remaining, -opt.twist_step_rad, opt.twist_step_rad);
      saved = w;
      const int n = w.segment_count();
      const int f = std::max(first_free_joint(w), 1);
      std::vector<Eigen::Vector2d> dev(n);
      for (int i = f; i < n; ++i) dev[i] = w.joint_angles_rad[i] - rest_angle(w, i);
      w.twist_rad += d;
      for (int i = f; i < n; ++i) {
        Eigen::Vector2d th = rest_angle(w, i) + dev[i];
        clamp_joint(w, th, i);
        w.joint_angles_rad[i] = th;
      }
      if (!resolve(w, st)) {
        w = saved;
        break;
      }
      remaining -= d;
      st.twisted_rad += d;
      ++st.substeps;
    }
    update_positions(w);
    return st;
  }
};

Navigator::Navigator(const TriangleMesh& wall, const Mask& lumen, const Centerline* centerline,
                     const NavigationOptions& options)
    : impl_(std::make_unique<Impl>(wall, lumen, centerline, options)) {}
Navigator::~Navigator() = default;

const NavigationOptions& Navigator::options() const { return impl_->opt; }
std::string Navigator::backend_name() const { return impl_->detector ? impl_->detector->name() : "cpu"; }

StepStats Navigator::push(Guidewire& wire, double length_mm) { return impl_->move(wire, length_mm, +1.0); }
StepStats Navigator::pull(Guidewire& wire, double length_mm) { return impl_->move(wire, length_mm, -1.0); }
StepStats Navigator::twist(Guidewire& wire, double angle_rad) { return impl_->rotate(wire, angle_rad); }

StepStats Navigator::settle(Guidewire& wire) {
  impl_->check_wire(wire);
  StepStats st;
  impl_->saved = wire;
  if (!impl_->resolve(wire, st)) wire = impl_->saved;
  update_positions(wire);
  return st;
}

bool Navigator::segment_collides(const Guidewire& wire, int segment) const {
  if (segment < 0 || segment >= wire.segment_count()) throw InvalidInputError("segment", "out of range");
  const auto pos = forward_kinematics(wire);
  return impl_->exact_collides(wire, pos, segment);
}

std::vector<int> Navigator::colliding_segments(const Guidewire& wire) const {
  const auto pos = forward_kinematics(wire);
  std::vector<int> out;
  for (int i = first_inside_segment(wire); i < wire.segment_count(); ++i)
    if (impl_->exact_collides(wire, pos, i)) out.push_back(i);
  return out;
}

CancellationResult Navigator::cancel_collision(Guidewire& wire, int segment) {
  impl_->check_wire(wire);
  impl_->full_fk(wire);
  CancellationResult r = impl_->cancel(wire, segment);
  wire.joint_positions_mm = impl_->p;
  return r;
}

}  // namespace gwsim::navigation
