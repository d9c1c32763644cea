#pragma once
// One wire tried in one vessel along a route, the way a physician steers it: push to each
// bifurcation of the route, twist the shaped tip toward the next branch (then nearby twists
// when that does not lead in), push on to the target; then relax (paper sections 1.3-1.5) and
// measure how the wire sits.

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>
#include <gwsim/core/volume.h>
#include <gwsim/navigation/navigate.h>
#include <gwsim/navigation/script.h>
#include <gwsim/navigation/wire.h>
#include <gwsim/relax/relax.h>
#include <gwsim/selection/route.h>

#include <string>
#include <vector>

namespace gwsim::selection {

/// The vessel a trial runs in; the referenced objects must outlive the call.
struct VesselRef {
  const TriangleMesh* wall = nullptr;
  const Mask* lumen = nullptr;
  const Centerline* centerline = nullptr;  ///< required: the route and the verdicts use it
};

struct TrialOptions {
  /// Twists tried at each fork, relative to the twist that turns the tip toward the next branch
  /// (navigation::twist_toward); the first that leads the tip into it wins (rad).
  std::vector<double> twist_offsets_rad{0.0, 0.785398, -0.785398, 1.570796, -1.570796, 3.141593};
  /// Where the tip stops to twist: this far before each fork (mm), tried in order, each with
  /// every offset, until one leads into the next branch.
  std::vector<double> twist_before_fork_mm{3.0, 5.0, 8.0};
  double aim_past_fork_mm = 5.0;      ///< the twist aims at the route point this far past the fork
  double probe_past_fork_mm = 8.0;    ///< a twist is judged after pushing this far past the fork (at least 3 l)
  bool relax = true;                  ///< relax the wire where the insertion left it
  relax::RelaxOptions relax_options;
  double contact_gap_mm = 0.05;       ///< a segment within r + this of the wall counts as a wall contact
  /// Backend, search density, ...; target_branch < 0 is replaced by the route's last branch, so
  /// the cancellation's tie-break steers toward the target.
  navigation::NavigationOptions navigation;
};

/// Counters and time of the navigation calls of a trial.
struct NavigationTally {
  int calls = 0, substeps = 0, collisions = 0, cancellations = 0, ap_events = 0;
  double seconds = 0.0;
  void add(const navigation::StepStats& s, double sec);
  void add(const NavigationTally& t);
};

struct TrialResult {
  bool unsuitable_at_once = false;    ///< wire thicker than the lumen somewhere on the route: not simulated
  bool reached = false;               ///< the tip ended within the tolerance of the goal, in the goal's branch
  bool blocked = false;               ///< a push or twist was blocked (verdict)
  navigation::BlockedVerdict verdict; ///< the first block (or the thickness verdict)
  std::string outcome;                ///< one line: reached / where and why it stopped
  double goal_depth_mm = 0.0;         ///< insertion depth aimed at
  double reached_depth_mm = 0.0;      ///< insertion depth achieved
  double route_progress_mm = 0.0;     ///< route arclength of the tip's nearest route point
  double tip_to_goal_mm = 0.0;
  int tip_branch = -1;                ///< centerline branch nearest the tip
  /// The kept insertion as commands: navigation::run_script on a fresh Navigator (same options,
  /// target_branch = the route's last branch) from make_guidewire(properties, entry, depth 0)
  /// reproduces `before` bit for bit.
  std::vector<navigation::WireCommand> commands;
  int target_branch = -1;             ///< the navigation's target branch (tie-break)
  int forks_passed = 0;               ///< forks of the route whose next branch the tip entered
  int left_route_at_fork = -1;        ///< fork (index into route.fork_arclength_mm) whose next branch no
                                      ///< twist entered; -1 when none
  Eigen::Vector3d stop_position_mm{0, 0, 0};  ///< where it went wrong: the block, the fork left, or the tip
  int stop_branch = -1;               ///< centerline branch there (the branch not entered, for a fork)
  std::vector<double> twists_rad;     ///< twist kept at each fork tried
  double mean_deviation_mm = 0.0;     ///< joints past the entry: distance to the route polyline (relaxed wire)
  double max_deviation_mm = 0.0;
  double bending_before_nmm = 0.0;    ///< bending energy after the insertion
  double bending_after_nmm = 0.0;     ///< ... after relaxation (= before when not relaxed)
  relax::RelaxResult relaxed;         ///< the relaxation's status and energies
  int wall_contacts = 0;              ///< free segments touching the wall after relaxation
  NavigationTally kept;               ///< the navigation that produced the final wire
  NavigationTally all;                ///< kept + every twist explored
  navigation::Guidewire before;       ///< wire after the insertion
  navigation::Guidewire after;        ///< wire after relaxation (= before when not relaxed)
  double seconds = 0.0;               ///< wall time of the whole trial
};

/// Runs `properties` from `entry` along `route` (see the file comment). The navigators are built
/// here (fresh ones per trial: a reused one would carry state from the previous wire); the
/// relaxation uses `wall_distance`. The wire's segment count must cover the goal: the goal is
/// capped at (N - 1) l. Deterministic: equal inputs give bit-identical results.
/// Throws InvalidInputError for a missing vessel part, invalid properties or an empty route.
TrialResult run_trial(const VesselRef& vessel, const Route& route, const Entry& entry,
                      const navigation::WireProperties& properties, const relax::WallDistance& wall_distance,
                      const TrialOptions& options = {});

/// Segments the model needs to reach `route`'s goal from `entry` with `extra_mm` to spare.
int segments_for_route(const Route& route, const Entry& entry, double segment_length_mm,
                       double extra_mm = 20.0);

}  // namespace gwsim::selection
