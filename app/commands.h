#pragma once
// The gwsim subcommands. Each add_* registers one subcommand on the app; the chosen command's
// body runs after parsing through the `run` slot, so main() owns error handling and exit codes.

#include "cli_common.h"

#include <CLI/CLI.hpp>

#include <functional>

namespace gwsim::app {

/// What main() runs after a successful parse (set by the chosen subcommand's callback).
struct CommandSlot {
  std::function<int()> run;
  Progress progress;
};

void add_phantom_command(CLI::App& app, CommandSlot& slot);
void add_segment_command(CLI::App& app, CommandSlot& slot);
void add_surface_command(CLI::App& app, CommandSlot& slot);
void add_centerline_command(CLI::App& app, CommandSlot& slot);
void add_pipeline_command(CLI::App& app, CommandSlot& slot);
void add_demo_command(CLI::App& app, CommandSlot& slot);
void add_navigate_command(CLI::App& app, CommandSlot& slot);
void add_reproduce_command(CLI::App& app, CommandSlot& slot);  // app/cmd_reproduce.cpp
void add_select_command(CLI::App& app, CommandSlot& slot);     // app/cmd_select.cpp
void add_view_command(CLI::App& app, CommandSlot& slot);       // app/cmd_view.cpp

}  // namespace gwsim::app
