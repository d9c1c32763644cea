#pragma once
// Centerline readers and writers: VTK XML PolyData (.vtp, VMTK's format), gwsim JSON (.json)
// and 3D Slicer markup curves (.mrk.json). In memory positions are LPS, millimetres.
//
// gwsim centerline JSON (written by write_centerline, read by read_centerline):
//   {
//     "format": "gwsim-centerline", "version": 1,
//     "frame": "LPS" | "RAS",          // frame of every position_mm below
//     "units": "mm",
//     "nodes": [ {"position_mm": [x, y, z], "radius_mm": r}, ... ],
//     "branches": [ {"name": "LCCA", "nodes": [i0, i1, ...]}, ... ],  // indices into nodes, >= 2
//     "end_nodes": [ ... ],            // degree-1 node indices (informational, recomputed on read)
//     "bifurcation_nodes": [ ... ]     // degree >= 3 node indices (informational)
//   }
// Doubles are written with round-trip precision, so JSON round trips are exact.

#include "gwsim/core/centerline.h"
#include "gwsim/geometry/frame.h"
#include "gwsim/geometry/mesh_io.h"

#include <cstdint>
#include <filesystem>
#include <string>

namespace gwsim::geometry {

/// Centerline file formats. `Auto`: ".mrk.json" -> SlicerMarkups, ".json" -> Json,
/// ".vtp" -> VTP (case-insensitive).
enum class CenterlineFormat { Auto, VTP, Json, SlicerMarkups };

/// "vtp", "json", "mrk.json" ("auto" for Auto).
const char* to_string(CenterlineFormat format);

/// Format for a path's extension; throws gwsim::InvalidInputError for any other extension.
CenterlineFormat centerline_format_from_path(const std::filesystem::path& path);

struct CenterlineReadOptions {
  CenterlineFormat format = CenterlineFormat::Auto;
  /// Frame of the file's coordinates when the file does not say: VTP always (VMTK writes RAS
  /// when its input surface was RAS: pass Frame::RAS then), gwsim JSON without "frame",
  /// Slicer markups without "coordinateSystem". Files that state their frame are obeyed.
  Frame file_frame = Frame::LPS;
  /// VTP: points closer than this (mm), or the same point id, are one graph node.
  double merge_tolerance_mm = 1e-6;
  /// VTP: point array holding the radius (mm); radius 0 where absent.
  std::string radius_array = "MaximumInscribedSphereRadius";
  std::uint64_t max_file_bytes = std::uint64_t{1} << 32;  ///< refuse larger files (4 GiB)
};

/// Reads a centerline graph (positions converted to LPS, mm).
///
/// VTP (VMTK centerlines, vmtkbranchextractor output, gwsim's own VTP): every cell of Lines is a
/// polyline (Verts, Polys and Strips are ignored). Points
/// with the same id or within `merge_tolerance_mm` become one node, consecutive repeats are
/// dropped, and the union of all line edges forms a graph. Branches are the maximal paths
/// between nodes of degree != 2, directed and ordered as the input lines first traverse them.
/// So VMTK's source-to-target lines, which repeat the trunk points, become one trunk branch
/// that ends at a bifurcation node where the lines separate, plus one branch per outlet;
/// tract boundaries that only split a line (same position) disappear. Branch names are empty.
///
/// Json: gwsim's own schema (above). SlicerMarkups: every markup in "markups" with at least two
/// control points becomes one branch; positions from controlPoints[].position in
/// "coordinateSystem" (LPS or RAS); radius from the "Radius" measurement's controlPointValues
/// when present (as Slicer's Extract Centerline writes it), else 0. Branch name: the markup's
/// "name" if present, else the file name without ".mrk.json" and without the text up to the
/// last " - " ("Centerline curve - LCCA.mrk.json" -> "LCCA").
///
/// Throws gwsim::InvalidInputError naming the file for malformed content (bad JSON, missing
/// fields, node index out of range, NaN positions, a branch with fewer than 2 nodes, VTP
/// errors as in read_mesh, no lines); gwsim::IoError when the file cannot be opened.
Centerline read_centerline(const std::filesystem::path& path, const CenterlineReadOptions& options = {});

struct CenterlineWriteOptions {
  CenterlineFormat format = CenterlineFormat::Auto;  ///< SlicerMarkups is not writable
  Frame file_frame = Frame::LPS;                     ///< frame to write positions in
  FileEncoding encoding = FileEncoding::Binary;      ///< VTP data arrays: base64 binary or ascii
};

/// Writes a centerline atomically.
/// VTP: one Points entry per node (Float64, in `file_frame`), one Lines cell per branch
/// (its node indices: bifurcation nodes are shared point ids), point array
/// MaximumInscribedSphereRadius (mm, Float64), cell arrays BranchId and CenterlineIds
/// (both the branch index, Int32). Names are not stored in VTP: use JSON to keep them.
/// Json: the schema above, in `file_frame`.
/// Throws gwsim::InvalidInputError for a node index out of range, a branch with fewer than two
/// nodes, non-finite values, or an unsupported format; gwsim::IoError when writing fails.
void write_centerline(const std::filesystem::path& path, const Centerline& centerline,
                      const CenterlineWriteOptions& options = {});

}  // namespace gwsim::geometry
