#pragma once
// File helpers shared by the readers and writers.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

namespace gwsim {

/// Writes a file atomically: `write` fills a temporary file beside `path`, which is renamed
/// over `path` only when `write` returns normally and the stream is good. On any failure
/// the temporary is removed, `path` is untouched, and the exception propagates (IoError
/// for stream failures). Creates missing parent folders.
void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(std::ostream&)>& write);

/// Reads a whole file into memory. Throws IoError when it cannot be opened or read,
/// InvalidInputError when it is larger than `max_bytes`.
std::vector<std::uint8_t> read_file_bytes(const std::filesystem::path& path,
                                          std::uint64_t max_bytes = (std::uint64_t{1} << 34));

/// Inflates zlib or gzip data (auto-detected). `expected_bytes` (if nonzero) is both the
/// exact size required and an allocation bound; `max_bytes` bounds the output otherwise.
/// Throws InvalidInputError naming `source` on corrupt or truncated data or a size mismatch.
std::vector<std::uint8_t> inflate_bytes(const std::uint8_t* data, std::size_t size, const std::string& source,
                                        std::uint64_t expected_bytes, std::uint64_t max_bytes);

/// Deflates bytes (zlib format, or gzip when `gzip` is true).
std::vector<std::uint8_t> deflate_bytes(const std::uint8_t* data, std::size_t size, bool gzip = false);

/// Lower-case file extension including compound ones: "x.nii.gz" -> ".nii.gz".
std::string lower_extension(const std::filesystem::path& path);

/// Limits on what a reader accepts before it allocates (no memory bombs).
struct ReadLimits {
  std::uint64_t max_voxels = std::uint64_t{1} << 31;   ///< volumes: voxels in all
  std::uint64_t max_bytes = std::uint64_t{1} << 34;    ///< decoded payload (16 GiB)
  std::int64_t max_dim = 1 << 16;                      ///< any one dimension
};

}  // namespace gwsim
