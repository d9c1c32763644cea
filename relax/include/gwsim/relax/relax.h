#pragma once
// Home-spring relaxation of the wire inside the vessel (paper section 1.5, after LeDuc, Payandeh,
// Dill 2003 and Guilloux & Haigron 2006).
//
// Model. The wire is the chain of navigation/wire.h: joint positions p_0..p_N, segment i from
// p_i to p_{i+1}, unit directions t_i = (p_{i+1} - p_i) / l. A "home spring" ties each joint
// p_{i+1} to its virtual zero-bending position p^_{i+1} = p_i + l R_i t_{i-1}, where R_i is the
// rotation by the joint's rest angle in segment i-1's frame (identity for a straight wire, so
// p^_{i+1} prolongs the previous segment). The relaxation solves
//
//   minimise  E(p) = sum_i 1/2 k |theta_i - rest_i|^2  +  sum_i 1/2 k_h |p_{i+1} - p^_{i+1}|^2
//   subject to  |p_{i+1} - p_i| = l                         (rigid segments)
//               p_0 .. p_f fixed, f = first_free_joint()   (the sheath / insertion segment)
//               dist(q, wall) >= r  for every point q of every free segment (inside the lumen)
//               |theta_i - rest_i| <= theta_max             (strength)
//
// with k = WireProperties::stiffness (N*mm/rad^2) and k_h = home_springs.home_spring_stiffness
// (N/mm). Both terms depend on the chord c_i = |t_i - R_i t_{i-1}| only:
// theta = 2 asin(c/2) and |p_{i+1} - p^_{i+1}| = l c, so each joint's energy is
// G(u) = 1/2 k (2 asin(sqrt(u)/2))^2 + 1/2 k_h l^2 u with u = |d_i|^2, d_i = t_i - R_i t_{i-1}.
// Written with t_i = (p_{i+1} - p_i) / l (exact on the constraint set), d_i is linear in three
// consecutive positions and G is convex increasing, so E is a convex function of the positions:
// all non-convexity sits in the length and wall constraints.
//
// Method: primal-dual interior point (log barrier) in joint-position space, 3 unknowns per free
// joint. The inequalities are, per free joint j (block a):
//   W  dist(p_j) + r < b_W                       (the joint)
//   S  dist(q) + r < b_S, q = the point of segment (p_{j-1}, p_j) nearest the wall, when that
//      lies strictly inside the segment (1-D search: parabola through s = 0, 1/2, 1 and the
//      slopes there; wherever a slope bound (the segment's neighbourhood's key_slope, else
//      WallDistance::max_slope) cannot keep the segment off the wall, 8 samples
//      with slopes, and every rise-to-fall between neighbouring samples whose Lipschitz bound can
//      matter refined by the crossing of the tangents, safeguarded by bisection, to 1e-7 mm;
//      an interval without one whose ends are not those of one convex piece (one end's value
//      below the other end's tangent: the value may fall and rise again between them) is halved
//      up to 3 times and every rise-to-fall that shows refined the same way; and no sample may
//      lie above the result). Its gradient is Danskin's: at a crease of
//      the wall (polyline tubes and meshes are made of them) the two one-sided gradients combined
//      so that the result is stationary along the segment.
//   S2, S3 the same at up to two further distinct local maxima under the segment that come near
//      the wall (several creases under one segment), each held at its parameter until the next
//      iterate (a crease left out of the model rises in the trials and cuts the steps)
//   T  s_theta (|d_i|^2 - u_max) < 0, i = j - 1 (chord form of |theta_i - rest_i| <= theta_max)
// with b_W = b_S = wall_tolerance_mm / 2. dist is WallDistance::evaluate_near_wall with a depth of
// r + 2 l + 1 mm: exact near the wall, clamped deeper, where no constraint can come near its
// bound within a step. Every iterate is strictly feasible; the barrier problem
//   minimise  phi_mu(p) = E(p) - mu sum log(slack)   subject to the lengths
// is solved by Newton steps on its primal-dual optimality conditions (slack * z = mu), the
// multipliers z condensed into the Hessian (weight z / slack per constraint row, force mu / slack).
// Each iteration factorises one KKT matrix
//     [ H + sum (z/s) a a^T    A_L^T ] [ dp ]   [ -grad phi_mu ]
//     [ A_L                    -eps  ] [ nu ] = [ -c_L         ]
// H = Hessian of E (exact, positive semidefinite) + length curvature nu / l (either sign) +
// z-weighted psd wall curvature (WallDistance::hessian, at constraints within the wall's
// WallDistance::curvature_depth_mm of it) and bend curvature + a Levenberg term
// tau I; A_L = the linearised segment lengths. H may be indefinite (compressed segments): as in
// IPOPT, tau is raised until the factorisation has the inertia of a Hessian positive definite
// on the linearised lengths (exactly one negative pivot per length row). Unknowns are interleaved
// per joint ([nu_j, p_j]: the multiplier of segment j, which couples p_{j-1} and p_j, between
// them; [p_j, nu_j] for the first free joint) so the matrix is banded along the chain; CHOLMOD
// factorises it as LDL^T (simplicial, natural order, quasi-definite, symbolic analysis once per
// call) with one step of iterative refinement.
// mu follows IPOPT's monotone rule: start 1e-4 e_s, e_s = (k + k_h l^2), and once the barrier
// problem is solved to 10 mu (dual residual and slack * z - mu), or its Newton step is below the
// step tolerance, or (after a step at this mu) the undamped Newton step would lower the merit by
// less than mu (sliding over creases keeps the optimality error from ever getting small), or the
// last 20 accepted steps together lowered it by less than mu (damped steps crawling over the
// facets of a mesh), or no step is acceptable even with Levenberg damping,
// mu <- max(1e-11 e_s, min(mu / 5, mu^1.5)). The multipliers take the fraction-
// to-the-boundary step and stay within 1e10 of mu / slack.
// Line search on phi_mu (Armijo), from the largest step that keeps the linearised slacks >= 1% of
// theirs and moves no joint more than max_step_mm (4 max(l, r)). A Newton step longer than
// long_step_damping_caps such caps is first solved again with the Levenberg term raised, for that
// step alone, by q (|dx|_max / cap - 1), q = -grad phi_mu . dx / |dx|^2 the damped model's
// stiffness along the step: a step along one soft mode of the chain (the wire sliding along the
// vessel, its bending barely changed) then comes out about the cap long with its stiff components
// whole, where cutting it to the cap would cut them too (a trust-region step). Every segment of x +
// alpha dx is first re-laid at length l along its new direction (so a turning stretch of chain
// moves along arcs, not straight lines), then gets one second-order correction with the same
// factorisation (the residuals of the strongly weighted constraints at that trial point, none when
// none misses its linear model; a segment constraint's only towards the wall, as its value at the
// frozen parameter is below the maximum once that moves along a crease; at a crease that value plus
// the maximum's rise as the crease shifts along the segment, from the two sides' gradients at the
// iterate, for shifts up to 1% of the segment) and is re-laid again (lengths exact by
// construction). A trial is admissible only when every free joint, every free segment (its maximum,
// found as for S, whether S is in the model or not) and every bend is strictly inside its bound.
// When an inadmissible trial has a segment's interior maximum past its bound at a parameter where
// the iterate models no peak, the iterate's segment is searched once more around that parameter
// (brackets of 1e-3, 4e-3 and 1/16 of the segment): a peak there that comes near the wall (above -r
// - 0.02 l) and that the iterate does not model is one its samples missed (two creases microns
// apart under one segment of a faceted mesh: the 8 samples bracket both and refine the lower, and
// every trial, however short, finds the higher past the bound). The iterate's constraints are then
// built again with it (at most 4 times an iterate), and every later evaluation of that segment
// searches there too. When the constraints an inadmissible trial puts on or past their bound, each
// modelled as quadratic in the step length (its value and slope at the iterate, its value at the
// trial), are back at the fraction to the boundary at a step at least half as long, the next trial
// takes that step (at most 0.95 of this one): a contact the step approaches curves to its bound
// before its tangent does. That next trial evaluates those bounds first, and while one of them is
// still on or past its bound (and the rule again keeps at least half of the step) it is shortened
// the same way without evaluating the rest of the wire (a crawl over a crease fails on one segment
// for trial after trial); it is also checked for a missed peak there, as above. When the rule keeps
// less than half of the step (a joint sliding along a curved wall leaves the lumen at second
// order), the trial is first corrected locally: joint by joint from the fixed end, a joint whose
// wall value is worse than the linear model predicted is moved on the sphere of radius l around its
// predecessor along the wall gradient back to the predicted value (no factorisation; lengths stay
// exact); when a segment's interior maximum is what still reaches past its bound (a crease the step
// slid over), that pass runs once more, also turning each such segment about its first joint until
// the peak is back at half the iterate's slack. Only when that trial is still inadmissible is it
// projected back once or twice (one Newton step on the violated constraints linearised at the trial
// point, weighted far above the model, refactorised) before the step is halved. Converged when mu
// is at its floor and the undamped Newton step moves no joint more than the step tolerance, or
// would lower the energy by less than RelaxOptions::energy_tolerance of it, or the last 5 steps
// together lowered it by less than a tenth of that (or no step is acceptable and the model's own
// step is within 10 step tolerances). The result is the lowest-energy feasible iterate, so a start
// that is already optimal does not come back worse. Inside the lumen the energy of the result never
// exceeds the start's; contacts end mu / z (about 1e-9 mm) inside their bound.
//
// Shaped tips: R_i depends on the twist-free frame carried along the whole chain. The Newton
// model freezes those frames at the current iterate (the frame's holonomy derivative is dense and
// left out); E itself, the angle limit and the line search use the exact rest angles. Straight
// wires are unaffected.
//
// A start outside the lumen or past theta_max (more than the tolerances) is first restored: each
// violated constraint is in penalty mode (1/2 rho (v - target)^2, rho = 1e6 e_s / l^2, target a
// little inside the bound) until it is strictly inside, then joins the barrier; the energy may rise
// in that phase. A start between the bound and the tolerance gets its bound moved halfway to the
// tolerance (strictly feasible, no penalty); a bend at theta_max or within half the angle
// tolerance below it gets half that band as slack (the navigator leaves joints exactly at
// theta_max: a slack of rounding size would give the barrier a weight that swamps the
// factorisation, and no step would be admissible).
//
// Wall queries (values, gradients and the contact Hessians) go through one WallNeighbourhood per
// free segment (WallDistance::gather), re-centred on the segment's midpoint when it no longer
// covers both ends: a centerline tube then scans the few capsules that can be nearest there
// instead of searching its whole hierarchy (same answers, bit for bit).
//
// HomeSpringParameters: this solver uses home_spring_stiffness (k_h), max_iterations and
// tolerance_mm (the step tolerance). damping and time_step_s belong to an explicit (dynamic)
// integration of the home springs, which this static solver does not perform: they are read from
// and written to the wire JSON but have no effect on relax().
//
// Everything is sequential and deterministic: the same input gives bit-identical output.

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>
#include <gwsim/navigation/wire.h>

#include <Eigen/Core>

#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace gwsim::relax {

/// What a WallDistance needs to answer queries inside one ball (centre, radius) without its
/// global search: filled by WallDistance::gather, opaque to callers. A relaxation keeps one per
/// segment of the wire, as its queries stay near the wire from one iteration to the next.
struct WallNeighbourhood {
  Eigen::Vector3d centre_mm{0, 0, 0};
  double radius_mm = -1;   ///< < 0: empty, covers nothing
  std::vector<int> items;       ///< the implementation's candidates (segments of a centerline tube)
  std::vector<double> keys_mm;  ///< and what it keeps with them (their values at the centre)
  double key_slope = 1;         ///< how fast a candidate's value can change away from the centre
                                ///< (per mm; the largest Lipschitz constant among them): a bound
                                ///< on the slope of the wall values anywhere in the ball, which
                                ///< the segment search uses in place of WallDistance::max_slope
  bool covers(const Eigen::Vector3d& p_mm) const {
    return radius_mm >= 0 && (p_mm - centre_mm).squaredNorm() <= radius_mm * radius_mm;
  }
};

/// Signed distance to the vessel wall: negative inside the lumen, positive outside (mm).
/// Implementations must be deterministic; evaluate() is called from one thread.
class WallDistance {
 public:
  virtual ~WallDistance() = default;
  /// Signed distance of `p_mm` to the wall (mm). When `gradient` is not null, also stores the
  /// gradient of the signed distance (about unit length, pointing out of the lumen).
  virtual double evaluate(const Eigen::Vector3d& p_mm, Eigen::Vector3d* gradient) const = 0;
  double signed_distance_mm(const Eigen::Vector3d& p_mm) const { return evaluate(p_mm, nullptr); }
  /// An upper bound on how fast the signed distance can change along any line (mm per mm of
  /// travel; >= 1): the relaxation's segment search rules out peaks between samples with it, so
  /// it must hold everywhere. Default 1.5 (a distance to a tube whose radius tapers by up to 0.5
  /// mm per mm); override with the exact bound.
  virtual double max_slope() const { return 1.5; }
  /// max(signed distance, -depth_mm) and its gradient (zero where clamped): exact near the wall
  /// and outside, `-depth_mm` deeper inside the lumen, where the relaxation needs no more.
  /// Default: evaluate() and clamp; implementations for which deep points are costly answer
  /// them without the exact distance.
  virtual double evaluate_near_wall(const Eigen::Vector3d& p_mm, Eigen::Vector3d* gradient, double depth_mm) const;
  /// Prepares `hood` for queries within `radius_mm` of `centre_mm` (evaluate_near_wall_in).
  /// Default: leaves it empty (every query takes the global search).
  /// `nearby`, when not null, is another neighbourhood the caller holds (the previous segment's):
  /// implementations may start their search from it; the result does not depend on it.
  virtual void gather(const Eigen::Vector3d& centre_mm, double radius_mm, WallNeighbourhood& hood,
                      const WallNeighbourhood* nearby = nullptr) const;
  /// evaluate_near_wall, answered from `hood` when it covers `p_mm`: the same value and gradient,
  /// bit for bit, only cheaper. Points it does not cover take evaluate_near_wall.
  /// `feature`, when not null, gets what the implementation found nearest `p_mm` (a tube's
  /// segment), for hessian_in at the same point without a second search; -1 when it has nothing
  /// to offer (the default).
  virtual double evaluate_near_wall_in(const WallNeighbourhood& hood, const Eigen::Vector3d& p_mm,
                                       Eigen::Vector3d* gradient, double depth_mm, int* feature = nullptr) const;
  /// Hessian of the signed distance at `p_mm` (1/mm): the wall's curvature, used to weight
  /// contact forces in the Newton model. Default: central differences of the gradient with a
  /// 1e-4 mm step; override when a closed form is at hand.
  virtual Eigen::Matrix3d hessian(const Eigen::Vector3d& p_mm) const;
  /// hessian(), answered from `hood` when it covers `p_mm` (the same matrix, bit for bit).
  /// `feature`: -1, or what evaluate_near_wall_in reported at this same `p_mm` (then no search).
  /// Default: hessian().
  virtual Eigen::Matrix3d hessian_in(const WallNeighbourhood& hood, const Eigen::Vector3d& p_mm, int feature = -1) const;
  /// How deep inside the lumen (mm below the wall) the relaxation's Newton model still takes this
  /// wall's curvature: deeper constraints carry only the barrier's small forces, and their
  /// curvature term leaves the model's steps almost unchanged. Default: everywhere (infinity),
  /// for walls whose hessian() costs about one query.
  virtual double curvature_depth_mm() const { return std::numeric_limits<double>::infinity(); }
};

/// A WallDistance from a callable (e.g. segmentation::TubeModel::signed_distance in tests).
class CallableWallDistance final : public WallDistance {
 public:
  using Value = std::function<double(const Eigen::Vector3d&)>;
  using ValueAndGradient = std::function<double(const Eigen::Vector3d&, Eigen::Vector3d*)>;
  /// Gradient by central differences with step `gradient_step_mm` (> 0). `max_slope`: a bound on
  /// how fast the callable's value changes (mm per mm, >= 1; see WallDistance::max_slope).
  /// Throws InvalidInputError for an empty callable, a bad step or a bad slope bound.
  static CallableWallDistance from_value(Value value, double gradient_step_mm = 1e-6, double max_slope = 1.5);
  /// The callable gives value and (when asked) gradient itself.
  static CallableWallDistance from_value_and_gradient(ValueAndGradient function, double max_slope = 1.5);

  double evaluate(const Eigen::Vector3d& p_mm, Eigen::Vector3d* gradient) const override;
  double max_slope() const override { return max_slope_; }

 private:
  CallableWallDistance() = default;
  Value value_;
  ValueAndGradient value_and_gradient_;
  double step_mm_ = 1e-6;
  double max_slope_ = 1.5;
};

/// How MeshWallDistance decides inside from outside.
enum class MeshSign {
  FaceNormals,  ///< side of the closest face (orientation taken from the enclosed volume's sign);
                ///< cheap, works for open-ended meshes whose faces are consistently oriented
  InsideTest,   ///< geometry::SurfaceDistance::inside (ray parity); closed meshes only, slower
};

/// Signed distance to a triangle surface (closest point). Queries go through grids of cells,
/// filled as they are first visited, that list for each cell the faces one of which is nearest
/// to any point in it, by distance from the cell's centre, so that a query stops early: coarse
/// cells the mean edge wide, their lists from a fixed binning of the faces, and fine cells an
/// eighth as wide, listed from their coarse cell's list once queried a few times. Cells whose
/// list would pass 2048 faces or whose centre lies more than 8 mean edges from the wall use
/// geometry::SurfaceDistance's AABB tree. Exact either way, and the answer does not depend on
/// earlier queries. Not thread-safe (the grids fill as they are queried): one object per thread.
class MeshWallDistance final : public WallDistance {
 public:
  /// Throws InvalidInputError for a mesh without faces or with bad indices.
  explicit MeshWallDistance(const TriangleMesh& mesh, MeshSign sign = MeshSign::FaceNormals);
  ~MeshWallDistance() override;
  MeshWallDistance(MeshWallDistance&&) noexcept;
  MeshWallDistance& operator=(MeshWallDistance&&) noexcept;

  double evaluate(const Eigen::Vector3d& p_mm, Eigen::Vector3d* gradient) const override;
  /// 1: a distance to a surface.
  double max_slope() const override { return 1.0; }
  /// A cell whose points all lie deeper than `depth_mm` answers without a closest-point search.
  double evaluate_near_wall(const Eigen::Vector3d& p_mm, Eigen::Vector3d* gradient, double depth_mm) const override;
  /// Central differences of the gradient with a step of a tenth of the mean edge (not 1e-4 mm):
  /// the curvature of a crease, where a faceted wall keeps all of it, shows within that distance.
  Eigen::Matrix3d hessian(const Eigen::Vector3d& p_mm) const override;
  /// Three mean edges. hessian() costs six closest-point queries, each of which, at depth d,
  /// scans the faces within about d of the point: deep ones cost the most and weigh the least.
  double curvature_depth_mm() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Signed distance to the tube around a centerline: the union of tapered capsules, one per
/// centerline segment, min over segments of |p - c_s(p)| - radius(c_s(p)) (c_s(p) the segment's
/// point nearest p, radius interpolated between its nodes): segmentation::TubeModel::
/// signed_distance of the same polylines, continuous across forks. Queries walk a hierarchy of
/// bounding spheres over consecutive segments. The gradient includes the radius slope along
/// tapering segments (linear in p along a segment, so the Hessian has no term for it).
class CenterlineWallDistance final : public WallDistance {
 public:
  /// Throws InvalidInputError for a centerline without branches or with a radius <= 0.
  explicit CenterlineWallDistance(const Centerline& centerline);
  ~CenterlineWallDistance() override;
  CenterlineWallDistance(CenterlineWallDistance&&) noexcept;
  CenterlineWallDistance& operator=(CenterlineWallDistance&&) noexcept;

  double evaluate(const Eigen::Vector3d& p_mm, Eigen::Vector3d* gradient) const override;
  /// sqrt(1 + k^2), k the steepest radius slope of a centerline segment (|r1 - r0| / length): a
  /// short segment between nodes of different radii makes its capsule's value change faster than
  /// a distance.
  double max_slope() const override;
  /// The segments that can be nearest somewhere in the ball: those whose capsule value at the
  /// centre is within (L_s + L_best) radius of the smallest (L: a capsule value's Lipschitz
  /// constant, sqrt(1 + radius slope^2)), so that none left out can win inside it. A `hood` gathered
  /// before nearby, or else a `nearby` one within two of its radii, only speeds the search up
  /// (from its nearest segment along the polyline).
  void gather(const Eigen::Vector3d& centre_mm, double radius_mm, WallNeighbourhood& hood,
              const WallNeighbourhood* nearby = nullptr) const override;
  /// `feature`: the nearest segment's index (-1 where the value is clamped to -depth_mm: the
  /// search stops at the first segment below it).
  double evaluate_near_wall_in(const WallNeighbourhood& hood, const Eigen::Vector3d& p_mm, Eigen::Vector3d* gradient,
                               double depth_mm, int* feature = nullptr) const override;
  /// Closed form: (I - g g^T - a a^T) / |p - c| near a segment (axis a), without a a^T near a node.
  Eigen::Matrix3d hessian(const Eigen::Vector3d& p_mm) const override;
  /// Throws std::invalid_argument for a `feature` that is not a segment index.
  Eigen::Matrix3d hessian_in(const WallNeighbourhood& hood, const Eigen::Vector3d& p_mm, int feature = -1) const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Solver settings. The physical parameters (k_h, iteration cap, step tolerance) come from
/// WireProperties::home_springs unless overridden here.
struct RelaxOptions {
  int max_iterations = -1;             ///< interior-point iterations; < 0: home_springs.max_iterations
  double step_tolerance_mm = -1.0;     ///< converged when the full step moves no joint more than this;
                                       ///< < 0: home_springs.tolerance_mm
  double energy_tolerance = 1e-6;      ///< or converged when, at the barrier floor, the undamped Newton
                                       ///< step would lower the energy by less than this fraction of it
  double wall_tolerance_mm = 1e-5;     ///< accepted approach past r to the wall (mm); the barrier keeps
                                       ///< contacts within half of it
  double angle_tolerance_rad = 1e-6;   ///< accepted bend past theta_max (rad)
  double max_step_mm = -1.0;           ///< cap on one step's largest joint move; < 0: 4 max(l, r)
  double long_step_damping_caps = 4.0; ///< a Newton step longer than this many caps is solved again
                                       ///< with more damping, to about the cap; <= 0: never (else >= 1)
  int max_active_set_iterations = 10;  ///< unused since the interior-point solver (kept for compatibility)
  int max_line_search_steps = 12;      ///< step halvings before a Levenberg retry
  bool second_order_correction = true; ///< correct trials with their length / strong-constraint residuals
};

enum class RelaxStatus {
  Converged,         ///< barrier at its floor and the Newton step within the step tolerance
  MaxIterations,     ///< iteration cap reached (the result is still feasible and no worse)
  LineSearchFailed,  ///< no acceptable step even with Levenberg damping (result = best feasible iterate)
  NothingToRelax,    ///< no free joint (all of the wire is in the sheath) or k = k_h = 0
};
/// "converged", "max_iterations", "line_search_failed", "nothing_to_relax".
std::string to_string(RelaxStatus status);

struct RelaxResult {
  navigation::Guidewire wire;  ///< relaxed wire (angles and positions consistent, update_positions)
  RelaxStatus status = RelaxStatus::Converged;
  int iterations = 0;           ///< accepted interior-point iterations
  int factorizations = 0;       ///< CHOLMOD numeric factorisations
  int active_constraints = 0;   ///< wall + angle constraints within 1e-5 l of their bound at the end
  double energy_before_nmm = 0.0;          ///< bending + home spring, input wire (N*mm)
  double energy_after_nmm = 0.0;           ///< bending + home spring, relaxed wire (N*mm)
  double bending_energy_before_nmm = 0.0;  ///< navigation::bending_energy of the input
  double bending_energy_after_nmm = 0.0;   ///< navigation::bending_energy of the result
  double max_wall_violation_mm = 0.0;      ///< max over free segments of max(0, r - distance to wall)
  double max_angle_violation_rad = 0.0;    ///< max over free joints of max(0, |theta - rest| - theta_max)
  double max_length_error = 0.0;           ///< max over segments of ||p_{i+1} - p_i| - l| / l
  double last_step_mm = 0.0;               ///< largest joint move of the last full step
  double time_ms = 0.0;                    ///< wall-clock time of relax()
  /// The input was inside the lumen and within theta_max (to the tolerances). When it was not,
  /// restoring it may raise the energy (see the file comment); when it was, energy_after <= before.
  bool start_feasible = true;
};

/// Relaxes `wire` with home springs inside the lumen described by `wall` (paper section 1.5).
/// The wire's positions are recomputed from its angles first (forward_kinematics). Returns the
/// relaxed wire and a status; non-convergence is a status, not an exception.
/// Throws InvalidInputError for invalid wire properties (navigation::validate), a joint-angle
/// array of the wrong size, non-finite angles or insertion frame, or invalid options.
RelaxResult relax(const navigation::Guidewire& wire, const WallDistance& wall, const RelaxOptions& options = {});

/// Home-spring energy sum_i 1/2 k_h |p_{i+1} - p^_{i+1}|^2 over joints 1..N-1 (N*mm), from
/// wire.joint_positions_mm (exact rest directions for shaped tips).
double home_spring_energy(const navigation::Guidewire& wire);
/// Relaxation objective: navigation::bending_energy + home_spring_energy (N*mm).
double relaxation_energy(const navigation::Guidewire& wire);

/// Largest approach past r to the wall over the free segments of `wire` (mm; 0 when every free
/// segment keeps at least r): each segment sampled at `samples_per_segment` + 1 evenly spaced
/// points. For checks and reports.
double max_wall_violation_mm(const navigation::Guidewire& wire, const WallDistance& wall, int samples_per_segment = 16);

/// The same, sampled every `step_mm` along each free segment that can come that near the wall:
/// an independent check of RelaxResult::max_wall_violation_mm, which a peak of the wall value
/// between the relaxation's samples would escape. A segment is skipped when 16 even samples show
/// that even a wall value changing as fast as the wall allows (WallDistance::max_slope) stays
/// off the wire everywhere along it. Throws InvalidInputError for a step that is not > 0.
double fine_wall_violation_mm(const navigation::Guidewire& wire, const WallDistance& wall, double step_mm = 1e-3);

}  // namespace gwsim::relax
