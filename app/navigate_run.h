#pragma once
// One wire insertion as `gwsim navigate` (and the demo) runs it: load the case, place the wire,
// run the commands, write the step log, the final wire, a render and a JSON summary.

#include "cli_common.h"

#include <gwsim/core/centerline.h>
#include <gwsim/core/mesh.h>
#include <gwsim/core/volume.h>
#include <gwsim/geometry/frame.h>
#include <gwsim/navigation/navigate.h>
#include <gwsim/navigation/script.h>
#include <gwsim/navigation/vessel.h>
#include <gwsim/navigation/wire.h>
#include <gwsim/selection/route.h>

#include <nlohmann/json.hpp>

#include <optional>

namespace gwsim::app {

using navigation::VesselCase;

// Where and how the wire enters (shared with selection).
using selection::Entry;
using selection::entry_at_end;

struct NavigateRun {
  navigation::WireProperties wire;
  Entry entry;
  double initial_depth_mm = 0.0;   ///< wire past the entry before the first command
  std::vector<navigation::WireCommand> commands;
  navigation::NavigationOptions navigation;
  navigation::ScriptOptions script;
  geometry::Frame output_frame = geometry::Frame::LPS;
  bool render = true;
  std::string label;               ///< caption for the render
};

struct NavigateOutcome {
  navigation::ScriptResult result;
  nlohmann::ordered_json summary;
};

/// The demo's wire, also `gwsim view`'s default: 100 segments of 1.5 mm, radius 0.4 mm,
/// theta_max 25 deg, an angled tip (45 deg over the last 3 joints, as sold for selective
/// catheterisation).
navigation::WireProperties demo_wire();

/// Runs the insertion and writes steps.csv, joints.csv, steps.json, wire.vtp, wire.json,
/// render.png and summary.json into `out`.
NavigateOutcome run_navigation(const VesselCase& vessel, const NavigateRun& run, StagedOutput& out,
                               Progress& progress);


}  // namespace gwsim::app
