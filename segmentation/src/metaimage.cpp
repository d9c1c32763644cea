// MetaImage (.mha / .mhd), as written by ITK's MetaIO.

#include "gwsim/segmentation/image_io.h"

#include "image_io_internal.h"

#include <gwsim/core/error.h>

#include <map>
#include <sstream>

namespace gwsim::segmentation {

namespace fs = std::filesystem;
using namespace detail;

namespace {

constexpr std::size_t kMaxHeaderBytes = 1 << 20;

bool parse_element_type(const std::string& name, ScalarType& type) {
  static const std::map<std::string, ScalarType> kTypes = {
      {"MET_UCHAR", ScalarType::UInt8},      {"MET_CHAR", ScalarType::Int8},
      {"MET_USHORT", ScalarType::UInt16},    {"MET_SHORT", ScalarType::Int16},
      {"MET_UINT", ScalarType::UInt32},      {"MET_INT", ScalarType::Int32},
      {"MET_ULONG_LONG", ScalarType::UInt64}, {"MET_LONG_LONG", ScalarType::Int64},
      {"MET_FLOAT", ScalarType::Float32},    {"MET_DOUBLE", ScalarType::Float64}};
  const auto it = kTypes.find(name);
  if (it == kTypes.end()) return false;
  type = it->second;
  return true;
}

const char* element_type_name(ScalarType type) {
  switch (type) {
    case ScalarType::UInt8: return "MET_UCHAR";
    case ScalarType::Int8: return "MET_CHAR";
    case ScalarType::UInt16: return "MET_USHORT";
    case ScalarType::Int16: return "MET_SHORT";
    case ScalarType::UInt32: return "MET_UINT";
    case ScalarType::Int32: return "MET_INT";
    case ScalarType::UInt64: return "MET_ULONG_LONG";
    case ScalarType::Int64: return "MET_LONG_LONG";
    case ScalarType::Float32: return "MET_FLOAT";
    case ScalarType::Float64: return "MET_DOUBLE";
  }
  return "?";
}

bool parse_bool(const std::string& value, bool& out) {
  const std::string v = to_lower(value);
  if (v == "true" || v == "1") return (out = true), true;
  if (v == "false" || v == "0") return (out = false), true;
  return false;
}

std::vector<double> parse_doubles(const std::string& source, const std::string& key, const std::string& value,
                                  std::size_t expected) {
  std::vector<double> out;
  for (auto token : split(value, " \t")) {
    double d;
    if (!parse_double(token, d)) throw InvalidInputError(source, "header field " + key + " has a non-number '" +
                                                                     std::string(token) + "'");
    out.push_back(d);
  }
  if (out.size() != expected)
    throw InvalidInputError(source, "header field " + key + " has " + std::to_string(out.size()) +
                                        " values, expected " + std::to_string(expected));
  return out;
}

}  // namespace

ImageVolume read_metaimage(const fs::path& path, const VolumeReadOptions& options) {
  const std::string source = path.string();
  require_file(path);
  const ReadLimits& limits = options.limits;
  const std::vector<std::uint8_t> bytes = read_file_bytes(path, limits.max_bytes + kMaxHeaderBytes);

  // Header: "Key = Value" lines up to and including ElementDataFile, which must come last.
  std::map<std::string, std::string> fields;
  std::size_t pos = 0;
  bool found_data_file = false;
  while (pos < bytes.size() && pos < kMaxHeaderBytes) {
    std::size_t end = pos;
    while (end < bytes.size() && bytes[end] != '\n') ++end;
    const std::string line(reinterpret_cast<const char*>(bytes.data()) + pos, end - pos);
    pos = end < bytes.size() ? end + 1 : end;
    const std::string_view trimmed = trim(line);
    if (trimmed.empty()) continue;
    for (unsigned char c : trimmed)
      if (c < 0x20 && c != '\t')
        throw InvalidInputError(source, "corrupt header: binary bytes before ElementDataFile");
    const auto eq = trimmed.find('=');
    if (eq == std::string_view::npos)
      throw InvalidInputError(source, "corrupt header: line '" + std::string(trimmed.substr(0, 60)) +
                                          "' is not 'Key = Value'");
    const std::string key(trim(trimmed.substr(0, eq)));
    const std::string value(trim(trimmed.substr(eq + 1)));
    fields[key] = value;
    if (key == "ElementDataFile") {
      found_data_file = true;
      break;
    }
  }
  if (!found_data_file) throw InvalidInputError(source, "corrupt header: no ElementDataFile field");
  const std::size_t data_start = pos;

  const auto field = [&](std::initializer_list<const char*> names) -> const std::string* {
    for (const char* n : names) {
      const auto it = fields.find(n);
      if (it != fields.end()) return &it->second;
    }
    return nullptr;
  };

  if (const auto* ot = field({"ObjectType"}); ot && *ot != "Image")
    throw InvalidInputError(source, "ObjectType is '" + *ot + "', not Image");
  const std::string* ndims_text = field({"NDims"});
  std::int64_t ndims = 0;
  if (!ndims_text) throw InvalidInputError(source, "header has no NDims");
  if (!parse_int64(*ndims_text, ndims) || ndims < 2 || ndims > 3)
    throw InvalidInputError(source, "NDims is '" + *ndims_text + "' (only 2 or 3 are supported)");
  const auto n = static_cast<std::size_t>(ndims);

  const std::string* dimsize = field({"DimSize"});
  if (!dimsize) throw InvalidInputError(source, "header has no DimSize");
  Index3 dims{1, 1, 1};
  {
    const auto tokens = split(*dimsize, " \t");
    if (tokens.size() != n)
      throw InvalidInputError(source, "DimSize has " + std::to_string(tokens.size()) + " values, NDims is " +
                                          std::to_string(n));
    for (std::size_t a = 0; a < n; ++a)
      if (!parse_int64(tokens[a], dims[a]))
        throw InvalidInputError(source, "DimSize has a non-integer '" + std::string(tokens[a]) + "'");
  }

  const std::string* type_text = field({"ElementType"});
  if (!type_text) throw InvalidInputError(source, "header has no ElementType");
  ScalarType type;
  if (!parse_element_type(*type_text, type))
    throw InvalidInputError(source, "unknown or unsupported ElementType '" + *type_text + "'");
  if (const auto* ch = field({"ElementNumberOfChannels"}); ch && trim(*ch) != "1")
    throw InvalidInputError(source, "ElementNumberOfChannels is " + *ch + " (only scalar images are supported)");

  const std::uint64_t count = check_dims(source, dims, scalar_bytes(type), limits);
  const std::uint64_t payload = count * scalar_bytes(type);

  ImageVolume volume;
  volume.dims = dims;
  if (const auto* sp = field({"ElementSpacing", "ElementSize"})) {
    const auto v = parse_doubles(source, "ElementSpacing", *sp, n);
    for (std::size_t a = 0; a < n; ++a) volume.spacing_mm[static_cast<Eigen::Index>(a)] = v[a];
  }
  if (const auto* off = field({"Offset", "Position", "Origin"})) {
    const auto v = parse_doubles(source, "Offset", *off, n);
    for (std::size_t a = 0; a < n; ++a) volume.origin_mm[static_cast<Eigen::Index>(a)] = v[a];
  }
  if (const auto* tm = field({"TransformMatrix", "Rotation", "Orientation"})) {
    // ITK writes the direction of axis c as the c-th group of NDims values.
    const auto v = parse_doubles(source, "TransformMatrix", *tm, n * n);
    for (std::size_t c = 0; c < n; ++c)
      for (std::size_t r = 0; r < n; ++r)
        volume.direction(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = v[c * n + r];
  }
  check_geometry(source, volume.spacing_mm, volume.origin_mm, volume.direction);

  bool big_endian = false;
  if (const auto* msb = field({"BinaryDataByteOrderMSB", "ElementByteOrderMSB"}))
    if (!parse_bool(*msb, big_endian)) throw InvalidInputError(source, "BinaryDataByteOrderMSB is '" + *msb + "'");
  bool compressed = false;
  if (const auto* c = field({"CompressedData"}))
    if (!parse_bool(*c, compressed)) throw InvalidInputError(source, "CompressedData is '" + *c + "'");
  if (const auto* b = field({"BinaryData"})) {
    bool binary = true;
    if (!parse_bool(*b, binary) || !binary)
      throw InvalidInputError(source, "BinaryData is '" + *b + "' (ASCII MetaImage is not supported)");
  }
  std::int64_t compressed_size = -1;
  if (const auto* cs = field({"CompressedDataSize"}))
    if (!parse_int64(*cs, compressed_size) || compressed_size < 0)
      throw InvalidInputError(source, "CompressedDataSize is '" + *cs + "'");

  // Locate the data bytes.
  const std::string& data_file = fields["ElementDataFile"];
  std::vector<std::uint8_t> external;
  const std::uint8_t* data = nullptr;
  std::size_t data_size = 0;
  std::string data_source = source;
  if (data_file == "LOCAL") {
    data = bytes.data() + data_start;
    data_size = bytes.size() - data_start;
  } else {
    if (data_file.empty() || data_file.rfind("LIST", 0) == 0 || data_file.find('%') != std::string::npos)
      throw InvalidInputError(source, "ElementDataFile '" + data_file +
                                          "' (lists and file patterns are not supported; use LOCAL or one file)");
    const fs::path data_path = path.parent_path() / data_file;
    data_source = data_path.string();
    std::error_code ec;
    if (!fs::is_regular_file(data_path, ec))
      throw InvalidInputError(source, "data file " + data_path.string() + " does not exist");
    external = read_file_bytes(data_path, limits.max_bytes + kMaxHeaderBytes);
    data = external.data();
    data_size = external.size();
    if (const auto* hs = field({"HeaderSize"})) {
      std::int64_t skip = 0;
      if (!parse_int64(*hs, skip) || skip < -1) throw InvalidInputError(source, "HeaderSize is '" + *hs + "'");
      if (skip == -1) {
        if (compressed) throw InvalidInputError(source, "HeaderSize = -1 with compressed data");
        skip = data_size >= payload ? static_cast<std::int64_t>(data_size - payload) : 0;
      }
      if (static_cast<std::uint64_t>(skip) > data_size)
        throw InvalidInputError(data_source, "HeaderSize " + std::to_string(skip) + " is past the end of the file");
      data += skip;
      data_size -= static_cast<std::size_t>(skip);
    }
  }

  std::vector<std::uint8_t> inflated;
  if (compressed) {
    if (compressed_size >= 0) {
      if (static_cast<std::uint64_t>(compressed_size) > data_size)
        throw InvalidInputError(data_source, "truncated: CompressedDataSize is " + std::to_string(compressed_size) +
                                                 " bytes, only " + std::to_string(data_size) + " present");
      data_size = static_cast<std::size_t>(compressed_size);
    }
    inflated = inflate_bytes(data, data_size, data_source, payload, payload);
    data = inflated.data();
    data_size = inflated.size();
  } else if (data_size != payload) {
    throw InvalidInputError(data_source, data_size < payload
                                             ? "truncated: data holds " + std::to_string(data_size) +
                                                   " bytes, header needs " + std::to_string(payload)
                                             : "data holds " + std::to_string(data_size) + " bytes, header needs " +
                                                   std::to_string(payload) + " (wrong DimSize or ElementType?)");
  }

  volume.voxels.resize(static_cast<std::size_t>(count));
  decode_scalars(data, static_cast<std::size_t>(count), type, big_endian, volume.voxels.data());
  return volume;
}

namespace {

template <class T>
void write_metaimage_impl(const fs::path& path, const Volume<T>& volume, const MetaImageWriteOptions& options) {
  const std::string ext = lower_extension(path);
  if (ext != ".mha" && ext != ".mhd")
    throw InvalidInputError(path.string(), "a MetaImage file must end in .mha or .mhd");
  check_writable(path.string(), volume);
  std::vector<std::uint8_t> payload = voxel_bytes(volume);
  if (options.compress) payload = deflate_bytes(payload.data(), payload.size(), false);

  std::ostringstream h;
  h << "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n";
  h << "CompressedData = " << (options.compress ? "True" : "False") << "\n";
  if (options.compress) h << "CompressedDataSize = " << payload.size() << "\n";
  h << "TransformMatrix =";
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) h << ' ' << format_double(volume.direction(r, c));
  h << "\nOffset =";
  for (int a = 0; a < 3; ++a) h << ' ' << format_double(volume.origin_mm[a]);
  h << "\nCenterOfRotation = 0 0 0\nElementSpacing =";
  for (int a = 0; a < 3; ++a) h << ' ' << format_double(volume.spacing_mm[a]);
  h << "\nDimSize = " << volume.dims[0] << ' ' << volume.dims[1] << ' ' << volume.dims[2] << "\n";
  h << "ElementType = " << element_type_name(scalar_type_of<T>()) << "\n";

  if (ext == ".mha") {
    h << "ElementDataFile = LOCAL\n";
    write_header_and_payload(path, h.str(), payload);
  } else {
    const std::string data_name = path.stem().string() + (options.compress ? ".zraw" : ".raw");
    h << "ElementDataFile = " << data_name << "\n";
    write_header_and_payload(path, h.str(), payload, path.parent_path() / data_name);
  }
}

}  // namespace

void write_metaimage(const fs::path& path, const ImageVolume& volume, const MetaImageWriteOptions& options) {
  write_metaimage_impl(path, volume, options);
}
void write_metaimage(const fs::path& path, const Mask& mask, const MetaImageWriteOptions& options) {
  write_metaimage_impl(path, mask, options);
}

}  // namespace gwsim::segmentation
