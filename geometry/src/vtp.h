#pragma once
// Private: VTK XML PolyData (.vtp) reading and writing, shared by mesh and centerline I/O.

#include "io_detail.h"

#include <Eigen/Core>

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

namespace gwsim::geometry::io_detail {

/// One cell block (Verts, Lines, Strips or Polys): VTK's end offsets + point ids.
struct VtpCells {
  std::vector<std::int64_t> offsets;       ///< one per cell: end of the cell in connectivity
  std::vector<std::int64_t> connectivity;  ///< point ids, validated < number of points
  std::size_t size() const { return offsets.size(); }
  std::size_t begin(std::size_t cell) const { return cell == 0 ? 0 : static_cast<std::size_t>(offsets[cell - 1]); }
  std::size_t end(std::size_t cell) const { return static_cast<std::size_t>(offsets[cell]); }
};

struct VtpArray {
  std::string name;
  int components = 1;
  std::vector<double> values;  ///< tuples * components
};

struct VtpPolyData {
  std::vector<Eigen::Vector3d> points;
  VtpCells verts, lines, strips, polys;  ///< all pieces concatenated, ids offset per piece
  std::vector<VtpArray> point_data;      ///< numeric arrays only (strings skipped)
  std::string variant;                   ///< "ascii", "binary", "appended-raw", ... "+zlib"
};

/// Parses a whole .vtp file. Throws InvalidInputError naming `path` for anything malformed.
VtpPolyData read_vtp(const fs::path& path, const std::vector<std::uint8_t>& bytes, bool read_point_data);

struct VtpWriteInput {
  const std::vector<Eigen::Vector3d>* points = nullptr;  ///< already in the file frame
  const VtpCells* cells = nullptr;
  bool cells_are_lines = false;  ///< Lines (centerlines) instead of Polys (meshes)
  struct PointArray {
    std::string name;
    const std::vector<double>* values;  ///< one per point
  };
  std::vector<PointArray> point_data;
  struct CellArray {
    std::string name;
    std::vector<std::int32_t> values;  ///< one per cell
  };
  std::vector<CellArray> cell_data;
};

/// Writes VTK XML PolyData 1.0 (header_type UInt32, LittleEndian, Int64 cells, Float64 or
/// Float32 points), base64 binary (optionally zlib) or ascii.
void write_vtp(std::ostream& out, const VtpWriteInput& in, FileEncoding encoding, bool zlib, bool double_points);

}  // namespace gwsim::geometry::io_detail
