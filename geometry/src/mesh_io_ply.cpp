// Stanford PLY: ascii, binary_little_endian, binary_big_endian. Reads element "vertex"
// (x, y, z + any scalar properties as vertex arrays) and "face" (list vertex_indices /
// vertex_index); every other element and property is skipped by its declared layout.
#include "io_detail.h"

#include <ostream>

namespace gwsim::geometry::io_detail {

namespace {

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

bool parse_ply_type(std::string_view s, PlyType& t) {
  if (s == "char" || s == "int8") t = PlyType::Int8;
  else if (s == "uchar" || s == "uint8") t = PlyType::UInt8;
  else if (s == "short" || s == "int16") t = PlyType::Int16;
  else if (s == "ushort" || s == "uint16") t = PlyType::UInt16;
  else if (s == "int" || s == "int32") t = PlyType::Int32;
  else if (s == "uint" || s == "uint32") t = PlyType::UInt32;
  else if (s == "float" || s == "float32") t = PlyType::Float32;
  else if (s == "double" || s == "float64") t = PlyType::Float64;
  else return false;
  return true;
}

std::size_t type_size(PlyType t) {
  switch (t) {
    case PlyType::Int8: case PlyType::UInt8: return 1;
    case PlyType::Int16: case PlyType::UInt16: return 2;
    case PlyType::Int32: case PlyType::UInt32: case PlyType::Float32: return 4;
    case PlyType::Float64: return 8;
  }
  return 1;
}

bool is_integer(PlyType t) { return t != PlyType::Float32 && t != PlyType::Float64; }

struct PlyProperty {
  std::string name;
  bool is_list = false;
  PlyType type = PlyType::Float32;   // value type (items for a list)
  PlyType count_type = PlyType::UInt8;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyEncoding { Ascii, BinaryLE, BinaryBE };

/// Reads values of the body one at a time, in whichever encoding, with bounds checks.
class PlyBody {
 public:
  PlyBody(const fs::path& path, const std::uint8_t* begin, const std::uint8_t* end, PlyEncoding enc)
      : path_(path), p_(begin), end_(end), enc_(enc),
        tokens_(std::string_view(reinterpret_cast<const char*>(begin), static_cast<std::size_t>(end - begin))) {}

  double read(PlyType t) {
    if (enc_ == PlyEncoding::Ascii) {
      std::string_view tok;
      double v = 0;
      if (!tokens_.next(tok)) fail(path_, "truncated PLY body: " + what_ + " ends early");
      if (!parse_double(tok, v)) fail(path_, "bad number '" + std::string(tok) + "' in PLY " + what_);
      return v;
    }
    const std::size_t n = type_size(t);
    if (static_cast<std::size_t>(end_ - p_) < n) fail(path_, "truncated PLY body: " + what_ + " ends early");
    const bool be = enc_ == PlyEncoding::BinaryBE;
    double v = 0;
    switch (t) {
      case PlyType::Int8: v = load<std::int8_t>(p_, be); break;
      case PlyType::UInt8: v = load<std::uint8_t>(p_, be); break;
      case PlyType::Int16: v = load<std::int16_t>(p_, be); break;
      case PlyType::UInt16: v = load<std::uint16_t>(p_, be); break;
      case PlyType::Int32: v = load<std::int32_t>(p_, be); break;
      case PlyType::UInt32: v = load<std::uint32_t>(p_, be); break;
      case PlyType::Float32: v = load<float>(p_, be); break;
      case PlyType::Float64: v = load<double>(p_, be); break;
    }
    p_ += n;
    return v;
  }
  /// A list length: a non-negative integer the rest of the file can hold.
  std::uint64_t read_count(PlyType count_type, PlyType item_type) {
    const double v = read(count_type);
    if (!(v >= 0) || v != static_cast<double>(static_cast<std::uint64_t>(v)))
      fail(path_, "bad list length in PLY " + what_);
    const auto n = static_cast<std::uint64_t>(v);
    const std::uint64_t left = enc_ == PlyEncoding::Ascii ? tokens_.rest().size() + 1 : static_cast<std::uint64_t>(end_ - p_);
    const std::uint64_t each = enc_ == PlyEncoding::Ascii ? 2 : type_size(item_type);
    if (n > left / each)
      fail(path_, "PLY " + what_ + " declares a list of " + std::to_string(n) + " items, more than the file holds");
    return n;
  }
  void skip(PlyType t, std::uint64_t n) {
    if (enc_ == PlyEncoding::Ascii) {
      for (std::uint64_t i = 0; i < n; ++i) read(t);
      return;
    }
    const std::uint64_t bytes = n * type_size(t);
    if (static_cast<std::uint64_t>(end_ - p_) < bytes) fail(path_, "truncated PLY body: " + what_ + " ends early");
    p_ += bytes;
  }
  std::uint64_t remaining() const {
    return enc_ == PlyEncoding::Ascii ? tokens_.rest().size() + 1 : static_cast<std::uint64_t>(end_ - p_);
  }
  void set_context(std::string what) { what_ = std::move(what); }

 private:
  const fs::path& path_;
  const std::uint8_t* p_;
  const std::uint8_t* end_;
  PlyEncoding enc_;
  Tokens tokens_;
  std::string what_;
};

}  // namespace

TriangleMesh read_ply(const fs::path& path, const std::vector<std::uint8_t>& bytes, const MeshReadOptions& options,
                      MeshReadReport& report) {
  const char* text = reinterpret_cast<const char*>(bytes.data());
  // Header: text lines up to "end_header". Search for it in a bounded prefix only.
  const std::size_t header_limit = std::min<std::size_t>(bytes.size(), 1 << 20);
  LineReader lines(text, text + header_limit);
  std::string_view line, tok;
  if (!lines.next(line) || line != "ply") fail(path, "not a PLY file (first line is not 'ply')");
  bool have_format = false, ended = false;
  PlyEncoding enc = PlyEncoding::Ascii;
  std::vector<PlyElement> elements;
  while (lines.next(line)) {
    Tokens t(line);
    if (!t.next(tok)) continue;
    const auto where = [&]() { return "header line " + std::to_string(lines.line_number()); };
    if (tok == "end_header") {
      ended = true;
      break;
    }
    if (tok == "comment" || tok == "obj_info") continue;
    if (tok == "format") {
      std::string_view f, version;
      if (!t.next(f) || !t.next(version)) fail(path, where() + ": incomplete format line");
      if (f == "ascii") enc = PlyEncoding::Ascii;
      else if (f == "binary_little_endian") enc = PlyEncoding::BinaryLE;
      else if (f == "binary_big_endian") enc = PlyEncoding::BinaryBE;
      else fail(path, where() + ": unknown PLY format '" + std::string(f) + "'");
      report.variant = std::string(f);
      have_format = true;
    } else if (tok == "element") {
      PlyElement e;
      std::string_view name, count;
      std::int64_t n = 0;
      if (!t.next(name) || !t.next(count) || !parse_int(count, n) || n < 0)
        fail(path, where() + ": bad element line '" + std::string(line) + "'");
      e.name = std::string(name);
      e.count = static_cast<std::uint64_t>(n);
      elements.push_back(std::move(e));
    } else if (tok == "property") {
      if (elements.empty()) fail(path, where() + ": property before any element");
      PlyProperty p;
      std::string_view a, b, c;
      if (!t.next(a)) fail(path, where() + ": incomplete property line");
      if (a == "list") {
        p.is_list = true;
        if (!t.next(b) || !t.next(c) || !parse_ply_type(b, p.count_type) || !parse_ply_type(c, p.type) ||
            !is_integer(p.count_type))
          fail(path, where() + ": bad list property '" + std::string(line) + "'");
      } else if (!parse_ply_type(a, p.type)) {
        fail(path, where() + ": unknown property type '" + std::string(a) + "'");
      }
      std::string_view name;
      if (!t.next(name)) fail(path, where() + ": property without a name");
      p.name = std::string(name);
      elements.back().properties.push_back(std::move(p));
    } else {
      fail(path, where() + ": unexpected '" + std::string(tok) + "' in PLY header");
    }
  }
  if (!ended) fail(path, "corrupt PLY header: no 'end_header' line");
  if (!have_format) fail(path, "corrupt PLY header: no 'format' line");
  // LineReader stops after the terminator of "end_header"; the body starts there.
  const std::size_t body_offset = header_limit - lines.remaining_bytes();
  const std::uint8_t* body_begin = bytes.data() + body_offset;
  const std::uint8_t* body_end = bytes.data() + bytes.size();

  // Refuse impossible counts before allocating anything.
  std::uint64_t available = static_cast<std::uint64_t>(body_end - body_begin) + 1;
  for (const auto& e : elements) {
    std::uint64_t min_bytes = 0;
    for (const auto& p : e.properties)
      min_bytes += enc == PlyEncoding::Ascii ? 2 : type_size(p.is_list ? p.count_type : p.type);
    if (e.properties.empty()) continue;
    check_count(path, e.count, min_bytes, available, "'" + e.name + "' elements");
    available -= e.count * min_bytes;
  }

  TriangleMesh mesh;
  const PlyElement* vertex_el = nullptr;
  for (const auto& e : elements)
    if (e.name == "vertex") vertex_el = &e;
  if (!vertex_el) fail(path, "PLY has no 'vertex' element");
  if (vertex_el->count > static_cast<std::uint64_t>(INT32_MAX)) fail(path, "too many vertices");
  int xyz[3] = {-1, -1, -1};
  std::vector<int> array_of(vertex_el->properties.size(), -1);
  for (std::size_t i = 0; i < vertex_el->properties.size(); ++i) {
    const auto& p = vertex_el->properties[i];
    if (p.is_list) continue;
    if (p.name == "x") xyz[0] = static_cast<int>(i);
    else if (p.name == "y") xyz[1] = static_cast<int>(i);
    else if (p.name == "z") xyz[2] = static_cast<int>(i);
    else if (options.read_vertex_arrays) {
      array_of[i] = static_cast<int>(mesh.vertex_arrays.size());
      mesh.vertex_arrays.push_back({p.name, {}});
    }
  }
  if (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0) fail(path, "PLY vertex element lacks scalar x, y and z properties");
  for (auto& a : mesh.vertex_arrays) a.values.resize(vertex_el->count);
  mesh.vertices.resize(vertex_el->count);

  PlyBody body(path, body_begin, body_end, enc);
  FaceBuilder faces(path, mesh, report);
  std::vector<std::int64_t> idx;
  bool have_faces = false;
  for (const auto& e : elements) {
    const bool is_vertex = &e == vertex_el;
    const bool is_face = e.name == "face" && !have_faces;
    int index_prop = -1;
    if (is_face) {
      have_faces = true;
      for (std::size_t i = 0; i < e.properties.size(); ++i)
        if (e.properties[i].is_list && (e.properties[i].name == "vertex_indices" || e.properties[i].name == "vertex_index"))
          index_prop = static_cast<int>(i);
      if (index_prop < 0 && e.count > 0) fail(path, "PLY face element has no vertex_indices list");
      mesh.faces.reserve(e.count);
    }
    for (std::uint64_t k = 0; k < e.count; ++k) {
      if (k == 0) body.set_context("element '" + e.name + "'");
      for (std::size_t i = 0; i < e.properties.size(); ++i) {
        const auto& p = e.properties[i];
        if (p.is_list) {
          const std::uint64_t n = body.read_count(p.count_type, p.type);
          if (is_face && static_cast<int>(i) == index_prop) {
            idx.resize(n);
            for (std::uint64_t j = 0; j < n; ++j) {
              const double v = body.read(p.type);
              if (v != std::floor(v)) fail(path, "PLY face " + std::to_string(k) + " has a non-integer index");
              idx[j] = v >= 0 && v < 9.0e18 ? static_cast<std::int64_t>(v) : -1;
            }
            faces.add(idx.data(), idx.size(), mesh.vertices.size(), k);
          } else {
            body.skip(p.type, n);
          }
        } else if (is_vertex) {
          const double v = body.read(p.type);
          if (static_cast<int>(i) == xyz[0]) mesh.vertices[k].x() = v;
          else if (static_cast<int>(i) == xyz[1]) mesh.vertices[k].y() = v;
          else if (static_cast<int>(i) == xyz[2]) mesh.vertices[k].z() = v;
          else if (array_of[i] >= 0) mesh.vertex_arrays[array_of[i]].values[k] = v;
        } else {
          body.skip(p.type, 1);
        }
      }
      if (is_vertex) check_finite(path, mesh.vertices[k], k);
    }
  }
  faces.finish();
  return mesh;
}

void write_ply(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
               const MeshWriteOptions& options) {
  const bool ascii = options.encoding == FileEncoding::Ascii;
  const bool dbl = options.double_precision;
  // Property names are single tokens: replace whitespace in array names.
  std::vector<std::string> names;
  for (const auto& a : mesh.vertex_arrays) {
    std::string n = a.name.empty() ? "scalar" : a.name;
    for (auto& c : n)
      if (is_space(c)) c = '_';
    names.push_back(n);
  }
  out << "ply\nformat " << (ascii ? "ascii" : "binary_little_endian") << " 1.0\n"
      << "comment gwsim triangle mesh (mm, " << to_string(options.file_frame) << ")\n"
      << "element vertex " << positions.size() << "\n";
  for (const char* c : {"x", "y", "z"}) out << "property " << (dbl ? "double " : "float ") << c << "\n";
  for (const auto& n : names) out << "property double " << n << "\n";
  out << "element face " << mesh.faces.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
  if (ascii) {
    std::string line;
    for (std::size_t i = 0; i < positions.size(); ++i) {
      line.clear();
      for (int c = 0; c < 3; ++c) {
        if (c) line += ' ';
        line += dbl ? format_double(positions[i][c]) : format_float(static_cast<float>(positions[i][c]));
      }
      for (const auto& a : mesh.vertex_arrays) line += ' ' + format_double(a.values[i]);
      line += '\n';
      out << line;
    }
    for (const auto& f : mesh.faces) out << "3 " << f[0] << ' ' << f[1] << ' ' << f[2] << '\n';
    return;
  }
  std::vector<std::uint8_t> buf;
  auto flush = [&](bool force) {
    if (force || buf.size() > (1u << 22)) {
      out.write(reinterpret_cast<const char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
      buf.clear();
    }
  };
  for (std::size_t i = 0; i < positions.size(); ++i) {
    for (int c = 0; c < 3; ++c) {
      if (dbl) append_le<double>(buf, positions[i][c]);
      else append_le<float>(buf, static_cast<float>(positions[i][c]));
    }
    for (const auto& a : mesh.vertex_arrays) append_le<double>(buf, a.values[i]);
    flush(false);
  }
  for (const auto& f : mesh.faces) {
    buf.push_back(3);
    for (const auto v : f) append_le<std::int32_t>(buf, v);
    flush(false);
  }
  flush(true);
}

}  // namespace gwsim::geometry::io_detail
