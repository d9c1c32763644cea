#include <gwsim/core/error.h>
#include <gwsim/segmentation/phantom.h>

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

namespace gs = gwsim::segmentation;
using Eigen::Vector3d;

namespace {
constexpr double kPi = 3.14159265358979323846;

struct Stats {
  double mean = 0, sd = 0;
  std::size_t n = 0;
};
template <class Pred>
Stats stats_where(const gwsim::ImageVolume& v, Pred&& pred) {
  double s = 0, s2 = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < v.voxels.size(); ++i)
    if (pred(i)) {
      s += v.voxels[i];
      s2 += double(v.voxels[i]) * v.voxels[i];
      ++n;
    }
  Stats st;
  st.n = n;
  if (n) {
    st.mean = s / n;
    st.sd = std::sqrt(std::max(0.0, s2 / n - st.mean * st.mean));
  }
  return st;
}
}  // namespace

TEST(Phantom, StraightTubeSignedDistanceKnownAnswers) {
  const auto m = gs::straight_tube(40.0, 3.0, Vector3d(1, 2, 3));
  EXPECT_NEAR(m.signed_distance(Vector3d(1, 2, 23)), -3.0, 1e-12);     // on the axis
  EXPECT_NEAR(m.signed_distance(Vector3d(1 + 5, 2, 13)), 2.0, 1e-12);  // 5 mm from the axis
  EXPECT_NEAR(m.signed_distance(Vector3d(1, 2 - 3, 30)), 0.0, 1e-12);  // on the wall
  EXPECT_NEAR(m.signed_distance(Vector3d(1, 2, 3 + 40 + 4)), 1.0, 1e-12);  // beyond the rounded end
  EXPECT_TRUE(m.inside(Vector3d(2, 3, 10)));
  EXPECT_FALSE(m.inside(Vector3d(5, 2, 10)));
  Vector3d lo, hi;
  m.bounds(lo, hi);
  EXPECT_TRUE(lo.isApprox(Vector3d(-2, -1, 0)));
  EXPECT_TRUE(hi.isApprox(Vector3d(4, 5, 46)));
}

TEST(Phantom, TorusSignedDistanceKnownAnswers) {
  const double R = 20.0, r = 2.5;
  const auto m = gs::torus_tube(R, r, kPi, 256);
  for (double theta : {0.3, 1.0, 2.5}) {
    const Vector3d axis(R * std::cos(theta), R * std::sin(theta), 0);
    const Vector3d radial = axis.normalized();
    EXPECT_NEAR(m.signed_distance(axis), -r, 1e-3);
    EXPECT_NEAR(m.signed_distance(axis + radial * 1.0 + Vector3d(0, 0, 1.0)), std::sqrt(2.0) - r, 1e-3);
    EXPECT_NEAR(m.signed_distance(axis - radial * 6.0), 6.0 - r, 1e-3);  // towards the bend centre
  }
  EXPECT_NEAR(m.signed_distance(Vector3d::Zero()), R - r, 1e-3);  // the bend centre
  const auto cl = m.centerline();
  EXPECT_EQ(cl.end_nodes().size(), 2u);
  EXPECT_NEAR(cl.total_length_mm(), R * kPi, 0.01);
}

TEST(Phantom, YBifurcationCenterlineTopology) {
  const auto m = gs::y_bifurcation(30.0, 25.0, 0.5, 4.0, 2.5, 32);
  const auto cl = m.centerline();
  EXPECT_EQ(cl.branches.size(), 3u);
  EXPECT_EQ(cl.nodes.size(), 3u * 32u - 2u);  // daughters start at the trunk's end node
  ASSERT_EQ(cl.bifurcation_nodes().size(), 1u);
  EXPECT_EQ(cl.end_nodes().size(), 3u);
  const int fork = cl.bifurcation_nodes()[0];
  EXPECT_TRUE(cl.nodes[fork].position_mm.isApprox(Vector3d(0, 0, 30)));
  EXPECT_EQ(cl.node_degrees()[fork], 3);
  EXPECT_NEAR(cl.total_length_mm(), 30 + 2 * 25, 1e-9);
  // A daughter's axis point is inside, with its radius.
  const Vector3d d = Vector3d(0, 0, 30) + 10.0 * Vector3d(std::sin(0.5), 0, std::cos(0.5));
  EXPECT_NEAR(m.signed_distance(d), -2.5, 1e-9);
}

TEST(Phantom, PaperPhantomShape) {
  const auto m = gs::paper_phantom();
  const auto cl = m.centerline();
  EXPECT_EQ(cl.bifurcation_nodes().size(), 1u);
  EXPECT_EQ(cl.end_nodes().size(), 3u);
  Vector3d lo, hi;
  m.bounds(lo, hi);
  const Vector3d ext = hi - lo;
  EXPECT_NEAR(ext.x(), 120.0, 10.0);
  EXPECT_NEAR(ext.y(), 60.0, 10.0);
  EXPECT_NEAR(ext.z(), 40.0, 10.0);
  // A 50% stenosis: the narrowest trunk radius is half the widest.
  const auto& trunk = m.branches[0].radius_mm;
  const double rmin = *std::min_element(trunk.begin(), trunk.end());
  const double rmax = *std::max_element(trunk.begin(), trunk.end());
  EXPECT_NEAR(rmin / rmax, 0.5, 0.02);
  // Main branch wider than the side branch.
  EXPECT_GT(m.branches[1].radius_mm[0], m.branches[2].radius_mm[0] + 1.0);
}

TEST(Phantom, RasterizedVolumeMatchesAnalytic) {
  const double r = 3.0, L = 40.0;
  const auto m = gs::straight_tube(L, r);
  const auto grid = gs::grid_for(m, 0.27);
  const auto mask = gs::rasterize(m, grid);
  const double vol = gwsim::count_inside(mask) * grid.voxel_volume_mm3();
  const double capsule = kPi * r * r * L + 4.0 / 3.0 * kPi * r * r * r;  // swept spheres: rounded ends
  EXPECT_NEAR(vol / capsule, 1.0, 0.02);

  const auto t = gs::torus_tube(15.0, 2.0, kPi / 2, 128);
  const auto tg = gs::grid_for(t, 0.3);
  const double tvol = gwsim::count_inside(gs::rasterize(t, tg)) * tg.voxel_volume_mm3();
  const double tor = kPi * 4.0 * 15.0 * kPi / 2 + 4.0 / 3.0 * kPi * 8.0;  // Pappus + two caps
  EXPECT_NEAR(tvol / tor, 1.0, 0.03);
}

TEST(Phantom, SignedDistanceVolumeAgreesWithPointQueries) {
  const auto m = gs::paper_phantom();
  const auto grid = gs::grid_for(m, 1.5);
  const double band = 3.0;
  const auto sdf = gs::signed_distance_volume(m, grid, band);
  const auto mask = gs::rasterize(m, grid);
  std::size_t checked = 0;
  for (std::size_t n = 0; n < sdf.voxels.size(); n += 37) {
    const std::int64_t i = n % grid.dims[0], j = (n / grid.dims[0]) % grid.dims[1], k = n / (grid.dims[0] * grid.dims[1]);
    const double exact = m.signed_distance(grid.index_to_world(Vector3d(i, j, k)));
    EXPECT_NEAR(sdf.voxels[n], std::min(exact, band), 1e-4);
    EXPECT_EQ(mask.voxels[n] != 0, exact < 0.0);
    ++checked;
  }
  EXPECT_GT(checked, 1000u);
}

TEST(Phantom, GridWithDimsHasExactDims) {
  const auto m = gs::paper_phantom();
  const auto g = gs::grid_with_dims(m, {64, 48, 20});
  EXPECT_EQ(g.dims, (gwsim::Index3{64, 48, 20}));
  Vector3d lo, hi;
  m.bounds(lo, hi);
  EXPECT_TRUE(g.index_to_world(Vector3d(63, 47, 19)).isApprox(hi + Vector3d::Constant(4.0), 1e-9));
  EXPECT_THROW(gs::grid_with_dims(m, {1, 10, 10}), gwsim::InvalidInputError);
  EXPECT_THROW(gs::grid_for(m, 0.0), gwsim::InvalidInputError);
  EXPECT_THROW(gs::grid_for(m, 1e-4), gwsim::InvalidInputError);  // refuses a huge grid
}

TEST(Phantom, CtValueStatistics) {
  gs::CtPhantomOptions opt;
  const auto ph = gs::make_paper_phantom(0.6, opt);
  ASSERT_EQ(ph.ct.dims, ph.truth.dims);
  const auto sdf = gs::signed_distance_volume(ph.model, ph.ct, 5.0);
  const auto bone = gs::bone_mask(ph.model, ph.ct, opt);
  const auto deep = stats_where(ph.ct, [&](std::size_t i) { return sdf.voxels[i] < -1.5; });
  const auto far = stats_where(ph.ct, [&](std::size_t i) { return sdf.voxels[i] > 3.0 && !bone.voxels[i]; });
  const auto bn = stats_where(ph.ct, [&](std::size_t i) { return bone.voxels[i] != 0; });
  ASSERT_GT(deep.n, 1000u);
  ASSERT_GT(bn.n, 1000u);
  EXPECT_NEAR(deep.mean, opt.lumen_hu, 2.0);
  EXPECT_NEAR(deep.sd, opt.noise_sigma_hu, 1.5);
  EXPECT_NEAR(far.mean, opt.tissue_hu, 1.0);
  EXPECT_NEAR(far.sd, opt.noise_sigma_hu, 1.0);
  EXPECT_NEAR(bn.mean, opt.bone_hu, 2.0);
  // On the wall the blur gives the midpoint.
  const auto wall = stats_where(ph.ct, [&](std::size_t i) { return std::abs(sdf.voxels[i]) < 0.05; });
  EXPECT_NEAR(wall.mean, 0.5 * (opt.lumen_hu + opt.tissue_hu), 15.0);
  // The bone keeps its clearance from the lumen.
  for (std::size_t i = 0; i < bone.voxels.size(); ++i) {
    if (bone.voxels[i]) {
      ASSERT_GE(sdf.voxels[i], opt.bone_clearance_mm - 1e-6);
    }
  }
  // Deterministic noise; the seed matters.
  const auto again = gs::synthesize_ct(ph.model, ph.ct, opt);
  EXPECT_EQ(again.voxels, ph.ct.voxels);
  opt.noise_seed = 7;
  const auto other = gs::synthesize_ct(ph.model, ph.ct, opt);
  EXPECT_NE(other.voxels, ph.ct.voxels);
}

TEST(Phantom, NoiseFreeWithoutBone) {
  gs::CtPhantomOptions opt;
  opt.noise_sigma_hu = 0;
  opt.add_bone = false;
  opt.wall_blur_mm = 0;
  const auto m = gs::straight_tube(20, 3);
  const auto g = gs::grid_for(m, 0.5);
  const auto ct = gs::synthesize_ct(m, g, opt);
  const auto truth = gs::rasterize(m, g);
  for (std::size_t i = 0; i < ct.voxels.size(); ++i)
    ASSERT_EQ(ct.voxels[i], truth.voxels[i] ? float(opt.lumen_hu) : float(opt.tissue_hu));
}

TEST(Phantom, RejectsInvalidModels) {
  EXPECT_THROW(gs::straight_tube(-1, 2), gwsim::InvalidInputError);
  EXPECT_THROW(gs::straight_tube(10, 2, Vector3d::Zero(), 1), gwsim::InvalidInputError);
  gs::TubeModel bad;
  bad.branches.push_back({{Vector3d::Zero(), Vector3d(0, 0, 1)}, {1.0}, "short"});
  EXPECT_THROW(bad.centerline(), gwsim::InvalidInputError);
  const auto g = gs::grid_for(gs::straight_tube(10, 2), 1.0);
  EXPECT_THROW(gs::rasterize(bad, g), gwsim::InvalidInputError);
}
