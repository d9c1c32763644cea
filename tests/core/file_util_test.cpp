#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>

#include "test_support.h"

#include <fstream>
#include <numeric>

using namespace gwsim;
namespace fs = std::filesystem;

TEST(FileUtil, AtomicWriteLeavesNoPartialFile) {
  const auto dir = test::scratch_dir();
  const auto path = dir / "sub" / "out.txt";
  write_file_atomically(path, [](std::ostream& os) { os << "first"; });
  EXPECT_EQ(read_file_bytes(path).size(), 5u);
  EXPECT_THROW(write_file_atomically(path,
                                     [](std::ostream& os) {
                                       os << "second, half written";
                                       throw std::runtime_error("writer failed");
                                     }),
               std::runtime_error);
  const auto bytes = read_file_bytes(path);
  EXPECT_EQ(std::string(bytes.begin(), bytes.end()), "first");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir / "sub"), fs::directory_iterator{}), 1);  // no temp left
}

TEST(FileUtil, InflateRoundTripAndErrors) {
  std::vector<std::uint8_t> data(100000);
  std::iota(data.begin(), data.end(), 0);
  for (bool gzip : {false, true}) {
    const auto packed = deflate_bytes(data.data(), data.size(), gzip);
    EXPECT_EQ(inflate_bytes(packed.data(), packed.size(), "x", data.size(), 0), data);
    EXPECT_EQ(inflate_bytes(packed.data(), packed.size(), "x", 0, 1 << 20), data);
    // Truncated stream.
    EXPECT_THROW(inflate_bytes(packed.data(), packed.size() / 2, "trunc.gz", data.size(), 0), InvalidInputError);
    // More data than the header promised: refuse rather than allocate.
    EXPECT_THROW(inflate_bytes(packed.data(), packed.size(), "bomb", 1000, 0), InvalidInputError);
    EXPECT_THROW(inflate_bytes(packed.data(), packed.size(), "bomb", 0, 1000), InvalidInputError);
  }
  std::vector<std::uint8_t> garbage(64, 0xAB);
  try {
    inflate_bytes(garbage.data(), garbage.size(), "garbage.raw.gz", 100, 0);
    FAIL() << "corrupt data accepted";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("garbage.raw.gz"), std::string::npos);
  }
}

TEST(FileUtil, Extensions) {
  EXPECT_EQ(lower_extension("a/B.NII.GZ"), ".nii.gz");
  EXPECT_EQ(lower_extension("Centerline curve - LCCA.mrk.json"), ".mrk.json");
  EXPECT_EQ(lower_extension("x.STL"), ".stl");
  EXPECT_EQ(lower_extension("noext"), "");
  EXPECT_THROW(read_file_bytes("/nonexistent/file"), IoError);
}
