// NIfTI-1 single-file images (.nii, .nii.gz). NIfTI's world frame is RAS; gwsim's is LPS.

#include "gwsim/segmentation/image_io.h"

#include "image_io_internal.h"

#include <gwsim/core/error.h>

#include <Eigen/LU>
#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

namespace gwsim::segmentation {

namespace fs = std::filesystem;
using namespace detail;

namespace {

constexpr int kHeaderBytes = 348;
constexpr int kVoxOffset = 352;  // header + 4-byte extension flag

/// The first `n` decompressed bytes of gzip/zlib data (fewer if the stream is shorter).
std::vector<std::uint8_t> inflate_prefix(const std::vector<std::uint8_t>& in, std::size_t n, const std::string& source) {
  z_stream zs;
  std::memset(&zs, 0, sizeof(zs));
  if (inflateInit2(&zs, 15 + 32) != Z_OK) throw InvalidInputError(source, "zlib initialisation failed");
  std::vector<std::uint8_t> out(n);
  zs.next_in = const_cast<Bytef*>(in.data());
  zs.avail_in = static_cast<uInt>(std::min<std::size_t>(in.size(), UINT32_MAX));
  zs.next_out = out.data();
  zs.avail_out = static_cast<uInt>(n);
  const int rc = inflate(&zs, Z_SYNC_FLUSH);
  const std::size_t got = n - zs.avail_out;
  inflateEnd(&zs);
  if (rc != Z_OK && rc != Z_STREAM_END && rc != Z_BUF_ERROR)
    throw InvalidInputError(source, "gzip data is corrupt");
  out.resize(got);
  return out;
}

struct HeaderReader {
  const std::uint8_t* p;
  bool swap;
  template <class T>
  T get(int offset) const {
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, p + offset, sizeof(T));
    if (swap) std::reverse(b, b + sizeof(T));
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
  }
};

bool datatype_to_scalar(int code, ScalarType& type) {
  switch (code) {
    case 2: type = ScalarType::UInt8; return true;
    case 4: type = ScalarType::Int16; return true;
    case 8: type = ScalarType::Int32; return true;
    case 16: type = ScalarType::Float32; return true;
    case 64: type = ScalarType::Float64; return true;
    case 256: type = ScalarType::Int8; return true;
    case 512: type = ScalarType::UInt16; return true;
    case 768: type = ScalarType::UInt32; return true;
    case 1024: type = ScalarType::Int64; return true;
    case 1280: type = ScalarType::UInt64; return true;
    default: return false;
  }
}

const Eigen::Matrix3d kFlipRasLps = Eigen::Vector3d(-1.0, -1.0, 1.0).asDiagonal();

}  // namespace

ImageVolume read_nifti(const fs::path& path, const VolumeReadOptions& options) {
  const std::string source = path.string();
  require_file(path);
  const ReadLimits& limits = options.limits;
  const bool gz = lower_extension(path) == ".nii.gz";
  const std::vector<std::uint8_t> file = read_file_bytes(path, limits.max_bytes + (1 << 20));
  std::vector<std::uint8_t> head = gz ? inflate_prefix(file, kHeaderBytes, source) : std::vector<std::uint8_t>{};
  const std::vector<std::uint8_t>& hdr_bytes = gz ? head : file;
  if (hdr_bytes.size() < static_cast<std::size_t>(kHeaderBytes))
    throw InvalidInputError(source, "truncated: shorter than the 348-byte NIfTI-1 header");

  std::int32_t sizeof_hdr;
  std::memcpy(&sizeof_hdr, hdr_bytes.data(), 4);
  bool swap = false;
  if (sizeof_hdr != kHeaderBytes) {
    std::uint8_t b[4];
    std::memcpy(b, hdr_bytes.data(), 4);
    std::reverse(b, b + 4);
    std::int32_t swapped;
    std::memcpy(&swapped, b, 4);
    if (swapped == kHeaderBytes) swap = true;
    else if (sizeof_hdr == 540 || swapped == 540) throw InvalidInputError(source, "NIfTI-2 is not supported");
    else throw InvalidInputError(source, "corrupt header: sizeof_hdr is not 348 (not a NIfTI-1 file)");
  }
  const bool big_endian = (std::endian::native == std::endian::big) != swap;
  const HeaderReader h{hdr_bytes.data(), swap};
  if (std::memcmp(hdr_bytes.data() + 344, "n+1\0", 4) != 0) {
    if (std::memcmp(hdr_bytes.data() + 344, "ni1\0", 4) == 0)
      throw InvalidInputError(source, "NIfTI header/image pair (magic ni1) is not supported: use a single .nii");
    throw InvalidInputError(source, "corrupt header: magic is not 'n+1'");
  }

  const int ndim = h.get<std::int16_t>(40);
  if (ndim < 1 || ndim > 7) throw InvalidInputError(source, "corrupt header: dim[0] is " + std::to_string(ndim));
  Index3 dims{1, 1, 1};
  for (int a = 0; a < 3 && a < ndim; ++a) dims[a] = h.get<std::int16_t>(42 + 2 * a);
  for (int a = 3; a < ndim; ++a)
    if (h.get<std::int16_t>(42 + 2 * a) != 1)
      throw InvalidInputError(source, "image has " + std::to_string(ndim) + " dimensions with dim[" +
                                          std::to_string(a + 1) + "] = " + std::to_string(h.get<std::int16_t>(42 + 2 * a)) +
                                          " (only 3D volumes are supported)");

  const int datatype = h.get<std::int16_t>(70);
  ScalarType type;
  if (!datatype_to_scalar(datatype, type))
    throw InvalidInputError(source, "unknown or unsupported datatype " + std::to_string(datatype));
  const int bitpix = h.get<std::int16_t>(72);
  if (bitpix != static_cast<int>(8 * scalar_bytes(type)))
    throw InvalidInputError(source, "corrupt header: bitpix " + std::to_string(bitpix) + " does not match datatype " +
                                        std::to_string(datatype));
  const std::uint64_t count = check_dims(source, dims, scalar_bytes(type), limits);
  const std::uint64_t payload = count * scalar_bytes(type);

  const float vox_offset_f = h.get<float>(108);
  if (!std::isfinite(vox_offset_f) || vox_offset_f < kVoxOffset || vox_offset_f > static_cast<float>(1 << 30))
    throw InvalidInputError(source, "corrupt header: vox_offset is " + format_double(vox_offset_f));
  const auto vox_offset = static_cast<std::uint64_t>(vox_offset_f);

  double slope = h.get<float>(112);
  double inter = h.get<float>(116);
  if (!std::isfinite(slope) || slope == 0.0) {
    slope = 1.0;
    inter = 0.0;
  }
  if (!std::isfinite(inter)) throw InvalidInputError(source, "scl_inter is not finite");

  double unit_mm = 1.0;
  switch (h.get<std::uint8_t>(123) & 0x07) {
    case 1: unit_mm = 1000.0; break;  // metre
    case 3: unit_mm = 1e-3; break;    // micron
    default: break;                   // mm, or unknown (taken as mm)
  }

  ImageVolume volume;
  volume.dims = dims;
  Eigen::Matrix3d linear_ras;
  Eigen::Vector3d offset_ras;
  const int qform_code = h.get<std::int16_t>(252);
  const int sform_code = h.get<std::int16_t>(254);
  const Eigen::Vector3d pixdim(h.get<float>(80), h.get<float>(84), h.get<float>(88));
  if (sform_code > 0) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) linear_ras(r, c) = h.get<float>(280 + 16 * r + 4 * c);
      offset_ras[r] = h.get<float>(280 + 16 * r + 12);
    }
  } else {
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(pixdim[a]) || pixdim[a] <= 0.0)
        throw InvalidInputError(source, "pixdim[" + std::to_string(a + 1) + "] is " + format_double(pixdim[a]) +
                                            " (must be finite and positive)");
    if (qform_code > 0) {
      double b = h.get<float>(256), c = h.get<float>(260), d = h.get<float>(264);
      if (!std::isfinite(b) || !std::isfinite(c) || !std::isfinite(d))
        throw InvalidInputError(source, "qform quaternion is not finite");
      double a = 1.0 - (b * b + c * c + d * d);
      if (a < 1e-7) {  // 180-degree rotation: renormalise (b, c, d), as nifti1_io does
        a = 1.0 / std::sqrt(b * b + c * c + d * d);
        b *= a;
        c *= a;
        d *= a;
        a = 0.0;
      } else {
        a = std::sqrt(a);
      }
      Eigen::Matrix3d rot;
      rot << a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c),  //
          2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b),      //
          2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b;
      const double qfac = h.get<float>(76) < 0.0f ? -1.0 : 1.0;
      linear_ras = rot * Eigen::Vector3d(pixdim[0], pixdim[1], qfac * pixdim[2]).asDiagonal();
      offset_ras = Eigen::Vector3d(h.get<float>(268), h.get<float>(272), h.get<float>(276));
    } else {
      // No placement (ANALYZE-style): voxel size only, the identity orientation of the format.
      linear_ras = pixdim.asDiagonal();
      offset_ras.setZero();
    }
  }
  if (!linear_ras.allFinite() || !offset_ras.allFinite())
    throw InvalidInputError(source, "corrupt header: voxel-to-world transform is not finite");
  const Eigen::Matrix3d linear_lps = kFlipRasLps * linear_ras * unit_mm;
  volume.origin_mm = kFlipRasLps * offset_ras * unit_mm;
  for (int a = 0; a < 3; ++a) {
    const double len = linear_lps.col(a).norm();
    volume.spacing_mm[a] = len;
    if (len > 0.0) volume.direction.col(a) = linear_lps.col(a) / len;
  }
  check_geometry(source, volume.spacing_mm, volume.origin_mm, volume.direction);

  const std::uint64_t expected = vox_offset + payload;
  std::vector<std::uint8_t> inflated;
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;
  if (gz) {
    inflated = inflate_bytes(file.data(), file.size(), source, expected, expected);
    data = inflated.data();
    size = inflated.size();
  } else {
    data = file.data();
    size = file.size();
    if (size != expected)
      throw InvalidInputError(source, size < expected ? "truncated: file holds " + std::to_string(size) +
                                                            " bytes, header needs " + std::to_string(expected)
                                                      : "file holds " + std::to_string(size) + " bytes, header needs " +
                                                            std::to_string(expected) + " (wrong dims or datatype?)");
  }
  volume.voxels.resize(static_cast<std::size_t>(count));
  decode_scalars(data + vox_offset, static_cast<std::size_t>(count), type, big_endian, volume.voxels.data(), slope,
                 inter);
  return volume;
}

namespace {

template <class T>
void put(std::vector<std::uint8_t>& buf, int offset, T value) {
  std::memcpy(buf.data() + offset, &value, sizeof(T));
}

template <class T>
void write_nifti_impl(const fs::path& path, const Volume<T>& volume) {
  static_assert(std::endian::native == std::endian::little, "the NIfTI writer writes host byte order");
  const std::string ext = lower_extension(path);
  if (ext != ".nii" && ext != ".nii.gz")
    throw InvalidInputError(path.string(), "a NIfTI file must end in .nii or .nii.gz");
  check_writable(path.string(), volume);
  for (int a = 0; a < 3; ++a)
    if (volume.dims[a] > 32767)
      throw InvalidInputError(path.string(), "NIfTI-1 dims are limited to 32767 (dimension " + std::to_string(a) +
                                                 " is " + std::to_string(volume.dims[a]) + ")");

  std::vector<std::uint8_t> buf(kVoxOffset, 0);
  put<std::int32_t>(buf, 0, kHeaderBytes);
  buf[38] = 'r';  // "regular", as ANALYZE readers expect
  const std::int16_t dim[8] = {3, static_cast<std::int16_t>(volume.dims[0]), static_cast<std::int16_t>(volume.dims[1]),
                               static_cast<std::int16_t>(volume.dims[2]), 1, 1, 1, 1};
  for (int a = 0; a < 8; ++a) put<std::int16_t>(buf, 40 + 2 * a, dim[a]);
  const bool is_float = scalar_type_of<T>() == ScalarType::Float32;
  put<std::int16_t>(buf, 70, is_float ? 16 : 2);
  put<std::int16_t>(buf, 72, is_float ? 32 : 8);

  const Eigen::Matrix3d linear_ras = kFlipRasLps * volume.index_to_world_linear();
  const Eigen::Vector3d offset_ras = kFlipRasLps * volume.origin_mm;

  // qform: the rotation part as a quaternion, when the direction is a (possibly improper) rotation.
  Eigen::Matrix3d rot = kFlipRasLps * volume.direction;
  double qfac = 1.0;
  const bool orthonormal = (rot.transpose() * rot - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6;
  if (orthonormal && rot.determinant() < 0.0) {
    qfac = -1.0;
    rot.col(2) *= -1.0;
  }
  float pixdim[8] = {static_cast<float>(qfac), static_cast<float>(volume.spacing_mm[0]),
                     static_cast<float>(volume.spacing_mm[1]), static_cast<float>(volume.spacing_mm[2]), 0, 0, 0, 0};
  for (int a = 0; a < 8; ++a) put<float>(buf, 76 + 4 * a, pixdim[a]);
  put<float>(buf, 108, static_cast<float>(kVoxOffset));
  put<float>(buf, 112, 1.0f);
  put<float>(buf, 116, 0.0f);
  buf[123] = 2 | 8;  // mm, seconds
  std::memcpy(buf.data() + 148, "gwsim", 5);
  if (orthonormal) {
    const auto r = [&](int i, int j) { return rot(i - 1, j - 1); };
    double a = r(1, 1) + r(2, 2) + r(3, 3) + 1.0, b, c, d;
    if (a > 0.5) {
      a = 0.5 * std::sqrt(a);
      b = 0.25 * (r(3, 2) - r(2, 3)) / a;
      c = 0.25 * (r(1, 3) - r(3, 1)) / a;
      d = 0.25 * (r(2, 1) - r(1, 2)) / a;
    } else {
      const double xd = 1.0 + r(1, 1) - (r(2, 2) + r(3, 3));
      const double yd = 1.0 + r(2, 2) - (r(1, 1) + r(3, 3));
      const double zd = 1.0 + r(3, 3) - (r(1, 1) + r(2, 2));
      if (xd > 1.0) {
        b = 0.5 * std::sqrt(xd);
        c = 0.25 * (r(1, 2) + r(2, 1)) / b;
        d = 0.25 * (r(1, 3) + r(3, 1)) / b;
        a = 0.25 * (r(3, 2) - r(2, 3)) / b;
      } else if (yd > 1.0) {
        c = 0.5 * std::sqrt(yd);
        b = 0.25 * (r(1, 2) + r(2, 1)) / c;
        d = 0.25 * (r(2, 3) + r(3, 2)) / c;
        a = 0.25 * (r(1, 3) - r(3, 1)) / c;
      } else {
        d = 0.5 * std::sqrt(zd);
        b = 0.25 * (r(1, 3) + r(3, 1)) / d;
        c = 0.25 * (r(2, 3) + r(3, 2)) / d;
        a = 0.25 * (r(2, 1) - r(1, 2)) / d;
      }
      if (a < 0.0) {
        b = -b;
        c = -c;
        d = -d;
      }
    }
    put<std::int16_t>(buf, 252, 1);
    put<float>(buf, 256, static_cast<float>(b));
    put<float>(buf, 260, static_cast<float>(c));
    put<float>(buf, 264, static_cast<float>(d));
    for (int i = 0; i < 3; ++i) put<float>(buf, 268 + 4 * i, static_cast<float>(offset_ras[i]));
  }
  put<std::int16_t>(buf, 254, 1);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) put<float>(buf, 280 + 16 * r + 4 * c, static_cast<float>(linear_ras(r, c)));
    put<float>(buf, 280 + 16 * r + 12, static_cast<float>(offset_ras[r]));
  }
  std::memcpy(buf.data() + 344, "n+1\0", 4);

  const std::vector<std::uint8_t> voxels = voxel_bytes(volume);
  buf.insert(buf.end(), voxels.begin(), voxels.end());
  if (ext == ".nii.gz") buf = deflate_bytes(buf.data(), buf.size(), true);
  write_bytes_atomically(path, buf);
}

}  // namespace

void write_nifti(const fs::path& path, const ImageVolume& volume) { write_nifti_impl(path, volume); }
void write_nifti(const fs::path& path, const Mask& mask) { write_nifti_impl(path, mask); }

}  // namespace gwsim::segmentation
