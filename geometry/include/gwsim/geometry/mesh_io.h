#pragma once
// Triangle mesh readers and writers: STL (ASCII/binary), OBJ, PLY (ASCII/binary LE/BE), OFF,
// VTK XML PolyData (.vtp). Positions are millimetres; in memory they are LPS (see frame.h).

#include "gwsim/core/mesh.h"
#include "gwsim/geometry/frame.h"

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace gwsim::geometry {

/// Mesh file formats. `Auto` picks the format from the file extension
/// (.stl, .obj, .ply, .off, .vtp; case-insensitive).
enum class MeshFormat { Auto, STL, OBJ, PLY, OFF, VTP };

/// "stl", "obj", "ply", "off", "vtp" ("auto" for Auto).
const char* to_string(MeshFormat format);

/// Format for a path's extension. Throws gwsim::InvalidInputError naming the path when the
/// extension is none of the above.
MeshFormat mesh_format_from_path(const std::filesystem::path& path);

/// How binary-capable formats store their payload.
enum class FileEncoding {
  Binary,  ///< STL binary, PLY binary_little_endian, VTP format="binary" (base64)
  Ascii,   ///< STL ascii, PLY ascii, VTP format="ascii"
};

struct MeshReadOptions {
  MeshFormat format = MeshFormat::Auto;  ///< Auto: from the extension
  Frame file_frame = Frame::LPS;         ///< frame the file's coordinates are in; RAS is flipped to LPS
  /// STL stores each triangle's corners separately: merge corners at exactly the same position
  /// into one vertex so the mesh has usable topology. (Other formats keep their own indexing.)
  bool merge_stl_vertices = true;
  /// PLY / VTP: read extra per-vertex scalar properties / point arrays into
  /// TriangleMesh::vertex_arrays (multi-component VTP arrays are skipped).
  bool read_vertex_arrays = true;
  std::uint64_t max_file_bytes = std::uint64_t{1} << 34;  ///< refuse larger files (16 GiB)
};

/// What a reader found besides the mesh. Warnings are not errors: the mesh is usable.
struct MeshReadReport {
  MeshFormat format = MeshFormat::Auto;  ///< the format actually read
  std::string variant;                   ///< e.g. "binary", "ascii", "binary_big_endian", "binary+zlib"
  std::size_t degenerate_faces_skipped = 0;  ///< faces with fewer than 3 distinct vertex indices
  std::size_t polygons_triangulated = 0;     ///< faces with more than 3 corners, fan-split
  std::size_t stl_vertices_merged = 0;       ///< STL corners merged into an existing vertex
  std::vector<std::string> warnings;         ///< human-readable, one per kind of issue
};

/// Reads a triangle mesh (mm). Polygons are fan-triangulated; faces with fewer than three
/// distinct vertex indices are dropped and counted in `report` (with a warning), unused
/// vertices are kept. The result is in LPS (converted from `options.file_frame`).
///
/// Formats: STL ascii/binary (binary is recognised by its size 84 + 50 n even when the header
/// starts with "solid"), OBJ (v, f with v, v/vt, v//vn, v/vt/vn and negative indices; other
/// records ignored), PLY ascii / binary_little_endian / binary_big_endian (any extra
/// properties and elements skipped correctly), OFF (also COFF/NOFF/CNOFF), VTP (Polys and
/// Strips; ascii, base64 binary, appended raw/base64; vtkZLibDataCompressor; UInt32/UInt64
/// headers; either byte order).
///
/// Throws gwsim::InvalidInputError (what() starts with the path) for an unknown extension, a
/// truncated file, a corrupt header, a face index out of range, a count the file is too small
/// to hold (checked before allocating), NaN / infinite coordinates; gwsim::IoError when the
/// file cannot be opened.
TriangleMesh read_mesh(const std::filesystem::path& path, const MeshReadOptions& options = {},
                       MeshReadReport* report = nullptr);

struct MeshWriteOptions {
  MeshFormat format = MeshFormat::Auto;      ///< Auto: from the extension
  Frame file_frame = Frame::LPS;             ///< frame to write coordinates in (RAS: x, y negated)
  FileEncoding encoding = FileEncoding::Binary;  ///< STL, PLY, VTP; OBJ and OFF are always text
  /// PLY and VTP: store positions as double (exact round trip) instead of float.
  /// STL always stores float; OBJ and OFF print 17 significant digits (exact).
  bool double_precision = true;
  bool vtp_zlib = false;  ///< VTP binary: compress arrays with vtkZLibDataCompressor
};

/// Writes a triangle mesh atomically (a temporary beside `path`, renamed on success).
/// PLY writes `mesh.vertex_arrays` as extra vertex properties (double), VTP as point arrays
/// (Float64) so ParaView / 3D Slicer / VMTK show them; STL, OBJ and OFF drop them.
/// VTP output is VTK XML PolyData version 1.0, header_type UInt32, LittleEndian, Int64
/// connectivity/offsets. Binary STL uses a header that does not start with "solid".
/// Throws gwsim::InvalidInputError for an unknown extension, a face index out of range,
/// non-finite coordinates, or a vertex array whose size differs from the vertex count;
/// gwsim::IoError when the file cannot be written (the old file, if any, is left untouched).
void write_mesh(const std::filesystem::path& path, const TriangleMesh& mesh,
                const MeshWriteOptions& options = {});

}  // namespace gwsim::geometry
