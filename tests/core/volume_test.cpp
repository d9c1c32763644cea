#include <gwsim/core/error.h>
#include <gwsim/core/volume.h>

#include <gtest/gtest.h>

#include <Eigen/Geometry>

using namespace gwsim;

TEST(Volume, IndexToWorldHonoursSpacingOriginAndDirection) {
  Volume<float> v;
  v.dims = {4, 5, 6};
  v.spacing_mm = {0.5, 2.0, 3.0};
  v.origin_mm = {10, -20, 5};
  v.direction << -1, 0, 0, 0, -1, 0, 0, 0, 1;  // vmtk-aorta's header
  const Eigen::Vector3d p = v.index_to_world({2, 1, 1});
  EXPECT_DOUBLE_EQ(p.x(), 10 - 1.0);
  EXPECT_DOUBLE_EQ(p.y(), -20 - 2.0);
  EXPECT_DOUBLE_EQ(p.z(), 5 + 3.0);
  const Eigen::Vector3d back = v.world_to_index(p);
  EXPECT_NEAR((back - Eigen::Vector3d(2, 1, 1)).norm(), 0.0, 1e-12);
}

TEST(Volume, WorldRoundTripWithObliqueDirection) {
  Volume<float> v;
  v.dims = {3, 3, 3};
  v.spacing_mm = {0.7, 0.9, 1.3};
  v.origin_mm = {1, 2, 3};
  v.direction = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d ijk(1.25, -0.5, 7.0);
  EXPECT_NEAR((v.world_to_index(v.index_to_world(ijk)) - ijk).norm(), 0.0, 1e-12);
  const auto nearest = v.nearest_voxel(v.index_to_world({1.4, 0.6, 2.49}));
  EXPECT_EQ(nearest, (Index3{1, 1, 2}));
}

TEST(Volume, LinearIndexIsIFastest) {
  Mask m;
  m.dims = {3, 4, 5};
  m.voxels.assign(m.voxel_count(), 0);
  EXPECT_EQ(m.linear_index(1, 0, 0), 1u);
  EXPECT_EQ(m.linear_index(0, 1, 0), 3u);
  EXPECT_EQ(m.linear_index(0, 0, 1), 12u);
  m.at(2, 3, 4) = 1;
  EXPECT_EQ(m.voxels.back(), 1);
}

TEST(Volume, InsideAndDice) {
  Mask a;
  a.dims = {10, 10, 10};
  a.voxels.assign(a.voxel_count(), 0);
  Mask b = a;
  for (int k = 0; k < 10; ++k) {
    a.at(5, 5, k) = 1;
    if (k < 5) b.at(5, 5, k) = 1;
  }
  EXPECT_EQ(count_inside(a), 10u);
  EXPECT_TRUE(is_inside(a, {5.2, 4.9, 9.4}));
  EXPECT_FALSE(is_inside(a, {5, 5, 10.6}));  // beyond the grid
  EXPECT_FALSE(is_inside(a, {4, 5, 3}));
  EXPECT_NEAR(dice(a, b), 2.0 * 5 / 15, 1e-12);
  EXPECT_DOUBLE_EQ(dice(a, a), 1.0);
  Mask c;
  c.dims = {2, 2, 2};
  c.voxels.assign(8, 0);
  EXPECT_THROW(dice(a, c), InvalidInputError);
}

TEST(Volume, DiceInReferenceBoxIgnoresVoxelsFarOutsideIt) {
  Mask reference;
  reference.dims = {20, 20, 20};
  reference.voxels.assign(reference.voxel_count(), 0);
  Mask result = reference;
  for (int k = 5; k < 10; ++k) reference.at(5, 5, k) = result.at(5, 5, k) = 1;
  for (int k = 0; k < 20; ++k) result.at(15, 15, k) = 1;  // another vessel, outside the reference's box
  result.at(5, 5, 11) = 1;                                 // one voxel too many, within the margin
  EXPECT_NEAR(dice_in_reference_box(result, reference, 3), 2.0 * 5 / 11, 1e-12);
  EXPECT_LT(dice(result, reference), 0.5);
}
