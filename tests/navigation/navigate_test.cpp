// Navigation behaviour on analytic tubes: straight, torus (bend), tight bend (blocked),
// stenosis (too thick), Y bifurcation (twist selects the branch), long random command sequences.
#include <gwsim/core/error.h>
#include <gwsim/navigation/navigate.h>
#include <gwsim/segmentation/phantom.h>

#include <gtest/gtest.h>

#include "test_support.h"
#include "tube_mesh.h"

#include <cmath>
#include <iostream>
#include <limits>
#include <numbers>
#include <random>

using namespace gwsim;
using namespace gwsim::navigation;
using Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;

struct Scene {
  segmentation::TubeModel model;
  TriangleMesh mesh;
  Mask mask;
  Centerline centerline;
};

Scene make_scene(segmentation::TubeModel model, TriangleMesh mesh, double mask_spacing) {
  Scene s;
  s.model = std::move(model);
  s.mesh = std::move(mesh);
  s.mask = segmentation::rasterize(s.model, segmentation::grid_for(s.model, mask_spacing, 2.0));
  s.centerline = s.model.centerline();
  return s;
}

const Scene& straight_scene() {
  static const Scene s = [] {
    auto m = segmentation::straight_tube(60.0, 2.0);
    auto mesh = test::sweep_tube_mesh(m.branches[0], 32, 1.0);
    return make_scene(std::move(m), std::move(mesh), 0.3);
  }();
  return s;
}

const Scene& torus_scene() {
  static const Scene s = [] {
    auto m = segmentation::torus_tube(15.0, 2.0, kPi / 2, 128);
    auto mesh = test::sweep_tube_mesh(m.branches[0], 40, 0.4);
    return make_scene(std::move(m), std::move(mesh), 0.3);
  }();
  return s;
}

const Scene& y_scene() {
  static const Scene s = [] {
    auto m = segmentation::y_bifurcation(25.0, 25.0, 0.6, 3.0, 2.2);
    auto mesh = test::sdf_tube_mesh(m, 0.35);
    return make_scene(std::move(m), std::move(mesh), 0.3);
  }();
  return s;
}

WireProperties wire_props(int n = 40) {
  WireProperties p;
  p.segment_length_mm = 1.5;
  p.radius_mm = 0.4;
  p.theta_max_rad = 0.6;
  p.stiffness = 5.0;
  p.segment_count = n;
  return p;
}

WireProperties angled_props() {
  WireProperties p = wire_props();
  p.tip.shape = TipShape::Angled;
  p.tip.angle_rad = 0.9;
  p.tip.segments = 2;
  return p;
}

// Torus axis point and tangent at polar angle a.
Vector3d torus_point(double a) { return {15 * std::cos(a), 15 * std::sin(a), 0}; }
Vector3d torus_tangent(double a) { return {-std::sin(a), std::cos(a), 0}; }

// Invariants after any command: limits, lengths, no wall hit, joints in the analytic lumen.
void expect_valid(const Navigator& nav, const Scene& scene, const Guidewire& w, double tol_mm, const std::string& where) {
  const double l = w.properties.segment_length_mm;
  const auto pos = forward_kinematics(w);
  for (int i = 0; i < w.segment_count(); ++i) {
    ASSERT_NEAR((pos[i + 1] - pos[i]).norm(), l, 1e-9) << where;
    ASSERT_NEAR((pos[i] - w.joint_positions_mm[i]).norm(), 0.0, 1e-9) << where << " positions stale";
  }
  const int f = first_free_joint(w);
  for (int i = 1; i < w.segment_count(); ++i) {
    if (i < f) {
      ASSERT_EQ(w.joint_angles_rad[i].norm(), 0.0) << where << " joint " << i << " in the sheath must be straight";
    } else {
      ASSERT_LE((w.joint_angles_rad[i] - rest_angle(w, i)).norm(), w.properties.theta_max_rad + 1e-9)
          << where << " joint " << i;
    }
  }
  const auto hits = nav.colliding_segments(w);
  ASSERT_TRUE(hits.empty()) << where << ": segment " << hits.front() << " intersects the wall";
  for (int i = f; i <= w.segment_count(); ++i)
    ASSERT_LT(scene.model.signed_distance(pos[i]), tol_mm) << where << " joint " << i << " outside the lumen";
}

}  // namespace

TEST(Navigate, StraightTubeGivesAStraightWire) {
  const Scene& sc = straight_scene();
  Navigator nav(sc.mesh, sc.mask);
  Guidewire w = make_guidewire(wire_props(), {0, 0, 3}, {0, 0, 1}, 3.0);
  const StepStats st = nav.push(w, 30.0);
  EXPECT_FALSE(st.blocked());
  EXPECT_EQ(st.collisions, 0);
  EXPECT_NEAR(st.moved_mm, 30.0, 1e-9);
  EXPECT_NEAR(w.insertion_depth_mm, 33.0, 1e-9);
  for (const auto& a : w.joint_angles_rad) EXPECT_EQ(a.norm(), 0.0);
  EXPECT_NEAR((w.joint_positions_mm.back() - Vector3d(0, 0, 36)).norm(), 0.0, 1e-9);
  EXPECT_DOUBLE_EQ(bending_energy(w), 0.0);
  expect_valid(nav, sc, w, 0.0, "straight");
  // Pull back, and twisting a straight wire changes nothing.
  nav.pull(w, 20.0);
  nav.twist(w, 1.0);
  EXPECT_NEAR((w.joint_positions_mm.back() - Vector3d(0, 0, 16)).norm(), 0.0, 1e-9);
  const StepStats out = nav.pull(w, 100.0);
  EXPECT_TRUE(out.limit_reached);
  EXPECT_NEAR(w.insertion_depth_mm, 0.0, 1e-9);
}

// Pushed into a dead end, the rounded tip stops r from the wall (as the relaxation's capsules
// need); a flat-capped tip may touch the wall head-on with its end joint.
TEST(Navigate, RoundedTipKeepsItsRadiusFromTheWallAtADeadEnd) {
  const auto model = segmentation::straight_tube(20.0, 2.0);  // capsule: closed, rounded far end at z = 22
  const TriangleMesh mesh = test::sdf_tube_mesh(model, 0.3);
  const Mask mask = segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0));
  auto wall_distance = [&](const Vector3d& p) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& f : mesh.faces)
      best = std::min(best, (closest_point_on_triangle(p, mesh.vertices[f[0]], mesh.vertices[f[1]], mesh.vertices[f[2]]) - p).norm());
    return best;
  };
  double tip_gap[2] = {0, 0};
  for (const bool rounded : {true, false}) {
    NavigationOptions o;
    o.rounded_tip = rounded;
    Navigator nav(mesh, mask, nullptr, o);
    WireProperties p = wire_props(30);
    p.segment_length_mm = 1.0;
    Guidewire w = make_guidewire(p, {0.3, 0, 2}, {0, 0, 1}, 2.0);
    const StepStats st = nav.push(w, 40.0);
    EXPECT_TRUE(st.blocked() || st.limit_reached) << "rounded " << rounded;
    EXPECT_GT(w.joint_positions_mm.back().z(), 19.0) << "rounded " << rounded;  // it did reach the end
    tip_gap[rounded ? 0 : 1] = wall_distance(w.joint_positions_mm.back());
    EXPECT_TRUE(nav.colliding_segments(w).empty());
  }
  std::cout << "[ info ] tip to wall: rounded " << tip_gap[0] << " mm, flat " << tip_gap[1] << " mm (r 0.4)\n";
  EXPECT_GE(tip_gap[0], 0.4);
  EXPECT_LT(tip_gap[1], 0.4);  // the flat cap let the end joint come closer: the option matters
}

TEST(Navigate, WireFollowsTheBendOfATorus) {
  const Scene& sc = torus_scene();
  Navigator nav(sc.mesh, sc.mask, &sc.centerline);
  Guidewire w = make_guidewire(wire_props(), torus_point(0.05), torus_tangent(0.05), 1.5);
  const StepStats st = nav.push(w, 18.0);
  ASSERT_FALSE(st.blocked()) << st.verdict.message;
  EXPECT_GT(st.cancellations, 0);
  expect_valid(nav, sc, w, 0.01, "torus");
  // 19.5 mm along a radius-15 arc from 0.05 rad: the tip is near polar angle 1.35 rad (a wire
  // hugging the outer wall runs on a larger radius, so a little less).
  const Vector3d tip = w.joint_positions_mm.back();
  const double a = std::atan2(tip.y(), tip.x());
  EXPECT_GT(a, 1.05);
  EXPECT_LT(a, 1.40);
  EXPECT_GT(bending_energy(w), 0.0);
}

TEST(Navigate, ThetaMaxTooSmallIsBlockedAtATightBend) {
  auto m = segmentation::torus_tube(5.0, 1.5, kPi / 2, 128);
  auto mesh = test::sweep_tube_mesh(m.branches[0], 40, 0.2);
  const Scene sc = make_scene(std::move(m), std::move(mesh), 0.2);
  Navigator nav(sc.mesh, sc.mask, &sc.centerline);
  const Vector3d p0(5 * std::cos(0.05), 5 * std::sin(0.05), 0), d0(-std::sin(0.05), std::cos(0.05), 0);

  WireProperties weak = wire_props(20);
  weak.segment_length_mm = 1.0;
  weak.theta_max_rad = 0.03;  // a joint may bend < 2 deg; the bend needs about 11 deg per joint
  Guidewire w = make_guidewire(weak, p0, d0, 1.0);
  const StepStats st = nav.push(w, 8.0);
  ASSERT_TRUE(st.blocked());
  EXPECT_EQ(st.verdict.reason, BlockReason::ThetaMaxTooSmall) << st.verdict.message;
  EXPECT_GT(st.verdict.required_bend_rad, weak.theta_max_rad);
  EXPECT_EQ(st.verdict.nearest_branch, 0);
  EXPECT_LT(st.moved_mm, 8.0);
  const double a = std::atan2(st.verdict.position_mm.y(), st.verdict.position_mm.x());
  EXPECT_GT(a, 0.05);  // in the bend
  expect_valid(nav, sc, w, 0.01, "blocked wire keeps its last valid state");
  const Guidewire before = w;
  EXPECT_TRUE(nav.push(w, 1.0).blocked());  // still blocked, unchanged
  EXPECT_EQ(w.insertion_depth_mm, before.insertion_depth_mm);

  WireProperties strong = weak;
  strong.theta_max_rad = 0.5;
  Guidewire s = make_guidewire(strong, p0, d0, 1.0);
  const StepStats ok = nav.push(s, 5.0);
  EXPECT_FALSE(ok.blocked()) << ok.verdict.message;
  expect_valid(nav, sc, s, 0.01, "strong wire");
}

TEST(Navigate, WireThickerThanAStenosisIsBlocked) {
  segmentation::TubeModel m;
  segmentation::TubeBranch b;
  for (int i = 0; i <= 40; ++i) {
    b.axis_mm.push_back({0, 0, double(i)});
    b.radius_mm.push_back(i <= 20 ? 2.0 : i == 21 ? 1.2 : 0.4);
  }
  m.branches.push_back(b);
  const Scene sc = make_scene(m, test::sweep_tube_mesh(b, 32, 0.5), 0.2);
  Navigator nav(sc.mesh, sc.mask, &sc.centerline);
  Guidewire w = make_guidewire(wire_props(), {0, 0, 3}, {0, 0, 1}, 3.0);
  const StepStats st = nav.push(w, 30.0);
  ASSERT_TRUE(st.blocked());
  EXPECT_EQ(st.verdict.reason, BlockReason::WireThickerThanLumen) << st.verdict.message;
  EXPECT_GT(st.verdict.position_mm.z(), 17.0);
  EXPECT_LT(st.verdict.position_mm.z(), 22.0);
  EXPECT_FALSE(st.verdict.message.empty());
  expect_valid(nav, sc, w, 0.01, "stenosis");
}

TEST(Navigate, TwistingAnAngledTipSelectsEitherBranchOfAY) {
  const Scene& sc = y_scene();
  // The daughter whose far end has x > 0.
  int plus_x = -1;
  for (int i = 0; i < static_cast<int>(sc.model.branches.size()); ++i)
    if (sc.model.branches[i].axis_mm.back().x() > 5) plus_x = i;
  ASSERT_GE(plus_x, 0);
  Navigator nav(sc.mesh, sc.mask);
  for (const double twist : {0.0, kPi}) {
    Guidewire w = make_guidewire(angled_props(), {0, 0, 2}, {0, 0, 1}, 3.0, {1, 0, 0});
    ASSERT_FALSE(nav.settle(w).blocked());
    ASSERT_FALSE(nav.twist(w, twist).blocked());
    const StepStats st = nav.push(w, 36.0);
    ASSERT_FALSE(st.blocked()) << "twist " << twist << ": " << st.verdict.message;
    expect_valid(nav, sc, w, 0.1, "Y");
    const Vector3d tip = w.joint_positions_mm.back();
    EXPECT_GT(tip.z(), 30.0);
    if (twist == 0.0) EXPECT_GT(tip.x(), 3.0) << "tip should enter the +x daughter";
    else EXPECT_LT(tip.x(), -3.0) << "tip should enter the -x daughter";
  }
}

TEST(Navigate, RandomPushPullTwistKeepsTheWireValid) {
  for (const bool y : {true, false}) {
    const Scene& sc = y ? y_scene() : torus_scene();
    Navigator nav(sc.mesh, sc.mask, &sc.centerline);
    Guidewire w = y ? make_guidewire(angled_props(), {0, 0, 2}, {0, 0, 1}, 3.0, {1, 0, 0})
                    : make_guidewire(angled_props(), torus_point(0.05), torus_tangent(0.05), 1.5);
    nav.settle(w);
    std::mt19937 rng(y ? 21 : 22);
    std::uniform_int_distribution<int> kind(0, 3);
    std::uniform_real_distribution<double> len(0.0, 4.0), ang(-kPi / 2, kPi / 2);
    for (int c = 0; c < 50; ++c) {
      const int k = kind(rng);
      if (k <= 1) nav.push(w, len(rng));
      else if (k == 2) nav.pull(w, 0.7 * len(rng));
      else nav.twist(w, ang(rng));
      expect_valid(nav, sc, w, y ? 0.1 : 0.01, (y ? "Y command " : "torus command ") + std::to_string(c));
      if (HasFatalFailure()) return;
    }
    EXPECT_GT(w.insertion_depth_mm, 5.0);
  }
}

TEST(Navigate, CancellationPicksTheSmallestClearBend) {
  const Scene& sc = straight_scene();
  Navigator nav(sc.mesh, sc.mask);
  Guidewire w = make_guidewire(wire_props(), {0, 0, 10}, {0, 0, 1}, 9.0);
  // Bend a joint three segments from the tip into the wall: the smallest clear bend is 0.
  const int j = w.segment_count() - 3;
  w.joint_angles_rad[j] = {0.0, 0.6};
  update_positions(w);
  ASSERT_FALSE(nav.colliding_segments(w).empty());
  const CancellationResult r = nav.cancel_collision(w, j);
  ASSERT_TRUE(r.cancelled);
  EXPECT_NEAR(r.bend_rad, 0.0, 1e-12);
  EXPECT_GE(r.candidates_tested, 1);
  EXPECT_EQ(w.joint_angles_rad[j].norm(), 0.0);
  EXPECT_FALSE(nav.segment_collides(w, j));
  // The distal segment kept its world direction (still into the wall); settling cancels it too.
  EXPECT_FALSE(nav.settle(w).blocked());
  EXPECT_TRUE(nav.colliding_segments(w).empty());
  // Cancellation removes collisions; it does not straighten bends that fit (relaxation does).
  EXPECT_EQ(w.joint_angles_rad[j].norm(), 0.0);
}

TEST(Navigate, CancellationInABendNeedsTheSmallestClearBend) {
  const Scene& sc = torus_scene();
  Navigator nav(sc.mesh, sc.mask);
  // Straight wire entering the torus: the tip segment runs into the outer wall.
  WireProperties p = wire_props();
  Guidewire w = make_guidewire(p, torus_point(0.05), torus_tangent(0.05), 10.5);
  const auto hits = nav.colliding_segments(w);
  ASSERT_FALSE(hits.empty());
  const int n = hits.front();
  const CancellationResult r = nav.cancel_collision(w, n);
  ASSERT_TRUE(r.cancelled) << r.verdict.message;
  EXPECT_GT(r.bend_rad, 0.0);
  EXPECT_GT(r.subset_triangles, 0);
  EXPECT_FALSE(nav.segment_collides(w, n));
  // One ring less bend in the same plane would still hit the wall.
  Guidewire less = w;
  less.joint_angles_rad[n] *= std::max(0.0, (r.bend_rad - 0.06) / r.bend_rad);
  update_positions(less);
  EXPECT_TRUE(nav.segment_collides(less, n));
}

TEST(Navigate, InvalidInput) {
  const Scene& sc = straight_scene();
  EXPECT_THROW(Navigator(sc.mesh, Mask{}), InvalidInputError);
  NavigationOptions bad;
  bad.step_mm = 0;
  EXPECT_THROW(Navigator(sc.mesh, sc.mask, nullptr, bad), InvalidInputError);
  NavigationOptions target;
  target.target_branch = 3;
  EXPECT_THROW(Navigator(sc.mesh, sc.mask, nullptr, target), InvalidInputError);
  Navigator nav(sc.mesh, sc.mask);
  Guidewire w = make_guidewire(wire_props(), {0, 0, 3}, {0, 0, 1}, 3.0);
  EXPECT_THROW(nav.push(w, -1.0), InvalidInputError);
  EXPECT_THROW(nav.cancel_collision(w, 0), InvalidInputError);
}
