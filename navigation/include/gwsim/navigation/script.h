#pragma once
// Scripted insertion: a list of push / pull / twist commands, run on a Navigator, with a step log
// (joint positions, angles, energy, collisions, cancellations, AP events) for CSV / JSON output.

#include <gwsim/navigation/navigate.h>
#include <gwsim/navigation/wire.h>

#include <filesystem>
#include <string>
#include <vector>

namespace gwsim::navigation {

struct WireCommand {
  enum class Kind { Push, Pull, Twist };
  Kind kind = Kind::Push;
  double value = 0.0;  ///< mm for push/pull (>= 0), rad for twist (any sign)
};
std::string to_string(const WireCommand& command);  ///< "push 10 mm", "twist 30 deg"

/// Text form, one command per line; '#' starts a comment; blank lines are skipped:
///   push 10 | push 10mm | pull 5 mm | twist 30deg | twist -0.5 rad
/// Lengths take an optional "mm"; twists need "deg" or "rad" (no silent unit guess).
/// Throws InvalidInputError "<source>: line N: ..." on a bad line.
std::vector<WireCommand> parse_commands_text(const std::string& text, const std::string& source = "script");
/// JSON form: an array whose items are either strings in the text form, or objects
///   {"command": "push"|"pull", "length_mm": 10}   {"command": "twist", "angle_deg": 30 | "angle_rad": 0.5}
/// (or {"commands": [...]}). Throws InvalidInputError "<source>: commands[i]: ..." on bad items.
std::vector<WireCommand> parse_commands_json(const std::string& text, const std::string& source = "script");
/// The JSON form of `commands` (objects with length_mm / angle_rad, exact values): what
/// parse_commands_json reads back to the same commands bit for bit.
std::string commands_to_json(const std::vector<WireCommand>& commands);
/// Reads a script file: JSON when the extension is .json, text otherwise.
std::vector<WireCommand> read_commands(const std::filesystem::path& path);

/// One log record: the wire after a command (or after each sub-step, see ScriptOptions).
struct StepRecord {
  int index = 0;                 ///< record number
  int command_index = -1;        ///< which command (-1: the initial state)
  std::string command;           ///< to_string(command), "initial" for the first record
  StepStats stats;
  double insertion_depth_mm = 0.0;
  double twist_rad = 0.0;
  double energy_nmm = 0.0;       ///< bending_energy (N*mm)
  double max_bend_rad = 0.0;     ///< largest |theta_i - rest_i| over free joints
  int first_free_joint = 0;
  std::vector<Eigen::Vector3d> joint_positions_mm;
  std::vector<Eigen::Vector2d> joint_angles_rad;
};

struct ScriptOptions {
  bool stop_when_blocked = false;  ///< stop the script at the first blocked command
  bool log_substeps = false;       ///< one record per sub-step instead of per command
  bool settle_first = true;        ///< cancel the initial wire's collisions before the first command
};

struct ScriptResult {
  Guidewire wire;                  ///< final state
  std::vector<StepRecord> log;     ///< log[0] is the initial state
  int commands_run = 0;
  bool blocked = false;            ///< some command was blocked
  BlockedVerdict first_block;      ///< the first blocked verdict
};

/// Runs `commands` from `start`. Blocked commands are recorded (stats.verdict) and the script
/// continues from the last valid state unless stop_when_blocked.
ScriptResult run_script(Navigator& navigator, const Guidewire& start, const std::vector<WireCommand>& commands,
                        const ScriptOptions& options = {});

/// CSV summary, one row per record: index,command_index,command,depth_mm,twist_rad,energy_nmm,
/// max_bend_rad,substeps,collisions,cancellations,ap_events,ap_joints_moved,tip_recoveries,
/// blocked,block_reason,block_segment,tip_x_mm,tip_y_mm,tip_z_mm
void write_step_log_csv(const std::filesystem::path& path, const std::vector<StepRecord>& log);
/// CSV of joints, one row per (record, joint): index,joint,x_mm,y_mm,z_mm,theta_x_rad,theta_y_rad
void write_joint_log_csv(const std::filesystem::path& path, const std::vector<StepRecord>& log);
/// JSON: {"records": [{..summary.., "joints": [[x,y,z],...], "angles": [[tx,ty],...]}]}
std::string step_log_to_json(const std::vector<StepRecord>& log);
void write_step_log_json(const std::filesystem::path& path, const std::vector<StepRecord>& log);

}  // namespace gwsim::navigation
