// Mesh I/O dispatch, frame conversion, validation and the shared face builder.
#include "gwsim/geometry/mesh_io.h"

#include "gwsim/core/file_util.h"
#include "io_detail.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <ostream>

namespace gwsim::geometry {

Frame parse_frame(const std::string& text, const std::string& field) {
  std::string up = text;
  std::transform(up.begin(), up.end(), up.begin(), [](unsigned char c) { return std::toupper(c); });
  if (up == "LPS") return Frame::LPS;
  if (up == "RAS") return Frame::RAS;
  throw InvalidInputError(field, "unknown frame '" + text + "' (expected LPS or RAS)");
}

const char* to_string(MeshFormat format) {
  switch (format) {
    case MeshFormat::STL: return "stl";
    case MeshFormat::OBJ: return "obj";
    case MeshFormat::PLY: return "ply";
    case MeshFormat::OFF: return "off";
    case MeshFormat::VTP: return "vtp";
    case MeshFormat::Auto: break;
  }
  return "auto";
}

MeshFormat mesh_format_from_path(const std::filesystem::path& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".stl") return MeshFormat::STL;
  if (ext == ".obj") return MeshFormat::OBJ;
  if (ext == ".ply") return MeshFormat::PLY;
  if (ext == ".off") return MeshFormat::OFF;
  if (ext == ".vtp") return MeshFormat::VTP;
  throw InvalidInputError(path.string(), "unknown mesh format '" + ext +
                                             "' (expected .stl, .obj, .ply, .off or .vtp)");
}

TriangleMesh read_mesh(const std::filesystem::path& path, const MeshReadOptions& options, MeshReadReport* report) {
  const MeshFormat format = options.format == MeshFormat::Auto ? mesh_format_from_path(path) : options.format;
  const std::vector<std::uint8_t> bytes = read_file_bytes(path, options.max_file_bytes);
  MeshReadReport local;
  MeshReadReport& rep = report ? *report : local;
  rep = MeshReadReport{};
  rep.format = format;
  TriangleMesh mesh;
  switch (format) {
    case MeshFormat::STL: mesh = io_detail::read_stl(path, bytes, options, rep); break;
    case MeshFormat::OBJ: mesh = io_detail::read_obj(path, bytes, options, rep); break;
    case MeshFormat::PLY: mesh = io_detail::read_ply(path, bytes, options, rep); break;
    case MeshFormat::OFF: mesh = io_detail::read_off(path, bytes, options, rep); break;
    case MeshFormat::VTP: mesh = io_detail::read_vtp_mesh(path, bytes, options, rep); break;
    case MeshFormat::Auto: break;
  }
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    io_detail::check_finite(path, mesh.vertices[i], i);
    mesh.vertices[i] = to_lps(options.file_frame, mesh.vertices[i]);
  }
  return mesh;
}

void write_mesh(const std::filesystem::path& path, const TriangleMesh& mesh, const MeshWriteOptions& options) {
  const MeshFormat format = options.format == MeshFormat::Auto ? mesh_format_from_path(path) : options.format;
  const std::size_t nv = mesh.vertices.size();
  if (nv > static_cast<std::size_t>(INT32_MAX))
    throw InvalidInputError(path.string(), "mesh has too many vertices to write");
  for (std::size_t f = 0; f < mesh.faces.size(); ++f)
    for (const auto v : mesh.faces[f])
      if (v < 0 || static_cast<std::size_t>(v) >= nv)
        throw InvalidInputError(path.string(), "cannot write mesh: face " + std::to_string(f) + " references vertex " +
                                                   std::to_string(v) + " of " + std::to_string(nv));
  for (const auto& a : mesh.vertex_arrays)
    if (a.values.size() != nv)
      throw InvalidInputError(path.string(), "cannot write mesh: vertex array '" + a.name + "' has " +
                                                 std::to_string(a.values.size()) + " values for " +
                                                 std::to_string(nv) + " vertices");
  std::vector<Eigen::Vector3d> positions(nv);
  for (std::size_t i = 0; i < nv; ++i) {
    const auto& p = mesh.vertices[i];
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z()))
      throw InvalidInputError(path.string(), "cannot write mesh: vertex " + std::to_string(i) + " is not finite");
    positions[i] = from_lps(options.file_frame, p);
  }
  write_file_atomically(path, [&](std::ostream& out) {
    switch (format) {
      case MeshFormat::STL: io_detail::write_stl(out, mesh, positions, options); break;
      case MeshFormat::OBJ: io_detail::write_obj(out, mesh, positions, options); break;
      case MeshFormat::PLY: io_detail::write_ply(out, mesh, positions, options); break;
      case MeshFormat::OFF: io_detail::write_off(out, mesh, positions, options); break;
      case MeshFormat::VTP: io_detail::write_vtp_mesh(out, mesh, positions, options); break;
      case MeshFormat::Auto: break;
    }
  });
}

namespace io_detail {

std::string format_double(double v) {
  char buf[40];
  const auto res = std::to_chars(buf, buf + sizeof(buf), v);  // shortest round-trip form
  return std::string(buf, res.ptr);
}

std::string format_float(float v) {
  char buf[40];
  const auto res = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, res.ptr);
}

void FaceBuilder::add(const std::int64_t* indices, std::size_t n, std::size_t vertex_count,
                      std::size_t face_number) {
  for (std::size_t i = 0; i < n; ++i)
    if (indices[i] < 0 || static_cast<std::uint64_t>(indices[i]) >= vertex_count)
      fail(path_, "face " + std::to_string(face_number) + " references vertex " + std::to_string(indices[i]) +
                      " but there are " + std::to_string(vertex_count) + " vertices (index out of range)");
  // Drop repeated corners (cyclically consecutive) before deciding whether the face is degenerate.
  ring_.clear();
  for (std::size_t i = 0; i < n; ++i)
    if (ring_.empty() || ring_.back() != indices[i]) ring_.push_back(indices[i]);
  while (ring_.size() > 1 && ring_.front() == ring_.back()) ring_.pop_back();
  auto degenerate = [&]() {
    if (report_.degenerate_faces_skipped++ == 0) first_degenerate_ = face_number;
  };
  if (ring_.size() < 3) {
    degenerate();
    return;
  }
  if (ring_.size() > 3) ++report_.polygons_triangulated;
  for (std::size_t i = 1; i + 1 < ring_.size(); ++i) {
    const std::int64_t a = ring_[0], b = ring_[i], c = ring_[i + 1];
    if (a == b || b == c || a == c) {  // a polygon that revisits a corner
      degenerate();
      continue;
    }
    mesh_.faces.push_back({static_cast<std::int32_t>(a), static_cast<std::int32_t>(b), static_cast<std::int32_t>(c)});
  }
}

void FaceBuilder::finish() {
  if (report_.degenerate_faces_skipped > 0)
    report_.warnings.push_back("skipped " + std::to_string(report_.degenerate_faces_skipped) +
                               " degenerate face(s) with fewer than 3 distinct vertices (first: face " +
                               std::to_string(first_degenerate_) + ")");
}

}  // namespace io_detail
}  // namespace gwsim::geometry
