#include <gwsim/core/error.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/segmentation/segment.h>

#include "test_support.h"

#include <gtest/gtest.h>

#include <cmath>

namespace gs = gwsim::segmentation;
using gwsim::Index3;
using gwsim::Mask;
using Eigen::Vector3d;

namespace {

Mask empty_mask(Index3 dims) {
  Mask m;
  m.dims = dims;
  m.voxels.assign(m.voxel_count(), 0);
  return m;
}

void set_box(Mask& m, Index3 lo, Index3 hi, std::uint8_t v = 1) {
  for (auto k = lo[2]; k <= hi[2]; ++k)
    for (auto j = lo[1]; j <= hi[1]; ++j)
      for (auto i = lo[0]; i <= hi[0]; ++i) m.at(i, j, k) = v;
}

std::size_t overlap(const Mask& a, const Mask& b) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < a.voxels.size(); ++i) n += a.voxels[i] && b.voxels[i];
  return n;
}

// The phantom every test here segments: noisy CT with a bone block bigger than the vessel.
const gs::Phantom& phantom() {
  static const gs::Phantom ph = gs::make_paper_phantom(0.5);
  return ph;
}
const Mask& phantom_bone() {
  static const Mask bone = gs::bone_mask(phantom().model, phantom().ct);
  return bone;
}

}  // namespace

// ---- building blocks --------------------------------------------------------------------

TEST(SegmentBlocks, OtsuSplitsTwoAndThreeClasses) {
  gwsim::ImageVolume v;
  v.dims = {30, 10, 10};
  v.voxels.resize(v.voxel_count());
  for (std::size_t n = 0; n < v.voxels.size(); ++n) {
    const auto i = n % 30;
    v.voxels[n] = i < 20 ? 10.0f + float(n % 3) : (i < 25 ? 100.0f + float(n % 5) : 300.0f + float(n % 4));
  }
  const double t = gs::otsu_threshold(v);
  EXPECT_GT(t, 12.0);
  EXPECT_LE(t, 300.0);
  const auto t3 = gs::multi_otsu_thresholds(v, 3);
  ASSERT_EQ(t3.size(), 2u);
  EXPECT_GT(t3[0], 12.0);
  EXPECT_LE(t3[0], 100.0);
  EXPECT_GT(t3[1], 104.0);
  EXPECT_LE(t3[1], 300.0);
  // Restricted to the upper intensities, Otsu separates the two bright classes.
  const double upper = gs::otsu_threshold(v, 50.0);
  EXPECT_GT(upper, 104.0);
  EXPECT_LE(upper, 300.0);
  EXPECT_THROW(gs::multi_otsu_thresholds(v, 5), gwsim::InvalidInputError);
}

TEST(SegmentBlocks, ConnectivityMatters) {
  Mask m = empty_mask({10, 10, 10});
  set_box(m, {1, 1, 1}, {3, 3, 3});
  set_box(m, {4, 4, 4}, {5, 5, 5});  // touches the first only at a corner
  set_box(m, {8, 8, 8}, {8, 8, 8});
  EXPECT_EQ(gs::connected_components(m, 6).count(), 3u);
  const auto c26 = gs::connected_components(m, 26);
  EXPECT_EQ(c26.count(), 2u);
  EXPECT_EQ(c26.sizes[1], 27u + 8u);
  EXPECT_EQ(gwsim::count_inside(gs::largest_component(m, 6)), 27u);
  EXPECT_EQ(gwsim::count_inside(gs::remove_small_components(m, 2, 6)), 35u);
  EXPECT_EQ(gwsim::count_inside(gs::region_grow(m, {5, 5, 5}, 26)), 35u);
  EXPECT_EQ(gwsim::count_inside(gs::region_grow(m, {5, 5, 5}, 6)), 8u);
  EXPECT_EQ(gwsim::count_inside(gs::region_grow(m, {0, 0, 0}, 6)), 0u);
  EXPECT_THROW(gs::region_grow(m, {10, 0, 0}, 6), gwsim::InvalidInputError);
  EXPECT_THROW(gs::connected_components(m, 8), gwsim::InvalidInputError);
}

TEST(SegmentBlocks, FillHolesFillsCavitiesOnly) {
  Mask m = empty_mask({12, 12, 12});
  set_box(m, {2, 2, 2}, {9, 9, 9});
  set_box(m, {4, 4, 4}, {6, 6, 6}, 0);  // closed cavity
  set_box(m, {3, 3, 0}, {3, 3, 11}, 0);  // a tunnel through: open to the border, kept
  const Mask f = gs::fill_holes(m);
  EXPECT_EQ(f.at(5, 5, 5), 1);
  EXPECT_EQ(f.at(3, 3, 5), 0);
  EXPECT_EQ(gwsim::count_inside(f), gwsim::count_inside(m) + 27u);
  // Slice-wise, the tunnel is a hole in each z slice.
  const Mask s = gs::fill_holes_slicewise(m, 2);
  EXPECT_EQ(s.at(3, 3, 5), 1);
  EXPECT_EQ(s.at(5, 5, 5), 1);
  // A long snake-shaped cavity that the raster sweeps cannot reach in one pass.
  Mask snake = empty_mask({9, 9, 9});
  set_box(snake, {0, 0, 0}, {8, 8, 8});
  set_box(snake, {1, 1, 4}, {7, 1, 4}, 0);
  set_box(snake, {7, 1, 4}, {7, 7, 4}, 0);
  set_box(snake, {1, 7, 4}, {7, 7, 4}, 0);
  set_box(snake, {1, 7, 4}, {1, 7, 4}, 0);
  snake.at(1, 7, 5) = 0;
  snake.at(1, 7, 6) = 0;
  snake.at(1, 7, 7) = 0;
  snake.at(1, 7, 8) = 0;  // reaches the border: the whole snake is outside
  EXPECT_EQ(gs::fill_holes(snake).voxels, snake.voxels);
  snake.at(1, 7, 8) = 1;  // sealed: the whole snake is a cavity
  EXPECT_EQ(gwsim::count_inside(gs::fill_holes(snake)), 729u);
}

TEST(SegmentBlocks, MorphologyIsABoxFilter) {
  Mask m = empty_mask({9, 9, 9});
  m.at(4, 4, 4) = 1;
  const Mask d = gs::dilate(m, 1);
  EXPECT_EQ(gwsim::count_inside(d), 27u);
  EXPECT_EQ(gwsim::count_inside(gs::dilate(m, 2)), 125u);
  EXPECT_EQ(gs::erode(d, 1).voxels, m.voxels);
  EXPECT_EQ(gwsim::count_inside(gs::opening(m, 1)), 0u);  // a lone voxel is noise
  EXPECT_EQ(gs::opening(d, 1).voxels, d.voxels);
  // Closing bridges a one-voxel gap; the border does not erode a region cut by it.
  Mask g = empty_mask({9, 5, 5});
  set_box(g, {0, 1, 1}, {3, 3, 3});
  set_box(g, {5, 1, 1}, {8, 3, 3});
  const Mask c = gs::closing(g, 1);
  EXPECT_EQ(c.at(4, 2, 2), 1);
  EXPECT_EQ(c.at(0, 2, 2), 1);
  EXPECT_EQ(gs::erode(g, 1).at(0, 2, 2), 1);
  EXPECT_THROW(gs::erode(g, -1), gwsim::InvalidInputError);
}

TEST(SegmentBlocks, MaskFromLabels) {
  gwsim::ImageVolume v;
  v.dims = {4, 1, 1};
  v.voxels = {0.0f, 2.0f, -1.5f, 3.0f};
  EXPECT_EQ(gs::mask_from_labels(v).voxels, (std::vector<std::uint8_t>{0, 1, 1, 1}));
  gs::LabelMaskOptions o;
  o.rule = gs::LabelMaskOptions::Rule::Labels;
  o.labels = {2, 3};
  EXPECT_EQ(gs::mask_from_labels(v, o).voxels, (std::vector<std::uint8_t>{0, 1, 0, 1}));
  o.rule = gs::LabelMaskOptions::Rule::NegativeInside;
  EXPECT_EQ(gs::mask_from_labels(v, o).voxels, (std::vector<std::uint8_t>{0, 0, 1, 0}));
  o.rule = gs::LabelMaskOptions::Rule::Labels;
  o.labels.clear();
  EXPECT_THROW(gs::mask_from_labels(v, o), gwsim::InvalidInputError);
}

// ---- the lumen on the generated phantom --------------------------------------------------

TEST(SegmentLumen, SeededRecoversPhantomAndRejectsBone) {
  const auto& ph = phantom();
  ASSERT_GT(gwsim::count_inside(phantom_bone()), gwsim::count_inside(ph.truth));  // a real distractor
  gs::SegmentationOptions o;
  o.seed_mm = ph.model.branches[0].axis_mm[10];
  const auto r = gs::segment_lumen(ph.ct, o);
  EXPECT_GE(gwsim::dice(r.mask, ph.truth), 0.95);
  EXPECT_EQ(overlap(r.mask, phantom_bone()), 0u);
  ASSERT_TRUE(r.seed_voxel.has_value());
  // The reported window brackets the wall's 50% level and excludes the bone.
  EXPECT_NEAR(r.window_low, 0.5 * (350.0 + 40.0), 30.0);
  EXPECT_LT(r.window_high, 800.0);
  EXPECT_EQ(r.voxels, gwsim::count_inside(r.mask));
  EXPECT_NEAR(r.volume_mm3, r.voxels * ph.ct.voxel_volume_mm3(), 1e-9);
}

TEST(SegmentLumen, SeedFreeFindsTheTubeNotTheBone) {
  const auto& ph = phantom();
  const auto r = gs::segment_lumen(ph.ct);
  EXPECT_GE(gwsim::dice(r.mask, ph.truth), 0.95);
  EXPECT_EQ(overlap(r.mask, phantom_bone()), 0u);
  EXPECT_EQ(r.window_method, "multi-otsu");
  EXPECT_GE(r.components_in_window, 2u);  // the bone was a candidate
  // With a window that holds the bone too, the most tubular component still wins.
  gs::SegmentationOptions o;
  o.window_low = 180.0;
  const auto g = gs::segment_lumen(ph.ct, o);
  EXPECT_EQ(g.window_method, "given");
  EXPECT_EQ(overlap(g.mask, phantom_bone()), 0u);
  EXPECT_GE(gwsim::dice(g.mask, ph.truth), 0.93);
  // The window alone picks the bone up.
  EXPECT_EQ(overlap(gs::threshold(ph.ct, 180.0, 1e9), phantom_bone()), gwsim::count_inside(phantom_bone()));
}

TEST(SegmentLumen, RejectsBadSeedsAndOptions) {
  const auto& ph = phantom();
  gs::SegmentationOptions o;
  o.seed_mm = Vector3d(-1000, 0, 0);
  try {
    gs::segment_lumen(ph.ct, o);
    FAIL() << "seed outside the grid accepted";
  } catch (const gwsim::InvalidInputError& e) {
    EXPECT_EQ(e.source(), "seed");
  }
  o.seed_mm = ph.ct.index_to_world(Vector3d(1, 1, 1));  // soft tissue, outside the window
  try {
    gs::segment_lumen(ph.ct, o);
    FAIL() << "seed outside the window accepted";
  } catch (const gwsim::InvalidInputError& e) {
    EXPECT_EQ(e.source(), "seed");
  }
  gs::SegmentationOptions bad;
  bad.connectivity = 18;
  EXPECT_THROW(gs::segment_lumen(ph.ct, bad), gwsim::InvalidInputError);
  bad = {};
  bad.window_low = 500;
  bad.window_high = 100;
  EXPECT_THROW(gs::segment_lumen(ph.ct, bad), gwsim::InvalidInputError);
  // An empty window is an empty mask, not an error.
  bad.window_low = 5000;
  bad.window_high = 6000;
  EXPECT_EQ(gs::segment_lumen(ph.ct, bad).voxels, 0u);
}

// ---- real data ----------------------------------------------------------------------------

// The vmtk reference level set covers only part of the vessel tree (the demo's region of
// interest, about 40 x 95 x 15 voxels), while the bright vessels run through the whole image:
// Dice is measured inside the reference's bounding box.
TEST(SegmentLumen, VmtkAortaMatchesReferenceLevelSet) {
  GWSIM_REQUIRE_SHARED(image_path, "vmtk-aorta/aorta.mha");
  GWSIM_REQUIRE_SHARED(levelset_path, "vmtk-aorta/aorta-final-levelset.mha");
  const gwsim::ImageVolume image = gs::read_volume(image_path);
  gs::LabelMaskOptions lo;
  lo.rule = gs::LabelMaskOptions::Rule::NegativeInside;
  const Mask reference = gs::mask_from_labels(gs::read_volume(levelset_path), lo);
  ASSERT_EQ(reference.dims, image.dims);
  ASSERT_EQ(gwsim::count_inside(reference), 11590u);

  const auto free = gs::segment_lumen(image);
  const double dice_free = gwsim::dice_in_reference_box(free.mask, reference, 0);
  EXPECT_GE(dice_free, 0.90) << "window [" << free.window_low << ", " << free.window_high << "]";

  // A seed on the aorta: voxel (71, 170, 12) of the reference, given in the surface's RAS
  // frame (x = 156.445 + 0.878906 i, y = 24.6094 + 0.878906 j, z = 1.50009 k) and flipped to LPS.
  gs::SegmentationOptions o;
  o.seed_mm = gwsim::lps_ras_flip(Vector3d(156.445 + 0.878906 * 71, 24.6094 + 0.878906 * 170, 1.50009 * 12));
  ASSERT_TRUE(reference.at(71, 170, 12));
  const auto seeded = gs::segment_lumen(image, o);
  const double dice_seeded = gwsim::dice_in_reference_box(seeded.mask, reference, 0);
  EXPECT_GE(dice_seeded, 0.90);
  ASSERT_TRUE(seeded.seed_voxel.has_value());
  RecordProperty("dice_seed_free", std::to_string(dice_free));
  RecordProperty("dice_seeded", std::to_string(dice_seeded));
  std::cout << "vmtk Dice in the reference ROI: seed-free " << dice_free << " (window [" << free.window_low << ", "
            << free.window_high << "], " << free.window_method << "), seeded " << dice_seeded << "\n";
}
