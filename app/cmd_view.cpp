// `gwsim view`: the interactive simulator window (gwsim::viewer) on a case or the generated phantom.

#include "commands.h"
#include "navigate_run.h"
#include "vessel_case.h"

#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/navigation/script.h>
#include <gwsim/viewer/session.h>
#include <gwsim/viewer/window.h>

#include <cstdio>
#include <numbers>
#include <ostream>

namespace gwsim::app {

namespace {

struct ViewCli {
  CaseCli vessel;
  EntryCli entry;
  double phantom_spacing_mm = 0.5;
  std::string wire_file;
  double segment_length_mm = 0, radius_mm = 0, theta_max_deg = 0;
  int segments = 0;
  std::string collision = "cpu";
  int width = 1280, height = 800;
  std::string play, record = "gwsim-view-session.txt", screenshot = "gwsim-view.png";
  int benchmark_frames = 0;
  std::string benchmark_out;
  bool hidden = false, no_vsync = false;
};

// The case: a pipeline folder / mesh + mask as `gwsim navigate` loads it; a closed mesh alone gets
// its lumen mask from the surface (geometry::mask_from_closed_mesh); nothing: the phantom.
viewer::VesselCase load_view_case(const ViewCli& cli, Progress& progress) {
  const CaseCli& c = cli.vessel;
  viewer::VesselCase v;
  if (c.case_dir.empty() && c.mesh.empty()) {
    progress.begin("phantom");
    v = viewer::phantom_case(cli.phantom_spacing_mm);
    progress.end(std::to_string(v.wall.faces.size()) + " triangles");
    return v;
  }
  progress.begin("load case");
  v = load_case(c);
  if (c.case_dir.empty() && c.mask.empty()) v.description += " (lumen mask from the closed surface)";
  progress.end(std::to_string(v.wall.faces.size()) + " triangles");
  return v;
}

}  // namespace

void add_view_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<ViewCli>();
  auto* cmd = app.add_subcommand(
      "view",
      "Interactive simulator window (GLFW + ImGui, OpenGL 4.5): push, pull and twist the wire in real time, its "
      "properties on sliders, a virtual fluoroscopy view; records the session as a `gwsim navigate` script. "
      "Without a case: the generated phantom. Needs a display (exit code 4 without one)");
  add_case_options(cmd, cli->vessel);
  cmd->add_option("--phantom-spacing", cli->phantom_spacing_mm, "The generated phantom's voxel size (mm)")
      ->capture_default_str()
      ->group("Vessel");
  add_entry_options(cmd, cli->entry);
  cmd->add_option("--wire", cli->wire_file, "Wire description JSON")->group("Wire");
  cmd->add_option("--segment-length", cli->segment_length_mm, "Override: segment length l (mm)")->group("Wire");
  cmd->add_option("--radius", cli->radius_mm, "Override: wire radius r (mm)")->group("Wire");
  cmd->add_option("--theta-max", cli->theta_max_deg, "Override: joint limit θmax (degrees)")->group("Wire");
  cmd->add_option("--segments", cli->segments, "Override: number of segments N")->group("Wire");
  cmd->add_option("--collision", cli->collision, "Collision detection backend: gl or cpu")
      ->check(CLI::IsMember({"gl", "cpu"}))
      ->capture_default_str();
  cmd->add_option("--width", cli->width, "Window width (px)")->capture_default_str()->group("Window");
  cmd->add_option("--height", cli->height, "Window height (px)")->capture_default_str()->group("Window");
  cmd->add_option("--play", cli->play, "Run this command script first (text or JSON, as `gwsim navigate --script`)")
      ->group("Window");
  cmd->add_option("--record", cli->record, "Where the O key / 'save script' writes the session's script")
      ->capture_default_str()
      ->group("Window");
  cmd->add_option("--screenshot", cli->screenshot, "Where the P key / 'screenshot' writes the PNG")
      ->capture_default_str()
      ->group("Window");
  cmd->add_option("--benchmark-frames", cli->benchmark_frames,
                  "Measure: run N frames with the wire pushed every frame, print JSON (or --benchmark-out), exit")
      ->group("Benchmark");
  cmd->add_option("--benchmark-out", cli->benchmark_out, "Benchmark JSON file")->group("Benchmark");
  cmd->add_flag("--hidden", cli->hidden, "Hidden window (benchmarks)")->group("Window");
  cmd->add_flag("--no-vsync", cli->no_vsync, "Do not wait for the display's refresh")->group("Window");
  cmd->callback([&slot, cli] {
    slot.run = [&slot, cli] {
      auto& progress = slot.progress;
      const viewer::VesselCase vessel = load_view_case(*cli, progress);
      viewer::SessionSetup setup;
      if (!cli->wire_file.empty()) {
        setup.wire = navigation::read_wire_properties(cli->wire_file);
      } else {
        setup.wire = demo_wire();
      }
      if (cli->segment_length_mm > 0) setup.wire.segment_length_mm = cli->segment_length_mm;
      if (cli->radius_mm > 0) setup.wire.radius_mm = cli->radius_mm;
      if (cli->theta_max_deg > 0) setup.wire.theta_max_rad = cli->theta_max_deg * std::numbers::pi / 180.0;
      if (cli->segments > 0) setup.wire.segment_count = cli->segments;
      navigation::validate(setup.wire);
      const bool entry_given = cli->entry.entry_end >= 0 || !cli->entry.entry.empty();
      if (entry_given) {
        VesselCase as_case;
        as_case.centerline = vessel.centerline;
        setup.entry = resolve_entry(cli->entry, as_case);
      } else {
        const int end = viewer::default_entry_end(vessel);
        if (end < 0) throw InvalidInputError("--entry", "the case has no centerline: give --entry and --direction");
        setup.entry = selection::entry_at_end(*vessel.centerline, end, cli->entry.entry_inset_mm);
      }
      setup.navigation.backend =
          cli->collision == "gl" ? navigation::CollisionBackend::Gl : navigation::CollisionBackend::Cpu;
      progress.begin("session");
      viewer::Session session(vessel, setup);
      if (!cli->play.empty()) session.play(navigation::read_commands(cli->play));
      progress.end();

      viewer::WindowOptions wo;
      wo.width_px = cli->width;
      wo.height_px = cli->height;
      wo.visible = !cli->hidden;
      wo.vsync = !cli->no_vsync && cli->benchmark_frames <= 0;
      wo.script_path = cli->record;
      wo.screenshot_path = cli->screenshot;
      viewer::ViewerWindow window(session, wo);  // DisplayUnavailableError: exit code 4 in main()
      if (cli->benchmark_frames > 0) {
        const auto result = viewer::run_benchmark(window, cli->benchmark_frames);
        const std::string json =
            viewer::benchmark_json(result, vessel.description + ", " + std::to_string(setup.wire.segment_count) +
                                               " segments, backend " + cli->collision);
        if (!cli->benchmark_out.empty()) {
          write_file_atomically(cli->benchmark_out, [&](std::ostream& out) { out << json << "\n"; });
        }
        std::printf("%s\n", json.c_str());
        return 0;
      }
      window.run();
      return 0;
    };
  });
}

}  // namespace gwsim::app
