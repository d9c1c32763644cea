#pragma once
// Shared fixtures of the image reader/writer tests: small volumes with known values and
// non-identity placement, byte-level file helpers, and the InvalidInputError check.

#include <gwsim/core/error.h>
#include <gwsim/core/volume.h>

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace gwsim::test {

/// A rotation about a skew axis: no zero entries, so row/column mix-ups show.
inline Eigen::Matrix3d skew_rotation() {
  return Eigen::AngleAxisd(0.6, Eigen::Vector3d(1.0, 2.0, 3.0).normalized()).toRotationMatrix();
}

/// Non-integer values, distinct at every voxel, on a rotated, anisotropic grid.
inline ImageVolume make_float_volume(Index3 dims = {7, 5, 4}) {
  ImageVolume v;
  v.dims = dims;
  v.spacing_mm = Eigen::Vector3d(0.7, 0.45, 1.25);
  v.origin_mm = Eigen::Vector3d(-12.5, 30.25, 101.0);
  v.direction = skew_rotation();
  v.voxels.resize(v.voxel_count());
  for (std::int64_t k = 0; k < dims[2]; ++k)
    for (std::int64_t j = 0; j < dims[1]; ++j)
      for (std::int64_t i = 0; i < dims[0]; ++i)
        v.at(i, j, k) = static_cast<float>(1.5 * i - 0.25 * j + 100.0 * k - 3.125 + 0.001 * std::sin(i + 7.0 * j));
  return v;
}

/// Integer Hounsfield-like values (-1024 .. ~3000), on a rotated grid.
inline ImageVolume make_hu_volume(Index3 dims = {9, 6, 5}) {
  ImageVolume v = make_float_volume(dims);
  for (std::int64_t k = 0; k < dims[2]; ++k)
    for (std::int64_t j = 0; j < dims[1]; ++j)
      for (std::int64_t i = 0; i < dims[0]; ++i)
        v.at(i, j, k) = static_cast<float>(-1024 + ((i * 37 + j * 101 + k * 313) % 4000));
  return v;
}

/// A ball-ish mask on a rotated grid.
inline Mask make_mask(Index3 dims = {8, 7, 6}) {
  const ImageVolume grid = make_float_volume(dims);
  Mask m = grid.same_grid<std::uint8_t>(0);
  for (std::int64_t k = 0; k < dims[2]; ++k)
    for (std::int64_t j = 0; j < dims[1]; ++j)
      for (std::int64_t i = 0; i < dims[0]; ++i)
        m.at(i, j, k) = (i - 4) * (i - 4) + (j - 3) * (j - 3) + (k - 3) * (k - 3) <= 7 ? 1 : 0;
  return m;
}

template <class A, class B>
void expect_same_grid(const Volume<A>& a, const Volume<B>& b, double tolerance = 0.0) {
  EXPECT_EQ(a.dims, b.dims);
  for (int r = 0; r < 3; ++r) {
    EXPECT_NEAR(a.spacing_mm[r], b.spacing_mm[r], tolerance) << "spacing " << r;
    EXPECT_NEAR(a.origin_mm[r], b.origin_mm[r], tolerance) << "origin " << r;
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(a.direction(r, c), b.direction(r, c), tolerance) << "direction " << r << c;
  }
}

/// Bitwise-exact geometry (formats that store it in full double precision).
template <class A, class B>
void expect_identical_grid(const Volume<A>& a, const Volume<B>& b) {
  EXPECT_EQ(a.dims, b.dims);
  EXPECT_EQ(a.spacing_mm, b.spacing_mm);
  EXPECT_EQ(a.origin_mm, b.origin_mm);
  EXPECT_EQ(a.direction, b.direction);
}

inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

inline void write_text(const std::filesystem::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(s.data(), static_cast<std::streamsize>(s.size()));
}

/// Replaces the first `from` in the file by `to`; fails the test if absent.
inline void patch_file(const std::filesystem::path& p, const std::string& from, const std::string& to) {
  std::string s = read_text(p);
  const auto at = s.find(from);
  ASSERT_NE(at, std::string::npos) << "'" << from << "' not in " << p;
  s.replace(at, from.size(), to);
  write_text(p, s);
}

inline void truncate_file(const std::filesystem::path& p, std::size_t remove_bytes) {
  const auto size = std::filesystem::file_size(p);
  std::filesystem::resize_file(p, size - remove_bytes);
}

/// Little-endian bytes of a value.
template <class T>
std::string le_bytes(T v) {
  std::string s(sizeof(T), '\0');
  std::memcpy(s.data(), &v, sizeof(T));
  return s;
}

}  // namespace gwsim::test

/// Expects `stmt` to throw gwsim::InvalidInputError whose message contains `needle` (e.g. the file name).
#define GWSIM_EXPECT_INVALID_INPUT(stmt, needle)                                              \
  do {                                                                                        \
    EXPECT_THROW(stmt, ::gwsim::InvalidInputError);                                           \
    try {                                                                                     \
      stmt;                                                                                   \
    } catch (const ::gwsim::InvalidInputError& gwsim_error_) {                                \
      EXPECT_NE(std::string(gwsim_error_.what()).find(needle), std::string::npos)             \
          << "message: " << gwsim_error_.what() << "\nexpected to contain: " << (needle);     \
    } catch (...) {                                                                           \
    }                                                                                         \
  } while (0)
