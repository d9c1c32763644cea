#include "gwsim/segmentation/image_io.h"

#include "image_io_fixtures.h"
#include "test_support.h"

#include <gwsim/core/file_util.h>

#include <algorithm>
#include <set>

namespace gwsim::segmentation {
namespace {

namespace fs = std::filesystem;
using test::scratch_dir;

// NIfTI-1 stores the affine in float32.
constexpr double kFloat32Tolerance = 2e-5;

/// Overwrites bytes of an uncompressed file at `offset`.
void poke(const fs::path& p, std::size_t offset, const std::string& bytes) {
  std::string s = test::read_text(p);
  s.replace(offset, bytes.size(), bytes);
  test::write_text(p, s);
}

TEST(Nifti, RoundTripsPlainAndGzipWithRotatedDirection) {
  const fs::path dir = scratch_dir();
  const ImageVolume original = test::make_float_volume();
  for (const char* name : {"a.nii", "b.nii.gz"}) {
    write_nifti(dir / name, original);
    const ImageVolume back = read_volume(dir / name);
    test::expect_same_grid(original, back, kFloat32Tolerance);
    EXPECT_EQ(back.voxels, original.voxels) << name;
  }
  // gzip: the file really is compressed.
  const std::string gz = test::read_text(dir / "b.nii.gz");
  EXPECT_EQ(static_cast<unsigned char>(gz[0]), 0x1f);
  EXPECT_EQ(static_cast<unsigned char>(gz[1]), 0x8b);
}

TEST(Nifti, RoundTripsMaskAsUint8) {
  const fs::path p = scratch_dir() / "m.nii.gz";
  const Mask mask = test::make_mask();
  write_nifti(p, mask);
  const Mask back = read_mask(p);
  test::expect_same_grid(mask, back, kFloat32Tolerance);
  EXPECT_EQ(back.voxels, mask.voxels);
}

// The qform alone (sform_code 0) must give the same placement: checks the quaternion both ways,
// also for a left-handed direction (qfac = -1).
TEST(Nifti, QformAloneGivesTheSamePlacement) {
  const fs::path p = scratch_dir() / "q.nii";
  for (bool left_handed : {false, true}) {
    ImageVolume original = test::make_float_volume();
    if (left_handed) original.direction.col(2) *= -1.0;
    write_nifti(p, original);
    poke(p, 254, test::le_bytes<std::int16_t>(0));  // sform_code = 0
    const ImageVolume back = read_nifti(p);
    test::expect_same_grid(original, back, kFloat32Tolerance);
  }
}

/// A hand-made NIfTI-1 header (little endian) with int16 data, for the fields the writer never sets.
std::string handmade_nifti(std::int16_t datatype, std::int16_t bitpix, const std::string& data, float slope,
                           float inter, std::uint8_t units) {
  std::string h(352, '\0');
  const auto put = [&](std::size_t off, const std::string& b) { h.replace(off, b.size(), b); };
  put(0, test::le_bytes<std::int32_t>(348));
  const std::int16_t dim[8] = {3, 2, 1, 1, 1, 1, 1, 1};
  for (int a = 0; a < 8; ++a) put(40 + 2 * a, test::le_bytes(dim[a]));
  put(70, test::le_bytes(datatype));
  put(72, test::le_bytes(bitpix));
  const float pixdim[4] = {1, 0.5f, 0.25f, 2};
  for (int a = 0; a < 4; ++a) put(76 + 4 * a, test::le_bytes(pixdim[a]));
  put(108, test::le_bytes<float>(352));
  put(112, test::le_bytes(slope));
  put(116, test::le_bytes(inter));
  h[123] = static_cast<char>(units);
  put(344, std::string("n+1\0", 4));
  return h + data;
}

TEST(Nifti, AppliesSclSlopeInterAndUnitsWithoutPlacement) {
  const fs::path p = scratch_dir() / "h.nii";
  test::write_text(p, handmade_nifti(4, 16, test::le_bytes<std::int16_t>(10) + test::le_bytes<std::int16_t>(-3), 2.0f,
                                     -1024.0f, 1 /* metre */));
  const ImageVolume v = read_nifti(p);
  EXPECT_EQ(v.voxels, (std::vector<float>{-1004, -1030}));
  // qform_code = sform_code = 0: pixdim only, in metres -> mm, RAS identity -> LPS flip.
  EXPECT_NEAR(v.spacing_mm[0], 500.0, 1e-9);
  EXPECT_NEAR(v.spacing_mm[2], 2000.0, 1e-9);
  EXPECT_EQ(v.direction.col(0), Eigen::Vector3d(-1, 0, 0));
  EXPECT_EQ(v.direction.col(1), Eigen::Vector3d(0, -1, 0));
}

TEST(Nifti, ReadsBigEndianFiles) {
  std::string h = handmade_nifti(512, 16, std::string("\x01\x02\xff\xff", 4), 0.0f, 0.0f, 2);
  // Byte-swap every header field used, and the data are already big-endian uint16 (0x0102, 0xffff).
  const auto swap_at = [&](std::size_t off, std::size_t n) { std::reverse(h.begin() + static_cast<long>(off), h.begin() + static_cast<long>(off + n)); };
  swap_at(0, 4);
  for (int a = 0; a < 8; ++a) swap_at(40 + 2 * a, 2);
  swap_at(70, 2);
  swap_at(72, 2);
  for (int a = 0; a < 4; ++a) swap_at(76 + 4 * a, 4);
  swap_at(108, 4);
  const fs::path p = scratch_dir() / "be.nii";
  test::write_text(p, h);
  const ImageVolume v = read_nifti(p);
  EXPECT_EQ(v.voxels, (std::vector<float>{258, 65535}));
  EXPECT_NEAR(v.spacing_mm[1], 0.25, 1e-9);
}

class NiftiErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = scratch_dir();
    nii_ = dir_ / "v.nii";
    gz_ = dir_ / "v.nii.gz";
    write_nifti(nii_, test::make_float_volume());
    write_nifti(gz_, test::make_float_volume());
  }
  fs::path dir_, nii_, gz_;
};

TEST_F(NiftiErrors, TruncatedData) {
  test::truncate_file(nii_, 8);
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: truncated");
  test::truncate_file(gz_, 20);
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(gz_), "v.nii.gz");
  test::write_text(nii_, std::string(100, '\0'));
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: truncated");
}

TEST_F(NiftiErrors, CorruptHeader) {
  poke(nii_, 0, test::le_bytes<std::int32_t>(1234));
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: corrupt header: sizeof_hdr");
  write_nifti(nii_, test::make_float_volume());
  poke(nii_, 344, "xyz");
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: corrupt header: magic");
  write_nifti(nii_, test::make_float_volume());
  poke(nii_, 72, test::le_bytes<std::int16_t>(64));  // bitpix mismatch
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "bitpix");
}

TEST_F(NiftiErrors, HugeDimsAreRefusedBeforeAllocating) {
  poke(nii_, 42, test::le_bytes<std::int16_t>(30000) + test::le_bytes<std::int16_t>(30000) +
                     test::le_bytes<std::int16_t>(30000));
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: dims 30000 x 30000 x 30000 exceed");
  poke(nii_, 42, test::le_bytes<std::int16_t>(-7));
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "must be positive");
  write_nifti(nii_, test::make_float_volume());
  poke(nii_, 40, test::le_bytes<std::int16_t>(4));
  poke(nii_, 48, test::le_bytes<std::int16_t>(10));  // a 4D time series
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "only 3D volumes");
}

TEST_F(NiftiErrors, UnknownDatatype) {
  poke(nii_, 70, test::le_bytes<std::int16_t>(128));  // RGB24
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: unknown or unsupported datatype 128");
}

TEST_F(NiftiErrors, BadSpacing) {
  poke(nii_, 254, test::le_bytes<std::int16_t>(0));  // no sform: qform + pixdim
  poke(nii_, 84, test::le_bytes<float>(0.0f));
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: pixdim[2] is 0");
  poke(nii_, 84, test::le_bytes<float>(std::numeric_limits<float>::quiet_NaN()));
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: pixdim[2] is nan");
  write_nifti(nii_, test::make_float_volume());
  for (int c = 0; c < 3; ++c) poke(nii_, 280 + 16 * c, test::le_bytes<float>(0.0f));  // sform column 0 = 0
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(nii_), "v.nii: spacing along axis 0 is 0");
}

TEST_F(NiftiErrors, MissingFile) {
  GWSIM_EXPECT_INVALID_INPUT(read_nifti(dir_ / "none.nii.gz"), "none.nii.gz: file does not exist");
}

// Real data: TopCoW Circle-of-Willis label map (README of ../shared/data).
TEST(NiftiRealData, TopCowLabelsAndSpacing) {
  GWSIM_REQUIRE_SHARED(path, "topcow/topcow_ct_roi_003.nii.gz");
  const ImageVolume v = read_volume(path);
  EXPECT_EQ(v.dims, (Index3{86, 69, 30}));
  EXPECT_NEAR(v.spacing_mm[0], 0.5, 0.005);
  EXPECT_NEAR(v.spacing_mm[1], 0.5, 0.005);
  EXPECT_NEAR(v.spacing_mm[2], 0.75, 1e-6);
  std::set<float> labels(v.voxels.begin(), v.voxels.end());
  EXPECT_EQ(*labels.begin(), 0.0f);
  EXPECT_EQ(*labels.rbegin(), 12.0f);
  for (float l : labels) EXPECT_EQ(l, std::round(l));
  // qform quaternion (0,0,1): RAS diag(-1,-1,1), i.e. LPS identity; qoffset (17.47, 220.47, -190.75) RAS.
  test::expect_same_grid(v, [&] {
    ImageVolume ref = v;
    ref.direction.setIdentity();
    ref.origin_mm = Eigen::Vector3d(-17.470703125, -220.470703125, -190.75);
    return ref;
  }(), 1e-6);
  EXPECT_GT(count_inside(read_mask(path)), 0u);
}

}  // namespace
}  // namespace gwsim::segmentation
