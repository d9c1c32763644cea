// `gwsim reproduce`: the paper's experiments (section 2). Being written.
#include "commands.h"

namespace gwsim::app {
void add_reproduce_command(CLI::App& app, CommandSlot& slot) { (void)app; (void)slot; }
}  // namespace gwsim::app
