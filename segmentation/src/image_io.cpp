#include "gwsim/segmentation/image_io.h"

#include "image_io_internal.h"

#include <gwsim/core/error.h>

#include <Eigen/LU>

#include <algorithm>
#include <atomic>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <system_error>
#include <unistd.h>

namespace gwsim::segmentation {

namespace fs = std::filesystem;

namespace detail {

std::size_t scalar_bytes(ScalarType type) {
  switch (type) {
    case ScalarType::UInt8:
    case ScalarType::Int8: return 1;
    case ScalarType::UInt16:
    case ScalarType::Int16: return 2;
    case ScalarType::UInt32:
    case ScalarType::Int32:
    case ScalarType::Float32: return 4;
    case ScalarType::UInt64:
    case ScalarType::Int64:
    case ScalarType::Float64: return 8;
  }
  return 1;
}

const char* scalar_name(ScalarType type) {
  switch (type) {
    case ScalarType::UInt8: return "uint8";
    case ScalarType::Int8: return "int8";
    case ScalarType::UInt16: return "uint16";
    case ScalarType::Int16: return "int16";
    case ScalarType::UInt32: return "uint32";
    case ScalarType::Int32: return "int32";
    case ScalarType::UInt64: return "uint64";
    case ScalarType::Int64: return "int64";
    case ScalarType::Float32: return "float32";
    case ScalarType::Float64: return "float64";
  }
  return "?";
}

namespace {

template <class T>
T load(const std::uint8_t* p, bool swap) {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, p, sizeof(T));
  if (swap) std::reverse(b, b + sizeof(T));
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}

template <class T>
void decode_as(const std::uint8_t* src, std::size_t count, bool swap, float* dst, double slope, double intercept) {
  const bool identity = slope == 1.0 && intercept == 0.0;
  for (std::size_t n = 0; n < count; ++n) {
    const T v = load<T>(src + n * sizeof(T), swap);
    dst[n] = identity ? static_cast<float>(v) : static_cast<float>(static_cast<double>(v) * slope + intercept);
  }
}

}  // namespace

void decode_scalars(const std::uint8_t* src, std::size_t count, ScalarType type, bool big_endian, float* dst,
                    double slope, double intercept) {
  const bool swap = big_endian != (std::endian::native == std::endian::big);
  switch (type) {
    case ScalarType::UInt8: decode_as<std::uint8_t>(src, count, false, dst, slope, intercept); break;
    case ScalarType::Int8: decode_as<std::int8_t>(src, count, false, dst, slope, intercept); break;
    case ScalarType::UInt16: decode_as<std::uint16_t>(src, count, swap, dst, slope, intercept); break;
    case ScalarType::Int16: decode_as<std::int16_t>(src, count, swap, dst, slope, intercept); break;
    case ScalarType::UInt32: decode_as<std::uint32_t>(src, count, swap, dst, slope, intercept); break;
    case ScalarType::Int32: decode_as<std::int32_t>(src, count, swap, dst, slope, intercept); break;
    case ScalarType::UInt64: decode_as<std::uint64_t>(src, count, swap, dst, slope, intercept); break;
    case ScalarType::Int64: decode_as<std::int64_t>(src, count, swap, dst, slope, intercept); break;
    case ScalarType::Float32: decode_as<float>(src, count, swap, dst, slope, intercept); break;
    case ScalarType::Float64: decode_as<double>(src, count, swap, dst, slope, intercept); break;
  }
}

std::uint64_t check_dims(const std::string& source, const Index3& dims, std::size_t element_bytes,
                         const ReadLimits& limits) {
  for (int a = 0; a < 3; ++a) {
    if (dims[a] <= 0)
      throw InvalidInputError(source, "dimension " + std::to_string(a) + " is " + std::to_string(dims[a]) +
                                          " (must be positive)");
    if (dims[a] > limits.max_dim)
      throw InvalidInputError(source, "dimension " + std::to_string(a) + " is " + std::to_string(dims[a]) +
                                          ", over the limit of " + std::to_string(limits.max_dim));
  }
  // Each factor is <= max_dim (<= 2^31 in any sane limit), so the products below are checked
  // one step at a time to stay clear of overflow.
  const auto d0 = static_cast<std::uint64_t>(dims[0]), d1 = static_cast<std::uint64_t>(dims[1]),
             d2 = static_cast<std::uint64_t>(dims[2]);
  const std::uint64_t plane = d0 * d1;
  if (plane > limits.max_voxels || (d2 != 0 && plane > limits.max_voxels / d2))
    throw InvalidInputError(source, "dims " + std::to_string(d0) + " x " + std::to_string(d1) + " x " +
                                        std::to_string(d2) + " exceed the limit of " +
                                        std::to_string(limits.max_voxels) + " voxels");
  const std::uint64_t count = plane * d2;
  if (element_bytes != 0 && count > limits.max_bytes / element_bytes)
    throw InvalidInputError(source, "payload of " + std::to_string(count) + " x " + std::to_string(element_bytes) +
                                        " bytes exceeds the limit of " + std::to_string(limits.max_bytes) + " bytes");
  return count;
}

void check_geometry(const std::string& source, const Eigen::Vector3d& spacing_mm, const Eigen::Vector3d& origin_mm,
                    const Eigen::Matrix3d& direction) {
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(spacing_mm[a]) || spacing_mm[a] <= 0.0)
      throw InvalidInputError(source, "spacing along axis " + std::to_string(a) + " is " +
                                          format_double(spacing_mm[a]) + " (must be finite and positive)");
  }
  if (!origin_mm.allFinite()) throw InvalidInputError(source, "origin is not finite");
  if (!direction.allFinite()) throw InvalidInputError(source, "direction matrix is not finite");
  Eigen::Matrix3d unit = direction;
  for (int c = 0; c < 3; ++c) {
    const double n = unit.col(c).norm();
    if (n < 1e-12) throw InvalidInputError(source, "direction of axis " + std::to_string(c) + " is zero");
    unit.col(c) /= n;
  }
  if (std::abs(unit.determinant()) < 1e-6)
    throw InvalidInputError(source, "direction matrix is singular (axes are parallel)");
}

template <class T>
void check_writable(const std::string& target, const Volume<T>& volume) {
  for (int a = 0; a < 3; ++a)
    if (volume.dims[a] <= 0) throw InvalidInputError(target, "cannot write a volume with a non-positive dimension");
  if (volume.voxels.size() != volume.voxel_count())
    throw InvalidInputError(target, "volume holds " + std::to_string(volume.voxels.size()) + " voxels, dims say " +
                                        std::to_string(volume.voxel_count()));
  check_geometry(target, volume.spacing_mm, volume.origin_mm, volume.direction);
}
template void check_writable<float>(const std::string&, const Volume<float>&);
template void check_writable<std::uint8_t>(const std::string&, const Volume<std::uint8_t>&);

void require_file(const fs::path& path, const std::string& what) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InvalidInputError(path.string(), what + " does not exist");
  if (!fs::is_regular_file(path, ec)) throw InvalidInputError(path.string(), what + " is not a regular file");
}

std::string_view trim(std::string_view text) {
  const auto is_space = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; };
  while (!text.empty() && is_space(text.front())) text.remove_prefix(1);
  while (!text.empty() && is_space(text.back())) text.remove_suffix(1);
  return text;
}

bool parse_double(std::string_view text, double& value) {
  text = trim(text);
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty()) return false;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), value);
  return r.ec == std::errc() && r.ptr == text.data() + text.size();
}

bool parse_int64(std::string_view text, std::int64_t& value) {
  text = trim(text);
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty()) return false;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), value);
  return r.ec == std::errc() && r.ptr == text.data() + text.size();
}

std::vector<std::string_view> split(std::string_view text, std::string_view separators) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = text.find_first_of(separators, start);
    const std::size_t stop = end == std::string_view::npos ? text.size() : end;
    if (stop > start) out.push_back(text.substr(start, stop - start));
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  return out;
}

std::string to_lower(std::string_view text) {
  std::string s(text);
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string format_double(double value) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  if (value == 0.0) return "0";  // no "-0" in headers
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof(buf), value);
  return std::string(buf, r.ptr);
}

std::vector<std::uint8_t> voxel_bytes(const ImageVolume& volume) {
  std::vector<std::uint8_t> out(volume.voxels.size() * sizeof(float));
  std::memcpy(out.data(), volume.voxels.data(), out.size());
  if constexpr (std::endian::native == std::endian::big) {
    for (std::size_t n = 0; n < out.size(); n += 4) std::reverse(out.begin() + n, out.begin() + n + 4);
  }
  return out;
}

std::vector<std::uint8_t> voxel_bytes(const Mask& mask) { return mask.voxels; }

void write_bytes_atomically(const fs::path& path, const std::vector<std::uint8_t>& bytes) {
  write_file_atomically(path, [&](std::ostream& out) {
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  });
}

StoredValueRange stored_value_range(const std::vector<float>& values, const std::string& target, const char* format) {
  StoredValueRange r;
  r.lo = std::numeric_limits<double>::infinity();
  r.hi = -r.lo;
  for (float v : values) {
    if (!std::isfinite(v))
      throw InvalidInputError(target, std::string("volume holds a non-finite value; ") + format + " cannot store it");
    r.lo = std::min<double>(r.lo, v);
    r.hi = std::max<double>(r.hi, v);
    r.integral = r.integral && std::floor(v) == v;
  }
  return r;
}

void check_rescale(double slope, double intercept, const std::string& target) {
  if (!std::isfinite(slope) || slope <= 0.0 || !std::isfinite(intercept))
    throw InvalidInputError(target, "rescale slope must be finite and positive, intercept finite");
}

void write_header_and_payload(const fs::path& path, const std::string& header, const std::vector<std::uint8_t>& payload,
                              const fs::path& detached_data) {
  if (detached_data.empty()) {
    write_file_atomically(path, [&](std::ostream& out) {
      out.write(header.data(), static_cast<std::streamsize>(header.size()));
      out.write(reinterpret_cast<const char*>(payload.data()), static_cast<std::streamsize>(payload.size()));
    });
    return;
  }
  write_bytes_atomically(detached_data, payload);
  write_file_atomically(path, [&](std::ostream& out) { out << header; });
}

void write_folder_atomically(const fs::path& folder, const std::function<void(const fs::path&)>& fill,
                             const std::function<bool(const fs::path&)>& replaceable) {
  std::error_code ec;
  const fs::path target = folder.has_filename() ? folder : folder.parent_path();
  const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
  fs::create_directories(parent, ec);
  if (ec) throw IoError(parent.string(), "cannot create folder: " + ec.message());
  const bool exists = fs::exists(target, ec);
  if (exists) {
    if (!fs::is_directory(target, ec)) throw IoError(target.string(), "exists and is not a folder");
    for (const auto& entry : fs::directory_iterator(target, ec)) {
      if (!entry.is_regular_file() || !replaceable(entry.path()))
        throw IoError(target.string(), "refusing to replace this folder: it holds " +
                                           entry.path().filename().string() + ", which this writer did not write");
    }
    if (ec) throw IoError(target.string(), "cannot list folder: " + ec.message());
  }
  static std::atomic<unsigned> counter{0};
  const std::string tag = std::to_string(::getpid()) + "-" + std::to_string(counter++);
  // Built by appending: GCC 12 warns falsely (-Wrestrict) on "." + std::string.
  std::string hidden(".");
  hidden += target.filename().string();
  const fs::path tmp = parent / (hidden + ".tmp-" + tag);
  fs::remove_all(tmp, ec);
  fs::create_directory(tmp, ec);
  if (ec) throw IoError(tmp.string(), "cannot create temporary folder: " + ec.message());
  try {
    fill(tmp);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  if (exists) {
    const fs::path old = parent / (hidden + ".old-" + tag);
    fs::rename(target, old, ec);
    if (ec) {
      fs::remove_all(tmp, ec);
      throw IoError(target.string(), "cannot move the existing folder aside");
    }
    fs::rename(tmp, target, ec);
    if (ec) {
      std::error_code ec2;
      fs::rename(old, target, ec2);
      fs::remove_all(tmp, ec2);
      throw IoError(target.string(), "cannot rename the new folder into place: " + ec.message());
    }
    fs::remove_all(old, ec);
  } else {
    fs::rename(tmp, target, ec);
    if (ec) {
      std::error_code ec2;
      fs::remove_all(tmp, ec2);
      throw IoError(target.string(), "cannot rename the new folder into place: " + ec.message());
    }
  }
}

}  // namespace detail

std::string to_string(VolumeFormat format) {
  switch (format) {
    case VolumeFormat::Auto: return "auto";
    case VolumeFormat::MetaImage: return "metaimage";
    case VolumeFormat::Nrrd: return "nrrd";
    case VolumeFormat::Nifti: return "nifti";
    case VolumeFormat::DicomSeries: return "dicom";
    case VolumeFormat::SliceStack: return "slice-stack";
  }
  return "?";
}

namespace {

bool has_dicom_preamble(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  char buf[132];
  if (!in.read(buf, sizeof(buf))) return false;
  return std::memcmp(buf + 128, "DICM", 4) == 0;
}

bool is_slice_image_name(const fs::path& file) {
  const std::string ext = lower_extension(file);
  return ext == ".png" || ext == ".tif" || ext == ".tiff";
}

}  // namespace

VolumeFormat detect_volume_format(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InvalidInputError(path.string(), "does not exist");
  if (fs::is_directory(path, ec)) {
    bool any_slice_image = false;
    for (const auto& entry : fs::directory_iterator(path, ec)) {
      if (!entry.is_regular_file()) continue;
      const std::string name = entry.path().filename().string();
      if (name.empty() || name[0] == '.') continue;
      if (has_dicom_preamble(entry.path()) && name != "DICOMDIR") return VolumeFormat::DicomSeries;
      any_slice_image = any_slice_image || is_slice_image_name(entry.path());
    }
    if (any_slice_image) return VolumeFormat::SliceStack;
    throw InvalidInputError(path.string(), "folder holds neither DICOM files nor PNG/TIFF slices");
  }
  const std::string ext = lower_extension(path);
  if (ext == ".mha" || ext == ".mhd") return VolumeFormat::MetaImage;
  if (ext == ".nrrd" || ext == ".nhdr") return VolumeFormat::Nrrd;
  if (ext == ".nii" || ext == ".nii.gz") return VolumeFormat::Nifti;
  throw InvalidInputError(path.string(), "unknown volume format (extension '" + ext +
                                             "'; expected .mha .mhd .nrrd .nhdr .nii .nii.gz or a folder)");
}

ImageVolume read_volume(const fs::path& path, const VolumeReadOptions& options) {
  switch (detect_volume_format(path)) {
    case VolumeFormat::MetaImage: return read_metaimage(path, options);
    case VolumeFormat::Nrrd: return read_nrrd(path, options);
    case VolumeFormat::Nifti: return read_nifti(path, options);
    case VolumeFormat::DicomSeries: return read_dicom_series(path, options);
    case VolumeFormat::SliceStack: return read_slice_stack(path, options);
    case VolumeFormat::Auto: break;
  }
  throw InvalidInputError(path.string(), "unknown volume format");
}

Mask read_mask(const fs::path& path, const VolumeReadOptions& options) {
  const ImageVolume volume = read_volume(path, options);
  Mask mask = volume.same_grid<std::uint8_t>(0);
  for (std::size_t n = 0; n < volume.voxels.size(); ++n) mask.voxels[n] = volume.voxels[n] != 0.0f ? 1 : 0;
  return mask;
}

namespace {

template <class T>
void write_volume_impl(const fs::path& path, const Volume<T>& volume, const VolumeWriteOptions& options) {
  VolumeFormat format = options.format;
  if (format == VolumeFormat::Auto) {
    const std::string ext = lower_extension(path);
    if (ext == ".mha" || ext == ".mhd") format = VolumeFormat::MetaImage;
    else if (ext == ".nrrd" || ext == ".nhdr") format = VolumeFormat::Nrrd;
    else if (ext == ".nii" || ext == ".nii.gz") format = VolumeFormat::Nifti;
    else
      throw InvalidInputError(path.string(), "cannot tell the format from extension '" + ext +
                                                 "' (use .mha .mhd .nrrd .nhdr .nii .nii.gz, or name the format)");
  }
  switch (format) {
    case VolumeFormat::MetaImage: write_metaimage(path, volume, MetaImageWriteOptions{options.compress}); return;
    case VolumeFormat::Nrrd: write_nrrd(path, volume, NrrdWriteOptions{options.compress}); return;
    case VolumeFormat::Nifti: write_nifti(path, volume); return;
    case VolumeFormat::DicomSeries: write_dicom_series(path, volume); return;
    case VolumeFormat::SliceStack: write_slice_stack(path, volume); return;
    case VolumeFormat::Auto: break;
  }
}

}  // namespace

void write_volume(const fs::path& path, const ImageVolume& volume, const VolumeWriteOptions& options) {
  write_volume_impl(path, volume, options);
}
void write_volume(const fs::path& path, const Mask& mask, const VolumeWriteOptions& options) {
  write_volume_impl(path, mask, options);
}

}  // namespace gwsim::segmentation
