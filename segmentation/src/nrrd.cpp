// NRRD (.nrrd attached data, .nhdr detached data), after teem's NRRD0004/0005 format.

#include "gwsim/segmentation/image_io.h"

#include "image_io_internal.h"

#include <gwsim/core/error.h>

#include <cmath>
#include <map>
#include <optional>
#include <sstream>

namespace gwsim::segmentation {

namespace fs = std::filesystem;
using namespace detail;

namespace {

constexpr std::size_t kMaxHeaderBytes = 1 << 20;

bool parse_type(const std::string& raw, ScalarType& type) {
  static const std::map<std::string, ScalarType> kTypes = {
      {"signed char", ScalarType::Int8},       {"int8", ScalarType::Int8},
      {"int8_t", ScalarType::Int8},            {"uchar", ScalarType::UInt8},
      {"unsigned char", ScalarType::UInt8},    {"uint8", ScalarType::UInt8},
      {"uint8_t", ScalarType::UInt8},          {"short", ScalarType::Int16},
      {"short int", ScalarType::Int16},        {"signed short", ScalarType::Int16},
      {"signed short int", ScalarType::Int16}, {"int16", ScalarType::Int16},
      {"int16_t", ScalarType::Int16},          {"ushort", ScalarType::UInt16},
      {"unsigned short", ScalarType::UInt16},  {"unsigned short int", ScalarType::UInt16},
      {"uint16", ScalarType::UInt16},          {"uint16_t", ScalarType::UInt16},
      {"int", ScalarType::Int32},              {"signed int", ScalarType::Int32},
      {"int32", ScalarType::Int32},            {"int32_t", ScalarType::Int32},
      {"uint", ScalarType::UInt32},            {"unsigned int", ScalarType::UInt32},
      {"uint32", ScalarType::UInt32},          {"uint32_t", ScalarType::UInt32},
      {"longlong", ScalarType::Int64},         {"long long", ScalarType::Int64},
      {"long long int", ScalarType::Int64},    {"signed long long", ScalarType::Int64},
      {"signed long long int", ScalarType::Int64}, {"int64", ScalarType::Int64},
      {"int64_t", ScalarType::Int64},          {"ulonglong", ScalarType::UInt64},
      {"unsigned long long", ScalarType::UInt64}, {"unsigned long long int", ScalarType::UInt64},
      {"uint64", ScalarType::UInt64},          {"uint64_t", ScalarType::UInt64},
      {"float", ScalarType::Float32},          {"double", ScalarType::Float64}};
  const auto it = kTypes.find(raw);
  if (it == kTypes.end()) return false;
  type = it->second;
  return true;
}

/// "(a,b,c) (d,e,f) none ..." -> vectors (nullopt for "none").
std::vector<std::optional<Eigen::Vector3d>> parse_vectors(const std::string& source, const std::string& key,
                                                          const std::string& text) {
  std::vector<std::optional<Eigen::Vector3d>> out;
  std::size_t i = 0;
  while (i < text.size()) {
    if (text[i] == ' ' || text[i] == '\t') {
      ++i;
      continue;
    }
    if (text.compare(i, 4, "none") == 0) {
      out.emplace_back(std::nullopt);
      i += 4;
      continue;
    }
    if (text[i] != '(') throw InvalidInputError(source, "field '" + key + "' is not a list of (x,y,z) vectors");
    const std::size_t close = text.find(')', i);
    if (close == std::string::npos) throw InvalidInputError(source, "field '" + key + "' has an unclosed '('");
    const auto parts = split(std::string_view(text).substr(i + 1, close - i - 1), ",");
    if (parts.size() != 3)
      throw InvalidInputError(source, "field '" + key + "' has a vector of " + std::to_string(parts.size()) +
                                          " components (space must be 3D)");
    Eigen::Vector3d v;
    for (int a = 0; a < 3; ++a)
      if (!parse_double(parts[static_cast<std::size_t>(a)], v[a]))
        throw InvalidInputError(source, "field '" + key + "' has a non-number '" +
                                            std::string(parts[static_cast<std::size_t>(a)]) + "'");
    out.emplace_back(v);
    i = close + 1;
  }
  return out;
}

double unit_to_mm(const std::string& source, std::string_view unit) {
  std::string u(trim(unit));
  if (u.size() >= 2 && u.front() == '"' && u.back() == '"') u = u.substr(1, u.size() - 2);
  if (u == "mm" || u.empty()) return 1.0;
  if (u == "cm") return 10.0;
  if (u == "m") return 1000.0;
  if (u == "um" || u == "micron") return 1e-3;
  throw InvalidInputError(source, "space units '" + u + "' not supported (mm, cm, m, um)");
}

}  // namespace

ImageVolume read_nrrd(const fs::path& path, const VolumeReadOptions& options) {
  const std::string source = path.string();
  require_file(path);
  const ReadLimits& limits = options.limits;
  const std::vector<std::uint8_t> bytes = read_file_bytes(path, limits.max_bytes + kMaxHeaderBytes);
  const char* text = reinterpret_cast<const char*>(bytes.data());

  // Header lines up to an empty line (attached data follows) or the end of the file.
  std::size_t pos = 0;
  std::map<std::string, std::string> fields;
  bool first = true;
  bool blank_found = false;
  while (pos < bytes.size()) {
    if (pos > kMaxHeaderBytes) throw InvalidInputError(source, "corrupt header: no end of header in the first 1 MiB");
    std::size_t end = pos;
    while (end < bytes.size() && bytes[end] != '\n') ++end;
    std::string line(text + pos, end - pos);
    pos = end < bytes.size() ? end + 1 : end;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (first) {
      if (line.rfind("NRRD000", 0) != 0 || line.size() != 8 || line[7] < '1' || line[7] > '5')
        throw InvalidInputError(source, "not a NRRD file (first line is not NRRD0001..NRRD0005)");
      first = false;
      continue;
    }
    if (line.empty()) {
      blank_found = true;
      break;
    }
    if (line[0] == '#') continue;
    for (unsigned char c : line)
      if (c < 0x20 && c != '\t') throw InvalidInputError(source, "corrupt header: binary bytes in the header");
    if (line.find(":=") != std::string::npos) continue;  // key/value pairs: not used here
    const auto colon = line.find(": ");
    if (colon == std::string::npos)
      throw InvalidInputError(source, "corrupt header: line '" + line.substr(0, 60) + "' is not 'field: value'");
    fields[line.substr(0, colon)] = std::string(trim(std::string_view(line).substr(colon + 2)));
  }
  if (first) throw InvalidInputError(source, "not a NRRD file (empty)");

  const auto field = [&](std::initializer_list<const char*> names) -> const std::string* {
    for (const char* n : names) {
      const auto it = fields.find(n);
      if (it != fields.end()) return &it->second;
    }
    return nullptr;
  };
  const auto require = [&](const char* name) -> const std::string& {
    const std::string* v = field({name});
    if (!v) throw InvalidInputError(source, std::string("header has no '") + name + "' field");
    return *v;
  };

  ScalarType type;
  if (!parse_type(require("type"), type))
    throw InvalidInputError(source, "unknown or unsupported type '" + require("type") + "'");
  std::int64_t dimension = 0;
  if (!parse_int64(require("dimension"), dimension) || dimension != 3)
    throw InvalidInputError(source, "dimension is '" + require("dimension") + "' (only 3D volumes are supported)");
  Index3 dims{0, 0, 0};
  {
    const auto tokens = split(require("sizes"), " \t");
    if (tokens.size() != 3)
      throw InvalidInputError(source, "sizes has " + std::to_string(tokens.size()) + " values, dimension is 3");
    for (std::size_t a = 0; a < 3; ++a)
      if (!parse_int64(tokens[a], dims[a]))
        throw InvalidInputError(source, "sizes has a non-integer '" + std::string(tokens[a]) + "'");
  }
  const std::uint64_t count = check_dims(source, dims, scalar_bytes(type), limits);
  const std::uint64_t payload = count * scalar_bytes(type);

  const std::string encoding = require("encoding");
  enum class Encoding { Raw, Gzip, Ascii } enc;
  if (encoding == "raw") enc = Encoding::Raw;
  else if (encoding == "gzip" || encoding == "gz") enc = Encoding::Gzip;
  else if (encoding == "ascii" || encoding == "text" || encoding == "txt") enc = Encoding::Ascii;
  else throw InvalidInputError(source, "encoding '" + encoding + "' not supported (raw, gzip, ascii)");

  bool big_endian = false;
  if (const auto* e = field({"endian"})) {
    if (*e == "big") big_endian = true;
    else if (*e != "little") throw InvalidInputError(source, "endian is '" + *e + "' (little or big)");
  } else if (scalar_bytes(type) > 1 && enc != Encoding::Ascii) {
    throw InvalidInputError(source, "header has no 'endian' field for multi-byte " + std::string(scalar_name(type)));
  }

  // Geometry.
  ImageVolume volume;
  volume.dims = dims;
  bool flip_ras = false;
  if (const auto* space = field({"space"})) {
    const std::string s = to_lower(*space);
    if (s == "left-posterior-superior" || s == "lps") flip_ras = false;
    else if (s == "right-anterior-superior" || s == "ras") flip_ras = true;
    else throw InvalidInputError(source, "space '" + *space + "' not supported (LPS or RAS)");
  } else if (const auto* sd = field({"space dimension"})) {
    if (trim(*sd) != "3") throw InvalidInputError(source, "space dimension is '" + *sd + "' (must be 3)");
  }
  double unit_scale = 1.0;
  if (const auto* units = field({"space units"})) {
    const auto tokens = split(*units, " \t");
    if (tokens.size() != 3) throw InvalidInputError(source, "space units must name 3 units");
    unit_scale = unit_to_mm(source, tokens[0]);
    for (const auto& t : tokens)
      if (unit_to_mm(source, t) != unit_scale) throw InvalidInputError(source, "space units differ between axes");
  }
  if (const auto* dirs = field({"space directions"})) {
    const auto v = parse_vectors(source, "space directions", *dirs);
    if (v.size() != 3) throw InvalidInputError(source, "space directions has " + std::to_string(v.size()) + " entries");
    for (int a = 0; a < 3; ++a) {
      if (!v[static_cast<std::size_t>(a)])
        throw InvalidInputError(source, "space directions: axis " + std::to_string(a) + " is 'none'");
      Eigen::Vector3d d = *v[static_cast<std::size_t>(a)] * unit_scale;
      if (flip_ras) d = lps_ras_flip(d);
      if (!d.allFinite()) throw InvalidInputError(source, "space directions are not finite");
      const double len = d.norm();
      volume.spacing_mm[a] = len;
      if (len > 0.0) volume.direction.col(a) = d / len;
    }
  } else if (const auto* sp = field({"spacings"})) {
    const auto tokens = split(*sp, " \t");
    if (tokens.size() != 3) throw InvalidInputError(source, "spacings has " + std::to_string(tokens.size()) + " values");
    for (int a = 0; a < 3; ++a)
      if (!parse_double(tokens[static_cast<std::size_t>(a)], volume.spacing_mm[a]))
        throw InvalidInputError(source, "spacings has a non-number '" + std::string(tokens[static_cast<std::size_t>(a)]) + "'");
    volume.spacing_mm *= unit_scale;
  } else {
    throw InvalidInputError(source, "header has neither 'space directions' nor 'spacings': voxel size unknown");
  }
  if (const auto* org = field({"space origin"})) {
    const auto v = parse_vectors(source, "space origin", *org);
    if (v.size() != 1 || !v[0]) throw InvalidInputError(source, "space origin must be one (x,y,z) vector");
    volume.origin_mm = *v[0] * unit_scale;
    if (flip_ras) volume.origin_mm = lps_ras_flip(volume.origin_mm);
  }
  check_geometry(source, volume.spacing_mm, volume.origin_mm, volume.direction);

  // Data bytes: attached after the blank line, or in the detached data file.
  std::vector<std::uint8_t> external;
  const std::uint8_t* data = nullptr;
  std::size_t data_size = 0;
  std::string data_source = source;
  if (const auto* df = field({"data file", "datafile"})) {
    if (df->rfind("LIST", 0) == 0 || df->find('%') != std::string::npos)
      throw InvalidInputError(source, "data file '" + *df + "' (lists and file patterns are not supported)");
    const fs::path data_path = path.parent_path() / *df;
    data_source = data_path.string();
    std::error_code ec;
    if (!fs::is_regular_file(data_path, ec))
      throw InvalidInputError(source, "data file " + data_path.string() + " does not exist");
    external = read_file_bytes(data_path, limits.max_bytes + kMaxHeaderBytes);
    data = external.data();
    data_size = external.size();
  } else {
    if (!blank_found) throw InvalidInputError(source, "truncated: no data after the header (and no 'data file')");
    data = bytes.data() + pos;
    data_size = bytes.size() - pos;
  }
  if (const auto* ls = field({"line skip", "lineskip"})) {
    std::int64_t lines = 0;
    if (!parse_int64(*ls, lines) || lines < 0) throw InvalidInputError(source, "line skip is '" + *ls + "'");
    for (std::int64_t l = 0; l < lines; ++l) {
      std::size_t k = 0;
      while (k < data_size && data[k] != '\n') ++k;
      if (k == data_size) throw InvalidInputError(data_source, "truncated: fewer lines than 'line skip'");
      data += k + 1;
      data_size -= k + 1;
    }
  }
  std::int64_t byte_skip = 0;
  if (const auto* bs = field({"byte skip", "byteskip"}))
    if (!parse_int64(*bs, byte_skip) || byte_skip < -1) throw InvalidInputError(source, "byte skip is '" + *bs + "'");
  if (byte_skip == -1 && enc != Encoding::Raw) throw InvalidInputError(source, "byte skip -1 needs raw encoding");

  volume.voxels.resize(static_cast<std::size_t>(count));
  if (enc == Encoding::Ascii) {
    const std::string_view body(reinterpret_cast<const char*>(data), data_size);
    std::size_t n = 0;
    for (auto token : split(body, " \t\r\n,")) {
      double v;
      if (!parse_double(token, v))
        throw InvalidInputError(data_source, "ascii data has a non-number '" + std::string(token.substr(0, 30)) + "'");
      if (n == count) throw InvalidInputError(data_source, "ascii data holds more values than sizes say");
      volume.voxels[n++] = static_cast<float>(v);
    }
    if (n != count)
      throw InvalidInputError(data_source, "truncated: ascii data holds " + std::to_string(n) + " values, sizes say " +
                                               std::to_string(count));
    return volume;
  }
  std::vector<std::uint8_t> inflated;
  if (enc == Encoding::Gzip) {
    const std::uint64_t expected = payload + static_cast<std::uint64_t>(byte_skip);
    inflated = inflate_bytes(data, data_size, data_source, expected, expected);
    data = inflated.data() + byte_skip;
    data_size = inflated.size() - static_cast<std::size_t>(byte_skip);
  } else {
    if (byte_skip == -1) byte_skip = data_size >= payload ? static_cast<std::int64_t>(data_size - payload) : 0;
    if (static_cast<std::uint64_t>(byte_skip) > data_size)
      throw InvalidInputError(data_source, "truncated: byte skip is past the end of the data");
    data += byte_skip;
    data_size -= static_cast<std::size_t>(byte_skip);
    if (data_size != payload)
      throw InvalidInputError(data_source, data_size < payload
                                               ? "truncated: data holds " + std::to_string(data_size) +
                                                     " bytes, header needs " + std::to_string(payload)
                                               : "data holds " + std::to_string(data_size) + " bytes, header needs " +
                                                     std::to_string(payload) + " (wrong sizes or type?)");
  }
  decode_scalars(data, static_cast<std::size_t>(count), type, big_endian, volume.voxels.data());
  return volume;
}

namespace {

template <class T>
void write_nrrd_impl(const fs::path& path, const Volume<T>& volume, const NrrdWriteOptions& options) {
  const std::string ext = lower_extension(path);
  if (ext != ".nrrd" && ext != ".nhdr") throw InvalidInputError(path.string(), "a NRRD file must end in .nrrd or .nhdr");
  check_writable(path.string(), volume);
  std::vector<std::uint8_t> payload = voxel_bytes(volume);
  if (options.gzip) payload = deflate_bytes(payload.data(), payload.size(), true);

  std::ostringstream h;
  h << "NRRD0004\n# Complete NRRD file format specification at:\n"
       "# http://teem.sourceforge.net/nrrd/format.html\n";
  h << "type: " << (scalar_type_of<T>() == ScalarType::Float32 ? "float" : "uint8") << "\n";
  h << "dimension: 3\nspace: left-posterior-superior\n";
  h << "sizes: " << volume.dims[0] << ' ' << volume.dims[1] << ' ' << volume.dims[2] << "\n";
  h << "space directions:";
  for (int a = 0; a < 3; ++a) {
    const Eigen::Vector3d d = volume.direction.col(a) * volume.spacing_mm[a];
    h << " (" << format_double(d.x()) << ',' << format_double(d.y()) << ',' << format_double(d.z()) << ')';
  }
  h << "\nkinds: domain domain domain\nendian: little\n";
  h << "encoding: " << (options.gzip ? "gzip" : "raw") << "\n";
  h << "space origin: (" << format_double(volume.origin_mm.x()) << ',' << format_double(volume.origin_mm.y()) << ','
    << format_double(volume.origin_mm.z()) << ")\n";
  if (ext == ".nrrd") {
    h << "\n";  // a blank line ends an attached header
    write_header_and_payload(path, h.str(), payload);
  } else {
    const std::string data_name = path.stem().string() + (options.gzip ? ".raw.gz" : ".raw");
    h << "data file: " << data_name << "\n";
    write_header_and_payload(path, h.str(), payload, path.parent_path() / data_name);
  }
}

}  // namespace

void write_nrrd(const fs::path& path, const ImageVolume& volume, const NrrdWriteOptions& options) {
  write_nrrd_impl(path, volume, options);
}
void write_nrrd(const fs::path& path, const Mask& mask, const NrrdWriteOptions& options) {
  write_nrrd_impl(path, mask, options);
}

}  // namespace gwsim::segmentation
