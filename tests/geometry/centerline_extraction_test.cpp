// centerline_from_surface on analytic tubes (known axis and radius) and on the vmtk aorta.

#include <gwsim/core/error.h>
#include <gwsim/geometry/centerline_extraction.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/surface.h>
#include <gwsim/segmentation/phantom.h>

#include <gtest/gtest.h>

#include "test_support.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <vector>

namespace gwsim::geometry {
namespace {

using segmentation::TubeModel;

// 0.45 mm voxels: the fixtures' radii (2, 2.5, 3 mm) are multiples of 0.5 mm, so on a 0.5 mm grid
// the analytic wall passes exactly through voxel centres, which a strict-inside rasterisation
// drops; the mask itself is then half a voxel thin along the grid axes and the inscribed-sphere
// radius (a minimum over directions) inherits that whole deficit.
TriangleMesh surface_of(const TubeModel& model, double spacing_mm = 0.45) {
  const Mask mask = segmentation::rasterize(model, segmentation::grid_for(model, spacing_mm));
  return surface_from_mask(mask);
}

struct AxisError {
  double mean_distance_mm = 0;
  double median_radius_rel_error = 0;
  std::size_t compared = 0;
};

// Distance of our nodes to the analytic axis and relative radius error, over the nodes whose
// nearest analytic point is not an axis end point: prolonged ends reach into the capsule caps,
// up to one radius beyond the analytic axis, where neither distance nor radius is defined.
AxisError compare_to_axis(const Centerline& ours, const TubeModel& model) {
  const Centerline truth = model.centerline();
  const auto truth_ends = truth.end_nodes();
  AxisError e;
  std::vector<double> rel;
  for (const auto& n : ours.nodes) {
    const CenterlinePoint q = nearest_point(truth, n.position_mm);
    const auto& br = truth.branches[q.branch];
    const bool at_end_point =
        (q.segment == 0 && q.t == 0.0 &&
         std::find(truth_ends.begin(), truth_ends.end(), br.nodes.front()) != truth_ends.end()) ||
        (q.segment == int(br.nodes.size()) - 2 && q.t == 1.0 &&
         std::find(truth_ends.begin(), truth_ends.end(), br.nodes.back()) != truth_ends.end());
    if (at_end_point) continue;
    e.mean_distance_mm += q.distance_mm;
    rel.push_back(std::abs(n.radius_mm - q.radius_mm) / q.radius_mm);
    ++e.compared;
  }
  if (e.compared == 0) return e;
  e.mean_distance_mm /= double(e.compared);
  std::nth_element(rel.begin(), rel.begin() + long(rel.size() / 2), rel.end());
  e.median_radius_rel_error = rel[rel.size() / 2];
  return e;
}

TEST(CenterlineFromSurface, StraightTubeIsOneBranchOnTheAxis) {
  const TubeModel model = segmentation::straight_tube(24.0, 3.0);
  CenterlineReport rep;
  const Centerline c = centerline_from_surface(surface_of(model), {}, &rep);
  const AxisError e = compare_to_axis(c, model);
  std::cout << "straight: " << rep.skeleton_vertices << " skeleton vertices, " << rep.spurs_pruned << " spurs, "
            << c.branches.size() << " branches, axis distance " << e.mean_distance_mm << " mm, radius error "
            << e.median_radius_rel_error << ", length " << rep.total_length_mm << ", " << rep.seconds_total << " s\n";
  EXPECT_EQ(c.branches.size(), 1u);
  EXPECT_EQ(c.end_nodes().size(), 2u);
  EXPECT_TRUE(c.bifurcation_nodes().empty());
  EXPECT_GT(e.compared, 30u);
  EXPECT_LE(e.mean_distance_mm, 0.5);
  EXPECT_LE(e.median_radius_rel_error, 0.10);
  // Prolonged to the caps: the capsule spans z = -3 .. 27.
  EXPECT_NEAR(rep.total_length_mm, 30.0, 2.0);
  // Resampled at the step.
  const auto& b = c.branches[0];
  for (std::size_t i = 0; i + 1 < b.nodes.size(); ++i)
    EXPECT_NEAR((c.nodes[b.nodes[i + 1]].position_mm - c.nodes[b.nodes[i]].position_mm).norm(), 0.5, 0.1);
}

TEST(CenterlineFromSurface, TorusSegmentFollowsTheArc) {
  const TubeModel model = segmentation::torus_tube(15.0, 2.5, M_PI / 2);
  CenterlineReport rep;
  const Centerline c = centerline_from_surface(surface_of(model), {}, &rep);
  const AxisError e = compare_to_axis(c, model);
  std::cout << "torus: " << c.branches.size() << " branches, axis distance " << e.mean_distance_mm
            << " mm, radius error " << e.median_radius_rel_error << "\n";
  EXPECT_EQ(c.branches.size(), 1u);
  EXPECT_EQ(c.end_nodes().size(), 2u);
  EXPECT_LE(e.mean_distance_mm, 0.5);
  EXPECT_LE(e.median_radius_rel_error, 0.10);
}

TEST(CenterlineFromSurface, YBifurcationHasOneBifurcationAndThreeEnds) {
  // Daughters of 2.5 mm (5.5 voxels): the inscribed-sphere radius of a binary mask runs about
  // half a voxel short (the digitised wall's worst direction), 10% at 2 mm.
  const TubeModel model = segmentation::y_bifurcation(15.0, 15.0, 0.5, 3.5, 2.5);
  CenterlineReport rep;
  const Centerline c = centerline_from_surface(surface_of(model), {}, &rep);
  const AxisError e = compare_to_axis(c, model);
  std::cout << "Y: " << rep.skeleton_vertices << " skeleton vertices, " << rep.spurs_pruned << " spurs, "
            << rep.bifurcations_merged << " merged, axis distance " << e.mean_distance_mm << " mm, radius error "
            << e.median_radius_rel_error << "\n";
  EXPECT_EQ(c.bifurcation_nodes().size(), 1u);
  EXPECT_EQ(c.end_nodes().size(), 3u);
  EXPECT_EQ(c.branches.size(), 3u);
  EXPECT_EQ(rep.bifurcations, 1u);
  EXPECT_EQ(rep.ends, 3u);
  EXPECT_LE(e.mean_distance_mm, 0.5);
  EXPECT_LE(e.median_radius_rel_error, 0.10);
  // The bifurcation lies near the analytic one (end of the trunk, z = 15); the medial junction
  // of the union of tubes sits a little downstream, where the daughters separate.
  const auto& bif = c.nodes[c.bifurcation_nodes().front()].position_mm;
  EXPECT_LT((bif - Eigen::Vector3d(0, 0, 15)).norm(), 2 * 3.5);
}

// CGAL's skeletonisation orders its edge collapses by handle address; the same surface must give
// the same centerline whatever the process allocated and freed before (it did not: a case in
// `gwsim reproduce` changed with the cases run before it).
TEST(CenterlineFromSurface, DoesNotDependOnTheHeapsHistory) {
  const TriangleMesh surface = surface_of(segmentation::y_bifurcation(12.0, 12.0, 0.5, 3.0, 2.5));
  const Centerline first = centerline_from_surface(surface);
  // Leave the heap fragmented: many blocks of the skeleton items' sizes, every other one freed.
  std::vector<std::unique_ptr<char[]>> kept;
  for (int i = 0; i < 40000; ++i) {
    auto block = std::make_unique<char[]>(std::size_t(16 + (i * 7919) % 240));
    if (i % 2) kept.push_back(std::move(block));
  }
  const Centerline second = centerline_from_surface(surface);
  ASSERT_EQ(first.nodes.size(), second.nodes.size());
  ASSERT_EQ(first.branches.size(), second.branches.size());
  for (std::size_t i = 0; i < first.nodes.size(); ++i) {
    ASSERT_EQ(first.nodes[i].position_mm, second.nodes[i].position_mm) << "node " << i;
    ASSERT_EQ(first.nodes[i].radius_mm, second.nodes[i].radius_mm) << "node " << i;
  }
  for (std::size_t b = 0; b < first.branches.size(); ++b) EXPECT_EQ(first.branches[b].nodes, second.branches[b].nodes);
}

// The radius at an opening is the wall's, not the artificial cap's (which would put it below
// 1 mm). The reference is the tube's own radius away from the ends, not the 3 mm of the model: a
// 0.5 mm voxel staircase puts the surface's inscribed radius at about 2.75 mm, and the cut rim of
// the open surface is irregular, so end radii of 2.68-2.72 mm are measured (the skeleton, and with
// it the end node's position, is not bit-stable across builds). A 3.0 +- 0.3 reference passed or
// failed by 0.02 mm depending on the build.
TEST(CenterlineFromSurface, OpenEndedTubeReachesTheOpenings) {
  const TubeModel model = segmentation::straight_tube(30.0, 3.0, Eigen::Vector3d(0, 0, -5));
  Volume<float> grid;
  grid.spacing_mm = {0.5, 0.5, 0.5};
  grid.dims = {17, 17, 41};
  grid.origin_mm = {-4.0, -4.0, 0.0};
  grid.voxels.assign(grid.voxel_count(), 0.0f);
  SurfaceOptions so;
  so.open_ends = true;
  const TriangleMesh open = surface_from_mask(segmentation::rasterize(model, grid), so);
  ASSERT_EQ(analyze_topology(open).boundary_loops, 2u);
  CenterlineReport rep;
  const Centerline c = centerline_from_surface(open, {}, &rep);
  EXPECT_EQ(rep.holes_filled, 2u);
  ASSERT_EQ(c.branches.size(), 1u);
  const auto ends = c.end_nodes();
  ASSERT_EQ(ends.size(), 2u);
  // The tube's own radius: the median over the nodes more than 5 mm from both openings.
  std::vector<double> inner;
  for (int n : c.branches[0].nodes) {
    const double z = c.nodes[n].position_mm.z();
    if (z > 5.0 && z < 15.0) inner.push_back(c.nodes[n].radius_mm);
  }
  ASSERT_GE(inner.size(), 5u);
  std::nth_element(inner.begin(), inner.begin() + inner.size() / 2, inner.end());
  const double tube_radius = inner[inner.size() / 2];
  EXPECT_GT(tube_radius, 2.6);  // the 3 mm cylinder less at most about half a voxel diagonal
  EXPECT_LE(tube_radius, 3.0);
  double zmin = 1e9, zmax = -1e9;
  for (int n : ends) {
    zmin = std::min(zmin, c.nodes[n].position_mm.z());
    zmax = std::max(zmax, c.nodes[n].position_mm.z());
    EXPECT_LT(c.nodes[n].position_mm.head<2>().norm(), 0.5);
    EXPECT_NEAR(c.nodes[n].radius_mm, tube_radius, 0.1);  // the wall, not the artificial cap
  }
  EXPECT_NEAR(zmin, 0.0, 1.0);
  EXPECT_NEAR(zmax, 20.0, 1.0);
}

TEST(CenterlineFromSurface, RejectsBadInput) {
  EXPECT_THROW(centerline_from_surface(TriangleMesh{}), InvalidInputError);
  TriangleMesh bad;
  bad.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  bad.faces = {{0, 1, 5}};
  EXPECT_THROW(centerline_from_surface(bad), InvalidInputError);
  // Three triangles on one edge: not a manifold.
  TriangleMesh fan;
  fan.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}};
  fan.faces = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};
  EXPECT_THROW(centerline_from_surface(fan), InvalidInputError);
  CenterlineOptions opt;
  opt.step_mm = 0;
  TriangleMesh tet;
  tet.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  tet.faces = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};
  EXPECT_THROW(centerline_from_surface(tet, opt), InvalidInputError);
}

TEST(CenterlineFromSurface, VmtkAortaMatchesVmtkCenterline) {
  GWSIM_REQUIRE_SHARED(stl_path, "vmtk-aorta/aorta-surface.stl");
  GWSIM_REQUIRE_SHARED(vtp_path, "vmtk-aorta/aorta-centerline.vtp");
  // Both files are RAS; compare in RAS as read (the frame is the same for both).
  const TriangleMesh surface = read_mesh(stl_path);
  CenterlineReadOptions cro;
  const Centerline vmtk = read_centerline(vtp_path, cro);
  CenterlineReport rep;
  const Centerline ours = centerline_from_surface(surface, {}, &rep);
  const CurveDistance vmtk_to_ours = distance_to(vmtk, ours);
  const CurveDistance ours_to_vmtk = distance_to(ours, vmtk);
  std::cout << "vmtk aorta: " << surface.faces.size() << " triangles -> " << rep.skeleton_vertices
            << " skeleton vertices, " << rep.spurs_pruned << " spurs pruned, " << rep.bifurcations_merged
            << " bifurcations merged; " << rep.branches << " branches, " << rep.ends << " ends, " << rep.bifurcations
            << " bifurcations, " << rep.total_length_mm << " mm; skeleton " << rep.seconds_skeleton << " s, total "
            << rep.seconds_total << " s\n"
            << "  vmtk (" << vmtk.nodes.size() << " nodes, " << vmtk.branches.size() << " branches, "
            << vmtk.end_nodes().size() << " ends) -> ours: mean " << vmtk_to_ours.mean_mm << " median "
            << vmtk_to_ours.median_mm << " max " << vmtk_to_ours.max_mm << " mm; ours -> vmtk: mean "
            << ours_to_vmtk.mean_mm << " median " << ours_to_vmtk.median_mm << " max " << ours_to_vmtk.max_mm << "\n";
  for (std::size_t b = 0; b < ours.branches.size(); ++b) {
    const auto& br = ours.branches[b];
    const auto& a = ours.nodes[br.nodes.front()];
    const auto& z = ours.nodes[br.nodes.back()];
    std::cout << "  branch " << b << ": " << ours.branch_length_mm(b) << " mm, (" << a.position_mm.transpose()
              << ") r " << a.radius_mm << " -> (" << z.position_mm.transpose() << ") r " << z.radius_mm << "\n";
  }
  EXPECT_LE(vmtk_to_ours.mean_mm, 0.5);
  EXPECT_LE(vmtk_to_ours.median_mm, 0.25);
  // Inlet and both iliacs, one bifurcation, as vmtk. (This surface has no renal branch: its
  // cross-sections show at most a ~2 mm bump, which no skeleton keeps as a branch.)
  EXPECT_EQ(ours.end_nodes().size(), 3u);
  EXPECT_EQ(ours.bifurcation_nodes().size(), 1u);
  EXPECT_EQ(ours.branches.size(), 3u);
}

}  // namespace
}  // namespace gwsim::geometry
