// The `gwsim view` window under a private Xvfb (started here; skipped when Xvfb is absent): on the
// generated phantom, a scripted sequence through the key path (push, twist, step, relax) and the
// screenshots it gives: the wire is drawn where the simulation puts it (3-D view and
// fluoroscopy), the panel is drawn; the session's saved script replays to the same wire.
// Also: without a display the window refuses with DisplayUnavailableError.
#include <gwsim/navigation/script.h>
#include <gwsim/viewer/session.h>
#include <gwsim/viewer/window.h>

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>

#include <gtest/gtest.h>

#include "test_support.h"
#include "tube_mesh.h"
#include "xvfb.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>

using namespace gwsim;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

const viewer::VesselCase& phantom() {
  static const viewer::VesselCase v = [] {
    const auto t0 = std::chrono::steady_clock::now();
    auto c = viewer::phantom_case(0.5);
    std::printf("phantom case: %zu triangles in %.2f s\n", c.wall.faces.size(),
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    return c;
  }();
  return v;
}

viewer::SessionSetup phantom_setup() {
  viewer::SessionSetup s;
  s.wire.segment_length_mm = 1.5;
  s.wire.radius_mm = 0.4;
  s.wire.theta_max_rad = 25 * kDeg;
  s.wire.segment_count = 100;
  s.wire.tip.shape = navigation::TipShape::Angled;
  s.wire.tip.angle_rad = 45 * kDeg;
  s.wire.tip.segments = 3;
  s.entry = selection::entry_at_end(*phantom().centerline, viewer::default_entry_end(phantom()));
  return s;
}

double difference(const render::Colour& a, const render::Colour& b) {
  return std::abs(a.r - b.r) + std::abs(a.g - b.g) + std::abs(a.b - b.b);
}

render::Colour pixel(const render::Image& im, const Eigen::Vector2d& p) {
  return im.at(std::clamp(static_cast<int>(p.x()), 0, im.width - 1), std::clamp(static_cast<int>(p.y()), 0, im.height - 1));
}

class ViewerWindowTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { xvfb_ = std::make_unique<test::Xvfb>(); }
  static void TearDownTestSuite() { xvfb_.reset(); }
  void SetUp() override {
    if (!xvfb_->ok()) GTEST_SKIP() << "no X server for the window test: " << xvfb_->why();
  }
  static std::unique_ptr<test::Xvfb> xvfb_;
};
std::unique_ptr<test::Xvfb> ViewerWindowTest::xvfb_;

}  // namespace

TEST_F(ViewerWindowTest, KeysDriveTheWireAndTheScreenshotsShowItWhereTheSimulationPutsIt) {
  viewer::Session session(phantom(), phantom_setup());
  viewer::WindowOptions wo;
  wo.width_px = 1024;
  wo.height_px = 768;
  wo.vsync = false;
  const auto dir = test::scratch_dir();
  wo.script_path = (dir / "session.txt").string();
  wo.screenshot_path = (dir / "view.png").string();
  viewer::ViewerWindow window(session, wo);
  std::printf("window renderer: %s\n", window.renderer().c_str());
  window.key_event(GLFW_KEY_C, true);  // contact colouring: grey wire, orange contacts
  window.key_event(GLFW_KEY_C, false);
  ASSERT_EQ(window.colouring(), viewer::WireColouring::Contact);

  // Before: the wire is all in the sheath.
  window.request_capture();
  ASSERT_TRUE(window.frame(0.0));
  const render::Image before = window.captured();
  ASSERT_EQ(before.width, window.width_px());

  // Push (held Up for 20 frames of 0.1 s at 20 mm/s: 40 mm), twist (held Right), one sub-step.
  window.key_event(GLFW_KEY_UP, true);
  for (int f = 0; f < 20; ++f) window.frame(0.1);
  window.key_event(GLFW_KEY_UP, false);
  window.key_event(GLFW_KEY_RIGHT, true);
  for (int f = 0; f < 3; ++f) window.frame(0.1);
  window.key_event(GLFW_KEY_RIGHT, false);
  window.key_event(GLFW_KEY_SPACE, true);
  window.key_event(GLFW_KEY_SPACE, false);
  window.frame(0.0);
  const auto& wire = session.wire();
  EXPECT_GT(wire.insertion_depth_mm, 30.0);
  EXPECT_NEAR(wire.twist_rad, 3 * 0.1 * session.twist_speed_rad_per_s, 1e-9);

  window.request_capture();
  window.frame(0.0);
  const render::Image after = window.captured();
  window.trigger(viewer::Action::Screenshot);
  window.frame(0.0);
  EXPECT_TRUE(std::filesystem::exists(dir / "view.png"));

  // The wire is drawn at its simulated joints (past the first 3 mm, where the sheath's wire of
  // the first capture is not) and nowhere far from them.
  int inside = 0, seen_3d = 0, seen_fluoro = 0;
  std::vector<Eigen::Vector2d> joints_px;
  for (int i = 0; i <= wire.segment_count(); ++i) {
    if (navigation::joint_arclength_mm(wire, i) < 3.0) continue;
    ++inside;
    const Eigen::Vector2d p3 = window.pixel_in_3d(wire.joint_positions_mm[i]);
    joints_px.push_back(p3);
    ASSERT_EQ(window.pane_at(p3.x(), p3.y()), viewer::Pane::Scene3d);
    if (difference(pixel(after, p3), pixel(before, p3)) > 0.15) ++seen_3d;
    const Eigen::Vector2d pf = window.pixel_in_fluoroscopy(wire.joint_positions_mm[i]);
    ASSERT_EQ(window.pane_at(pf.x(), pf.y()), viewer::Pane::Fluoroscopy);
    // Radio-opaque: darker than the contrast-filled vessel alone.
    const auto a = pixel(after, pf), b = pixel(before, pf);
    if (a.r + a.g + a.b < b.r + b.g + b.b - 0.3) ++seen_fluoro;
  }
  ASSERT_GT(inside, 10);
  EXPECT_GE(seen_3d, inside * 9 / 10) << seen_3d << " of " << inside << " joints visible in the 3-D view";
  EXPECT_GE(seen_fluoro, inside * 9 / 10) << seen_fluoro << " of " << inside << " joints visible in fluoroscopy";
  // Far from the wire (more than 12 px from every joint and the sheath part), the 3-D view is as before.
  const Eigen::Vector2d entry_px = window.pixel_in_3d(wire.insertion_point_mm);
  int far = 0, changed = 0;
  for (int y = 0; y < after.height; y += 7)
    for (int x = wo.panel_width_px; x < after.width; x += 7) {
      if (window.pane_at(x, y) != viewer::Pane::Scene3d) continue;
      const Eigen::Vector2d q(x + 0.5, y + 0.5);
      bool near = (q - entry_px).norm() < 40.0;  // the sheath's wire moved there
      for (const auto& j : joints_px) near = near || (q - j).norm() < 12.0;
      if (near) continue;
      ++far;
      if (difference(after.at(x, y), before.at(x, y)) > 0.15) ++changed;
    }
  ASSERT_GT(far, 1000);
  EXPECT_LT(changed, far / 100) << changed << " of " << far << " pixels away from the wire changed";

  // The panel is drawn: ImGui's dark window with light text over it.
  int dark = 0, light = 0, total = 0;
  for (int y = 0; y < after.height; y += 2)
    for (int x = 0; x < wo.panel_width_px - 4; x += 2) {
      const auto c = after.at(x, y);
      const double v = (c.r + c.g + c.b) / 3;
      ++total;
      if (v < 0.2) ++dark;
      if (v > 0.7) ++light;
    }
  EXPECT_GT(dark, total / 2);
  EXPECT_GT(light, 200);

  // Relax (key R) shows the relaxed wire; the record is what `gwsim navigate --script` runs.
  window.key_event(GLFW_KEY_R, true);
  window.key_event(GLFW_KEY_R, false);
  window.frame(0.0);
  EXPECT_TRUE(session.showing_relaxed());
  window.key_event(GLFW_KEY_O, true);  // save the script
  window.key_event(GLFW_KEY_O, false);
  ASSERT_TRUE(std::filesystem::exists(dir / "session.txt"));
  const auto commands = navigation::read_commands(dir / "session.txt");
  const auto props = navigation::read_wire_properties(dir / "session.wire.json");
  const auto& v = phantom();
  navigation::Navigator nav(v.wall, v.lumen, &*v.centerline, session.navigation_options());
  const auto start = navigation::make_guidewire(props, session.entry().point_mm, session.entry().direction, 0.0);
  const auto replayed = navigation::run_script(nav, start, commands).wire;
  ASSERT_EQ(replayed.joint_positions_mm.size(), wire.joint_positions_mm.size());
  for (std::size_t i = 0; i < wire.joint_positions_mm.size(); ++i)
    EXPECT_EQ(replayed.joint_positions_mm[i], wire.joint_positions_mm[i]) << "joint " << i;
}

TEST(ViewerNoDisplay, RefusesWithDisplayUnavailable) {
  const char* old = std::getenv("DISPLAY");
  const std::string saved = old ? old : "";
  unsetenv("DISPLAY");
  unsetenv("WAYLAND_DISPLAY");
  const auto model = segmentation::straight_tube(30.0, 2.0);
  viewer::VesselCase tube;
  tube.wall = test::sweep_tube_mesh(model.branches[0], 24, 1.0);
  tube.lumen = segmentation::rasterize(model, segmentation::grid_for(model, 0.5, 2.0));
  viewer::SessionSetup setup;
  setup.entry.point_mm = {0, 0, 2};
  viewer::Session session(tube, setup);
  try {
    viewer::ViewerWindow window(session);
    ADD_FAILURE() << "a window opened without DISPLAY";
  } catch (const viewer::DisplayUnavailableError& e) {
    EXPECT_NE(std::string(e.what()).find("display"), std::string::npos) << e.what();
  }
  if (old) setenv("DISPLAY", saved.c_str(), 1);
}
