// Triangle meshes from / to VTK XML PolyData: Polys (fan-triangulated) and Strips.
#include "vtp.h"

namespace gwsim::geometry::io_detail {

TriangleMesh read_vtp_mesh(const fs::path& path, const std::vector<std::uint8_t>& bytes,
                           const MeshReadOptions& options, MeshReadReport& report) {
  VtpPolyData pd = read_vtp(path, bytes, options.read_vertex_arrays);
  report.variant = pd.variant;
  if (pd.points.size() > static_cast<std::size_t>(INT32_MAX)) fail(path, "too many points");
  TriangleMesh mesh;
  mesh.vertices = std::move(pd.points);
  for (auto& a : pd.point_data)
    if (a.components == 1) mesh.vertex_arrays.push_back({a.name, std::move(a.values)});
  FaceBuilder faces(path, mesh, report);
  const std::size_t nv = mesh.vertices.size();
  mesh.faces.reserve(pd.polys.connectivity.size() / 3 + pd.strips.connectivity.size());
  std::size_t face_number = 0;
  for (std::size_t c = 0; c < pd.polys.size(); ++c) {
    const std::size_t b = pd.polys.begin(c), e = pd.polys.end(c);
    faces.add(pd.polys.connectivity.data() + b, e - b, nv, face_number++);
  }
  // Triangle strips: every other triangle is reversed to keep one orientation.
  for (std::size_t c = 0; c < pd.strips.size(); ++c) {
    const std::size_t b = pd.strips.begin(c), e = pd.strips.end(c);
    const std::int64_t* s = pd.strips.connectivity.data() + b;
    if (e - b < 3) {
      faces.add(s, e - b, nv, face_number++);
      continue;
    }
    for (std::size_t i = 0; i + 2 < e - b; ++i) {
      const std::int64_t tri[3] = {i % 2 ? s[i + 1] : s[i], i % 2 ? s[i] : s[i + 1], s[i + 2]};
      faces.add(tri, 3, nv, face_number++);
    }
  }
  if (pd.lines.size() + pd.verts.size() > 0)
    report.warnings.push_back("ignored " + std::to_string(pd.lines.size()) + " line and " +
                              std::to_string(pd.verts.size()) + " vertex cell(s) (not surface cells)");
  faces.finish();
  return mesh;
}

void write_vtp_mesh(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
                    const MeshWriteOptions& options) {
  VtpCells cells;
  cells.offsets.reserve(mesh.faces.size());
  cells.connectivity.reserve(mesh.faces.size() * 3);
  for (const auto& f : mesh.faces) {
    cells.connectivity.insert(cells.connectivity.end(), {f[0], f[1], f[2]});
    cells.offsets.push_back(static_cast<std::int64_t>(cells.connectivity.size()));
  }
  VtpWriteInput in;
  in.points = &positions;
  in.cells = &cells;
  for (const auto& a : mesh.vertex_arrays) in.point_data.push_back({a.name.empty() ? "scalar" : a.name, &a.values});
  write_vtp(out, in, options.encoding, options.vtp_zlib, options.double_precision);
}

}  // namespace gwsim::geometry::io_detail
