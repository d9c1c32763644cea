#include "pipeline.h"

#include <gwsim/core/error.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/queries.h>
#include <gwsim/render/gl_context.h>
#include <gwsim/render/render.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace gwsim::app {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

segmentation::LabelMaskOptions parse_label_rule(const std::string& text, const std::string& field) {
  segmentation::LabelMaskOptions rule;
  if (text == "nonzero" || text.empty()) {
    rule.rule = segmentation::LabelMaskOptions::Rule::AnyNonzero;
  } else if (text == "levelset") {
    rule.rule = segmentation::LabelMaskOptions::Rule::NegativeInside;
  } else {
    rule.rule = segmentation::LabelMaskOptions::Rule::Labels;
    std::string s = text;
    std::replace(s.begin(), s.end(), ',', ' ');
    std::istringstream in(s);
    int label = 0;
    while (in >> label) rule.labels.push_back(label);
    if (rule.labels.empty() || !in.eof())
      throw InvalidInputError(field, "expected 'nonzero', 'levelset' or a list of labels like 1,2; got '" + text + "'");
  }
  return rule;
}

void PipelineCli::add_segmentation_to(CLI::App& cmd) {
  auto& seg = options.segmentation;
  cmd.add_option("--window", window, "Intensity window LOW,HIGH in image units (HU for CT); default automatic")
      ->group("Segmentation");
  cmd.add_option("--seed", seed, "Seed point x,y,z (mm, LPS) for region growing; default: largest component")
      ->group("Segmentation");
  cmd.add_option("--connectivity", seg.connectivity, "Region-growing connectivity")
      ->check(CLI::IsMember({6, 26}))
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_flag("--no-fill-holes", no_fill_holes, "Do not fill enclosed cavities")->group("Segmentation");
  cmd.add_option("--opening", seg.opening_radius_vox, "Morphological opening radius (voxels)")
      ->check(CLI::Range(0, 10))
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--closing", seg.closing_radius_vox, "Morphological closing radius (voxels)")
      ->check(CLI::Range(0, 10))
      ->capture_default_str()
      ->group("Segmentation");
  cmd.add_option("--input-labels", input_labels,
                 "The input is already a label map or level set: 'nonzero', 'levelset' (value < 0 inside) or "
                 "labels '1,2'")
      ->group("Segmentation");
}

void PipelineCli::add_surface_to(CLI::App& cmd) {
  auto& surf = options.surface;
  edge_option = cmd.add_option("--edge", surf.target_edge_mm,
                               "Surface target edge length (mm); 0: no remeshing; default: max(0.8, 1.2 x voxel size)")
                    ->check(CLI::Range(0.0, 100.0))
                    ->group("Surface");
  triangles_option = cmd.add_option("--triangles", surf.target_triangles, "Aim at about this many triangles (overrides --edge)")
                         ->group("Surface");
  cmd.add_option("--smoothing", surf.smoothing_sigma_voxels, "Gaussian smoothing of the mask (voxels)")
      ->check(CLI::Range(0.0, 5.0))
      ->capture_default_str()
      ->group("Surface");
  cmd.add_flag("--open-ends", surf.open_ends, "Cut the surface where the vessel leaves the volume")->group("Surface");
}

void PipelineCli::add_centerline_to(CLI::App& cmd) {
  auto& cl = options.centerline;
  cmd.add_option("--step", cl.step_mm, "Centerline resampling step (mm)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str()
      ->group("Centerline");
  cmd.add_option("--spur-factor", cl.spur_length_factor, "Prune end branches shorter than this x radius")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str()
      ->group("Centerline");
}

void PipelineCli::add_outputs_to(CLI::App& cmd) {
  cmd.add_option("--frame", frame, "World frame of the mesh and centerline files written: lps or ras")
      ->capture_default_str();
  cmd.add_flag("--no-render", no_render, "Do not write render.png");
  cmd.add_option("--truth-mask", truth_mask, "Reference mask/label volume on the image grid (Dice in the summary)")
      ->group("Comparison");
  cmd.add_option("--truth-rule", truth_rule, "How to read --truth-mask: nonzero, levelset, or labels 1,2")
      ->capture_default_str()
      ->group("Comparison");
  cmd.add_option("--reference-surface", reference_surface, "Reference surface (mean distance in the summary)")
      ->group("Comparison");
  cmd.add_option("--reference-surface-frame", reference_surface_frame, "Frame of --reference-surface: lps or ras")
      ->capture_default_str()
      ->group("Comparison");
  cmd.add_option("--reference-centerline", reference_centerline,
                 "Reference centerline .vtp/.json/.mrk.json (mean distance in the summary)")
      ->group("Comparison");
  cmd.add_option("--reference-centerline-frame", reference_centerline_frame,
                 "Frame of --reference-centerline (when the file does not say): lps or ras")
      ->capture_default_str()
      ->group("Comparison");
}

void PipelineCli::finish() {
  auto& seg = options.segmentation;
  if (!window.empty()) {
    std::string s = window;
    std::replace(s.begin(), s.end(), ',', ' ');
    std::istringstream in(s);
    double lo = 0, hi = 0;
    if (!(in >> lo >> hi) || !std::isfinite(lo) || !std::isfinite(hi) || lo > hi)
      throw InvalidInputError("--window", "expected LOW,HIGH with LOW <= HIGH, got '" + window + "'");
    seg.window_low = lo;
    seg.window_high = hi;
  }
  if (!seed.empty()) seg.seed_mm = parse_vec3(seed, "--seed");
  seg.fill_holes = !no_fill_holes;
  if (!input_labels.empty()) options.input_labels = parse_label_rule(input_labels, "--input-labels");
  options.output_frame = geometry::parse_frame(frame, "--frame");
  options.render = !no_render;
  options.auto_edge = !(edge_option && edge_option->count() > 0) && !(triangles_option && triangles_option->count() > 0);
  auto& refs = options.references;
  if (!truth_mask.empty()) {
    refs.mask = truth_mask;
    refs.mask_rule = parse_label_rule(truth_rule, "--truth-rule");
  }
  if (!reference_surface.empty()) {
    refs.surface = reference_surface;
    refs.surface_frame = geometry::parse_frame(reference_surface_frame, "--reference-surface-frame");
  }
  if (!reference_centerline.empty()) {
    refs.centerline = reference_centerline;
    refs.centerline_frame = geometry::parse_frame(reference_centerline_frame, "--reference-centerline-frame");
  }
}

ordered_json surface_summary(const TriangleMesh& surface) {
  const MeshTopology topo = analyze_topology(surface);
  const Box3 box = bounding_box(surface);
  ordered_json j;
  j["triangles"] = surface.faces.size();
  j["vertices"] = surface.vertices.size();
  j["watertight"] = topo.watertight();
  j["consistently_oriented"] = topo.consistently_oriented();
  j["non_manifold_edges"] = topo.non_manifold_edges;
  j["open_ends"] = topo.boundary_loops;
  j["components"] = topo.components;
  j["euler_characteristic"] = topo.euler_characteristic;
  j["area_mm2"] = surface_area(surface);
  if (topo.watertight()) j["volume_mm3"] = enclosed_volume(surface);
  j["extent_mm"] = to_json(box.extent());
  return j;
}

ordered_json centerline_summary(const Centerline& centerline) {
  ordered_json j;
  j["branches"] = centerline.branches.size();
  j["nodes"] = centerline.nodes.size();
  j["ends"] = centerline.end_nodes().size();
  j["bifurcations"] = centerline.bifurcation_nodes().size();
  j["total_length_mm"] = centerline.total_length_mm();
  double rmin = std::numeric_limits<double>::infinity(), rmax = 0;
  for (const auto& n : centerline.nodes) {
    rmin = std::min(rmin, n.radius_mm);
    rmax = std::max(rmax, n.radius_mm);
  }
  if (!centerline.nodes.empty()) j["radius_range_mm"] = {rmin, rmax};
  ordered_json lengths = ordered_json::array();
  for (std::size_t b = 0; b < centerline.branches.size(); ++b) lengths.push_back(centerline.branch_length_mm(b));
  j["branch_lengths_mm"] = lengths;
  return j;
}

namespace {

ordered_json window_json(double v) {
  return std::isfinite(v) ? ordered_json(v) : ordered_json(nullptr);
}

void write_outputs_mesh(StagedOutput& out, const TriangleMesh& surface, geometry::Frame frame) {
  geometry::MeshWriteOptions stl;
  stl.file_frame = frame;
  geometry::write_mesh(out.file("surface.stl"), surface, stl);
  geometry::MeshWriteOptions vtp = stl;
  vtp.vtp_zlib = true;
  geometry::write_mesh(out.file("surface.vtp"), surface, vtp);
}

}  // namespace

PipelineProducts run_pipeline(const PipelineOptions& options, StagedOutput& out, Progress& progress) {
  PipelineProducts products;
  ordered_json& summary = products.summary;
  summary["gwsim"] = "pipeline";
  summary["input"] = fs::absolute(options.input).string();
  summary["frame"] = geometry::to_string(options.output_frame);

  progress.begin("read");
  const auto format = segmentation::detect_volume_format(options.input);
  products.image = segmentation::read_volume(options.input, options.read);
  const auto& image = products.image;
  {
    ordered_json j;
    j["format"] = segmentation::to_string(format);
    j["dims"] = {image.dims[0], image.dims[1], image.dims[2]};
    j["spacing_mm"] = to_json(image.spacing_mm);
    j["origin_mm"] = to_json(image.origin_mm);
    const auto [lo, hi] = std::minmax_element(image.voxels.begin(), image.voxels.end());
    j["value_range"] = {*lo, *hi};
    summary["image"] = j;
  }
  progress.end(std::to_string(image.dims[0]) + "x" + std::to_string(image.dims[1]) + "x" +
               std::to_string(image.dims[2]) + " voxels");

  progress.begin("segment");
  ordered_json seg_json;
  if (options.input_labels) {
    products.mask = segmentation::mask_from_labels(image, *options.input_labels);
    seg_json["method"] = "labels";
  } else {
    auto result = segmentation::segment_lumen(image, options.segmentation);
    products.mask = std::move(result.mask);
    seg_json["method"] = options.segmentation.seed_mm ? "region growing from seed" : "largest component";
    seg_json["window"] = {window_json(result.window_low), window_json(result.window_high)};
    seg_json["window_method"] = result.window_method;
    seg_json["components_in_window"] = result.components_in_window;
    if (options.segmentation.seed_mm) seg_json["seed_mm"] = to_json(*options.segmentation.seed_mm);
    seg_json["connectivity"] = options.segmentation.connectivity;
  }
  const std::size_t voxels = count_inside(products.mask);
  seg_json["voxels"] = voxels;
  seg_json["volume_mm3"] = static_cast<double>(voxels) * products.mask.voxel_volume_mm3();
  if (voxels == 0)
    throw InvalidInputError(options.input.string(), "segmentation found no lumen voxels (try --window or --seed)");
  segmentation::write_volume(out.file("mask.mha"), products.mask);
  progress.end(std::to_string(voxels) + " lumen voxels");
  if (options.references.mask) {
    const ImageVolume truth_image = segmentation::read_volume(*options.references.mask, options.read);
    const Mask truth = segmentation::mask_from_labels(truth_image, options.references.mask_rule);
    if (truth.dims != products.mask.dims)
      throw InvalidInputError(options.references.mask->string(), "reference mask is not on the image grid");
    seg_json["dice_vs_reference"] = dice(products.mask, truth);
    // Reference segmentations often cover a region of interest only (vmtk's level set does):
    // the Dice inside the reference's bounding box, grown by 3 voxels, is the fair comparison.
    seg_json["dice_in_reference_box"] = dice_in_reference_box(products.mask, truth, 3);
  }
  summary["segmentation"] = seg_json;

  progress.begin("surface");
  geometry::SurfaceReport surface_report;
  geometry::SurfaceOptions surface_options = options.surface;
  if (options.auto_edge) surface_options.target_edge_mm = geometry::edge_for_spacing_mm(products.mask.spacing_mm);
  products.surface = geometry::surface_from_mask(products.mask, surface_options, &surface_report);
  write_outputs_mesh(out, products.surface, options.output_frame);
  ordered_json surf_json = surface_summary(products.surface);
  surf_json["edge_length_mm"] = surface_report.edge_length_mm;
  surf_json["mask_components"] = surface_report.mask_components;
  surf_json["stage_s"] = {{"preprocess", surface_report.seconds_preprocess},
                          {"mesh3", surface_report.seconds_mesh3},
                          {"remesh", surface_report.seconds_remesh}};
  if (options.references.surface) {
    geometry::MeshReadOptions ro;
    ro.file_frame = options.references.surface_frame;
    const TriangleMesh reference = geometry::read_mesh(*options.references.surface, ro);
    const auto to_ref = geometry::mesh_distance(products.surface, reference);
    const auto from_ref = geometry::mesh_distance(reference, products.surface);
    surf_json["distance_to_reference_mm"] = {{"mean", to_ref.mean_mm}, {"max", to_ref.max_mm}};
    surf_json["distance_from_reference_mm"] = {{"mean", from_ref.mean_mm}, {"max", from_ref.max_mm}};
  }
  summary["surface"] = surf_json;
  progress.end(std::to_string(products.surface.faces.size()) + " triangles");

  progress.begin("centerline");
  geometry::CenterlineReport cl_report;
  products.centerline = geometry::centerline_from_surface(products.surface, options.centerline, &cl_report);
  geometry::CenterlineWriteOptions cwo;
  cwo.file_frame = options.output_frame;
  geometry::write_centerline(out.file("centerline.vtp"), products.centerline, cwo);
  geometry::write_centerline(out.file("centerline.json"), products.centerline, cwo);
  ordered_json cl_json = centerline_summary(products.centerline);
  cl_json["spurs_pruned"] = cl_report.spurs_pruned;
  cl_json["skeleton_vertices"] = cl_report.skeleton_vertices;
  if (options.references.centerline) {
    geometry::CenterlineReadOptions ro;
    ro.file_frame = options.references.centerline_frame;
    const Centerline reference = geometry::read_centerline(*options.references.centerline, ro);
    const auto to_ref = distance_to(products.centerline, reference);
    const auto from_ref = distance_to(reference, products.centerline);
    cl_json["distance_to_reference_mm"] = {{"mean", to_ref.mean_mm}, {"median", to_ref.median_mm}, {"max", to_ref.max_mm}};
    cl_json["distance_from_reference_mm"] = {
        {"mean", from_ref.mean_mm}, {"median", from_ref.median_mm}, {"max", from_ref.max_mm}};
  }
  summary["centerline"] = cl_json;
  progress.end(std::to_string(products.centerline.branches.size()) + " branches");

  if (options.render) {
    progress.begin("render");
    try {
      render::Scene scene;
      scene.meshes.push_back({products.surface, {0.85, 0.25, 0.25}, 0.35});
      scene.centerlines.push_back({products.centerline, {0.1, 0.3, 0.9}, 2.0});
      render::RenderOptions ro;
      ro.width_px = ro.height_px = 600;
      ro.views = {render::front_view(), render::side_view(), render::top_view()};
      ro.views[0].caption = "anterior";
      ro.views[1].caption = "left lateral";
      ro.views[2].caption = "superior";
      ro.columns = 3;
      render::render_scene_png(out.file("render.png"), scene, ro);
      summary["render"] = "render.png";
      progress.end("render.png");
    } catch (const render::GlUnavailableError& e) {
      // No EGL/GL here (e.g. a machine without Mesa's drivers): the geometry is still valid.
      summary["render"] = std::string("skipped: ") + e.what();
      progress.end(std::string("skipped: ") + e.what());
    }
  }
  summary["timings_s"] = progress.timings();
  summary["peak_memory_mib"] = peak_rss_mib();
  write_json(out.file("summary.json"), summary);
  return products;
}

}  // namespace gwsim::app
