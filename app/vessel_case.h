#pragma once
// The vessel a wire is run in, as the navigation commands (navigate, select, view) load it from
// the command line: a `gwsim pipeline` output folder, or a mesh + mask (+ centerline); and where
// the wire enters: a point and direction, or a centerline end node.

#include "navigate_run.h"

#include <CLI/CLI.hpp>

#include <string>

namespace gwsim::app {

/// The case options shared by the navigation commands.
struct CaseCli {
  std::string case_dir, mesh, mask, mask_rule = "nonzero", centerline, input_frame = "lps";
  double mask_voxel_mm = 0.5;  ///< without a mask: voxel of the mask made from the closed mesh
};
/// Registers --case, --mesh, --mask, --mask-rule, --mask-voxel, --centerline, --input-frame
/// (group "Vessel").
void add_case_options(CLI::App* cmd, CaseCli& cli);
/// Loads the case. Without a mask, a closed mesh gives one (geometry::mask_from_closed_mesh at
/// mask_voxel_mm). Throws InvalidInputError naming the option when the mesh is missing or there
/// is neither a mask nor a closed mesh, and the readers' errors (naming the file) for bad files.
VesselCase load_case(const CaseCli& cli);

/// The entry options shared by the navigation commands.
struct EntryCli {
  std::string entry, direction;
  int entry_end = -1;
  double entry_inset_mm = -1.0;
};
/// Registers --entry, --direction, --entry-end, --entry-inset (group "Entry").
void add_entry_options(CLI::App* cmd, EntryCli& cli);
/// The entry the options give. Throws InvalidInputError naming the option (no entry, zero
/// direction, --entry-end without a centerline or not at an end node).
Entry resolve_entry(const EntryCli& cli, const VesselCase& vessel);

}  // namespace gwsim::app
