// The paper's experiments (section 2): see reproduce.h.

#include "reproduce.h"

#include "pipeline.h"

#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/geometry/centerline_extraction.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/surface.h>
#include <gwsim/navigation/collision.h>
#include <gwsim/navigation/navigate.h>
#include <gwsim/navigation/wire.h>
#include <gwsim/relax/relax.h>
#include <gwsim/render/gl_context.h>
#include <gwsim/render/render.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/segmentation/segment.h>
#include <gwsim/selection/route.h>
#include <gwsim/selection/trial.h>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <queue>
#include <sstream>

namespace gwsim::app {

namespace fs = std::filesystem;
using nlohmann::ordered_json;
using Clock = std::chrono::steady_clock;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

// ---------------------------------------------------------------------------------------------
// Cases

/// A vessel prepared for the experiments: wall, lumen, centerline, where the wire enters and
/// the route it is pushed along (centerline branches from the entry end to the target end).
struct PreparedCase {
  std::string name;
  std::string title;
  std::string table;   // "Table 2" / "Table 3"
  std::string figure;  // "fig9" / "fig10"
  VesselCase vessel;
  int entry_node = -1;
  selection::Route route;  // from the entry end to the farthest end (selection::plan_route)
  ordered_json info = ordered_json::object();
};

const Centerline& centerline_of(const PreparedCase& c) { return *c.vessel.centerline; }

/// Order-dependent sums of the coordinates: equal inputs give equal sums (run-to-run checks).
double checksum(const std::vector<Eigen::Vector3d>& points) {
  double s = 0;
  for (std::size_t i = 0; i < points.size(); ++i) s += static_cast<double>(i % 97 + 1) * points[i].dot(Eigen::Vector3d(1, 3, 7));
  return s;
}

ordered_json counts_json(const TriangleMesh& wall, const Centerline& cl) {
  std::vector<Eigen::Vector3d> nodes;
  for (const auto& n : cl.nodes) nodes.push_back(n.position_mm);
  return {{"triangles", wall.faces.size()},
          {"surface_checksum", checksum(wall.vertices)},
          {"centerline_checksum", checksum(nodes)},
          {"vertices", wall.vertices.size()},
          {"centerline", centerline_summary(cl)}};
}

PreparedCase prepare_generated(const ReproduceOptions& options, Progress& progress) {
  PreparedCase c;
  c.name = "generated";
  c.title = "generated paper phantom (Fig. 8 style: curved trunk, stenosis, bifurcation), CT -> pipeline";
  c.table = "Table 2";
  c.figure = "fig9";
  (void)options;
  progress.begin("generated: phantom + pipeline");
  const segmentation::Phantom phantom = segmentation::make_paper_phantom(0.5);
  // The paper segments the vessel from CT; so do we (the truth mask only scores it).
  auto seg = segmentation::segment_lumen(phantom.ct);
  c.vessel.lumen = std::move(seg.mask);
  const double segmentation_dice = dice(c.vessel.lumen, phantom.truth);
  geometry::SurfaceOptions so;
  so.target_edge_mm = geometry::edge_for_spacing_mm(c.vessel.lumen.spacing_mm);
  c.vessel.wall = geometry::surface_from_mask(c.vessel.lumen, so);
  c.vessel.centerline = geometry::centerline_from_surface(c.vessel.wall);
  c.vessel.description = "generated paper phantom";
  c.entry_node = selection::nearest_end_node(*c.vessel.centerline, phantom.model.branches.front().axis_mm.front());
  c.info = counts_json(c.vessel.wall, *c.vessel.centerline);
  c.info["source"] = "segmentation::make_paper_phantom(0.5 mm) -> segment_lumen -> surface_from_mask -> "
                     "centerline_from_surface";
  c.info["dice_vs_truth"] = segmentation_dice;
  c.info["entry"] = "end of the trunk (nearest the analytic trunk start)";
  progress.end(std::to_string(c.vessel.wall.faces.size()) + " triangles");
  return c;
}

/// Lumen mask of an open tube network: the union of the centerline's inscribed spheres, swept
/// along its branches (robust where the surface has holes; slightly inside the true lumen).
Mask mask_from_centerline(const Centerline& cl, double spacing_mm) {
  segmentation::TubeModel model;
  for (const auto& b : cl.branches) {
    segmentation::TubeBranch tb;
    for (int n : b.nodes) {
      tb.axis_mm.push_back(cl.nodes[n].position_mm);
      tb.radius_mm.push_back(std::max(cl.nodes[n].radius_mm, 0.25));
    }
    model.branches.push_back(std::move(tb));
  }
  const Volume<float> grid = segmentation::grid_for(model, spacing_mm);
  return segmentation::rasterize(model, grid);
}

PreparedCase prepare_beamadapter(const fs::path& data, Progress& progress) {
  PreparedCase c;
  c.name = "beamadapter";
  c.title = "BeamAdapter tube-maze phantom (phantom.obj, open ends)";
  c.table = "Table 2";
  c.figure = "fig9";
  progress.begin("beamadapter: mesh + centerline + mask");
  c.vessel.wall = geometry::read_mesh(data);
  c.vessel.centerline = geometry::centerline_from_surface(c.vessel.wall);
  if (c.vessel.centerline->branches.empty()) throw InvalidInputError(data.string(), "no centerline could be extracted");
  c.vessel.lumen = mask_from_centerline(*c.vessel.centerline, 0.5);
  c.vessel.description = data.string();
  c.entry_node = selection::widest_end_node(*c.vessel.centerline);
  c.info = counts_json(c.vessel.wall, *c.vessel.centerline);
  c.info["source"] = data.string();
  c.info["lumen_mask"] = "union of the extracted centerline's inscribed spheres, 0.5 mm voxels";
  c.info["lumen_voxels"] = count_inside(c.vessel.lumen);
  c.info["entry"] = "end node of the widest branch";
  progress.end(std::to_string(c.vessel.wall.faces.size()) + " triangles");
  return c;
}

PreparedCase prepare_vmtk(const fs::path& dir, Progress& progress) {
  PreparedCase c;
  c.name = "vmtk";
  c.title = "patient abdominal aorta (vmtk-aorta: MRA level set, closed surface, VMTK centerline)";
  c.table = "Table 3";
  c.figure = "fig10";
  progress.begin("vmtk: surface + level set + centerline");
  geometry::MeshReadOptions mro;
  mro.file_frame = geometry::Frame::RAS;
  c.vessel.wall = geometry::read_mesh(dir / "aorta-surface.stl", mro);
  segmentation::LabelMaskOptions rule;
  rule.rule = segmentation::LabelMaskOptions::Rule::NegativeInside;
  c.vessel.lumen = segmentation::mask_from_labels(segmentation::read_volume(dir / "aorta-final-levelset.mha"), rule);
  geometry::CenterlineReadOptions cro;
  cro.file_frame = geometry::Frame::RAS;
  Centerline reference = geometry::read_centerline(dir / "aorta-centerline.vtp", cro);
  std::string centerline_source = "aorta-centerline.vtp (VMTK)";
  bool radii_ok = !reference.nodes.empty();
  for (const auto& n : reference.nodes) radii_ok = radii_ok && n.radius_mm > 0;
  if (reference.end_nodes().size() < 2 || !radii_ok) {
    reference = geometry::centerline_from_surface(c.vessel.wall);
    centerline_source = "centerline_from_surface (the VMTK file had no usable graph)";
  }
  c.vessel.centerline = std::move(reference);
  c.vessel.description = (dir / "aorta-surface.stl").string();
  // The aortic inlet: the free end of the widest branch (the aorta; this data set's long axis is not
  // the patient's z, so "most superior" would pick an iliac end).
  const Centerline& cl = *c.vessel.centerline;
  c.entry_node = selection::widest_end_node(cl);
  c.info = counts_json(c.vessel.wall, cl);
  c.info["source"] = dir.string();
  c.info["centerline_source"] = centerline_source;
  c.info["lumen_voxels"] = count_inside(c.vessel.lumen);
  c.info["entry"] = "aortic inlet (free end of the widest branch)";
  progress.end(std::to_string(c.vessel.wall.faces.size()) + " triangles");
  return c;
}

// ---------------------------------------------------------------------------------------------
// One configuration: insert, relax, measure.

using Tally = selection::NavigationTally;

struct ConfigResult {
  double theta_max_deg = 0, segment_length_mm = 0;
  navigation::Guidewire before, after;
  double pushed_goal_mm = 0;
  bool blocked = false;
  std::string block_message;
  bool reached_target_branch = false;
  int forks_passed = 0;
  std::vector<double> twists_deg;
  Tally kept, all;
  relax::RelaxResult relaxed;
  int collision_queries = 0;
  double collision_seconds = 0;
  double start_wall_violation_mm = 0;  // of the navigator's wire, as the relaxation measures it
  double fine_wall_violation_mm = 0;   // of the relaxed wire, sampled every micrometre (below)
};

ConfigResult run_config(const PreparedCase& c, const navigation::NavigationOptions& nav_options,
                        const relax::WallDistance& wall, double theta_deg, double l_mm, const ReproduceOptions& options) {
  ConfigResult r;
  r.theta_max_deg = theta_deg;
  r.segment_length_mm = l_mm;
  const Centerline& cl = centerline_of(c);
  navigation::WireProperties props;
  props.segment_length_mm = l_mm;
  props.radius_mm = options.wire_radius_mm;
  props.theta_max_rad = theta_deg * kDeg;
  props.segment_count = options.segments;
  // An angled tip, as in selective catheterisation (and the demo): 45 degrees over 3 joints.
  props.tip.shape = navigation::TipShape::Angled;
  props.tip.angle_rad = 45.0 * kDeg;
  props.tip.segments = 3;
  navigation::validate(props);

  // Push to each fork of the route, twist the tip toward the next branch (nearby twists when
  // that does not lead in), push on: selection::run_trial, twisting 3 mm before each fork.
  selection::TrialOptions trial_options;
  trial_options.twist_before_fork_mm = {3.0};
  trial_options.navigation = nav_options;
  trial_options.relax = false;  // relaxed below, timed on its own
  const selection::VesselRef vessel{&c.vessel.wall, &c.vessel.lumen, &cl};
  const selection::TrialResult trial = selection::run_trial(vessel, c.route, entry_at_end(cl, c.entry_node), props, wall, trial_options);
  r.pushed_goal_mm = trial.goal_depth_mm;
  r.blocked = trial.blocked;
  r.block_message = trial.verdict.message;
  r.forks_passed = trial.forks_passed;
  for (double a : trial.twists_rad) r.twists_deg.push_back(a / kDeg);
  r.kept = trial.kept;
  r.all = trial.all;
  const navigation::Guidewire& wire = trial.before;
  r.before = wire;
  r.reached_target_branch = nearest_point(cl, wire.joint_positions_mm.back()).branch == c.route.branches.back();

  // Timed on a fresh navigator (a reused one carries state from the previous wire).
  navigation::Navigator nav(c.vessel.wall, c.vessel.lumen, &cl, nav_options);
  // Collision-detection cost: the exact test of every segment past P0, repeated.
  const int reps = options.quick ? 5 : 50;
  const int first_seg = navigation::first_inside_segment(wire);
  int hits = 0;
  const auto t0 = Clock::now();
  for (int rep = 0; rep < reps; ++rep)
    for (int s = first_seg; s < wire.segment_count(); ++s) hits += nav.segment_collides(wire, s) ? 1 : 0;
  r.collision_seconds = seconds_since(t0);
  r.collision_queries = reps * std::max(0, wire.segment_count() - first_seg);
  (void)hits;

  r.start_wall_violation_mm = relax::max_wall_violation_mm(wire, wall);
  r.relaxed = relax::relax(wire, wall);
  r.after = r.relaxed.wire;
  r.fine_wall_violation_mm = relax::fine_wall_violation_mm(r.after, wall);  // every micrometre
  return r;
}

// ---------------------------------------------------------------------------------------------
// Figures

std::string config_caption(double theta_deg, double l_mm, const char* when) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "theta_max=%g deg, l=%g mm, %s", theta_deg, l_mm, when);
  return buf;
}

/// One PNG: rows theta_max, columns (l, before) (l, after); the wire coloured by joint energy on
/// one scale for the whole figure. Returns the file name, or why it was skipped.
std::string write_figure(const PreparedCase& c, const std::vector<ConfigResult>& results,
                         const ReproduceOptions& options, StagedOutput& out) {
  const int cell = options.quick ? 260 : 420;
  const int rows = static_cast<int>(options.theta_max_deg.size());
  const int cols = 2 * static_cast<int>(options.segment_length_mm.size());
  render::Image grid;
  grid.width = cols * cell;
  grid.height = rows * cell;
  grid.rgb.assign(static_cast<std::size_t>(grid.width) * grid.height * 3, 255);
  double hi = 0;
  for (const auto& r : results)
    for (double e : navigation::joint_energies(r.before)) hi = std::max(hi, e);
  if (!(hi > 0)) hi = 1.0;
  // The wall near the wires only (a large network would leave the wire a few pixels long); the
  // same crop for every cell, so the cells compare.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi_box = -lo;
  for (const auto& r : results)
    for (const auto* w : {&r.before, &r.after})
      for (int i = navigation::first_inside_segment(*w); i <= w->segment_count(); ++i) {
        lo = lo.cwiseMin(w->joint_positions_mm[i]);
        hi_box = hi_box.cwiseMax(w->joint_positions_mm[i]);
      }
  lo.array() -= 12.0;
  hi_box.array() += 12.0;
  TriangleMesh near_wall;
  std::vector<std::int32_t> remap(c.vessel.wall.vertices.size(), -1);
  for (const auto& f : c.vessel.wall.faces) {
    bool in = false;
    for (int k = 0; k < 3 && !in; ++k) {
      const Eigen::Vector3d& v = c.vessel.wall.vertices[f[k]];
      in = (v.array() >= lo.array()).all() && (v.array() <= hi_box.array()).all();
    }
    if (!in) continue;
    std::array<std::int32_t, 3> g{};
    for (int k = 0; k < 3; ++k) {
      if (remap[f[k]] < 0) {
        remap[f[k]] = static_cast<std::int32_t>(near_wall.vertices.size());
        near_wall.vertices.push_back(c.vessel.wall.vertices[f[k]]);
      }
      g[k] = remap[f[k]];
    }
    near_wall.faces.push_back(g);
  }
  if (near_wall.faces.empty()) near_wall = c.vessel.wall;
  const render::View base = fitted_view(c.vessel.wall);
  for (std::size_t i = 0; i < results.size(); ++i) {
    const auto& r = results[i];
    const int row = static_cast<int>(i / options.segment_length_mm.size());
    const int lcol = static_cast<int>(i % options.segment_length_mm.size());
    for (int phase = 0; phase < 2; ++phase) {
      const navigation::Guidewire& w = phase == 0 ? r.before : r.after;
      render::Scene scene;
      scene.meshes.push_back({near_wall, {0.85, 0.25, 0.25}, 0.25});
      // Only the wire past the insertion point: the rest is in the sheath, outside the vessel.
      render::SceneWire sw;
      const int first = std::min(navigation::first_inside_segment(w), w.segment_count() - 1);
      sw.joints_mm.assign(w.joint_positions_mm.begin() + first, w.joint_positions_mm.end());
      if (navigation::joint_arclength_mm(w, first) < 0) sw.joints_mm.front() = w.insertion_point_mm;
      sw.radius_mm = std::max(w.properties.radius_mm, 0.6);  // thicker than life, to be seen at figure scale
      const auto energies = navigation::joint_energies(w);
      sw.segment_colours = render::heat_colours(std::vector<double>(energies.begin() + first, energies.end()), 0.0, hi);
      scene.wires.push_back(std::move(sw));
      render::RenderOptions ro;
      ro.width_px = ro.height_px = cell;
      render::View v = base;
      v.caption = config_caption(r.theta_max_deg, r.segment_length_mm, phase == 0 ? "before" : "after");
      ro.views = {v};
      ro.caption_scale = options.quick ? 0.4 : 0.55;
      ro.supersample = options.quick ? 1 : 2;
      const render::Image img = render::render_scene(scene, ro);
      const int x0 = (2 * lcol + phase) * cell, y0 = row * cell;
      for (int y = 0; y < img.height && y < cell; ++y)
        std::copy_n(img.rgb.begin() + static_cast<std::ptrdiff_t>(y) * img.width * 3, std::min(img.width, cell) * 3,
                    grid.rgb.begin() + (static_cast<std::ptrdiff_t>(y0 + y) * grid.width + x0) * 3);
    }
  }
  const std::string name = c.figure + "-" + c.name + ".png";
  render::write_png(out.file(name), grid);
  return name;
}

// ---------------------------------------------------------------------------------------------
// Tables and JSON

ordered_json config_json(const ConfigResult& r) {
  ordered_json j;
  j["theta_max_deg"] = r.theta_max_deg;
  j["segment_length_mm"] = r.segment_length_mm;
  j["segments"] = r.before.segment_count();
  j["push_goal_mm"] = r.pushed_goal_mm;
  j["reached_depth_mm"] = r.before.insertion_depth_mm;
  j["verdict"] = r.blocked ? "blocked" : "ok";
  if (r.blocked) j["block_message"] = r.block_message;
  j["forks_passed"] = r.forks_passed;
  j["reached_target_branch"] = r.reached_target_branch;
  j["twists_deg"] = r.twists_deg;
  const auto& x = r.relaxed;
  j["energy_before_nmm"] = x.energy_before_nmm;
  j["energy_after_nmm"] = x.energy_after_nmm;
  j["bending_energy_before_nmm"] = x.bending_energy_before_nmm;
  j["bending_energy_after_nmm"] = x.bending_energy_after_nmm;
  j["energy_reduction_pct"] =
      x.energy_before_nmm > 1e-12 ? 100.0 * (x.energy_before_nmm - x.energy_after_nmm) / x.energy_before_nmm : 0.0;
  j["max_bend_before_deg"] = navigation::max_free_joint_deviation(r.before) / kDeg;
  j["max_bend_after_deg"] = navigation::max_free_joint_deviation(r.after) / kDeg;
  double shift = 0;
  for (std::size_t i = 0; i < r.before.joint_positions_mm.size(); ++i)
    shift = std::max(shift, (r.before.joint_positions_mm[i] - r.after.joint_positions_mm[i]).norm());
  j["max_joint_shift_mm"] = shift;
  j["tip_before_mm"] = to_json(r.before.joint_positions_mm.back());
  j["tip_after_mm"] = to_json(r.after.joint_positions_mm.back());
  j["relax"] = {{"status", relax::to_string(x.status)},
                {"iterations", x.iterations},
                {"factorizations", x.factorizations},
                {"active_constraints", x.active_constraints},
                {"time_ms", x.time_ms},
                {"max_wall_violation_mm", x.max_wall_violation_mm},
                {"max_angle_violation_rad", x.max_angle_violation_rad},
                {"max_length_error", x.max_length_error},
                {"start_feasible", x.start_feasible},
                {"start_wall_violation_mm", r.start_wall_violation_mm},
                {"fine_wall_violation_mm", r.fine_wall_violation_mm}};
  j["navigation"] = {{"substeps", r.kept.substeps},
                     {"collisions", r.kept.collisions},
                     {"cancellations", r.kept.cancellations},
                     {"ap_events", r.kept.ap_events},
                     {"seconds", r.kept.seconds},
                     {"seconds_including_discarded_twists", r.all.seconds},
                     {"cancellations_including_discarded_twists", r.all.cancellations}};
  return j;
}

std::string csv_header() {
  return "case,theta_max_deg,segment_length_mm,segments,reached_depth_mm,verdict,reached_target_branch,"
         "energy_before_nmm,energy_after_nmm,energy_reduction_pct,bending_energy_before_nmm,bending_energy_after_nmm,"
         "relax_status,relax_iterations,relax_ms,max_joint_shift_mm\n";
}

std::string csv_row(const std::string& case_name, const ordered_json& j) {
  std::ostringstream os;
  os.precision(9);
  os << case_name << ',' << j["theta_max_deg"].get<double>() << ',' << j["segment_length_mm"].get<double>() << ','
     << j["segments"].get<int>() << ',' << j["reached_depth_mm"].get<double>() << ',' << j["verdict"].get<std::string>()
     << ',' << (j["reached_target_branch"].get<bool>() ? 1 : 0) << ',' << j["energy_before_nmm"].get<double>() << ','
     << j["energy_after_nmm"].get<double>() << ',' << j["energy_reduction_pct"].get<double>() << ','
     << j["bending_energy_before_nmm"].get<double>() << ',' << j["bending_energy_after_nmm"].get<double>() << ','
     << j["relax"]["status"].get<std::string>() << ',' << j["relax"]["iterations"].get<int>() << ','
     << j["relax"]["time_ms"].get<double>() << ',' << j["max_joint_shift_mm"].get<double>() << '\n';
  return os.str();
}

std::string markdown_table(const std::string& caption, const ordered_json& case_json) {
  std::ostringstream os;
  os << "### " << caption << "\n\n";
  os << case_json["title"].get<std::string>() << " — " << case_json["info"]["triangles"].get<std::size_t>()
     << " triangles; wire of " << case_json["configs"][0]["segments"].get<int>()
     << " segments, r = " << case_json["wire_radius_mm"].get<double>()
     << " mm, angled tip 45° over 3 joints. Energy = bending + home-spring energy (N·mm), the relaxation "
        "objective; bending alone in the last columns.\n\n";
  os << "| θmax | l (mm) | depth (mm) | verdict | E before | E after | ΔE | E_bend before | E_bend after | relaxation |\n";
  os << "|---:|---:|---:|:---|---:|---:|---:|---:|---:|:---|\n";
  for (const auto& j : case_json["configs"]) {
    os << "| " << j["theta_max_deg"].get<double>() << "° | " << j["segment_length_mm"].get<double>() << " | "
       << fmt("%.1f", j["reached_depth_mm"].get<double>()) << " | " << j["verdict"].get<std::string>()
       << (j["reached_target_branch"].get<bool>() ? ", in target branch" : "") << " | "
       << fmt("%.4g", j["energy_before_nmm"].get<double>()) << " | " << fmt("%.4g", j["energy_after_nmm"].get<double>())
       << " | " << fmt("%+.1f%%", -j["energy_reduction_pct"].get<double>()) << " | "
       << fmt("%.4g", j["bending_energy_before_nmm"].get<double>()) << " | "
       << fmt("%.4g", j["bending_energy_after_nmm"].get<double>()) << " | " << j["relax"]["status"].get<std::string>()
       << ", " << j["relax"]["iterations"].get<int>() << " it, " << fmt("%.0f ms", j["relax"]["time_ms"].get<double>())
       << " |\n";
  }
  os << '\n';
  return os.str();
}

void write_text(const fs::path& path, const std::string& text) {
  write_file_atomically(path, [&](std::ostream& os) { os << text; });
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      return colon == std::string::npos ? line : line.substr(colon + 2);
    }
  return "unknown";
}

/// The GL detector (the paper's orthographic-camera method) on the wall, timed on segments.
ordered_json time_gl_detector(const TriangleMesh& wall, const std::vector<navigation::SegmentVolume>& segments,
                              bool quick) {
  ordered_json j;
  try {
    auto detector = navigation::make_collision_detector(navigation::CollisionBackend::Gl, wall);
    const std::size_t n = std::min<std::size_t>(segments.size(), quick ? 60 : 400);
    int hits = 0;
    auto t0 = Clock::now();
    for (std::size_t i = 0; i < n; ++i) hits += detector->collides(segments[i]) ? 1 : 0;
    const double single = seconds_since(t0);
    std::vector<std::uint8_t> out;
    t0 = Clock::now();
    detector->collides(std::span<const navigation::SegmentVolume>(segments), out);
    const double batch = seconds_since(t0);
    j["available"] = true;
    j["single_queries"] = n;
    j["ms_per_query_single"] = n ? 1000.0 * single / static_cast<double>(n) : 0.0;
    j["batch_queries"] = segments.size();
    j["ms_per_query_batched"] = segments.empty() ? 0.0 : 1000.0 * batch / static_cast<double>(segments.size());
    (void)hits;
  } catch (const navigation::GlUnavailableError& e) {
    j["available"] = false;
    j["reason"] = e.what();
  }
  return j;
}

fs::path find_shared_upwards(fs::path start) {
  std::error_code ec;
  for (fs::path p = start; !p.empty(); p = p.parent_path()) {
    for (const fs::path& candidate : {p / "shared" / "data", p.parent_path() / "shared" / "data"})
      if (fs::is_directory(candidate, ec)) return candidate;
    if (p == p.parent_path()) break;
  }
  return {};
}

}  // namespace

/// A camera looking along the thinnest axis of the wall's bounding box, the widest axis across.
render::View fitted_view(const TriangleMesh& wall) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto& v : wall.vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  const Eigen::Vector3d ext = hi - lo;
  int axes[3] = {0, 1, 2};
  std::sort(axes, axes + 3, [&](int a, int b) { return ext[a] < ext[b]; });
  render::View v;
  v.direction = Eigen::Vector3d::Unit(axes[0]);
  v.up = Eigen::Vector3d::Unit(axes[1]);
  if (axes[1] == 2 || axes[2] == 2) v.up = Eigen::Vector3d::UnitZ();  // superior up when it is not the depth
  if (std::abs(v.up.dot(v.direction)) > 0.9) v.up = Eigen::Vector3d::Unit(axes[1]);
  return v;
}

fs::path default_shared_data_dir() {
  if (const char* env = std::getenv("GWSIM_SHARED_DATA"); env && *env) return env;
  std::error_code ec;
  if (auto p = find_shared_upwards(fs::current_path(ec)); !p.empty()) return p;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) return find_shared_upwards(exe.parent_path());
  return {};
}

void validate(const ReproduceOptions& o) {
  if (o.cases.empty()) throw InvalidInputError("--cases", "give at least one case (generated, beamadapter, vmtk)");
  for (const auto& name : o.cases)
    if (std::find(reproduce_case_names().begin(), reproduce_case_names().end(), name) == reproduce_case_names().end())
      throw InvalidInputError("--cases", "unknown case '" + name + "' (generated, beamadapter, vmtk)");
  if (o.theta_max_deg.empty()) throw InvalidInputError("--theta-max-deg", "give at least one value");
  for (double t : o.theta_max_deg)
    if (!(std::isfinite(t) && t > 0 && t < 90))
      throw InvalidInputError("--theta-max-deg", "each value must be within (0, 90) degrees, got " + fmt("%g", t));
  if (o.segment_length_mm.empty()) throw InvalidInputError("--segment-length-mm", "give at least one value");
  for (double l : o.segment_length_mm)
    if (!(std::isfinite(l) && l >= 0.2 && l <= 20))
      throw InvalidInputError("--segment-length-mm", "each value must be within 0.2..20 mm, got " + fmt("%g", l));
  if (o.theta_max_deg.size() * o.segment_length_mm.size() > 100)
    throw InvalidInputError("--theta-max-deg", "at most 100 configurations (theta_max x segment length)");
  if (!(o.segments >= 4 && o.segments <= 2000))
    throw InvalidInputError("--segments", "must be within 4..2000, got " + std::to_string(o.segments));
  if (!(o.wire_radius_mm > 0 && o.wire_radius_mm < 5))
    throw InvalidInputError("--wire-radius-mm", "must be within (0, 5) mm");
}

ordered_json run_reproduce(const ReproduceOptions& options, StagedOutput& out, Progress& progress) {
  validate(options);
  ordered_json summary;
  summary["gwsim"] = "reproduce";
  summary["paper"] = "Zhou, Haigron, Guilloux, Lucas 2010, section 2 (Tables 2-3, Figs. 9-10, timings)";
  summary["options"] = {{"cases", options.cases},
                        {"theta_max_deg", options.theta_max_deg},
                        {"segment_length_mm", options.segment_length_mm},
                        {"segments", options.segments},
                        {"wire_radius_mm", options.wire_radius_mm},
                        {"quick", options.quick},
                        {"data_dir", options.data_dir.string()}};
  summary["machine"] = {{"cpu", cpu_model()}, {"hardware_threads", ::sysconf(_SC_NPROCESSORS_ONLN)}};
  ordered_json cases = ordered_json::array();
  ordered_json skipped = ordered_json::array();
  ordered_json timing_cases = ordered_json::array();
  std::string table2_csv = csv_header(), table3_csv = csv_header(), runs_csv = csv_header();
  std::string table2_md, table3_md;
  ordered_json wires = ordered_json::object();
  ordered_json figures = ordered_json::object();
  bool all_le = true, strict_where_bent = true, all_differ = true;

  for (const auto& name : options.cases) {
    std::optional<PreparedCase> prepared;
    if (name == "generated") {
      prepared = prepare_generated(options, progress);
    } else {
      const fs::path file = name == "beamadapter" ? options.data_dir / "beamadapter" / "phantom.obj"
                                                  : options.data_dir / "vmtk-aorta" / "aorta-surface.stl";
      std::error_code ec;
      const bool present =
          !options.data_dir.empty() && fs::exists(file, ec) &&
          (name != "vmtk" || (fs::exists(options.data_dir / "vmtk-aorta" / "aorta-final-levelset.mha", ec) &&
                              fs::exists(options.data_dir / "vmtk-aorta" / "aorta-centerline.vtp", ec)));
      if (!present) {
        const std::string why = "case '" + name + "' skipped: data absent (" +
                                (options.data_dir.empty() ? std::string("no shared data folder; give --data")
                                                          : file.string() + " not found") +
                                ")";
        progress.note(why);
        skipped.push_back({{"case", name}, {"reason", why}});
        continue;
      }
      prepared = name == "beamadapter" ? prepare_beamadapter(file, progress)
                                       : prepare_vmtk(options.data_dir / "vmtk-aorta", progress);
    }
    PreparedCase& c = *prepared;
    const Centerline& cl = centerline_of(c);
    // To the end node farthest along the graph: the longest path a wire pushed from the entry
    // can follow, through the main vessel rather than a short side branch.
    try {
      c.route = selection::plan_route(cl, c.entry_node, selection::Target{});
    } catch (const InvalidInputError& e) {
      throw InvalidInputError(c.name, e.what());
    }
    ordered_json route = ordered_json::array();
    for (int b : c.route.branches) route.push_back(b);
    c.info["route"] = {{"entry_node", c.entry_node},
                       {"entry_mm", to_json(cl.nodes[c.entry_node].position_mm)},
                       {"target_node", c.route.target_node},
                       {"target_mm", to_json(cl.nodes[c.route.target_node].position_mm)},
                       {"branches", route},
                       {"length_mm", c.route.length_mm()},
                       {"forks_at_mm", c.route.fork_arclength_mm}};

    progress.begin(c.name + ": " + std::to_string(options.theta_max_deg.size() * options.segment_length_mm.size()) +
                   " insertions + relaxations");
    navigation::NavigationOptions nav_options;
    nav_options.target_branch = c.route.branches.back();
    const relax::MeshWallDistance wall(c.vessel.wall, relax::MeshSign::FaceNormals);
    std::vector<ConfigResult> results;
    for (double theta : options.theta_max_deg)
      for (double l : options.segment_length_mm) results.push_back(run_config(c, nav_options, wall, theta, l, options));
    progress.end();

    ordered_json case_json;
    case_json["case"] = c.name;
    case_json["title"] = c.title;
    case_json["table"] = c.table;
    case_json["wire_radius_mm"] = options.wire_radius_mm;
    case_json["info"] = c.info;
    ordered_json configs = ordered_json::array();
    ordered_json case_wires = ordered_json::array();
    Tally nav_all;
    int queries = 0;
    double query_seconds = 0, relax_ms_max = 0, relax_ms_sum = 0;
    std::vector<navigation::SegmentVolume> gl_segments;
    bool le = true, strict = true;
    int stationary = 0;
    for (const auto& r : results) {
      ordered_json j = config_json(r);
      const double eb = r.relaxed.energy_before_nmm, ea = r.relaxed.energy_after_nmm;
      le = le && ea <= eb + 1e-12 * std::max(1.0, eb);
      // A start the relaxation finds already stationary (converged without a step: a blocked wire
      // jammed against the wall, or bent only where it is held) has nothing to lower; counted apart.
      const bool at_rest = r.relaxed.status == relax::RelaxStatus::Converged && r.relaxed.iterations == 0;
      if (eb > 1e-9 && at_rest) ++stationary;
      else if (eb > 1e-9) strict = strict && ea < eb;
      configs.push_back(j);
      const std::string row = csv_row(c.name, j);
      (c.table == "Table 3" ? table3_csv : table2_csv) += row;
      runs_csv += row;
      ordered_json before = ordered_json::array(), after = ordered_json::array();
      for (const auto& p : r.before.joint_positions_mm) before.push_back(to_json(p));
      for (const auto& p : r.after.joint_positions_mm) after.push_back(to_json(p));
      case_wires.push_back({{"theta_max_deg", r.theta_max_deg},
                            {"segment_length_mm", r.segment_length_mm},
                            {"insertion_point_mm", to_json(r.before.insertion_point_mm)},
                            {"joints_before_mm", before},
                            {"joints_after_mm", after}});
      nav_all.add(r.all);
      queries += r.collision_queries;
      query_seconds += r.collision_seconds;
      relax_ms_max = std::max(relax_ms_max, r.relaxed.time_ms);
      relax_ms_sum += r.relaxed.time_ms;
      for (int s = navigation::first_inside_segment(r.before); s < r.before.segment_count(); ++s) {
        const auto& jp = r.before.joint_positions_mm;
        gl_segments.push_back({jp[s], jp[s + 1], r.before.properties.radius_mm});
      }
    }
    case_json["configs"] = configs;
    // Does the wire's behaviour depend on theta_max and l? Distinct energies and final shapes.
    double min_tip_gap = std::numeric_limits<double>::infinity(), max_tip_gap = 0;
    std::vector<double> energies;
    for (std::size_t a = 0; a < results.size(); ++a) {
      energies.push_back(results[a].relaxed.energy_before_nmm);
      for (std::size_t b = a + 1; b < results.size(); ++b) {
        const double gap = (results[a].after.joint_positions_mm.back() - results[b].after.joint_positions_mm.back()).norm();
        min_tip_gap = std::min(min_tip_gap, gap);
        max_tip_gap = std::max(max_tip_gap, gap);
      }
    }
    std::sort(energies.begin(), energies.end());
    int distinct = energies.empty() ? 0 : 1;
    for (std::size_t i = 1; i < energies.size(); ++i)
      if (energies[i] - energies[i - 1] > 1e-9 * std::max(1.0, energies[i])) ++distinct;
    const bool differ = results.size() < 2 || (distinct >= 2 && max_tip_gap > 1e-6);
    case_json["findings"] = {{"energy_after_le_before_everywhere", le},
                             {"energy_strictly_lower_where_bent", strict},
                             {"bent_but_already_stationary", stationary},
                             {"behaviour_depends_on_theta_max_and_l", differ},
                             {"distinct_energies_before", distinct},
                             {"relaxed_tip_gap_between_configs_mm", {{"min", results.size() > 1 ? min_tip_gap : 0.0},
                                                                      {"max", max_tip_gap}}}};
    all_le = all_le && le;
    strict_where_bent = strict_where_bent && strict;
    all_differ = all_differ && differ;

    ordered_json t;
    t["case"] = c.name;
    t["triangles"] = c.vessel.wall.faces.size();
    t["collision_query_cpu"] = {{"queries", queries},
                                {"ms_per_query", queries ? 1000.0 * query_seconds / queries : 0.0},
                                {"what", "Navigator::segment_collides: exact cylinder vs triangles through the BVH"}};
    progress.begin(c.name + ": GL detector timing");
    t["collision_query_gl"] = time_gl_detector(c.vessel.wall, gl_segments, options.quick);
    progress.end();
    t["cancellation"] = {
        {"cancellations", nav_all.cancellations},
        {"collisions_detected", nav_all.collisions},
        {"ap_events", nav_all.ap_events},
        {"substeps", nav_all.substeps},
        {"navigation_s", nav_all.seconds},
        {"ms_per_cancellation", nav_all.cancellations ? 1000.0 * nav_all.seconds / nav_all.cancellations : 0.0},
        {"what", "navigation wall time / cancellations (includes detection, kinematics, tip recovery: an upper bound)"}};
    t["relaxation"] = {{"runs", results.size()},
                       {"segments", options.segments},
                       {"ms_mean", results.empty() ? 0.0 : relax_ms_sum / static_cast<double>(results.size())},
                       {"ms_max", relax_ms_max}};
    timing_cases.push_back(t);

    if (options.render) {
      progress.begin(c.name + ": figure");
      try {
        figures[c.name] = write_figure(c, results, options, out);
        case_json["figure"] = figures[c.name];
        progress.end(figures[c.name].get<std::string>());
      } catch (const render::GlUnavailableError& e) {
        figures[c.name] = std::string("skipped: ") + e.what();
        progress.end("skipped");
      }
    }
    (c.table == "Table 3" ? table3_md : table2_md) += markdown_table(c.table + ": " + c.name, case_json);
    wires[c.name] = case_wires;
    cases.push_back(case_json);
  }

  if (cases.empty()) throw InvalidInputError("--cases", "no case could be run (all skipped: data absent)");

  auto table_md = [&](const std::string& title, const std::string& body, const std::string& which) {
    std::string s = "## " + title + "\n\n";
    if (body.empty()) {
      s += "No case of " + which + " was run";
      for (const auto& k : skipped) s += "; " + k["reason"].get<std::string>();
      s += ".\n";
    } else {
      s += body;
    }
    return s;
  };
  write_text(out.file("table2.csv"), table2_csv);
  write_text(out.file("table3.csv"), table3_csv);
  write_text(out.file("runs.csv"), runs_csv);
  write_text(out.file("table2.md"),
             table_md("Table 2: energy before and after relaxation, phantom datasets", table2_md, "Table 2"));
  write_text(out.file("table3.md"),
             table_md("Table 3: energy before and after relaxation, patient dataset", table3_md, "Table 3"));
  write_json(out.file("wires.json"), wires);

  // Timings next to the paper's.
  ordered_json timings;
  timings["machine"] = summary["machine"];
  timings["paper"] = {{"machine", "Xeon 2.33 GHz x2, 3 GB, Windows, VC++ / OpenGL"},
                      {"mesh_triangles", 11172},
                      {"collision_detection_ms", "< 1"},
                      {"collision_cancellation_ms", "about 50"},
                      {"relaxation_s_for_50_segments", "< 1"}};
  timings["cases"] = timing_cases;
  write_json(out.file("timings.json"), timings);
  {
    std::ostringstream md;
    md << "## Timings\n\nThis machine: " << cpu_model() << " (" << ::sysconf(_SC_NPROCESSORS_ONLN)
       << " threads; everything here runs on one). Paper: Xeon 2.33 GHz x2, patient vessel of 11,172 triangles.\n\n";
    md << "| case | triangles | collision query, CPU exact (ms) | collision query, GL (ms, single / batched) | "
          "cancellation (ms) | relaxation, "
       << options.segments << " segments (ms, mean / max) |\n|:---|---:|---:|---:|---:|---:|\n";
    md << "| paper | 11172 | < 1 (GL camera) | < 1 | ≈ 50 | < 1000 |\n";
    for (const auto& t : timing_cases) {
      const auto& gl = t["collision_query_gl"];
      md << "| " << t["case"].get<std::string>() << " | " << t["triangles"].get<std::size_t>() << " | "
         << fmt("%.4f", t["collision_query_cpu"]["ms_per_query"].get<double>()) << " | "
         << (gl["available"].get<bool>() ? fmt("%.3f", gl["ms_per_query_single"].get<double>()) + " / " +
                                               fmt("%.3f", gl["ms_per_query_batched"].get<double>())
                                         : std::string("unavailable"))
         << " | " << fmt("%.2f", t["cancellation"]["ms_per_cancellation"].get<double>()) << " ("
         << t["cancellation"]["cancellations"].get<int>() << " cancellations) | "
         << fmt("%.0f", t["relaxation"]["ms_mean"].get<double>()) << " / "
         << fmt("%.0f", t["relaxation"]["ms_max"].get<double>()) << " |\n";
    }
    md << "\nCancellation time is the navigation wall time divided by the number of cancellations (it includes "
          "detection, kinematics and tip recovery, so it is an upper bound). The GL detector runs on Mesa's "
          "software rasteriser here when no GPU driver is present.\n";
    write_text(out.file("timings.md"), md.str());
  }

  summary["cases"] = cases;
  summary["skipped"] = skipped;
  summary["findings"] = {{"energy_after_le_before_everywhere", all_le},
                         {"energy_strictly_lower_where_bent", strict_where_bent},
                         {"behaviour_depends_on_theta_max_and_l", all_differ}};
  summary["figures"] = figures;
  summary["timings"] = "timings.json";
  summary["files"] = {"table2.csv", "table2.md", "table3.csv", "table3.md", "runs.csv", "wires.json",
                      "timings.json", "timings.md", "summary.json"};
  summary["timings_s"] = progress.timings();
  summary["peak_memory_mib"] = peak_rss_mib();
  write_json(out.file("summary.json"), summary);
  return summary;
}

}  // namespace gwsim::app
