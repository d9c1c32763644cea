#pragma once
// Helpers shared by the image readers and writers (not installed, not public).

#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/core/volume.h>

#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace gwsim::segmentation::detail {

enum class ScalarType { UInt8, Int8, UInt16, Int16, UInt32, Int32, UInt64, Int64, Float32, Float64 };

std::size_t scalar_bytes(ScalarType type);
const char* scalar_name(ScalarType type);

/// Converts `count` values of `type` at `src` (byte order `big_endian`) to float at `dst`,
/// as value * slope + intercept (computed in double).
void decode_scalars(const std::uint8_t* src, std::size_t count, ScalarType type, bool big_endian, float* dst,
                    double slope = 1.0, double intercept = 0.0);

/// Refuses dims that are not positive, above limits.max_dim, or whose voxel count or payload
/// (count * element_bytes) exceeds the limits. Returns the voxel count.
std::uint64_t check_dims(const std::string& source, const Index3& dims, std::size_t element_bytes,
                         const ReadLimits& limits);

/// Refuses non-finite or non-positive spacing, non-finite origin, non-finite or singular direction.
void check_geometry(const std::string& source, const Eigen::Vector3d& spacing_mm, const Eigen::Vector3d& origin_mm,
                    const Eigen::Matrix3d& direction);

/// Checks a volume handed to a writer: dims positive, voxel count matches, geometry valid.
template <class T>
void check_writable(const std::string& target, const Volume<T>& volume);

/// Throws InvalidInputError(path, "no such file") when `path` is not a regular file.
void require_file(const std::filesystem::path& path, const std::string& what = "file");

// Strict text parsing: the whole (trimmed) token must be a number.
bool parse_double(std::string_view text, double& value);
bool parse_int64(std::string_view text, std::int64_t& value);
std::string_view trim(std::string_view text);
std::vector<std::string_view> split(std::string_view text, std::string_view separators);
std::string to_lower(std::string_view text);
/// Shortest decimal text that reads back as exactly `value`.
std::string format_double(double value);

/// Little-endian bytes of the voxels (float32 / uint8).
std::vector<std::uint8_t> voxel_bytes(const ImageVolume& volume);
std::vector<std::uint8_t> voxel_bytes(const Mask& mask);
template <class T>
constexpr ScalarType scalar_type_of();
template <>
constexpr ScalarType scalar_type_of<float>() { return ScalarType::Float32; }
template <>
constexpr ScalarType scalar_type_of<std::uint8_t>() { return ScalarType::UInt8; }

/// Fills a new folder atomically: `fill` writes into a fresh temporary folder beside
/// `folder`, which then replaces `folder`. An existing `folder` is replaced only when every
/// entry in it satisfies `replaceable` (files this writer would write); otherwise IoError.
void write_folder_atomically(const std::filesystem::path& folder,
                             const std::function<void(const std::filesystem::path&)>& fill,
                             const std::function<bool(const std::filesystem::path&)>& replaceable);

/// Writes bytes to a file atomically.
void write_bytes_atomically(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes);

/// Value range of a volume about to be stored as integers with a rescale.
struct StoredValueRange {
  double lo = 0.0, hi = 0.0;
  bool integral = true;  ///< every value an integer
};
/// The range of `values`; throws InvalidInputError(target, "... <format> cannot store it") at the
/// first non-finite value.
StoredValueRange stored_value_range(const std::vector<float>& values, const std::string& target, const char* format);
/// Throws InvalidInputError(target, ...) unless slope is finite and positive and intercept finite.
void check_rescale(double slope, double intercept, const std::string& target);

/// A text header with its binary payload, the way MetaImage and NRRD store them: attached
/// (`detached_data` empty: header then payload in one file) or detached (payload into
/// `detached_data` first, so a header never points at a missing or partial data file, then
/// the header alone). Both files are written atomically.
void write_header_and_payload(const std::filesystem::path& path, const std::string& header,
                              const std::vector<std::uint8_t>& payload,
                              const std::filesystem::path& detached_data = {});

}  // namespace gwsim::segmentation::detail
