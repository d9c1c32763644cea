// VTK XML PolyData (.vtp): a pugixml parse of the XML, then each DataArray decoded from
// ascii, inline base64 ("binary") or the AppendedData block (raw or base64), with or without
// vtkZLibDataCompressor, UInt32 or UInt64 headers, either byte order.
#include "vtp.h"

#include "gwsim/core/file_util.h"

#include <pugixml.hpp>

#include <algorithm>
#include <limits>
#include <ostream>

namespace gwsim::geometry::io_detail {

namespace {

enum class VtkType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, UInt64, Float32, Float64, Other };

VtkType parse_vtk_type(std::string_view s) {
  if (s == "Int8" || s == "Char") return VtkType::Int8;
  if (s == "UInt8" || s == "UChar") return VtkType::UInt8;
  if (s == "Int16") return VtkType::Int16;
  if (s == "UInt16") return VtkType::UInt16;
  if (s == "Int32") return VtkType::Int32;
  if (s == "UInt32") return VtkType::UInt32;
  if (s == "Int64") return VtkType::Int64;
  if (s == "UInt64") return VtkType::UInt64;
  if (s == "Float32") return VtkType::Float32;
  if (s == "Float64") return VtkType::Float64;
  return VtkType::Other;
}

std::size_t vtk_type_size(VtkType t) {
  switch (t) {
    case VtkType::Int8: case VtkType::UInt8: return 1;
    case VtkType::Int16: case VtkType::UInt16: return 2;
    case VtkType::Int32: case VtkType::UInt32: case VtkType::Float32: return 4;
    case VtkType::Int64: case VtkType::UInt64: case VtkType::Float64: return 8;
    case VtkType::Other: break;
  }
  return 0;
}

int base64_value(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+') return 62;
  if (c == '/') return 63;
  return -1;
}

/// Sequential bytes from raw memory or from base64 text. Base64 is decoded as a series of
/// padded segments, because VTK encodes the header and the data of one array separately.
class ByteStream {
 public:
  ByteStream(const fs::path& path, std::string_view data, bool base64) : path_(path), s_(data), base64_(base64) {}

  /// An upper bound on the bytes left (used to refuse counts before allocating).
  std::uint64_t max_remaining() const {
    const std::uint64_t chars = s_.size() - pos_;
    return base64_ ? chars / 4 * 3 + 3 + (buf_n_ - buf_pos_) : chars;
  }

  void read(std::uint8_t* out, std::size_t n, const std::string& what) {
    if (!base64_) {
      if (s_.size() - pos_ < n) fail(path_, "truncated data in " + what);
      std::memcpy(out, s_.data() + pos_, n);
      pos_ += n;
      return;
    }
    std::size_t done = 0;
    while (done < n) {
      if (buf_pos_ < buf_n_) {
        out[done++] = buf_[buf_pos_++];
        continue;
      }
      decode_quad(what);
    }
  }

 private:
  void decode_quad(const std::string& what) {
    char q[4];
    int got = 0;
    while (got < 4) {
      while (pos_ < s_.size() && is_space(s_[pos_])) ++pos_;
      if (pos_ >= s_.size()) fail(path_, "truncated base64 data in " + what);
      q[got++] = s_[pos_++];
    }
    int v[4];
    for (int i = 0; i < 4; ++i) {
      v[i] = q[i] == '=' ? 0 : base64_value(q[i]);
      if (v[i] < 0) fail(path_, "invalid base64 character in " + what);
    }
    if (q[0] == '=' || q[1] == '=' || (q[2] == '=' && q[3] != '='))
      fail(path_, "invalid base64 padding in " + what);
    const std::uint32_t bits = (v[0] << 18) | (v[1] << 12) | (v[2] << 6) | v[3];
    buf_[0] = static_cast<std::uint8_t>(bits >> 16);
    buf_[1] = static_cast<std::uint8_t>(bits >> 8);
    buf_[2] = static_cast<std::uint8_t>(bits);
    buf_n_ = q[2] == '=' ? 1 : (q[3] == '=' ? 2 : 3);
    buf_pos_ = 0;
  }

  const fs::path& path_;
  std::string_view s_;
  bool base64_;
  std::size_t pos_ = 0;
  std::uint8_t buf_[3] = {0, 0, 0};
  int buf_n_ = 0, buf_pos_ = 0;
};

struct FileContext {
  explicit FileContext(const fs::path& p) : path(p) {}
  const fs::path& path;
  bool big_endian = false;
  bool header64 = false;
  bool zlib = false;
  bool inflated = false;  // some array was actually zlib-compressed
  std::string unsupported_compressor;  // only an error once a compressed array is decoded
  std::string_view appended;  // after the '_' marker
  bool appended_base64 = false;
  bool has_appended = false;
  std::string formats_seen;
};

std::uint64_t read_header_word(ByteStream& in, const FileContext& ctx, const std::string& what) {
  std::uint8_t b[8];
  if (ctx.header64) {
    in.read(b, 8, what);
    return load<std::uint64_t>(b, ctx.big_endian);
  }
  in.read(b, 4, what);
  return load<std::uint32_t>(b, ctx.big_endian);
}

/// The decoded bytes of a binary/appended array, exactly `expected` long.
std::vector<std::uint8_t> read_binary_payload(ByteStream& in, FileContext& ctx, std::uint64_t expected,
                                              const std::string& what) {
  const fs::path& path = ctx.path;
  const std::uint64_t word = ctx.header64 ? 8 : 4;
  if (!ctx.unsupported_compressor.empty())
    fail(path, what + " is compressed with unsupported '" + ctx.unsupported_compressor +
                   "' (only vtkZLibDataCompressor is supported)");
  if (!ctx.zlib) {
    const std::uint64_t nbytes = read_header_word(in, ctx, what);
    if (nbytes != expected)
      fail(path, what + " holds " + std::to_string(nbytes) + " bytes, expected " + std::to_string(expected));
    if (nbytes > in.max_remaining())
      fail(path, what + " declares " + std::to_string(nbytes) + " bytes but the file is too small (truncated)");
    std::vector<std::uint8_t> out(static_cast<std::size_t>(nbytes));
    in.read(out.data(), out.size(), what);
    return out;
  }
  ctx.inflated = true;
  const std::uint64_t nblocks = read_header_word(in, ctx, what);
  const std::uint64_t block_size = read_header_word(in, ctx, what);
  const std::uint64_t last_size = read_header_word(in, ctx, what);
  if (nblocks > in.max_remaining() / word) fail(path, what + ": compression header declares too many blocks");
  if (nblocks > 0 && (block_size == 0 || last_size > block_size))
    fail(path, what + ": corrupt compression header (block sizes)");
  const std::uint64_t total = nblocks == 0 ? 0 : (nblocks - 1) * block_size + (last_size ? last_size : block_size);
  if (total != expected)
    fail(path, what + " holds " + std::to_string(total) + " bytes, expected " + std::to_string(expected));
  std::vector<std::uint64_t> csize(static_cast<std::size_t>(nblocks));
  std::uint64_t csum = 0;
  for (auto& c : csize) {
    c = read_header_word(in, ctx, what);
    csum += c;
    if (c > in.max_remaining()) fail(path, what + ": compressed block larger than the file (truncated)");
  }
  if (csum > in.max_remaining()) fail(path, what + ": compressed data larger than the file (truncated)");
  // zlib cannot expand data by more than about 1032:1: bigger claims are corrupt.
  if (total > csum * 1032 + 1024 * nblocks)
    fail(path, what + ": compression header claims an impossible expansion (corrupt)");
  std::vector<std::uint8_t> out;
  out.reserve(static_cast<std::size_t>(total));
  std::vector<std::uint8_t> comp;
  for (std::uint64_t b = 0; b < nblocks; ++b) {
    comp.resize(static_cast<std::size_t>(csize[b]));
    in.read(comp.data(), comp.size(), what);
    const std::uint64_t usize = (b + 1 == nblocks && last_size) ? last_size : block_size;
    const auto block = inflate_bytes(comp.data(), comp.size(), path.string() + " (" + what + ")", usize, usize);
    out.insert(out.end(), block.begin(), block.end());
  }
  return out;
}

template <class Out>
Out convert_one(const std::uint8_t* p, VtkType t, bool be) {
  switch (t) {
    case VtkType::Int8: return static_cast<Out>(load<std::int8_t>(p, be));
    case VtkType::UInt8: return static_cast<Out>(load<std::uint8_t>(p, be));
    case VtkType::Int16: return static_cast<Out>(load<std::int16_t>(p, be));
    case VtkType::UInt16: return static_cast<Out>(load<std::uint16_t>(p, be));
    case VtkType::Int32: return static_cast<Out>(load<std::int32_t>(p, be));
    case VtkType::UInt32: return static_cast<Out>(load<std::uint32_t>(p, be));
    case VtkType::Int64: return static_cast<Out>(load<std::int64_t>(p, be));
    case VtkType::UInt64: return static_cast<Out>(load<std::uint64_t>(p, be));
    case VtkType::Float32: return static_cast<Out>(load<float>(p, be));
    case VtkType::Float64: return static_cast<Out>(load<double>(p, be));
    case VtkType::Other: break;
  }
  return Out{};
}

/// Decodes a DataArray of `count` values (tuples * components) into doubles.
std::vector<double> decode_array(const pugi::xml_node& da, std::uint64_t count, FileContext& ctx,
                                 const std::string& what) {
  const fs::path& path = ctx.path;
  const VtkType type = parse_vtk_type(da.attribute("type").as_string());
  if (type == VtkType::Other)
    fail(path, what + " has unsupported type '" + std::string(da.attribute("type").as_string()) + "'");
  if (count > (std::uint64_t{1} << 40)) fail(path, what + ": count " + std::to_string(count) + " is absurd");
  const std::string format = da.attribute("format").as_string("ascii");
  std::vector<double> values;
  if (format == "ascii") {
    const std::string_view text = da.child_value();
    if (count > (text.size() + 1) / 2)
      fail(path, what + " needs " + std::to_string(count) + " values but holds at most " +
                     std::to_string((text.size() + 1) / 2) + " (truncated)");
    values.resize(static_cast<std::size_t>(count));
    Tokens t(text);
    std::string_view tok;
    for (auto& v : values) {
      if (!t.next(tok)) fail(path, what + " holds fewer than " + std::to_string(count) + " values (truncated)");
      if (!parse_double(tok, v)) fail(path, what + ": bad number '" + std::string(tok) + "'");
    }
    if (ctx.formats_seen.find("ascii") == std::string::npos) ctx.formats_seen += " ascii";
    return values;
  }
  const std::uint64_t expected = count * vtk_type_size(type);
  std::vector<std::uint8_t> raw;
  if (format == "binary") {
    ByteStream in(path, da.child_value(), true);
    raw = read_binary_payload(in, ctx, expected, what);
    if (ctx.formats_seen.find("binary") == std::string::npos) ctx.formats_seen += " binary";
  } else if (format == "appended") {
    if (!ctx.has_appended) fail(path, what + " is 'appended' but the file has no AppendedData");
    const auto offset = da.attribute("offset").as_ullong(std::numeric_limits<unsigned long long>::max());
    if (offset > ctx.appended.size()) fail(path, what + ": appended offset beyond the end of the file");
    ByteStream in(path, ctx.appended.substr(static_cast<std::size_t>(offset)), ctx.appended_base64);
    raw = read_binary_payload(in, ctx, expected, what);
  } else {
    fail(path, what + " has unknown format '" + format + "'");
  }
  values.resize(static_cast<std::size_t>(count));
  const std::size_t sz = vtk_type_size(type);
  for (std::size_t i = 0; i < values.size(); ++i) values[i] = convert_one<double>(raw.data() + i * sz, type, ctx.big_endian);
  return values;
}

std::uint64_t count_attribute(const fs::path& path, const pugi::xml_node& node, const char* name) {
  const pugi::xml_attribute a = node.attribute(name);
  if (!a) return 0;
  std::int64_t v = 0;
  if (!parse_int(a.as_string(), v) || v < 0)
    fail(path, std::string("bad ") + name + " '" + a.as_string() + "'");
  return static_cast<std::uint64_t>(v);
}

pugi::xml_node named_array(const pugi::xml_node& parent, const char* name) {
  for (pugi::xml_node da = parent.child("DataArray"); da; da = da.next_sibling("DataArray"))
    if (std::string_view(da.attribute("Name").as_string()) == name) return da;
  return {};
}

void read_cells(const pugi::xml_node& piece, const char* block, std::uint64_t ncells, std::uint64_t npoints,
                std::uint64_t point_base, FileContext& ctx, VtpCells& out) {
  if (ncells == 0) return;
  const pugi::xml_node node = piece.child(block);
  const std::string what = std::string(block);
  if (!node) fail(ctx.path, "Piece declares " + std::to_string(ncells) + " " + what + " but has no <" + what + ">");
  const pugi::xml_node off_da = named_array(node, "offsets");
  const pugi::xml_node con_da = named_array(node, "connectivity");
  if (!off_da || !con_da) fail(ctx.path, "<" + what + "> lacks its offsets or connectivity array");
  const std::vector<double> offsets = decode_array(off_da, ncells, ctx, what + " offsets");
  double prev = 0;
  for (const double o : offsets) {
    if (!(o >= prev)) fail(ctx.path, what + " offsets are not increasing (corrupt)");
    prev = o;
  }
  const std::uint64_t nconn = static_cast<std::uint64_t>(prev);
  const std::vector<double> conn = decode_array(con_da, nconn, ctx, what + " connectivity");
  const std::int64_t base = static_cast<std::int64_t>(out.connectivity.size());
  for (const double o : offsets) out.offsets.push_back(base + static_cast<std::int64_t>(o));
  out.connectivity.reserve(out.connectivity.size() + conn.size());
  for (std::size_t i = 0; i < conn.size(); ++i) {
    const double id = conn[i];
    if (!(id >= 0 && id < static_cast<double>(npoints)))
      fail(ctx.path, what + " connectivity[" + std::to_string(i) + "] = " + format_double(id) +
                         " is out of range (" + std::to_string(npoints) + " points)");
    out.connectivity.push_back(static_cast<std::int64_t>(id) + static_cast<std::int64_t>(point_base));
  }
}

}  // namespace

VtpPolyData read_vtp(const fs::path& path, const std::vector<std::uint8_t>& bytes, bool read_point_data) {
  const std::string_view all(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  FileContext ctx(path);
  // Raw appended data is binary, not XML: cut it off before parsing and keep a view of it.
  std::string xml;
  const std::size_t app = all.find("<AppendedData");
  if (app != std::string_view::npos) {
    const std::size_t gt = all.find('>', app);
    const std::size_t mark = gt == std::string_view::npos ? gt : all.find('_', gt);
    if (mark == std::string_view::npos) fail(path, "corrupt AppendedData (no '_' marker)");
    xml.assign(all.substr(0, gt + 1));
    xml += "</AppendedData></VTKFile>";
    ctx.appended = all.substr(mark + 1);
    ctx.has_appended = true;
  } else {
    xml.assign(all);
  }
  pugi::xml_document doc;
  const pugi::xml_parse_result parsed = doc.load_buffer(xml.data(), xml.size());
  if (!parsed)
    fail(path, std::string("corrupt VTK XML: ") + parsed.description() + " at byte " + std::to_string(parsed.offset));
  const pugi::xml_node root = doc.child("VTKFile");
  if (!root) fail(path, "not a VTK XML file (no <VTKFile>)");
  if (std::string_view(root.attribute("type").as_string()) != "PolyData")
    fail(path, "VTK XML file of type '" + std::string(root.attribute("type").as_string()) +
                   "', expected PolyData");
  const std::string byte_order = root.attribute("byte_order").as_string("LittleEndian");
  if (byte_order == "BigEndian") ctx.big_endian = true;
  else if (byte_order != "LittleEndian") fail(path, "unknown byte_order '" + byte_order + "'");
  const std::string header_type = root.attribute("header_type").as_string("UInt32");
  if (header_type == "UInt64") ctx.header64 = true;
  else if (header_type != "UInt32") fail(path, "unsupported header_type '" + header_type + "'");
  const std::string compressor = root.attribute("compressor").as_string("");
  if (compressor == "vtkZLibDataCompressor") ctx.zlib = true;
  else if (!compressor.empty()) ctx.unsupported_compressor = compressor;
  if (ctx.has_appended) {
    const pugi::xml_node ad = root.child("AppendedData");
    const std::string enc = ad.attribute("encoding").as_string("raw");
    if (enc == "base64") {
      ctx.appended_base64 = true;
      const std::size_t lt = ctx.appended.find('<');
      if (lt != std::string_view::npos) ctx.appended = ctx.appended.substr(0, lt);
    } else if (enc != "raw") {
      fail(path, "unknown AppendedData encoding '" + enc + "'");
    }
    ctx.formats_seen += ctx.appended_base64 ? " appended-base64" : " appended-raw";
  }
  const pugi::xml_node poly = root.child("PolyData");
  if (!poly) fail(path, "VTK XML file has no <PolyData>");

  VtpPolyData out;
  for (pugi::xml_node piece = poly.child("Piece"); piece; piece = piece.next_sibling("Piece")) {
    const std::uint64_t npoints = count_attribute(path, piece, "NumberOfPoints");
    const std::uint64_t base = out.points.size();
    if (npoints > 0) {
      const pugi::xml_node pts = piece.child("Points").child("DataArray");
      if (!pts) fail(path, "Piece has " + std::to_string(npoints) + " points but no <Points> array");
      if (pts.attribute("NumberOfComponents").as_int(1) != 3) fail(path, "Points array must have 3 components");
      const std::vector<double> xyz = decode_array(pts, npoints * 3, ctx, "Points");
      out.points.reserve(out.points.size() + npoints);
      for (std::uint64_t i = 0; i < npoints; ++i) {
        out.points.emplace_back(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
        check_finite(path, out.points.back(), base + i);
      }
    }
    read_cells(piece, "Verts", count_attribute(path, piece, "NumberOfVerts"), npoints, base, ctx, out.verts);
    read_cells(piece, "Lines", count_attribute(path, piece, "NumberOfLines"), npoints, base, ctx, out.lines);
    read_cells(piece, "Strips", count_attribute(path, piece, "NumberOfStrips"), npoints, base, ctx, out.strips);
    read_cells(piece, "Polys", count_attribute(path, piece, "NumberOfPolys"), npoints, base, ctx, out.polys);
    if (!read_point_data) continue;
    const bool first_piece = base == 0;
    std::size_t array_index = 0;
    for (pugi::xml_node da = piece.child("PointData").child("DataArray"); da; da = da.next_sibling("DataArray")) {
      if (parse_vtk_type(da.attribute("type").as_string()) == VtkType::Other) continue;  // String arrays
      const int comps = da.attribute("NumberOfComponents").as_int(1);
      if (comps < 1 || comps > 1024) fail(path, "bad NumberOfComponents on a PointData array");
      const std::string name = da.attribute("Name").as_string();
      std::vector<double> values = decode_array(da, npoints * static_cast<std::uint64_t>(comps), ctx,
                                                "PointData array '" + name + "'");
      if (first_piece) {
        out.point_data.push_back({name, comps, std::move(values)});
      } else if (array_index < out.point_data.size() && out.point_data[array_index].name == name &&
                 out.point_data[array_index].components == comps) {
        auto& dst = out.point_data[array_index].values;
        dst.insert(dst.end(), values.begin(), values.end());
      }
      ++array_index;
    }
  }
  // Arrays missing from a later piece cannot be per-point any more: drop them.
  std::erase_if(out.point_data, [&](const VtpArray& a) {
    return a.values.size() != out.points.size() * static_cast<std::size_t>(a.components);
  });
  out.variant = ctx.formats_seen.empty() ? "empty" : ctx.formats_seen.substr(1);
  if (ctx.inflated) out.variant += "+zlib";
  return out;
}

namespace {

std::string xml_escape(const std::string& s) {
  std::string out;
  for (const char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

void append_base64(std::string& out, const std::uint8_t* data, std::size_t n) {
  static const char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::size_t i = 0;
  for (; i + 2 < n; i += 3) {
    const std::uint32_t v = (data[i] << 16) | (data[i + 1] << 8) | data[i + 2];
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i < n) {
    const std::uint32_t v = (data[i] << 16) | (i + 1 < n ? data[i + 1] << 8 : 0);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < n ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
}

class ArrayWriter {
 public:
  ArrayWriter(std::ostream& out, FileEncoding encoding, bool zlib) : out_(out), ascii_(encoding == FileEncoding::Ascii), zlib_(zlib) {}

  template <class T>
  void write(const std::string& indent, const char* vtk_type, const std::string& name, int components,
             const std::vector<T>& values, bool with_range) {
    out_ << indent << "<DataArray type=\"" << vtk_type << "\" Name=\"" << xml_escape(name) << "\"";
    if (components != 1) out_ << " NumberOfComponents=\"" << components << "\"";
    out_ << " format=\"" << (ascii_ ? "ascii" : "binary") << "\"";
    if (with_range && !values.empty() && components == 1) {
      const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
      out_ << " RangeMin=\"" << format_double(static_cast<double>(*lo)) << "\" RangeMax=\""
           << format_double(static_cast<double>(*hi)) << "\"";
    }
    out_ << ">\n";
    if (ascii_) {
      std::string line = indent + "  ";
      for (std::size_t i = 0; i < values.size(); ++i) {
        if constexpr (std::is_floating_point_v<T>)
          line += sizeof(T) == 4 ? format_float(static_cast<float>(values[i])) : format_double(static_cast<double>(values[i]));
        else
          line += std::to_string(values[i]);
        line += (i + 1) % 9 == 0 || i + 1 == values.size() ? "\n" : " ";
        if ((i + 1) % 9 == 0 && i + 1 < values.size()) {
          out_ << line;
          line = indent + "  ";
        }
      }
      if (!values.empty()) out_ << line;
    } else {
      const std::size_t nbytes = values.size() * sizeof(T);
      const auto* data = reinterpret_cast<const std::uint8_t*>(values.data());
      std::string text = indent + "  ";
      std::vector<std::uint8_t> header;
      if (!zlib_) {
        if (nbytes > UINT32_MAX) throw InvalidInputError(name, "array too large for a UInt32 VTK header");
        append_le<std::uint32_t>(header, static_cast<std::uint32_t>(nbytes));
        append_base64(text, header.data(), header.size());
        append_base64(text, data, nbytes);
      } else {
        const std::size_t block = 1 << 15;
        const std::size_t nblocks = (nbytes + block - 1) / block;
        std::vector<std::uint8_t> compressed;
        std::vector<std::uint32_t> sizes;
        for (std::size_t b = 0; b < nblocks; ++b) {
          const std::size_t n = std::min(block, nbytes - b * block);
          const auto c = deflate_bytes(data + b * block, n);
          if (c.size() > UINT32_MAX) throw InvalidInputError(name, "array too large for a UInt32 VTK header");
          sizes.push_back(static_cast<std::uint32_t>(c.size()));
          compressed.insert(compressed.end(), c.begin(), c.end());
        }
        append_le<std::uint32_t>(header, static_cast<std::uint32_t>(nblocks));
        append_le<std::uint32_t>(header, static_cast<std::uint32_t>(block));
        append_le<std::uint32_t>(header, static_cast<std::uint32_t>(nbytes % block));
        for (const auto s : sizes) append_le<std::uint32_t>(header, s);
        append_base64(text, header.data(), header.size());
        append_base64(text, compressed.data(), compressed.size());
      }
      text += "\n";
      out_ << text;
    }
    out_ << indent << "</DataArray>\n";
  }

 private:
  std::ostream& out_;
  bool ascii_;
  bool zlib_;
};

}  // namespace

void write_vtp(std::ostream& out, const VtpWriteInput& in, FileEncoding encoding, bool zlib, bool double_points) {
  const bool compress = zlib && encoding == FileEncoding::Binary;
  const auto& points = *in.points;
  const auto& cells = *in.cells;
  out << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt32\""
      << (compress ? " compressor=\"vtkZLibDataCompressor\"" : "") << ">\n  <PolyData>\n";
  out << "    <Piece NumberOfPoints=\"" << points.size() << "\" NumberOfVerts=\"0\" NumberOfLines=\""
      << (in.cells_are_lines ? cells.size() : 0) << "\" NumberOfStrips=\"0\" NumberOfPolys=\""
      << (in.cells_are_lines ? 0 : cells.size()) << "\">\n";
  ArrayWriter w(out, encoding, compress);
  const std::string ind = "        ";
  if (!in.point_data.empty()) {
    out << "      <PointData Scalars=\"" << xml_escape(in.point_data.front().name) << "\">\n";
    for (const auto& a : in.point_data) w.write(ind, "Float64", a.name, 1, *a.values, true);
    out << "      </PointData>\n";
  }
  if (!in.cell_data.empty()) {
    out << "      <CellData Scalars=\"" << xml_escape(in.cell_data.front().name) << "\">\n";
    for (const auto& a : in.cell_data) w.write(ind, "Int32", a.name, 1, a.values, true);
    out << "      </CellData>\n";
  }
  out << "      <Points>\n";
  if (double_points) {
    std::vector<double> xyz;
    xyz.reserve(points.size() * 3);
    for (const auto& p : points) xyz.insert(xyz.end(), {p.x(), p.y(), p.z()});
    w.write(ind, "Float64", "Points", 3, xyz, false);
  } else {
    std::vector<float> xyz;
    xyz.reserve(points.size() * 3);
    for (const auto& p : points)
      xyz.insert(xyz.end(), {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())});
    w.write(ind, "Float32", "Points", 3, xyz, false);
  }
  out << "      </Points>\n";
  const char* block = in.cells_are_lines ? "Lines" : "Polys";
  out << "      <" << block << ">\n";
  w.write(ind, "Int64", "connectivity", 1, cells.connectivity, false);
  w.write(ind, "Int64", "offsets", 1, cells.offsets, false);
  out << "      </" << block << ">\n";
  out << "    </Piece>\n  </PolyData>\n</VTKFile>\n";
}

}  // namespace gwsim::geometry::io_detail
