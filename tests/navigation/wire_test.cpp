// The multibody wire: kinematics, joint bookkeeping, energy, tip shapes, JSON.
#include <gwsim/core/error.h>
#include <gwsim/navigation/wire.h>

#include <gtest/gtest.h>

#include "test_support.h"

#include <Eigen/Geometry>

#include <cmath>
#include <fstream>
#include <numbers>
#include <random>

using namespace gwsim;
using namespace gwsim::navigation;

namespace {

WireProperties props(int n = 20) {
  WireProperties p;
  p.segment_count = n;
  p.segment_length_mm = 1.5;
  p.radius_mm = 0.4;
  p.theta_max_rad = 0.5;
  p.stiffness = 4.0;
  return p;
}

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

}  // namespace

TEST(Wire, StraightWireLiesOnTheInsertionAxis) {
  const Guidewire w = make_guidewire(props(), {1, 2, 3}, {0, 0, 2}, 10.0);
  ASSERT_EQ(w.joint_positions_mm.size(), 21u);
  // Tip at P0 + depth * d0, proximal end depth - N*l behind it.
  EXPECT_NEAR((w.joint_positions_mm.back() - Eigen::Vector3d(1, 2, 13)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((w.joint_positions_mm.front() - Eigen::Vector3d(1, 2, 3 + 10 - 30)).norm(), 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(bending_energy(w), 0.0);
}

TEST(Wire, ForwardAndInverseKinematicsRoundTrip) {
  Guidewire w = make_guidewire(props(), {0, 0, 0}, {1, 1, 0}, 30.0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (int i = 1; i < w.segment_count(); ++i) w.joint_angles_rad[i] = {u(rng), u(rng)};
  update_positions(w);
  const auto back = angles_from_positions(w, w.joint_positions_mm);
  for (int i = 0; i < w.segment_count(); ++i) EXPECT_NEAR((back[i] - w.joint_angles_rad[i]).norm(), 0.0, 1e-10) << i;
  // Segment lengths are exactly l; the bend between segments is |theta|.
  for (int i = 0; i < w.segment_count(); ++i)
    EXPECT_NEAR((w.joint_positions_mm[i + 1] - w.joint_positions_mm[i]).norm(), 1.5, 1e-12);
  for (int i = 1; i < w.segment_count(); ++i) {
    const Eigen::Vector3d a = w.joint_positions_mm[i] - w.joint_positions_mm[i - 1];
    const Eigen::Vector3d b = w.joint_positions_mm[i + 1] - w.joint_positions_mm[i];
    EXPECT_NEAR(angle_between(a, b), w.joint_angles_rad[i].norm(), 1e-10);
  }
}

TEST(Wire, ThetaYBendsTowardTheNormal) {
  Guidewire w = make_guidewire(props(3), {0, 0, 0}, {0, 0, 1}, 4.5, {1, 0, 0});
  w.joint_angles_rad[2] = {0.0, std::numbers::pi / 2};
  update_positions(w);
  const Eigen::Vector3d d = w.joint_positions_mm[3] - w.joint_positions_mm[2];
  EXPECT_NEAR((d - Eigen::Vector3d(1.5, 0, 0)).norm(), 0.0, 1e-12);
}

TEST(Wire, FreeJointsAreThosePastTheInsertionPoint) {
  WireProperties p = props(10);  // l = 1.5, length 15
  Guidewire w = make_guidewire(p, {0, 0, 0}, {0, 0, 1}, 4.0);
  // Joints at arclength i*1.5 - 11: joint 8 at +1, joint 7 at -0.5.
  EXPECT_EQ(first_free_joint(w), 8);
  EXPECT_EQ(first_inside_segment(w), 7);
  EXPECT_NEAR(joint_arclength_mm(w, 8), 1.0, 1e-12);
  w.insertion_depth_mm = 4.5;  // joint 7 exactly at P0: still held
  EXPECT_EQ(first_free_joint(w), 8);
  w.insertion_depth_mm = 0.0;
  EXPECT_EQ(first_free_joint(w), 10);
  EXPECT_EQ(first_inside_segment(w), 10);
  w.insertion_depth_mm = 15.0;
  EXPECT_EQ(first_free_joint(w), 1);
  EXPECT_EQ(first_inside_segment(w), 0);
}

TEST(Wire, BendingEnergyIsHalfKThetaSquared) {
  Guidewire w = make_guidewire(props(), {0, 0, 0}, {0, 0, 1}, 30.0);
  w.joint_angles_rad[5] = {0.3, 0.4};   // |theta| = 0.5
  w.joint_angles_rad[9] = {-0.1, 0.0};
  EXPECT_NEAR(bending_energy(w), 0.5 * 4.0 * (0.25 + 0.01), 1e-12);
  EXPECT_NEAR(joint_energies(w)[5], 0.5 * 4.0 * 0.25, 1e-12);
  EXPECT_NEAR(max_free_joint_deviation(w), 0.5, 1e-12);
}

TEST(Wire, AngledAndJTipRestAnglesAndTwist) {
  WireProperties p = props(10);
  p.tip.shape = TipShape::Angled;
  p.tip.angle_rad = 0.9;
  p.tip.segments = 3;
  EXPECT_DOUBLE_EQ(rest_bend_rad(p, 9), 0.3);
  EXPECT_DOUBLE_EQ(rest_bend_rad(p, 7), 0.3);
  EXPECT_DOUBLE_EQ(rest_bend_rad(p, 6), 0.0);
  Guidewire w = make_guidewire(p, {0, 0, 0}, {0, 0, 1}, 15.0, {1, 0, 0});
  // A free wire takes its rest shape: the tip bends 0.9 rad toward +x in total.
  const Eigen::Vector3d tipdir = w.joint_positions_mm[10] - w.joint_positions_mm[9];
  EXPECT_NEAR(angle_between(tipdir, {0, 0, 1}), 0.9, 1e-12);
  EXPECT_GT(tipdir.x(), 0);
  EXPECT_NEAR(tipdir.y(), 0, 1e-12);
  EXPECT_DOUBLE_EQ(bending_energy(w), 0.0);
  w.twist_rad = std::numbers::pi / 2;  // rest bend now toward +y (rotation about +z)
  for (int i = 7; i < 10; ++i) w.joint_angles_rad[i] = rest_angle(w, i);
  update_positions(w);
  const Eigen::Vector3d d2 = w.joint_positions_mm[10] - w.joint_positions_mm[9];
  EXPECT_GT(d2.y(), 0);
  EXPECT_NEAR(d2.x(), 0, 1e-12);

  WireProperties j = props(10);
  j.tip.shape = TipShape::JShaped;
  j.tip.curvature_per_mm = 0.2;
  j.tip.length_mm = 4.5;  // 3 joints of 0.3 rad
  EXPECT_NEAR(rest_bend_rad(j, 9), 0.3, 1e-12);
  EXPECT_NEAR(rest_bend_rad(j, 7), 0.3, 1e-12);
  EXPECT_DOUBLE_EQ(rest_bend_rad(j, 6), 0.0);
}

TEST(Wire, TipInTheSheathIsStraightAndStoresEnergy) {
  WireProperties p = props(10);
  p.tip.shape = TipShape::Angled;
  p.tip.angle_rad = 0.6;
  p.tip.segments = 2;
  const Guidewire w = make_guidewire(p, {0, 0, 0}, {0, 0, 1}, 0.0);
  for (const auto& a : w.joint_angles_rad) EXPECT_EQ(a.norm(), 0.0);
  EXPECT_NEAR(bending_energy(w), 2 * 0.5 * 4.0 * 0.09, 1e-12);
}

TEST(Wire, InvalidInputsNameTheField) {
  WireProperties p = props();
  p.radius_mm = -1;
  try {
    validate(p);
    FAIL();
  } catch (const InvalidInputError& e) {
    EXPECT_EQ(e.source(), "radius_mm");
  }
  EXPECT_THROW(make_guidewire(props(), {0, 0, 0}, {0, 0, 0}, 1.0), InvalidInputError);
  EXPECT_THROW(make_guidewire(props(), {0, 0, 0}, {0, 0, 1}, 31.0), InvalidInputError);
}

TEST(WireJson, RoundTripAndUnits) {
  WireProperties p = props();
  p.tip.shape = TipShape::JShaped;
  p.tip.curvature_per_mm = 0.1;
  p.tip.length_mm = 6;
  p.home_springs.home_spring_stiffness = 2.5;
  const WireProperties q = wire_properties_from_json(wire_properties_to_json(p));
  EXPECT_EQ(q.segment_count, p.segment_count);
  EXPECT_DOUBLE_EQ(q.segment_length_mm, p.segment_length_mm);
  EXPECT_DOUBLE_EQ(q.theta_max_rad, p.theta_max_rad);
  EXPECT_EQ(q.tip.shape, TipShape::JShaped);
  EXPECT_DOUBLE_EQ(q.tip.curvature_per_mm, 0.1);
  EXPECT_DOUBLE_EQ(q.home_springs.home_spring_stiffness, 2.5);

  const WireProperties r = wire_properties_from_json(
      R"({"segment_length_mm": 2, "length_mm": 100, "theta_max_deg": 30, "tip": {"shape": "angled", "angle_deg": 45, "segments": 3}})");
  EXPECT_EQ(r.segment_count, 50);
  EXPECT_NEAR(r.theta_max_rad, std::numbers::pi / 6, 1e-12);
  EXPECT_NEAR(r.tip.angle_rad, std::numbers::pi / 4, 1e-12);

  const auto dir = gwsim::test::scratch_dir();
  write_wire_properties(dir / "w.json", p);
  EXPECT_EQ(read_wire_properties(dir / "w.json").tip.length_mm, 6.0);
}

TEST(WireJson, ErrorsNameTheField) {
  auto message = [](const std::string& text) {
    try {
      wire_properties_from_json(text, "w.json");
    } catch (const InvalidInputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(R"({"radius_mm": "thick"})").find("radius_mm"), std::string::npos);
  EXPECT_NE(message(R"({"radius_mm": -2})").find("radius_mm"), std::string::npos);
  EXPECT_NE(message(R"({"tip": {"shape": "spiral"}})").find("tip.shape"), std::string::npos);
  EXPECT_NE(message(R"({"colour": 3})").find("colour"), std::string::npos);
  EXPECT_NE(message(R"({"theta_max_rad": 1, "theta_max_deg": 3})").find("theta_max"), std::string::npos);
  EXPECT_NE(message(R"({"segment_count": 1})").find("segment_count"), std::string::npos);
  EXPECT_NE(message("{not json").find("w.json"), std::string::npos);
  EXPECT_NE(message(R"({"home_springs": {"damping": 3}})").find("home_springs.damping"), std::string::npos);
}
