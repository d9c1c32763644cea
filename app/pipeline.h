#pragma once
// The CT-to-vessel pipeline the `pipeline` and `demo` commands run: volume -> mask -> surface ->
// centerline, with a JSON summary (counts, sizes, timings per stage, quality figures) and a render.

#include "cli_common.h"

#include <gwsim/geometry/centerline_extraction.h>
#include <gwsim/geometry/frame.h>
#include <gwsim/geometry/surface.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/segment.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>

namespace gwsim::app {

/// A reference to compare a stage's output with (ground truth or another tool's result).
struct PipelineReferences {
  std::optional<std::filesystem::path> mask;  ///< a label volume / level set on the image grid
  segmentation::LabelMaskOptions mask_rule;   ///< how to read it
  std::optional<std::filesystem::path> surface;
  geometry::Frame surface_frame = geometry::Frame::LPS;
  std::optional<std::filesystem::path> centerline;
  geometry::Frame centerline_frame = geometry::Frame::LPS;
};

struct PipelineOptions {
  std::filesystem::path input;                       ///< CT/MR volume file or folder
  segmentation::VolumeReadOptions read;
  /// Set: the input already is a label map / level set; it is turned into the mask directly.
  std::optional<segmentation::LabelMaskOptions> input_labels;
  segmentation::SegmentationOptions segmentation;
  geometry::SurfaceOptions surface;
  /// Choose the surface edge length from the voxel size (geometry::edge_for_spacing_mm) unless
  /// --edge or --triangles is given.
  bool auto_edge = true;
  geometry::CenterlineOptions centerline;
  geometry::Frame output_frame = geometry::Frame::LPS;  ///< frame of the mesh/centerline files
  bool render = true;
  PipelineReferences references;
};

/// Everything the pipeline computed (kept for the demo's further checks).
struct PipelineProducts {
  ImageVolume image;
  Mask mask;
  TriangleMesh surface;
  Centerline centerline;
  nlohmann::ordered_json summary;
};

/// Runs the pipeline, writing into `out`: mask.mha, surface.stl, surface.vtp, centerline.vtp,
/// centerline.json, render.png (when GL is available) and summary.json. Throws on invalid input.
PipelineProducts run_pipeline(const PipelineOptions& options, StagedOutput& out, Progress& progress);

/// The pipeline's command-line options: the typed options plus the text forms that need
/// parsing (vectors, frames, label rules) once CLI11 has filled them.
struct PipelineCli {
  PipelineOptions options;
  std::string window;         ///< "LOW,HIGH" (image units)
  std::string seed;           ///< "x,y,z" (mm, LPS)
  std::string frame = "lps";
  std::string input_labels;   ///< "", "nonzero", "levelset", or "1,2,3"
  std::string truth_rule = "nonzero";
  std::string reference_surface_frame = "lps";
  std::string reference_centerline_frame = "lps";
  bool no_render = false;
  bool no_fill_holes = false;
  std::string truth_mask, reference_surface, reference_centerline;
  CLI::Option* edge_option = nullptr;
  CLI::Option* triangles_option = nullptr;

  /// Registers one group of options on a subcommand.
  void add_segmentation_to(CLI::App& cmd);
  void add_surface_to(CLI::App& cmd);
  void add_centerline_to(CLI::App& cmd);
  void add_outputs_to(CLI::App& cmd);  ///< --frame, --no-render, the comparison references
  /// All of them (the pipeline).
  void add_to(CLI::App& cmd) {
    add_segmentation_to(cmd);
    add_surface_to(cmd);
    add_centerline_to(cmd);
    add_outputs_to(cmd);
  }
  /// Resolves the text forms into `options`; throws InvalidInputError naming the option.
  void finish();
};

/// Parses a label rule: "nonzero", "levelset" (value < 0 inside) or a list of labels "1,2".
segmentation::LabelMaskOptions parse_label_rule(const std::string& text, const std::string& field);

/// Quality summary of a surface: topology, size.
nlohmann::ordered_json surface_summary(const TriangleMesh& surface);
/// Summary of a centerline graph: branches, ends, bifurcations, length, radius range.
nlohmann::ordered_json centerline_summary(const Centerline& centerline);

}  // namespace gwsim::app
