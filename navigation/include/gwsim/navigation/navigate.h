#pragma once
// Wire navigation: push / pull / twist with collision detection, collision cancellation and
// angular propagation (paper sections 1.3-1.4, after Guilloux & Haigron 2006).
//
// Push / pull: the wire slides through the fixed insertion point (the proximal part is inside
// the introducer sheath; the chain does not grow at P0). A push of length d runs in sub-steps
// of at most `step_mm`; each sub-step
//  1. advances the insertion depth and shifts the joint angles "follow-the-leader": a joint
//     takes the angle that the old configuration had at its new arclength past P0 (linear
//     interpolation between joints; 0 in the sheath and at the tip, a free end without bending
//     moment), so the body keeps the path it had and only the tip explores; the rest shape
//     travels with the material; a straight body joint moving into the place of the shaped tip
//     inherits the tip's bend there (the body follows the tip's path, so a tip pointing into a
//     side branch leads the wire in), and after cancellation that inherited bend relaxes back
//     toward straight as far as the distal wire stays clear (elastic recovery); angles are
//     then clamped to theta_max;
//  2. detects collisions segment by segment from the proximal end (the chosen backend);
//  3. cancels each collision of segment n (section 1.4): candidate end points P on the sphere of
//     radius l about C = p_n (end of segment n-1), in polar rings of `ring_step_rad` about the
//     rest direction of joint n, smallest bend first; P must be inside the lumen Mask
//     (optionally with margin r); the cylinder CP (with the ball of radius r about P for the tip
//     segment: NavigationOptions::rounded_tip) is tested exactly against the triangles whose
//     bounding spheres meet the ball about C (subset gathered once per cancellation). The first
//     ring with a clear candidate wins; within it, the best tie-break score (below). When that
//     ring lies beyond theta_max, its clear candidates, best score first, are each pulled back
//     along their arc from the rest direction onto the limit (bisection) and the first one that
//     is inside and clear is taken: the rings are ring_step apart, so a bend within the limit may
//     clear between the last blocked ring and the first clear one (without this, a 3 deg ring
//     spacing made theta_max 30 deg act as 27 deg, and an excess of a hair over the limit blocked
//     the wire because AP cannot add a rotation that small). Joint n+1
//     is then turned so that segment n+1 keeps its world direction (within its limit): the distal
//     wire is carried along rather than swung about joint n. When no direction within the limit
//     clears, angular propagation (AP) rotates joints n-1, n-2, ... about
//     the missing rotation's axis, each within its own limit, re-checking the moved segments
//     exactly, until segment n fits within its limit;
//  4. recovers the tip shape: each shaped-tip joint is moved toward its rest angle as far as the
//     distal segments stay clear (bisection).
// If a collision cannot be cancelled, the sub-step is undone (the wire keeps its last valid state)
// and the step returns a BlockedVerdict. Twist rotates the shaped tip's rest angles about the
// wire axis (torque fully transmitted) in sub-steps of at most `twist_step_rad`, then 2-4.
//
// Tie-break among equally bent candidates ("geometry analysis" for the motion direction): with a
// Centerline, score = dot(candidate direction, centerline tangent at the nearest point to C,
// oriented along the previous segment) - distance(candidate end, target branch) / l when a target
// branch is set; without one, score = dot(candidate direction, g) with g the direction from C to
// the tip for a body segment (follow the tip), and for the tip segment the previous joint's
// deformation carried on (same bending plane and curvature).

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>
#include <gwsim/core/volume.h>
#include <gwsim/navigation/collision.h>
#include <gwsim/navigation/wire.h>

#include <Eigen/Core>

#include <memory>
#include <string>
#include <vector>

namespace gwsim::navigation {

struct NavigationOptions {
  double step_mm = 0.5;                       ///< push/pull sub-step (mm), clamped to (0, l]
  double twist_step_rad = 0.1745329;          ///< twist sub-step (rad), 10 deg
  double ring_step_rad = 0.0523599;           ///< polar ring spacing of the candidate sphere (rad), 3 deg
  double max_search_angle_rad = 1.5707963;    ///< candidates up to this bend from rest (rad), 90 deg
  bool require_mask_margin = false;           ///< also require P +/- r (_|_ to the segment) inside the mask
  bool rounded_tip = true;                    ///< the tip segment ends in a half ball of radius r (an
                                              ///< atraumatic tip): the tip keeps r from the wall, as
                                              ///< relax's segments (capsules) need; false: flat cap
  int ap_max_joints = 30;                     ///< AP rotates at most this many joints behind n
  bool recover_tip_shape = true;              ///< step 4 above
  bool use_centerline_guidance = true;        ///< tie-break by the centerline when one is given
  int target_branch = -1;                     ///< centerline branch to steer toward (-1: none)
  CollisionBackend backend = CollisionBackend::Cpu;  ///< detection backend (cancellation is always exact CPU)
  GlCollisionOptions gl;
};

/// Why a wire is blocked.
enum class BlockReason {
  None,
  NoInsideCandidate,     ///< no candidate end point on the sphere lies inside the lumen (dead end)
  WireThickerThanLumen,  ///< end points inside the lumen exist but every cylinder of radius r hits the wall
  ThetaMaxTooSmall,      ///< clear directions exist but need more bend than theta_max, even with AP
};
std::string to_string(BlockReason reason);

/// Returned (not thrown) when a collision cannot be cancelled.
struct BlockedVerdict {
  bool blocked = false;
  BlockReason reason = BlockReason::None;
  int segment = -1;                            ///< the segment that could not be placed
  Eigen::Vector3d position_mm{0, 0, 0};        ///< its start point C (world, mm)
  int nearest_branch = -1;                     ///< nearest centerline branch to C (-1 without centerline)
  std::string nearest_branch_name;
  double distance_to_centerline_mm = 0.0;
  double required_bend_rad = 0.0;              ///< best clear candidate's bend from rest (ThetaMaxTooSmall)
  std::string message;                         ///< one line for humans
};

/// Outcome of one collision cancellation.
struct CancellationResult {
  bool cancelled = false;
  int segment = -1;
  double bend_rad = 0.0;        ///< chosen |theta_n - rest_n|
  int candidates_tested = 0;    ///< exact cylinder tests run
  int subset_triangles = 0;     ///< triangles whose bounding sphere met the ball about C
  bool used_ap = false;
  int ap_joints_moved = 0;
  BlockedVerdict verdict;       ///< set when !cancelled
};

/// Counters of one command (or sub-step).
struct StepStats {
  int substeps = 0;
  double moved_mm = 0.0;         ///< depth change achieved (push > 0, pull < 0)
  double twisted_rad = 0.0;      ///< twist achieved
  int collisions = 0;            ///< segments found colliding by the detector
  int cancellations = 0;         ///< collisions cancelled
  int ap_events = 0;             ///< cancellations that needed AP
  int ap_joints_moved = 0;
  int tip_recoveries = 0;        ///< tip joints moved toward rest
  bool limit_reached = false;    ///< push beyond the wire length / pull out of the vessel: stopped there
  /// Segments whose collision was cancelled, in the order it happened (a segment may repeat over
  /// sub-steps), and those of them whose cancellation needed angular propagation: for
  /// highlighting the events (gwsim view).
  std::vector<int> cancelled_segments;
  std::vector<int> ap_segments;
  double detection_ms = 0.0;     ///< wall-clock time in collision detection (for live read-outs, not results)
  double cancellation_ms = 0.0;  ///< wall-clock time in collision cancellation, AP included
  BlockedVerdict verdict;        ///< blocked: the wire stays at the last valid sub-step
  bool blocked() const { return verdict.blocked; }
};

/// Navigates wires in one vessel. Holds the exact CPU BVH (built once), the triangles' bounding
/// spheres, the detection backend, and references to the mask and centerline, which must outlive
/// it. Not thread-safe (scratch buffers); use one Navigator per thread.
class Navigator {
 public:
  /// `wall`: vessel inner surface (mm, world); `lumen`: binary mask on any grid (world mm);
  /// `centerline`: optional (nullptr), for tie-breaks and verdicts. Throws InvalidInputError for
  /// an empty mesh or mask, GlUnavailableError for backend Gl without EGL/GL.
  Navigator(const TriangleMesh& wall, const Mask& lumen, const Centerline* centerline = nullptr,
            const NavigationOptions& options = {});
  ~Navigator();
  Navigator(const Navigator&) = delete;
  Navigator& operator=(const Navigator&) = delete;

  const NavigationOptions& options() const;
  /// Name of the detection backend ("cpu" / "gl").
  std::string backend_name() const;

  /// Advances the wire by `length_mm` >= 0 (InvalidInputError otherwise). Stops early when
  /// blocked or fully inserted.
  StepStats push(Guidewire& wire, double length_mm);
  /// Retracts by `length_mm` >= 0; stops with limit_reached when the tip reaches P0.
  StepStats pull(Guidewire& wire, double length_mm);
  /// Rotates the proximal end by `angle_rad` about the insertion axis (any sign).
  StepStats twist(Guidewire& wire, double angle_rad);
  /// Cancels all current collisions of the wire in place (e.g. after make_guidewire); tip
  /// recovery included. Blocked: the wire is left unchanged.
  StepStats settle(Guidewire& wire);

  /// Exact test of one segment (CPU BVH), i = 0..N-1; only the part past P0 counts (a straddling
  /// segment is tested from P0). False for segments wholly in the sheath.
  bool segment_collides(const Guidewire& wire, int segment) const;
  /// Segments past P0 that the exact test finds colliding.
  std::vector<int> colliding_segments(const Guidewire& wire) const;
  /// Collision cancellation of segment n (with AP when needed). On failure the wire is unchanged.
  /// Precondition: joint n is free (n >= first_free_joint).
  CancellationResult cancel_collision(Guidewire& wire, int segment);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gwsim::navigation
