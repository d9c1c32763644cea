// `gwsim navigate`: push / pull / twist a wire through a vessel (paper sections 1.2-1.4).

#include "commands.h"
#include "navigate_run.h"
#include "pipeline.h"
#include "vessel_case.h"

#include <gwsim/core/error.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/render/gl_context.h>
#include <gwsim/render/render.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>

namespace gwsim::app {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

namespace {

ordered_json verdict_json(const navigation::BlockedVerdict& v) {
  ordered_json j;
  j["blocked"] = v.blocked;
  if (!v.blocked) return j;
  j["reason"] = navigation::to_string(v.reason);
  j["segment"] = v.segment;
  j["position_mm"] = to_json(v.position_mm);
  j["nearest_branch"] = v.nearest_branch;
  if (!v.nearest_branch_name.empty()) j["nearest_branch_name"] = v.nearest_branch_name;
  j["distance_to_centerline_mm"] = v.distance_to_centerline_mm;
  if (v.reason == navigation::BlockReason::ThetaMaxTooSmall) j["required_bend_deg"] = v.required_bend_rad * 180 / std::numbers::pi;
  j["message"] = v.message;
  return j;
}

Centerline wire_polyline(const navigation::Guidewire& wire, geometry::Frame) {
  Centerline c;
  CenterlineBranch b;
  b.name = "wire";
  for (const auto& p : wire.joint_positions_mm) {
    b.nodes.push_back(static_cast<int>(c.nodes.size()));
    c.nodes.push_back({p, wire.properties.radius_mm});
  }
  c.branches.push_back(std::move(b));
  return c;
}

}  // namespace

navigation::WireProperties demo_wire() {
  navigation::WireProperties wire;
  wire.segment_length_mm = 1.5;
  wire.radius_mm = 0.4;
  wire.theta_max_rad = 25.0 * std::numbers::pi / 180.0;
  wire.segment_count = 100;
  wire.tip.shape = navigation::TipShape::Angled;
  wire.tip.angle_rad = 45.0 * std::numbers::pi / 180.0;
  wire.tip.segments = 3;
  return wire;
}

NavigateOutcome run_navigation(const VesselCase& vessel, const NavigateRun& run, StagedOutput& out,
                               Progress& progress) {
  using Clock = std::chrono::steady_clock;
  NavigateOutcome outcome;
  ordered_json& summary = outcome.summary;
  summary["gwsim"] = "navigate";
  summary["case"] = vessel.description;

  progress.begin("navigation setup");
  const Centerline* centerline = vessel.centerline ? &*vessel.centerline : nullptr;
  navigation::NavigationOptions nav_options = run.navigation;
  std::string backend_note;
  std::unique_ptr<navigation::Navigator> navigator;
  try {
    navigator = std::make_unique<navigation::Navigator>(vessel.wall, vessel.lumen, centerline, nav_options);
  } catch (const navigation::GlUnavailableError& e) {
    backend_note = std::string("no EGL display could be opened (") + e.what() + "); using the CPU backend";
    progress.note(backend_note);
    nav_options.backend = navigation::CollisionBackend::Cpu;
    navigator = std::make_unique<navigation::Navigator>(vessel.wall, vessel.lumen, centerline, nav_options);
  }
  navigation::Guidewire start = navigation::make_guidewire(run.wire, run.entry.point_mm, run.entry.direction,
                                                           run.initial_depth_mm);
  progress.end("backend " + navigator->backend_name());

  progress.begin("navigate");
  const auto t0 = Clock::now();
  outcome.result = navigation::run_script(*navigator, start, run.commands, run.script);
  const double nav_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  const auto& result = outcome.result;
  const auto& wire = result.wire;
  progress.end(std::to_string(result.commands_run) + " commands, depth " + std::to_string(wire.insertion_depth_mm) +
               " mm" + (result.blocked ? ", blocked" : ""));

  progress.begin("write navigation");
  navigation::write_step_log_csv(out.file("steps.csv"), result.log);
  navigation::write_joint_log_csv(out.file("joints.csv"), result.log);
  navigation::write_step_log_json(out.file("steps.json"), result.log);
  geometry::CenterlineWriteOptions cwo;
  cwo.file_frame = run.output_frame;
  geometry::write_centerline(out.file("wire.vtp"), wire_polyline(wire, run.output_frame), cwo);
  navigation::write_wire_properties(out.file("wire.json"), run.wire);
  progress.end();

  // Counters over the whole run.
  int collisions = 0, cancellations = 0, ap_events = 0, substeps = 0;
  for (const auto& r : result.log) {
    collisions += r.stats.collisions;
    cancellations += r.stats.cancellations;
    ap_events += r.stats.ap_events;
    substeps += r.stats.substeps;
  }
  const double commanded = [&] {
    double s = 0;
    for (const auto& c : run.commands) s += c.kind == navigation::WireCommand::Kind::Push ? c.value : 0.0;
    return s;
  }();
  summary["backend"] = navigator->backend_name();
  if (!backend_note.empty()) summary["backend_note"] = backend_note;
  summary["wire"] = ordered_json::parse(navigation::wire_properties_to_json(run.wire));
  summary["entry"] = {{"point_mm", to_json(run.entry.point_mm)}, {"direction", to_json(run.entry.direction)}};
  summary["commands"] = result.commands_run;
  summary["pushed_mm"] = commanded;
  summary["reached_depth_mm"] = wire.insertion_depth_mm;
  summary["tip_mm"] = to_json(wire.joint_positions_mm.back());
  if (centerline) {
    const auto tip = nearest_point(*centerline, wire.joint_positions_mm.back());
    summary["tip_nearest_branch"] = tip.branch;
    if (tip.branch >= 0 && !centerline->branches[tip.branch].name.empty())
      summary["tip_nearest_branch_name"] = centerline->branches[tip.branch].name;
    summary["tip_distance_to_centerline_mm"] = tip.distance_mm;
  }
  summary["verdict"] = result.blocked ? "blocked" : "ok";
  summary["first_block"] = verdict_json(result.first_block);
  summary["energy_nmm"] = {{"initial", result.log.empty() ? 0.0 : result.log.front().energy_nmm},
                           {"final", navigation::bending_energy(wire)}};
  summary["max_bend_deg"] = navigation::max_free_joint_deviation(wire) * 180 / std::numbers::pi;
  summary["counts"] = {{"substeps", substeps},
                       {"collisions", collisions},
                       {"cancellations", cancellations},
                       {"ap_events", ap_events},
                       {"exact_collisions_after", navigator->colliding_segments(wire).size()}};
  summary["navigation_s"] = nav_seconds;
  if (substeps > 0) summary["ms_per_substep"] = 1000.0 * nav_seconds / substeps;

  if (run.render) {
    progress.begin("render navigation");
    try {
      render::Scene scene;
      scene.meshes.push_back({vessel.wall, {0.85, 0.25, 0.25}, 0.3});
      if (centerline) scene.centerlines.push_back({*centerline, {0.2, 0.4, 0.9}, 1.5});
      render::SceneWire w;
      w.joints_mm = wire.joint_positions_mm;
      w.radius_mm = std::max(run.wire.radius_mm, 0.3);
      const auto energies = navigation::joint_energies(wire);
      std::vector<double> per_segment(energies.begin(), energies.end());
      double hi = 0;
      for (double e : per_segment) hi = std::max(hi, e);
      w.segment_colours = render::heat_colours(per_segment, 0.0, hi > 0 ? hi : 1.0);
      scene.wires.push_back(std::move(w));
      render::RenderOptions ro;
      ro.width_px = ro.height_px = 600;
      ro.views = {render::front_view(), render::side_view()};
      ro.views[0].caption = run.label.empty() ? "anterior" : run.label;
      ro.views[1].caption = "left lateral";
      ro.columns = 2;
      render::render_scene_png(out.file("render.png"), scene, ro);
      summary["render"] = "render.png";
      progress.end();
    } catch (const render::GlUnavailableError& e) {
      summary["render"] = std::string("skipped: ") + e.what();
      progress.end("skipped");
    }
  }
  summary["timings_s"] = progress.timings();
  write_json(out.file("summary.json"), summary);
  return outcome;
}

namespace {

struct NavigateCli {
  CaseCli vessel;
  EntryCli entry;
  std::string wire_file;
  double segment_length_mm = 0, radius_mm = 0, theta_max_deg = 0;
  int segments = 0;
  double push_mm = 0;
  std::string script;
  std::string collision = "cpu";
  int target_branch = -1;
  std::string frame = "lps";
  std::string out;
  bool no_render = false, log_substeps = false, stop_when_blocked = false;
};

}  // namespace

void add_navigate_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<NavigateCli>();
  auto* cmd = app.add_subcommand(
      "navigate",
      "Push, pull and twist a guidewire through a vessel: multibody wire, collision detection (EGL orthographic "
      "camera or exact CPU), sphere-search cancellation, angular propagation; a clear verdict when it cannot go on");
  add_case_options(cmd, cli->vessel);
  add_entry_options(cmd, cli->entry);
  cmd->add_option("--wire", cli->wire_file, "Wire description JSON (segment_length_mm, radius_mm, theta_max_deg, ...)")
      ->group("Wire");
  cmd->add_option("--segment-length", cli->segment_length_mm, "Override: segment length l (mm)")->group("Wire");
  cmd->add_option("--radius", cli->radius_mm, "Override: wire radius r (mm)")->group("Wire");
  cmd->add_option("--theta-max", cli->theta_max_deg, "Override: joint limit θmax (degrees)")->group("Wire");
  cmd->add_option("--segments", cli->segments, "Override: number of segments N")->group("Wire");
  cmd->add_option("--push", cli->push_mm, "Push this far (mm)")->group("Motion");
  cmd->add_option("--script", cli->script, "Command script: text (push 10 / twist 30deg / pull 5) or JSON")
      ->group("Motion");
  cmd->add_option("--target-branch", cli->target_branch, "Steer toward this centerline branch")->group("Motion");
  cmd->add_option("--collision", cli->collision, "Collision detection backend: gl or cpu")
      ->check(CLI::IsMember({"gl", "cpu"}))
      ->capture_default_str();
  cmd->add_flag("--log-substeps", cli->log_substeps, "One log record per sub-step");
  cmd->add_flag("--stop-when-blocked", cli->stop_when_blocked, "Stop the script at the first blocked command");
  cmd->add_option("--frame", cli->frame, "Frame of wire.vtp: lps or ras")->capture_default_str();
  cmd->add_flag("--no-render", cli->no_render, "Do not write render.png");
  cmd->add_option("--out", cli->out, "Output folder")->required();
  cmd->callback([&slot, cli] {
    slot.run = [&slot, cli] {
      auto& progress = slot.progress;
      progress.begin("load case");
      const VesselCase vessel = load_case(cli->vessel);
      progress.end(std::to_string(vessel.wall.faces.size()) + " triangles");
      NavigateRun run;
      run.wire = cli->wire_file.empty() ? navigation::WireProperties{} : navigation::read_wire_properties(cli->wire_file);
      if (cli->segment_length_mm > 0) run.wire.segment_length_mm = cli->segment_length_mm;
      if (cli->radius_mm > 0) run.wire.radius_mm = cli->radius_mm;
      if (cli->theta_max_deg > 0) run.wire.theta_max_rad = cli->theta_max_deg * std::numbers::pi / 180.0;
      if (cli->segments > 0) run.wire.segment_count = cli->segments;
      navigation::validate(run.wire);
      run.entry = resolve_entry(cli->entry, vessel);
      if (!cli->script.empty()) {
        run.commands = navigation::read_commands(cli->script);
      } else if (cli->push_mm > 0) {
        run.commands = {{navigation::WireCommand::Kind::Push, cli->push_mm}};
      } else {
        throw InvalidInputError("--push", "give --push LENGTH or --script FILE");
      }
      run.navigation.backend = cli->collision == "gl" ? navigation::CollisionBackend::Gl : navigation::CollisionBackend::Cpu;
      run.navigation.target_branch = cli->target_branch;
      run.script.log_substeps = cli->log_substeps;
      run.script.stop_when_blocked = cli->stop_when_blocked;
      run.output_frame = geometry::parse_frame(cli->frame, "--frame");
      run.render = !cli->no_render;
      StagedOutput staged(cli->out);
      const auto outcome = run_navigation(vessel, run, staged, progress);
      staged.commit();
      const auto& s = outcome.summary;
      std::printf("navigate: reached %.1f of %.1f mm pushed, verdict %s%s -> %s\n", s["reached_depth_mm"].get<double>(),
                  s["pushed_mm"].get<double>(), s["verdict"].get<std::string>().c_str(),
                  outcome.result.blocked ? (": " + outcome.result.first_block.message).c_str() : "", cli->out.c_str());
      return 0;
    };
  });
}

}  // namespace gwsim::app
