#include "gwsim/core/file_util.h"

#include "gwsim/core/error.h"

#include <zlib.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cstring>
#include <fstream>
#include <random>
#include <system_error>
#include <unistd.h>

namespace gwsim {

namespace fs = std::filesystem;

void write_file_atomically(const fs::path& path, const std::function<void(std::ostream&)>& write) {
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw IoError(parent.string(), "cannot create folder: " + ec.message());
  static std::atomic<unsigned> counter{0};
  std::string name = ".";  // built by appending: "." + string draws a false GCC 12 -Wrestrict alarm
  name += path.filename().string() + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
  const fs::path tmp = parent / name;
  try {
    {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      if (!out) throw IoError(tmp.string(), "cannot open for writing");
      write(out);
      out.flush();
      if (!out) throw IoError(path.string(), "write failed (disk full?)");
    }
    fs::rename(tmp, path, ec);
    if (ec) throw IoError(path.string(), "cannot rename temporary file into place: " + ec.message());
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
}

std::vector<std::uint8_t> read_file_bytes(const fs::path& path, std::uint64_t max_bytes) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw IoError(path.string(), "no such file");
  const auto size = fs::file_size(path, ec);
  if (ec) throw IoError(path.string(), "cannot read size: " + ec.message());
  if (size > max_bytes)
    throw InvalidInputError(path.string(), "file is " + std::to_string(size) + " bytes, over the limit of " +
                                               std::to_string(max_bytes));
  std::vector<std::uint8_t> bytes(size);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(path.string(), "cannot open for reading");
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(size));
  if (static_cast<std::uint64_t>(in.gcount()) != size) throw IoError(path.string(), "short read");
  return bytes;
}

std::vector<std::uint8_t> inflate_bytes(const std::uint8_t* data, std::size_t size, const std::string& source,
                                        std::uint64_t expected_bytes, std::uint64_t max_bytes) {
  z_stream zs;
  std::memset(&zs, 0, sizeof(zs));
  // 15 + 32: accept both zlib and gzip headers.
  if (inflateInit2(&zs, 15 + 32) != Z_OK) throw InvalidInputError(source, "zlib initialisation failed");
  const std::uint64_t limit = expected_bytes ? expected_bytes : max_bytes;
  std::vector<std::uint8_t> out;
  out.resize(static_cast<std::size_t>(expected_bytes ? expected_bytes : std::min<std::uint64_t>(limit, size * 4 + 1024)));
  zs.next_in = const_cast<Bytef*>(data);
  zs.avail_in = static_cast<uInt>(std::min<std::size_t>(size, UINT32_MAX));
  std::size_t remaining_in = size - zs.avail_in;
  std::size_t produced = 0;
  int rc = Z_OK;
  while (true) {
    if (produced == out.size()) {
      if (out.size() >= limit) {
        // Output full: only acceptable if the stream also ends here.
        std::uint8_t probe;
        zs.next_out = &probe;
        zs.avail_out = 1;
        rc = inflate(&zs, Z_NO_FLUSH);
        if (rc == Z_STREAM_END && zs.avail_out == 1) break;
        inflateEnd(&zs);
        throw InvalidInputError(source, expected_bytes ? "compressed data holds more than the header's " +
                                                             std::to_string(expected_bytes) + " bytes"
                                                       : "decompressed data exceeds the limit of " +
                                                             std::to_string(max_bytes) + " bytes");
      }
      out.resize(static_cast<std::size_t>(std::min<std::uint64_t>(limit, out.size() * 2)));
    }
    zs.next_out = out.data() + produced;
    zs.avail_out = static_cast<uInt>(std::min<std::size_t>(out.size() - produced, UINT32_MAX));
    const uInt before = zs.avail_out;
    rc = inflate(&zs, Z_NO_FLUSH);
    produced += before - zs.avail_out;
    if (zs.avail_in == 0 && remaining_in > 0) {
      zs.avail_in = static_cast<uInt>(std::min<std::size_t>(remaining_in, UINT32_MAX));
      remaining_in -= zs.avail_in;
    }
    if (rc == Z_STREAM_END) {
      // Concatenated gzip members: continue if input remains.
      if (zs.avail_in > 0 || remaining_in > 0) {
        if (inflateReset(&zs) != Z_OK) break;
        continue;
      }
      break;
    }
    if (rc == Z_BUF_ERROR && zs.avail_in == 0 && remaining_in == 0) {
      inflateEnd(&zs);
      throw InvalidInputError(source, "compressed data is truncated");
    }
    if (rc != Z_OK && rc != Z_BUF_ERROR) {
      inflateEnd(&zs);
      throw InvalidInputError(source, std::string("compressed data is corrupt (zlib: ") +
                                          (zs.msg ? zs.msg : "error") + ")");
    }
  }
  inflateEnd(&zs);
  out.resize(produced);
  if (expected_bytes && produced != expected_bytes)
    throw InvalidInputError(source, "compressed data holds " + std::to_string(produced) + " bytes, expected " +
                                        std::to_string(expected_bytes) + " (truncated?)");
  return out;
}

std::vector<std::uint8_t> deflate_bytes(const std::uint8_t* data, std::size_t size, bool gzip) {
  z_stream zs;
  std::memset(&zs, 0, sizeof(zs));
  if (deflateInit2(&zs, Z_DEFAULT_COMPRESSION, Z_DEFLATED, gzip ? 15 + 16 : 15, 8, Z_DEFAULT_STRATEGY) != Z_OK)
    throw std::runtime_error("zlib deflateInit failed");
  std::vector<std::uint8_t> out(deflateBound(&zs, static_cast<uLong>(size)) + 64);
  zs.next_in = const_cast<Bytef*>(data);
  zs.avail_in = static_cast<uInt>(size);
  zs.next_out = out.data();
  zs.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&zs, Z_FINISH);
  deflateEnd(&zs);
  if (rc != Z_STREAM_END) throw std::runtime_error("zlib deflate failed");
  out.resize(zs.total_out);
  return out;
}

std::string lower_extension(const fs::path& path) {
  std::string name = path.filename().string();
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  for (const char* compound : {".nii.gz", ".mrk.json", ".nrrd.gz"}) {
    const std::string c(compound);
    if (name.size() > c.size() && name.compare(name.size() - c.size(), c.size(), c) == 0) return c;
  }
  const auto dot = name.rfind('.');
  return dot == std::string::npos || dot == 0 ? std::string{} : name.substr(dot);
}

}  // namespace gwsim
