#include "gwsim/segmentation/image_io.h"

#include "image_io_fixtures.h"
#include "test_support.h"

#include <gwsim/core/file_util.h>

#include <algorithm>
#include <random>

namespace gwsim::segmentation {
namespace {

namespace fs = std::filesystem;
using test::scratch_dir;

// Geometry goes through 16-character DICOM decimal strings.
constexpr double kDsTolerance = 1e-9;

std::vector<fs::path> dicom_files(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".dcm") out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

/// Sets a US element of group 0028 (Rows 0010, Columns 0011) in an explicit-VR little-endian file.
void set_us_0028(const fs::path& p, std::uint16_t element, std::uint16_t value) {
  const std::string tag = std::string("\x28\x00", 2) + test::le_bytes(element) + "US" + std::string("\x02\x00", 2);
  std::string s = test::read_text(p);
  const auto at = s.find(tag);
  ASSERT_NE(at, std::string::npos) << p;
  s.replace(at + tag.size(), 2, test::le_bytes(value));
  test::write_text(p, s);
}

TEST(Dicom, RoundTripsHounsfieldUnitsWithShuffledFileNamesAndRotation) {
  const fs::path dir = scratch_dir() / "series";
  const ImageVolume original = test::make_hu_volume();
  write_dicom_series(dir, original);
  auto files = dicom_files(dir);
  ASSERT_EQ(files.size(), 5u);
  // Rename so that name order is unrelated to slice order (and lose the .dcm extension).
  std::mt19937 rng(7);
  std::shuffle(files.begin(), files.end(), rng);
  const char* names[] = {"slice10", "slice2", "a.dcm", "Z_1", "img_0"};
  for (std::size_t n = 0; n < files.size(); ++n) fs::rename(files[n], dir / names[n]);

  EXPECT_EQ(detect_volume_format(dir), VolumeFormat::DicomSeries);
  const ImageVolume back = read_volume(dir);
  test::expect_same_grid(original, back, kDsTolerance);
  EXPECT_EQ(back.voxels, original.voxels);
}

TEST(Dicom, QuantizesNonIntegerValuesWithinHalfASlope) {
  const fs::path dir = scratch_dir() / "series";
  const ImageVolume original = test::make_float_volume();
  write_dicom_series(dir, original);
  const ImageVolume back = read_dicom_series(dir);
  test::expect_same_grid(original, back, kDsTolerance);
  const auto [lo, hi] = std::minmax_element(original.voxels.begin(), original.voxels.end());
  const double slope = (*hi - *lo) / 65534.0;
  for (std::size_t n = 0; n < original.voxels.size(); ++n)
    EXPECT_NEAR(back.voxels[n], original.voxels[n], 0.51 * slope + 1e-4) << n;
}

TEST(Dicom, WritesMasksAndExplicitRescale) {
  const fs::path dir = scratch_dir();
  const Mask mask = test::make_mask();
  write_dicom_series(dir / "mask", mask);
  const Mask back = read_mask(dir / "mask");
  test::expect_same_grid(mask, back, kDsTolerance);
  EXPECT_EQ(back.voxels, mask.voxels);

  DicomWriteOptions ct;
  ct.rescale_slope = 1.0;
  ct.rescale_intercept = -1024.0;
  ImageVolume hu = test::make_hu_volume();
  write_dicom_series(dir / "ct", hu, ct);
  EXPECT_EQ(read_dicom_series(dir / "ct").voxels, hu.voxels);
  hu.voxels[3] = 40000.0f;  // (40000 + 1024) does not fit int16
  GWSIM_EXPECT_INVALID_INPUT(write_dicom_series(dir / "ct2", hu, ct), "does not fit int16");
  EXPECT_FALSE(fs::exists(dir / "ct2"));
}

// DICOM orders slices along the normal row x column: a left-handed volume comes back with k
// reversed, the same image in the world.
TEST(Dicom, LeftHandedVolumeReadsBackAsTheSameWorldImage) {
  const fs::path dir = scratch_dir() / "lh";
  ImageVolume original = test::make_hu_volume();
  original.direction.col(2) *= -1.0;
  write_dicom_series(dir, original);
  const ImageVolume back = read_dicom_series(dir);
  ASSERT_EQ(back.dims, original.dims);
  const std::int64_t nz = original.dims[2];
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < original.dims[1]; ++j)
      for (std::int64_t i = 0; i < original.dims[0]; ++i) {
        const Eigen::Vector3d a = original.index_to_world(Eigen::Vector3d(i, j, k));
        const Eigen::Vector3d b = back.index_to_world(Eigen::Vector3d(i, j, nz - 1 - k));
        ASSERT_LT((a - b).norm(), 1e-6);
        ASSERT_EQ(back.at(i, j, nz - 1 - k), original.at(i, j, k));
      }
}

class DicomErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = scratch_dir();
    dir_ = root_ / "a";
    write_dicom_series(dir_, test::make_hu_volume());
    files_ = dicom_files(dir_);
    ASSERT_EQ(files_.size(), 5u);
  }
  fs::path root_, dir_;
  std::vector<fs::path> files_;
};

TEST_F(DicomErrors, MixedSeries) {
  write_dicom_series(root_ / "b", test::make_hu_volume());
  fs::copy_file(dicom_files(root_ / "b")[2], dir_ / "stray.dcm");
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(dir_), "folder mixes DICOM series");
}

TEST_F(DicomErrors, InconsistentSliceSize) {
  set_us_0028(files_[3], 0x0010, 7);  // Rows
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(dir_), files_[3].filename().string() + ": slice is 9 x 7");
}

TEST_F(DicomErrors, DuplicateAndMissingSlices) {
  fs::copy_file(files_[1], dir_ / "copy.dcm");
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(dir_), "at the same position");
  fs::remove(dir_ / "copy.dcm");
  fs::remove(files_[2]);
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(dir_), "uneven slice spacing");
}

TEST_F(DicomErrors, TruncatedSlice) {
  test::truncate_file(files_[4], 50);
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(dir_), files_[4].filename().string());
}

// The system GDCM aborts on some truncated headers: every cut must be refused before it sees them.
TEST_F(DicomErrors, EveryTruncationIsRefusedCleanly) {
  const std::string whole = test::read_text(files_[0]);
  const fs::path one = root_ / "one";
  fs::create_directories(one);
  for (std::size_t keep = 0; keep < whole.size(); keep += 7) {
    test::write_text(one / "cut.dcm", whole.substr(0, keep));
    EXPECT_THROW(read_dicom_series(one), InvalidInputError) << "kept " << keep << " bytes";
  }
  test::write_text(one / "cut.dcm", whole);
  EXPECT_EQ(read_dicom_series(one).dims, (Index3{9, 6, 1}));
}

TEST_F(DicomErrors, CorruptHeader) {
  std::string s = test::read_text(files_[0]);
  for (std::size_t n = 140; n < 400 && n < s.size(); ++n) s[n] = static_cast<char>(0xA5 ^ n);
  test::write_text(files_[0], s);
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(dir_), files_[0].filename().string());
}

TEST_F(DicomErrors, HugeDimsAreRefusedBeforeAllocating) {
  for (const auto& f : files_) {
    set_us_0028(f, 0x0010, 65535);
    set_us_0028(f, 0x0011, 65535);
  }
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(dir_), "exceed the limit");
}

TEST_F(DicomErrors, NotADicomFolder) {
  const fs::path empty = root_ / "empty";
  fs::create_directories(empty);
  test::write_text(empty / "notes.txt", "hello");
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(empty), "no DICOM files");
  GWSIM_EXPECT_INVALID_INPUT(read_volume(empty), "neither DICOM files nor PNG/TIFF");
  GWSIM_EXPECT_INVALID_INPUT(read_dicom_series(root_ / "absent"), "absent");
}

TEST_F(DicomErrors, WriterReplacesOnlyItsOwnFolders) {
  write_dicom_series(dir_, test::make_float_volume());  // replaces its own earlier output
  EXPECT_EQ(dicom_files(dir_).size(), 4u);
  test::write_text(dir_ / "notes.txt", "keep me");
  EXPECT_THROW(write_dicom_series(dir_, test::make_hu_volume()), IoError);
  EXPECT_EQ(test::read_text(dir_ / "notes.txt"), "keep me");
  EXPECT_EQ(dicom_files(dir_).size(), 4u);
}

}  // namespace
}  // namespace gwsim::segmentation
