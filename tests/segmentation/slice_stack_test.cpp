#include "gwsim/segmentation/image_io.h"

#include "image_io_fixtures.h"
#include "test_support.h"

#include <gwsim/core/file_util.h>

#include <nlohmann/json.hpp>

#include <algorithm>

namespace gwsim::segmentation {
namespace {

namespace fs = std::filesystem;
using test::scratch_dir;

std::vector<fs::path> pngs(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".png") out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

TEST(SliceStack, RoundTripsHounsfieldUnitsExactlyThroughTheSidecar) {
  const fs::path dir = scratch_dir() / "stack";
  const ImageVolume original = test::make_hu_volume();
  write_slice_stack(dir, original);
  EXPECT_EQ(pngs(dir).size(), 5u);
  const auto sidecar = nlohmann::json::parse(test::read_text(dir / kSliceStackSidecarName));
  EXPECT_EQ(sidecar["format"], "gwsim-slice-stack");
  EXPECT_EQ(sidecar["rescale_slope"].get<double>(), 1.0);
  EXPECT_EQ(detect_volume_format(dir), VolumeFormat::SliceStack);
  const ImageVolume back = read_volume(dir);
  test::expect_identical_grid(original, back);
  EXPECT_EQ(back.voxels, original.voxels);
}

TEST(SliceStack, NonIntegerValuesAreQuantizedAndMasksAre8Bit) {
  const fs::path dir = scratch_dir();
  const ImageVolume original = test::make_float_volume();
  write_slice_stack(dir / "f", original);
  const ImageVolume back = read_slice_stack(dir / "f");
  const auto [lo, hi] = std::minmax_element(original.voxels.begin(), original.voxels.end());
  const double slope = (*hi - *lo) / 65535.0;
  for (std::size_t n = 0; n < original.voxels.size(); ++n) EXPECT_NEAR(back.voxels[n], original.voxels[n], 0.51 * slope + 1e-4);

  const Mask mask = test::make_mask();
  write_slice_stack(dir / "m", mask);
  const Mask mback = read_mask(dir / "m");
  test::expect_identical_grid(mask, mback);
  EXPECT_EQ(mback.voxels, mask.voxels);
}

TEST(SliceStack, NaturalOrderAndOptionsWithoutSidecar) {
  const fs::path dir = scratch_dir() / "s";
  ImageVolume v = test::make_hu_volume({4, 3, 11});
  v.direction.setIdentity();
  for (std::int64_t k = 0; k < 11; ++k)
    for (std::int64_t j = 0; j < 3; ++j)
      for (std::int64_t i = 0; i < 4; ++i) v.at(i, j, k) = static_cast<float>(k);
  write_slice_stack(dir, v);
  fs::remove(dir / kSliceStackSidecarName);
  // slice_0000.png .. slice_0010.png -> slice1.png .. slice11.png: name order is 1, 10, 11, 2, ...
  for (int k = 0; k < 11; ++k) {
    char from[32];
    std::snprintf(from, sizeof(from), "slice_%04d.png", k);
    fs::rename(dir / from, dir / ("slice" + std::to_string(k + 1) + ".png"));
  }
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir), "voxel spacing unknown");
  VolumeReadOptions options;
  options.slice_stack.spacing_mm = Eigen::Vector3d(0.5, 0.5, 2.0);
  options.slice_stack.origin_mm = Eigen::Vector3d(1, 2, 3);
  options.slice_stack.rescale_intercept = -1024.0;  // the writer stored value - min (min = 0)
  const ImageVolume back = read_slice_stack(dir, options);
  EXPECT_EQ(back.spacing_mm, Eigen::Vector3d(0.5, 0.5, 2.0));
  EXPECT_EQ(back.origin_mm, Eigen::Vector3d(1, 2, 3));
  for (std::int64_t k = 0; k < 11; ++k) EXPECT_EQ(back.at(2, 1, k), static_cast<float>(k) - 1024.0f) << k;
}

TEST(SliceStack, OptionsOverrideTheSidecar) {
  const fs::path dir = scratch_dir() / "s";
  const ImageVolume original = test::make_hu_volume();
  write_slice_stack(dir, original);
  VolumeReadOptions options;
  options.slice_stack.spacing_mm = Eigen::Vector3d(2, 2, 2);
  const ImageVolume back = read_slice_stack(dir, options);
  EXPECT_EQ(back.spacing_mm, Eigen::Vector3d(2, 2, 2));
  EXPECT_EQ(back.origin_mm, original.origin_mm);  // still from the sidecar
  EXPECT_EQ(back.voxels, original.voxels);
}

class SliceStackErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = scratch_dir();
    dir_ = root_ / "a";
    write_slice_stack(dir_, test::make_hu_volume());
    files_ = pngs(dir_);
    ASSERT_EQ(files_.size(), 5u);
  }
  fs::path root_, dir_;
  std::vector<fs::path> files_;
};

TEST_F(SliceStackErrors, SliceOfAnotherSizeOrTypeIsNamed) {
  write_slice_stack(root_ / "b", test::make_hu_volume({9, 7, 5}));
  fs::copy_file(pngs(root_ / "b")[3], files_[3], fs::copy_options::overwrite_existing);
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), files_[3].filename().string() + ": slice is 9 x 7");
  write_slice_stack(root_ / "m", test::make_mask({9, 6, 5}));  // 8-bit
  fs::copy_file(pngs(root_ / "m")[3], files_[3], fs::copy_options::overwrite_existing);
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), files_[3].filename().string() + ": slice is 9 x 6 8-bit");
}

TEST_F(SliceStackErrors, TruncatedAndCorruptImages) {
  test::truncate_file(files_[2], 30);
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), files_[2].filename().string() + ": cannot decode");
  test::write_text(files_[2], "this is not a PNG");
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), files_[2].filename().string() + ": cannot decode");
}

TEST_F(SliceStackErrors, HugeDimsAreRefusedBeforeDecoding) {
  // A PNG header claiming 65535 x 65535 pixels (x 5 slices > 2^31 voxels).
  std::string s = test::read_text(files_[0]);
  s.replace(16, 8, std::string("\x00\x00\xff\xff\x00\x00\xff\xff", 8));
  test::write_text(files_[0], s);
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), files_[0].filename().string() + ": dims 65535 x 65535 x 5 exceed");
}

TEST_F(SliceStackErrors, CorruptOrInconsistentSidecar) {
  const fs::path sidecar = dir_ / kSliceStackSidecarName;
  const std::string good = test::read_text(sidecar);
  test::write_text(sidecar, "{ \"spacing_mm\": [1, 2");
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), "gwsim-stack.json: sidecar is not valid JSON");
  test::write_text(sidecar, "{ \"spacing_mm\": [1, 0, 2] }");
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), "spacing along axis 1 is 0");
  test::write_text(sidecar, "{ \"spacing_mm\": [1, \"x\", 2] }");
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), "'spacing_mm' must be an array of 3 numbers");
  test::write_text(sidecar, good);
  fs::copy_file(files_[0], dir_ / "slice_9999.png");  // a stray slice not in the sidecar's list
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(dir_), "stray or missing files");
}

TEST_F(SliceStackErrors, EmptyOrMissingFolder) {
  const fs::path empty = root_ / "empty";
  fs::create_directories(empty);
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(empty), "no .png/.tif/.tiff slices");
  GWSIM_EXPECT_INVALID_INPUT(read_slice_stack(root_ / "nope"), "nope");
}

TEST_F(SliceStackErrors, WriterRefusesValuesOutsideItsRescaleAndForeignFolders) {
  SliceStackWriteOptions o;
  o.rescale_slope = 1.0;
  o.rescale_intercept = 0.0;
  GWSIM_EXPECT_INVALID_INPUT(write_slice_stack(root_ / "neg", test::make_hu_volume(), o), "does not fit 16 bits");
  EXPECT_FALSE(fs::exists(root_ / "neg"));
  test::write_text(dir_ / "readme.txt", "mine");
  EXPECT_THROW(write_slice_stack(dir_, test::make_hu_volume()), IoError);
  EXPECT_EQ(test::read_text(dir_ / "readme.txt"), "mine");
  EXPECT_EQ(pngs(dir_).size(), 5u);
}

}  // namespace
}  // namespace gwsim::segmentation
