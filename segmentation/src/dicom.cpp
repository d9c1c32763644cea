// DICOM CT series (a folder of single-frame slices), read and written with GDCM.

#include "gwsim/segmentation/image_io.h"

#include "image_io_internal.h"

#include <gwsim/core/error.h>

#include <Eigen/Geometry>
#include <gdcmAttribute.h>
#include <gdcmDataElement.h>
#include <gdcmImage.h>
#include <gdcmImageHelper.h>
#include <gdcmImageReader.h>
#include <gdcmImageWriter.h>
#include <gdcmMediaStorage.h>
#include <gdcmPhotometricInterpretation.h>
#include <gdcmPixelFormat.h>
#include <gdcmReader.h>
#include <gdcmTrace.h>
#include <gdcmTransferSyntax.h>
#include <gdcmUIDGenerator.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>

namespace gwsim::segmentation {

namespace fs = std::filesystem;
using namespace detail;

namespace {

constexpr const char* kCtImageStorage = "1.2.840.10008.5.1.4.1.1.2";
constexpr const char* kMediaStorageDirectory = "1.2.840.10008.1.3.10";

bool has_dicm_preamble(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  char buf[132];
  if (!in.read(buf, sizeof(buf))) return false;
  return std::memcmp(buf + 128, "DICM", 4) == 0;
}

std::optional<std::string> tag_string(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element) {
  const gdcm::Tag tag(group, element);
  if (!ds.FindDataElement(tag)) return std::nullopt;
  const gdcm::DataElement& de = ds.GetDataElement(tag);
  const gdcm::ByteValue* bv = de.GetByteValue();
  if (!bv || bv->GetLength() == 0) return std::nullopt;
  std::string s(bv->GetPointer(), bv->GetLength());
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  while (!s.empty() && s.front() == ' ') s.erase(s.begin());
  return s;
}

/// A DS (decimal string) tag with exactly `count` values; nullopt when absent.
std::optional<std::vector<double>> tag_decimals(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element,
                                                std::size_t count, const std::string& source, const char* name) {
  const auto s = tag_string(ds, group, element);
  if (!s) return std::nullopt;
  std::vector<double> values;
  for (auto token : split(*s, "\\")) {
    double v;
    if (!parse_double(token, v) || !std::isfinite(v))
      throw InvalidInputError(source, std::string(name) + " has a non-number '" + std::string(token) + "'");
    values.push_back(v);
  }
  if (values.size() != count)
    throw InvalidInputError(source, std::string(name) + " has " + std::to_string(values.size()) + " values, expected " +
                                        std::to_string(count));
  return values;
}

struct SliceHeader {
  fs::path file;
  std::string series_uid;
  Eigen::Vector3d position;
  Eigen::Vector3d row_cosine, column_cosine;
  double row_spacing = 0, column_spacing = 0;  // PixelSpacing: between rows, between columns
  unsigned rows = 0, columns = 0, frames = 1;
  gdcm::PixelFormat pixel_format;
  std::string photometric;
  double slope = 1.0, intercept = 0.0;
  std::optional<double> slice_thickness;
  double along_normal = 0.0;
};

std::uint16_t u16(const std::vector<std::uint8_t>& b, std::size_t at) {
  return static_cast<std::uint16_t>(b[at] | (b[at + 1] << 8));
}
std::uint32_t u32(const std::vector<std::uint8_t>& b, std::size_t at) {
  return static_cast<std::uint32_t>(b[at]) | (static_cast<std::uint32_t>(b[at + 1]) << 8) |
         (static_cast<std::uint32_t>(b[at + 2]) << 16) | (static_cast<std::uint32_t>(b[at + 3]) << 24);
}

/// Walks the element structure of a Part-10 file (little-endian explicit or implicit VR) up to
/// the top-level pixel data, checking that every length stays inside the file. The system GDCM
/// is built with assertions and aborts on some truncated files, so GDCM only sees files that
/// pass this walk.
void check_dicom_structure(const std::vector<std::uint8_t>& b, const std::string& source) {
  constexpr std::uint32_t kUndefined = 0xffffffffu;
  const std::size_t size = b.size();
  const auto truncated = [&](const std::string& what) {
    return InvalidInputError(source, "truncated or corrupt DICOM file: " + what);
  };
  const auto tag_name = [](std::uint16_t g, std::uint16_t e) {
    char buf[16];
    std::snprintf(buf, sizeof(buf), "(%04x,%04x)", g, e);
    return std::string(buf);
  };
  const auto long_vr = [](char a, char c) {
    static const char* kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "UC", "UN", "UR", "UT", "SV", "UV"};
    for (const char* v : kLong)
      if (v[0] == a && v[1] == c) return true;
    return false;
  };
  static const char* kVrs[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS", "LO", "LT", "OB",
                               "OD", "OF", "OL", "OV", "OW", "PN", "SH", "SL", "SQ", "SS", "ST", "SV", "TM",
                               "UC", "UI", "UL", "UN", "UR", "US", "UT", "UV"};
  const auto known_vr = [&](char a, char c) {
    for (const char* v : kVrs)
      if (v[0] == a && v[1] == c) return true;
    return false;
  };
  // The VR each file-meta element must have (GDCM asserts on some mismatches).
  const auto meta_vr = [](std::uint16_t e) -> const char* {
    switch (e) {
      case 0x0000: return "UL";
      case 0x0001: case 0x0102: return "OB";
      case 0x0002: case 0x0003: case 0x0010: case 0x0012: case 0x0100: return "UI";
      case 0x0013: return "SH";
      case 0x0016: case 0x0017: case 0x0018: return "AE";
      default: return nullptr;
    }
  };
  std::size_t pos = 132;
  std::string transfer_syntax;
  int previous_meta = -1;
  // File meta information: always explicit VR little endian.
  while (pos + 8 <= size && u16(b, pos) == 0x0002) {
    const std::uint16_t e = u16(b, pos + 2);
    const char v0 = static_cast<char>(b[pos + 4]), v1 = static_cast<char>(b[pos + 5]);
    const char* expected_vr = meta_vr(e);
    if (!expected_vr || expected_vr[0] != v0 || expected_vr[1] != v1 || static_cast<int>(e) <= previous_meta)
      throw truncated("malformed file meta element " + tag_name(2, e));
    previous_meta = e;
    std::size_t header = 8;
    std::uint32_t len = u16(b, pos + 6);
    if (long_vr(v0, v1)) {
      if (pos + 12 > size) throw truncated("file meta information");
      header = 12;
      len = u32(b, pos + 8);
    }
    if (len == kUndefined || pos + header + len > size) throw truncated("file meta element " + tag_name(2, e));
    if (v0 == 'U' && v1 == 'I') {
      for (std::size_t k = 0; k < len; ++k) {
        const unsigned char c = b[pos + header + k];
        if (!((c >= '0' && c <= '9') || c == '.' || (c == 0 && k + 1 == len)))
          throw truncated("malformed UID in file meta element " + tag_name(2, e));
      }
    }
    if (e == 0x0010) {
      transfer_syntax.assign(reinterpret_cast<const char*>(b.data() + pos + header), len);
      while (!transfer_syntax.empty() && (transfer_syntax.back() == '\0' || transfer_syntax.back() == ' '))
        transfer_syntax.pop_back();
    }
    pos += header + len;
  }
  if (transfer_syntax.empty()) throw truncated("no transfer syntax in the file meta information");
  if (transfer_syntax == "1.2.840.10008.1.2.2" || transfer_syntax == "1.2.840.10008.1.2.1.99")
    throw InvalidInputError(source, "transfer syntax " + transfer_syntax + " (big endian / deflated) is not supported");
  const bool explicit_vr = transfer_syntax != "1.2.840.10008.1.2";

  struct Frame {
    std::size_t end;
    bool undefined;
  };
  std::vector<Frame> stack;
  while (true) {
    while (!stack.empty() && !stack.back().undefined && pos >= stack.back().end) {
      if (pos > stack.back().end) throw truncated("a sequence overruns its length");
      stack.pop_back();
    }
    if (pos == size) {
      if (!stack.empty()) throw truncated("a sequence is not closed");
      throw InvalidInputError(source, "no pixel data (not an image)");
    }
    if (pos + 8 > size) throw truncated("partial element header at byte " + std::to_string(pos));
    const std::uint16_t g = u16(b, pos), e = u16(b, pos + 2);
    if (g == 0xfffe) {
      const std::uint32_t len = u32(b, pos + 4);
      pos += 8;
      if (e == 0xe0dd) {
        if (stack.empty() || !stack.back().undefined) throw truncated("unexpected sequence delimiter");
        stack.pop_back();
      } else if (e == 0xe000) {
        if (len != kUndefined && pos + len > size) throw truncated("a sequence item runs past the end");
      } else if (e != 0xe00d) {
        throw truncated("bad item tag " + tag_name(g, e));
      }
      continue;
    }
    std::size_t header = 8;
    std::uint32_t len;
    bool sequence = false;
    if (explicit_vr) {
      const char v0 = static_cast<char>(b[pos + 4]), v1 = static_cast<char>(b[pos + 5]);
      if (!known_vr(v0, v1)) throw truncated("bad VR at element " + tag_name(g, e));
      if (long_vr(v0, v1)) {
        if (pos + 12 > size) throw truncated("partial element header " + tag_name(g, e));
        header = 12;
        len = u32(b, pos + 8);
      } else {
        len = u16(b, pos + 6);
      }
      sequence = (v0 == 'S' && v1 == 'Q') || (v0 == 'U' && v1 == 'N' && len == kUndefined);
    } else {
      len = u32(b, pos + 4);
      sequence = len == kUndefined;
    }
    pos += header;
    if (g == 0x7fe0 && e == 0x0010 && stack.empty()) {
      if (len == kUndefined) {
        // Encapsulated (compressed) frames: items until the sequence delimiter.
        while (true) {
          if (pos + 8 > size) throw truncated("encapsulated pixel data");
          const std::uint16_t ig = u16(b, pos), ie = u16(b, pos + 2);
          const std::uint32_t ilen = u32(b, pos + 4);
          pos += 8;
          if (ig == 0xfffe && ie == 0xe0dd) return;
          if (ig != 0xfffe || ie != 0xe000 || ilen == kUndefined || pos + ilen > size)
            throw truncated("encapsulated pixel data");
          pos += ilen;
        }
      }
      if (pos + len > size)
        throw InvalidInputError(source, "truncated: pixel data needs " + std::to_string(len) + " bytes, " +
                                            std::to_string(size - pos) + " present");
      return;
    }
    if (sequence) {
      stack.push_back({len == kUndefined ? 0 : pos + len, len == kUndefined});
      if (len != kUndefined && pos + len > size) throw truncated("sequence " + tag_name(g, e) + " runs past the end");
      continue;
    }
    if (len == kUndefined) throw truncated("undefined length on element " + tag_name(g, e));
    if (pos + len > size) throw truncated("element " + tag_name(g, e) + " runs past the end of the file");
    pos += len;
  }
}

/// Parses one slice's header (stops before the pixel data). nullopt for a DICOMDIR.
std::optional<SliceHeader> read_slice_header(const fs::path& file, const ReadLimits& limits) {
  const std::string source = file.string();
  check_dicom_structure(read_file_bytes(file, limits.max_bytes), source);
  gdcm::Reader reader;
  reader.SetFileName(source.c_str());
  if (!reader.ReadUpToTag(gdcm::Tag(0x7fe0, 0x0010)))
    throw InvalidInputError(source, "cannot parse the DICOM header (corrupt or truncated file)");
  const gdcm::File& f = reader.GetFile();
  const gdcm::DataSet& ds = f.GetDataSet();
  if (tag_string(ds, 0x0008, 0x0016) == std::string(kMediaStorageDirectory)) return std::nullopt;

  SliceHeader h;
  h.file = file;
  h.series_uid = tag_string(ds, 0x0020, 0x000e).value_or("");
  const auto ipp = tag_decimals(ds, 0x0020, 0x0032, 3, source, "ImagePositionPatient");
  const auto iop = tag_decimals(ds, 0x0020, 0x0037, 6, source, "ImageOrientationPatient");
  const auto ps = tag_decimals(ds, 0x0028, 0x0030, 2, source, "PixelSpacing");
  if (!ipp) throw InvalidInputError(source, "no ImagePositionPatient (0020,0032): cannot place the slice");
  if (!iop) throw InvalidInputError(source, "no ImageOrientationPatient (0020,0037): cannot orient the slice");
  if (!ps) throw InvalidInputError(source, "no PixelSpacing (0028,0030): voxel size unknown");
  h.position = Eigen::Vector3d((*ipp)[0], (*ipp)[1], (*ipp)[2]);
  h.row_cosine = Eigen::Vector3d((*iop)[0], (*iop)[1], (*iop)[2]);
  h.column_cosine = Eigen::Vector3d((*iop)[3], (*iop)[4], (*iop)[5]);
  const double rn = h.row_cosine.norm(), cn = h.column_cosine.norm();
  if (std::abs(rn - 1.0) > 1e-3 || std::abs(cn - 1.0) > 1e-3 || std::abs(h.row_cosine.dot(h.column_cosine)) > 1e-3)
    throw InvalidInputError(source, "ImageOrientationPatient is not two orthogonal unit vectors");
  h.row_cosine /= rn;
  h.column_cosine /= cn;
  h.row_spacing = (*ps)[0];
  h.column_spacing = (*ps)[1];
  if (!(h.row_spacing > 0.0) || !(h.column_spacing > 0.0))
    throw InvalidInputError(source, "PixelSpacing must be positive");

  // Image pixel module, checked here: GDCM asserts (aborts) on some inconsistent values.
  const auto us = [&](std::uint16_t element, const char* name) -> unsigned {
    const gdcm::Tag tag(0x0028, element);
    const gdcm::ByteValue* bv = ds.FindDataElement(tag) ? ds.GetDataElement(tag).GetByteValue() : nullptr;
    if (!bv || bv->GetLength() != 2)
      throw InvalidInputError(source, std::string("missing or malformed ") + name + " (0028," + [&] {
        char buf[8];
        std::snprintf(buf, sizeof(buf), "%04x", element);
        return std::string(buf);
      }() + ")");
    const auto* p = reinterpret_cast<const unsigned char*>(bv->GetPointer());
    return static_cast<unsigned>(p[0] | (p[1] << 8));
  };
  h.rows = us(0x0010, "Rows");
  h.columns = us(0x0011, "Columns");
  if (h.rows == 0 || h.columns == 0) throw InvalidInputError(source, "Rows or Columns is 0");
  if (const auto frames = tag_string(ds, 0x0028, 0x0008)) {
    std::int64_t nf = 0;
    if (!parse_int64(*frames, nf) || nf < 1) throw InvalidInputError(source, "NumberOfFrames is '" + *frames + "'");
    h.frames = static_cast<unsigned>(std::min<std::int64_t>(nf, 1 << 30));
  }
  if (h.frames != 1)
    throw InvalidInputError(source, "multi-frame image (" + std::to_string(h.frames) +
                                        " frames) is not supported: give a series of single-frame slices");
  const unsigned samples = us(0x0002, "SamplesPerPixel");
  if (samples != 1)
    throw InvalidInputError(source, "SamplesPerPixel is " + std::to_string(samples) + " (only grayscale CT is supported)");
  const unsigned allocated = us(0x0100, "BitsAllocated"), stored = us(0x0101, "BitsStored");
  const unsigned high_bit = us(0x0102, "HighBit"), representation = us(0x0103, "PixelRepresentation");
  if ((allocated != 8 && allocated != 16 && allocated != 32) || stored == 0 || stored > allocated ||
      high_bit >= allocated || representation > 1)
    throw InvalidInputError(source, "inconsistent pixel format: BitsAllocated " + std::to_string(allocated) +
                                        ", BitsStored " + std::to_string(stored) + ", HighBit " +
                                        std::to_string(high_bit) + ", PixelRepresentation " +
                                        std::to_string(representation));
  h.pixel_format = gdcm::PixelFormat(1, static_cast<unsigned short>(allocated), static_cast<unsigned short>(stored),
                                     static_cast<unsigned short>(high_bit), static_cast<unsigned short>(representation));
  h.photometric = tag_string(ds, 0x0028, 0x0004).value_or("MONOCHROME2");
  if (h.photometric != "MONOCHROME2" && h.photometric != "MONOCHROME1")
    throw InvalidInputError(source, "PhotometricInterpretation " + h.photometric + " (grayscale needed)");
  if (const auto v = tag_decimals(ds, 0x0028, 0x1053, 1, source, "RescaleSlope")) h.slope = (*v)[0];
  if (const auto v = tag_decimals(ds, 0x0028, 0x1052, 1, source, "RescaleIntercept")) h.intercept = (*v)[0];
  if (h.slope == 0.0) throw InvalidInputError(source, "RescaleSlope is 0");
  if (const auto v = tag_decimals(ds, 0x0018, 0x0050, 1, source, "SliceThickness")) h.slice_thickness = (*v)[0];
  return h;
}

bool scalar_of(const gdcm::PixelFormat& pf, ScalarType& type) {
  switch (pf.GetScalarType()) {
    case gdcm::PixelFormat::UINT8: type = ScalarType::UInt8; return true;
    case gdcm::PixelFormat::INT8: type = ScalarType::Int8; return true;
    case gdcm::PixelFormat::UINT16: type = ScalarType::UInt16; return true;
    case gdcm::PixelFormat::INT16: type = ScalarType::Int16; return true;
    case gdcm::PixelFormat::UINT32: type = ScalarType::UInt32; return true;
    case gdcm::PixelFormat::INT32: type = ScalarType::Int32; return true;
    case gdcm::PixelFormat::FLOAT32: type = ScalarType::Float32; return true;
    case gdcm::PixelFormat::FLOAT64: type = ScalarType::Float64; return true;
    default: return false;
  }
}

/// Keeps only the BitsStored low bits of 8/16-bit integers (sign-extending signed ones): the
/// bits above may hold overlays or junk.
void mask_stored_bits(std::vector<char>& buf, const gdcm::PixelFormat& pf) {
  const unsigned allocated = pf.GetBitsAllocated(), stored = pf.GetBitsStored();
  if (stored == 0 || stored >= allocated || (allocated != 8 && allocated != 16)) return;
  const bool is_signed = pf.GetPixelRepresentation() == 1;
  const std::uint32_t mask = (1u << stored) - 1u, sign = 1u << (stored - 1);
  const auto fix = [&](std::uint32_t v) {
    v &= mask;
    if (is_signed && (v & sign)) v |= ~mask;
    return v;
  };
  if (allocated == 8) {
    for (char& c : buf) c = static_cast<char>(fix(static_cast<std::uint8_t>(c)));
  } else {
    for (std::size_t n = 0; n + 1 < buf.size(); n += 2) {
      std::uint16_t v;
      std::memcpy(&v, buf.data() + n, 2);
      v = static_cast<std::uint16_t>(fix(v));
      std::memcpy(buf.data() + n, &v, 2);
    }
  }
}

/// GDCM prints warnings and errors to stderr; every problem reaches the caller as an exception here.
void quiet_gdcm() {
  static const bool once = [] {
    gdcm::Trace::WarningOff();
    gdcm::Trace::ErrorOff();
    gdcm::Trace::DebugOff();
    return true;
  }();
  (void)once;
}

}  // namespace

ImageVolume read_dicom_series(const fs::path& folder, const VolumeReadOptions& options) {
  quiet_gdcm();
  const std::string source = folder.string();
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw InvalidInputError(source, "DICOM folder does not exist");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    if (!entry.is_regular_file()) continue;
    const std::string name = entry.path().filename().string();
    if (name.empty() || name[0] == '.' || name == "DICOMDIR") continue;
    if (has_dicm_preamble(entry.path())) files.push_back(entry.path());
  }
  if (ec) throw IoError(source, "cannot list folder: " + ec.message());
  if (files.empty()) throw InvalidInputError(source, "folder holds no DICOM files (none has the DICM preamble)");
  std::sort(files.begin(), files.end());

  std::vector<SliceHeader> slices;
  for (const auto& f : files)
    if (auto h = read_slice_header(f, options.limits)) slices.push_back(std::move(*h));
  if (slices.empty()) throw InvalidInputError(source, "folder holds no DICOM image slices");

  // One series of like slices only.
  const SliceHeader& ref = slices.front();
  for (const SliceHeader& s : slices) {
    const std::string fsrc = s.file.string();
    if (s.series_uid != ref.series_uid)
      throw InvalidInputError(source, "folder mixes DICOM series: " + ref.file.filename().string() + " is series '" +
                                          ref.series_uid + "', " + s.file.filename().string() + " is series '" +
                                          s.series_uid + "' (put one series per folder)");
    if (s.rows != ref.rows || s.columns != ref.columns)
      throw InvalidInputError(fsrc, "slice is " + std::to_string(s.columns) + " x " + std::to_string(s.rows) + ", but " +
                                        ref.file.filename().string() + " is " + std::to_string(ref.columns) + " x " +
                                        std::to_string(ref.rows) + " (inconsistent series)");
    if (s.pixel_format.GetBitsAllocated() != ref.pixel_format.GetBitsAllocated() ||
        s.pixel_format.GetPixelRepresentation() != ref.pixel_format.GetPixelRepresentation())
      throw InvalidInputError(fsrc, "pixel type differs from " + ref.file.filename().string() + " (inconsistent series)");
    if ((s.row_cosine - ref.row_cosine).norm() > 1e-4 || (s.column_cosine - ref.column_cosine).norm() > 1e-4)
      throw InvalidInputError(fsrc, "ImageOrientationPatient differs from " + ref.file.filename().string() +
                                        " (inconsistent series)");
    if (std::abs(s.row_spacing - ref.row_spacing) > 1e-6 * ref.row_spacing ||
        std::abs(s.column_spacing - ref.column_spacing) > 1e-6 * ref.column_spacing)
      throw InvalidInputError(fsrc, "PixelSpacing differs from " + ref.file.filename().string() +
                                        " (inconsistent series)");
  }
  ScalarType type;
  if (!scalar_of(ref.pixel_format, type))
    throw InvalidInputError(ref.file.string(), "unsupported pixel type (BitsAllocated " +
                                                   std::to_string(ref.pixel_format.GetBitsAllocated()) + ")");

  // Order along the slice normal, not by file name.
  const Eigen::Vector3d normal = ref.row_cosine.cross(ref.column_cosine).normalized();
  for (SliceHeader& s : slices) s.along_normal = normal.dot(s.position);
  std::sort(slices.begin(), slices.end(),
            [](const SliceHeader& a, const SliceHeader& b) { return a.along_normal < b.along_normal; });

  ImageVolume volume;
  const auto n = static_cast<std::int64_t>(slices.size());
  volume.dims = {static_cast<std::int64_t>(ref.columns), static_cast<std::int64_t>(ref.rows), n};
  volume.origin_mm = slices.front().position;
  volume.direction.col(0) = ref.row_cosine;
  volume.direction.col(1) = ref.column_cosine;
  volume.spacing_mm[0] = ref.column_spacing;
  volume.spacing_mm[1] = ref.row_spacing;
  const double tolerance_mm = 1e-3;
  if (n >= 2) {
    const Eigen::Vector3d step = (slices.back().position - slices.front().position) / static_cast<double>(n - 1);
    const double step_mm = step.norm();
    for (std::int64_t k = 1; k < n; ++k) {
      const auto& a = slices[static_cast<std::size_t>(k - 1)];
      const auto& b = slices[static_cast<std::size_t>(k)];
      if ((b.position - a.position).norm() < tolerance_mm)
        throw InvalidInputError(source, "slices " + a.file.filename().string() + " and " + b.file.filename().string() +
                                            " are at the same position (duplicate slice or mixed series)");
    }
    for (std::int64_t k = 1; k < n; ++k) {
      const auto& a = slices[static_cast<std::size_t>(k - 1)];
      const auto& b = slices[static_cast<std::size_t>(k)];
      const Eigen::Vector3d gap = b.position - a.position;
      if ((gap - step).norm() > std::max(tolerance_mm, 0.01 * step_mm))
        throw InvalidInputError(source, "uneven slice spacing: " + a.file.filename().string() + " -> " +
                                            b.file.filename().string() + " is " + format_double(gap.norm()) +
                                            " mm, the series average is " + format_double(step_mm) +
                                            " mm (missing slice?)");
    }
    volume.spacing_mm[2] = step_mm;
    volume.direction.col(2) = step / step_mm;
  } else {
    volume.spacing_mm[2] = ref.slice_thickness && *ref.slice_thickness > 0 ? *ref.slice_thickness : 1.0;
    volume.direction.col(2) = normal;
  }
  check_geometry(source, volume.spacing_mm, volume.origin_mm, volume.direction);
  check_dims(source, volume.dims, sizeof(float), options.limits);

  const std::size_t plane = static_cast<std::size_t>(ref.rows) * ref.columns;
  const std::size_t bytes_per_pixel = scalar_bytes(type);
  volume.voxels.resize(volume.voxel_count());
  std::vector<char> buf;
  for (std::int64_t k = 0; k < n; ++k) {
    const SliceHeader& s = slices[static_cast<std::size_t>(k)];
    const std::string fsrc = s.file.string();
    gdcm::ImageReader reader;
    reader.SetFileName(fsrc.c_str());
    if (!reader.Read()) throw InvalidInputError(fsrc, "cannot read the DICOM image (corrupt or truncated file)");
    const gdcm::Image& image = reader.GetImage();
    const unsigned long length = image.GetBufferLength();
    // GDCM accepts incomplete pixel data with a warning; a short uncompressed value is truncation.
    if (const gdcm::ByteValue* raw = image.GetDataElement().GetByteValue();
        raw && !image.GetTransferSyntax().IsEncapsulated() && raw->GetLength() < length)
      throw InvalidInputError(fsrc, "truncated: pixel data holds " + std::to_string(raw->GetLength()) +
                                        " bytes, expected " + std::to_string(length));
    if (length != plane * bytes_per_pixel)
      throw InvalidInputError(fsrc, "pixel data of " + std::to_string(length) + " bytes, expected " +
                                        std::to_string(plane * bytes_per_pixel));
    buf.assign(length, 0);
    if (!image.GetBuffer(buf.data()))
      throw InvalidInputError(fsrc, "cannot decode the pixel data (truncated, or unsupported compression)");
    mask_stored_bits(buf, ref.pixel_format);
    decode_scalars(reinterpret_cast<const std::uint8_t*>(buf.data()), plane, type,
                   std::endian::native == std::endian::big, volume.voxels.data() + static_cast<std::size_t>(k) * plane,
                   s.slope, s.intercept);
  }
  return volume;
}

namespace {

/// A string element (padded to even length as DICOM requires: UI with NUL, text with space).
void set_string(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, gdcm::VR::VRType vr,
                std::string value) {
  if (value.size() % 2) value.push_back(vr == gdcm::VR::UI ? '\0' : ' ');
  gdcm::DataElement de(gdcm::Tag(group, element));
  de.SetVR(vr);
  de.SetByteValue(value.data(), static_cast<std::uint32_t>(value.size()));
  ds.Replace(de);
}

/// A decimal that survives DICOM's 16-character DS exactly: at most 10 significant digits.
double ds_exact(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  double out = 0;
  parse_double(buf, out);
  return out;
}

bool written_by_dicom_writer(const fs::path& p, const std::string& prefix) {
  const std::string name = p.filename().string();
  if (name.size() <= prefix.size() + 4 || name.compare(0, prefix.size(), prefix) != 0) return false;
  if (name.compare(name.size() - 4, 4, ".dcm") != 0) return false;
  for (std::size_t i = prefix.size(); i + 4 < name.size(); ++i)
    if (!std::isdigit(static_cast<unsigned char>(name[i]))) return false;
  return true;
}

template <class T>
void write_dicom_impl(const fs::path& folder, const Volume<T>& volume, const DicomWriteOptions& options) {
  quiet_gdcm();
  const std::string target = folder.string();
  check_writable(target, volume);
  if (volume.dims[0] > 65535 || volume.dims[1] > 65535)
    throw InvalidInputError(target, "DICOM rows/columns are limited to 65535");
  const Eigen::Vector3d row = volume.direction.col(0).normalized(), col = volume.direction.col(1).normalized();
  if (std::abs(row.dot(col)) > 1e-6)
    throw InvalidInputError(target, "DICOM needs orthogonal i and j axes (ImageOrientationPatient)");
  if (std::abs(volume.direction.col(2).normalized().dot(row.cross(col))) < 1e-3)
    throw InvalidInputError(target, "the k axis lies in the slice plane: not representable as a DICOM series");

  // Rescale: value = slope * stored + intercept, stored int16.
  double slope = 1.0, intercept = 0.0;
  bool exact = true;  // every value must then fit exactly
  if constexpr (std::is_same_v<T, float>) {
    const auto [lo, hi, integral] = stored_value_range(volume.voxels, target, "DICOM");
    if (options.rescale_slope || options.rescale_intercept) {
      slope = options.rescale_slope.value_or(1.0);
      intercept = options.rescale_intercept.value_or(0.0);
      check_rescale(slope, intercept, target);
      slope = ds_exact(slope);
      intercept = ds_exact(intercept);
    } else if (integral && hi - lo <= 65535.0) {
      intercept = (lo >= -32768.0 && hi <= 32767.0) ? 0.0 : lo + 32768.0;
    } else {
      slope = ds_exact(hi > lo ? (hi - lo) / 65534.0 * (1.0 + 1e-9) : 1.0);
      intercept = ds_exact(0.5 * (lo + hi));
      exact = false;
    }
  }

  gdcm::UIDGenerator uid;
  const std::string study_uid = uid.Generate();
  const std::string series_uid = uid.Generate();
  const std::string frame_uid = uid.Generate();
  const std::int64_t nx = volume.dims[0], ny = volume.dims[1], nz = volume.dims[2];

  write_folder_atomically(
      folder,
      [&](const fs::path& tmp) {
        std::vector<std::int16_t> pixels(static_cast<std::size_t>(nx * ny));
        const int width = std::max<int>(4, static_cast<int>(std::to_string(nz).size()));
        for (std::int64_t k = 0; k < nz; ++k) {
          for (std::int64_t j = 0; j < ny; ++j)
            for (std::int64_t i = 0; i < nx; ++i) {
              const double v = static_cast<double>(volume.at(i, j, k));
              double stored = std::round((v - intercept) / slope);
              if (!exact) stored = std::clamp(stored, -32768.0, 32767.0);
              if (!(stored >= -32768.0 && stored <= 32767.0))
                throw InvalidInputError(target, "value " + format_double(v) + " does not fit int16 with slope " +
                                                    format_double(slope) + " and intercept " + format_double(intercept));
              pixels[static_cast<std::size_t>(j * nx + i)] = static_cast<std::int16_t>(stored);
            }

          gdcm::ImageWriter writer;
          gdcm::Image& image = writer.GetImage();
          image.SetNumberOfDimensions(2);
          image.SetDimension(0, static_cast<unsigned int>(nx));
          image.SetDimension(1, static_cast<unsigned int>(ny));
          image.SetSpacing(0, volume.spacing_mm[0]);
          image.SetSpacing(1, volume.spacing_mm[1]);
          image.SetSpacing(2, volume.spacing_mm[2]);
          const Eigen::Vector3d position = volume.index_to_world(Eigen::Vector3d(0.0, 0.0, static_cast<double>(k)));
          // Per index: the array form copies only NumberOfDimensions (2) values.
          for (unsigned a = 0; a < 3; ++a) image.SetOrigin(a, position[a]);
          const double cosines[6] = {row.x(), row.y(), row.z(), col.x(), col.y(), col.z()};
          image.SetDirectionCosines(cosines);
          image.SetPixelFormat(gdcm::PixelFormat(gdcm::PixelFormat::INT16));
          image.SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
          image.SetTransferSyntax(gdcm::TransferSyntax::ExplicitVRLittleEndian);
          image.SetSlope(slope);
          image.SetIntercept(intercept);
          gdcm::DataElement pixel_data(gdcm::Tag(0x7fe0, 0x0010));
          pixel_data.SetVR(gdcm::VR::OW);
          pixel_data.SetByteValue(reinterpret_cast<const char*>(pixels.data()),
                                  static_cast<std::uint32_t>(pixels.size() * sizeof(std::int16_t)));
          image.SetDataElement(pixel_data);

          gdcm::DataSet& ds = writer.GetFile().GetDataSet();
          set_string(ds, 0x0008, 0x0016, gdcm::VR::UI, kCtImageStorage);
          set_string(ds, 0x0008, 0x0018, gdcm::VR::UI, uid.Generate());
          set_string(ds, 0x0008, 0x0008, gdcm::VR::CS, "DERIVED\\SECONDARY\\AXIAL");
          set_string(ds, 0x0008, 0x0060, gdcm::VR::CS, "CT");
          // GDCM's writer consults the data set for this before filling it from the image.
          set_string(ds, 0x0028, 0x0004, gdcm::VR::CS, "MONOCHROME2");
          set_string(ds, 0x0008, 0x0070, gdcm::VR::LO, "gwsim");
          set_string(ds, 0x0008, 0x103e, gdcm::VR::LO, options.series_description);
          set_string(ds, 0x0010, 0x0010, gdcm::VR::PN, options.patient_name);
          set_string(ds, 0x0010, 0x0020, gdcm::VR::LO, options.patient_id);
          set_string(ds, 0x0020, 0x000d, gdcm::VR::UI, study_uid);
          set_string(ds, 0x0020, 0x000e, gdcm::VR::UI, series_uid);
          set_string(ds, 0x0020, 0x0052, gdcm::VR::UI, frame_uid);
          set_string(ds, 0x0020, 0x0010, gdcm::VR::SH, "1");
          {
            gdcm::Attribute<0x0020, 0x0011> series_number;
            series_number.SetValue(1);
            ds.Replace(series_number.GetAsDataElement());
            gdcm::Attribute<0x0020, 0x0013> instance_number;
            instance_number.SetValue(static_cast<int>(k + 1));
            ds.Replace(instance_number.GetAsDataElement());
          }
          {
            gdcm::Attribute<0x0018, 0x0050> thickness;
            thickness.SetValue(volume.spacing_mm[2]);
            ds.Replace(thickness.GetAsDataElement());
          }
          std::string digits = std::to_string(k + 1);
          digits.insert(0, static_cast<std::size_t>(std::max<int>(0, width - static_cast<int>(digits.size()))), '0');
          const fs::path file = tmp / (options.file_prefix + digits + ".dcm");
          writer.SetFileName(file.string().c_str());
          if (!writer.Write()) throw IoError(file.string(), "GDCM could not write the DICOM slice");
        }
      },
      [&](const fs::path& p) { return written_by_dicom_writer(p, options.file_prefix); });
}

}  // namespace

void write_dicom_series(const fs::path& folder, const ImageVolume& volume, const DicomWriteOptions& options) {
  write_dicom_impl(folder, volume, options);
}
void write_dicom_series(const fs::path& folder, const Mask& mask, const DicomWriteOptions& options) {
  write_dicom_impl(folder, mask, options);
}

}  // namespace gwsim::segmentation
