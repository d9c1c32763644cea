// A `gwsim view` session's saved script, replayed on the command line by `gwsim navigate`, gives
// the session's wire bit for bit (the window's keys call the same Session actions; see
// tests/viewer/window_test.cpp for the key path).
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/segmentation/segment.h>
#include <gwsim/viewer/session.h>

#include "run_gwsim.h"
#include "test_support.h"
#include "tube_mesh.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <numbers>

namespace fs = std::filesystem;
using namespace gwsim;

namespace {

std::string exact3(const Eigen::Vector3d& v) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "%.17g,%.17g,%.17g", v.x(), v.y(), v.z());
  return buf;
}

TEST(ViewReplay, SavedSessionReplaysWithGwsimNavigate) {
  const auto dir = test::scratch_dir();
  const auto model = segmentation::y_bifurcation(30.0, 25.0, 35 * std::numbers::pi / 180, 3.0, 2.2);
  geometry::write_mesh(dir / "surface.ply", test::sdf_tube_mesh(model, 0.35));
  segmentation::write_metaimage(dir / "mask.mha", segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0)));
  geometry::write_centerline(dir / "centerline.json", model.centerline());
  // The session runs on what navigate will read.
  viewer::VesselCase vessel;
  vessel.wall = geometry::read_mesh(dir / "surface.ply");
  vessel.lumen = segmentation::mask_from_labels(segmentation::read_volume(dir / "mask.mha"), {});
  vessel.centerline = geometry::read_centerline(dir / "centerline.json");
  vessel.description = "Y";
  viewer::SessionSetup setup;
  setup.wire.segment_length_mm = 1.5;
  setup.wire.radius_mm = 0.4;
  setup.wire.theta_max_rad = 25 * std::numbers::pi / 180;
  setup.wire.segment_count = 50;
  setup.wire.tip.shape = navigation::TipShape::Angled;
  setup.wire.tip.angle_rad = 45 * std::numbers::pi / 180;
  setup.wire.tip.segments = 2;
  setup.entry = selection::entry_at_end(*vessel.centerline, viewer::default_entry_end(vessel));
  viewer::Session session(vessel, setup);
  // As by hand: held push, a twist, single steps, a pull, a property change, more push.
  for (int frame = 0; frame < 60; ++frame) session.advance(1.0 / 60, +1, 0);
  session.twist(1.2);
  for (int i = 0; i < 5; ++i) session.step_one();
  session.pull(3.0);
  auto stiffer = session.wire_properties();
  stiffer.theta_max_rad = 20 * std::numbers::pi / 180;
  session.set_wire_properties(stiffer);
  for (int frame = 0; frame < 40; ++frame) session.advance(1.0 / 60, +1, frame % 2);
  ASSERT_GT(session.wire().insertion_depth_mm, 20.0);
  session.save_script((dir / "session.txt").string());

  const auto out = dir / "nav";
  const auto run = test::run_gwsim("-q navigate --mesh '" + (dir / "surface.ply").string() + "' --mask '" +
                                       (dir / "mask.mha").string() + "' --centerline '" + (dir / "centerline.json").string() +
                                       "' --entry " + exact3(session.entry().point_mm) + " --direction " +
                                       exact3(session.entry().direction) + " --wire '" + (dir / "session.wire.json").string() +
                                       "' --script '" + (dir / "session.txt").string() + "' --no-render --out '" + out.string() + "'",
                                   dir);
  ASSERT_EQ(run.code, 0) << run.output;
  const auto steps = test::read_json(out / "steps.json");
  const auto& joints = steps["records"].back()["joints_mm"];
  const auto& expected = session.wire().joint_positions_mm;
  ASSERT_EQ(joints.size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i)
    for (int a = 0; a < 3; ++a) ASSERT_EQ(joints[i][a].get<double>(), expected[i][a]) << "joint " << i << " axis " << a;
}

}  // namespace
