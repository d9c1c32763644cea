#include "gwsim/segmentation/image_io.h"

#include "image_io_fixtures.h"
#include "test_support.h"

#include <gwsim/core/file_util.h>

#include <algorithm>
#include <limits>

namespace gwsim::segmentation {
namespace {

namespace fs = std::filesystem;
using test::scratch_dir;

TEST(MetaImage, RoundTripsFloatVolumesExactlyInAllLayouts) {
  const fs::path dir = scratch_dir();
  const ImageVolume original = test::make_float_volume();
  for (const char* name : {"a.mha", "b.mhd"}) {
    for (bool compress : {false, true}) {
      const fs::path p = dir / (std::string(compress ? "z" : "r") + name);
      write_metaimage(p, original, {compress});
      const ImageVolume back = read_metaimage(p);
      test::expect_identical_grid(original, back);
      EXPECT_EQ(back.voxels, original.voxels) << p;
      EXPECT_NE(test::read_text(p).find(compress ? "CompressedData = True" : "CompressedData = False"),
                std::string::npos);
    }
  }
  EXPECT_TRUE(fs::exists(dir / "rb.raw"));
  EXPECT_TRUE(fs::exists(dir / "zb.zraw"));
}

TEST(MetaImage, WritesMaskAsUcharAndReadsItBack) {
  const fs::path p = scratch_dir() / "mask.mha";
  const Mask mask = test::make_mask();
  write_metaimage(p, mask);
  EXPECT_NE(test::read_text(p).find("ElementType = MET_UCHAR"), std::string::npos);
  const Mask back = read_mask(p);
  test::expect_identical_grid(mask, back);
  EXPECT_EQ(back.voxels, mask.voxels);
  EXPECT_GT(count_inside(back), 0u);
}

// ITK's MetaImageIO reads TransformMatrix three values at a time as the direction of axis
// 0, 1, 2 (the columns of the direction matrix). A non-symmetric matrix tells the two apart.
TEST(MetaImage, TransformMatrixGroupsAreAxisDirections) {
  const fs::path p = scratch_dir() / "tm.mha";
  std::string header =
      "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
      "TransformMatrix = 0 1 0 -1 0 0 0 0 1\nOffset = 10 20 30\nElementSpacing = 2 3 4\n"
      "DimSize = 2 1 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n";
  test::write_text(p, header + std::string("\x05\x07", 2));
  const ImageVolume v = read_metaimage(p);
  EXPECT_EQ(v.direction.col(0), Eigen::Vector3d(0, 1, 0));
  EXPECT_EQ(v.direction.col(1), Eigen::Vector3d(-1, 0, 0));
  // Voxel (1,0,0) lies 2 mm along +y from the origin.
  EXPECT_EQ(v.index_to_world(Eigen::Vector3d(1, 0, 0)), Eigen::Vector3d(10, 22, 30));
  EXPECT_EQ(v.voxels, (std::vector<float>{5, 7}));

  // And the writer writes the same convention.
  const fs::path q = scratch_dir() / "tm_out.mha";
  write_metaimage(q, v, {false});
  EXPECT_NE(test::read_text(q).find("TransformMatrix = 0 1 0 -1 0 0 0 0 1\n"), std::string::npos);
}

TEST(MetaImage, DecodesEveryElementTypeAndByteOrder) {
  const fs::path dir = scratch_dir();
  struct Case {
    const char* type;
    bool msb;
    std::string bytes;
    std::vector<float> expected;
  };
  const auto be16 = [](std::uint16_t v) { return std::string{static_cast<char>(v >> 8), static_cast<char>(v & 0xff)}; };
  const std::vector<Case> cases = {
      {"MET_UCHAR", false, std::string("\x00\xff", 2), {0, 255}},
      {"MET_CHAR", false, std::string("\x80\x7f", 2), {-128, 127}},
      {"MET_SHORT", false, test::le_bytes<std::int16_t>(-1024) + test::le_bytes<std::int16_t>(3071), {-1024, 3071}},
      {"MET_SHORT", true, be16(static_cast<std::uint16_t>(-1024)) + be16(3071), {-1024, 3071}},
      {"MET_USHORT", false, test::le_bytes<std::uint16_t>(65535) + test::le_bytes<std::uint16_t>(1), {65535, 1}},
      {"MET_INT", false, test::le_bytes<std::int32_t>(-70000) + test::le_bytes<std::int32_t>(5), {-70000, 5}},
      {"MET_UINT", false, test::le_bytes<std::uint32_t>(4000000) + test::le_bytes<std::uint32_t>(9), {4000000, 9}},
      {"MET_FLOAT", false, test::le_bytes<float>(-2.5f) + test::le_bytes<float>(1e-3f), {-2.5f, 1e-3f}},
      {"MET_DOUBLE", false, test::le_bytes<double>(0.125) + test::le_bytes<double>(-7.0), {0.125f, -7.0f}},
  };
  int n = 0;
  for (const Case& c : cases) {
    const fs::path p = dir / ("t" + std::to_string(n++) + ".mha");
    test::write_text(p, std::string("ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = ") +
                            (c.msb ? "True" : "False") + "\nDimSize = 2 1 1\nElementType = " + c.type +
                            "\nElementDataFile = LOCAL\n" + c.bytes);
    const ImageVolume v = read_metaimage(p);
    EXPECT_EQ(v.voxels, c.expected) << c.type << (c.msb ? " MSB" : "");
    EXPECT_EQ(v.spacing_mm, Eigen::Vector3d(1, 1, 1));  // MetaIO's default
  }
}

TEST(MetaImage, ReadsSeparateDataFileWithHeaderSize) {
  const fs::path dir = scratch_dir();
  test::write_text(dir / "d.raw", std::string("JUNK") + test::le_bytes<std::int16_t>(-3) + test::le_bytes<std::int16_t>(4));
  test::write_text(dir / "d.mhd",
                   "NDims = 3\nDimSize = 1 2 1\nElementType = MET_SHORT\nHeaderSize = 4\nElementDataFile = d.raw\n");
  EXPECT_EQ(read_metaimage(dir / "d.mhd").voxels, (std::vector<float>{-3, 4}));
}

class MetaImageErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = scratch_dir();
    raw_ = dir_ / "raw.mha";
    zip_ = dir_ / "zip.mha";
    write_metaimage(raw_, test::make_float_volume(), {false});
    write_metaimage(zip_, test::make_float_volume(), {true});
  }
  fs::path dir_, raw_, zip_;
};

TEST_F(MetaImageErrors, TruncatedData) {
  test::truncate_file(raw_, 10);
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(raw_), "raw.mha: truncated");
  test::truncate_file(zip_, 40);
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(zip_), "zip.mha");
}

TEST_F(MetaImageErrors, CorruptHeader) {
  test::patch_file(raw_, "NDims = 3", "NDims = three");
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(raw_), "raw.mha: NDims");
  test::write_text(zip_, std::string("\x89PNG\r\n\x1a\n garbage", 17));
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(zip_), "zip.mha: corrupt header");
  test::write_text(zip_, "ObjectType = Image\nNDims = 3\n");
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(zip_), "no ElementDataFile");
}

TEST_F(MetaImageErrors, HugeDimsAreRefusedBeforeAllocating) {
  test::patch_file(raw_, "DimSize = 7 5 4", "DimSize = 100000 5 4");
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(raw_), "raw.mha: dimension 0 is 100000");
  test::patch_file(zip_, "DimSize = 7 5 4", "DimSize = 60000 60000 60000");
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(zip_), "zip.mha: dims 60000 x 60000 x 60000 exceed");
  test::patch_file(raw_, "DimSize = 100000 5 4", "DimSize = 7 -5 4");
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(raw_), "must be positive");
  // A tighter limit from the options.
  VolumeReadOptions tight;
  tight.limits.max_voxels = 100;
  GWSIM_EXPECT_INVALID_INPUT(read_volume(dir_ / "zip.mha", tight), "exceed the limit of 100 voxels");
}

TEST_F(MetaImageErrors, UnknownElementType) {
  test::patch_file(raw_, "MET_FLOAT", "MET_FLOAT_MATRIX");
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(raw_), "raw.mha: unknown or unsupported ElementType 'MET_FLOAT_MATRIX'");
}

TEST_F(MetaImageErrors, BadSpacing) {
  for (const char* bad : {"nan 0.45 1.25", "0.7 0 1.25", "0.7 0.45 -1.25", "0.7 0.45"}) {
    write_metaimage(raw_, test::make_float_volume(), {false});
    test::patch_file(raw_, "ElementSpacing = 0.7 0.45 1.25", std::string("ElementSpacing = ") + bad);
    GWSIM_EXPECT_INVALID_INPUT(read_metaimage(raw_), "raw.mha");
  }
}

TEST_F(MetaImageErrors, MissingFiles) {
  const fs::path mhd = dir_ / "sep.mhd";
  write_metaimage(mhd, test::make_float_volume(), {true});
  fs::remove(dir_ / "sep.zraw");
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(mhd), "sep.zraw does not exist");
  GWSIM_EXPECT_INVALID_INPUT(read_metaimage(dir_ / "absent.mha"), "absent.mha");
}

TEST(MetaImageWriter, RefusesWrongExtensionAndBrokenVolumes) {
  const fs::path dir = scratch_dir();
  GWSIM_EXPECT_INVALID_INPUT(write_metaimage(dir / "x.nii", test::make_float_volume()), "x.nii");
  ImageVolume bad = test::make_float_volume();
  bad.voxels.pop_back();
  GWSIM_EXPECT_INVALID_INPUT(write_metaimage(dir / "x.mha", bad), "x.mha");
  EXPECT_FALSE(fs::exists(dir / "x.mha"));
}

// Real data: the vmtk aorta (README of ../shared/data).
TEST(MetaImageRealData, AortaHeaderMapsToTheDocumentedWorldPoints) {
  GWSIM_REQUIRE_SHARED(path, "vmtk-aorta/aorta.mha");
  const ImageVolume v = read_volume(path);
  EXPECT_EQ(v.dims, (Index3{157, 393, 34}));
  EXPECT_NEAR(v.spacing_mm[0], 0.878906, 1e-6);
  EXPECT_NEAR(v.spacing_mm[2], 1.50009, 1e-6);
  // README, surface (RAS) frame: x = 156.445 + 0.878906 i, y = 24.6094 + 0.878906 j, z = 1.50009 k.
  for (const Eigen::Vector3d& ijk : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(156, 392, 33), Eigen::Vector3d(10, 200, 7)}) {
    const Eigen::Vector3d ras = lps_ras_flip(v.index_to_world(ijk));
    EXPECT_NEAR(ras.x(), 156.445 + 0.878906 * ijk.x(), 1e-6);
    EXPECT_NEAR(ras.y(), 24.6094 + 0.878906 * ijk.y(), 1e-6);
    EXPECT_NEAR(ras.z(), 1.50009 * ijk.z(), 1e-6);
  }
  const auto [lo, hi] = std::minmax_element(v.voxels.begin(), v.voxels.end());
  EXPECT_EQ(*lo, 0.0f);
  EXPECT_NEAR(*hi, 2570.0f, 0.5f);  // README: "values 0..2570" (the maximum is 2570.2)
}

TEST(MetaImageRealData, AortaLevelSetHasTheDocumentedLumen) {
  GWSIM_REQUIRE_SHARED(path, "vmtk-aorta/aorta-final-levelset.mha");
  const ImageVolume v = read_metaimage(path);
  EXPECT_EQ(v.dims, (Index3{157, 393, 34}));
  const auto inside = std::count_if(v.voxels.begin(), v.voxels.end(), [](float x) { return x < 0.0f; });
  EXPECT_EQ(inside, 11590);
  EXPECT_NEAR(static_cast<double>(inside) * v.voxel_volume_mm3(), 13430.0, 20.0);
}

}  // namespace
}  // namespace gwsim::segmentation
