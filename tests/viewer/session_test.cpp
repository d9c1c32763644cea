// The GL-free session of `gwsim view`: actions, record / replay (bit-identical with
// navigation::run_script, what `gwsim navigate --script` runs), rebuilds, relaxation, verdicts,
// picking the entry. Fixtures: analytic tubes (a Y bifurcation, a capped straight tube).
#include <gwsim/core/error.h>
#include <gwsim/navigation/script.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/viewer/session.h>

#include <gtest/gtest.h>

#include <algorithm>

#include "test_support.h"
#include "tube_mesh.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

using namespace gwsim;
using gwsim::viewer::Session;
using gwsim::viewer::SessionSetup;
using gwsim::viewer::VesselCase;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

const VesselCase& y_case() {
  static const VesselCase v = [] {
    const auto model = segmentation::y_bifurcation(25.0, 25.0, 0.6, 3.0, 2.2);
    VesselCase c;
    c.wall = test::sdf_tube_mesh(model, 0.5);
    c.lumen = segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0));
    c.centerline = model.centerline();
    c.description = "Y bifurcation";
    return c;
  }();
  return v;
}

const VesselCase& straight_case() {
  static const VesselCase v = [] {
    const auto model = segmentation::straight_tube(30.0, 2.0);
    VesselCase c;
    c.wall = test::sweep_tube_mesh(model.branches[0], 32, 1.0);
    c.lumen = segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0));
    c.centerline = model.centerline();
    c.description = "capped straight tube";
    return c;
  }();
  return v;
}

SessionSetup y_setup() {
  SessionSetup s;
  s.wire.segment_length_mm = 1.0;
  s.wire.radius_mm = 0.4;
  s.wire.segment_count = 60;
  s.wire.theta_max_rad = 25 * kDeg;
  s.wire.tip.shape = navigation::TipShape::Angled;
  s.wire.tip.angle_rad = 40 * kDeg;
  s.wire.tip.segments = 3;
  // Enter at the trunk's free end (z = 0), pointing up the trunk.
  const auto& cl = *y_case().centerline;
  int end = -1;
  for (int e : cl.end_nodes())
    if (end < 0 || cl.nodes[e].position_mm.z() < cl.nodes[end].position_mm.z()) end = e;
  s.entry = selection::entry_at_end(cl, end);
  return s;
}

// The wire that run_script gives for `script` from a fresh wire at the session's entry.
navigation::Guidewire replay(const VesselCase& v, const SessionSetup& setup, const navigation::WireProperties& props,
                             const selection::Entry& entry, const std::string& script) {
  navigation::Navigator nav(v.wall, v.lumen, v.centerline ? &*v.centerline : nullptr, setup.navigation);
  const auto start = navigation::make_guidewire(props, entry.point_mm, entry.direction, 0.0);
  return navigation::run_script(nav, start, navigation::parse_commands_text(script, "session")).wire;
}

void expect_identical(const navigation::Guidewire& a, const navigation::Guidewire& b) {
  ASSERT_EQ(a.joint_positions_mm.size(), b.joint_positions_mm.size());
  EXPECT_EQ(a.insertion_depth_mm, b.insertion_depth_mm);
  EXPECT_EQ(a.twist_rad, b.twist_rad);
  for (std::size_t i = 0; i < a.joint_positions_mm.size(); ++i) {
    // Bit-identical, not approximately equal.
    EXPECT_EQ(a.joint_positions_mm[i].x(), b.joint_positions_mm[i].x()) << "joint " << i;
    EXPECT_EQ(a.joint_positions_mm[i].y(), b.joint_positions_mm[i].y()) << "joint " << i;
    EXPECT_EQ(a.joint_positions_mm[i].z(), b.joint_positions_mm[i].z()) << "joint " << i;
  }
}

}  // namespace

TEST(ViewerSession, RecordedScriptReplaysToTheSameWireBitForBit) {
  const SessionSetup setup = y_setup();
  Session s(y_case(), setup);
  s.push(12.0);
  s.twist(35 * kDeg);
  // Held keys: many small pushes of frame-time length, as the window runs them.
  for (int f = 0; f < 20; ++f) s.advance(1.0 / 60.0, +1, f % 3 == 0 ? -1 : 0);
  s.pull(1.7);
  s.step_one();
  s.push(9.25);
  ASSERT_GT(s.wire().insertion_depth_mm, 20.0);
  ASSERT_GT(s.commands().size(), 25u);

  const std::string script = s.script_text();
  const auto commands = navigation::parse_commands_text(script, "session");
  ASSERT_EQ(commands.size(), s.commands().size());
  expect_identical(s.wire(), replay(y_case(), setup, s.wire_properties(), s.entry(), script));

  // save_script writes the same text and the wire beside it.
  const auto dir = test::scratch_dir();
  s.save_script((dir / "session.txt").string());
  EXPECT_EQ(navigation::read_commands(dir / "session.txt").size(), commands.size());
  const auto props = navigation::read_wire_properties(dir / "session.wire.json");
  EXPECT_EQ(navigation::wire_properties_to_json(props), navigation::wire_properties_to_json(s.wire_properties()));
}

TEST(ViewerSession, PropertyChangeRebuildsAtTheCurrentDepthAndStaysReplayable) {
  const SessionSetup setup = y_setup();
  Session s(y_case(), setup);
  s.push(15.0);
  s.twist(20 * kDeg);
  const double depth = s.wire().insertion_depth_mm;
  auto props = s.wire_properties();
  props.radius_mm = 0.3;
  props.tip.angle_rad = 30 * kDeg;
  s.set_wire_properties(props);
  EXPECT_EQ(s.wire().properties.radius_mm, 0.3);
  EXPECT_NEAR(s.wire().insertion_depth_mm, depth, 1e-9);
  EXPECT_NEAR(s.wire().twist_rad, 20 * kDeg, 1e-12);
  // The record restarts with the rebuild: push to the depth, twist to the twist.
  ASSERT_EQ(s.commands().size(), 2u);
  EXPECT_EQ(s.commands()[0].kind, navigation::WireCommand::Kind::Push);
  EXPECT_EQ(s.commands()[1].kind, navigation::WireCommand::Kind::Twist);
  s.push(5.0);
  expect_identical(s.wire(), replay(y_case(), setup, props, s.entry(), s.script_text()));

  // Invalid properties are refused and change nothing.
  auto bad = props;
  bad.segment_length_mm = -1;
  const auto before = s.wire().joint_positions_mm;
  EXPECT_THROW(s.set_wire_properties(bad), InvalidInputError);
  EXPECT_EQ(s.wire().joint_positions_mm, before);
}

TEST(ViewerSession, RelaxShowsTheRelaxedWireWithoutChangingTheNavigationState) {
  Session s(y_case(), y_setup());
  s.push(25.0);
  const auto nav_wire = s.wire().joint_positions_mm;
  const std::size_t recorded = s.commands().size();
  const auto& r = s.relax_now();
  EXPECT_TRUE(s.showing_relaxed());
  EXPECT_LE(r.energy_after_nmm, r.energy_before_nmm + 1e-12);
  EXPECT_EQ(s.display_wire().joint_positions_mm, r.wire.joint_positions_mm);
  EXPECT_EQ(s.wire().joint_positions_mm, nav_wire);
  EXPECT_EQ(s.commands().size(), recorded);
  EXPECT_GT(s.last_timings().relaxation_ms, 0.0);
  s.push(1.0);
  EXPECT_FALSE(s.showing_relaxed());
}

TEST(ViewerSession, DeadEndGivesABlockedVerdictNamingTheSegment) {
  SessionSetup setup;
  setup.wire.segment_length_mm = 1.0;
  setup.wire.radius_mm = 0.4;
  setup.wire.segment_count = 60;
  setup.entry = selection::entry_at_end(*straight_case().centerline, straight_case().centerline->end_nodes().front());
  Session s(straight_case(), setup);
  EXPECT_EQ(s.verdict_text(), "ok");
  const auto st = s.push(45.0);  // the tube is 30 mm long and capped
  ASSERT_TRUE(st.blocked());
  EXPECT_TRUE(s.last_verdict().blocked);
  // Stopped short of the push; the wire may first curl into the capped end (a 0.8 mm wire in a
  // 6 mm tube), so the depth is not bounded by the tube's length.
  EXPECT_LT(s.wire().insertion_depth_mm, 45.0);
  const auto& joints = s.wire().joint_positions_mm;
  for (std::size_t i = navigation::first_free_joint(s.wire()); i < joints.size(); ++i) {
    EXPECT_GE(joints[i].z(), -1e-9) << "joint " << i << " past a cap";
    EXPECT_LE(joints[i].z(), 30.0 + 1e-9) << "joint " << i << " past a cap";
  }
  const std::string text = s.verdict_text();
  EXPECT_NE(text.find("blocked at segment " + std::to_string(s.last_verdict().segment)), std::string::npos) << text;
  // Timings split: detection and cancellation are parts of the action's total.
  const auto& t = s.last_timings();
  EXPECT_GE(t.detection_ms, 0.0);
  EXPECT_LE(t.detection_ms + t.cancellation_ms, t.total_ms + 1e-6);
  EXPECT_GT(s.total_collisions(), 0);
  // The events to highlight: one entry per cancellation, AP ones among them, all on the wire.
  EXPECT_EQ(static_cast<int>(st.cancelled_segments.size()), st.cancellations);
  EXPECT_EQ(static_cast<int>(st.ap_segments.size()), st.ap_events);
  for (int i : st.cancelled_segments) {
    EXPECT_GE(i, 0);
    EXPECT_LT(i, s.wire().segment_count());
  }
  for (int i : st.ap_segments)
    EXPECT_NE(std::find(st.cancelled_segments.begin(), st.cancelled_segments.end(), i), st.cancelled_segments.end());
  // Reset: a fresh wire, a fresh record.
  s.reset();
  EXPECT_EQ(s.wire().insertion_depth_mm, 0.0);
  EXPECT_TRUE(s.commands().empty());
  EXPECT_EQ(s.verdict_text(), "ok");
}

TEST(ViewerSession, EnergyHistoryAndContactsFollowTheWire) {
  SessionSetup setup = y_setup();
  setup.energy_history_size = 8;
  Session s(y_case(), setup);
  for (int i = 0; i < 12; ++i) s.push(2.5);
  const auto& h = s.energy_history();
  ASSERT_EQ(h.size(), 8u);
  EXPECT_EQ(h.back().action, s.actions());
  EXPECT_EQ(h.back().energy_nmm, navigation::bending_energy(s.wire()));
  EXPECT_EQ(h.back().insertion_depth_mm, s.wire().insertion_depth_mm);
  // Contacts: per segment; none in the sheath (segments wholly behind the entry).
  const auto contacts = s.contact_segments();
  ASSERT_EQ(static_cast<int>(contacts.size()), s.wire().segment_count());
  const int inside = navigation::first_inside_segment(s.wire());
  for (int i = 0; i < inside; ++i) EXPECT_EQ(contacts[i], 0) << i;
  EXPECT_EQ(s.segment_energies().size(), contacts.size());
}

TEST(ViewerSession, PickingTheEntryOnAnEndOrOnTheWall) {
  Session s(y_case(), y_setup());
  const auto& cl = *y_case().centerline;
  // A ray (along +y) through a daughter's end node (the highest end) picks that end.
  int top = -1;
  for (int e : cl.end_nodes())
    if (top < 0 || cl.nodes[e].position_mm.z() > cl.nodes[top].position_mm.z()) top = e;
  const Eigen::Vector3d p = cl.nodes[top].position_mm;
  ASSERT_TRUE(s.pick_entry(p + Eigen::Vector3d(0, -50, 0), Eigen::Vector3d(0, 1, 0)));
  const auto expected = selection::entry_at_end(cl, top);
  EXPECT_EQ(s.entry().point_mm, expected.point_mm);
  EXPECT_TRUE(s.commands().empty());
  // A ray through the middle of the trunk: the entry is on the trunk's axis, pointing up it.
  ASSERT_TRUE(s.pick_entry(Eigen::Vector3d(0, -50, 6.0), Eigen::Vector3d(0, 1, 0)));
  EXPECT_NEAR(s.entry().point_mm.x(), 0.0, 1e-6);
  EXPECT_NEAR(s.entry().point_mm.y(), 0.0, 1e-6);
  EXPECT_NEAR(s.entry().point_mm.z(), 6.0, 0.3);
  EXPECT_GT(s.entry().direction.z(), 0.99);
  // A ray that misses the vessel changes nothing.
  const auto before = s.entry().point_mm;
  EXPECT_FALSE(s.pick_entry(Eigen::Vector3d(100, -50, 6.0), Eigen::Vector3d(0, 1, 0)));
  EXPECT_EQ(s.entry().point_mm, before);
}
