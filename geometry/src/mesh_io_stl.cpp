// STL: binary (80-byte header, uint32 count, 50 bytes per triangle) and ASCII.
#include "io_detail.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <ostream>
#include <unordered_map>

namespace gwsim::geometry::io_detail {

namespace {

struct PositionKey {
  double x, y, z;
  bool operator==(const PositionKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct PositionHash {
  std::size_t operator()(const PositionKey& k) const {
    auto bits = [](double v) {
      if (v == 0.0) v = 0.0;  // -0 and +0 are the same position
      std::uint64_t b;
      std::memcpy(&b, &v, sizeof b);
      return b;
    };
    std::uint64_t h = bits(k.x) * 0x9E3779B97F4A7C15ull;
    h ^= bits(k.y) + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    h ^= bits(k.z) + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    return static_cast<std::size_t>(h);
  }
};

/// Collects STL corners, merging exactly coincident ones when asked.
class CornerPool {
 public:
  CornerPool(const fs::path& path, TriangleMesh& mesh, MeshReadReport& report, bool merge, std::size_t expected)
      : path_(path), mesh_(mesh), report_(report), merge_(merge) {
    if (merge_) index_.reserve(expected);
  }
  std::int64_t add(const Eigen::Vector3d& p) {
    check_finite(path_, p, corners_++);
    if (merge_) {
      const auto [it, inserted] =
          index_.try_emplace(PositionKey{p.x(), p.y(), p.z()}, static_cast<std::int64_t>(mesh_.vertices.size()));
      if (!inserted) {
        ++report_.stl_vertices_merged;
        return it->second;
      }
    }
    if (mesh_.vertices.size() >= static_cast<std::size_t>(INT32_MAX)) fail(path_, "too many vertices");
    mesh_.vertices.push_back(p);
    return static_cast<std::int64_t>(mesh_.vertices.size() - 1);
  }

 private:
  const fs::path& path_;
  TriangleMesh& mesh_;
  MeshReadReport& report_;
  bool merge_;
  std::size_t corners_ = 0;
  std::unordered_map<PositionKey, std::int64_t, PositionHash> index_;
};

bool starts_with_solid(const std::vector<std::uint8_t>& bytes) {
  std::size_t i = 0;
  while (i < bytes.size() && is_space(static_cast<char>(bytes[i]))) ++i;
  static const char kSolid[] = "solid";
  for (std::size_t k = 0; k < 5; ++k, ++i)
    if (i >= bytes.size() || std::tolower(bytes[i]) != kSolid[k]) return false;
  return true;
}

// ASCII STL is plain text: a NUL or other control byte in the first kilobyte means binary.
bool looks_like_text(const std::vector<std::uint8_t>& bytes) {
  const std::size_t n = std::min<std::size_t>(bytes.size(), 1024);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned c = bytes[i];
    if (c < 0x20 && c != '\n' && c != '\r' && c != '\t' && c != '\f' && c != '\v') return false;
  }
  return true;
}

TriangleMesh read_binary_stl(const fs::path& path, const std::vector<std::uint8_t>& bytes,
                             const MeshReadOptions& options, MeshReadReport& report) {
  const std::uint64_t count = load<std::uint32_t>(bytes.data() + 80, false);
  const std::uint64_t needed = 84 + 50 * count;
  if (needed > bytes.size())
    fail(path, "truncated binary STL: header declares " + std::to_string(count) + " triangles (" +
                   std::to_string(needed) + " bytes) but the file has " + std::to_string(bytes.size()) + " bytes");
  if (needed < bytes.size())
    report.warnings.push_back("ignored " + std::to_string(bytes.size() - needed) +
                              " bytes after the last triangle of the binary STL");
  report.variant = "binary";
  TriangleMesh mesh;
  mesh.faces.reserve(count);
  mesh.vertices.reserve(options.merge_stl_vertices ? count / 2 + 3 : 3 * count);
  CornerPool pool(path, mesh, report, options.merge_stl_vertices, count / 2 + 3);
  FaceBuilder faces(path, mesh, report);
  for (std::uint64_t t = 0; t < count; ++t) {
    const std::uint8_t* rec = bytes.data() + 84 + 50 * t + 12;  // skip the facet normal
    std::int64_t idx[3];
    for (int c = 0; c < 3; ++c) {
      const Eigen::Vector3d p(load<float>(rec + 12 * c, false), load<float>(rec + 12 * c + 4, false),
                              load<float>(rec + 12 * c + 8, false));
      idx[c] = pool.add(p);
    }
    faces.add(idx, 3, mesh.vertices.size(), t);
  }
  faces.finish();
  return mesh;
}

TriangleMesh read_ascii_stl(const fs::path& path, const std::vector<std::uint8_t>& bytes,
                            const MeshReadOptions& options, MeshReadReport& report) {
  report.variant = "ascii";
  TriangleMesh mesh;
  // "vertex x y z\n" takes at least 13 bytes: bounds the reservation.
  CornerPool pool(path, mesh, report, options.merge_stl_vertices, bytes.size() / 40 + 3);
  FaceBuilder faces(path, mesh, report);
  const char* text = reinterpret_cast<const char*>(bytes.data());
  LineReader lines(text, text + bytes.size());
  std::vector<std::int64_t> loop;
  bool in_solid = false, in_facet = false, saw_solid = false;
  std::size_t facet = 0;
  std::string_view line, tok;
  auto where = [&]() { return "line " + std::to_string(lines.line_number()); };
  auto read_xyz = [&](Tokens& t, Eigen::Vector3d& p) {
    for (int c = 0; c < 3; ++c) {
      if (!t.next(tok) || !parse_double(tok, p[c])) fail(path, where() + ": expected three numbers");
    }
  };
  while (lines.next(line)) {
    Tokens t(line);
    if (!t.next(tok)) continue;
    std::string key(tok);
    for (auto& ch : key) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    if (key == "solid") {
      if (in_solid) fail(path, where() + ": 'solid' inside a solid (missing endsolid)");
      in_solid = saw_solid = true;
    } else if (key == "endsolid") {
      if (!in_solid || in_facet) fail(path, where() + ": unexpected 'endsolid'");
      in_solid = false;
    } else if (key == "facet") {
      if (!in_solid || in_facet) fail(path, where() + ": unexpected 'facet'");
      in_facet = true;
      loop.clear();
      Eigen::Vector3d n;
      if (t.next(tok)) read_xyz(t, n);  // "normal nx ny nz": recomputed from the corners when needed
    } else if (key == "outer" || key == "endloop") {
      if (!in_facet) fail(path, where() + ": '" + key + "' outside a facet");
    } else if (key == "vertex") {
      if (!in_facet) fail(path, where() + ": 'vertex' outside a facet");
      Eigen::Vector3d p;
      read_xyz(t, p);
      loop.push_back(pool.add(p));
    } else if (key == "endfacet") {
      if (!in_facet) fail(path, where() + ": unexpected 'endfacet'");
      in_facet = false;
      faces.add(loop.data(), loop.size(), mesh.vertices.size(), facet++);
    } else {
      fail(path, where() + ": unexpected '" + std::string(tok) + "' in ASCII STL");
    }
  }
  if (!saw_solid) fail(path, "not an STL file (no 'solid')");
  if (in_solid || in_facet) fail(path, "truncated ASCII STL: missing 'endsolid' at the end of the file");
  faces.finish();
  return mesh;
}

}  // namespace

TriangleMesh read_stl(const fs::path& path, const std::vector<std::uint8_t>& bytes, const MeshReadOptions& options,
                      MeshReadReport& report) {
  // A binary STL's size is exactly 84 + 50 n. Exporters often start the binary header with
  // "solid", so the size rule (and then the text check) decides, not the first word.
  if (bytes.size() >= 84) {
    const std::uint64_t count = load<std::uint32_t>(bytes.data() + 80, false);
    if (84 + 50 * count == bytes.size()) return read_binary_stl(path, bytes, options, report);
  }
  if (starts_with_solid(bytes) && looks_like_text(bytes)) return read_ascii_stl(path, bytes, options, report);
  if (bytes.size() < 84)
    fail(path, "not an STL file: " + std::to_string(bytes.size()) +
                   " bytes, shorter than a binary STL header (84 bytes), and not ASCII STL");
  return read_binary_stl(path, bytes, options, report);
}

namespace {

Eigen::Vector3f unit_normal(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d n = (b - a).cross(c - a);
  const double len = n.norm();
  return len > 0 ? Eigen::Vector3f((n / len).cast<float>()) : Eigen::Vector3f::Zero();
}

}  // namespace

void write_stl(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
               const MeshWriteOptions& options) {
  if (options.encoding == FileEncoding::Ascii) {
    out << "solid gwsim\n";
    char buf[160];
    for (const auto& f : mesh.faces) {
      const Eigen::Vector3f n = unit_normal(positions[f[0]], positions[f[1]], positions[f[2]]);
      std::snprintf(buf, sizeof buf, "  facet normal %.9g %.9g %.9g\n    outer loop\n", n.x(), n.y(), n.z());
      out << buf;
      for (const auto v : f) {
        const Eigen::Vector3f p = positions[v].cast<float>();
        std::snprintf(buf, sizeof buf, "      vertex %.9g %.9g %.9g\n", p.x(), p.y(), p.z());
        out << buf;
      }
      out << "    endloop\n  endfacet\n";
    }
    out << "endsolid gwsim\n";
    return;
  }
  if (mesh.faces.size() > UINT32_MAX) throw InvalidInputError("mesh", "too many faces for binary STL");
  // The header must not start with "solid": some readers take that to mean ASCII.
  char header[80];
  std::memset(header, ' ', sizeof header);
  const char tag[] = "gwsim binary STL (mm)";
  std::memcpy(header, tag, sizeof tag - 1);
  out.write(header, sizeof header);
  std::vector<std::uint8_t> buf;
  buf.reserve(4 + 50 * std::min<std::size_t>(mesh.faces.size(), 1 << 16));
  append_le<std::uint32_t>(buf, static_cast<std::uint32_t>(mesh.faces.size()));
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f n = unit_normal(positions[f[0]], positions[f[1]], positions[f[2]]);
    for (int c = 0; c < 3; ++c) append_le<float>(buf, n[c]);
    for (const auto v : f)
      for (int c = 0; c < 3; ++c) append_le<float>(buf, static_cast<float>(positions[v][c]));
    append_le<std::uint16_t>(buf, 0);
    if (buf.size() >= 50 * (1 << 16)) {
      out.write(reinterpret_cast<const char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
      buf.clear();
    }
  }
  out.write(reinterpret_cast<const char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
}

}  // namespace gwsim::geometry::io_detail
