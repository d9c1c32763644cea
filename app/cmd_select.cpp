// `gwsim select`: run a catalogue of guidewires through a patient's vessel and rank them
// (selection/select.h); `--shard K/N` runs one shard of a sweep, `gwsim select merge` combines
// shard outputs into the report one run would give.

#include "commands.h"
#include "reproduce.h"
#include "vessel_case.h"

#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/core/json_fields.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/render/gl_context.h>
#include <gwsim/relax/relax.h>
#include <gwsim/render/render.h>
#include <gwsim/selection/select.h>

#include <cstdio>
#include <fstream>
#include <memory>
#include <numbers>
#include <thread>

namespace gwsim::app {

namespace fs = std::filesystem;
using nlohmann::json;
using nlohmann::ordered_json;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

#ifndef GWSIM_DEFAULT_CATALOGUE
#define GWSIM_DEFAULT_CATALOGUE ""
#endif

/// How a case's entry and target are given (command line or sweep file).
struct CaseSpec {
  std::string name = "case";
  CaseCli vessel;
  int entry_end = -1;
  std::string entry_point, entry_direction;  // "x,y,z"
  double entry_inset_mm = -1.0;
  int target_end = -1;
  std::string target_branch, target_point;
  std::string target_curve;  // a centerline file whose one branch is attached to the case's centerline
  double tolerance_mm = 5.0;
  double end_inset_mm = 4.0;
};

struct SelectCli {
  std::string sweep;
  CaseSpec one;
  std::string catalogue;
  std::vector<std::string> wires;
  std::vector<double> segment_lengths_mm;
  int threads = 0;
  std::string shard = "0/1";
  bool no_render = false;
  std::string out;
  // merge
  std::vector<std::string> merge_inputs;
  std::string merge_out;
};

std::string file_safe(const std::string& s) {
  std::string out;
  for (char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.') ? c : '_';
  return out.empty() ? "_" : out;
}

std::string vec3_text(const json& a, const std::string& field, const json_fields::Reader& rd) {
  if (!a.is_array() || a.size() != 3) rd.fail(field, "must be [x, y, z]");
  std::string s;
  for (int i = 0; i < 3; ++i) {
    if (!a[i].is_number()) rd.fail(field, "must be [x, y, z] numbers");
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", a[i].get<double>());
    s += (i ? "," : "") + std::string(buf);
  }
  return s;
}

/// Sweep file: {"format": "gwsim-selection-sweep", "catalogue": "wires.json", "wires": [..],
/// "variants": [{"name", "segment_length_mm"}], "cases": [{"name", "case" | "mesh", "mask",
/// "mask_rule", "mask_voxel_mm", "centerline", "input_frame", "entry_end" | "entry_point" (+
/// "entry_direction"), "entry_inset_mm", "target_end" | "target_branch" | "target_point",
/// "tolerance_mm", "end_inset_mm"}]}. Relative paths are taken from the sweep file's folder.
void read_sweep_file(const fs::path& path, SelectCli& cli, std::vector<CaseSpec>& specs) {
  const auto bytes = read_file_bytes(path, std::uint64_t{1} << 24);
  const json j = json_fields::parse(std::string(bytes.begin(), bytes.end()), path.string());
  const json_fields::Reader rd{path.string()};
  rd.only(j, "", {"format", "version", "description", "catalogue", "wires", "variants", "cases"});
  if (rd.string(j, "format", "", "gwsim-selection-sweep") != "gwsim-selection-sweep")
    rd.fail("format", "must be \"gwsim-selection-sweep\"");
  const fs::path base = path.parent_path();
  auto resolve = [&](const std::string& p) { return p.empty() || fs::path(p).is_absolute() ? p : (base / p).string(); };
  if (j.contains("catalogue") && cli.catalogue.empty()) cli.catalogue = resolve(rd.string(j, "catalogue", "", ""));
  if (j.contains("wires") && cli.wires.empty()) {
    if (!j.at("wires").is_array()) rd.fail("wires", "must be an array of wire names");
    for (const auto& w : j.at("wires")) {
      if (!w.is_string()) rd.fail("wires", "must be an array of wire names");
      cli.wires.push_back(w.get<std::string>());
    }
  }
  if (j.contains("variants") && cli.segment_lengths_mm.empty()) {
    if (!j.at("variants").is_array()) rd.fail("variants", "must be an array");
    for (std::size_t i = 0; i < j.at("variants").size(); ++i) {
      const std::string p = "variants[" + std::to_string(i) + "].";
      const json& v = j.at("variants")[i];
      rd.only(v, p, {"segment_length_mm"});
      const double l = rd.number(v, "segment_length_mm", p, 0.0);
      if (!(l > 0)) rd.fail(p + "segment_length_mm", "must be > 0");
      cli.segment_lengths_mm.push_back(l);
    }
  }
  if (!j.contains("cases") || !j.at("cases").is_array() || j.at("cases").empty())
    rd.fail("cases", "must be a non-empty array");
  for (std::size_t i = 0; i < j.at("cases").size(); ++i) {
    const std::string p = "cases[" + std::to_string(i) + "].";
    const json& c = j.at("cases")[i];
    rd.only(c, p,
            {"name", "case", "mesh", "mask", "mask_rule", "mask_voxel_mm", "centerline", "input_frame", "entry_end",
             "entry_point", "entry_direction", "entry_inset_mm", "target_end", "target_branch", "target_point",
             "target_curve", "tolerance_mm", "end_inset_mm"});
    CaseSpec s;
    s.name = rd.string(c, "name", p, "case" + std::to_string(i));
    s.vessel.case_dir = resolve(rd.string(c, "case", p, ""));
    s.vessel.mesh = resolve(rd.string(c, "mesh", p, ""));
    s.vessel.mask = resolve(rd.string(c, "mask", p, ""));
    s.vessel.mask_rule = rd.string(c, "mask_rule", p, s.vessel.mask_rule);
    s.vessel.mask_voxel_mm = rd.number(c, "mask_voxel_mm", p, s.vessel.mask_voxel_mm);
    s.vessel.centerline = resolve(rd.string(c, "centerline", p, ""));
    s.vessel.input_frame = rd.string(c, "input_frame", p, s.vessel.input_frame);
    s.entry_end = rd.integer(c, "entry_end", p, -1);
    if (c.contains("entry_point")) s.entry_point = vec3_text(c.at("entry_point"), p + "entry_point", rd);
    if (c.contains("entry_direction")) s.entry_direction = vec3_text(c.at("entry_direction"), p + "entry_direction", rd);
    s.entry_inset_mm = rd.number(c, "entry_inset_mm", p, -1.0);
    s.target_end = rd.integer(c, "target_end", p, -1);
    s.target_branch = rd.string(c, "target_branch", p, "");
    if (c.contains("target_point")) s.target_point = vec3_text(c.at("target_point"), p + "target_point", rd);
    s.target_curve = resolve(rd.string(c, "target_curve", p, ""));
    s.tolerance_mm = rd.number(c, "tolerance_mm", p, s.tolerance_mm);
    s.end_inset_mm = rd.number(c, "end_inset_mm", p, s.end_inset_mm);
    specs.push_back(std::move(s));
  }
}

selection::SelectionCase load_selection_case(const CaseSpec& spec) {
  VesselCase v = load_case(spec.vessel);
  if (!v.centerline)
    throw InvalidInputError("--centerline", "case " + spec.name + ": selection needs a centerline (the route to the target)");
  selection::SelectionCase c;
  c.name = spec.name;
  c.description = v.description + " | mask " + (spec.vessel.mask.empty() ? "from mesh" : spec.vessel.mask) +
                  " | centerline " + spec.vessel.centerline;
  c.wall = std::move(v.wall);
  c.lumen = std::move(v.lumen);
  c.centerline = std::move(*v.centerline);
  const int given = (spec.target_end >= 0) + !spec.target_branch.empty() + !spec.target_point.empty() +
                    !spec.target_curve.empty();
  if (given > 1)
    throw InvalidInputError("--target-end", "give one of --target-end, --target-branch, --target-point, --target-curve");
  if (!spec.target_curve.empty()) {
    // A curve drawn along the target vessel, attached to the centerline as a named branch.
    geometry::CenterlineReadOptions cro;
    cro.file_frame = geometry::parse_frame(spec.vessel.input_frame, "--input-frame");
    const Centerline curve = geometry::read_centerline(spec.target_curve, cro);
    if (curve.branches.size() != 1)
      throw InvalidInputError(spec.target_curve, "--target-curve needs exactly one curve (found " +
                                                     std::to_string(curve.branches.size()) + " branches)");
    std::vector<Eigen::Vector3d> line;
    for (int n : curve.branches[0].nodes) line.push_back(curve.nodes[n].position_mm);
    std::string name = curve.branches[0].name.empty() ? fs::path(spec.target_curve).stem().string() : curve.branches[0].name;
    for (const auto& b : c.centerline.branches)
      if (b.name == name) name += " (curve)";
    const relax::MeshWallDistance wall(c.wall, relax::MeshSign::FaceNormals);
    try {
      c.centerline = selection::attach_curve(c.centerline, line, name,
                                             [&](const Eigen::Vector3d& p) { return -wall.signed_distance_mm(p); });
    } catch (const InvalidInputError& e) {
      throw InvalidInputError(spec.target_curve, e.what());
    }
    c.target.kind = selection::Target::Kind::BranchName;
    c.target.branch_name = name;
  } else if (!spec.target_branch.empty()) {
    c.target.kind = selection::Target::Kind::BranchName;
    c.target.branch_name = spec.target_branch;
  } else if (!spec.target_point.empty()) {
    c.target.kind = selection::Target::Kind::Point;
    c.target.point_mm = parse_vec3(spec.target_point, "--target-point");
  } else {
    c.target.kind = selection::Target::Kind::EndNode;
    c.target.end_node = spec.target_end;  // -1: the farthest end
  }
  c.target.tolerance_mm = spec.tolerance_mm;
  c.target.end_inset_mm = spec.end_inset_mm;
  if (spec.entry_end >= 0) {
    if (!spec.entry_point.empty()) throw InvalidInputError("--entry-end", "give --entry-end or --entry, not both");
    c.entry_node = spec.entry_end;
    c.entry_inset_mm = spec.entry_inset_mm;
  } else if (!spec.entry_point.empty()) {
    selection::Entry e;
    e.point_mm = parse_vec3(spec.entry_point, "--entry");
    c.entry_node = selection::nearest_end_node(c.centerline, e.point_mm);
    if (spec.entry_direction.empty()) {
      e = selection::entry_at_end(c.centerline, c.entry_node, (e.point_mm - c.centerline.nodes[c.entry_node].position_mm).norm());
    } else {
      e.direction = parse_vec3(spec.entry_direction, "--direction");
      if (e.direction.norm() < 1e-12) throw InvalidInputError("--direction", "must not be zero");
      e.direction.normalize();
    }
    c.entry = e;
  } else {
    throw InvalidInputError("--entry-end", "case " + spec.name + ": give --entry-end N or --entry x,y,z");
  }
  return c;
}

selection::Sweep build_sweep(const SelectCli& cli, const std::vector<CaseSpec>& specs, Progress& progress) {
  selection::Sweep sweep;
  const std::string catalogue = cli.catalogue.empty() ? std::string(GWSIM_DEFAULT_CATALOGUE) : cli.catalogue;
  if (catalogue.empty() || !fs::exists(catalogue))
    throw InvalidInputError("--catalogue", "no catalogue given and the default (" + catalogue + ") is absent");
  sweep.catalogue = selection::read_catalogue(catalogue);
  if (!cli.wires.empty()) {
    std::vector<selection::CatalogueWire> chosen;
    for (const auto& name : cli.wires) {
      bool found = false;
      for (const auto& w : sweep.catalogue.wires)
        if (w.name == name) chosen.push_back(w), found = true;
      if (!found) throw InvalidInputError("--wires", "\"" + name + "\" is not in " + catalogue);
    }
    sweep.catalogue.wires = chosen;
  }
  if (!cli.segment_lengths_mm.empty()) {
    sweep.variants.clear();
    for (double l : cli.segment_lengths_mm) {
      if (!(l > 0) || !std::isfinite(l)) throw InvalidInputError("--segment-length", "must be > 0");
      char name[32];
      std::snprintf(name, sizeof name, "l=%gmm", l);
      sweep.variants.push_back({name, l});
    }
  }
  for (const auto& spec : specs) {
    progress.begin("load case " + spec.name);
    for (const auto& c : sweep.cases)
      if (c.name == spec.name) throw InvalidInputError("cases", "two cases are named \"" + spec.name + "\"");
    sweep.cases.push_back(load_selection_case(spec));
    progress.end(std::to_string(sweep.cases.back().wall.faces.size()) + " triangles");
  }
  return sweep;
}

std::string record_stem(const selection::WireRecord& r) {
  return file_safe(r.case_name) + (r.variant == "default" ? "" : "-" + file_safe(r.variant)) + "-" + file_safe(r.wire);
}

void render_record(const fs::path& path, const selection::SelectionCase& c, const selection::WireRecord& r) {
  render::Scene scene;
  scene.meshes.push_back({c.wall, {0.85, 0.25, 0.25}, 0.25});
  scene.centerlines.push_back({c.centerline, {0.2, 0.4, 0.9}, 1.5});
  // The wire past the entry (the part behind it is in the sheath, outside the vessel).
  auto inside = [&](const std::vector<Eigen::Vector3d>& joints) {
    const std::size_t from = std::min<std::size_t>(static_cast<std::size_t>(std::max(r.first_inside_joint, 0)),
                                                   joints.empty() ? 0 : joints.size() - 1);
    return std::vector<Eigen::Vector3d>(joints.begin() + static_cast<std::ptrdiff_t>(from), joints.end());
  };
  render::SceneWire before;
  before.joints_mm = inside(r.wire_before_mm);
  before.radius_mm = std::max(0.6 * r.wire_radius_mm, 0.2);
  before.colour = {0.6, 0.6, 0.6};
  if (before.joints_mm.size() >= 2) scene.wires.push_back(before);
  render::SceneWire after;
  after.joints_mm = inside(r.wire_after_mm);
  after.radius_mm = std::max(r.wire_radius_mm, 0.3);
  after.colour = r.reached ? render::Colour{0.05, 0.55, 0.15} : render::Colour{0.1, 0.1, 0.1};
  if (after.joints_mm.size() >= 2) scene.wires.push_back(after);
  render::RenderOptions ro;
  ro.width_px = ro.height_px = 420;
  render::View v = fitted_view(c.wall);
  v.caption = r.wire + (r.reached ? ": reached" : r.unsuitable ? ": unsuitable" : ": not reached");
  ro.views = {v};
  ro.supersample = 1;
  render::render_scene_png(path, scene, ro);
}

void write_report(StagedOutput& out, const std::vector<selection::WireRecord>& records, const std::string& title) {
  write_file_atomically(out.file("ranking.csv"), [&](std::ostream& os) { os << selection::ranking_csv(records); });
  write_file_atomically(out.file("ranking.json"), [&](std::ostream& os) { os << selection::ranking_json(records) << '\n'; });
  write_file_atomically(out.file("report.md"), [&](std::ostream& os) { os << selection::report_markdown(records, title); });
}

void print_ranking(const std::vector<selection::WireRecord>& records) {
  const json j = json::parse(selection::ranking_json(records));
  for (const auto& g : j["groups"]) {
    std::printf("select: %s%s -> %s\n", g["case"].get<std::string>().c_str(),
                g["variant"] == "default" ? "" : (" (" + g["variant"].get<std::string>() + ")").c_str(),
                g["target"].get<std::string>().c_str());
    for (const auto& r : g["ranking"])
      std::printf("  %2d. %-28s %s\n", r["rank"].get<int>(), r["wire"].get<std::string>().c_str(),
                  r["outcome"].get<std::string>().c_str());
  }
}

int run_select(const SelectCli& cli, Progress& progress) {
  if (cli.out.empty()) throw InvalidInputError("--out", "required");
  const selection::Shard shard = selection::parse_shard(cli.shard);
  std::vector<CaseSpec> specs;
  SelectCli effective = cli;
  if (!cli.sweep.empty()) read_sweep_file(cli.sweep, effective, specs);
  else specs.push_back(cli.one);
  const selection::Sweep sweep = build_sweep(effective, specs, progress);

  const auto all_jobs = selection::sweep_jobs(sweep);
  const auto jobs = selection::shard_jobs(all_jobs, shard);
  const int threads = cli.threads > 0 ? cli.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  progress.begin("select");
  progress.note(std::to_string(jobs.size()) + " of " + std::to_string(all_jobs.size()) + " wire runs (shard " + cli.shard +
                "), " + std::to_string(threads) + " threads");
  auto records = selection::run_jobs(sweep, jobs, threads, [&](const selection::WireRecord& r, std::size_t done, std::size_t total) {
    progress.note("[" + std::to_string(done) + "/" + std::to_string(total) + "] " + r.case_name + " / " + r.wire + ": " +
                  r.outcome);
  });
  progress.end();

  StagedOutput out(cli.out);
  // Each kept insertion as a wire + script that `gwsim navigate` replays (same final wire).
  fs::create_directories(out.file("scripts"));
  for (const auto& r : records) {
    const std::string stem = record_stem(r);
    write_file_atomically(out.file("scripts/" + stem + ".wire.json"), [&](std::ostream& os) { os << r.wire_model_json << '\n'; });
    write_file_atomically(out.file("scripts/" + stem + ".script.json"),
                          [&](std::ostream& os) { os << navigation::commands_to_json(r.commands) << '\n'; });
  }
  std::string render_note;
  if (!cli.no_render) {
    progress.begin("render wires");
    fs::create_directories(out.file("renders"));
    try {
      for (auto& r : records) {
        const auto it = std::find_if(sweep.cases.begin(), sweep.cases.end(), [&](const auto& x) { return x.name == r.case_name; });
        r.render = "renders/" + record_stem(r) + ".png";
        render_record(out.file(r.render), *it, r);
      }
      progress.end(std::to_string(records.size()) + " renders");
    } catch (const render::GlUnavailableError& e) {
      for (auto& r : records) r.render.clear();
      render_note = std::string("renders skipped: ") + e.what();
      progress.end("skipped");
    }
  }
  selection::ResultsFile results;
  results.fingerprint = selection::sweep_fingerprint(sweep);
  results.shard = shard;
  results.jobs_total = static_cast<int>(all_jobs.size());
  results.records = records;
  write_file_atomically(out.file("results.json"), [&](std::ostream& os) { os << selection::results_to_json(results) << '\n'; });
  write_file_atomically(out.file("catalogue.json"),
                        [&](std::ostream& os) { os << selection::catalogue_to_json(sweep.catalogue) << '\n'; });
  if (shard.count == 1) write_report(out, records, "Guidewire selection");
  ordered_json summary;
  summary["gwsim"] = "select";
  summary["fingerprint"] = results.fingerprint;
  summary["shard"] = {shard.index, shard.count};
  summary["jobs"] = jobs.size();
  summary["jobs_total"] = all_jobs.size();
  summary["threads"] = threads;
  summary["cases"] = ordered_json::array();
  for (const auto& c : sweep.cases) summary["cases"].push_back({{"name", c.name}, {"source", c.description}, {"target", selection::describe(c.target)}});
  int reached = 0;
  double wire_seconds = 0;
  for (const auto& r : records) reached += r.reached ? 1 : 0, wire_seconds += r.run_time_s;
  summary["reached"] = reached;
  summary["wire_run_seconds_total"] = wire_seconds;
  if (!render_note.empty()) summary["render"] = render_note;
  summary["timings_s"] = progress.timings();
  write_json(out.file("summary.json"), summary);
  out.commit();
  if (shard.count == 1) print_ranking(records);
  std::printf("select: %d of %zu wire runs reached the target -> %s%s\n", reached, records.size(), cli.out.c_str(),
              shard.count == 1 ? " (report.md, ranking.csv, ranking.json)" : " (results.json: merge the shards)");
  return 0;
}

int run_merge(const SelectCli& cli, Progress& progress) {
  if (cli.merge_inputs.empty()) throw InvalidInputError("merge", "give the shard output folders");
  progress.begin("merge");
  std::vector<selection::ResultsFile> shards;
  std::vector<std::string> sources;
  for (const auto& dir : cli.merge_inputs) {
    const fs::path file = fs::path(dir) / "results.json";
    if (!fs::exists(file)) throw InvalidInputError(dir, "no results.json in this folder (not a `gwsim select` output)");
    const auto bytes = read_file_bytes(file, std::uint64_t{1} << 30);
    shards.push_back(selection::results_from_json(std::string(bytes.begin(), bytes.end()), file.string()));
    sources.push_back(file.string());
  }
  const selection::ResultsFile merged = selection::merge_results(shards, sources);
  StagedOutput out(cli.merge_out);
  // Renders and scripts come along.
  auto bring = [&](std::size_t s, const std::string& name) {
    const fs::path from = fs::path(cli.merge_inputs[s]) / name;
    if (!fs::exists(from)) throw InvalidInputError(cli.merge_inputs[s], name + " is missing");
    fs::create_directories(out.file(name).parent_path());
    fs::copy_file(from, out.file(name), fs::copy_options::overwrite_existing);
  };
  for (std::size_t s = 0; s < shards.size(); ++s)
    for (const auto& r : shards[s].records) {
      if (!r.render.empty()) bring(s, r.render);
      bring(s, "scripts/" + record_stem(r) + ".wire.json");
      bring(s, "scripts/" + record_stem(r) + ".script.json");
    }
  const fs::path catalogue = fs::path(cli.merge_inputs.front()) / "catalogue.json";
  if (fs::exists(catalogue)) fs::copy_file(catalogue, out.file("catalogue.json"), fs::copy_options::overwrite_existing);
  write_file_atomically(out.file("results.json"), [&](std::ostream& os) { os << selection::results_to_json(merged) << '\n'; });
  write_report(out, merged.records, "Guidewire selection");
  ordered_json summary;
  summary["gwsim"] = "select merge";
  summary["fingerprint"] = merged.fingerprint;
  summary["shards"] = cli.merge_inputs;
  summary["jobs_total"] = merged.jobs_total;
  summary["timings_s"] = progress.timings();
  progress.end(std::to_string(merged.records.size()) + " records from " + std::to_string(shards.size()) + " shards");
  write_json(out.file("summary.json"), summary);
  out.commit();
  print_ranking(merged.records);
  std::printf("select merge: %zu shards, %zu wire runs -> %s\n", shards.size(), merged.records.size(), cli.merge_out.c_str());
  return 0;
}

}  // namespace

void add_select_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<SelectCli>();
  auto* cmd = app.add_subcommand(
      "select",
      "Guidewire selection: run each wire of a catalogue through the vessel from the entry to the target (twisting "
      "the tip toward the target's branch at each bifurcation), relax it, and rank the wires: reaching first, then "
      "lowest relaxed energy, fewest wall contacts. --shard K/N runs one shard of a sweep; `select merge` combines");
  add_case_options(cmd, cli->one.vessel);
  cmd->add_option("--entry-end", cli->one.entry_end, "Enter at this centerline end node")->group("Entry");
  cmd->add_option("--entry", cli->one.entry_point, "Or enter at x,y,z (mm); the route starts at the nearest end node")
      ->group("Entry");
  cmd->add_option("--direction", cli->one.entry_direction, "With --entry: insertion direction x,y,z (default: along the vessel)")
      ->group("Entry");
  cmd->add_option("--entry-inset", cli->one.entry_inset_mm, "With --entry-end: start this far inside (mm; default radius)")
      ->group("Entry");
  cmd->add_option("--target-end", cli->one.target_end, "Target: a centerline end node (default: the farthest end)")
      ->group("Target");
  cmd->add_option("--target-branch", cli->one.target_branch, "Target: a named centerline branch (its far end)")->group("Target");
  cmd->add_option("--target-point", cli->one.target_point, "Target: a point x,y,z (mm) in the vessel")->group("Target");
  cmd->add_option("--target-curve", cli->one.target_curve,
                  "Target: a curve drawn along the target vessel (e.g. a 3D Slicer .mrk.json), attached to the centerline "
                  "as a branch; its far end")
      ->group("Target");
  cmd->add_option("--tolerance", cli->one.tolerance_mm, "The tip must end within this distance of the goal (mm)")
      ->capture_default_str()
      ->group("Target");
  cmd->add_option("--end-inset", cli->one.end_inset_mm, "End and branch targets: the goal lies this far short of the end (mm)")
      ->capture_default_str()
      ->group("Target");
  cmd->add_option("--sweep", cli->sweep, "A sweep file (JSON: cases x catalogue x variants) instead of one case");
  cmd->add_option("--catalogue", cli->catalogue, "Wire catalogue (JSON; default: the shipped data/wires.json)");
  cmd->add_option("--wires", cli->wires, "Only these catalogue wires (names)")->delimiter(',');
  cmd->add_option("--segment-length", cli->segment_lengths_mm, "Model variants: segment lengths l (mm), each a variant")
      ->delimiter(',');
  cmd->add_option("--threads", cli->threads, "Wire runs in parallel (default: all cores); results do not depend on it");
  cmd->add_option("--shard", cli->shard, "Run shard K of N of the sweep's wire runs (K/N, 0-based)")->capture_default_str();
  cmd->add_flag("--no-render", cli->no_render, "Do not render each wire");
  cmd->add_option("--out", cli->out, "Output folder");
  auto* merge = cmd->add_subcommand("merge", "Combine `gwsim select --shard K/N` outputs into the report of the whole sweep");
  merge->add_option("shards", cli->merge_inputs, "Shard output folders")->required();
  merge->add_option("--out", cli->merge_out, "Output folder")->required();
  cmd->require_subcommand(0, 1);
  merge->callback([&slot, cli] { slot.run = [&slot, cli] { return run_merge(*cli, slot.progress); }; });
  cmd->callback([&slot, cli, merge] {
    if (merge->parsed()) return;
    slot.run = [&slot, cli] { return run_select(*cli, slot.progress); };
  });
}

}  // namespace gwsim::app
