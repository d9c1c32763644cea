// mask_from_closed_mesh: exact voxel counts on a box, volume of a sphere and of a torus phantom's
// surface, inward winding, nested shells, real meshes, refusals.
#include <gwsim/core/error.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/mesh_mask.h>
#include <gwsim/geometry/queries.h>

#include <gtest/gtest.h>

#include "box_mesh.h"
#include "sphere_mesh.h"
#include "test_support.h"

#include <cmath>
#include <numbers>
#include <random>

using namespace gwsim;
using gwsim::geometry::mask_from_closed_mesh;

namespace {

using gwsim::test::box_mesh;

using gwsim::test::sphere_mesh;

TriangleMesh flipped(TriangleMesh m) {
  for (auto& f : m.faces) std::swap(f[1], f[2]);
  return m;
}

double mask_volume(const Mask& m) { return static_cast<double>(count_inside(m)) * m.voxel_volume_mm3(); }

}  // namespace

TEST(MeshMask, BoxGivesTheExactVoxelCountAndPlacement) {
  // Faces on half-voxel planes (the grid starts half a voxel inside the padded box), so every
  // centre is strictly inside or outside: 10 x 6 x 4 voxels, none more.
  const Mask m = mask_from_closed_mesh(box_mesh(10, 6, 4, {3, -2, 1}), 1.0);
  EXPECT_EQ(count_inside(m), 240u);
  EXPECT_EQ(m.dims[0], 10 + 2 * 2);
  for (std::int64_t k = 0; k < m.dims[2]; ++k)
    for (std::int64_t j = 0; j < m.dims[1]; ++j)
      for (std::int64_t i = 0; i < m.dims[0]; ++i) {
        const Eigen::Vector3d p = m.index_to_world(Eigen::Vector3d(i, j, k));
        const bool in = p.x() > 3 && p.x() < 13 && p.y() > -2 && p.y() < 4 && p.z() > 1 && p.z() < 5;
        ASSERT_EQ(m.at(i, j, k) != 0, in) << i << " " << j << " " << k;
      }
}

TEST(MeshMask, SphereVolumeAndInsideTestAgree) {
  const TriangleMesh s = sphere_mesh(5.0, 40, {0.3, -0.2, 0.1});
  const Mask m = mask_from_closed_mesh(s, 0.25);
  EXPECT_NEAR(mask_volume(m), enclosed_volume(s), 0.01 * enclosed_volume(s));
  // Voxel by voxel against the ray-parity inside test of SurfaceDistance, at random voxels.
  const geometry::SurfaceDistance sd(s);
  std::mt19937 rng(3);
  int disagree = 0;
  for (int q = 0; q < 2000; ++q) {
    const std::int64_t i = rng() % m.dims[0], j = rng() % m.dims[1], k = rng() % m.dims[2];
    const Eigen::Vector3d p = m.index_to_world(Eigen::Vector3d(i, j, k));
    if (sd.distance_mm(p) < 1e-3) continue;
    disagree += (m.at(i, j, k) != 0) != sd.inside(p);
  }
  EXPECT_EQ(disagree, 0);
}

TEST(MeshMask, WindingDoesNotMatterAndNestedShellsAlternate) {
  const TriangleMesh s = sphere_mesh(4.0, 24);
  const Mask a = mask_from_closed_mesh(s, 0.3), b = mask_from_closed_mesh(flipped(s), 0.3);
  EXPECT_EQ(a.voxels, b.voxels);
  // A hollow ball: outer sphere r = 4, inner r = 2 (inward-wound, as a cavity would be).
  TriangleMesh shell = s;
  const TriangleMesh inner = flipped(sphere_mesh(2.0, 24));
  const auto base = static_cast<std::int32_t>(shell.vertices.size());
  shell.vertices.insert(shell.vertices.end(), inner.vertices.begin(), inner.vertices.end());
  for (auto f : inner.faces) shell.faces.push_back({f[0] + base, f[1] + base, f[2] + base});
  const Mask h = mask_from_closed_mesh(shell, 0.3);
  EXPECT_NEAR(mask_volume(h), enclosed_volume(shell), 0.03 * enclosed_volume(shell));
  const Eigen::Vector3d centre = h.world_to_index(Eigen::Vector3d::Zero());
  EXPECT_EQ(h.at(std::lround(centre.x()), std::lround(centre.y()), std::lround(centre.z())), 0);
}

TEST(MeshMask, RefusesOpenMeshesAndBadArguments) {
  TriangleMesh open = box_mesh(1, 1, 1);
  open.faces.pop_back();
  EXPECT_THROW(mask_from_closed_mesh(open, 0.1), InvalidInputError);
  EXPECT_THROW(mask_from_closed_mesh(TriangleMesh{}, 0.1), InvalidInputError);
  EXPECT_THROW(mask_from_closed_mesh(box_mesh(1, 1, 1), 0.0), InvalidInputError);
  EXPECT_THROW(mask_from_closed_mesh(box_mesh(1, 1, 1), std::nan("")), InvalidInputError);
  TriangleMesh bad = box_mesh(1, 1, 1);
  bad.faces[0][1] = 99;
  EXPECT_THROW(mask_from_closed_mesh(bad, 0.1), InvalidInputError);
  geometry::MeshMaskOptions small;
  small.max_voxels = 1000;
  EXPECT_THROW(mask_from_closed_mesh(box_mesh(100, 100, 100), 0.5, small), InvalidInputError);
}

TEST(MeshMask, RealMeshesMatchTheirEnclosedVolume) {
  GWSIM_REQUIRE_SHARED(obj, "steve-arch/vessel_architecture_collision.obj");
  GWSIM_REQUIRE_SHARED(stl, "vmtk-aorta/aorta-surface.stl");
  // steve-arch is wound inward (negative signed volume), the vmtk surface too: parity ignores it.
  for (const auto& [path, spacing] : {std::pair{obj, 0.75}, std::pair{stl, 0.4}}) {
    const TriangleMesh mesh = geometry::read_mesh(path);
    const double volume = std::abs(enclosed_volume(mesh));
    const Mask m = mask_from_closed_mesh(mesh, spacing);
    EXPECT_NEAR(mask_volume(m), volume, 0.03 * volume) << path;
    RecordProperty(path.filename().string() + "_mask_over_mesh_volume", std::to_string(mask_volume(m) / volume));
  }
}
