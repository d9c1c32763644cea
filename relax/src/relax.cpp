// Home-spring relaxation: primal-dual interior point in joint-position space with a banded KKT
// system (CHOLMOD).
// The formulation is documented in relax.h.

#include <gwsim/relax/relax.h>

#include <gwsim/core/error.h>

#include "kkt_system.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>

namespace gwsim::relax {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

std::string to_string(RelaxStatus s) {
  switch (s) {
    case RelaxStatus::Converged: return "converged";
    case RelaxStatus::MaxIterations: return "max_iterations";
    case RelaxStatus::LineSearchFailed: return "line_search_failed";
    case RelaxStatus::NothingToRelax: return "nothing_to_relax";
  }
  return "unknown";
}

namespace {

// ---------------------------------------------------------------------------------------------
// Joint energy as a function of the squared chord u = |t_i - R_i t_{i-1}|^2:
// G(u) = 1/2 k theta(u)^2 + 1/2 k_h l^2 u, theta = 2 asin(sqrt(u) / 2).
struct ChordEnergy {
  double k = 0, kh_l2 = 0;
  // Beyond a bend of 3 rad theta/sin(theta) blows up; the model (never the exact energy of an
  // iterate, whose bends stay below theta_max < pi) continues G quadratically there.
  static constexpr double kThetaCap = 3.0;

  static void h_derivs(double theta, double& h1, double& h2) {
    if (theta < 1e-3) {
      h1 = 1.0 + theta * theta / 6.0;
      h2 = 1.0 / 6.0 + theta * theta / 15.0;
    } else {
      const double s = std::sin(theta), c = std::cos(theta);
      h1 = theta / s;
      h2 = (s - theta * c) / (2.0 * s * s * s);
    }
  }
  // G'(u), G''(u).
  void derivs(double u, double& g1, double& g2) const {
    const double uc = 2.0 - 2.0 * std::cos(kThetaCap);
    double h1, h2;
    if (u <= uc) {
      const double theta = 2.0 * std::asin(std::min(1.0, std::sqrt(std::max(u, 0.0)) / 2.0));
      h_derivs(theta, h1, h2);
    } else {
      h_derivs(kThetaCap, h1, h2);
      h1 += h2 * (u - uc);
    }
    g1 = 0.5 * k * h1 + 0.5 * kh_l2;
    g2 = 0.5 * k * h2;
  }
};

// Rotation taking t_{i-1} to its rest direction: rest angle (2-vector in the frame e1, e2).
Mat3 rest_rotation(const Eigen::Vector2d& rest, const Vec3& e1, const Vec3& e2) {
  const Vec3 rho = rest.x() * e1 + rest.y() * e2;
  const double a = rho.norm();
  if (a < 1e-15) return Mat3::Identity();
  return Eigen::AngleAxisd(a, rho / a).toRotationMatrix();
}

Mat3 joint_rotation(const Mat3& frame, const Vec3& omega) {
  const double a = omega.norm();
  if (a < 1e-15) return Mat3::Identity();
  return Eigen::AngleAxisd(a, omega / a).toRotationMatrix();
}

// ---------------------------------------------------------------------------------------------
struct Problem {
  const navigation::Guidewire* wire = nullptr;
  int N = 0;  // segments
  int f = 0;  // first free joint: p_0..p_f fixed, p_{f+1}..p_N free
  int n = 0;  // free positions N - f
  double l = 0, r = 0, k = 0, kh = 0, theta_max = 0;
  std::vector<Eigen::Vector2d> rest;  // size N, rest angle of joint i ([0] = 0)
  bool shaped = false;                // some joint has a nonzero rest angle
  Mat3 sheath_frame;
  ChordEnergy chord;
  double u_max = 0;    // chord^2 at theta_max
  double s_theta = 0;  // scale of the angle row, l / (2 sqrt(u_max)): about mm
};

// Exact energies of a configuration, and the frozen rest rotations for the Newton model.
struct ExactState {
  double bending = 0, home = 0;
  double angle_excess = 0;    // max over free joints of |theta - rest| - theta_max (may be < 0)
  std::vector<Mat3> rest_rot;  // size N, rest rotation of joint i (identity when straight)
  std::vector<double> excess;  // size N, |theta_i - rest_i| - theta_max (free joints; -inf otherwise)
  std::vector<double> bend;    // size N, the bend constraint's value of joint i (free joints; -inf otherwise)
  double total() const { return bending + home; }
};

void exact_energy(const Problem& pb, const std::vector<Vec3>& P, bool need_rot, ExactState& out) {
  const int N = pb.N;
  const double l = pb.l;
  out.bending = out.home = 0;
  out.angle_excess = -std::numeric_limits<double>::infinity();
  // Sized once: joint 0's (and a straight wire's every) rest rotation is the identity, and a
  // shaped tip's others are all set below (a trial of a 1000-segment wire rewrote 72 kB here).
  if (need_rot && out.rest_rot.size() != static_cast<std::size_t>(N)) out.rest_rot.assign(N, Mat3::Identity());
  const int first_checked = std::max(pb.f, 1);
  // Joints before first_checked stay at -inf; every later one is set below.
  if (out.excess.size() != static_cast<std::size_t>(N)) {
    out.excess.assign(N, -std::numeric_limits<double>::infinity());
    out.bend.assign(N, -std::numeric_limits<double>::infinity());
  }
  // The chord form of |theta - rest| <= theta_max (the T rows), once per configuration: merit,
  // admissibility and the trial bounds all read it.
  auto set_excess = [&](int i, double excess) {
    out.excess[i] = excess;
    out.angle_excess = std::max(out.angle_excess, excess);
    const double dev = excess + pb.theta_max;
    out.bend[i] = pb.s_theta * ((2.0 - 2.0 * std::cos(std::min(dev, 3.0))) - pb.u_max);
  };
  if (!pb.shaped) {
    Vec3 prev = (P[1] - P[0]).normalized();
    for (int i = 1; i < N; ++i) {
      const Vec3 t = (P[i + 1] - P[i]).normalized();
      const double theta = std::atan2(prev.cross(t).norm(), prev.dot(t));
      out.bending += 0.5 * pb.k * theta * theta;
      out.home += 0.5 * pb.kh * l * l * (t - prev).squaredNorm();
      if (i >= first_checked) set_excess(i, theta - pb.theta_max);
      prev = t;
    }
    return;
  }
  // Shaped tip: carry the twist-free frame exactly as navigation::angles_from_positions does.
  Mat3 F = pb.sheath_frame;
  Vec3 prev_t = F.col(2);
  for (int i = 0; i < N; ++i) {
    const Vec3 t = (P[i + 1] - P[i]).normalized();
    const Vec3 axis = F.col(2).cross(t);
    const double s = axis.norm();
    Eigen::Vector2d theta(0, 0);
    Vec3 omega(0, 0, 0);
    if (s >= 1e-15) {
      omega = axis * (std::atan2(s, F.col(2).dot(t)) / s);
      theta = {omega.dot(F.col(0)), omega.dot(F.col(1))};
    }
    if (i >= 1) {
      const Eigen::Vector2d dev = theta - pb.rest[i];
      out.bending += 0.5 * pb.k * dev.squaredNorm();
      const Mat3 R = rest_rotation(pb.rest[i], F.col(0), F.col(1));
      out.home += 0.5 * pb.kh * l * l * (t - R * prev_t).squaredNorm();
      if (need_rot) out.rest_rot[i] = R;
      if (i >= first_checked) set_excess(i, dev.norm() - pb.theta_max);
    }
    if (s >= 1e-15) F = joint_rotation(F, omega) * F;
    prev_t = t;
  }
}

// ---------------------------------------------------------------------------------------------
// A segment's interior maximum at a crease of the wall: the one-sided gradients' difference (the
// side rising towards the crease less the falling one) and that of their slopes along the segment,
// d/ds with s in [0, 1] (dm > 0), and the rising side's slope. dm = 0: not a crease (a smooth
// maximum, or one the search did not refine). Along the segment the crease lies where the two
// sides meet: a move of the segment shifts it by -dg . dq / dm, and the maximum rises with the
// side that climbs to it, which the value at a frozen parameter does not see.
struct Crease {
  Vec3 dg = Vec3::Zero();
  double dm = 0, m_rise = 0;
};

// Wall values along the free part of the chain.
struct WallState {
  std::vector<double> joint_d;  // index j - f, j = f..N (j = f is fixed: only bounds segment f)
  std::vector<Vec3> joint_g;
  std::vector<int> joint_feature;  // what the wall found nearest the joint (WallDistance::hessian_in)
  std::vector<double> seg_max;     // largest wall value over segment a (ends included)
  std::vector<char> seg_interior;  // that largest value lies strictly inside the segment
  std::vector<double> seg_s, seg_d;  // where (segment parameter) and what, when interior
  std::vector<Vec3> seg_g;           // gradient there
  std::vector<Crease> seg_crease;    // and its crease
  // Further interior maxima (other creases under the same segment) that come near the wall.
  // Index x * n + a, x < kExtraCreases.
  std::vector<char> seg2_found;
  std::vector<double> seg2_s, seg2_d;
  std::vector<Vec3> seg2_g;
  std::vector<Crease> seg2_crease;
  // The wall values at the parameters of the further maxima the barrier models (`frozen_s2`
  // given to eval_walls; -inf where none): each such constraint is a fixed point of the segment
  // between two models, so its value stays continuous along a line search.
  std::vector<double> s2_d;
};

// The wall as the solver sees it: exact within `depth` of the wall, max(distance, -depth) deeper
// (WallDistance::evaluate_near_wall). Every constraint lives near the wall, and far from it a
// mesh distance costs a walk over the many faces at about the same distance.
// Queries near segment a of the free chain go through that segment's neighbourhood (when the
// solver keeps them), re-centred on the segment's midpoint whenever it no longer covers both ends:
// the same answers, from a few candidates instead of the global search. The previous segment's
// neighbourhood, one segment length away when both were re-centred for the same trial, is where
// the gather starts from when the segment's own old one is far.
struct NearWall {
  const WallDistance& wall;
  double depth_mm;
  std::vector<WallNeighbourhood>* hoods = nullptr;  // one per free segment; null: global queries
  double hood_radius_mm = 0;
  double evaluate(const Vec3& p, Vec3* gradient) const { return wall.evaluate_near_wall(p, gradient, depth_mm); }
  double evaluate(const Vec3& p, Vec3* gradient, int segment, int* feature = nullptr) const {
    if (hoods == nullptr || segment < 0) {
      if (feature) *feature = -1;
      return evaluate(p, gradient);
    }
    return wall.evaluate_near_wall_in((*hoods)[segment], p, gradient, depth_mm, feature);
  }
  void prepare(int segment, const Vec3& p0, const Vec3& p1) const {
    if (hoods == nullptr) return;
    WallNeighbourhood& h = (*hoods)[segment];
    if (h.radius_mm == hood_radius_mm && h.covers(p0) && h.covers(p1)) return;
    wall.gather(0.5 * (p0 + p1), hood_radius_mm, h, segment > 0 ? &(*hoods)[segment - 1] : nullptr);
  }
  // A bound on the slope of the wall values along p0-p1 (per mm of travel): the segment's
  // neighbourhood's when it covers the segment (the values there come from its candidates), else
  // the wall's.
  double slope_bound(int segment, const Vec3& p0, const Vec3& p1) const {
    if (hoods != nullptr && segment >= 0) {
      const WallNeighbourhood& h = (*hoods)[segment];
      if (h.covers(p0) && h.covers(p1)) return h.key_slope;
    }
    return wall.max_slope();
  }
  // `feature`: -1, or what evaluate() found at this same p.
  Mat3 hessian(const Vec3& p, int segment, int feature = -1) const {
    if (hoods == nullptr || segment < 0) return wall.hessian(p);
    return wall.hessian_in((*hoods)[segment], p, feature);
  }
};

// Insertion sort for the few samples of one segment (std::sort's threshold of 16 makes GCC 12
// warn about the array of 8 it never overruns).
template <class It, class Less>
void small_sort(It first, It last, Less less) {
  for (It i = first; i != last; ++i)
    for (It j = i; j != first && less(*j, *(j - 1)); --j) std::iter_swap(j, j - 1);
}

// Largest wall values along p0-p1 strictly inside the segment: the parabola through s = 0, 1/2, 1
// and its vertex; a segment that a slope bound on those samples cannot keep below `near_level`
// (wall values above it are near the wall) is sampled at 8 intervals (values and slopes; 16 were
// no more robust on the reproduce stress grid and twice the cost on the helix) and every
// rise-to-fall between samples that can matter refined, as the parabola misses creases of the
// wall (a tube around a polyline has one at every node on the inner side of a bend, a mesh at
// every edge) and bumps shorter than the segment. Every segment that may come near the wall is
// searched so: skipping those whose three samples looked convex (a former shortcut) made the
// search depend on which side of that test a point fell, so a crease found at a trial a hair
// from the iterate had been missed at the iterate itself, and no step was acceptable
// (BeamAdapter's coarse mesh: 11 of 147 reproduce runs ended so; 1 with the slope bound below).
// Intervals that show no rise-to-fall but a crease are halved in search of a hidden one, and a
// `hint` (a parameter where a trial found a peak) is bracketed on its own (both below).
// Returns how many interior maxima above the ends it found (0 .. 1 + kExtraCreases): peaks[0]
// the largest, then further distinct local maxima above `near_level`, highest first (several
// creases under one segment can all reach the wall). Each peak carries the
// gradient of the maximum (Danskin): at a crease the one-sided gradients differ, and that of the
// maximum is their combination that is stationary along the segment.
struct Peak {
  double s = 0.5, d = -std::numeric_limits<double>::infinity();
  Vec3 g = Vec3::Zero();
  Crease crease;  // where the refinement ended on a crease
};
constexpr int kExtraCreases = 2;  // creases modelled under one segment besides its largest value
constexpr double kHintSpacing = 1e-3;  // of the segment: peaks this close are one (hinted searches)
constexpr int kHiddenDepth = 3;  // halvings of a sample interval searched for a hidden peak
using Peaks = std::array<Peak, 1 + kExtraCreases>;
// Set field by field where it is taken (interior_max's arrays of them are never cleared).
struct Sample {
  double s, d, m;  // parameter, wall value, slope d/ds
  Vec3 g;
};
Peak peak_at(const Sample& x) { return {x.s, x.d, x.g, Crease{}}; }

int interior_max(const NearWall& wall, int segment, const Vec3& p0, const Vec3& p1, double d0, double d1,
                 const Vec3& g0, const Vec3& g1, double near_level, Peaks& peaks,
                 double hint = std::numeric_limits<double>::quiet_NaN()) {
  constexpr int K = 8;
  const Vec3 e = p1 - p0;
  auto at = [&](double s) {
    Sample x;
    x.s = s;
    x.d = wall.evaluate(p0 + s * e, &x.g, segment);
    x.m = x.g.dot(e);
    return x;
  };
  const Sample first{0.0, d0, g0.dot(e), g0}, last{1.0, d1, g1.dot(e), g1};
  const Sample mid = at(0.5);
  Peak best = peak_at(mid);
  const double A = 2 * d0 - 4 * mid.d + 2 * d1, B = -3 * d0 + 4 * mid.d - d1;
  if (A < 0) {
    const double s = -B / (2 * A);
    if (s > 0.02 && s < 0.98 && std::abs(s - 0.5) > 1e-3) {
      const Sample x = at(s);
      if (x.d > best.d) best = peak_at(x);
    }
  }
  // The brackets', the hidden ones' (below), the hint's: entries below n_found only, in a buffer
  // reused across calls (initialising its 16 peaks cost 0.7% of a relaxation).
  thread_local std::array<Peak, 2 * K> found;
  int n_found = 0;
  auto add_found = [&](const Peak& p) {
    if (p.d > best.d) best = p;
    if (n_found < static_cast<int>(found.size())) found[n_found++] = p;
  };
  double hinted_s = std::numeric_limits<double>::quiet_NaN();
  // Between two samples h apart, a wall value of slope at most L cannot rise above their mean +
  // L h / 2: only a segment that cannot be ruled out so is searched (the halves' bound, not the
  // samples alone: a crease 0.09 mm above the three samples of a 4 mm segment was missed at an
  // iterate and found at a trial a hair away, and no step was acceptable).
  // L: the wall's slope bound (NearWall::slope_bound) per unit of s.
  const double L = wall.slope_bound(segment, p0, p1) * e.norm(), Lh = 0.5 * L;
  if (std::max({best.d, d0, d1}) > near_level || 0.5 * (d0 + mid.d + Lh) > near_level ||
      0.5 * (mid.d + d1 + Lh) > near_level) {
    std::array<Sample, K + 1> v;
    v[0] = first;
    v[K] = last;
    for (int k = 1; k < K; ++k) v[k] = k == K / 2 ? mid : at(static_cast<double>(k) / K);
    // A peak bracketed by a rising and a falling sample: the crossing of their tangents (exact
    // for a crease between two straight pieces, superlinear for smooth ones), safeguarded by
    // bisection, until the bracket is below 1e-7 mm of travel. The last rising / falling
    // samples give the one-sided gradients.
    const double stop_width = 1e-7 / std::max(e.norm(), 1e-12);
    auto refine = [&](Sample lo, Sample hi) {
      Peak local = peak_at(lo.d >= hi.d ? lo : hi);
      for (int it = 0; it < 30 && hi.s - lo.s > stop_width; ++it) {
        double s = (hi.d - lo.d + lo.m * lo.s - hi.m * hi.s) / (lo.m - hi.m);
        const double w = hi.s - lo.s;
        if (!(s > lo.s + 0.05 * w && s < hi.s - 0.05 * w)) s = 0.5 * (lo.s + hi.s);
        const Sample x = at(s);
        if (x.d > local.d) local = peak_at(x);
        if (x.m > 0) lo = x;
        else if (x.m < 0) hi = x;
        else return local;  // stationary: a smooth maximum, its own gradient
      }
      const double lambda = -hi.m / (lo.m - hi.m);
      local.g = lambda * lo.g + (1 - lambda) * hi.g;
      local.crease = {lo.g - hi.g, lo.m - hi.m, lo.m};
      return local;
    };
    // Every rise-to-fall between neighbouring samples holds a local maximum (a crease can hide
    // between samples whose values do not show it). Refined in order of their upper bound, and
    // only while that bound can still matter.
    struct Bracket {
      int k;
      double upper;
    };
    std::array<Bracket, K> brackets;
    int count = 0;
    for (int k = 0; k < K; ++k)
      if (v[k].m > 0 && v[k + 1].m < 0)
        brackets[count++] = {k, 0.5 * (v[k].d + v[k + 1].d + L / K)};
    small_sort(brackets.begin(), brackets.begin() + count,
              [](const Bracket& a, const Bracket& b) { return a.upper > b.upper || (a.upper == b.upper && a.k < b.k); });
    for (int i = 0; i < count; ++i) {
      if (!(brackets[i].upper > near_level)) break;
      add_found(refine(v[brackets[i].k], v[brackets[i].k + 1]));
    }
    // An interval without a rise-to-fall can hide a peak too, where the value falls and rises
    // again between its ends (on the generated phantom's mesh a peak 4 um past the wall lay
    // between two samples 0.44 mm apart that both rose, and the relaxed wire stayed there). Its
    // ends then cannot be those of one convex piece: one end's value lies below the other end's
    // tangent (a crease of a tube, where capsules meet; the curved distance to a mesh's edges).
    // Such an interval that can come near the wall is halved, at most kHiddenDepth times, and
    // every rise-to-fall that shows refined.
    struct Span {
      Sample lo, hi;
      int depth;
    };
    std::array<Span, 2 * kHiddenDepth + 2> stack;
    auto creased = [](const Sample& lo, const Sample& hi) {
      const double w = hi.s - lo.s, tol = 1e-12 + 1e-9 * (std::abs(lo.m) + std::abs(hi.m)) * w;
      return hi.d < lo.d + lo.m * w - tol || lo.d < hi.d - hi.m * w - tol;
    };
    for (int k = 0; k < K; ++k) {
      if (v[k].m > 0 && v[k + 1].m < 0) continue;  // a bracket, above
      int top = 0;
      stack[top++] = {v[k], v[k + 1], kHiddenDepth};
      while (top > 0) {
        const Span sp = stack[--top];
        if (!(0.5 * (sp.lo.d + sp.hi.d + L * (sp.hi.s - sp.lo.s)) > near_level)) continue;
        if (sp.depth < kHiddenDepth && sp.lo.m > 0 && sp.hi.m < 0) {
          add_found(refine(sp.lo, sp.hi));
          continue;
        }
        if (sp.depth == 0 || !creased(sp.lo, sp.hi)) continue;
        const Sample x = at(0.5 * (sp.lo.s + sp.hi.s));
        if (x.d > best.d) best = peak_at(x);
        stack[top++] = {x, sp.hi, sp.depth - 1};
        stack[top++] = {sp.lo, x, sp.depth - 1};
      }
    }
    // No sample above the largest value found (a peak near it was missed: it is at least that).
    for (int k = 1; k < K; ++k)
      if (v[k].d > best.d) best = peak_at(v[k]);
    // A peak that a trial found at `hint`, where the samples above may bracket it together with a
    // nearby lower one and refine that instead (two creases microns apart under one segment of a
    // faceted mesh): bracketed on its own, as narrowly as its slopes allow.
    if (hint > 0 && hint < 1) {
      for (const double w : {1e-3, 4e-3, 0.5 / K}) {
        const Sample lo = hint - w > 0 ? at(hint - w) : first, hi = hint + w < 1 ? at(hint + w) : last;
        if (!(lo.m > 0 && hi.m < 0)) continue;
        const Peak p = refine(lo, hi);
        add_found(p);
        hinted_s = p.s;
        break;
      }
    }
  }
  const double ends = std::max(d0, d1);
  if (!(best.d > ends) || best.s <= 0.0 || best.s >= 1.0) return 0;
  peaks[0] = best;
  // Further distinct local maxima near the wall, highest first.
  small_sort(found.begin(), found.begin() + n_found, [](const Peak& a, const Peak& b) { return a.d > b.d || (a.d == b.d && a.s < b.s); });
  int out = 1;
  for (int i = 0; i < n_found && out < 1 + kExtraCreases; ++i) {
    const Peak& p = found[i];
    if (!(p.d > ends && p.d > near_level) || p.s <= 0.0 || p.s >= 1.0) continue;
    bool distinct = true;
    for (int j = 0; j < out; ++j) {
      // The hinted peak is told apart from its neighbours by a finer spacing (it was found on its own).
      const double apart = p.s == hinted_s || peaks[j].s == hinted_s ? kHintSpacing : 1.0 / K;
      distinct = distinct && std::abs(p.s - peaks[j].s) > apart;
    }
    if (distinct) peaks[out++] = p;
  }
  return out;
}

// Wall values above this are near the wall (mm): where a segment's search looks for peaks.
double near_wall_level(const Problem& pb) { return -pb.r - 0.02 * pb.l; }

// The neighbourhood joint a's queries go through: that of the segment it starts (the last joint:
// of the one it ends).
int joint_hood(const Problem& pb, int a) { return std::min(a, pb.n - 1); }

// Joint a's wall value and gradient at P, through its neighbourhood (joint_hood), which must be
// prepared for P.
void eval_joint(const Problem& pb, const NearWall& wall, const std::vector<Vec3>& P, WallState& ws, int a) {
  ws.joint_d[a] = wall.evaluate(P[pb.f + a], &ws.joint_g[a], joint_hood(pb, a), &ws.joint_feature[a]);
}

// Segment a's entries of ws (its interior search), from its joints' values in ws, already
// evaluated at P.
void eval_segment(const Problem& pb, const NearWall& wall, const std::vector<Vec3>& P, WallState& ws, int a,
                  const std::vector<double>* frozen_s2, const std::vector<double>* hints) {
  const int n = pb.n, f = pb.f;
  const double d0 = ws.joint_d[a], d1 = ws.joint_d[a + 1];
  const Vec3& p0 = P[f + a];
  const Vec3 e = P[f + a + 1] - p0;
  ws.seg_max[a] = std::max(d0, d1);
  ws.seg_interior[a] = 0;
  ws.seg_s[a] = 0.5;
  Peaks peaks;
  const int found = interior_max(wall, a, p0, P[f + a + 1], d0, d1, ws.joint_g[a], ws.joint_g[a + 1], near_wall_level(pb),
                                 peaks, hints != nullptr ? (*hints)[a] : std::numeric_limits<double>::quiet_NaN());
  if (found >= 1) {
    ws.seg_interior[a] = 1;
    ws.seg_s[a] = peaks[0].s;
    ws.seg_d[a] = peaks[0].d;
    ws.seg_g[a] = peaks[0].g;
    ws.seg_crease[a] = peaks[0].crease;
    ws.seg_max[a] = std::max(ws.seg_max[a], ws.seg_d[a]);
  }
  for (int x = 0; x < kExtraCreases; ++x) {
    ws.seg2_found[x * n + a] = 0;
    ws.seg2_s[x * n + a] = 0.5;
    ws.s2_d[x * n + a] = -std::numeric_limits<double>::infinity();
  }
  for (int x = 0; x + 1 < found; ++x) {
    ws.seg2_found[x * n + a] = 1;
    ws.seg2_s[x * n + a] = peaks[x + 1].s;
    ws.seg2_d[x * n + a] = peaks[x + 1].d;
    ws.seg2_g[x * n + a] = peaks[x + 1].g;
    ws.seg2_crease[x * n + a] = peaks[x + 1].crease;
  }
  if (frozen_s2 != nullptr)
    for (int x = 0; x < kExtraCreases; ++x)
      if (std::isfinite((*frozen_s2)[x * n + a])) ws.s2_d[x * n + a] = wall.evaluate(p0 + (*frozen_s2)[x * n + a] * e, nullptr, a);
}

void eval_walls(const Problem& pb, const NearWall& wall, const std::vector<Vec3>& P, WallState& ws,
                const std::vector<double>* frozen_s2 = nullptr, const std::vector<double>* hints = nullptr) {
  const int n = pb.n, f = pb.f;
  ws.joint_d.resize(n + 1);
  ws.joint_g.resize(n + 1);
  ws.joint_feature.resize(n + 1);
  ws.seg_s.resize(n);
  ws.seg_d.resize(n);
  ws.seg_g.resize(n);
  ws.seg_crease.resize(n);
  ws.seg_interior.resize(n);
  ws.seg_max.resize(n);
  ws.seg2_found.resize(kExtraCreases * n);
  ws.seg2_s.resize(kExtraCreases * n);
  ws.seg2_d.resize(kExtraCreases * n);
  ws.seg2_g.resize(kExtraCreases * n);
  ws.seg2_crease.resize(kExtraCreases * n);
  ws.s2_d.resize(kExtraCreases * n);
  for (int a = 0; a < n; ++a) wall.prepare(a, P[f + a], P[f + a + 1]);
  for (int a = 0; a <= n; ++a) eval_joint(pb, wall, P, ws, a);
  for (int a = 0; a < n; ++a) eval_segment(pb, wall, P, ws, a, frozen_s2, hints);
}

Mat3 psd(const Mat3& H) {
  // Already positive semidefinite (every principal minor >= 0, to rounding): as it is. A tube's
  // closed-form Hessian always is; only finite differences (meshes) need the eigen-decomposition.
  const double scale = H.diagonal().cwiseAbs().maxCoeff(), eps = 1e-12 * scale * scale;
  if (H(0, 0) >= 0 && H(1, 1) >= 0 && H(2, 2) >= 0 && H(0, 0) * H(1, 1) - H(0, 1) * H(1, 0) >= -eps &&
      H(0, 0) * H(2, 2) - H(0, 2) * H(2, 0) >= -eps && H(1, 1) * H(2, 2) - H(1, 2) * H(2, 1) >= -eps &&
      H.determinant() >= -eps * scale)
    return H;
  Eigen::SelfAdjointEigenSolver<Mat3> es(H);
  const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);
  return es.eigenvectors() * ev.asDiagonal() * es.eigenvectors().transpose();
}

// Chord vector d_i = t_i - R_i t_{i-1} with t = e / l (linear in positions), for joint i.
Vec3 chord(const Problem& pb, const std::vector<Vec3>& P, const Mat3& R, int i) {
  return ((P[i + 1] - P[i]) - R * (P[i] - P[i - 1])) / pb.l;
}

// ---------------------------------------------------------------------------------------------
// Inequality constraints v(x) < bound, one of each kind per free block a (free joint j = f+1+a):
//   W: wall at joint j          v = dist(p_j) + r                        (block a)
//   S: interior wall maximum of segment a = (p_{j-1}, p_j)   v = dist(q) + r (blocks a-1, a)
//   T: bend of joint i = j - 1  v = s_theta (|d_i|^2 - u_max)              (blocks a-2, a-1, a)
// Each is either in barrier mode (strictly feasible, multiplier z) or, while a start outside the
// lumen / past theta_max is being restored, in penalty mode.
enum Kind { kW = 0, kS = 1, kS2 = 2, kS3 = 3, kT = 4, kKinds = 5 };  // kS2 + x: extra crease x
bool is_segment_kind(int k) { return k == kS || k == kS2 || k == kS3; }
constexpr int kBlock = 4;  // p_j (3) + multiplier of the length of segment j-1
// Where the unknowns of block b sit: its length multiplier first, then its position (block 0: the
// position first, as its multiplier's segment starts at the fixed joint). The multiplier of
// segment b couples p_{b-1} and p_b; eliminated between them, after p_{b-1} has given it a pivot
// of the scale of the Hessian, it leaves 12% less work in the factorisation than after p_b.
constexpr int pos_index(int b, int x) { return kBlock * b + x + (b >= 1 ? 1 : 0); }
constexpr int nu_index(int b) { return b >= 1 ? kBlock * b : 3; }

struct Con {
  std::array<Vec3, 3> a;  // gradient on blocks a-2, a-1, a
  double v = 0;           // value at the current iterate
  double bound = 0;
  double z = 0;  // barrier multiplier (N)
  double s_param = 0.5;
  bool present = false;
  bool penalty = false;
  bool has_hess = false;
  Mat3 hess;  // psd curvature of v (walls) at the current iterate, when it matters
  Crease crease;  // a segment maximum's, at the current iterate
  double slack() const { return bound - v; }
};

// A segment's neighbourhood: half the segment around its midpoint, and as much again for the
// moves of the next iterations (larger ones list more candidates, smaller ones are re-gathered
// more often; 0.75 to 1.5 measured the same on the bench).
constexpr double kHoodRadius = 1.0;  // segment lengths
constexpr std::size_t kStallSteps = 20;
constexpr int kMaxRemodels = 4;  // per iterate (remodel_unseen_peak)
constexpr int kRestoreSteps = 100;
constexpr double kLevenbergChain = 50;  // free joints: beyond, a lower Levenberg floor (Solver::run)
constexpr double kCreaseShift = 0.01;  // of the segment: the crease model's reach (see segment_value_at_trial)

class Solver {
 public:
  Solver(const Problem& pb, const NearWall& wall, const RelaxOptions& o, int max_iter, double step_tol)
      : pb_(pb), wall_(wall), o_(o), max_iter_(max_iter), step_tol_(step_tol), energy_tol_(o.energy_tolerance) {
    const int n = pb.n;
    hoods_.assign(n, WallNeighbourhood{});
    wall_.hoods = &hoods_;
    wall_.hood_radius_mm = kHoodRadius * pb.l;
    size_ = kBlock * n;
    // The upper triangle in CSC order (by column, rows ascending), which KktSystem takes as it is:
    // position block b couples to blocks b - 2 .. b (the bends), length row b to blocks b - 1, b.
    std::vector<std::pair<int, int>> e;
    e.reserve(static_cast<std::size_t>(n) * 31);  // 3 x 6 + (1 + 2 + 3) position, 7 length entries
    // Column nu_b: rows p_{b-1} (above it), or p_0 for b = 0 (segment 0 starts at the fixed joint).
    auto length_column = [&](int b) {
      const int col = nu_index(b);
      for (int x = 0; x < 3; ++x) e.emplace_back(pos_index(b >= 1 ? b - 1 : 0, x), col);
      e.emplace_back(col, col);
    };
    for (int b = 0; b < n; ++b) {
      if (b >= 1) length_column(b);
      for (int y = 0; y < 3; ++y) {
        for (int c = std::max(0, b - 2); c < b; ++c)
          for (int x = 0; x < 3; ++x) e.emplace_back(pos_index(c, x), pos_index(b, y));
        if (b >= 1) e.emplace_back(nu_index(b), pos_index(b, y));
        for (int x = 0; x <= y; ++x) e.emplace_back(pos_index(b, x), pos_index(b, y));
      }
      if (b == 0) length_column(0);
    }
    kkt_ = std::make_unique<detail::KktSystem>(size_, std::move(e));
    // The 3x3 position blocks' slots, (b - d, b) at b * 3 + d (store_position_blocks, add_block).
    block_slots_.assign(static_cast<std::size_t>(3 * n), {});
    for (int b = 0; b < n; ++b)
      for (int d = 0; d <= 2 && d <= b; ++d)
        for (int x = 0; x < 3; ++x)
          for (int y = 0; y < 3; ++y)
            block_slots_[static_cast<std::size_t>(3 * b + d)][static_cast<std::size_t>(3 * x + y)] =
                kkt_->slot(pos_index(b - d, x), pos_index(b, y));
    h_scale_ = (pb.k + pb.kh * pb.l * pb.l) / (pb.l * pb.l);
    e_scale_ = h_scale_ * pb.l * pb.l;  // N*mm: energy / barrier parameter scale
    eps_ = 1e-10 * h_scale_;
    for (auto& c : cons_) c.assign(n, Con{});
    nu_.assign(n, 0.0);
    rho_ = 1e6 * h_scale_;
    const double tol = o.wall_tolerance_mm;
    nominal_[kW] = nominal_[kS] = nominal_[kS2] = nominal_[kS3] = 0.5 * tol;
    nominal_[kT] = 0.0;
    tolerance_[kW] = tolerance_[kS] = tolerance_[kS2] = tolerance_[kS3] = tol;
    const double u_tol = 2.0 - 2.0 * std::cos(std::min(pb.theta_max + o.angle_tolerance_rad, 3.0));
    tolerance_[kT] = pb.s_theta * (u_tol - pb.u_max);
  }

  RelaxStatus run(std::vector<Vec3>& P, int& iterations, int& factorizations, double& last_step) {
    const int n = pb_.n;
    ExactState es, es_t;
    WallState ws, ws_t;
    exact_energy(pb_, P, true, es);
    frozen_s2_.assign(kExtraCreases * pb_.n, std::numeric_limits<double>::quiet_NaN());
    hints_.assign(pb_.n, std::numeric_limits<double>::quiet_NaN());
    eval_walls(pb_, wall_, P, ws);
    init_bounds(es, ws);
    mu_ = 1e-4 * e_scale_;
    const double mu_min = 1e-11 * e_scale_;
    double tau = 1e-9 * h_scale_;
    // The Levenberg floor, lower on long chains: their softest bending modes (waves as long as
    // the wire) stiffen as n^-4 against h_scale, and a floor above them slows those modes to a
    // linear rate tau / (tau + stiffness) while every step is full (phantom/1000 ended on 8 full
    // steps each 0.77 of the last). Powers 1.5 to 3 of 50 / n measured alike, 1 doubled
    // phantom/1000's factorisations; a floor of 1e-11 or 1e-13 at every n cost the reproduce
    // grids, whose chains are below 50 free joints.
    const double tau_min = tau * std::pow(std::min(1.0, kLevenbergChain / pb_.n), 2);
    iterations = 0;
    factorizations_ = 0;
    last_step = 0;
    RelaxStatus status = RelaxStatus::MaxIterations;
    std::vector<Vec3> trial, best = P;
    const std::vector<Vec3> start = P;
    start_feasible_ = all_ok();
    if (debug_ && !start_feasible_) {
      double worst[kKinds] = {};
      int at[kKinds] = {};
      for (int k = 0; k < kKinds; ++k)
        for (int b = 0; b < pb_.n; ++b)
          if (cons_[k][b].penalty && value(k, b, es, ws) > worst[k]) worst[k] = value(k, b, es, ws), at[k] = b;
      double seg = 0;
      for (int b = 0; b < pb_.n; ++b) if (!seg_ok_[b]) seg = std::max(seg, ws.seg_max[b] + pb_.r);
      std::fprintf(stderr, "infeasible start: W %.3g (block %d of %d) T %.3g S %.3g\n", worst[kW], at[kW], pb_.n, worst[kT], seg);
    }
    double best_energy = start_feasible_ ? es.total() : std::numeric_limits<double>::infinity();
    std::vector<double> z_plus(static_cast<std::size_t>(kKinds * n), 0.0);
    std::vector<double> merit_history;  // barrier merit after each accepted step at the current mu
    int remodels = 0;  // of this iterate (remodel_unseen_peak)
    while (iterations < max_iter_) {
      build_constraints(P, es, ws);
      update_chord_terms(P, es);
      const bool feasible = all_ok();
      // Monotone barrier update (Fiacco-McCormick as in IPOPT): shrink mu once the barrier
      // problem is solved to 10 mu, superlinearly (mu^1.5 in units of e_scale).
      auto decrease_mu = [&] {
        const double m = mu_ / e_scale_;
        mu_ = std::max(mu_min, e_scale_ * std::min(0.2 * m, std::pow(m, 1.5)));
        merit_history.clear();
      };
      if (feasible)
        while (mu_ > mu_min && barrier_error(P, es) <= 10.0 * mu_ / e_scale_) decrease_mu();
      // A barrier problem whose last 20 steps together lowered its merit by less than mu is
      // solved as far as its steps can tell: contacts sliding over the creases of a faceted wall
      // keep the optimality error from ever reaching 10 mu (hundreds of tiny steps otherwise).
      // What the last `steps` accepted steps at this mu lowered the merit by (+inf with fewer).
      auto merit_drop = [&](std::size_t steps) {
        return merit_history.size() > steps ? merit_history[merit_history.size() - 1 - steps] - merit_history.back()
                                            : std::numeric_limits<double>::infinity();
      };
      if (feasible && mu_ > mu_min && merit_drop(kStallSteps) <= mu_) decrease_mu();
      // Stagnation at the floor: the last 5 accepted steps together lowered the energy by less than
      // a tenth of the energy tolerance. Contacts that slide over creases of the wall keep the
      // optimality error and the damped steps from ever becoming small, although nothing changes
      // any more.
      if (feasible && mu_ <= mu_min && merit_drop(5) <= 0.1 * energy_tol_ * es.total()) {
        status = RelaxStatus::Converged;
        break;
      }
      if (!feasible && merit_history.size() > 8) {
        // Restoring an infeasible start that no longer makes progress (a wire pushed through the
        // wall cannot always be pulled back by penalties): give up rather than crawl. Restorations
        // that succeed take a few iterations; one still infeasible after kRestoreSteps is jammed
        // (a tip pressed into the wall where every way back costs more than the penalty gains).
        if (merit_drop(8) <= 1e-6 * std::abs(merit_history.back()) || iterations >= kRestoreSteps) {
          status = RelaxStatus::LineSearchFailed;
          break;
        }
      }
      double phi = 0;
      bool accepted = false, converged = false, remodel = false;
      double alpha = 0;
      bool undamped_tried = false;
      for (int retry = 0; retry < 6 && !accepted && !converged; ++retry) {
        phi = merit(es, ws, nullptr);  // mu may have changed
        assemble(P, es, tau);
        ++factorizations_;
        bool factored = kkt_->factorize();
        // Inertia correction (as IPOPT): the model keeps the length curvature under compression
        // and may be indefinite; the Newton step is a descent direction only when the Hessian is
        // positive definite on the linearised lengths, i.e. exactly n negative pivots.
        while (factored && kkt_->negative_pivots() != n && tau < 1e6 * h_scale_) {
          tau = std::max(8.0 * tau, 1e-6 * h_scale_);
          assemble(P, es, tau);
          ++factorizations_;
          factored = kkt_->factorize();
        }
        if (!factored) {
          tau = std::max(tau * 100, 1e-6 * h_scale_);
          continue;
        }
        if (!solve_step(sol_)) {
          tau = std::max(tau * 100, 1e-6 * h_scale_);
          continue;
        }
        double move = 0, slope = 0;
        read_step(move, slope);
        last_step = move;
        last_slope_ = slope;
        // A step below the tolerance solves the barrier problem as well as the optimality error
        // can tell (it stalls at rounding level on long chains): next mu, or done at the floor.
        // Not when Levenberg damping made it small: then once more with the damping reset.
        if (feasible && move <= step_tol_ && tau > 1e3 * tau_min && !undamped_tried) {
          undamped_tried = true;
          tau = tau_min;
          --retry;
          continue;
        }
        // Or the energy says so: the undamped Newton step would lower the barrier merit by less
        // than mu (the barrier's own bias per constraint), or, at the floor, by less than the
        // relative energy tolerance. On a wall made of creases (polyline tubes, meshes) the
        // optimality error stalls at the level of their noise long before the step does.
        // Only after a step at this mu: the multipliers are still those of the previous one.
        const bool solved_in_energy = feasible && !merit_history.empty() && tau <= 1e3 * tau_min &&
                                      -slope <= std::max(mu_ > mu_min ? mu_ : 0.0, energy_tol_ * es.total());
        if (feasible && (move <= step_tol_ || solved_in_energy)) {
          if (mu_ > mu_min) {
            decrease_mu();
            --retry;
            continue;
          }
          converged = true;
          break;
        }
        const bool at_floor = feasible && mu_ <= mu_min;
        // Step length: the cap on a joint's move and the fraction to the boundary of the
        // linearised barrier constraints. The cap is 4 segment lengths or 4 wire radii, the longer:
        // a wire of short segments slides millimetres along the vessel before it settles, and
        // the segments are re-laid at their lengths in every trial, so it is the walls' models
        // (on the scale of r), not the chain's, that limit such a step (at 4 l alone phantom/1000
        // spent 6 iterations moving 0.45 mm each).
        const double max_step = o_.max_step_mm > 0 ? o_.max_step_mm : 4.0 * std::max(pb_.l, pb_.r);
        // A step many caps long follows a soft mode of the chain (the wire sliding along the
        // vessel, its bending barely changed), and cut to the cap it would leave every stiff
        // component at the same small fraction (phantom/1000 once took a 210 mm step at 0.0076).
        // Solved again with more damping instead, a step about the cap long that takes the stiff
        // components whole (a trust-region step); the running tau stays as it is.
        if (feasible && o_.long_step_damping_caps > 0 && move > o_.long_step_damping_caps * max_step &&
            damp_to_length(max_step, move, slope)) {
          last_step = move;
          last_slope_ = slope;
        }
        double a_max = move > max_step ? max_step / move : 1.0;
        const double ftb = std::max(0.99, 1.0 - mu_ / e_scale_);
        ftb_ = ftb;
        for (int k = 0; k < kKinds; ++k)
          for (int b = 0; b < n; ++b) {
            const Con& c = cons_[k][b];
            if (!c.present || c.penalty) continue;
            const double lin = lin_change(c, b);
            if (lin > 0) a_max = std::min(a_max, ftb * c.slack() / lin);
          }
        alpha = a_max;
        probe_.clear();
        double next_alpha = 0;  // > 0: the next trial's step instead of half this one
        for (int ls = 0; ls < o_.max_line_search_steps; ++ls, alpha = next_alpha > 0 ? next_alpha : 0.5 * alpha) {
          next_alpha = 0;
          make_trial(P, alpha, trial);
          // A probe of walls alone needs no energy of a trial it may reject.
          bool energy_done = false;
          if (probe_.empty() || std::any_of(probe_.begin(), probe_.end(), [](const auto& kb) { return kb.first == kT; })) {
            exact_energy(pb_, trial, true, es_t);
            energy_done = true;
          }
          if (!probe_.empty()) {
            bool failing = false;
            const double a_probe = probe_step(trial, es_t, ws_t, ws, alpha, ftb, failing);
            if (failing && remodels < kMaxRemodels && remodel_unseen_peak(P, ws, ws_t, &probe_)) {
              ++remodels;
              remodel = true;
              break;
            }
            if (failing && a_probe >= 0.5 * alpha) {
              if (debug_) std::fprintf(stderr, "  trial %d alpha %.3g: a probed bound still past\n", ls, alpha);
              next_alpha = std::min(a_probe, 0.95 * alpha);
              continue;
            }
          }
          if (!energy_done) exact_energy(pb_, trial, true, es_t);
          eval_trial_walls(trial, ws_t);
          if (!admissible(es_t, ws_t)) {
            if (debug_)
              for_each_trial_bound(es_t, ws_t, [&](int k, int b, double v, double bound) {
                if (v < bound) return true;
                std::fprintf(stderr, "  trial %d alpha %.3g: kind %d block %d %.3g past its bound (peak at %.6f; iterate %.6f)\n",
                             ls, alpha, k, b, v - bound, k == kS ? ws_t.seg_s[b] : -1.0, ws.seg_s[b]);
                return false;
              });
            // A segment peak the iterate's model does not have: the iterate may have it too,
            // missed by its samples; then the model is wrong, not the step (every shorter trial
            // finds it past the bound as well).
            if (remodels < kMaxRemodels && remodel_unseen_peak(P, ws, ws_t)) {
              ++remodels;
              remodel = true;
              break;
            }
            // A constraint that curves towards its bound along the step (one the step approaches,
            // which the fraction to the boundary stopped short on its tangent) gets there before
            // its linear model says: shorten the step to where that curvature brings it back,
            // when that keeps at least half of it. The local correction below would instead kink
            // the chain at the joint, and the kink's energy fail Armijo (contacts forming joint by
            // joint along the helix: every such step was halved).
            // probe_: the bounds this trial fails, which the next (shorter) one evaluates first.
            const double a_curved = curved_boundary_step(es_t, ws_t, ws, alpha, ftb, probe_);
            if (a_curved >= 0.5 * alpha) {
              next_alpha = std::min(a_curved, 0.95 * alpha);
              continue;
            }
            probe_.clear();
            // A step along curved walls leaves the lumen at second order: bring it back (what the
            // linear model meant) before giving up the step length. First the local correction
            // (no factorisation): the joints that lost more slack than predicted are moved back
            // along the wall; only when that is not enough, the projection (refactorised).
            auto local_correction = [&](const WallState* failed) {
              follow_wall(trial, alpha, local_, failed != nullptr ? &ws : nullptr, failed);
              exact_energy(pb_, local_, true, es_l_);
              eval_trial_walls(local_, ws_l_);
              if (!admissible(es_l_, ws_l_)) return false;
              trial.swap(local_);
              std::swap(es_t, es_l_);
              std::swap(ws_t, ws_l_);
              return true;
            };
            bool ok = local_correction(nullptr);
            if (!ok) {
              // Segments whose interior now reaches past its bound (a crease the straight step
              // slid over): the local correction once more, with those peaks pulled back too, at
              // the cost of one more wall evaluation instead of a projection's factorisation.
              bool any = false;
              for (int b = 0; b < pb_.n && !any; ++b) any = peak_past_bound(ws_l_, b);
              if (any) ok = local_correction(&ws_l_);
            }
            for (int round = 0; round < 2 && !ok; ++round) {
              if (!project(ws, alpha, ftb, trial, es_t, ws_t)) break;
              ok = admissible(es_t, ws_t);
            }
            if (!ok) continue;
          }
          const double phi_t = merit(es_t, ws_t, nullptr);
          if (!std::isfinite(phi_t)) continue;
          if (phi_t <= phi + 1e-4 * alpha * std::min(slope, 0.0) &&
              (phi_t < phi || (at_floor && phi_t <= phi))) {
            accepted = true;
            if (merit_history.empty()) merit_history.push_back(phi);
            merit_history.push_back(phi_t);
            break;
          }
        }
        if (remodel) break;
        if (accepted) {
          // Multipliers: z+ = w a.dx + mu / s, stepped with the fraction to the boundary.
          double a_z = 1.0;
          for (int k = 0; k < kKinds; ++k)
            for (int b = 0; b < n; ++b) {
              Con& c = cons_[k][b];
              if (!c.present || c.penalty) continue;
              const double s = c.slack();
              const double zp = c.z / s * lin_change(c, b) + mu_ / s;
              z_plus[k * n + b] = zp;
              if (zp < c.z) a_z = std::min(a_z, ftb * c.z / (c.z - zp));
            }
          for (int k = 0; k < kKinds; ++k)
            for (int b = 0; b < n; ++b) {
              Con& c = cons_[k][b];
              if (c.present && !c.penalty) c.z += a_z * (z_plus[k * n + b] - c.z);
            }
          for (int b = 0; b < n; ++b) nu_[b] = sol_[nu_index(b)];
        } else if (feasible && move <= 10 * step_tol_) {
          // No acceptable step although the model's is tiny: a KKT point of this barrier problem
          // to rounding (merit changes at the noise level of its many log terms).
          if (mu_ > mu_min) {
            decrease_mu();
          } else {
            converged = true;
          }
        } else if (feasible && retry == 5 && mu_ > mu_min) {
          // Levenberg damping did not help either: the barrier problem is solved as far as its
          // steps can tell. The next mu, with the damping reset (a new model).
          decrease_mu();
          tau = tau_min;
          retry = -1;
        } else {
          tau = std::max(tau * 100, 1e-6 * h_scale_);
        }
      }
      if (remodel) {
        if (debug_) std::fprintf(stderr, "remodel at it %d\n", iterations);
        continue;  // the same iterate, its constraints built again with the peak found
      }
      if (debug_)
        std::fprintf(stderr, "it %d E %.12g mu %.3g step %.3g alpha %.3g tau %.3g acc %d feas %d err %.3g slope %.3g\n", iterations,
                     es.total(), mu_ / e_scale_, last_step, alpha, tau, accepted ? 1 : 0, feasible ? 1 : 0,
                     feasible ? barrier_error(P, es) : -1.0, last_slope_ / e_scale_);
      if (converged) {
        status = RelaxStatus::Converged;
        break;
      }
      if (!accepted) {
        status = RelaxStatus::LineSearchFailed;
        break;
      }
      P.swap(trial);
      std::swap(es, es_t);
      std::swap(ws, ws_t);
      ++iterations;
      remodels = 0;
      update_modes(es, ws);
      if (all_ok() && es.total() < best_energy) {
        best_energy = es.total();
        best = P;
      }
      if (alpha >= 0.99) tau = std::max(0.25 * tau, tau_min);
      else if (alpha < 0.1) tau = std::min(tau * 10, 1e6 * h_scale_);
      if (mu_ <= mu_min && all_ok() && alpha * last_step <= step_tol_ && alpha >= 0.99) {
        status = RelaxStatus::Converged;
        break;
      }
    }
    // A start that could not be restored comes back as it was (no half-restored wire).
    if (!std::isfinite(best_energy) && !all_ok()) {
      P = start;
      if (status == RelaxStatus::Converged || status == RelaxStatus::MaxIterations) status = RelaxStatus::LineSearchFailed;
    }
    // The lowest-energy feasible iterate (the start included when it was feasible): the barrier
    // keeps contacts a distance mu / z off the wall, so a start already at the optimum must not
    // come back a rounding error worse.
    if (std::isfinite(best_energy) && best_energy < energy_of(P)) P = best;
    factorizations = factorizations_;
    if (debug_) std::fprintf(stderr, "done it %d status %d feasible_start %d fact %d E %.6g\n", iterations, static_cast<int>(status), start_feasible_ ? 1 : 0, factorizations_, energy_of(P));
    return status;
  }

  // The step of the factorised system into x (one refinement); false when it is not finite.
  bool solve_step(std::vector<double>& x) {
    kkt_->solve(rhs_, x, shift_, 1);
    for (double v : x)
      if (!std::isfinite(v)) return false;
    return true;
  }

  // step_ from the solution sol_: its largest joint move (mm) and its slope grad . step.
  void read_step(double& move, double& slope) {
    const int n = pb_.n;
    move = 0, slope = 0;
    step_.resize(n);
    for (int b = 0; b < n; ++b) {
      step_[b] = Vec3(sol_[pos_index(b, 0)], sol_[pos_index(b, 1)], sol_[pos_index(b, 2)]);
      move = std::max(move, step_[b].norm());
      slope += grad_[b].dot(step_[b]);
    }
  }

  // The step in step_ (its largest joint move `move` and slope `slope`, from the system as
  // assembled and factorised), solved again with more damping on the positions so that a step
  // along one mode of the model would shrink to `length`: that mode's stiffness is estimated by
  // the step's Rayleigh quotient -slope / |step|^2 (the damping already in the system included),
  // and the damping added is that stiffness times (move / length - 1). The factorisation stays
  // the damped one (the step's own model, which the trial's corrections use too). Nothing changes
  // when the damped system does not factorise with the right inertia or gives a non-finite step
  // (then false).
  bool damp_to_length(double length, double& move, double& slope) {
    const int n = pb_.n;
    double norm2 = 0;
    for (const Vec3& s : step_) norm2 += s.squaredNorm();
    const double stiffness = -slope / norm2;
    if (!(stiffness > 0) || !std::isfinite(stiffness)) return false;
    const double extra = stiffness * (move / length - 1);
    auto add_damping = [&](double d) {
      for (int b = 0; b < n; ++b)
        for (int x = 0; x < 3; ++x) kkt_->at(pos_index(b, x), pos_index(b, x)) += d;
    };
    add_damping(extra);
    ++factorizations_;
    const bool ok = kkt_->factorize() && kkt_->negative_pivots() == n && solve_step(damped_);
    if (debug_)
      std::fprintf(stderr, "  damped: move %.3g to %.3g, stiffness %.3g, tau + %.3g, ok %d\n", move, length, stiffness,
                   extra, ok ? 1 : 0);
    if (!ok) {
      add_damping(-extra);
      ++factorizations_;
      kkt_->factorize();  // it factorised before
      return false;
    }
    sol_.swap(damped_);
    read_step(move, slope);
    return true;
  }

  bool start_feasible() const { return start_feasible_; }
  // The wall as this solver queries it: through its segments' neighbourhoods (the same answers as
  // the global search, from the few candidates near the wire).
  const NearWall& wall() const { return wall_; }
  // Where trials found segment peaks that the samples had missed (what the wall violation of the
  // result must look at too).
  const std::vector<double>& hints() const { return hints_; }

  int active_count() const {
    int count = 0;
    for (const auto& kind : cons_)
      for (const Con& c : kind) count += c.present && !c.penalty && c.slack() < 1e-5 * pb_.l ? 1 : 0;
    return count;
  }

 private:
  int block_of(int joint) const { return joint - pb_.f - 1; }  // < 0: fixed

  double energy_of(const std::vector<Vec3>& P) const {
    ExactState es;
    exact_energy(pb_, P, false, es);
    return es.total();
  }

  // Value of constraint (k, b) at an exactly evaluated configuration; -inf when not defined.
  double value(int k, int b, const ExactState& es, const WallState& ws) const {
    switch (k) {
      case kW: return ws.joint_d[b + 1] + pb_.r;
      case kS: return ws.seg_max[b] + pb_.r;  // continuous as the interior maximum merges into an end
      case kS2:
      case kS3: return ws.s2_d[(k - kS2) * pb_.n + b] + pb_.r;  // at the modelled parameter (-inf when none)
      default: return bend_value(b, es);
    }
  }
  // The bend constraint of block b from the exact angles (|theta - rest| in joint-angle space).
  double bend_value(int b, const ExactState& es) const {
    const int i = pb_.f + b;
    if (i < 1) return -std::numeric_limits<double>::infinity();
    return es.bend[i];
  }

  // Bounds from the start: nominal unless the start sits between nominal and the tolerance (then
  // halfway to the tolerance) or past the tolerance (penalty mode until restored).
  void init_bounds(const ExactState& es, const WallState& ws) {
    const int n = pb_.n;
    seg_bound_.assign(n, nominal_[kS]);
    seg_ok_.assign(n, 1);
    for (int k = 0; k < kKinds; ++k)
      for (int b = 0; b < n; ++b) {
        Con& c = cons_[k][b];
        c.bound = nominal_[k];
        c.penalty = false;
        if (is_segment_kind(k)) continue;
        const double v = value(k, b, es, ws);
        if (k == kT) {
          // A bend at (or a rounding error below) theta_max, where the navigator leaves its
          // joints, would start a barrier of vanishing slack whose huge weight swamps the
          // factorisation: such a joint gets half the tolerance band as slack.
          const double half = 0.5 * (tolerance_[k] - nominal_[k]);
          if (v >= tolerance_[k]) c.penalty = true;
          else if (v > nominal_[k] - half) c.bound = std::min(tolerance_[k], v + half);
        } else if (v >= nominal_[k]) {
          if (v < tolerance_[k]) c.bound = 0.5 * (v + tolerance_[k]);
          else c.penalty = true;
        }
      }
    const double fixed_end = ws.joint_d[0] + pb_.r;
    for (int b = 0; b < n; ++b) {
      double bound = std::max(nominal_[kS], cons_[kW][b].bound);
      if (b >= 1) bound = std::max(bound, cons_[kW][b - 1].bound);
      if (b == 0 && fixed_end >= bound) bound = fixed_end + tolerance_[kS];  // the sheath end is given
      seg_ok_[b] = room_for_segment(ws.seg_max[b] + pb_.r, bound);
      seg_bound_[b] = bound;
    }
  }

  // A segment whose largest value v (+ r) is on or past its `bound`: the bound moves halfway to
  // the tolerance when v is below that; false when v is still not inside it (penalty mode).
  bool room_for_segment(double v, double& bound) const {
    if (v < bound) return true;
    const double tol = std::max(bound, tolerance_[kS]);
    if (v < tol) bound = 0.5 * (v + tol);
    return v < bound;
  }

  bool all_ok() const {
    for (int b = 0; b < pb_.n; ++b) {
      if (!seg_ok_[b]) return false;
      for (int k = 0; k < kKinds; ++k)
        if (cons_[k][b].penalty && !is_segment_kind(k)) return false;
    }
    return true;
  }

  // After an accepted step: constraints in penalty mode that are now strictly inside their bound
  // join the barrier.
  void update_modes(const ExactState& es, const WallState& ws) {
    const int n = pb_.n;
    for (int k = 0; k < kKinds; ++k) {
      if (is_segment_kind(k)) continue;
      for (int b = 0; b < n; ++b) {
        Con& c = cons_[k][b];
        if (!c.penalty) continue;
        const double v = value(k, b, es, ws);
        if (v < c.bound - 0.25 * (tolerance_[k] - nominal_[k]) - 1e-12 * pb_.l) {
          c.penalty = false;
          c.z = mu_ / (c.bound - v);
        }
      }
    }
    for (int b = 0; b < n; ++b)
      if (!seg_ok_[b] && ws.seg_max[b] + pb_.r < seg_bound_[b] - 0.25 * nominal_[kS] - 1e-12 * pb_.l) seg_ok_[b] = 1;
  }

  // Constraint values and gradients at the current iterate; new barrier constraints get z = mu / s.
  void build_constraints(const std::vector<Vec3>& P, const ExactState& es, WallState& ws) {
    const int n = pb_.n, f = pb_.f;
    rot_T_.assign(n, Mat3::Identity());
    for (int b = 0; b < n; ++b) {
      const int j = f + 1 + b;
      {
        Con& c = cons_[kW][b];
        c.present = true;
        c.v = value(kW, b, es, ws);
        c.a = {Vec3::Zero(), Vec3::Zero(), ws.joint_g[b + 1]};
      }
      {
        Con& c = cons_[kS][b];
        const bool was = c.present && !c.penalty;
        c.present = ws.seg_interior[b] != 0;
        c.bound = seg_bound_[b];
        c.penalty = !seg_ok_[b];
        if (c.present) {
          const double s = ws.seg_s[b];
          c.s_param = s;
          c.crease = ws.seg_crease[b];
          c.v = ws.seg_d[b] + pb_.r;
          c.a = {Vec3::Zero(), b >= 1 ? Vec3((1 - s) * ws.seg_g[b]) : Vec3::Zero(), s * ws.seg_g[b]};
          if (!c.penalty && !was) c.z = mu_ / c.slack();
        }
      }
      for (int x = 0; x < kExtraCreases; ++x) {
        // Further creases under the segment, each modelled at its parameter until the next iterate.
        const int q = x * n + b;
        Con& c = cons_[kS2 + x][b];
        const bool was = c.present && !c.penalty;
        c.present = ws.seg2_found[q] != 0;
        c.bound = seg_bound_[b];
        c.penalty = !seg_ok_[b];
        frozen_s2_[q] = std::numeric_limits<double>::quiet_NaN();
        ws.s2_d[q] = -std::numeric_limits<double>::infinity();
        if (c.present) {
          const double s = ws.seg2_s[q];
          c.s_param = s;
          c.crease = ws.seg2_crease[q];
          frozen_s2_[q] = s;
          ws.s2_d[q] = ws.seg2_d[q];
          c.v = ws.seg2_d[q] + pb_.r;
          c.a = {Vec3::Zero(), b >= 1 ? Vec3((1 - s) * ws.seg2_g[q]) : Vec3::Zero(), s * ws.seg2_g[q]};
          if (!c.penalty && !was) c.z = mu_ / c.slack();
        }
      }
      {
        Con& c = cons_[kT][b];
        const int i = j - 1;
        c.present = i >= 1;
        if (c.present) {
          const Mat3& Ri = es.rest_rot[i];
          rot_T_[b] = Ri;
          const Vec3 d = chord(pb_, P, Ri, i);
          const Vec3 w = 2 * pb_.s_theta * d / pb_.l;
          c.a = {b >= 2 ? Vec3(Ri.transpose() * w) : Vec3::Zero(), b >= 1 ? Vec3(-(w + Ri.transpose() * w)) : Vec3::Zero(),
                 w};
          c.v = value(kT, b, es, ws);
        }
      }
      for (int k = 0; k < kKinds; ++k) {
        Con& c = cons_[k][b];
        if (!is_segment_kind(k) && c.present && !c.penalty && c.z <= 0) c.z = mu_ / c.slack();
        // Keep the primal-dual multiplier within a factor of the primal one (IPOPT's kappa_Sigma).
        if (c.present && !c.penalty) {
          const double zp = mu_ / c.slack();
          c.z = std::clamp(c.z, zp * 1e-10, zp * 1e10);
        }
      }
      // Wall curvature where the contact carries force (psd part: the Newton model stays convex),
      // down to the wall's curvature depth.
      const double z_min = 1e-6 * h_scale_ * pb_.l;
      auto curved = [&](const Con& c) { return !c.penalty && c.z > z_min && c.v - pb_.r >= -curvature_depth_; };
      Con& cw = cons_[kW][b];
      cw.has_hess = curved(cw);
      if (cw.has_hess) cw.hess = psd(wall_.hessian(P[j], joint_hood(pb_, b + 1), ws.joint_feature[b + 1]));
      for (int k : {kS, kS2, kS3}) {
        Con& cs = cons_[k][b];
        cs.has_hess = cs.present && curved(cs);
        if (cs.has_hess) cs.hess = psd(wall_.hessian((1 - cs.s_param) * P[j - 1] + cs.s_param * P[j], b));
      }
    }
  }

  // The step length at which the constraints that the trial at `alpha` (evaluated in es_t, ws_t)
  // puts on or past their bound come back to the fraction `ftb` of their slack, each modelled
  // along the step as quadratic in the step length, through its value and slope at the iterate and
  // its value at the trial; 0 when that model cannot say (no positive root below alpha). `failing`
  // gets those bounds, (kind, block).
  double curved_boundary_step(const ExactState& es_t, const WallState& ws_t, const WallState& ws, double alpha,
                              double ftb, std::vector<std::pair<int, int>>& failing) const {
    double a_min = alpha;
    failing.clear();
    // The bounds admissible() checks; a segment's largest value, whether S models it or not, with
    // S's slope when it does.
    for_each_trial_bound(es_t, ws_t, [&](int k, int b, double v_t, double bound) {
      if (v_t >= bound) failing.emplace_back(k, b);
      a_min = std::min(a_min, curved_root(k, b, v_t, bound, ws, alpha, ftb));
      return true;
    });
    return a_min < alpha ? a_min : 0.0;
  }

  // Bound (k, b)'s root for curved_boundary_step: the smallest positive root of
  // v0 + a slope + a^2 Q = bound - (1 - ftb) (bound - v0), Q through the trial's value v_t at alpha;
  // alpha when the trial keeps the bound, 0 when the model has no root.
  double curved_root(int k, int b, double v_t, double bound, const WallState& ws, double alpha, double ftb) const {
    if (!(v_t >= bound)) return alpha;
    const Con& c = cons_[k][b];
    const double v0 = k == kS ? ws.seg_max[b] + pb_.r : c.v;
    const double slope = k == kS && !(c.present && !c.penalty) ? 0.0 : lin_change(c, b);
    const double D = ftb * (bound - v0);
    const double Q = (v_t - v0 - alpha * slope) / (alpha * alpha);
    const double disc = slope * slope + 4 * Q * D;
    const double den = slope + std::sqrt(std::max(disc, 0.0));
    return D > 0 && disc >= 0 && den > 0 ? 2 * D / den : 0.0;
  }

  // probe_: the bounds that the last inadmissible trial of this line search put on or past their
  // bound, when it was shortened (curved_boundary_step). The next trial evaluates these first, and
  // is shortened again without the rest of its evaluation while one of them still fails: crawls
  // over a crease fail on the same segment for trial after trial (10 in a row on the phantom),
  // each a whole evaluation of the wire otherwise.
  // Evaluates the trial T at the bounds in probe_ only (into w, whose other entries keep the last
  // full evaluation's values), then curved_boundary_step over those bounds: the step, and in
  // `failing` whether one of them is still on or past its bound.
  double probe_step(const std::vector<Vec3>& T, const ExactState& es_t, WallState& w, const WallState& ws,
                    double alpha, double ftb, bool& failing) const {
    const int f = pb_.f;
    auto joint = [&](int a) {
      const int hood = joint_hood(pb_, a);
      wall_.prepare(hood, T[f + hood], T[f + hood + 1]);
      eval_joint(pb_, wall_, T, w, a);
    };
    double a_min = alpha;
    failing = false;
    for (const auto& [k, b] : probe_) {
      double v_t, bound;
      if (k == kS) {
        joint(b);  // prepares the segment's own neighbourhood
        joint(b + 1);
        eval_segment(pb_, wall_, T, w, b, &frozen_s2_, &hints_);
        v_t = w.seg_max[b] + pb_.r;
        bound = seg_bound_[b];
      } else {
        if (k == kW) joint(b + 1);
        v_t = value(k, b, es_t, w);
        bound = cons_[k][b].bound;
      }
      failing = failing || v_t >= bound;
      a_min = std::min(a_min, curved_root(k, b, v_t, bound, ws, alpha, ftb));
    }
    return a_min;
  }

  // a . dx of constraint (k, b) for the current step.
  double lin_change(const Con& c, int b) const {
    double lin = 0;
    for (int k = 0; k < 3; ++k)
      if (b - 2 + k >= 0) lin += c.a[k].dot(step_[b - 2 + k]);
    return lin;
  }

  // Penalty target: a little inside the bound.
  double target(const Con& c) const { return c.bound - std::max(o_.wall_tolerance_mm, 1e-4 * pb_.l); }

  // Barrier merit E - mu sum log(bound - v) + penalty terms, from exact values; +inf when a
  // barrier constraint is not strictly feasible.
  double merit(const ExactState& es, const WallState& ws, double*) const {
    double phi = es.total();
    const int n = pb_.n;
    for (int k = 0; k < kKinds; ++k)
      for (int b = 0; b < n; ++b) {
        const Con& c = cons_[k][b];
        if (!c.present) continue;
        const double v = value(k, b, es, ws);
        if (c.penalty) {
          const double e = v - target(c);
          if (e > 0) phi += 0.5 * rho_ * e * e;
        } else {
          const double s = c.bound - v;
          if (!(s > 0)) return std::numeric_limits<double>::infinity();
          phi -= mu_ * std::log(s);
        }
      }
    return phi;
  }

  // Trial acceptable: every restored segment, joint and bend strictly inside its bound.
  bool admissible(const ExactState& es, const WallState& ws) const {
    return for_each_trial_bound(es, ws, [](int, int, double v, double bound) { return v < bound; });
  }

  // The bounds a trial (exactly evaluated in es, ws) must keep strictly: fn(kind, block, value,
  // bound) for each restored segment's largest value (kind kS) and each barrier joint and bend,
  // segment by segment, until fn returns false (then false).
  template <class Fn>
  bool for_each_trial_bound(const ExactState& es, const WallState& ws, Fn&& fn) const {
    for (int b = 0; b < pb_.n; ++b) {
      if (seg_ok_[b] && !fn(kS, b, ws.seg_max[b] + pb_.r, seg_bound_[b])) return false;
      for (int k = 0; k < kKinds; ++k) {
        const Con& c = cons_[k][b];
        if (is_segment_kind(k) || c.penalty || (k == kT && pb_.f + b < 1)) continue;
        if (!fn(k, b, value(k, b, es, ws), c.bound)) return false;
      }
    }
    return true;
  }

  // Barrier-problem optimality error (IPOPT's E_mu) in units of e_scale: dual residual
  // grad E + A_L^T nu + sum z a, and complementarity s z - mu.
  double barrier_error(const std::vector<Vec3>& P, const ExactState& es) {
    const int n = pb_.n, f = pb_.f;
    std::vector<Vec3>& r = residual_;
    r.assign(n, Vec3::Zero());
    for (int i = std::max(f, 1); i < pb_.N; ++i) {
      const Mat3& R = es.rest_rot[i];
      const ChordTerms& ct = chord_terms_[i];
      const Vec3 gd = 2 * ct.g1 * ct.d;
      const std::array<Mat3, 3> C = {R / pb_.l, -(Mat3::Identity() + R) / pb_.l, Mat3::Identity() / pb_.l};
      const std::array<int, 3> blk = {block_of(i - 1), block_of(i), block_of(i + 1)};
      for (int a = 0; a < 3; ++a)
        if (blk[a] >= 0) r[blk[a]] += C[a].transpose() * gd;
    }
    double compl_err = 0;
    for (int b = 0; b < n; ++b) {
      const int j = f + 1 + b;
      const Vec3 t = (P[j] - P[j - 1]) / pb_.l;
      r[b] += nu_[b] * t;
      if (b >= 1) r[b - 1] -= nu_[b] * t;
      for (int k = 0; k < kKinds; ++k) {
        const Con& c = cons_[k][b];
        if (!c.present || c.penalty) continue;
        for (int q = 0; q < 3; ++q)
          if (b - 2 + q >= 0) r[b - 2 + q] += c.z * c.a[q];
        compl_err = std::max(compl_err, std::abs(c.slack() * c.z - mu_));
      }
    }
    double dual = 0;
    for (const Vec3& v : r) dual = std::max(dual, v.cwiseAbs().maxCoeff());
    return std::max(dual / (h_scale_ * pb_.l), compl_err / e_scale_);
  }

  // The position blocks of kkt_ as assemble() sums them: dense 3x3 blocks, (b - d, b) at
  // 3 b + d, written into the matrix once at the end (store_position_blocks). Each entry is the
  // same sum, in the same order, as added into the matrix term by term, at a fraction of the
  // cost (no slot lookup per term, no clearing of the matrix).
  void addH(int ba, int bb, const Mat3& M) {
    if (ba < 0 || bb < 0) return;
    if (ba > bb) position_blocks_[static_cast<std::size_t>(3 * ba + (ba - bb))] += M.transpose();
    else position_blocks_[static_cast<std::size_t>(3 * bb + (bb - ba))] += M;
  }
  // addH of s I: only the diagonal of the block (adding the zeros elsewhere changes no value).
  void add_diagonal(int ba, int bb, double s) {
    if (ba < 0 || bb < 0) return;
    const int lo = std::min(ba, bb), hi = std::max(ba, bb);
    Mat3& B = position_blocks_[static_cast<std::size_t>(3 * hi + (hi - lo))];
    for (int x = 0; x < 3; ++x) B(x, x) += s;
  }
  // Every position slot of kkt_ from position_blocks_ (the upper triangle of diagonal blocks).
  void store_position_blocks() {
    double* values = kkt_->values();
    for (int b = 0; b < pb_.n; ++b)
      for (int d = 0; d <= 2 && d <= b; ++d) {
        const auto& slots = block_slots_[static_cast<std::size_t>(3 * b + d)];
        const Mat3& B = position_blocks_[static_cast<std::size_t>(3 * b + d)];
        for (int x = 0; x < 3; ++x)
          for (int y = d == 0 ? x : 0; y < 3; ++y) values[slots[static_cast<std::size_t>(3 * x + y)]] = B(x, y);
      }
  }
  // Block (ba, bb) of the positions += M in `K`, directly (the projection's kkt_projection_, on
  // kkt_'s pattern and slots; kkt_'s own go through addH).
  void add_block(detail::KktSystem& K, int ba, int bb, const Mat3& M) {
    if (ba < 0 || bb < 0) return;
    if (ba > bb) {
      add_block(K, bb, ba, M.transpose());
      return;
    }
    const auto& slots = block_slots_[static_cast<std::size_t>(3 * bb + (bb - ba))];
    double* values = K.values();
    for (int x = 0; x < 3; ++x)
      for (int y = 0; y < 3; ++y) {
        if (ba == bb && x > y) continue;
        values[slots[static_cast<std::size_t>(3 * x + y)]] += M(x, y);
      }
  }

  // chord_terms_ at the iterate P: barrier_error and every assembly of the iterate read them.
  void update_chord_terms(const std::vector<Vec3>& P, const ExactState& es) {
    chord_terms_.resize(pb_.N);
    for (int i = std::max(pb_.f, 1); i < pb_.N; ++i) {
      ChordTerms& ct = chord_terms_[i];
      ct.d = chord(pb_, P, es.rest_rot[i], i);
      pb_.chord.derivs(ct.d.squaredNorm(), ct.g1, ct.g2);
    }
  }

  // Condensed primal-dual system: H + sum w a a^T (+ z * curvature), lengths as rows. Needs
  // chord_terms_ of P.
  void assemble(const std::vector<Vec3>& P, const ExactState& es, double tau) {
    const int n = pb_.n, f = pb_.f;
    // Every slot of kkt_ is written below (position blocks by store_position_blocks, the length
    // columns by assignment), so nothing is cleared.
    position_blocks_.assign(static_cast<std::size_t>(3 * n), Mat3::Zero());
    rhs_.assign(size_, 0.0);
    shift_.assign(size_, 0.0);
    grad_.assign(n, Vec3::Zero());
    for (int i = std::max(f, 1); i < pb_.N; ++i) {
      const Mat3& R = es.rest_rot[i];
      const Vec3& d = chord_terms_[i].d;
      const double g1 = chord_terms_[i].g1, g2 = chord_terms_[i].g2;
      const Mat3 M = 2 * g1 * Mat3::Identity() + 4 * g2 * d * d.transpose();
      const Vec3 gd = 2 * g1 * d;
      const std::array<int, 3> blk = {block_of(i - 1), block_of(i), block_of(i + 1)};
      const Con& ct = cons_[kT][blk[2]];  // the bend at joint i belongs to the block of p_{i+1}
      const bool bend_curvature = ct.present && !ct.penalty && ct.z > 0;
      const double w = ct.z * 2 * pb_.s_theta;
      // d_i = C_0 p_{i-1} + C_1 p_i + C_2 p_{i+1}, C = {R, -(I + R), I} / l. For a straight wire
      // (R = I) the blocks are multiples of the identity and the products reduce to scalings (the
      // same values: the terms they drop are exact zeros).
      const bool straight = !pb_.shaped;
      const std::array<double, 3> c = {1.0 / pb_.l, -2.0 / pb_.l, 1.0 / pb_.l};
      std::array<Mat3, 3> C;
      if (!straight) C = {R / pb_.l, -(Mat3::Identity() + R) / pb_.l, Mat3::Identity() / pb_.l};
      for (int a = 0; a < 3; ++a) {
        if (blk[a] < 0) continue;
        grad_[blk[a]] += straight ? Vec3(c[a] * gd) : Vec3(C[a].transpose() * gd);
        for (int b = a; b < 3; ++b)
          if (blk[b] >= 0) addH(blk[a], blk[b], straight ? Mat3((c[a] * M) * c[b]) : Mat3(C[a].transpose() * M * C[b]));
      }
      // Curvature of the bend constraint (convex), weighted by its multiplier.
      if (bend_curvature)
        for (int a = 0; a < 3; ++a)
          for (int b = a; b < 3; ++b)
            if (blk[a] >= 0 && blk[b] >= 0) {
              if (straight) add_diagonal(blk[a], blk[b], (w * c[a]) * c[b]);
              else addH(blk[a], blk[b], Mat3(w * C[a].transpose() * C[b]));
            }
    }
    // Length constraints: their curvature nu / l under tension and under compression. Dropping
    // the compressed ones (a psd model) makes Newton linearly convergent on a wire pushed along a
    // wall; an indefinite model that gives no descent is caught by the line search (Levenberg
    // retry).
    for (int b = 0; b < n; ++b) {
      const double w = nu_[b] / pb_.l;
      add_diagonal(b, b, w + tau);
      if (w != 0 && b >= 1) {
        add_diagonal(b - 1, b - 1, w);
        add_diagonal(b - 1, b, -w);
      }
      const int j = f + 1 + b;
      const Vec3 e = P[j] - P[j - 1];
      const Vec3 t = e / pb_.l;
      const int col = nu_index(b);
      // (0 - t, not -t: a zero stays +0 as when it was subtracted from the cleared slot.)
      for (int x = 0; x < 3; ++x) {
        kkt_->at(pos_index(b, x), col) = t(x);
        if (b >= 1) kkt_->at(pos_index(b - 1, x), col) = 0.0 - t(x);
      }
      kkt_->at(col, col) = -eps_;
      shift_[col] = eps_;
      rhs_[col] = -(e.squaredNorm() - pb_.l * pb_.l) / (2 * pb_.l);
    }
    // Inequalities, condensed: barrier weight z / s and force mu / s, or the penalty's.
    for (int k = 0; k < kKinds; ++k)
      for (int b = 0; b < n; ++b) {
        const Con& c = cons_[k][b];
        if (!c.present) continue;
        double w, g;
        if (c.penalty) {
          const double e = c.v - target(c);
          if (e <= 0) continue;
          w = rho_;
          g = rho_ * e;
        } else {
          const double s = c.slack();
          w = c.z / s;
          g = mu_ / s;
        }
        // A wall constraint's row has one or two non-zero blocks of three: skip the zero ones.
        std::array<bool, 3> nonzero{};
        for (int q = 0; q < 3; ++q) nonzero[q] = b - 2 + q >= 0 && !(c.a[q].array() == 0.0).all();
        for (int q = 0; q < 3; ++q) {
          if (!nonzero[q]) continue;
          const int bq = b - 2 + q;
          grad_[bq] += g * c.a[q];
          for (int q2 = q; q2 < 3; ++q2)
            if (nonzero[q2]) addH(bq, b - 2 + q2, w * c.a[q] * c.a[q2].transpose());
        }
        if (c.has_hess && !c.penalty) {
          if (k == kW) addH(b, b, c.z * c.hess);
          else if (is_segment_kind(k)) {
            const double sp = c.s_param;
            addH(b, b, c.z * sp * sp * c.hess);
            if (b >= 1) {
              addH(b - 1, b - 1, c.z * (1 - sp) * (1 - sp) * c.hess);
              addH(b - 1, b, c.z * sp * (1 - sp) * c.hess);
            }
          }
        }
      }
    for (int b = 0; b < n; ++b)
      for (int x = 0; x < 3; ++x) rhs_[pos_index(b, x)] = -grad_[b](x);
    store_position_blocks();
  }

  // x + alpha dx, then second-order corrections with the same factorisation (the constraints of
  // large barrier weight and the lengths, at the trial point), then exact lengths.
  void make_trial(const std::vector<Vec3>& P, double alpha, std::vector<Vec3>& out) {
    const int n = pb_.n, f = pb_.f;
    std::vector<Vec3>& Q = trial_q_;  // buffers reused by every trial (and swapped with `out`)
    std::vector<Vec3>& T = trial_t_;
    Q = P;
    for (int b = 0; b < n; ++b) Q[f + 1 + b] += alpha * step_[b];
    // Exact lengths first, and the corrections measured there: a long step that turns a stretch
    // of the chain (the wire sliding along a bent vessel) moves its far joints along straight
    // lines in P + alpha dx, but along arcs once each segment is re-laid with its new direction.
    // Residuals taken at the straight-line point would be those of a configuration far off the
    // one tried.
    reproject(Q, T);
    Q.swap(T);
    // One correction: once the trial is re-laid its lengths are exact to rounding, so only the
    // strongly weighted constraints that miss their linear model call for a solve (a second
    // round for the residual lengths alone corrected them by 1e-16 l, at one solve per trial).
    if (o_.second_order_correction) {
      std::vector<double>& rhs = trial_rhs_;
      rhs.assign(size_, 0.0);
      for (int b = 0; b < n; ++b) {
        const int j = f + 1 + b;
        rhs[nu_index(b)] = -((Q[j] - Q[j - 1]).squaredNorm() - pb_.l * pb_.l) / (2 * pb_.l);
      }
      bool any = false;
      const double w_min = 1e-2 * h_scale_;
      // A shaped tip's bend limit is on |theta - rest| in joint-angle space, which the chord
      // form (the angle to the rest direction) matches only to first order: the miss is
      // measured on the exact value, else the correction would chase the difference of the
      // two even at a zero step (and no step is acceptable).
      if (pb_.shaped) exact_energy(pb_, Q, false, es_soc_);
      for (int k = 0; k < kKinds; ++k)
        for (int b = 0; b < n; ++b) {
          const Con& c = cons_[k][b];
          if (!c.present) continue;
          const double w = c.penalty ? rho_ : c.z / c.slack();
          if (w < w_min) continue;
          const int j = f + 1 + b;
          double v;
          if (k == kW) v = wall_.evaluate(Q[j], nullptr, b) + pb_.r;
          else if (is_segment_kind(k)) v = segment_value_at_trial(c, P, Q, j, b);
          else if (pb_.shaped) v = bend_value(b, es_soc_);
          else v = pb_.s_theta * (chord(pb_, Q, rot_T_[b], j - 1).squaredNorm() - pb_.u_max);
          const double delta = v - (c.v + alpha * lin_change(c, b));  // the linear model's miss
          if (delta == 0) continue;
          // A segment's value at its frozen parameter is below the maximum the model predicted
          // once the maximum moves along the segment (it does at a crease, where the maximum
          // stays on the crease): only a miss towards the wall is real there.
          if (is_segment_kind(k) && delta < 0) continue;
          for (int q = 0; q < 3; ++q)
            if (b - 2 + q >= 0)
              for (int x = 0; x < 3; ++x) rhs[pos_index(b - 2 + q, x)] -= w * delta * c.a[q](x);
          any = true;
        }
      if (any) {
        kkt_->solve(rhs, corr_, shift_, 0);
        for (int b = 0; b < n; ++b) Q[f + 1 + b] += Vec3(corr_[pos_index(b, 0)], corr_[pos_index(b, 1)], corr_[pos_index(b, 2)]);
        reproject(Q, T);
        Q.swap(T);
      }
    }
    out.swap(Q);
  }

  // Segment constraint c's value at the trial Q (segment j - 1 .. j, neighbourhood b), for the
  // second-order correction: the wall value at its frozen parameter, plus, at a crease, the rise
  // of the maximum as the crease shifts along the segment (from the two sides' linear models at
  // the iterate P). Without it the correction misses what a contact sliding over a crease gains
  // at second order, and every full step's trial fails there by a few tenths of a micrometre
  // (phantom/1000: a dozen iterations of shortened steps over one crease). Only for shifts within
  // kCreaseShift of the segment: beyond, the linear sides are no model (a coarse mesh's facets end
  // and others take over).
  double segment_value_at_trial(const Con& c, const std::vector<Vec3>& P, const std::vector<Vec3>& Q, int j, int b) const {
    const double sp = c.s_param;
    const double frozen = wall_.evaluate((1 - sp) * Q[j - 1] + sp * Q[j], nullptr, b) + pb_.r;
    const Crease& cr = c.crease;
    if (!(cr.dm > 0)) return frozen;
    const Vec3 dq = (1 - sp) * (Q[j - 1] - P[j - 1]) + sp * (Q[j] - P[j]);
    const double shift = -cr.dg.dot(dq) / cr.dm;
    if (!(std::abs(shift) <= kCreaseShift)) return frozen;
    // Crease ahead (shift > 0): the frozen point lies on the rising side, and the maximum is up
    // that side; behind: on the falling side (slope m_rise - dm < 0), up that side backwards.
    return frozen + shift * (shift > 0 ? cr.m_rise : cr.m_rise - cr.dm);
  }

  // Moves the trial `T` (exactly evaluated in es_t, ws_t) so that every wall, segment and bend
  // constraint it violates, or comes nearer to than the linear model predicted, gets that
  // predicted slack back: one Newton step on those constraints, linearised at T, weighted far
  // above the rest of the (current) model, with the lengths; then exact lengths. False when
  // nothing needed it or the factorisation failed.
  bool project(const WallState& ws, double alpha, double ftb, std::vector<Vec3>& T,
               ExactState& es_t, WallState& ws_t) {
    const int n = pb_.n, f = pb_.f;
    // Built on its first use: most relaxations never project.
    if (!kkt_projection_) kkt_projection_ = std::make_unique<detail::KktSystem>(*kkt_, detail::KktSystem::SamePattern{});
    kkt_projection_->copy_values_from(*kkt_);
    std::vector<double> rhs(size_, 0.0);
    bool any = false;
    auto add = [&](int b, const std::array<Vec3, 3>& a, double excess, double w_model) {
      const double W = 1e4 * h_scale_ + 100 * w_model;
      for (int q = 0; q < 3; ++q) {
        const int bq = b - 2 + q;
        if (bq < 0) continue;
        for (int x = 0; x < 3; ++x) rhs[pos_index(bq, x)] -= W * excess * a[q](x);
        for (int q2 = q; q2 < 3; ++q2) add_block(*kkt_projection_, bq, b - 2 + q2, W * a[q] * a[q2].transpose());
      }
      any = true;
    };
    auto goal = [&](const Con& c, int b) {
      const double s = c.slack();
      return std::max(s - alpha * lin_change(c, b), (1 - ftb) * s);
    };
    for (int b = 0; b < n; ++b) {
      const int j = f + 1 + b;
      const Con& cw = cons_[kW][b];
      if (!cw.penalty) {
        const double v = ws_t.joint_d[b + 1] + pb_.r, target = cw.bound - goal(cw, b);
        if (v > target) add(b, {Vec3::Zero(), Vec3::Zero(), ws_t.joint_g[b + 1]}, v - target, cw.z / cw.slack());
      }
      if (seg_ok_[b] && ws_t.seg_interior[b]) {
        const Con& cs = cons_[kS][b];
        const double v = ws_t.seg_d[b] + pb_.r;
        const double s_now = seg_bound_[b] - (ws.seg_max[b] + pb_.r);
        const double target = seg_bound_[b] - (cs.present && !cs.penalty ? goal(cs, b) : 0.5 * s_now);
        if (v > target) {
          const double sp = ws_t.seg_s[b];
          add(b, {Vec3::Zero(), b >= 1 ? Vec3((1 - sp) * ws_t.seg_g[b]) : Vec3::Zero(), sp * ws_t.seg_g[b]}, v - target,
              cs.present && !cs.penalty ? cs.z / cs.slack() : 0.0);
        }
      }
      const Con& ct = cons_[kT][b];
      if (ct.present && !ct.penalty) {
        const double v = value(kT, b, es_t, ws_t), target = ct.bound - goal(ct, b);
        if (v > target) {
          const Mat3& Ri = rot_T_[b];
          const Vec3 d = chord(pb_, T, Ri, j - 1);
          const Vec3 w = 2 * pb_.s_theta * d / pb_.l;
          add(b, {b >= 2 ? Vec3(Ri.transpose() * w) : Vec3::Zero(), b >= 1 ? Vec3(-(w + Ri.transpose() * w)) : Vec3::Zero(), w},
              v - target, ct.z / ct.slack());
        }
      }
    }
    if (!any) return false;
    ++factorizations_;
    if (!kkt_projection_->factorize()) return false;
    kkt_projection_->solve(rhs, corr_, shift_, 0);
    std::vector<Vec3> Q = T;
    for (int b = 0; b < n; ++b) Q[f + 1 + b] += Vec3(corr_[pos_index(b, 0)], corr_[pos_index(b, 1)], corr_[pos_index(b, 2)]);
    reproject(Q, T);
    exact_energy(pb_, T, true, es_t);
    eval_trial_walls(T, ws_t);
    return true;
  }

  // A trial (evaluated in ws_t) put the interior peak of a segment past its bound at a parameter
  // where the iterate (P, ws) models none: the iterate's segment is searched around that parameter,
  // and when it has a peak near the wall there that its model lacks, that parameter becomes the
  // segment's hint and ws is evaluated again (true: the constraints must be built again).
  // With `only`, just the segments of its kS entries (a probed trial: the others are not evaluated).
  bool remodel_unseen_peak(const std::vector<Vec3>& P, WallState& ws, const WallState& ws_t,
                           const std::vector<std::pair<int, int>>* only = nullptr) {
    const int n = pb_.n, f = pb_.f;
    const double near_level = near_wall_level(pb_);
    // Segment b: true when it has a missed peak (and now a hint there).
    auto search = [&](int b) {
      if (!seg_ok_[b] || !ws_t.seg_interior[b] || !(ws_t.seg_d[b] + pb_.r >= seg_bound_[b])) return false;
      const double s_t = ws_t.seg_s[b];
      auto modelled = [&](double s) {  // one of the iterate's peaks of the segment
        if (ws.seg_interior[b] && std::abs(ws.seg_s[b] - s) <= kHintSpacing) return true;
        for (int x = 0; x < kExtraCreases; ++x)
          if (ws.seg2_found[x * n + b] && std::abs(ws.seg2_s[x * n + b] - s) <= kHintSpacing) return true;
        return false;
      };
      if (modelled(s_t)) return false;
      Peaks peaks;
      const int found = interior_max(wall_, b, P[f + b], P[f + b + 1], ws.joint_d[b], ws.joint_d[b + 1], ws.joint_g[b],
                                     ws.joint_g[b + 1], near_level, peaks, s_t);
      // A peak near the wall that the model lacks (one farther from it, which the search reports
      // when it is the segment's largest, cannot cut a step).
      bool missed = false;
      for (int x = 0; x < found; ++x) missed = missed || (peaks[x].d > near_level && !modelled(peaks[x].s));
      if (!missed) return false;
      hints_[b] = s_t;  // from now on every evaluation of the segment searches there
      if (debug_)
        for (int x = 0; x < found; ++x)
          std::fprintf(stderr, "  remodel segment %d hint %.6f: peak %d at %.6f, %.3g above the iterate's max (at %.6f)\n",
                       b, s_t, x, peaks[x].s, peaks[x].d - ws.seg_max[b], ws.seg_s[b]);
      return true;
    };
    bool changed = false;
    if (only == nullptr)
      for (int b = 0; b < n; ++b) changed = search(b) || changed;
    else
      for (const auto& [k, b] : *only)
        if (k == kS) changed = search(b) || changed;
    if (!changed) return false;
    eval_walls(pb_, wall_, P, ws, nullptr, &hints_);
    // The missed peak may be on or past the segment's bound: as for a start there, the bound moves
    // halfway to the tolerance, or the segment is restored by its penalty (room_for_segment).
    for (int b = 0; b < n; ++b)
      if (seg_ok_[b]) seg_ok_[b] = room_for_segment(ws.seg_max[b] + pb_.r, seg_bound_[b]);
    return true;
  }

  // The walls of a trial: the modelled further maxima at their frozen parameters, and every hint.
  void eval_trial_walls(const std::vector<Vec3>& T, WallState& w) const { eval_walls(pb_, wall_, T, w, &frozen_s2_, &hints_); }

  // A segment of `w` whose interior maximum reaches past its bound (the local correction of
  // joints cannot see it).
  bool peak_past_bound(const WallState& w, int b) const {
    return seg_ok_[b] && w.seg_interior[b] && !(w.seg_max[b] + pb_.r < seg_bound_[b]);
  }

  // Local wall correction of a trial `T` with exact lengths: joint by joint from the fixed end,
  // each joint is placed at distance l from its (already placed) predecessor toward its trial
  // position and, when its wall value is worse than the linear model predicted for the step
  // `alpha` (a straight step along a curved wall leaves it at second order), moved on that sphere
  // along the wall gradient back to the predicted value (1-D Newton, at most 4 wall evaluations).
  // Lengths stay exact; joints not in violation keep their trial position unless a predecessor
  // moved.
  // With `now` (the iterate's walls) and `failed` (a corrected trial that was still
  // inadmissible): each segment whose peak was past its bound in `failed` is also turned until
  // the point at that peak's parameter is back at half the iterate's slack.
  void follow_wall(const std::vector<Vec3>& T, double alpha, std::vector<Vec3>& out, const WallState* now = nullptr,
                   const WallState* failed = nullptr) const {
    const int n = pb_.n, f = pb_.f;
    out = T;
    for (int b = 0; b < n; ++b) {
      const int j = f + 1 + b;
      Vec3 e = T[j] - out[j - 1];
      if (!(e.norm() > 1e-12 * pb_.l)) e = out[j - 1] - out[j - 2];
      Vec3 u = e.normalized();
      out[j] = out[j - 1] + pb_.l * u;
      // The point at parameter sp of the segment moved on the sphere of radius l around the
      // predecessor, along the wall gradient, until its wall value is at most `target`.
      auto pull_back = [&](double sp, double target) {
        for (int it = 0; it < 4; ++it) {
          Vec3 g;
          const Vec3 q = out[j - 1] + sp * pb_.l * u;
          const double v = wall_.evaluate(q, &g, b) + pb_.r;
          if (!(v > target)) break;
          const Vec3 gt = g - g.dot(u) * u;
          const double g2 = gt.squaredNorm();
          if (!(g2 > 1e-6)) break;
          u = (q - (v - target) * gt / g2 - out[j - 1]).normalized();
          out[j] = out[j - 1] + pb_.l * u;
        }
      };
      const Con& c = cons_[kW][b];
      if (!c.present || c.penalty) continue;
      const double s = c.slack();
      pull_back(1.0, c.bound - std::max(s - alpha * lin_change(c, b), (1 - ftb_) * s));
      if (now != nullptr && failed != nullptr && peak_past_bound(*failed, b)) {
        const double slack_now = seg_bound_[b] - (now->seg_max[b] + pb_.r);
        pull_back(std::max(failed->seg_s[b], 0.05), seg_bound_[b] - 0.5 * std::max(slack_now, 0.0));
      }
    }
  }

  // Exact lengths: each segment keeps its new direction and gets length l, from the fixed end on.
  void reproject(const std::vector<Vec3>& Q, std::vector<Vec3>& out) const {
    out = Q;
    for (int j = pb_.f + 1; j <= pb_.N; ++j) {
      Vec3 e = Q[j] - Q[j - 1];
      if (!(e.norm() > 1e-12 * pb_.l)) e = out[j - 1] - out[j - 2];  // degenerate: keep straight
      out[j] = out[j - 1] + pb_.l * e.normalized();
    }
  }

  const Problem& pb_;
  NearWall wall_;
  std::vector<WallNeighbourhood> hoods_;  // per free segment, for wall_
  const RelaxOptions& o_;
  int max_iter_;
  double step_tol_;
  double energy_tol_;
  int size_ = 0;
  std::vector<double> damped_;  // damp_to_length's solution
  // Joint i's chord d_i and G'(|d_i|^2), G''(|d_i|^2) at the iterate (update_chord_terms).
  struct ChordTerms {
    Vec3 d = Vec3::Zero();
    double g1 = 0, g2 = 0;
  };
  std::vector<ChordTerms> chord_terms_;
  std::vector<Vec3> residual_;  // barrier_error's dual residual
  std::vector<Vec3> trial_q_, trial_t_;  // make_trial's buffers
  std::vector<double> trial_rhs_;
  std::unique_ptr<detail::KktSystem> kkt_, kkt_projection_;  // in this order: the twin goes first
  std::vector<std::pair<int, int>> probe_;  // (kind, block): probe_step
  std::vector<std::array<int, 9>> block_slots_;  // the position blocks' slots, in kkt_ and kkt_projection_ alike
  std::vector<Mat3> position_blocks_;            // assemble's sums (addH)
  std::array<std::vector<Con>, kKinds> cons_;
  std::array<double, kKinds> nominal_{}, tolerance_{};
  std::vector<double> seg_bound_;
  std::vector<double> frozen_s2_;  // parameters of the modelled further maxima, x * n + segment (NaN: none)
  std::vector<double> hints_;      // per segment: where a trial last found a peak the model lacked (NaN: none)
  std::vector<char> seg_ok_;
  std::vector<double> nu_;
  std::vector<Vec3> step_, grad_;
  std::vector<double> rhs_, sol_, shift_, corr_;
  std::vector<Mat3> rot_T_;
  ExactState es_soc_;  // make_trial's exact bends of a shaped tip
  double mu_ = 0, rho_ = 0;
  double h_scale_ = 1, e_scale_ = 1, eps_ = 1e-10;
  double curvature_depth_ = wall_.wall.curvature_depth_mm();  // WallDistance::curvature_depth_mm
  int factorizations_ = 0;
  double ftb_ = 0.99;            // fraction to the boundary of the current step
  double last_slope_ = 0;        // merit slope of the last Newton step (debug output)
  std::vector<Vec3> local_;     // follow_wall's trial and its exact evaluation
  ExactState es_l_;
  WallState ws_l_;
  bool start_feasible_ = false;
  bool debug_ = std::getenv("GWSIM_RELAX_DEBUG") != nullptr;
};

}  // namespace
namespace {

void require(bool ok, const std::string& field, const std::string& reason) {
  if (!ok) throw InvalidInputError(field, reason);
}

Problem make_problem(const navigation::Guidewire& wire) {
  const navigation::WireProperties& p = wire.properties;
  Problem pb;
  pb.wire = &wire;
  pb.N = wire.segment_count();
  pb.f = navigation::first_free_joint(wire);
  pb.n = pb.N - pb.f;
  pb.l = p.segment_length_mm;
  pb.r = p.radius_mm;
  pb.k = p.stiffness;
  pb.kh = p.home_springs.home_spring_stiffness;
  pb.theta_max = p.theta_max_rad;
  pb.rest.assign(pb.N, Eigen::Vector2d::Zero());
  for (int i = 1; i < pb.N; ++i) {
    pb.rest[i] = navigation::rest_angle(wire, i);
    if (pb.rest[i].x() != 0.0 || pb.rest[i].y() != 0.0) pb.shaped = true;
  }
  pb.sheath_frame.col(2) = wire.insertion_direction;
  pb.sheath_frame.col(0) = wire.insertion_normal;
  pb.sheath_frame.col(1) = wire.insertion_direction.cross(wire.insertion_normal);
  pb.chord.k = pb.k;
  pb.chord.kh_l2 = pb.kh * pb.l * pb.l;
  pb.u_max = 2.0 - 2.0 * std::cos(pb.theta_max);
  pb.s_theta = pb.l / (2.0 * std::sqrt(pb.u_max));
  return pb;
}

void validate_input(const navigation::Guidewire& wire, const RelaxOptions& o) {
  navigation::validate(wire.properties);
  require(wire.segment_count() == wire.properties.segment_count, "joint_angles_rad",
          "size must equal properties.segment_count");
  for (const auto& a : wire.joint_angles_rad) require(a.allFinite(), "joint_angles_rad", "must be finite");
  require(wire.insertion_point_mm.allFinite(), "insertion_point_mm", "must be finite");
  require(wire.insertion_direction.allFinite() && std::abs(wire.insertion_direction.norm() - 1.0) < 1e-9,
          "insertion_direction", "must be a unit vector");
  require(wire.insertion_normal.allFinite() && std::abs(wire.insertion_normal.norm() - 1.0) < 1e-9 &&
              std::abs(wire.insertion_normal.dot(wire.insertion_direction)) < 1e-9,
          "insertion_normal", "must be a unit vector perpendicular to insertion_direction");
  require(std::isfinite(wire.insertion_depth_mm) && wire.insertion_depth_mm >= 0 &&
              wire.insertion_depth_mm <= navigation::wire_length_mm(wire.properties) + 1e-9,
          "insertion_depth_mm", "must be in 0..segment_count*segment_length_mm");
  require(std::isfinite(wire.twist_rad), "twist_rad", "must be finite");
  require(std::isfinite(o.wall_tolerance_mm) && o.wall_tolerance_mm >= 0, "wall_tolerance_mm", "must be >= 0");
  require(std::isfinite(o.angle_tolerance_rad) && o.angle_tolerance_rad >= 0, "angle_tolerance_rad", "must be >= 0");
  require(std::isfinite(o.step_tolerance_mm), "step_tolerance_mm", "must be finite");
  require(std::isfinite(o.energy_tolerance) && o.energy_tolerance >= 0, "energy_tolerance", "must be >= 0");
  require(std::isfinite(o.max_step_mm), "max_step_mm", "must be finite");
  require(std::isfinite(o.long_step_damping_caps) && !(o.long_step_damping_caps > 0 && o.long_step_damping_caps < 1),
          "long_step_damping_caps", "must be >= 1, or <= 0 (off)");
  require(o.max_line_search_steps >= 1, "max_line_search_steps", "must be >= 1");
}

double wall_violation_of(const Problem& pb, const NearWall& wall, const std::vector<Vec3>& P,
                         const std::vector<double>* hints = nullptr) {
  if (pb.n <= 0) return 0.0;
  WallState ws;
  eval_walls(pb, wall, P, ws, nullptr, hints);
  double v = 0;
  for (double m : ws.seg_max) v = std::max(v, m + pb.r);
  return v;
}

double length_error(const navigation::Guidewire& w) {
  const double l = w.properties.segment_length_mm;
  double e = 0;
  for (std::size_t i = 0; i + 1 < w.joint_positions_mm.size(); ++i)
    e = std::max(e, std::abs((w.joint_positions_mm[i + 1] - w.joint_positions_mm[i]).norm() - l) / l);
  return e;
}

}  // namespace

double home_spring_energy(const navigation::Guidewire& wire) {
  require(static_cast<int>(wire.joint_positions_mm.size()) == wire.segment_count() + 1, "joint_positions_mm",
          "expected segment_count+1 points");
  const Problem pb = make_problem(wire);
  ExactState es;
  exact_energy(pb, wire.joint_positions_mm, false, es);
  return es.home;
}

double relaxation_energy(const navigation::Guidewire& wire) {
  return navigation::bending_energy(wire) + home_spring_energy(wire);
}

namespace {
// The largest signed distance + r of `samples` + 1 evenly spaced points of segment i.
double largest_on_segment(const navigation::Guidewire& wire, const WallDistance& wall, int i, int samples) {
  double top = -std::numeric_limits<double>::infinity();
  for (int s = 0; s <= samples; ++s) {
    const double u = static_cast<double>(s) / samples;
    const Vec3 q = (1 - u) * wire.joint_positions_mm[i] + u * wire.joint_positions_mm[i + 1];
    top = std::max(top, wall.signed_distance_mm(q) + wire.properties.radius_mm);
  }
  return top;
}
}  // namespace

double max_wall_violation_mm(const navigation::Guidewire& wire, const WallDistance& wall, int samples) {
  require(samples >= 1, "samples_per_segment", "must be >= 1");
  double v = 0;
  for (int i = navigation::first_free_joint(wire); i < wire.segment_count(); ++i)
    v = std::max(v, largest_on_segment(wire, wall, i, samples));
  return v;
}

double fine_wall_violation_mm(const navigation::Guidewire& wire, const WallDistance& wall, double step_mm) {
  require(std::isfinite(step_mm) && step_mm > 0, "step_mm", "must be > 0");
  constexpr int kCoarse = 16;
  const double slope = wall.max_slope();
  double worst = 0;
  for (int i = navigation::first_free_joint(wire); i < wire.segment_count(); ++i) {
    const double length = (wire.joint_positions_mm[i + 1] - wire.joint_positions_mm[i]).norm();
    const double top = largest_on_segment(wire, wall, i, kCoarse);
    worst = std::max(worst, top);
    if (top + 0.5 * slope * length / kCoarse < 0) continue;
    worst = std::max(worst, largest_on_segment(wire, wall, i, std::max(kCoarse, static_cast<int>(std::ceil(length / step_mm)))));
  }
  return worst;
}

RelaxResult relax(const navigation::Guidewire& input, const WallDistance& wall, const RelaxOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  validate_input(input, options);
  RelaxResult res;
  res.wire = input;
  navigation::update_positions(res.wire);
  const Problem pb = make_problem(res.wire);
  res.bending_energy_before_nmm = navigation::bending_energy(res.wire);
  res.energy_before_nmm = res.bending_energy_before_nmm + home_spring_energy(res.wire);

  const navigation::HomeSpringParameters& hs = input.properties.home_springs;
  const int max_iter = options.max_iterations >= 0 ? options.max_iterations : hs.max_iterations;
  const double step_tol = options.step_tolerance_mm >= 0 ? options.step_tolerance_mm : hs.tolerance_mm;

  std::vector<Vec3> P = res.wire.joint_positions_mm;
  // Deeper than this a constraint is far from its bound for the Newton model (a step moves a
  // joint at most 4 max(l, r), and every trial is checked with exact values near the wall).
  const NearWall near_wall{wall, pb.r + 2.0 * pb.l + 1.0};
  if (pb.n <= 0 || (pb.k == 0.0 && pb.kh == 0.0)) {
    res.status = RelaxStatus::NothingToRelax;
    res.max_wall_violation_mm = wall_violation_of(pb, near_wall, res.wire.joint_positions_mm);
  } else {
    Solver solver(pb, near_wall, options, max_iter, step_tol);
    res.status = solver.run(P, res.iterations, res.factorizations, res.last_step_mm);
    res.active_constraints = solver.active_count();
    res.start_feasible = solver.start_feasible();
    // Angles from the relaxed positions; the sheath part keeps its input angles exactly.
    std::vector<Eigen::Vector2d> angles = navigation::angles_from_positions(res.wire, P);
    for (int i = 0; i < pb.f; ++i) angles[i] = input.joint_angles_rad[i];
    const navigation::Guidewire start = res.wire;
    res.wire.joint_angles_rad = std::move(angles);
    navigation::update_positions(res.wire);
    // No feasible improvement on a feasible start: the input itself (the round trip through
    // angles would cost it a rounding error).
    if (solver.start_feasible() &&
        navigation::bending_energy(res.wire) + home_spring_energy(res.wire) >= res.energy_before_nmm)
      res.wire = start;
    res.max_wall_violation_mm = wall_violation_of(pb, solver.wall(), res.wire.joint_positions_mm, &solver.hints());
  }
  res.bending_energy_after_nmm = navigation::bending_energy(res.wire);
  res.energy_after_nmm = res.bending_energy_after_nmm + home_spring_energy(res.wire);
  res.max_angle_violation_rad = std::max(0.0, navigation::max_free_joint_deviation(res.wire) - pb.theta_max);
  res.max_length_error = length_error(res.wire);
  res.time_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace gwsim::relax
