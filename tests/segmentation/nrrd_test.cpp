#include "gwsim/segmentation/image_io.h"

#include "image_io_fixtures.h"
#include "test_support.h"

#include <gwsim/core/file_util.h>

namespace gwsim::segmentation {
namespace {

namespace fs = std::filesystem;
using test::scratch_dir;

// NRRD stores direction * spacing per axis, so splitting them again costs ~1 ulp.
constexpr double kNrrdTolerance = 1e-12;

TEST(Nrrd, RoundTripsAttachedAndDetachedRawAndGzip) {
  const fs::path dir = scratch_dir();
  const ImageVolume original = test::make_float_volume();
  for (const char* name : {"a.nrrd", "b.nhdr"}) {
    for (bool gzip : {false, true}) {
      const fs::path p = dir / (std::string(gzip ? "z" : "r") + name);
      write_nrrd(p, original, {gzip});
      const ImageVolume back = read_volume(p);
      test::expect_same_grid(original, back, kNrrdTolerance);
      EXPECT_EQ(back.origin_mm, original.origin_mm);
      EXPECT_EQ(back.voxels, original.voxels) << p;
      EXPECT_NE(test::read_text(p).find(gzip ? "encoding: gzip" : "encoding: raw"), std::string::npos);
    }
  }
  EXPECT_TRUE(fs::exists(dir / "rb.raw"));
  EXPECT_TRUE(fs::exists(dir / "zb.raw.gz"));
}

TEST(Nrrd, RoundTripsMaskAsUint8) {
  const fs::path p = scratch_dir() / "m.nrrd";
  const Mask mask = test::make_mask();
  write_nrrd(p, mask);
  EXPECT_NE(test::read_text(p).find("type: uint8"), std::string::npos);
  const Mask back = read_mask(p);
  test::expect_same_grid(mask, back, kNrrdTolerance);
  EXPECT_EQ(back.voxels, mask.voxels);
}

TEST(Nrrd, ConvertsRasSpaceToLps) {
  const fs::path p = scratch_dir() / "ras.nrrd";
  test::write_text(p,
                   "NRRD0004\n# comment\ntype: short\ndimension: 3\nspace: right-anterior-superior\n"
                   "sizes: 2 1 1\nspace directions: (0,0.5,0) (-2,0,0) (0,0,3)\nendian: big\nencoding: raw\n"
                   "space origin: (10,20,30)\nkinds: domain domain domain\nmeta:=ignored\n\n" +
                       std::string("\xff\xfe\x01\x00", 4));
  const ImageVolume v = read_nrrd(p);
  EXPECT_EQ(v.origin_mm, Eigen::Vector3d(-10, -20, 30));
  EXPECT_EQ(v.spacing_mm, Eigen::Vector3d(0.5, 2, 3));
  EXPECT_EQ(v.direction.col(0), Eigen::Vector3d(0, -1, 0));
  EXPECT_EQ(v.direction.col(1), Eigen::Vector3d(1, 0, 0));
  EXPECT_EQ(v.direction.col(2), Eigen::Vector3d(0, 0, 1));
  EXPECT_EQ(v.voxels, (std::vector<float>{-2, 256}));  // big-endian int16 0xfffe, 0x0100
}

TEST(Nrrd, ReadsSpacingsAsciiAndUnits) {
  const fs::path p = scratch_dir() / "ascii.nhdr";
  test::write_text(p,
                   "NRRD0005\ntype: double\ndimension: 3\nsizes: 3 1 1\nspacings: 0.1 0.2 0.3\n"
                   "encoding: ascii\n\n1.5 -2\n7\n");
  ImageVolume v = read_nrrd(p);
  EXPECT_EQ(v.voxels, (std::vector<float>{1.5f, -2.0f, 7.0f}));
  EXPECT_EQ(v.spacing_mm, Eigen::Vector3d(0.1, 0.2, 0.3));
  EXPECT_EQ(v.direction, Eigen::Matrix3d::Identity());

  const fs::path q = scratch_dir() / "cm.nrrd";
  test::write_text(q,
                   "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1 1 1\nspace: LPS\nspace units: \"cm\" \"cm\" \"cm\"\n"
                   "space directions: (0.1,0,0) (0,0.1,0) (0,0,0.2)\nspace origin: (1,2,3)\nencoding: raw\n\n\x09");
  v = read_nrrd(q);
  EXPECT_NEAR(v.spacing_mm[2], 2.0, 1e-12);
  EXPECT_NEAR(v.origin_mm[1], 20.0, 1e-12);
  EXPECT_EQ(v.voxels, (std::vector<float>{9}));
}

TEST(Nrrd, DecodesIntegerTypes) {
  const fs::path dir = scratch_dir();
  struct Case {
    const char* type;
    std::string bytes;
    float expected;
  };
  const std::vector<Case> cases = {{"uint8", "\xc8", 200},
                                   {"int8", "\xc8", -56},
                                   {"ushort", test::le_bytes<std::uint16_t>(60000), 60000},
                                   {"int16_t", test::le_bytes<std::int16_t>(-3000), -3000},
                                   {"unsigned int", test::le_bytes<std::uint32_t>(123456), 123456},
                                   {"int", test::le_bytes<std::int32_t>(-123456), -123456},
                                   {"int64", test::le_bytes<std::int64_t>(-5), -5},
                                   {"uint64", test::le_bytes<std::uint64_t>(77), 77},
                                   {"float", test::le_bytes<float>(0.25f), 0.25f}};
  for (const Case& c : cases) {
    const fs::path p = dir / "t.nrrd";
    test::write_text(p, std::string("NRRD0004\ntype: ") + c.type +
                            "\ndimension: 3\nsizes: 1 1 1\nspacings: 1 1 1\nendian: little\nencoding: raw\n\n" + c.bytes);
    EXPECT_EQ(read_nrrd(p).voxels, std::vector<float>{c.expected}) << c.type;
  }
}

class NrrdErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = scratch_dir();
    raw_ = dir_ / "raw.nrrd";
    zip_ = dir_ / "zip.nrrd";
    write_nrrd(raw_, test::make_float_volume(), {false});
    write_nrrd(zip_, test::make_float_volume(), {true});
  }
  fs::path dir_, raw_, zip_;
};

TEST_F(NrrdErrors, TruncatedData) {
  test::truncate_file(raw_, 4);
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(raw_), "raw.nrrd: truncated");
  test::truncate_file(zip_, 30);
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(zip_), "zip.nrrd");
}

TEST_F(NrrdErrors, CorruptHeader) {
  test::patch_file(raw_, "NRRD0004", "NRRX0004");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(raw_), "raw.nrrd: not a NRRD file");
  test::patch_file(zip_, "sizes: 7 5 4", "sizes 7 5 4");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(zip_), "zip.nrrd: corrupt header");
  write_nrrd(zip_, test::make_float_volume(), {true});
  test::patch_file(zip_, "space directions: (", "space directions: [");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(zip_), "zip.nrrd: field 'space directions'");
}

TEST_F(NrrdErrors, HugeDimsAreRefusedBeforeAllocating) {
  test::patch_file(raw_, "sizes: 7 5 4", "sizes: 40000 40000 40000");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(raw_), "raw.nrrd: dims 40000 x 40000 x 40000 exceed");
  test::patch_file(zip_, "sizes: 7 5 4", "sizes: 7 5 9999999");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(zip_), "zip.nrrd: dimension 2 is 9999999");
}

TEST_F(NrrdErrors, UnknownTypeAndEncoding) {
  test::patch_file(raw_, "type: float", "type: quaternion");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(raw_), "raw.nrrd: unknown or unsupported type 'quaternion'");
  test::patch_file(zip_, "encoding: gzip", "encoding: bzip2");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(zip_), "zip.nrrd: encoding 'bzip2' not supported");
}

TEST_F(NrrdErrors, BadSpacing) {
  const std::string header = test::read_text(raw_);
  const auto at = header.find("space directions: ");
  const auto end = header.find('\n', at);
  const std::string line = header.substr(at, end - at);
  test::patch_file(raw_, line, "space directions: (0,0,0) (0,1,0) (0,0,1)");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(raw_), "raw.nrrd: spacing along axis 0 is 0");
  test::patch_file(raw_, "(0,0,0)", "(nan,0,0)");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(raw_), "raw.nrrd");
  test::patch_file(raw_, "space directions: (nan,0,0) (0,1,0) (0,0,1)", "spacings: 1 -2 1");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(raw_), "raw.nrrd: spacing along axis 1 is -2");
}

TEST_F(NrrdErrors, MissingDataFile) {
  const fs::path nhdr = dir_ / "sep.nhdr";
  write_nrrd(nhdr, test::make_float_volume(), {true});
  fs::remove(dir_ / "sep.raw.gz");
  GWSIM_EXPECT_INVALID_INPUT(read_nrrd(nhdr), "sep.raw.gz does not exist");
}

}  // namespace
}  // namespace gwsim::segmentation
