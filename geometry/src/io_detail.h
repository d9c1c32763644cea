#pragma once
// Private helpers shared by the mesh and centerline readers/writers (not installed).

#include "gwsim/core/error.h"
#include "gwsim/core/mesh.h"
#include "gwsim/geometry/mesh_io.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <iosfwd>
#include <string>
#include <string_view>
#include <vector>

namespace gwsim::geometry::io_detail {

namespace fs = std::filesystem;

[[noreturn]] inline void fail(const fs::path& path, const std::string& reason) {
  throw InvalidInputError(path.string(), reason);
}

inline bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f'; }

/// Parses a whole token as a double (accepts a leading '+'). False when it is not a number.
inline bool parse_double(std::string_view token, double& out) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const auto res = std::from_chars(token.data(), token.data() + token.size(), out);
  return res.ec == std::errc() && res.ptr == token.data() + token.size();
}

/// Parses a whole token as a signed integer (accepts a leading '+').
inline bool parse_int(std::string_view token, std::int64_t& out) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const auto res = std::from_chars(token.data(), token.data() + token.size(), out);
  return res.ec == std::errc() && res.ptr == token.data() + token.size();
}

/// Splits text into lines (\n, \r\n or \r) and lines into whitespace-separated tokens.
class LineReader {
 public:
  LineReader(const char* begin, const char* end) : p_(begin), end_(end) {}
  /// Next line (without its terminator); false at the end of the text.
  bool next(std::string_view& line) {
    if (p_ >= end_) return false;
    const char* start = p_;
    while (p_ < end_ && *p_ != '\n' && *p_ != '\r') ++p_;
    line = std::string_view(start, static_cast<std::size_t>(p_ - start));
    if (p_ < end_ && *p_ == '\r') {
      ++p_;
      if (p_ < end_ && *p_ == '\n') ++p_;
    } else if (p_ < end_) {
      ++p_;
    }
    ++line_number_;
    return true;
  }
  std::size_t line_number() const { return line_number_; }
  std::size_t remaining_bytes() const { return static_cast<std::size_t>(end_ - p_); }

 private:
  const char* p_;
  const char* end_;
  std::size_t line_number_ = 0;
};

/// Whitespace tokenizer over a string_view.
class Tokens {
 public:
  explicit Tokens(std::string_view text) : s_(text) {}
  bool next(std::string_view& tok) {
    while (i_ < s_.size() && is_space(s_[i_])) ++i_;
    if (i_ >= s_.size()) return false;
    const std::size_t start = i_;
    while (i_ < s_.size() && !is_space(s_[i_])) ++i_;
    tok = s_.substr(start, i_ - start);
    return true;
  }
  std::string_view rest() const { return i_ < s_.size() ? s_.substr(i_) : std::string_view(); }
  std::size_t position() const { return i_; }

 private:
  std::string_view s_;
  std::size_t i_ = 0;
};

/// Little/big-endian loads and stores of fixed-size scalars.
template <class T>
T load(const std::uint8_t* p, bool big_endian) {
  std::uint8_t b[sizeof(T)];
  if (big_endian)
    for (std::size_t i = 0; i < sizeof(T); ++i) b[i] = p[sizeof(T) - 1 - i];
  else
    std::memcpy(b, p, sizeof(T));
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}

template <class T>
void append_le(std::vector<std::uint8_t>& out, T v) {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.insert(out.end(), b, b + sizeof(T));  // gwsim targets little-endian hosts (x86-64, arm64)
}

/// Prints a double so that parsing it back gives the same value.
std::string format_double(double v);
/// Prints a float so that parsing it back as float gives the same value.
std::string format_float(float v);

/// Adds polygons to a mesh: checks indices, fan-triangulates, skips degenerate faces and
/// counts what it did in the report.
class FaceBuilder {
 public:
  FaceBuilder(const fs::path& path, TriangleMesh& mesh, MeshReadReport& report)
      : path_(path), mesh_(mesh), report_(report) {}
  /// `indices` are 0-based; `vertex_count` is the number of vertices they may reference;
  /// `face_number` names the face in error messages (0-based in the file).
  void add(const std::int64_t* indices, std::size_t n, std::size_t vertex_count, std::size_t face_number);
  /// Adds the warnings for what was skipped / split.
  void finish();

 private:
  const fs::path& path_;
  TriangleMesh& mesh_;
  MeshReadReport& report_;
  std::vector<std::int64_t> ring_;
  std::size_t first_degenerate_ = 0;
};

/// Throws unless p is finite.
inline void check_finite(const fs::path& path, const Eigen::Vector3d& p, std::size_t vertex) {
  if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z()))
    fail(path, "vertex " + std::to_string(vertex) + " has a non-finite coordinate (NaN or infinity)");
}

/// Throws unless the file holds at least count * min_bytes_each more bytes.
inline void check_count(const fs::path& path, std::uint64_t count, std::uint64_t min_bytes_each,
                        std::uint64_t available, const std::string& what) {
  if (min_bytes_each == 0) min_bytes_each = 1;
  if (count > available / min_bytes_each)
    fail(path, "header declares " + std::to_string(count) + " " + what + " but the file is too small to hold them (" +
                   std::to_string(available) + " bytes left, at least " + std::to_string(min_bytes_each) +
                   " bytes each): truncated or corrupt");
}

// Format readers: `bytes` is the whole file. They fill positions in the file's frame.
TriangleMesh read_stl(const fs::path& path, const std::vector<std::uint8_t>& bytes, const MeshReadOptions& options,
                      MeshReadReport& report);
TriangleMesh read_obj(const fs::path& path, const std::vector<std::uint8_t>& bytes, const MeshReadOptions& options,
                      MeshReadReport& report);
TriangleMesh read_ply(const fs::path& path, const std::vector<std::uint8_t>& bytes, const MeshReadOptions& options,
                      MeshReadReport& report);
TriangleMesh read_off(const fs::path& path, const std::vector<std::uint8_t>& bytes, const MeshReadOptions& options,
                      MeshReadReport& report);
TriangleMesh read_vtp_mesh(const fs::path& path, const std::vector<std::uint8_t>& bytes,
                           const MeshReadOptions& options, MeshReadReport& report);

// Format writers: `positions` are already in the file frame; the mesh has been validated.
void write_stl(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
               const MeshWriteOptions& options);
void write_obj(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
               const MeshWriteOptions& options);
void write_ply(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
               const MeshWriteOptions& options);
void write_off(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
               const MeshWriteOptions& options);
void write_vtp_mesh(std::ostream& out, const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& positions,
                    const MeshWriteOptions& options);

}  // namespace gwsim::geometry::io_detail
