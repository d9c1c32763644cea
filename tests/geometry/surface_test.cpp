// surface_from_mask on analytic tubes (known wall) and on the vmtk aorta level set.

#include <gwsim/core/error.h>
#include <gwsim/core/mesh.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/queries.h>
#include <gwsim/geometry/surface.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/phantom.h>

#include <gtest/gtest.h>

#include "test_support.h"

#include <Eigen/Geometry>

#include <cmath>
#include <iostream>

namespace gwsim::geometry {
namespace {

using segmentation::TubeModel;

struct WallError {
  double mean_mm = 0;
  double max_mm = 0;
  double signed_mean_mm = 0;  // < 0: the surface lies inside the analytic wall
};

// |signed distance| of the vertices to the analytic wall; `to_model` maps a world point into
// the model's frame.
template <class Map>
WallError wall_error(const TriangleMesh& mesh, const TubeModel& model, Map to_model) {
  WallError e;
  for (const auto& v : mesh.vertices) {
    const double sd = model.signed_distance(to_model(v));
    const double d = std::abs(sd);
    e.signed_mean_mm += sd;
    e.mean_mm += d;
    e.max_mm = std::max(e.max_mm, d);
  }
  e.mean_mm /= double(mesh.vertices.size());
  e.signed_mean_mm /= double(mesh.vertices.size());
  return e;
}
WallError wall_error(const TriangleMesh& mesh, const TubeModel& model) {
  return wall_error(mesh, model, [](const Eigen::Vector3d& p) { return p; });
}

void expect_closed_outward(const TriangleMesh& mesh, const SurfaceReport& rep) {
  const MeshTopology t = analyze_topology(mesh);
  EXPECT_TRUE(t.watertight()) << t.boundary_edges << " boundary, " << t.non_manifold_edges << " non-manifold edges";
  EXPECT_EQ(t.non_manifold_edges, 0u);
  EXPECT_TRUE(t.consistently_oriented()) << t.misoriented_edges << " misoriented edges";
  EXPECT_EQ(t.components, 1u);
  EXPECT_EQ(t.euler_characteristic, 2);  // a topological sphere
  EXPECT_GT(enclosed_volume(mesh), 0.0);
  EXPECT_TRUE(rep.watertight);
  EXPECT_EQ(rep.genus, 0);
  EXPECT_EQ(rep.triangles, mesh.faces.size());
}

TEST(SurfaceFromMask, StraightTubeIsClosedOutwardAndOnTheWall) {
  const TubeModel model = segmentation::straight_tube(20.0, 3.0);
  const auto grid = segmentation::grid_for(model, 0.5);
  const Mask mask = segmentation::rasterize(model, grid);
  SurfaceReport rep;
  const TriangleMesh mesh = surface_from_mask(mask, {}, &rep);
  expect_closed_outward(mesh, rep);
  const WallError e = wall_error(mesh, model);
  std::cout << "straight tube: " << rep.triangles << " triangles, wall error mean " << e.mean_mm << " max " << e.max_mm
            << " signed " << e.signed_mean_mm << " mm, volume " << rep.volume_mm3 << " mm3, " << rep.seconds_total << " s\n";
  EXPECT_LE(e.mean_mm, 0.25);  // half a voxel
  EXPECT_LE(e.max_mm, 0.5);
  // Smoothing and inscribed facets pull a convex wall slightly inwards (about 0.1 mm here).
  EXPECT_LE(std::abs(e.signed_mean_mm), 0.15);
  const double capsule = M_PI * 9.0 * 20.0 + 4.0 / 3.0 * M_PI * 27.0;
  EXPECT_NEAR(rep.volume_mm3, capsule, 0.12 * capsule);
  EXPECT_NEAR(rep.area_mm2, surface_area(mesh), 1e-9);
}

TEST(SurfaceFromMask, TorusSegmentFollowsTheBend) {
  const TubeModel model = segmentation::torus_tube(15.0, 2.5, M_PI / 2);
  const Mask mask = segmentation::rasterize(model, segmentation::grid_for(model, 0.5));
  SurfaceReport rep;
  const TriangleMesh mesh = surface_from_mask(mask, {}, &rep);
  expect_closed_outward(mesh, rep);
  const WallError e = wall_error(mesh, model);
  std::cout << "torus: " << rep.triangles << " triangles, wall error mean " << e.mean_mm << " max " << e.max_mm << "\n";
  EXPECT_LE(e.mean_mm, 0.25);
  EXPECT_LE(e.max_mm, 0.5);
}

TEST(SurfaceFromMask, YBifurcationIsOneSphereLikeSurface) {
  const TubeModel model = segmentation::y_bifurcation(15.0, 15.0, 0.5, 3.0, 2.0);
  const Mask mask = segmentation::rasterize(model, segmentation::grid_for(model, 0.5));
  SurfaceReport rep;
  const TriangleMesh mesh = surface_from_mask(mask, {}, &rep);
  expect_closed_outward(mesh, rep);
  const WallError e = wall_error(mesh, model);
  std::cout << "Y: " << rep.triangles << " triangles, wall error mean " << e.mean_mm << " max " << e.max_mm << "\n";
  EXPECT_LE(e.mean_mm, 0.25);
  EXPECT_LE(e.max_mm, 0.75);  // the crotch is a concave edge: smoothing rounds it off
}

TEST(SurfaceFromMask, HonoursSpacingOriginAndAMirroringDirection) {
  const TubeModel model = segmentation::straight_tube(16.0, 2.5, Eigen::Vector3d(0, 0, -8));
  // A rotated, mirrored (det < 0), anisotropic grid centred on the tube.
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 2, 0.5).normalized()).toRotationMatrix();
  const Eigen::Matrix3d dir = rot * Eigen::Vector3d(-1, 1, 1).asDiagonal();
  Volume<float> grid;
  grid.spacing_mm = {0.5, 0.4, 0.6};
  grid.direction = dir;
  for (int a = 0; a < 3; ++a) grid.dims[a] = static_cast<std::int64_t>(std::ceil(28.0 / grid.spacing_mm[a]));
  const Eigen::Vector3d half(0.5 * (grid.dims[0] - 1), 0.5 * (grid.dims[1] - 1), 0.5 * (grid.dims[2] - 1));
  const Eigen::Vector3d centre(3.0, -2.0, 1.0);
  grid.origin_mm = centre - grid.index_to_world_linear() * half;
  grid.voxels.assign(grid.voxel_count(), 0.0f);
  // Move the model to the grid's centre.
  TubeModel moved = model;
  for (auto& b : moved.branches)
    for (auto& p : b.axis_mm) p += centre;
  const Mask mask = segmentation::rasterize(moved, grid);
  ASSERT_GT(count_inside(mask), 1000u);
  SurfaceReport rep;
  const TriangleMesh mesh = surface_from_mask(mask, {}, &rep);
  expect_closed_outward(mesh, rep);
  const WallError e = wall_error(mesh, moved);
  std::cout << "mirrored grid: wall error mean " << e.mean_mm << " max " << e.max_mm << "\n";
  EXPECT_LE(e.mean_mm, 0.5 * 0.5);
  EXPECT_LE(e.max_mm, 0.6);
  const double capsule = M_PI * 2.5 * 2.5 * 16.0 + 4.0 / 3.0 * M_PI * std::pow(2.5, 3);
  EXPECT_NEAR(rep.volume_mm3, capsule, 0.12 * capsule);
}

// A tube that runs out of the grid at both ends.
Mask cut_tube_mask(TubeModel& model) {
  model = segmentation::straight_tube(30.0, 3.0, Eigen::Vector3d(0, 0, -5));
  Volume<float> grid;
  grid.spacing_mm = {0.5, 0.5, 0.5};
  grid.dims = {17, 17, 41};  // z from 0 to 20 mm: the tube leaves through both z faces
  grid.origin_mm = {-4.0, -4.0, 0.0};
  grid.voxels.assign(grid.voxel_count(), 0.0f);
  return segmentation::rasterize(model, grid);
}

TEST(SurfaceFromMask, MaskTouchingTheBorderGivesAClosedSurface) {
  TubeModel model;
  const Mask mask = cut_tube_mask(model);
  SurfaceReport rep;
  const TriangleMesh mesh = surface_from_mask(mask, {}, &rep);
  expect_closed_outward(mesh, rep);
  // The caps sit at the grid's outer voxel faces (z = -0.25 and 20.25 mm).
  const Box3 box = bounding_box(mesh);
  EXPECT_NEAR(box.min.z(), -0.25, 0.3);
  EXPECT_NEAR(box.max.z(), 20.25, 0.3);
}

TEST(SurfaceFromMask, OpenEndsAreCutAtTheBoundaryVoxelCentres) {
  TubeModel model;
  const Mask mask = cut_tube_mask(model);
  SurfaceOptions opt;
  opt.open_ends = true;
  SurfaceReport rep;
  const TriangleMesh mesh = surface_from_mask(mask, opt, &rep);
  const MeshTopology t = analyze_topology(mesh);
  EXPECT_EQ(t.boundary_loops, 2u);
  EXPECT_EQ(rep.boundary_loops, 2u);
  EXPECT_EQ(t.non_manifold_edges, 0u);
  EXPECT_TRUE(t.consistently_oriented());
  EXPECT_EQ(t.components, 1u);
  const Box3 box = bounding_box(mesh);
  EXPECT_NEAR(box.min.z(), 0.0, 1e-9);
  EXPECT_NEAR(box.max.z(), 20.0, 1e-9);
  // An open tube: every vertex is on the analytic wall (no caps), including the cut rims.
  const WallError e = wall_error(mesh, model);
  EXPECT_LE(e.mean_mm, 0.25);
  EXPECT_LE(e.max_mm, 0.5);
  // Outward: normals point away from the axis.
  double outward = 0;
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d a = mesh.vertices[f[0]], b = mesh.vertices[f[1]], c = mesh.vertices[f[2]];
    Eigen::Vector3d radial = (a + b + c) / 3.0;
    radial.z() = 0;
    outward += (b - a).cross(c - a).dot(radial);
  }
  EXPECT_GT(outward, 0.0);
}

TEST(SurfaceFromMask, KeepsTheLargestComponentUnlessAskedForAll) {
  TubeModel model = segmentation::straight_tube(16.0, 3.0);
  TubeModel small = segmentation::straight_tube(8.0, 1.5, Eigen::Vector3d(10, 0, 4));
  model.branches.push_back(small.branches.front());
  const Mask mask = segmentation::rasterize(model, segmentation::grid_for(model, 0.5));
  SurfaceReport rep;
  const TriangleMesh largest = surface_from_mask(mask, {}, &rep);
  EXPECT_EQ(rep.mask_components, 2u);
  EXPECT_EQ(analyze_topology(largest).components, 1u);
  EXPECT_LT(bounding_box(largest).max.x(), 5.0);  // only the big tube (x within its radius)
  SurfaceOptions all;
  all.keep_all_components = true;
  const TriangleMesh both = surface_from_mask(mask, all, &rep);
  const MeshTopology t = analyze_topology(both);
  EXPECT_EQ(t.components, 2u);
  EXPECT_TRUE(t.watertight());
  EXPECT_GT(bounding_box(both).max.x(), 10.0);
}

TEST(SurfaceFromMask, TargetTrianglesSetsTheResolution) {
  const TubeModel model = segmentation::straight_tube(20.0, 3.0);
  const Mask mask = segmentation::rasterize(model, segmentation::grid_for(model, 0.5));
  SurfaceOptions opt;
  opt.target_triangles = 1500;
  SurfaceReport rep;
  const TriangleMesh mesh = surface_from_mask(mask, opt, &rep);
  EXPECT_NEAR(double(mesh.faces.size()), 1500.0, 0.25 * 1500.0);
  EXPECT_TRUE(analyze_topology(mesh).watertight());
  EXPECT_GT(rep.edge_length_mm, 0.8);  // coarser than the default
}

TEST(SurfaceFromMask, RejectsEmptyInput) {
  Mask empty;
  EXPECT_THROW(surface_from_mask(empty), InvalidInputError);
  Mask zeros;
  zeros.dims = {8, 8, 8};
  zeros.voxels.assign(zeros.voxel_count(), 0);
  EXPECT_THROW(surface_from_mask(zeros), InvalidInputError);
  Mask bad = zeros;
  bad.voxels[100] = 1;
  bad.spacing_mm.x() = std::nan("");
  EXPECT_THROW(surface_from_mask(bad), InvalidInputError);
  Mask short_storage = zeros;
  short_storage.voxels.resize(10);
  EXPECT_THROW(surface_from_mask(short_storage), InvalidInputError);
  Mask one = zeros;
  one.voxels[one.linear_index(4, 4, 4)] = 1;
  SurfaceOptions opt;
  opt.iso_value = 1.5;
  EXPECT_THROW(surface_from_mask(one, opt), InvalidInputError);
}

TEST(SurfaceFromMask, VmtkLevelSetMatchesVmtkSurface) {
  GWSIM_REQUIRE_SHARED(levelset_path, "vmtk-aorta/aorta-final-levelset.mha");
  GWSIM_REQUIRE_SHARED(stl_path, "vmtk-aorta/aorta-surface.stl");
  const ImageVolume levelset = segmentation::read_volume(levelset_path);
  Mask mask = levelset.same_grid<std::uint8_t>(0);
  for (std::size_t i = 0; i < mask.voxels.size(); ++i) mask.voxels[i] = levelset.voxels[i] < 0.0f ? 1 : 0;
  SurfaceReport rep;
  const TriangleMesh ours = surface_from_mask(mask, {}, &rep);  // LPS
  MeshReadOptions ro;
  ro.file_frame = Frame::RAS;  // the vmtk surface is RAS: read_mesh flips it to LPS
  const TriangleMesh vmtk = read_mesh(stl_path, ro);
  const MeshDistance to_vmtk = mesh_distance(ours, vmtk);
  const MeshDistance from_vmtk = mesh_distance(vmtk, ours);
  std::cout << "vmtk levelset: " << count_inside(mask) << " voxels -> " << rep.triangles << " triangles, genus "
            << rep.genus << ", area " << rep.area_mm2 << " mm2, volume " << rep.volume_mm3 << " mm3 (vmtk "
            << enclosed_volume(vmtk) << "), " << rep.seconds_total << " s (preprocess " << rep.seconds_preprocess
            << ", Mesh_3 " << rep.seconds_mesh3 << ", remesh " << rep.seconds_remesh << ")\n"
            << "  ours->vmtk mean " << to_vmtk.mean_mm << " rms " << to_vmtk.rms_mm << " max " << to_vmtk.max_mm
            << " | vmtk->ours mean " << from_vmtk.mean_mm << " rms " << from_vmtk.rms_mm << " max " << from_vmtk.max_mm
            << " mm\n";
  EXPECT_TRUE(rep.watertight);
  EXPECT_EQ(rep.components, 1u);
  EXPECT_GT(rep.volume_mm3, 0.0);
  EXPECT_LE(to_vmtk.mean_mm, 0.5);
  EXPECT_LE(from_vmtk.mean_mm, 0.5);
  // The vmtk STL is wound inwards (negative signed volume); compare magnitudes.
  const double vmtk_volume = std::abs(enclosed_volume(vmtk));
  EXPECT_NEAR(rep.volume_mm3, vmtk_volume, 0.1 * vmtk_volume);
}

}  // namespace
}  // namespace gwsim::geometry
