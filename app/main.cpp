// gwsim: guidewire simulation in patient-specific vessels (Zhou, Haigron, Guilloux, Lucas 2010).
//
// Exit codes: 0 success; 2 bad usage or invalid input (the message names the file or field);
// 3 an I/O failure (missing file, disk full); 4 a required backend is unavailable (e.g. no EGL);
// 1 anything else. Outputs are written atomically: a failed run leaves no half-written files.

#include "commands.h"

#include <gwsim/core/error.h>
#include <gwsim/render/gl_context.h>

#include <cstdio>
#include <exception>

int main(int argc, char** argv) {
  using namespace gwsim;
  CLI::App app{"gwsim: guidewire and catheter simulation in patient-specific vessels, from CT to the "
               "relaxed wire (after Zhou, Haigron, Guilloux, Lucas 2010). Units: mm and degrees on the "
               "command line, world frame LPS unless --frame says otherwise."};
  app.require_subcommand(1);
  app.footer("Exit codes: 0 success, 2 invalid input or usage, 3 I/O error, 4 backend unavailable, 1 other.");
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "No progress lines on stderr");

  app::CommandSlot slot;
  app::add_phantom_command(app, slot);
  app::add_segment_command(app, slot);
  app::add_surface_command(app, slot);
  app::add_centerline_command(app, slot);
  app::add_pipeline_command(app, slot);
  app::add_navigate_command(app, slot);
  app::add_demo_command(app, slot);
  app::add_reproduce_command(app, slot);
  app::add_select_command(app, slot);
  app::add_view_command(app, slot);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  slot.progress.set_quiet(quiet);
  if (!slot.run) return 2;
  try {
    return slot.run();
  } catch (const InvalidInputError& e) {
    std::fprintf(stderr, "gwsim: error: %s\n", e.what());
    return 2;
  } catch (const IoError& e) {
    std::fprintf(stderr, "gwsim: I/O error: %s\n", e.what());
    return 3;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "gwsim: error: %s\n", e.what());
    return 2;
  } catch (const render::GlUnavailableError& e) {
    std::fprintf(stderr, "gwsim: OpenGL unavailable: %s\n", e.what());
    return 4;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "gwsim: failed: %s\n", e.what());
    return 1;
  }
}
