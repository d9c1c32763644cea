// Home-spring relaxation: SQP in joint-position space with a banded KKT system (CHOLMOD).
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
  double total() const { return bending + home; }
};

void exact_energy(const Problem& pb, const std::vector<Vec3>& P, bool need_rot, ExactState& out) {
  const int N = pb.N;
  const double l = pb.l;
  out.bending = out.home = 0;
  out.angle_excess = -std::numeric_limits<double>::infinity();
  if (need_rot) out.rest_rot.assign(N, Mat3::Identity());
  out.excess.assign(N, -std::numeric_limits<double>::infinity());
  const int first_checked = std::max(pb.f, 1);
  if (!pb.shaped) {
    Vec3 prev = (P[1] - P[0]).normalized();
    for (int i = 1; i < N; ++i) {
      const Vec3 t = (P[i + 1] - P[i]).normalized();
      const double theta = std::atan2(prev.cross(t).norm(), prev.dot(t));
      out.bending += 0.5 * pb.k * theta * theta;
      out.home += 0.5 * pb.kh * l * l * (t - prev).squaredNorm();
      if (i >= first_checked) {
        out.excess[i] = theta - pb.theta_max;
        out.angle_excess = std::max(out.angle_excess, out.excess[i]);
      }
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
      if (i >= first_checked) {
        out.excess[i] = dev.norm() - pb.theta_max;
        out.angle_excess = std::max(out.angle_excess, out.excess[i]);
      }
    }
    if (s >= 1e-15) F = joint_rotation(F, omega) * F;
    prev_t = t;
  }
}

// ---------------------------------------------------------------------------------------------
// Wall values along the free part of the chain.
struct WallState {
  std::vector<double> joint_d;  // index j - f, j = f..N (j = f is fixed: only used for segment f)
  std::vector<Vec3> joint_g;
  std::vector<double> seg_s, seg_d;  // interior maximum of segment i (index i - f), when present
  std::vector<Vec3> seg_g;
  std::vector<char> seg_interior;  // the segment's largest distance lies strictly inside it
  std::vector<double> seg_max;     // max over the whole segment (ends included)
};

void eval_walls(const Problem& pb, const WallDistance& wall, const std::vector<Vec3>& P, bool gradients,
                WallState& ws) {
  const int n = pb.n, f = pb.f;
  ws.joint_d.resize(n + 1);
  ws.joint_g.resize(n + 1);
  ws.seg_s.resize(n);
  ws.seg_d.resize(n);
  ws.seg_g.resize(n);
  ws.seg_interior.assign(n, 0);
  ws.seg_max.resize(n);
  for (int a = 0; a <= n; ++a)
    ws.joint_d[a] = wall.evaluate(P[f + a], gradients && a > 0 ? &ws.joint_g[a] : nullptr);
  for (int a = 0; a < n; ++a) {
    const Vec3& p0 = P[f + a];
    const Vec3& p1 = P[f + a + 1];
    const double d0 = ws.joint_d[a], d1 = ws.joint_d[a + 1];
    const double dm = wall.evaluate(0.5 * (p0 + p1), nullptr);
    // Parabola through s = 0, 1/2, 1; its vertex, when a maximum inside, refines the estimate.
    const double A = 2 * d0 - 4 * dm + 2 * d1, B = -3 * d0 + 4 * dm - d1;
    double best_s = 0.5, best_d = dm;
    if (A < 0) {
      const double s = -B / (2 * A);
      if (s > 0.02 && s < 0.98 && std::abs(s - 0.5) > 1e-3) {
        const double ds = wall.evaluate((1 - s) * p0 + s * p1, nullptr);
        if (ds > best_d) best_s = s, best_d = ds;
      }
    }
    const double ends = std::max(d0, d1);
    ws.seg_max[a] = std::max(ends, best_d);
    if (best_d > ends) {
      ws.seg_interior[a] = 1;
      ws.seg_s[a] = best_s;
      ws.seg_d[a] = gradients ? wall.evaluate((1 - best_s) * p0 + best_s * p1, &ws.seg_g[a]) : best_d;
    }
  }
}

// Largest wall value strictly inside segment p0-p1 from the parabola through s = 0, 1/2, 1 and
// its vertex (as eval_walls); -inf when the ends are the largest.
double segment_interior_max_of(const WallDistance& wall, const Vec3& p0, const Vec3& p1) {
  const double d0 = wall.evaluate(p0, nullptr), d1 = wall.evaluate(p1, nullptr);
  const double dm = wall.evaluate(0.5 * (p0 + p1), nullptr);
  const double A = 2 * d0 - 4 * dm + 2 * d1, B = -3 * d0 + 4 * dm - d1;
  double best = dm;
  if (A < 0) {
    const double s = -B / (2 * A);
    if (s > 0.02 && s < 0.98 && std::abs(s - 0.5) > 1e-3) best = std::max(best, wall.evaluate((1 - s) * p0 + s * p1, nullptr));
  }
  return best > std::max(d0, d1) ? best : -std::numeric_limits<double>::infinity();
}

// Total violation (mm-ish): walls past r - tol and bends past theta_max + tol, over the free part.
double violation(const Problem& pb, const WallState& ws, const ExactState& es, const RelaxOptions& o) {
  double v = 0;
  for (int a = 0; a < pb.n; ++a) v += std::max(0.0, ws.seg_max[a] + pb.r - o.wall_tolerance_mm);
  v += pb.l * std::max(0.0, es.angle_excess - o.angle_tolerance_rad);
  return v;
}

// ---------------------------------------------------------------------------------------------
// Constraint slots. Free position p_j (j = f+1..N) is block b = j - f - 1; block b holds
// [p_j (3), L: length of segment j-1, W: wall at p_j, S: interior wall point of segment j-1,
//  T: bend of joint j-1]. Every constraint sits after all the positions it involves.
enum Slot { kL = 0, kW = 1, kS = 2, kT = 3, kSlots = 4 };
constexpr int kBlock = 3 + kSlots;

struct Row {
  std::array<Vec3, 3> a;  // coefficients on blocks b-2, b-1, b
  double c = 0;           // value (<= 0 feasible; = 0 for lengths)
  bool present = false;
};

struct Rows {
  std::array<std::vector<Row>, kSlots> rows;
  void resize(int n) {
    for (auto& v : rows) v.assign(n, Row{});
  }
};

Mat3 psd(const Mat3& H) {
  Eigen::SelfAdjointEigenSolver<Mat3> es(H);
  const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);
  return es.eigenvectors() * ev.asDiagonal() * es.eigenvectors().transpose();
}

// Chord vector d_i = t_i - R_i t_{i-1} with t = e / l (linear in positions), for joint i.
Vec3 chord(const Problem& pb, const std::vector<Vec3>& P, const Mat3& R, int i) {
  return ((P[i + 1] - P[i]) - R * (P[i] - P[i - 1])) / pb.l;
}

class Solver {
 public:
  Solver(const Problem& pb, const WallDistance& wall, const RelaxOptions& o, int max_iter, double step_tol)
      : pb_(pb), wall_(wall), o_(o), max_iter_(max_iter), step_tol_(step_tol) {
    const int n = pb.n;
    size_ = kBlock * n;
    std::vector<std::pair<int, int>> e;
    auto add_block_pair = [&](int ba, int bb) {
      if (ba < 0 || bb < 0) return;
      for (int x = 0; x < 3; ++x)
        for (int y = 0; y < 3; ++y) e.emplace_back(kBlock * ba + x, kBlock * bb + y);
    };
    for (int b = 0; b < n; ++b) {
      for (int d = 0; d <= 2; ++d) add_block_pair(b - d, b);
      for (int s = 0; s < kSlots; ++s) {
        const int col = kBlock * b + 3 + s;
        e.emplace_back(col, col);
        for (int k = 0; k < 3; ++k) {
          const int blk = b - 2 + k;
          if (blk < 0) continue;
          for (int x = 0; x < 3; ++x) e.emplace_back(kBlock * blk + x, col);
        }
      }
    }
    kkt_ = std::make_unique<detail::KktSystem>(size_, std::move(e));
    rows_.resize(n);
    nu_.assign(kSlots, std::vector<double>(n, 0.0));
    active_.assign(kSlots, std::vector<char>(n, 0));
    dropped_.assign(kSlots, std::vector<char>(n, 0));
    h_scale_ = (pb.k + pb.kh * pb.l * pb.l) / (pb.l * pb.l);
    eps_ = 1e-10 * h_scale_;
    margin_ = 0.5 * o.wall_tolerance_mm;
  }

  RelaxStatus run(std::vector<Vec3>& P, int& iterations, int& factorizations, double& last_step) {
    ExactState es;
    WallState ws;
    exact_energy(pb_, P, true, es);
    eval_walls(pb_, wall_, P, true, ws);
    double energy = es.total();
    double viol = violation(pb_, ws, es, o_);
    double tau = 1e-9 * h_scale_;
    const double tau_min = tau;
    iterations = 0;
    factorizations_ = 0;
    last_step = 0;
    RelaxStatus status = RelaxStatus::MaxIterations;
    std::vector<Vec3> trial(P.size()), stepped(P.size()), best(P.size());
    ExactState es_t;
    WallState ws_t;
    while (iterations < max_iter_) {
      energy_ = energy;
      viol_ = viol;
      bool accepted = false;
      bool converged = false;
      int blocking_rounds = 0;
      for (int retry = 0; retry < 8 && !accepted; ++retry) {
        if (blocking_rounds == 0) build_rows(P, es, ws);
        if (!solve_qp(P, es, tau)) {
          tau = std::max(tau * 100, 1e-6 * h_scale_);
          continue;
        }
        double move = 0;
        for (int b = 0; b < pb_.n; ++b) move = std::max(move, step_[b].norm());
        last_step = move;
        const bool small = move <= step_tol_ && viol == 0.0;
        const double max_step = o_.max_step_mm > 0 ? o_.max_step_mm : 0.5 * pb_.l;
        const double scale = move > max_step ? max_step / move : 1.0;
        last_scaled_ = scale < 1.0;
        // Line search on the exact energy, feasibility checked after re-projection.
        double alpha = scale;
        bool blocked = false;
        for (int ls = 0; ls < o_.max_line_search_steps && !accepted; ++ls, alpha *= 0.5) {
          make_trial(P, alpha, stepped);
          // Second-order correction first (lengths and working-set residuals at the trial point,
          // same factorisation), so the sequential length re-projection hardly shifts the chain.
          const bool corrected = o_.second_order_correction && correct(stepped, trial);
          if (!corrected) reproject(stepped, trial);
          last_alpha_ = alpha;
          if (try_accept(trial, energy, viol, alpha, es_t, ws_t)) {
            accepted = true;
            break;
          }
          // Points that slid past a curved wall: push them back along the wall normal and
          // re-project the lengths (a projected step) before giving up the step length.
          if (viol == 0.0 && project_walls(trial, ws_t, projected_)) {
            if (try_accept(projected_, energy, viol, alpha, es_p_, ws_p_)) {
              trial.swap(projected_);
              std::swap(es_t, es_p_);
              std::swap(ws_t, ws_p_);
              accepted = true;
              break;
            }
          }
          // Constraints outside the working set that the full step runs into: add them and
          // re-solve (a nonlinear active-set update) instead of crawling with tiny steps.
          if (ls == 0 && blocking_rounds < 4 && add_blocking(P, ws_t, es_t)) {
            blocked = true;
            break;
          }
          if (corrected) {
            reproject(stepped, trial);
            if (try_accept(trial, energy, viol, alpha, es_t, ws_t)) {
              accepted = true;
              last_alpha_ = -alpha;
              break;
            }
          }
          if (small || no_descent()) break;  // nothing left to gain: done
        }
        if (blocked) {
          ++blocking_rounds;
          --retry;
          continue;
        }
        // A model step that predicts no energy decrease (only the working set's aim point
        // moves it) is a KKT point to rounding: halving it or damping it gains nothing.
        if (small || (!accepted && no_descent())) {
          converged = true;
          break;
        }
        if (!accepted) tau = std::max(tau * 1000, 1e-3 * h_scale_);
        blocking_rounds = 0;
      }
      if (debug_) std::fprintf(stderr, "it %d E %.10g viol %.3g step %.3g alpha %.3g tau %.3g act %d passes %d acc %d\n", iterations, energy, viol, last_step, last_alpha_, tau, active_count(), last_passes_, accepted ? 1 : 0);
      if (accepted) {
        P.swap(trial);
        std::swap(es, es_t);
        std::swap(ws, ws_t);
        // The accepted point's walls with gradients and rotations for the next model.
        exact_energy(pb_, P, true, es);
        eval_walls(pb_, wall_, P, true, ws);
        energy = es.total();
        viol = violation(pb_, ws, es, o_);
        ++iterations;
        // Levenberg-Marquardt control of the damping: a long chain has very soft global modes
        // along which the local model (tangent-plane walls) is valid only nearby.
        const double a = std::abs(last_alpha_);
        if (a < 0.2 || last_scaled_) tau = std::min(std::max(tau * 10, 1e-6 * h_scale_), 1e6 * h_scale_);
        else if (a > 0.99) tau = std::max(tau * 0.25, tau_min);
      }
      if (converged) {
        status = RelaxStatus::Converged;
        break;
      }
      if (!accepted) {
        status = RelaxStatus::LineSearchFailed;
        break;
      }
    }
    factorizations = factorizations_;
    return status;
  }

  // Moves the free points of `T` that are nearer than r - margin to the wall back along the wall
  // gradient (a segment's interior point by least-norm moves of its free ends), then restores
  // exact lengths from the fixed end; a few rounds. False when nothing was violated or the
  // violation is too large for a local fix (more than a tenth of l).
  bool project_walls(const std::vector<Vec3>& T, const WallState& wt, std::vector<Vec3>& out) {
    const int n = pb_.n, f = pb_.f;
    const double tol = o_.wall_tolerance_mm;
    double worst = 0;
    for (int a = 0; a < n; ++a) worst = std::max(worst, wt.seg_max[a] + pb_.r);
    if (worst <= tol || worst > 0.1 * pb_.l) return false;
    out = T;
    const double target = -pb_.r - margin_;
    for (int round = 0; round < 6; ++round) {
      bool moved = false;
      for (int a = 0; a < n; ++a) {
        const int j1 = f + a + 1;  // segment a runs from joint j1 - 1 to j1 (joint f is fixed)
        Vec3 g;
        const double d1 = wall_.evaluate(out[j1], &g);
        if (d1 > target && g.squaredNorm() > 0) {
          out[j1] -= (d1 - target) / g.squaredNorm() * g;
          moved = true;
        }
        const double sm = segment_interior_max(out[j1 - 1], out[j1]);
        if (sm > target) {
          // Locate the interior maximum again for its gradient.
          double best_s = 0.5, best_d = -std::numeric_limits<double>::infinity();
          for (int k = 1; k < 8; ++k) {
            const double sk = k / 8.0;
            const double dk = wall_.evaluate((1 - sk) * out[j1 - 1] + sk * out[j1], nullptr);
            if (dk > best_d) best_d = dk, best_s = sk;
          }
          const double sp = best_s;
          const double ds = wall_.evaluate((1 - sp) * out[j1 - 1] + sp * out[j1], &g);
          const double excess = std::max(ds, sm) - target;
          if (excess > 0 && g.squaredNorm() > 0) {
            const bool first_fixed = j1 - 1 <= f;
            const double w0 = first_fixed ? 0.0 : 1 - sp, w1 = sp;
            const double nrm = w0 * w0 + w1 * w1;
            const Vec3 dq = -excess / g.squaredNorm() * g;
            if (!first_fixed) out[j1 - 1] += (w0 / nrm) * dq;
            out[j1] += (w1 / nrm) * dq;
            moved = true;
          }
        }
      }
      if (!moved) break;
      // Lengths by symmetric Gauss-Seidel sweeps (both free ends of a segment move), which keep
      // the fix local; a sequential re-projection from the fixed end would carry every length
      // change down the whole chain.
      for (int sweep = 0; sweep < 8; ++sweep) {
        const bool forward = sweep % 2 == 0;
        for (int a0 = 0; a0 < n; ++a0) {
          const int a = forward ? a0 : n - 1 - a0;
          const int j1 = f + a + 1;
          const Vec3 e = out[j1] - out[j1 - 1];
          const double len = e.norm();
          if (!(len > 1e-12)) continue;
          const Vec3 corr = ((len - pb_.l) / len) * e;
          if (j1 - 1 > f) {
            out[j1 - 1] += 0.5 * corr;
            out[j1] -= 0.5 * corr;
          } else {
            out[j1] -= corr;
          }
        }
      }
      std::vector<Vec3> tmp;
      reproject(out, tmp);
      if (debug_) {
        double shift = 0;
        for (std::size_t q = 0; q < out.size(); ++q) shift = std::max(shift, (tmp[q] - out[q]).norm());
        WallState w2;
        eval_walls(pb_, wall_, tmp, false, w2);
        double v2 = 0;
        int at = -1;
        for (int a = 0; a < n; ++a)
          if (w2.seg_max[a] + pb_.r > v2) v2 = w2.seg_max[a] + pb_.r, at = a;
        std::fprintf(stderr, "    project round %d worst-before %.3g reproject-shift %.3g worst %.3g at %d\n", round, worst, shift, v2, at);
      }
      out.swap(tmp);
    }
    return true;
  }

  bool no_descent() const { return viol_ == 0.0 && slope_ >= -1e-10 * (1.0 + std::abs(energy_)); }

  int active_count() const {
    int c = 0;
    for (int s = kW; s < kSlots; ++s)
      for (char a : active_[s]) c += a ? 1 : 0;
    return c;
  }

 private:
  int block_of(int joint) const { return joint - pb_.f - 1; }  // < 0: fixed

  void build_rows(const std::vector<Vec3>& P, const ExactState& es, const WallState& ws) {
    const int n = pb_.n, f = pb_.f;
    chords_.resize(n);
    seg_s_.assign(n, 0.5);
    rot_T_.assign(n, Mat3::Identity());
    for (int b = 0; b < n; ++b) {
      const int j = f + 1 + b;  // the block's position
      // Length of segment j-1, scaled: (|e|^2 - l^2) / (2 l), gradient e / l.
      {
        Row& R = rows_.rows[kL][b];
        const Vec3 e = P[j] - P[j - 1];
        const Vec3 t = e / pb_.l;
        R.a = {Vec3::Zero(), b >= 1 ? Vec3(-t) : Vec3::Zero(), t};
        R.c = (e.squaredNorm() - pb_.l * pb_.l) / (2 * pb_.l);
        R.present = true;
      }
      {
        Row& R = rows_.rows[kW][b];
        R.a = {Vec3::Zero(), Vec3::Zero(), ws.joint_g[b + 1]};
        R.c = ws.joint_d[b + 1] + pb_.r;
        R.present = true;
      }
      {
        Row& R = rows_.rows[kS][b];
        R.present = ws.seg_interior[b] != 0;
        if (R.present) {
          const double s = ws.seg_s[b];
          seg_s_[b] = s;
          R.a = {Vec3::Zero(), b >= 1 ? Vec3((1 - s) * ws.seg_g[b]) : Vec3::Zero(), s * ws.seg_g[b]};
          R.c = ws.seg_d[b] + pb_.r;
        } else {
          R.a = {Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};
          R.c = -1;
        }
      }
      {
        // Bend of joint i = j-1 in chord form: s_theta (|d_i|^2 - u_max); d_i involves p_{i-1}, p_i, p_{i+1}.
        const int i = j - 1;
        Row& R = rows_.rows[kT][b];
        R.present = i >= 1;
        if (R.present) {
          const Mat3& Ri = es.rest_rot[i];
          rot_T_[b] = Ri;
          const Vec3 d = chord(pb_, P, Ri, i);
          chords_[b] = d;
          const Vec3 w = 2 * pb_.s_theta * d / pb_.l;  // times C_a^T
          R.a = {b >= 2 ? Vec3(Ri.transpose() * w) : Vec3::Zero(),
                 b >= 1 ? Vec3(-(w + Ri.transpose() * w)) : Vec3::Zero(), w};
          R.c = pb_.s_theta * (d.squaredNorm() - pb_.u_max);
        } else {
          R.a = {Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};
          R.c = -1;
        }
      }
    }
    hess_cached_.assign(kSlots, std::vector<char>(n, 0));
    hess_.assign(kSlots, std::vector<Mat3>(n, Mat3::Zero()));
    // Wall curvature of the contacts that carried force in the last iteration.
    wall_hess_.assign(kSlots, std::vector<Mat3>());
    wall_hess_[kW].assign(n, Mat3::Zero());
    wall_hess_[kS].assign(n, Mat3::Zero());
    for (int b = 0; b < n; ++b) {
      const int j = f + 1 + b;
      if (active_[kW][b] && nu_[kW][b] > 0) wall_hess_[kW][b] = psd(wall_.hessian(P[j]));
      if (rows_.rows[kS][b].present && active_[kS][b] && nu_[kS][b] > 0) {
        const double sp = seg_s_[b];
        wall_hess_[kS][b] = psd(wall_.hessian((1 - sp) * P[j - 1] + sp * P[j]));
      }
    }
    // Working set: keep the previous one, add anything at or past its bound.
    const double act = 1e-6 + o_.wall_tolerance_mm;
    for (int s = kW; s < kSlots; ++s)
      for (int b = 0; b < n; ++b) {
        const Row& R = rows_.rows[s][b];
        if (!R.present) active_[s][b] = 0;
        else if (R.c > -act) active_[s][b] = 1;
      }
  }

  // Assembles H (Lagrangian Hessian + tau I) and the rows of the working set; gradient into rhs.
  void assemble(const std::vector<Vec3>& P, const ExactState& es, double tau, std::vector<double>& rhs) {
    const int n = pb_.n, f = pb_.f;
    kkt_->clear_values();
    rhs.assign(size_, 0.0);
    shift_.assign(size_, 0.0);
    grad_.assign(n, Vec3::Zero());
    auto addH = [&](int ba, int bb, const Mat3& M) {
      if (ba < 0 || bb < 0) return;
      for (int x = 0; x < 3; ++x)
        for (int y = 0; y < 3; ++y) {
          const int r = kBlock * ba + x, c = kBlock * bb + y;
          if (ba == bb && x > y) continue;  // upper triangle of a diagonal block
          if (ba > bb) {
            // stored as (c, r) in the upper triangle: add M^T
            if (c <= r) kkt_->at(c, r) += M(x, y);
          } else {
            kkt_->at(r, c) += M(x, y);
          }
        }
    };
    // Bending + home springs: joints i = f..N-1, d_i linear in p_{i-1}, p_i, p_{i+1}.
    for (int i = std::max(f, 1); i < pb_.N; ++i) {
      const Mat3& R = es.rest_rot[i];
      const Vec3 d = chord(pb_, P, R, i);
      double g1, g2;
      pb_.chord.derivs(d.squaredNorm(), g1, g2);
      const Mat3 M = 2 * g1 * Mat3::Identity() + 4 * g2 * d * d.transpose();
      const Vec3 gd = 2 * g1 * d;
      const std::array<Mat3, 3> C = {R / pb_.l, -(Mat3::Identity() + R) / pb_.l, Mat3::Identity() / pb_.l};
      const std::array<int, 3> blk = {block_of(i - 1), block_of(i), block_of(i + 1)};
      // Multiplier-weighted curvature of the bend limit (convex: only nu >= 0 counts).
      const int tb = block_of(i + 1);
      double nu_t = 0;
      if (tb >= 0 && active_[kT][tb]) nu_t = std::max(0.0, nu_[kT][tb]);
      for (int a = 0; a < 3; ++a) {
        if (blk[a] < 0) continue;
        grad_[blk[a]] += C[a].transpose() * gd;
        for (int c = a; c < 3; ++c) {
          if (blk[c] < 0) continue;
          Mat3 Hac = C[a].transpose() * M * C[c];
          if (nu_t > 0) Hac += nu_t * 2 * pb_.s_theta * C[a].transpose() * C[c];
          if (a == c) addH(blk[a], blk[a], Hac);
          else addH(blk[a], blk[c], Hac);
        }
      }
    }
    // Length constraint curvature, tension only (nu >= 0 keeps H positive definite).
    for (int b = 0; b < n; ++b) {
      const double nu = std::max(0.0, nu_[kL][b]);
      const double w = nu / pb_.l;
      Mat3 I = Mat3::Identity() * (w + tau);
      addH(b, b, I);
      if (w > 0) {
        if (b >= 1) {
          addH(b - 1, b - 1, Mat3::Identity() * w);
          addH(b - 1, b, -Mat3::Identity() * w);
        }
      }
    }
    for (int b = 0; b < n; ++b) {
      if (active_[kW][b] && nu_[kW][b] > 0) addH(b, b, nu_[kW][b] * wall_hess_[kW][b]);
      if (rows_.rows[kS][b].present && active_[kS][b] && nu_[kS][b] > 0) {
        const double sp = seg_s_[b], w = nu_[kS][b];
        const Mat3& Hs = wall_hess_[kS][b];
        addH(b, b, w * sp * sp * Hs);
        if (b >= 1) {
          addH(b - 1, b - 1, w * (1 - sp) * (1 - sp) * Hs);
          addH(b - 1, b, w * sp * (1 - sp) * Hs);
        }
      }
    }
    for (int b = 0; b < n; ++b)
      for (int x = 0; x < 3; ++x) rhs[kBlock * b + x] = -grad_[b](x);
    // Constraint columns.
    for (int b = 0; b < n; ++b)
      for (int s = 0; s < kSlots; ++s) {
        const int col = kBlock * b + 3 + s;
        const Row& R = rows_.rows[s][b];
        const bool on = s == kL || (R.present && active_[s][b]);
        if (!on) {
          kkt_->at(col, col) = -1.0;
          continue;
        }
        kkt_->at(col, col) = -eps_;
        shift_[col] = eps_;
        for (int k = 0; k < 3; ++k) {
          const int blk = b - 2 + k;
          if (blk < 0) continue;
          for (int x = 0; x < 3; ++x) kkt_->at(kBlock * blk + x, col) = R.a[k](x);
        }
        rhs[col] = -(R.c + (s == kL ? 0.0 : margin_));
      }
  }

  // Primal-dual active set on the QP; leaves the step in step_ and multipliers in nu_.
  bool solve_qp(const std::vector<Vec3>& P, const ExactState& es, double tau) {
    const int n = pb_.n;
    step_.assign(n, Vec3::Zero());
    std::vector<double> rhs, sol;
    for (auto& d : dropped_) std::fill(d.begin(), d.end(), 0);
    for (int pass = 0; pass < std::max(1, o_.max_active_set_iterations); ++pass) {
      assemble(P, es, tau, rhs);
      ++factorizations_;
      if (!kkt_->factorize()) return false;
      kkt_->solve(rhs, sol, shift_, 1);
      for (int b = 0; b < n; ++b) step_[b] = Vec3(sol[kBlock * b], sol[kBlock * b + 1], sol[kBlock * b + 2]);
      for (double v : sol)
        if (!std::isfinite(v)) return false;
      bool changed = false;
      for (int s = 0; s < kSlots; ++s)
        for (int b = 0; b < n; ++b) {
          const double nu = sol[kBlock * b + 3 + s];
          const Row& R = rows_.rows[s][b];
          if (s == kL) {
            nu_[s][b] = nu;
            continue;
          }
          if (!R.present) continue;
          if (active_[s][b]) {
            nu_[s][b] = nu;
            // Anti-cycling: a constraint leaves the working set at most once per iteration.
            if (nu < 0 && !dropped_[s][b]) active_[s][b] = 0, dropped_[s][b] = 1, changed = true;
          } else {
            double lin = R.c;
            for (int k = 0; k < 3; ++k)
              if (b - 2 + k >= 0) lin += R.a[k].dot(step_[b - 2 + k]);
            nu_[s][b] = 0;
            // The wall's curvature: a point sliding along a convex wall leaves the lumen at
            // second order although its linearisation stays inside. Predicting that here puts
            // the contact in the working set now (the correction then holds it on the wall)
            // instead of finding it one rejected line-search trial at a time.
            if (s != kT && lin <= 1e-12 && !dropped_[s][b]) lin += second_order_excess(P, s, b);
            if (lin > 1e-12 && !dropped_[s][b]) active_[s][b] = 1, changed = true;
          }
        }
      slope_ = 0;
      last_passes_ = pass + 1;
      for (int b = 0; b < n; ++b) slope_ += grad_[b].dot(step_[b]);
      if (!changed) break;
    }
    return true;
  }

  double segment_interior_max(const Vec3& p0, const Vec3& p1) const { return segment_interior_max_of(wall_, p0, p1); }

  // 1/2 dq^T H dq of the wall at the point of row (s, b) for the current step (0 when clearly far).
  double second_order_excess(const std::vector<Vec3>& P, int s, int b) {
    const int j = pb_.f + 1 + b;
    Vec3 dq, q;
    if (s == kW) {
      dq = step_[b];
      q = P[j];
    } else {
      const double sp = seg_s_[b];
      dq = sp * step_[b] + (b >= 1 ? Vec3((1 - sp) * step_[b - 1]) : Vec3::Zero());
      q = (1 - sp) * P[j - 1] + sp * P[j];
    }
    const double dq2 = dq.squaredNorm();
    const Row& R = rows_.rows[s][b];
    // Curvature of a lumen is below 1 / (lumen radius - r); 4 / mm bounds any vessel of interest.
    if (R.c + std::sqrt(dq2) * 1.0 + 2.0 * dq2 < -margin_) return 0.0;
    if (!hess_cached_[s][b]) {
      hess_[s][b] = psd(wall_.hessian(q));
      hess_cached_[s][b] = 1;
    }
    return 0.5 * dq.dot(hess_[s][b] * dq) + margin_;
  }

  // Adds to the working set the wall / bend constraints violated at a rejected trial point
  // (linearised at the current point P). True when something was added.
  bool add_blocking(const std::vector<Vec3>& P, const WallState& wt, const ExactState& et) {
    const int n = pb_.n, f = pb_.f;
    const double tol = o_.wall_tolerance_mm;
    bool added = false;
    if (debug_)
      for (int b = 0; b < n; ++b)
        if (wt.seg_max[b] + pb_.r > tol)
          std::fprintf(stderr, "    seg %d max %.3g joint %.3g/%.3g interior %d (%.3g, s %.2f) actW %d actS %d\n", b,
                       wt.seg_max[b] + pb_.r, wt.joint_d[b] + pb_.r, wt.joint_d[b + 1] + pb_.r, wt.seg_interior[b],
                       wt.seg_d[b] + pb_.r, wt.seg_s[b], active_[kW][b], active_[kS][b]);
    for (int b = 0; b < n; ++b) {
      const int j = f + 1 + b;
      if (!active_[kW][b] && wt.joint_d[b + 1] + pb_.r > tol) active_[kW][b] = 1, added = true;
      if (!active_[kS][b] && wt.seg_interior[b] && wt.seg_d[b] + pb_.r > tol) {
        Row& R = rows_.rows[kS][b];
        const double sp = wt.seg_s[b];
        Vec3 g;
        const double d = wall_.evaluate((1 - sp) * P[j - 1] + sp * P[j], &g);
        R.a = {Vec3::Zero(), b >= 1 ? Vec3((1 - sp) * g) : Vec3::Zero(), sp * g};
        R.c = d + pb_.r;
        R.present = true;
        seg_s_[b] = sp;
        active_[kS][b] = 1;
        added = true;
      }
      if (rows_.rows[kT][b].present && !active_[kT][b] && et.excess[j - 1] > o_.angle_tolerance_rad)
        active_[kT][b] = 1, added = true;
    }
    return added;
  }

  void make_trial(const std::vector<Vec3>& P, double alpha, std::vector<Vec3>& Q) const {
    Q = P;
    for (int b = 0; b < pb_.n; ++b) Q[pb_.f + 1 + b] += alpha * step_[b];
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

  // Second-order correction: re-solve with the constraint residuals at the (unprojected) trial
  // point, same matrix, and move the trial by the minimum-norm correction.
  // Two correction rounds: the second removes what the first left of the curvature error.
  bool correct(const std::vector<Vec3>& Q, std::vector<Vec3>& out) {
    if (!correct_once(Q, out)) return false;
    std::vector<Vec3> again;
    if (correct_once(out, again)) out.swap(again);
    return true;
  }

  bool correct_once(const std::vector<Vec3>& Q, std::vector<Vec3>& out) {
    const int n = pb_.n, f = pb_.f;
    std::vector<double> rhs(size_, 0.0), sol;
    bool any = false;
    for (int b = 0; b < n; ++b) {
      const int j = f + 1 + b;
      for (int s = 0; s < kSlots; ++s) {
        const Row& R = rows_.rows[s][b];
        const bool on = s == kL || (R.present && active_[s][b]);
        if (!on) continue;
        double c = 0;
        switch (s) {
          case kL: c = ((Q[j] - Q[j - 1]).squaredNorm() - pb_.l * pb_.l) / (2 * pb_.l); break;
          case kW: c = wall_.evaluate(Q[j], nullptr) + pb_.r; break;
          case kS: {
            // The segment's largest wall value moves along it: correct the envelope (its
            // gradient is the fixed-s row's, by the envelope theorem), not the fixed point.
            const double sp = seg_s_[b];
            c = std::max(wall_.evaluate((1 - sp) * Q[j - 1] + sp * Q[j], nullptr),
                         segment_interior_max(Q[j - 1], Q[j])) + pb_.r;
            break;
          }
          case kT: {
            // chord at the trial point with the frozen rotation
            c = pb_.s_theta * (chord(pb_, Q, rot_T_[b], j - 1).squaredNorm() - pb_.u_max);
            break;
          }
        }
        if (s != kL && c <= -margin_) continue;  // satisfied: no pull back toward the bound
        if (s != kL) c += margin_;
        rhs[kBlock * b + 3 + s] = -c;
        any = any || c != 0;
      }
    }
    if (!any) return false;
    kkt_->solve(rhs, sol, shift_, 1);
    std::vector<Vec3> Q2 = Q;
    for (int b = 0; b < n; ++b) Q2[f + 1 + b] += Vec3(sol[kBlock * b], sol[kBlock * b + 1], sol[kBlock * b + 2]);
    reproject(Q2, out);
    return true;
  }

  bool try_accept(const std::vector<Vec3>& T, double energy, double viol, double alpha, ExactState& es_t,
                  WallState& ws_t) {
    exact_energy(pb_, T, false, es_t);
    eval_walls(pb_, wall_, T, false, ws_t);
    const double v_t = violation(pb_, ws_t, es_t, o_);
    const double e_t = es_t.total();
    if (!std::isfinite(e_t)) return false;
    if (viol > 0) return v_t < viol;  // restoration phase: fewer violations, whatever the energy
    if (debug_ && (v_t > 0 || e_t > energy)) std::fprintf(stderr, "   reject a=%.3g v_t=%.3g dE=%.3g slope=%.3g\n", alpha, v_t, e_t - energy, slope_);
    if (v_t > 0) return false;
    if (e_t > energy) return false;
    const double armijo = slope_ < 0 ? energy + 1e-4 * alpha * slope_ : energy;
    return e_t <= armijo || e_t < energy;
  }

  const Problem& pb_;
  const WallDistance& wall_;
  const RelaxOptions& o_;
  int max_iter_;
  double step_tol_;
  int size_ = 0;
  std::unique_ptr<detail::KktSystem> kkt_;
  Rows rows_;
  std::vector<std::vector<double>> nu_;
  std::vector<std::vector<char>> active_, dropped_;
  std::vector<Vec3> step_, grad_, chords_;
  std::vector<double> shift_;
  std::vector<double> seg_s_;  // segment parameter of each interior wall row
  std::vector<Mat3> rot_T_;    // frozen rest rotation of each bend row
  std::vector<std::vector<Mat3>> wall_hess_;
  std::vector<std::vector<Mat3>> hess_;  // psd wall Hessians evaluated this iteration
  std::vector<std::vector<char>> hess_cached_;
  double slope_ = 0;
  double energy_ = 0, viol_ = 0;  // of the current iterate
  std::vector<Vec3> projected_;
  ExactState es_p_;
  WallState ws_p_;
  double h_scale_ = 1, eps_ = 1e-10;
  double margin_ = 0;  // active constraints aim this far inside their bound (slack for curvature)
  int factorizations_ = 0;
  int last_passes_ = 0;
  double last_alpha_ = 0;
  bool last_scaled_ = false;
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
  require(std::isfinite(o.max_step_mm), "max_step_mm", "must be finite");
  require(o.max_line_search_steps >= 1, "max_line_search_steps", "must be >= 1");
}

double wall_violation_of(const Problem& pb, const WallDistance& wall, const std::vector<Vec3>& P) {
  if (pb.n <= 0) return 0.0;
  WallState ws;
  eval_walls(pb, wall, P, false, ws);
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

double max_wall_violation_mm(const navigation::Guidewire& wire, const WallDistance& wall, int samples) {
  require(samples >= 1, "samples_per_segment", "must be >= 1");
  const int N = wire.segment_count();
  const int first = navigation::first_free_joint(wire);
  const double r = wire.properties.radius_mm;
  double v = 0;
  for (int i = first; i < N; ++i)
    for (int s = 0; s <= samples; ++s) {
      const double u = static_cast<double>(s) / samples;
      const Vec3 q = (1 - u) * wire.joint_positions_mm[i] + u * wire.joint_positions_mm[i + 1];
      v = std::max(v, wall.signed_distance_mm(q) + r);
    }
  return v;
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
  if (pb.n <= 0 || (pb.k == 0.0 && pb.kh == 0.0)) {
    res.status = RelaxStatus::NothingToRelax;
  } else {
    Solver solver(pb, wall, options, max_iter, step_tol);
    res.status = solver.run(P, res.iterations, res.factorizations, res.last_step_mm);
    res.active_constraints = solver.active_count();
    // Angles from the relaxed positions; the sheath part keeps its input angles exactly.
    std::vector<Eigen::Vector2d> angles = navigation::angles_from_positions(res.wire, P);
    for (int i = 0; i < pb.f; ++i) angles[i] = input.joint_angles_rad[i];
    res.wire.joint_angles_rad = std::move(angles);
    navigation::update_positions(res.wire);
  }
  res.bending_energy_after_nmm = navigation::bending_energy(res.wire);
  res.energy_after_nmm = res.bending_energy_after_nmm + home_spring_energy(res.wire);
  res.max_wall_violation_mm = wall_violation_of(pb, wall, res.wire.joint_positions_mm);
  res.max_angle_violation_rad = std::max(0.0, navigation::max_free_joint_deviation(res.wire) - pb.theta_max);
  res.max_length_error = length_error(res.wire);
  res.time_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace gwsim::relax
