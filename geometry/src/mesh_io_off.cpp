// Object File Format (Geomview OFF, also COFF/NOFF/CNOFF/STOFF: extra per-vertex values skipped).
#include "io_detail.h"

#include <ostream>

namespace gwsim::geometry::io_detail {

namespace {

// Next non-empty line with comments removed.
bool next_content_line(LineReader& lines, std::string_view& line) {
  while (lines.next(line)) {
    if (const auto hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
    Tokens t(line);
    std::string_view tok;
    if (t.next(tok)) return true;
  }
  return false;
}

}  // namespace

TriangleMesh read_off(const fs::path& path, const std::vector<std::uint8_t>& bytes, const MeshReadOptions& options,
                      MeshReadReport& report) {
  report.variant = "ascii";
  const char* text = reinterpret_cast<const char*>(bytes.data());
  LineReader lines(text, text + bytes.size());
  std::string_view line, tok;
  if (!next_content_line(lines, line)) fail(path, "empty file, expected an 'OFF' header");
  Tokens head(line);
  head.next(tok);
  {
    std::string_view kw = tok;
    if (kw.size() >= 2 && kw.substr(0, 2) == "ST") kw.remove_prefix(2);
    if (!kw.empty() && kw.front() == 'C') kw.remove_prefix(1);
    if (!kw.empty() && kw.front() == 'N') kw.remove_prefix(1);
    if (kw != "OFF") fail(path, "bad OFF header '" + std::string(tok) + "' (expected OFF, COFF, NOFF or CNOFF)");
  }
  // The counts may follow the keyword on the same line.
  std::int64_t counts[3] = {0, 0, 0};
  int have = 0;
  Tokens* src = &head;
  Tokens next_line_tokens{std::string_view()};
  while (have < 3) {
    if (!src->next(tok)) {
      if (have >= 2) break;  // the edge count is optional in practice
      if (!next_content_line(lines, line)) fail(path, "truncated OFF header: missing vertex/face counts");
      next_line_tokens = Tokens(line);
      src = &next_line_tokens;
      continue;
    }
    if (tok == "BINARY") fail(path, "binary OFF is not supported");
    if (!parse_int(tok, counts[have]) || counts[have] < 0) fail(path, "bad count '" + std::string(tok) + "' in OFF header");
    ++have;
  }
  const std::uint64_t nv = static_cast<std::uint64_t>(counts[0]), nf = static_cast<std::uint64_t>(counts[1]);
  // Each vertex line holds at least "0 0 0\n" (6 bytes), each face line at least "0\n".
  check_count(path, nv, 6, lines.remaining_bytes() + 1, "vertices");
  check_count(path, nf, 2, lines.remaining_bytes() + 1 - 6 * nv, "faces");
  if (nv > static_cast<std::uint64_t>(INT32_MAX)) fail(path, "too many vertices");
  TriangleMesh mesh;
  mesh.vertices.resize(nv);
  for (std::uint64_t i = 0; i < nv; ++i) {
    if (!next_content_line(lines, line))
      fail(path, "truncated OFF: " + std::to_string(i) + " of " + std::to_string(nv) + " vertices");
    Tokens t(line);
    for (int c = 0; c < 3; ++c)
      if (!t.next(tok) || !parse_double(tok, mesh.vertices[i][c]))
        fail(path, "line " + std::to_string(lines.line_number()) + ": vertex needs three numbers");
    check_finite(path, mesh.vertices[i], i);
  }
  FaceBuilder faces(path, mesh, report);
  mesh.faces.reserve(nf);
  std::vector<std::int64_t> idx;
  for (std::uint64_t f = 0; f < nf; ++f) {
    if (!next_content_line(lines, line))
      fail(path, "truncated OFF: " + std::to_string(f) + " of " + std::to_string(nf) + " faces");
    Tokens t(line);
    std::int64_t n = 0;
    if (!t.next(tok) || !parse_int(tok, n) || n < 0)
      fail(path, "line " + std::to_string(lines.line_number()) + ": bad face corner count");
    if (static_cast<std::uint64_t>(n) > line.size())
      fail(path, "line " + std::to_string(lines.line_number()) + ": face declares " + std::to_string(n) +
                     " corners but the line is too short");
    idx.resize(static_cast<std::size_t>(n));
    for (std::int64_t k = 0; k < n; ++k)
      if (!t.next(tok) || !parse_int(tok, idx[k]))
        fail(path, "line " + std::to_string(lines.line_number()) + ": face has fewer indices than its count " +
                       std::to_string(n));
    faces.add(idx.data(), idx.size(), nv, f);
  }
  faces.finish();
  (void)options;
  return mesh;
}

void write_off(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
               const MeshWriteOptions& options) {
  out << "OFF\n# gwsim triangle mesh (mm, " << to_string(options.file_frame) << ")\n";
  out << positions.size() << ' ' << mesh.faces.size() << " 0\n";
  for (const auto& p : positions)
    out << format_double(p.x()) << ' ' << format_double(p.y()) << ' ' << format_double(p.z()) << '\n';
  for (const auto& f : mesh.faces) out << "3 " << f[0] << ' ' << f[1] << ' ' << f[2] << '\n';
}

}  // namespace gwsim::geometry::io_detail
