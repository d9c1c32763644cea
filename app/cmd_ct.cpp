// The CT-to-vessel subcommands: phantom, segment, surface, centerline, pipeline, demo.

#include "commands.h"
#include "navigate_run.h"
#include "pipeline.h"

#include <gwsim/core/error.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/queries.h>
#include <gwsim/segmentation/phantom.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <optional>

namespace gwsim::app {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

namespace {

/// The CT phantom's files, as `gwsim phantom` writes them into a folder.
struct PhantomFiles {
  static constexpr const char* slice_stack = "ct";           // folder of 16-bit PNG + sidecar (HU)
  static constexpr const char* volume = "ct.mha";
  static constexpr const char* truth_mask = "truth-mask.mha";
  static constexpr const char* centerline_json = "centerline.json";
  static constexpr const char* centerline_vtp = "centerline.vtp";
  static constexpr const char* description = "phantom.json";
};

struct PhantomCli {
  double spacing_mm = 0.5;
  std::string dims;  // "I,J,K": a grid of that size centred on the model; default: fitted
  segmentation::CtPhantomOptions ct;
  bool no_bone = false;
  std::string frame = "lps";
  std::vector<std::string> formats{"stack", "mha"};
};

Volume<float> phantom_grid(const segmentation::TubeModel& model, const PhantomCli& cli) {
  Volume<float> grid = segmentation::grid_for(model, cli.spacing_mm);
  if (cli.dims.empty()) return grid;
  const Eigen::Vector3d d = parse_vec3(cli.dims, "--dims");
  for (int a = 0; a < 3; ++a)
    if (!(d[a] >= 8 && d[a] <= 4096 && d[a] == std::floor(d[a])))
      throw InvalidInputError("--dims", "each dimension must be an integer 8..4096");
  Eigen::Vector3d lo, hi;
  model.bounds(lo, hi);
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  Volume<float> sized;
  sized.dims = {static_cast<std::int64_t>(d.x()), static_cast<std::int64_t>(d.y()), static_cast<std::int64_t>(d.z())};
  sized.spacing_mm = Eigen::Vector3d::Constant(cli.spacing_mm);
  sized.origin_mm = centre - 0.5 * cli.spacing_mm * (d - Eigen::Vector3d::Ones());
  sized.voxels.assign(sized.voxel_count(), 0.0f);
  return sized;
}

ordered_json model_json(const segmentation::TubeModel& model) {
  ordered_json branches = ordered_json::array();
  for (const auto& b : model.branches) {
    ordered_json axis = ordered_json::array();
    for (const auto& p : b.axis_mm) axis.push_back(to_json(p));
    branches.push_back({{"name", b.name}, {"axis_mm", axis}, {"radius_mm", b.radius_mm}});
  }
  return {{"kind", "tube union (swept spheres along polylines), LPS mm"}, {"branches", branches}};
}

/// Generates the paper-style phantom and writes its files into `dir` (inside a staging folder).
segmentation::Phantom write_phantom(const PhantomCli& cli, const fs::path& dir, Progress& progress,
                                    ordered_json& summary) {
  if (!(cli.spacing_mm > 0.05 && cli.spacing_mm <= 10.0))
    throw InvalidInputError("--spacing", "must be within 0.05..10 mm");
  segmentation::Phantom phantom;
  phantom.model = segmentation::paper_phantom();
  progress.begin("phantom");
  const Volume<float> grid = phantom_grid(phantom.model, cli);
  auto ct_options = cli.ct;
  ct_options.add_bone = !cli.no_bone;
  phantom.ct = segmentation::synthesize_ct(phantom.model, grid, ct_options);
  phantom.truth = segmentation::rasterize(phantom.model, grid);
  phantom.centerline = phantom.model.centerline();
  progress.end(std::to_string(grid.dims[0]) + "x" + std::to_string(grid.dims[1]) + "x" +
               std::to_string(grid.dims[2]) + " voxels");

  progress.begin("write phantom");
  const geometry::Frame frame = geometry::parse_frame(cli.frame, "--frame");
  ordered_json files = ordered_json::object();
  for (const auto& f : cli.formats) {
    if (f == "stack") {
      segmentation::write_slice_stack(dir / PhantomFiles::slice_stack, phantom.ct);
      files["slice_stack"] = PhantomFiles::slice_stack;
    } else if (f == "mha") {
      segmentation::write_volume(dir / PhantomFiles::volume, phantom.ct);
      files["volume"] = PhantomFiles::volume;
    } else if (f == "nii") {
      segmentation::write_volume(dir / "ct.nii.gz", phantom.ct);
      files["nifti"] = "ct.nii.gz";
    } else if (f == "nrrd") {
      segmentation::write_volume(dir / "ct.nrrd", phantom.ct);
      files["nrrd"] = "ct.nrrd";
    } else if (f == "dicom") {
      segmentation::write_dicom_series(dir / "dicom", phantom.ct);
      files["dicom"] = "dicom";
    } else {
      throw InvalidInputError("--formats", "unknown format '" + f + "' (stack, mha, nii, nrrd, dicom)");
    }
  }
  segmentation::write_volume(dir / PhantomFiles::truth_mask, phantom.truth);
  geometry::CenterlineWriteOptions cwo;
  cwo.file_frame = frame;
  geometry::write_centerline(dir / PhantomFiles::centerline_json, phantom.centerline, cwo);
  geometry::write_centerline(dir / PhantomFiles::centerline_vtp, phantom.centerline, cwo);
  files["truth_mask"] = PhantomFiles::truth_mask;
  files["centerline"] = {PhantomFiles::centerline_json, PhantomFiles::centerline_vtp};
  progress.end();

  ordered_json& j = summary;
  j["gwsim"] = "phantom";
  j["grid"] = {{"dims", {grid.dims[0], grid.dims[1], grid.dims[2]}},
               {"spacing_mm", to_json(grid.spacing_mm)},
               {"origin_mm", to_json(grid.origin_mm)}};
  j["ct"] = {{"lumen_hu", ct_options.lumen_hu},
             {"tissue_hu", ct_options.tissue_hu},
             {"noise_sigma_hu", ct_options.noise_sigma_hu},
             {"noise_seed", ct_options.noise_seed},
             {"bone", ct_options.add_bone}};
  j["truth"] = {{"voxels", count_inside(phantom.truth)},
                {"volume_mm3", static_cast<double>(count_inside(phantom.truth)) * phantom.truth.voxel_volume_mm3()}};
  j["centerline"] = centerline_summary(phantom.centerline);
  j["files"] = files;
  j["model"] = model_json(phantom.model);
  write_json(dir / PhantomFiles::description, j);
  return phantom;
}

void add_phantom_options(CLI::App* cmd, PhantomCli& cli) {
  cmd->add_option("--spacing", cli.spacing_mm, "Voxel size (mm)")->capture_default_str();
  cmd->add_option("--dims", cli.dims, "Grid size I,J,K centred on the phantom (default: fitted to it)");
  cmd->add_option("--noise", cli.ct.noise_sigma_hu, "Gaussian noise sigma (HU)")->capture_default_str();
  cmd->add_option("--noise-seed", cli.ct.noise_seed, "Noise seed (same seed, same phantom)")->capture_default_str();
  cmd->add_option("--lumen-hu", cli.ct.lumen_hu, "Contrast-filled lumen (HU)")->capture_default_str();
  cmd->add_option("--tissue-hu", cli.ct.tissue_hu, "Surrounding tissue (HU)")->capture_default_str();
  cmd->add_flag("--no-bone", cli.no_bone, "Leave out the bright bone-like distractor");
  cmd->add_option("--frame", cli.frame, "Frame of the centerline files: lps or ras")->capture_default_str();
}

/// The demo's insertions: a wire from the trunk's end into each other end of the extracted
/// centerline, steered toward that branch; checked against the analytic branches.
ordered_json demo_insertions(const segmentation::Phantom& phantom, const PipelineProducts& products, StagedOutput& staged,
                             Progress& progress) {
  ordered_json insertions = ordered_json::array();
  const Centerline& centerline = products.centerline;
  const auto ends = centerline.end_nodes();
  if (ends.size() < 2) return insertions;
  // Name our branches after the analytic branch nearest to their middle node.
  auto analytic_name = [&](const CenterlineBranch& b) {
    const auto q = nearest_point(phantom.centerline, centerline.nodes[b.nodes[b.nodes.size() / 2]].position_mm);
    return q.branch >= 0 ? phantom.model.branches[q.branch].name : std::string("?");
  };
  const Eigen::Vector3d trunk_start = phantom.model.branches.front().axis_mm.front();
  int entry_node = ends.front();
  for (int e : ends)
    if ((centerline.nodes[e].position_mm - trunk_start).norm() <
        (centerline.nodes[entry_node].position_mm - trunk_start).norm())
      entry_node = e;
  VesselCase vessel;
  vessel.wall = products.surface;
  vessel.lumen = products.mask;
  vessel.centerline = centerline;
  vessel.description = "demo phantom (pipeline output)";
  for (std::size_t bi = 0; bi < centerline.branches.size(); ++bi) {
    const auto& branch = centerline.branches[bi];
    auto is_target_end = [&](int node) {
      return node != entry_node && std::find(ends.begin(), ends.end(), node) != ends.end();
    };
    const int far_end = is_target_end(branch.nodes.back()) ? branch.nodes.back()
                        : is_target_end(branch.nodes.front()) ? branch.nodes.front()
                                                               : -1;
    if (far_end < 0) continue;
    const std::string name = analytic_name(branch);
    NavigateRun run;
    run.entry = entry_at_end(centerline, entry_node);
    run.wire = demo_wire();
    // Push to the bifurcation, twist the tip toward the branch, push on to about 4 mm short of
    // the target end. The twist comes from the wire as it lies at the fork (twist_toward: the
    // tip's frame is carried along the bent wire); when that does not reach the target, nearby
    // twists are tried, as a physician would.
    const double inset = (run.entry.point_mm - centerline.nodes[entry_node].position_mm).norm();
    double trunk = 0.0;
    for (std::size_t o = 0; o < centerline.branches.size(); ++o)
      if (centerline.branches[o].nodes.front() == entry_node || centerline.branches[o].nodes.back() == entry_node)
        trunk += centerline.branch_length_mm(o);
    const double to_bifurcation = std::max(0.0, trunk - inset - 3.0);
    const double total = std::min(trunk + centerline.branch_length_mm(bi) - inset - 4.0, wire_length_mm(run.wire) - 1.0);
    run.navigation.target_branch = static_cast<int>(bi);
    run.label = "demo: into the " + name + " branch";
    // A point 5 mm into the target branch from its bifurcation end.
    const bool starts_at_fork = branch.nodes.back() == far_end;
    const std::size_t k = std::min<std::size_t>(branch.nodes.size() - 1, 10);  // 10 nodes: 5 mm at the default step
    const CenterlineNode& aim = centerline.nodes[starts_at_fork ? branch.nodes[k] : branch.nodes[branch.nodes.size() - 1 - k]];
    const fs::path folder = staged.file("navigate-" + name);
    std::optional<NavigateOutcome> kept;
    double kept_twist_deg = 0;
    bool reached = false;
    const double deg = std::numbers::pi / 180.0;
    // Where to twist: at the fork or a little before it; which twist: toward the branch, then
    // neighbours of that.
    const double twist_at[] = {to_bifurcation, to_bifurcation - 5.0, to_bifurcation - 8.0};
    const double offsets_deg[] = {0.0, 45.0, -45.0, 90.0, -90.0};
    for (std::size_t a = 0; a < std::size(twist_at) && !reached; ++a) {
      const double at = std::max(0.0, twist_at[a]);
      double twist_star = 0.0;
      {
        navigation::Navigator probe(vessel.wall, vessel.lumen, &centerline, run.navigation);
        auto wire = navigation::make_guidewire(run.wire, run.entry.point_mm, run.entry.direction, 0.0);
        probe.settle(wire);
        probe.push(wire, at);
        twist_star = navigation::twist_toward(wire, aim.position_mm - wire.joint_positions_mm.back());
      }
      for (double offset_deg : offsets_deg) {
        const double twist = twist_star + offset_deg * deg;
        run.commands = {{navigation::WireCommand::Kind::Push, at},
                        {navigation::WireCommand::Kind::Twist, twist},
                        {navigation::WireCommand::Kind::Push, total - at}};
        StagedOutput nav_out(folder);
        Progress quiet(true);
        auto outcome = run_navigation(vessel, run, nav_out, quiet);
        const auto& tip = outcome.result.wire.joint_positions_mm.back();
        reached = !outcome.result.blocked && nearest_point(centerline, tip).branch == static_cast<int>(bi) &&
                  (tip - centerline.nodes[far_end].position_mm).norm() < 12.0;
        const bool last = a + 1 == std::size(twist_at) && offset_deg == offsets_deg[std::size(offsets_deg) - 1];
        if (reached || last) {
          nav_out.commit();
          kept = std::move(outcome);
          kept_twist_deg = twist / deg;
          progress.note("insertion into the " + name + " branch: twist " +
                        std::to_string(static_cast<int>(std::lround(kept_twist_deg))) + " deg after " +
                        std::to_string(static_cast<int>(std::lround(at))) + " mm" + (reached ? ", reached" : ", not reached"));
          break;
        }
      }
    }
    const auto& tip = kept->result.wire.joint_positions_mm.back();
    const double push_mm = total;
    const auto& outcome = *kept;
    ordered_json j;
    j["branch"] = name;
    j["centerline_branch"] = bi;
    j["pushed_mm"] = push_mm;
    j["tip"] = "angled 45 deg over 3 joints";
    j["twist_deg"] = kept_twist_deg;
    j["reached_depth_mm"] = outcome.result.wire.insertion_depth_mm;
    j["tip_to_branch_end_mm"] = (tip - centerline.nodes[far_end].position_mm).norm();
    j["reached_target"] = reached;
    j["verdict"] = outcome.summary["verdict"];
    j["message"] = outcome.result.blocked ? outcome.result.first_block.message : std::string();
    j["energy_nmm"] = outcome.summary["energy_nmm"]["final"];
    j["counts"] = outcome.summary["counts"];
    j["output"] = "navigate-" + name;
    insertions.push_back(j);
  }
  return insertions;
}

int print_done(const std::string& what) {
  std::printf("%s\n", what.c_str());
  return 0;
}

}  // namespace

void add_phantom_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<PhantomCli>();
  auto out = std::make_shared<std::string>();
  auto* cmd = app.add_subcommand(
      "phantom",
      "Write a synthetic CT phantom in the spirit of the paper's Fig. 8 (a curved tube with a stenosis and a "
      "bifurcation into a wide and a narrow branch, Hounsfield-like units with noise) with its ground-truth mask and "
      "analytic centerline");
  cmd->add_option("--out", *out, "Output folder")->required();
  add_phantom_options(cmd, *cli);
  cmd->add_option("--formats", cli->formats, "Volume formats to write: stack (PNG slices), mha, nii, nrrd, dicom")
      ->delimiter(',')
      ->capture_default_str();
  cmd->callback([&slot, cli, out] {
    slot.run = [&slot, cli, out] {
      StagedOutput staged(*out);
      ordered_json summary;
      write_phantom(*cli, staged.file(""), slot.progress, summary);
      staged.commit();
      return print_done("phantom written to " + *out);
    };
  });
}

void add_segment_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<PipelineCli>();
  auto paths = std::make_shared<std::array<std::string, 3>>();  // input, out, summary
  auto* cmd = app.add_subcommand("segment",
                                 "Segment the vessel lumen of a CT/MR volume (file or DICOM/slice folder) into a "
                                 "binary mask: intensity window + region growing, hole filling, clean-up");
  cmd->add_option("input", (*paths)[0], "Volume file (.mha .mhd .nrrd .nhdr .nii .nii.gz) or folder")->required();
  cmd->add_option("--out", (*paths)[1], "Mask file to write (.mha .nrrd .nii.gz)")->required();
  cmd->add_option("--summary", (*paths)[2], "Also write a JSON summary here");
  cli->add_segmentation_to(*cmd);
  cmd->callback([&slot, cli, paths] {
    slot.run = [&slot, cli, paths] {
      cli->finish();
      auto& progress = slot.progress;
      progress.begin("read");
      const ImageVolume image = segmentation::read_volume((*paths)[0], cli->options.read);
      progress.end();
      progress.begin("segment");
      ordered_json j;
      Mask mask;
      if (cli->options.input_labels) {
        mask = segmentation::mask_from_labels(image, *cli->options.input_labels);
        j["method"] = "labels";
      } else {
        auto r = segmentation::segment_lumen(image, cli->options.segmentation);
        mask = std::move(r.mask);
        j["window"] = {r.window_low, std::isfinite(r.window_high) ? ordered_json(r.window_high) : ordered_json(nullptr)};
        j["window_method"] = r.window_method;
        j["components_in_window"] = r.components_in_window;
      }
      const std::size_t voxels = count_inside(mask);
      progress.end(std::to_string(voxels) + " voxels");
      if (voxels == 0) throw InvalidInputError((*paths)[0], "segmentation found no lumen voxels (try --window or --seed)");
      segmentation::write_volume((*paths)[1], mask);
      j["gwsim"] = "segment";
      j["input"] = (*paths)[0];
      j["voxels"] = voxels;
      j["volume_mm3"] = static_cast<double>(voxels) * mask.voxel_volume_mm3();
      j["timings_s"] = progress.timings();
      if (!(*paths)[2].empty()) write_json((*paths)[2], j);
      return print_done("mask: " + std::to_string(voxels) + " voxels -> " + (*paths)[1]);
    };
  });
}

void add_surface_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<PipelineCli>();
  auto paths = std::make_shared<std::array<std::string, 4>>();  // input, out, summary, rule
  (*paths)[3] = "nonzero";
  auto* cmd = app.add_subcommand("surface",
                                 "Mask -> watertight, manifold, outward-oriented triangle surface (CGAL Mesh_3 on the "
                                 "smoothed mask, isotropic remeshing)");
  cmd->add_option("mask", (*paths)[0], "Mask or label volume")->required();
  cmd->add_option("--out", (*paths)[1], "Surface to write (.stl .obj .ply .off .vtp)")->required();
  cmd->add_option("--mask-rule", (*paths)[3], "Which voxels are lumen: nonzero, levelset (< 0), or labels 1,2")
      ->capture_default_str();
  cmd->add_option("--summary", (*paths)[2], "Also write a JSON summary here");
  cmd->add_option("--frame", cli->frame, "Frame to write: lps or ras")->capture_default_str();
  cli->add_surface_to(*cmd);
  cmd->callback([&slot, cli, paths] {
    slot.run = [&slot, cli, paths] {
      cli->finish();
      auto& progress = slot.progress;
      progress.begin("read");
      const Mask mask = segmentation::mask_from_labels(segmentation::read_volume((*paths)[0]),
                                                       parse_label_rule((*paths)[3], "--mask-rule"));
      progress.end(std::to_string(count_inside(mask)) + " lumen voxels");
      progress.begin("surface");
      geometry::SurfaceReport report;
      geometry::SurfaceOptions surface_options = cli->options.surface;
      if (cli->options.auto_edge) surface_options.target_edge_mm = geometry::edge_for_spacing_mm(mask.spacing_mm);
      const TriangleMesh surface = geometry::surface_from_mask(mask, surface_options, &report);
      geometry::MeshWriteOptions wo;
      wo.file_frame = cli->options.output_frame;
      geometry::write_mesh((*paths)[1], surface, wo);
      progress.end(std::to_string(surface.faces.size()) + " triangles");
      if (!(*paths)[2].empty()) {
        ordered_json j;
        j["gwsim"] = "surface";
        j["input"] = (*paths)[0];
        j["frame"] = geometry::to_string(cli->options.output_frame);
        j["surface"] = surface_summary(surface);
        j["timings_s"] = progress.timings();
        write_json((*paths)[2], j);
      }
      return print_done("surface: " + std::to_string(surface.faces.size()) + " triangles -> " + (*paths)[1]);
    };
  });
}

void add_centerline_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<PipelineCli>();
  auto paths = std::make_shared<std::array<std::string, 4>>();  // input, out, summary, input frame
  (*paths)[3] = "lps";
  auto* cmd = app.add_subcommand("centerline",
                                 "Surface -> centerline graph (CGAL mean-curvature-flow skeleton; branches, "
                                 "bifurcations, ends, a radius per node)");
  cmd->add_option("surface", (*paths)[0], "Vessel surface (.stl .obj .ply .off .vtp), closed or with open ends")
      ->required();
  cmd->add_option("--out", (*paths)[1], "Centerline to write (.vtp or .json)")->required();
  cmd->add_option("--input-frame", (*paths)[3], "Frame of the surface file: lps or ras")->capture_default_str();
  cmd->add_option("--frame", cli->frame, "Frame to write: lps or ras")->capture_default_str();
  cmd->add_option("--summary", (*paths)[2], "Also write a JSON summary here");
  cli->add_centerline_to(*cmd);
  cmd->callback([&slot, cli, paths] {
    slot.run = [&slot, cli, paths] {
      cli->finish();
      auto& progress = slot.progress;
      progress.begin("read");
      geometry::MeshReadOptions ro;
      ro.file_frame = geometry::parse_frame((*paths)[3], "--input-frame");
      const TriangleMesh surface = geometry::read_mesh((*paths)[0], ro);
      progress.end(std::to_string(surface.faces.size()) + " triangles");
      progress.begin("centerline");
      const Centerline centerline = geometry::centerline_from_surface(surface, cli->options.centerline);
      geometry::CenterlineWriteOptions wo;
      wo.file_frame = cli->options.output_frame;
      geometry::write_centerline((*paths)[1], centerline, wo);
      progress.end(std::to_string(centerline.branches.size()) + " branches");
      if (!(*paths)[2].empty()) {
        ordered_json j;
        j["gwsim"] = "centerline";
        j["input"] = (*paths)[0];
        j["frame"] = geometry::to_string(cli->options.output_frame);
        j["centerline"] = centerline_summary(centerline);
        j["timings_s"] = progress.timings();
        write_json((*paths)[2], j);
      }
      return print_done("centerline: " + std::to_string(centerline.branches.size()) + " branches -> " + (*paths)[1]);
    };
  });
}

void add_pipeline_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<PipelineCli>();
  auto out = std::make_shared<std::string>();
  auto* cmd = app.add_subcommand("pipeline",
                                 "CT in (a file or a folder), mask + surface + centerline + JSON summary + render out");
  cmd->add_option("input", cli->options.input, "Volume file or DICOM / slice-stack folder")->required();
  cmd->add_option("--out", *out, "Output folder")->required();
  cli->add_to(*cmd);
  cmd->callback([&slot, cli, out] {
    slot.run = [&slot, cli, out] {
      cli->finish();
      StagedOutput staged(*out);
      const auto products = run_pipeline(cli->options, staged, slot.progress);
      staged.commit();
      return print_done("pipeline: " + std::to_string(products.surface.faces.size()) + " triangles, " +
                        std::to_string(products.centerline.branches.size()) + " centerline branches -> " + *out);
    };
  });
}

void add_demo_command(CLI::App& app, CommandSlot& slot) {
  auto cli = std::make_shared<PhantomCli>();
  auto out = std::make_shared<std::string>("demo-out");
  auto* cmd = app.add_subcommand("demo",
                                 "Generate the CT phantom and run the whole pipeline on its slice stack, checking every "
                                 "stage against the phantom's known answers");
  cmd->add_option("--out", *out, "Output folder")->capture_default_str();
  add_phantom_options(cmd, *cli);
  cmd->callback([&slot, cli, out] {
    slot.run = [&slot, cli, out] {
      auto& progress = slot.progress;
      StagedOutput staged(*out);
      ordered_json phantom_summary;
      const fs::path phantom_dir = staged.file("phantom");
      cli->formats = {"stack", "mha"};
      const auto phantom = write_phantom(*cli, phantom_dir, progress, phantom_summary);

      PipelineOptions options;
      options.input = phantom_dir / PhantomFiles::slice_stack;
      options.references.mask = phantom_dir / PhantomFiles::truth_mask;
      options.references.centerline = phantom_dir / PhantomFiles::centerline_json;
      StagedOutput pipeline_out(staged.file("pipeline"));
      auto products = run_pipeline(options, pipeline_out, progress);

      // Quality against the analytic model: the wall and the axis are known exactly.
      double sum = 0, worst = 0;
      for (const auto& v : products.surface.vertices) {
        const double d = std::abs(phantom.model.signed_distance(v));
        sum += d;
        worst = std::max(worst, d);
      }
      const auto axis = distance_to(products.centerline, phantom.centerline);
      ordered_json quality;
      quality["dice"] = products.summary["segmentation"]["dice_vs_reference"];
      quality["surface_to_analytic_wall_mm"] = {
          {"mean", sum / std::max<std::size_t>(1, products.surface.vertices.size())}, {"max", worst}};
      quality["centerline_to_analytic_axis_mm"] = {{"mean", axis.mean_mm}, {"median", axis.median_mm}, {"max", axis.max_mm}};
      quality["centerline_branches"] = {{"found", products.centerline.branches.size()},
                                        {"analytic", phantom.centerline.branches.size()}};
      quality["voxel_mm"] = cli->spacing_mm;
      products.summary["quality_vs_phantom"] = quality;
      write_json(pipeline_out.file("summary.json"), products.summary);
      pipeline_out.commit();

      // Insertions: from the trunk's end into each daughter branch, steered by the centerline.
      ordered_json insertions = demo_insertions(phantom, products, staged, progress);

      ordered_json demo;
      demo["gwsim"] = "demo";
      demo["insertions"] = insertions;
      demo["phantom"] = "phantom/phantom.json";
      demo["pipeline"] = "pipeline/summary.json";
      demo["quality_vs_phantom"] = quality;
      demo["timings_s"] = progress.timings();
      write_json(staged.file("demo.json"), demo);
      staged.commit();
      std::printf("demo: Dice %.3f, surface %.3f mm mean from the analytic wall, centerline %.3f mm mean from the axis\n",
                  quality["dice"].is_number() ? quality["dice"].get<double>() : -1.0,
                  quality["surface_to_analytic_wall_mm"]["mean"].get<double>(), axis.mean_mm);
      for (const auto& ins : insertions)
        std::printf("demo: insertion into the %s branch: %s, %.1f mm reached%s\n", ins["branch"].get<std::string>().c_str(),
                    ins["reached_target"].get<bool>() ? "target reached" : "target not reached",
                    ins["reached_depth_mm"].get<double>(),
                    ins["verdict"] == "blocked" ? (" (" + ins["message"].get<std::string>() + ")").c_str() : "");
      std::printf("demo: outputs in %s (pipeline/render.png, pipeline/summary.json, navigate-*/render.png)\n", out->c_str());
      return 0;
    };
  });
}

}  // namespace gwsim::app
