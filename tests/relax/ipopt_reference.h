#pragma once
// Independent reference for the relaxation: the same problem (relax.h) solved by IPOPT with
// exact derivatives. Test/bench only: gwsim::relax never links IPOPT.
//
// Variables: the free joint positions. Objective: sum_i G(|d_i|^2), d_i = (e_i - e_{i-1}) / l
// (straight tips only). Constraints: |e_i|^2 = l^2; wall distance + r <= 0 at every free joint
// and at s = 1/4, 1/2, 3/4 of every free segment; |d_i|^2 <= 2 - 2 cos(theta_max).

#include <gwsim/navigation/wire.h>
#include <gwsim/relax/relax.h>

#include <coin/IpIpoptApplication.hpp>
#include <coin/IpSolveStatistics.hpp>
#include <coin/IpTNLP.hpp>

#include <Eigen/Core>

#include <chrono>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace gwsim::relax::ipopt_reference {

struct Result {
  navigation::Guidewire wire;  // reprojected to exact lengths, angles consistent
  bool solved = false;
  int status = 0;     // Ipopt::ApplicationReturnStatus
  int iterations = 0;
  double time_ms = 0;
  double energy_nmm = 0;  // relax::relaxation_energy of `wire`
};

namespace detail {

using Ipopt::Index;
using Ipopt::Number;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

inline void chord_derivs(double k, double kh_l2, double u, double& G, double& g1, double& g2) {
  const double theta = 2.0 * std::asin(std::min(1.0, std::sqrt(std::max(u, 0.0)) / 2.0));
  double h1, h2;
  if (theta < 1e-3) {
    h1 = 1.0 + theta * theta / 6.0;
    h2 = 1.0 / 6.0 + theta * theta / 15.0;
  } else {
    const double s = std::sin(theta), c = std::cos(theta);
    h1 = theta / s;
    h2 = (s - theta * c) / (2.0 * s * s * s);
  }
  G = 0.5 * k * theta * theta + 0.5 * kh_l2 * u;
  g1 = 0.5 * k * h1 + 0.5 * kh_l2;
  g2 = 0.5 * k * h2;
}

class Nlp final : public Ipopt::TNLP {
 public:
  Nlp(const navigation::Guidewire& w, const WallDistance& wall) : w_(w), wall_(wall) {
    N_ = w.segment_count();
    f_ = navigation::first_free_joint(w);
    n_ = N_ - f_;
    l_ = w.properties.segment_length_mm;
    r_ = w.properties.radius_mm;
    k_ = w.properties.stiffness;
    kh_l2_ = w.properties.home_springs.home_spring_stiffness * l_ * l_;
    u_max_ = 2.0 - 2.0 * std::cos(w.properties.theta_max_rad);
    P_ = navigation::forward_kinematics(w);
    for (int i = 1; i < N_; ++i)
      if (navigation::rest_bend_rad(w.properties, i) != 0.0)
        throw std::invalid_argument("ipopt_reference: straight tips only");
    build_structures();
  }

  std::vector<Vec3> positions;  // solution

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac, Index& nnz_h, IndexStyleEnum& style) override {
    n = 3 * n_;
    m = static_cast<Index>(cons_.size());
    nnz_jac = static_cast<Index>(jac_rows_.size());
    nnz_h = static_cast<Index>(h_rows_.size());
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Index n, Number* xl, Number* xu, Index m, Number* gl, Number* gu) override {
    for (Index i = 0; i < n; ++i) xl[i] = -1e19, xu[i] = 1e19;
    for (Index c = 0; c < m; ++c) {
      gl[c] = cons_[c].kind == kLength ? 0.0 : -1e19;
      gu[c] = 0.0;
    }
    return true;
  }
  bool get_starting_point(Index, bool, Number* x, bool, Number*, Number*, Index, bool, Number*) override {
    for (int b = 0; b < n_; ++b)
      for (int a = 0; a < 3; ++a) x[3 * b + a] = P_[f_ + 1 + b](a);
    return true;
  }
  bool eval_f(Index, const Number* x, bool, Number& obj) override {
    load(x);
    obj = 0;
    for (int i = std::max(f_, 1); i < N_; ++i) {
      double G, g1, g2;
      chord_derivs(k_, kh_l2_, chord(i).squaredNorm(), G, g1, g2);
      obj += G;
    }
    return true;
  }
  bool eval_grad_f(Index n, const Number* x, bool, Number* grad) override {
    load(x);
    for (Index i = 0; i < n; ++i) grad[i] = 0;
    for (int i = std::max(f_, 1); i < N_; ++i) {
      const Vec3 d = chord(i);
      double G, g1, g2;
      chord_derivs(k_, kh_l2_, d.squaredNorm(), G, g1, g2);
      const Vec3 gd = 2 * g1 * d / l_;
      add_vec(grad, i - 1, gd);
      add_vec(grad, i, -2 * gd);
      add_vec(grad, i + 1, gd);
    }
    return true;
  }
  bool eval_g(Index, const Number* x, bool, Index m, Number* g) override {
    load(x);
    for (Index c = 0; c < m; ++c) {
      const Con& C = cons_[c];
      switch (C.kind) {
        case kLength: g[c] = (P_[C.i + 1] - P_[C.i]).squaredNorm() - l_ * l_; break;
        case kWall: g[c] = wall_.signed_distance_mm(point(C)) + r_; break;
        case kBend: g[c] = chord(C.i).squaredNorm() - u_max_; break;
      }
    }
    return true;
  }
  bool eval_jac_g(Index, const Number* x, bool, Index, Index, Index* rows, Index* cols, Number* values) override {
    if (values == nullptr) {
      for (std::size_t k = 0; k < jac_rows_.size(); ++k) rows[k] = jac_rows_[k], cols[k] = jac_cols_[k];
      return true;
    }
    load(x);
    std::size_t k = 0;
    for (const Con& C : cons_) {
      for (const auto& [joint, weight] : terms(C)) {
        Vec3 v = Vec3::Zero();
        switch (C.kind) {
          case kLength: v = 2 * weight * (P_[C.i + 1] - P_[C.i]); break;
          case kWall: {
            Vec3 g;
            wall_.evaluate(point(C), &g);
            v = weight * g;
            break;
          }
          case kBend: v = 2 * weight * chord(C.i); break;
        }
        if (block(joint) < 0) continue;
        for (int a = 0; a < 3; ++a) values[k++] = v(a);
      }
    }
    return true;
  }
  bool eval_h(Index, const Number* x, bool, Number obj_factor, Index, const Number* lambda, bool, Index, Index* rows,
              Index* cols, Number* values) override {
    if (values == nullptr) {
      for (std::size_t k = 0; k < h_rows_.size(); ++k) rows[k] = h_rows_[k], cols[k] = h_cols_[k];
      return true;
    }
    load(x);
    for (std::size_t k = 0; k < h_rows_.size(); ++k) values[k] = 0;
    const std::array<double, 3> cw = {1.0 / l_, -2.0 / l_, 1.0 / l_};  // d_i coefficients on p_{i-1}, p_i, p_{i+1}
    for (int i = std::max(f_, 1); i < N_; ++i) {
      const Vec3 d = chord(i);
      double G, g1, g2;
      chord_derivs(k_, kh_l2_, d.squaredNorm(), G, g1, g2);
      const Mat3 M = obj_factor * (2 * g1 * Mat3::Identity() + 4 * g2 * d * d.transpose());
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) add_block(values, i - 1 + a, i - 1 + b, cw[a] * cw[b] * M);
    }
    for (std::size_t c = 0; c < cons_.size(); ++c) {
      const Con& C = cons_[c];
      const double lam = lambda[c];
      if (lam == 0.0) continue;
      const auto t = terms(C);
      Mat3 H = Mat3::Zero();
      switch (C.kind) {
        case kLength: H = 2 * lam * Mat3::Identity(); break;
        case kWall: H = lam * wall_.hessian(point(C)); break;
        case kBend: H = 2 * lam * Mat3::Identity() / (l_ * l_); break;
      }
      const double scale = C.kind == kBend ? l_ * l_ : 1.0;  // bend weights already carry 1/l
      for (const auto& [ja, wa] : t)
        for (const auto& [jb, wb] : t) add_block(values, ja, jb, wa * wb * scale * H);
    }
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn, Index, const Number* x, const Number*, const Number*, Index,
                         const Number*, const Number*, Number, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    load(x);
    positions = P_;
  }

 private:
  enum Kind { kLength, kWall, kBend };
  struct Con {
    Kind kind;
    int i;          // segment (length, wall sample) or joint (bend); for a joint wall sample, the joint
    double s = 0;   // wall sample parameter along segment i (1 = its end joint)
  };

  int block(int joint) const { return joint - f_ - 1; }
  void load(const Number* x) {
    for (int b = 0; b < n_; ++b) P_[f_ + 1 + b] = Vec3(x[3 * b], x[3 * b + 1], x[3 * b + 2]);
  }
  Vec3 chord(int i) const { return ((P_[i + 1] - P_[i]) - (P_[i] - P_[i - 1])) / l_; }
  Vec3 point(const Con& C) const { return (1 - C.s) * P_[C.i] + C.s * P_[C.i + 1]; }
  void add_vec(Number* g, int joint, const Vec3& v) const {
    const int b = block(joint);
    if (b < 0) return;
    for (int a = 0; a < 3; ++a) g[3 * b + a] += v(a);
  }
  // (joint, weight) pairs of a constraint's dependence on positions.
  std::vector<std::pair<int, double>> terms(const Con& C) const {
    switch (C.kind) {
      case kLength: return {{C.i, -1.0}, {C.i + 1, 1.0}};
      case kWall:
        if (C.s == 1.0) return {{C.i + 1, 1.0}};
        return {{C.i, 1 - C.s}, {C.i + 1, C.s}};
      case kBend: return {{C.i - 1, 1.0 / l_}, {C.i, -2.0 / l_}, {C.i + 1, 1.0 / l_}};
    }
    return {};
  }
  void add_block(Number* values, int ja, int jb, const Mat3& M) const {
    const int ba = block(ja), bb = block(jb);
    if (ba < 0 || bb < 0 || ba < bb) return;  // lower triangle: row block >= col block
    for (int x = 0; x < 3; ++x)
      for (int y = 0; y < 3; ++y) {
        const int r = 3 * ba + x, c = 3 * bb + y;
        if (r < c) continue;
        values[h_index_[static_cast<std::size_t>(r) * 9 + (r - c)]] += M(x, y);
      }
  }
  void build_structures() {
    for (int i = f_; i < N_; ++i) {
      cons_.push_back({kLength, i});
      cons_.push_back({kWall, i, 1.0});
      for (double s : {0.25, 0.5, 0.75}) cons_.push_back({kWall, i, s});
      if (i >= 1) cons_.push_back({kBend, i});
    }
    for (std::size_t c = 0; c < cons_.size(); ++c)
      for (const auto& [joint, weight] : terms(cons_[c])) {
        const int b = block(joint);
        if (b < 0) continue;
        for (int a = 0; a < 3; ++a) jac_rows_.push_back(static_cast<Index>(c)), jac_cols_.push_back(3 * b + a);
      }
    h_index_.assign(static_cast<std::size_t>(3 * n_) * 9, -1);
    for (int r = 0; r < 3 * n_; ++r)
      for (int c = std::max(0, r - 8); c <= r; ++c) {
        if (r / 3 - c / 3 > 2) continue;
        h_index_[static_cast<std::size_t>(r) * 9 + (r - c)] = static_cast<int>(h_rows_.size());
        h_rows_.push_back(r);
        h_cols_.push_back(c);
      }
  }

  const navigation::Guidewire& w_;
  const WallDistance& wall_;
  int N_ = 0, f_ = 0, n_ = 0;
  double l_ = 0, r_ = 0, k_ = 0, kh_l2_ = 0, u_max_ = 0;
  std::vector<Vec3> P_;
  std::vector<Con> cons_;
  std::vector<Index> jac_rows_, jac_cols_, h_rows_, h_cols_;
  std::vector<int> h_index_;
};

}  // namespace detail

/// Solves the relaxation of `wire` in `wall` with IPOPT (tolerance `tol`), from the same start.
inline Result solve(const navigation::Guidewire& wire, const WallDistance& wall, double tol = 1e-9) {
  Ipopt::SmartPtr<detail::Nlp> nlp = new detail::Nlp(wire, wall);
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  app->Options()->SetIntegerValue("print_level", 0);
  app->Options()->SetStringValue("sb", "yes");
  app->Options()->SetNumericValue("tol", tol);
  app->Options()->SetIntegerValue("max_iter", 3000);
  app->Options()->SetStringValue("mu_strategy", "adaptive");
  Result res;
  if (app->Initialize() != Ipopt::Solve_Succeeded) throw std::runtime_error("IPOPT initialisation failed");
  const auto t0 = std::chrono::steady_clock::now();
  const Ipopt::ApplicationReturnStatus st = app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(GetRawPtr(nlp)));
  res.time_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  res.status = static_cast<int>(st);
  res.solved = st == Ipopt::Solve_Succeeded || st == Ipopt::Solved_To_Acceptable_Level;
  res.iterations = Ipopt::IsValid(app->Statistics()) ? app->Statistics()->IterationCount() : -1;
  // Exact lengths (IPOPT meets them to its tolerance only), then consistent angles.
  std::vector<Eigen::Vector3d> P = nlp->positions.empty() ? navigation::forward_kinematics(wire) : nlp->positions;
  const int f = navigation::first_free_joint(wire);
  const double l = wire.properties.segment_length_mm;
  for (int j = f + 1; j <= wire.segment_count(); ++j) P[j] = P[j - 1] + l * (nlp->positions.empty() ? P[j] - P[j - 1] : Eigen::Vector3d(nlp->positions[j] - nlp->positions[j - 1])).normalized();
  res.wire = wire;
  res.wire.joint_angles_rad = navigation::angles_from_positions(wire, P);
  for (int i = 0; i < f; ++i) res.wire.joint_angles_rad[i] = wire.joint_angles_rad[i];
  navigation::update_positions(res.wire);
  res.energy_nmm = relaxation_energy(res.wire);
  return res;
}

}  // namespace gwsim::relax::ipopt_reference
