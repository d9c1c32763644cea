// Wavefront OBJ: "v x y z" and "f" records; everything else (vt, vn, g, o, s, usemtl, l...) ignored.
#include "io_detail.h"

#include <ostream>

namespace gwsim::geometry::io_detail {

TriangleMesh read_obj(const fs::path& path, const std::vector<std::uint8_t>& bytes, const MeshReadOptions& options,
                      MeshReadReport& report) {
  report.variant = "ascii";
  TriangleMesh mesh;
  const char* text = reinterpret_cast<const char*>(bytes.data());
  LineReader lines(text, text + bytes.size());
  // Faces may in principle name vertices defined further down: resolve them at the end.
  std::vector<std::int64_t> corners;       // 0-based
  std::vector<std::size_t> face_start{0};  // into corners
  std::vector<std::size_t> face_line;
  std::string joined;
  std::string_view line, tok;
  while (lines.next(line)) {
    // A trailing backslash continues the record on the next line.
    if (!line.empty() && line.back() == '\\') {
      joined.assign(line.substr(0, line.size() - 1));
      std::string_view more;
      while (lines.next(more)) {
        if (!more.empty() && more.back() == '\\') {
          joined.append(more.substr(0, more.size() - 1));
          continue;
        }
        joined.append(" ").append(more);
        break;
      }
      line = joined;
    }
    if (const auto hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
    Tokens t(line);
    if (!t.next(tok)) continue;
    const auto where = [&]() { return "line " + std::to_string(lines.line_number()); };
    if (tok == "v") {
      Eigen::Vector3d p;
      for (int c = 0; c < 3; ++c)
        if (!t.next(tok) || !parse_double(tok, p[c])) fail(path, where() + ": 'v' needs three numbers");
      check_finite(path, p, mesh.vertices.size());
      mesh.vertices.push_back(p);
    } else if (tok == "f") {
      while (t.next(tok)) {
        const std::string_view first = tok.substr(0, tok.find('/'));
        std::int64_t idx = 0;
        if (!parse_int(first, idx)) fail(path, where() + ": bad face corner '" + std::string(tok) + "'");
        if (idx == 0) fail(path, where() + ": face index 0 (OBJ indices start at 1)");
        // Negative indices count back from the last vertex defined so far.
        corners.push_back(idx > 0 ? idx - 1 : static_cast<std::int64_t>(mesh.vertices.size()) + idx);
      }
      face_start.push_back(corners.size());
      face_line.push_back(lines.line_number());
    }
  }
  FaceBuilder faces(path, mesh, report);
  mesh.faces.reserve(face_line.size());
  for (std::size_t f = 0; f + 1 < face_start.size(); ++f) {
    const std::size_t n = face_start[f + 1] - face_start[f];
    for (std::size_t k = face_start[f]; k < face_start[f + 1]; ++k)
      if (corners[k] < 0 || static_cast<std::size_t>(corners[k]) >= mesh.vertices.size())
        fail(path, "line " + std::to_string(face_line[f]) + ": face " + std::to_string(f) + " references vertex " +
                       std::to_string(corners[k] + 1) + " (1-based) but there are " +
                       std::to_string(mesh.vertices.size()) + " vertices (index out of range)");
    faces.add(corners.data() + face_start[f], n, mesh.vertices.size(), f);
  }
  faces.finish();
  return mesh;
}

void write_obj(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
               const MeshWriteOptions& options) {
  out << "# gwsim triangle mesh (mm, " << to_string(options.file_frame) << ")\n";
  std::string line;
  for (const auto& p : positions) {
    line = "v " + format_double(p.x()) + " " + format_double(p.y()) + " " + format_double(p.z()) + "\n";
    out << line;
  }
  for (const auto& f : mesh.faces)
    out << "f " << (f[0] + 1) << ' ' << (f[1] + 1) << ' ' << (f[2] + 1) << '\n';
}

}  // namespace gwsim::geometry::io_detail
