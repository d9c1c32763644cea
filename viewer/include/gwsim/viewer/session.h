#pragma once
// The state of an interactive simulation (gwsim view), without any GL: the vessel, the wire and
// its navigator, the actions the keys and the panel's buttons trigger, the command record for
// replay, the energy history, the per-action timings and the last verdict.
//
// Record and replay: every motion action is recorded as a navigation::WireCommand. The wire a
// session holds is always
//   run_script(navigator, make_guidewire(properties, entry, direction, 0), commands)
// (settle_first), bit for bit, so script_text() + the wire properties replay it with
// `gwsim navigate --script`. Changing a wire property or the backend rebuilds the wire by
// pushing a fresh wire to the current insertion depth and twisting it to the current twist
// (recorded as those two commands, the record restarting there); picking a new entry or reset
// starts a new record. Relaxation (paper section 1.5) is shown, not recorded: relax_now()
// computes the relaxed wire of the current state for display and read-outs; the next motion
// continues from the navigation state, which the script reproduces.

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>
#include <gwsim/core/volume.h>
#include <gwsim/selection/route.h>
#include <gwsim/navigation/navigate.h>
#include <gwsim/navigation/script.h>
#include <gwsim/navigation/vessel.h>
#include <gwsim/navigation/wire.h>
#include <gwsim/relax/relax.h>

#include <Eigen/Core>

#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace gwsim::viewer {

/// The vessel a session runs in.
using navigation::VesselCase;

/// The paper-style phantom (segmentation::paper_phantom): its rasterised lumen at `spacing_mm`,
/// the wall meshed from it (geometry::surface_from_mask) and the analytic centerline. A few
/// seconds. Throws InvalidInputError for spacing_mm not in [0.2, 2].
VesselCase phantom_case(double spacing_mm = 0.5);

/// The centerline end node nearest to the phantom's trunk start (where `gwsim demo` enters),
/// or of any centerline the first end node; -1 without a centerline or ends.
int default_entry_end(const VesselCase& vessel);

/// What starts a session.
struct SessionSetup {
  navigation::WireProperties wire;
  selection::Entry entry;
  navigation::NavigationOptions navigation;
  double push_speed_mm_per_s = 20.0;      ///< held push / pull key (mm per second of frame time)
  double twist_speed_rad_per_s = 1.5708;  ///< held twist key (rad/s)
  double contact_margin_mm = 0.1;         ///< a segment is "in contact" within r + this of the wall
  std::size_t energy_history_size = 600;  ///< samples kept for the plot
};

/// How the wire's segments are coloured.
enum class WireColouring { Energy, Contact };

/// Time spent by the last action (ms, wall clock): collision detection, collision cancellation
/// (AP included), relaxation, and the action's total (detection + cancellation + the rest:
/// follow-the-leader shift, tip recovery).
struct ActionTimings {
  double detection_ms = 0.0;
  double cancellation_ms = 0.0;
  double relaxation_ms = 0.0;
  double total_ms = 0.0;
};

/// One sample of the energy plot (after each action).
struct EnergySample {
  int action = 0;                 ///< action counter
  double insertion_depth_mm = 0.0;
  double energy_nmm = 0.0;        ///< bending energy (N*mm)
};

class Session {
 public:
  /// `vessel` must outlive the session. Builds the navigator and the start wire (depth 0 at the
  /// entry, settled). Throws InvalidInputError for bad wire properties or an empty vessel,
  /// GlUnavailableError for the Gl backend without EGL (the caller may retry with Cpu).
  Session(const VesselCase& vessel, const SessionSetup& setup);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  // ---- actions (keys, panel buttons and scripted tests all call these) ----
  /// Pushes `length_mm` >= 0 (recorded). Returns the navigator's stats.
  navigation::StepStats push(double length_mm);
  /// Pulls `length_mm` >= 0 (recorded).
  navigation::StepStats pull(double length_mm);
  /// Twists by `angle_rad` (recorded).
  navigation::StepStats twist(double angle_rad);
  /// One sub-step: a push of NavigationOptions::step_mm (recorded as that push).
  navigation::StepStats step_one();
  /// Relaxes the current wire (home springs, relax::relax with a MeshWallDistance of the wall);
  /// the result is shown until the next motion. Not recorded (see the file comment).
  const relax::RelaxResult& relax_now();
  /// Back to a fresh wire at the entry (depth 0, settled); the record restarts empty.
  void reset();
  /// New wire properties: the wire is rebuilt at its current depth and twist (see the file
  /// comment). Throws InvalidInputError for invalid properties (the session is unchanged).
  void set_wire_properties(const navigation::WireProperties& properties);
  /// New collision backend (the navigator is rebuilt, the wire too). Throws GlUnavailableError
  /// for Gl without EGL (the session keeps its backend).
  void set_backend(navigation::CollisionBackend backend);
  /// New entry: reset() there. Throws InvalidInputError for a zero or non-finite direction.
  void set_entry(const selection::Entry& entry);
  /// Entry at a centerline end node (selection::entry_at_end); InvalidInputError when there is
  /// no centerline or the node is not an end.
  void set_entry_at_end(int end_node);
  /// Picks the entry under a click: the ray (world, unit direction) is tested against the
  /// centerline end nodes (within max(radius, 2 mm) of the ray: selection::entry_at_end) and then the
  /// wall (nearest hit: the entry is the centerline point nearest to it, pointing along the
  /// centerline away from the nearer end of that branch; without a centerline, moved 2 r inside
  /// along the ray, pointing along the ray). Returns false (nothing changed) when the ray
  /// misses.
  bool pick_entry(const Eigen::Vector3d& ray_origin_mm, const Eigen::Vector3d& ray_direction);

  // ---- continuous input: held keys, per frame ----
  /// Applies held controls for `dt_s` seconds: push (+1) / pull (-1) at push_speed, twist
  /// (+1 / -1) at twist_speed. Nothing when both are 0.
  void advance(double dt_s, int push_direction, int twist_direction);
  double push_speed_mm_per_s = 20.0;
  double twist_speed_rad_per_s = 1.5708;

  // ---- state and read-outs ----
  const VesselCase& vessel() const;
  const navigation::Guidewire& wire() const;
  /// The wire to draw: the relaxed wire after relax_now() until the next motion, else wire().
  const navigation::Guidewire& display_wire() const;
  bool showing_relaxed() const;
  const navigation::WireProperties& wire_properties() const;
  const navigation::NavigationOptions& navigation_options() const;
  const selection::Entry& entry() const;
  navigation::Navigator& navigator();

  /// The recorded commands since the record's start (see the file comment).
  const std::vector<navigation::WireCommand>& commands() const;
  /// The record as a script that navigation::parse_commands_text reads (exact values: lengths
  /// in mm and twists in rad with 17 significant digits), with '#' comment lines naming the wire,
  /// the entry and the `gwsim navigate` command line that replays it.
  std::string script_text() const;
  /// Writes script_text() to `path` and the wire properties beside it (`<stem>.wire.json`),
  /// atomically. IoError on failure.
  void save_script(const std::string& path) const;
  /// Runs a command list through the actions (as if typed): push/pull/twist in order.
  void play(const std::vector<navigation::WireCommand>& commands);

  const navigation::StepStats& last_stats() const;
  const ActionTimings& last_timings() const;
  /// The last blocked verdict of the current record (blocked == false when none).
  const navigation::BlockedVerdict& last_verdict() const;
  /// One line: "ok" or e.g. "blocked at segment 37 (left iliac): ...".
  std::string verdict_text() const;
  const std::vector<EnergySample>& energy_history() const;
  int actions() const;
  /// Totals over the current record: collisions, cancellations, AP events.
  int total_collisions() const;
  int total_cancellations() const;
  int total_ap_events() const;

  /// Per segment of display_wire(): 1 where it lies within r + contact_margin of the wall.
  std::vector<std::uint8_t> contact_segments() const;
  /// Per-segment energy of display_wire() (N*mm): joint energies, segment i gets joint i's.
  std::vector<double> segment_energies() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gwsim::viewer
