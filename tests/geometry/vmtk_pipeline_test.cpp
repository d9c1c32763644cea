// The whole CT-to-vessel pipeline on the vmtk aorta (a contrast MR angiogram), checked against
// vmtk's own results: its level-set segmentation, its surface and its centerlines.
//
// vmtk's reference covers a region of interest (the abdominal aorta down to the iliac branches,
// about 40 x 95 x 15 voxels) while the image shows the vessels in full: the segmentation is
// scored inside the reference's box, and the surface and centerline by the distance from the
// reference to ours (ours goes on beyond the region). Frames: image LPS, vmtk files RAS.

#include <gwsim/geometry/centerline_extraction.h>
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/geometry/queries.h>
#include <gwsim/geometry/surface.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/segment.h>

#include "test_support.h"

#include <algorithm>
#include <iostream>
#include <map>

using namespace gwsim;

namespace {

/// Branch of `ours` that most distal nodes of reference branch `ref_branch` are nearest to.
int matching_branch(const Centerline& ours, const Centerline& ref, int ref_branch) {
  std::map<int, int> votes;
  const auto& nodes = ref.branches[ref_branch].nodes;
  for (std::size_t i = nodes.size() / 2; i < nodes.size(); ++i) ++votes[nearest_point(ours, ref.nodes[nodes[i]].position_mm).branch];
  return std::max_element(votes.begin(), votes.end(), [](auto& a, auto& b) { return a.second < b.second; })->first;
}

double mean_radius(const Centerline& c, const CenterlineBranch& b) {
  double sum = 0;
  for (int n : b.nodes) sum += c.nodes[n].radius_mm;
  return sum / static_cast<double>(b.nodes.size());
}

}  // namespace

TEST(VmtkPipeline, SegmentationSurfaceAndCenterlineMatchVmtk) {
  GWSIM_REQUIRE_SHARED(image_path, "vmtk-aorta/aorta.mha");
  GWSIM_REQUIRE_SHARED(levelset_path, "vmtk-aorta/aorta-final-levelset.mha");
  GWSIM_REQUIRE_SHARED(surface_path, "vmtk-aorta/aorta-surface.stl");
  GWSIM_REQUIRE_SHARED(centerline_path, "vmtk-aorta/aorta-centerline.vtp");

  const ImageVolume image = segmentation::read_volume(image_path);
  segmentation::LabelMaskOptions levelset;
  levelset.rule = segmentation::LabelMaskOptions::Rule::NegativeInside;
  const Mask reference_mask = segmentation::mask_from_labels(segmentation::read_volume(levelset_path), levelset);

  // Segmentation with the defaults: no window, no seed.
  const auto segmented = segmentation::segment_lumen(image);
  const double dice_roi = dice_in_reference_box(segmented.mask, reference_mask, 0);
  EXPECT_GE(dice_roi, 0.90);

  // Surface with the pipeline's default resolution.
  geometry::SurfaceOptions so;
  so.target_edge_mm = geometry::edge_for_spacing_mm(segmented.mask.spacing_mm);
  const TriangleMesh surface = geometry::surface_from_mask(segmented.mask, so);
  const MeshTopology topo = analyze_topology(surface);
  EXPECT_TRUE(topo.watertight());
  EXPECT_TRUE(topo.consistently_oriented());
  EXPECT_GT(enclosed_volume(surface), 0.0);
  geometry::MeshReadOptions ras;
  ras.file_frame = geometry::Frame::RAS;
  const TriangleMesh reference_surface = geometry::read_mesh(surface_path, ras);
  // vmtk's surface is capped where its region of interest ends; the caps lie inside our longer
  // vessel, so they are left out: only reference points within 3 mm of our wall count.
  const geometry::SurfaceDistance ours(surface);
  double sum = 0;
  std::size_t counted = 0, all = reference_surface.vertices.size();
  for (const auto& v : reference_surface.vertices) {
    const double d = ours.distance_mm(v);
    if (d < 3.0) {
      sum += d;
      ++counted;
    }
  }
  const double surface_mean = sum / static_cast<double>(std::max<std::size_t>(counted, 1));
  EXPECT_LE(surface_mean, 0.5);
  EXPECT_GT(static_cast<double>(counted), 0.9 * static_cast<double>(all)) << "most of vmtk's wall is ours";
  const auto whole = geometry::mesh_distance(reference_surface, surface);
  EXPECT_LE(whole.mean_mm, 0.5) << "caps included";

  // Centerline of our surface against vmtk's centerline (distance from vmtk's to ours).
  const Centerline centerline = geometry::centerline_from_surface(surface);
  geometry::CenterlineReadOptions cro;
  cro.file_frame = geometry::Frame::RAS;
  const Centerline reference = geometry::read_centerline(centerline_path, cro);
  const auto from_reference = distance_to(reference, centerline);
  EXPECT_LE(from_reference.mean_mm, 0.5);

  // Both iliac branches: vmtk's two outlet branches follow two different branches of ours that
  // leave our aorta at one bifurcation.
  ASSERT_EQ(reference.branches.size(), 3u);
  ASSERT_EQ(reference.bifurcation_nodes().size(), 1u);
  std::vector<int> ref_outlets;
  {
    // The trunk is the reference branch with the largest radius.
    int trunk = 0;
    for (int b = 1; b < 3; ++b)
      if (mean_radius(reference, reference.branches[b]) > mean_radius(reference, reference.branches[trunk])) trunk = b;
    for (int b = 0; b < 3; ++b)
      if (b != trunk) ref_outlets.push_back(b);
  }
  const int left = matching_branch(centerline, reference, ref_outlets[0]);
  const int right = matching_branch(centerline, reference, ref_outlets[1]);
  EXPECT_NE(left, right) << "each iliac of vmtk's has its own branch of ours";

  // The renal arteries: the paired side branches of the abdominal aorta (our widest branches)
  // that end in the image, apart from the iliac branches.
  double widest = 0;
  for (const auto& b : centerline.branches) widest = std::max(widest, mean_radius(centerline, b));
  const auto degrees = centerline.node_degrees();
  std::vector<int> aortic_nodes;
  for (const auto& b : centerline.branches)
    if (mean_radius(centerline, b) >= 0.6 * widest) {
      aortic_nodes.push_back(b.nodes.front());
      aortic_nodes.push_back(b.nodes.back());
    }
  int side_branches = 0;
  for (std::size_t b = 0; b < centerline.branches.size(); ++b) {
    const auto& br = centerline.branches[b];
    if (static_cast<int>(b) == left || static_cast<int>(b) == right) continue;
    if (mean_radius(centerline, br) >= 0.6 * widest || centerline.branch_length_mm(b) < 10.0) continue;
    const bool terminal = degrees[br.nodes.front()] == 1 || degrees[br.nodes.back()] == 1;
    const int junction = degrees[br.nodes.front()] == 1 ? br.nodes.back() : br.nodes.front();
    if (terminal && std::find(aortic_nodes.begin(), aortic_nodes.end(), junction) != aortic_nodes.end()) ++side_branches;
  }
  EXPECT_GE(side_branches, 2) << "the renal arteries leave the aorta as branches";

  std::cout << "vmtk pipeline: Dice in vmtk's box " << dice_roi << "; surface " << surface.faces.size()
            << " triangles, vmtk wall -> ours mean " << surface_mean << " mm (" << counted << "/" << all
            << " points; with caps: mean " << whole.mean_mm << ")" << "; centerline " << centerline.branches.size()
            << " branches, " << centerline.end_nodes().size() << " ends, vmtk -> ours mean " << from_reference.mean_mm
            << " mm median " << from_reference.median_mm << "; iliac branches " << left << ", " << right
            << "; aortic side branches " << side_branches << "\n";
  RecordProperty("dice_in_reference_box", std::to_string(dice_roi));
  RecordProperty("surface_from_reference_mean_mm", std::to_string(surface_mean));
  RecordProperty("centerline_from_reference_mean_mm", std::to_string(from_reference.mean_mm));
}
