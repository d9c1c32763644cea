// Branch selection with an angled tip on an asymmetric bifurcation: a wide main branch that
// nearly continues the trunk and a narrow side branch leaving at 50 degrees (like the side
// branch of segmentation::paper_phantom()). A tip twisted toward the side ostium must enter it;
// twisted away, the wire must stay in the main branch.
#include <gwsim/navigation/navigate.h>
#include <gwsim/segmentation/phantom.h>

#include <gtest/gtest.h>

#include "test_support.h"
#include "tube_mesh.h"

#include <cmath>
#include <numbers>

using namespace gwsim;
using namespace gwsim::navigation;
using Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;

segmentation::TubeBranch straight_branch(const std::string& name, const Vector3d& a, const Vector3d& b, double r,
                                         int samples) {
  segmentation::TubeBranch br;
  br.name = name;
  for (int i = 0; i < samples; ++i) {
    br.axis_mm.push_back(a + (b - a) * (double(i) / (samples - 1)));
    br.radius_mm.push_back(r);
  }
  return br;
}

struct Fixture {
  segmentation::TubeModel model;
  TriangleMesh mesh;
  Mask mask;
  Centerline centerline;
  int main_branch = 1, side_branch = 2;
};

// Trunk along +z (r 3.5 mm, 30 mm); main branch bending 15 deg toward -x (r 3 mm);
// side branch 50 deg toward +x (r 2 mm).
const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture s;
    const Vector3d fork(0, 0, 30);
    const double main_angle = 15 * kPi / 180, side_angle = 50 * kPi / 180;
    s.model.branches.push_back(straight_branch("trunk", {0, 0, 0}, fork, 3.5, 31));
    s.model.branches.push_back(straight_branch(
        "main", fork, fork + 30.0 * Vector3d(-std::sin(main_angle), 0, std::cos(main_angle)), 3.0, 31));
    s.model.branches.push_back(straight_branch(
        "side", fork, fork + 25.0 * Vector3d(std::sin(side_angle), 0, std::cos(side_angle)), 2.0, 26));
    s.mesh = test::sdf_tube_mesh(s.model, 0.35);
    s.mask = segmentation::rasterize(s.model, segmentation::grid_for(s.model, 0.3, 2.0));
    s.centerline = s.model.centerline();
    return s;
  }();
  return f;
}

WireProperties angled_wire() {
  WireProperties p;
  p.segment_length_mm = 1.5;
  p.radius_mm = 0.4;
  p.theta_max_rad = 25 * kPi / 180;
  p.stiffness = 10;
  p.segment_count = 60;
  p.tip.shape = TipShape::Angled;
  p.tip.angle_rad = 60 * kPi / 180;
  p.tip.segments = 3;
  return p;
}

// Branch of the analytic model whose axis is nearest to p.
int nearest_branch(const Fixture& f, const Vector3d& p) { return nearest_point(f.centerline, p).branch; }

struct Outcome {
  bool blocked = false;
  int tip_branch = -1;
  Vector3d tip{0, 0, 0};
  std::string message;
};

Outcome insert(const Fixture& f, double to_fork_mm, double twist_rad, double beyond_mm, bool use_helper = false) {
  Navigator nav(f.mesh, f.mask, &f.centerline);
  Guidewire w = make_guidewire(angled_wire(), {0, 0, 2}, {0, 0, 1}, 2.0, {0, 1, 0});
  Outcome o;
  o.blocked = nav.settle(w).blocked() || nav.push(w, to_fork_mm).blocked();
  if (use_helper) twist_rad = twist_toward(w, Vector3d(std::sin(50 * kPi / 180), 0, std::cos(50 * kPi / 180)));
  if (!o.blocked) {
    StepStats st = nav.twist(w, twist_rad);
    if (!st.blocked()) st = nav.push(w, beyond_mm);
    o.blocked = st.blocked();
    o.message = st.verdict.message + " moved " + std::to_string(st.moved_mm);
  }
  const auto hits = nav.colliding_segments(w);
  EXPECT_TRUE(hits.empty()) << "segment " << hits.front() << " intersects the wall";
  EXPECT_LE(max_free_joint_deviation(w), w.properties.theta_max_rad + 1e-9);
  o.tip = w.joint_positions_mm.back();
  o.tip_branch = nearest_branch(f, o.tip);
  return o;
}

}  // namespace

// The sheath normal is +y, so twist 270 deg bends the tip toward +x (the side ostium) and twist
// 90 deg toward -x (the main branch).
TEST(BranchSelection, AngledTipTwistedTowardTheSideBranchEntersIt) {
  const Fixture& f = fixture();
  for (double to_fork : {20.0, 26.0}) {
    const Outcome side = insert(f, to_fork, 1.5 * kPi, 20.0);
    EXPECT_FALSE(side.blocked) << side.message;
    EXPECT_EQ(side.tip_branch, f.side_branch) << "push " << to_fork << " tip " << side.tip.transpose();
    EXPECT_GT(side.tip.x(), 8.0) << "tip should be well inside the side branch";
    const Outcome away = insert(f, to_fork, 0.5 * kPi, 20.0);
    EXPECT_FALSE(away.blocked) << away.message;
    EXPECT_EQ(away.tip_branch, f.main_branch) << "push " << to_fork << " tip " << away.tip.transpose();
  }
}

TEST(BranchSelection, TwistTowardPointsTheTipIntoTheSideBranch) {
  const Fixture& f = fixture();
  const Outcome o = insert(f, 22.0, 0.0, 20.0, /*use_helper=*/true);
  EXPECT_FALSE(o.blocked) << o.message;
  EXPECT_EQ(o.tip_branch, f.side_branch) << o.tip.transpose();
  // In the straight trunk the bend plane is the sheath frame: toward +x is twist 270 deg = -90 deg.
  Guidewire w = make_guidewire(angled_wire(), {0, 0, 2}, {0, 0, 1}, 10.0, {0, 1, 0});
  EXPECT_NEAR(twist_toward(w, {1, 0, 0.3}), -kPi / 2, 1e-9);
  EXPECT_NEAR(twist_toward(w, {0, 1, 0}), 0.0, 1e-9);
  EXPECT_EQ(twist_toward(w, {0, 0, 1}), 0.0);
  WireProperties straight = angled_wire();
  straight.tip = {};
  EXPECT_EQ(twist_toward(make_guidewire(straight, {0, 0, 2}, {0, 0, 1}, 10.0), {1, 0, 0}), 0.0);
}
