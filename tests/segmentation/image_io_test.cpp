#include "gwsim/segmentation/image_io.h"

#include "image_io_fixtures.h"
#include "test_support.h"

namespace gwsim::segmentation {
namespace {

namespace fs = std::filesystem;
using test::scratch_dir;

TEST(ImageIo, DetectsFormatsByExtensionAndFolderContents) {
  const fs::path dir = scratch_dir();
  const ImageVolume v = test::make_hu_volume();
  write_volume(dir / "a.MHA", v);
  write_volume(dir / "b.nhdr", v);
  write_volume(dir / "c.nii.gz", v);
  write_volume(dir / "dicom", v, {VolumeFormat::DicomSeries});
  write_volume(dir / "stack", v, {VolumeFormat::SliceStack});
  EXPECT_EQ(detect_volume_format(dir / "a.MHA"), VolumeFormat::MetaImage);
  EXPECT_EQ(detect_volume_format(dir / "b.nhdr"), VolumeFormat::Nrrd);
  EXPECT_EQ(detect_volume_format(dir / "c.nii.gz"), VolumeFormat::Nifti);
  EXPECT_EQ(detect_volume_format(dir / "dicom"), VolumeFormat::DicomSeries);
  EXPECT_EQ(detect_volume_format(dir / "stack"), VolumeFormat::SliceStack);
  // Every format gives back the same integer volume (geometry to each format's precision).
  for (const char* name : {"a.MHA", "b.nhdr", "c.nii.gz", "dicom", "stack"}) {
    const ImageVolume back = read_volume(dir / name);
    test::expect_same_grid(v, back, 2e-5);
    EXPECT_EQ(back.voxels, v.voxels) << name;
  }
  EXPECT_EQ(to_string(VolumeFormat::DicomSeries), "dicom");
}

TEST(ImageIo, RejectsUnknownPathsAndExtensions) {
  const fs::path dir = scratch_dir();
  GWSIM_EXPECT_INVALID_INPUT(detect_volume_format(dir / "missing.mha"), "missing.mha: does not exist");
  test::write_text(dir / "x.vtk", "# vtk");
  GWSIM_EXPECT_INVALID_INPUT(read_volume(dir / "x.vtk"), "x.vtk: unknown volume format");
  GWSIM_EXPECT_INVALID_INPUT(write_volume(dir / "y.png", test::make_hu_volume()), "y.png: cannot tell the format");
  EXPECT_FALSE(fs::exists(dir / "y.png"));
}

TEST(ImageIo, MasksRoundTripThroughEveryWriter) {
  const fs::path dir = scratch_dir();
  const Mask m = test::make_mask();
  const VolumeWriteOptions raw{VolumeFormat::Auto, false};
  write_volume(dir / "m.mhd", m, raw);
  write_volume(dir / "m.nrrd", m, raw);
  write_volume(dir / "m.nii", m);
  write_volume(dir / "md", m, {VolumeFormat::DicomSeries});
  write_volume(dir / "ms", m, {VolumeFormat::SliceStack});
  for (const char* name : {"m.mhd", "m.nrrd", "m.nii", "md", "ms"}) {
    const Mask back = read_mask(dir / name);
    test::expect_same_grid(m, back, 2e-5);
    EXPECT_EQ(back.voxels, m.voxels) << name;
  }
}

// A failed write leaves an existing file untouched (atomic write).
TEST(ImageIo, FailedWriteLeavesTheOldFile) {
  const fs::path p = scratch_dir() / "v.mha";
  const ImageVolume v = test::make_hu_volume();
  write_metaimage(p, v);
  const std::string before = test::read_text(p);
  ImageVolume bad = v;
  bad.spacing_mm[1] = std::numeric_limits<double>::quiet_NaN();
  GWSIM_EXPECT_INVALID_INPUT(write_metaimage(p, bad), "v.mha: spacing along axis 1 is nan");
  EXPECT_EQ(test::read_text(p), before);
}

}  // namespace
}  // namespace gwsim::segmentation
