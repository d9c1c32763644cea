// Routes over the centerline graph: to an end, a named branch or a point; the narrowest place.
#include <gwsim/core/error.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/selection/route.h>

#include <gtest/gtest.h>

#include <cmath>

using namespace gwsim;
using namespace gwsim::selection;
using Eigen::Vector3d;

namespace {

// paper_phantom: trunk (0,0,0) -> fork (55,10,0), "main" and "side" from the fork.
const Centerline& phantom_centerline() {
  static const Centerline c = segmentation::paper_phantom().centerline();
  return c;
}

int branch_named(const Centerline& c, const std::string& name) {
  for (std::size_t b = 0; b < c.branches.size(); ++b)
    if (c.branches[b].name == name) return static_cast<int>(b);
  return -1;
}

int entry() { return nearest_end_node(phantom_centerline(), Vector3d(0, 0, 0)); }

TEST(Route, ToANamedBranchGoesThroughTheFork) {
  const Centerline& c = phantom_centerline();
  Target t;
  t.kind = Target::Kind::BranchName;
  t.branch_name = "side";
  const Route r = plan_route(c, entry(), t);
  ASSERT_EQ(r.branches.size(), 2u);
  EXPECT_EQ(r.branches[0], branch_named(c, "trunk"));
  EXPECT_EQ(r.branches[1], branch_named(c, "side"));
  ASSERT_EQ(r.fork_arclength_mm.size(), 1u);
  EXPECT_NEAR(r.fork_arclength_mm[0], c.branch_length_mm(r.branches[0]), 1e-9);
  EXPECT_NEAR(r.length_mm(), c.branch_length_mm(r.branches[0]) + c.branch_length_mm(r.branches[1]), 1e-9);
  EXPECT_LT((route_point(r, r.fork_arclength_mm[0]) - Vector3d(55, 10, 0)).norm(), 1e-6);
  // The goal is end_inset short of the end.
  EXPECT_NEAR(r.goal_arclength_mm, r.length_mm() - t.end_inset_mm, 1e-9);
  EXPECT_NEAR((route_point(r, r.length_mm()) - c.nodes[r.target_node].position_mm).norm(), 0.0, 1e-9);
}

TEST(Route, DefaultTargetIsTheFarthestEnd) {
  const Centerline& c = phantom_centerline();
  const Route r = plan_route(c, entry(), Target{});
  // The main branch (60+ mm) is longer than the side branch.
  EXPECT_EQ(r.branches.back(), branch_named(c, "main"));
}

TEST(Route, PointTargetSetsTheGoalWhereThePointIs) {
  const Centerline& c = phantom_centerline();
  const int side = branch_named(c, "side");
  const auto& ids = c.branches[side].nodes;
  const Vector3d mid = c.nodes[ids[ids.size() / 2]].position_mm;
  Target t;
  t.kind = Target::Kind::Point;
  t.point_mm = mid + Vector3d(0.5, 0, 0);  // inside the lumen, off the axis
  const Route r = plan_route(c, entry(), t);
  EXPECT_EQ(r.branches.back(), side);
  EXPECT_LT((r.goal_mm - mid).norm(), 0.6);
  const RouteProjection q = project_to_route(r, mid);
  EXPECT_NEAR(q.arclength_mm, r.goal_arclength_mm, 0.6);
  EXPECT_LT(q.distance_mm, 1e-9);
}

TEST(Route, NarrowestPointIsTheStenosis) {
  const Centerline& c = phantom_centerline();
  Target t;
  t.kind = Target::Kind::BranchName;
  t.branch_name = "main";
  const Route r = plan_route(c, entry(), t);
  const Narrowest n = narrowest_point(r, 0.0, r.fork_arclength_mm[0]);
  EXPECT_NEAR(n.radius_mm, 2.0, 0.05);  // 50% stenosis of the 4 mm trunk
  EXPECT_EQ(n.branch, branch_named(c, "trunk"));
  EXPECT_NEAR(n.arclength_mm / r.fork_arclength_mm[0], 0.45, 0.05);
}

TEST(Route, EntryAtAnEndPointsIntoTheVessel) {
  const Centerline& c = phantom_centerline();
  const Entry e = entry_at_end(c, entry());
  EXPECT_NEAR(e.direction.norm(), 1.0, 1e-12);
  EXPECT_GT(e.direction.x(), 0.9);  // the trunk starts along +x
  EXPECT_NEAR((e.point_mm - c.nodes[entry()].position_mm).norm(), c.nodes[entry()].radius_mm, 0.05);
}

TEST(Route, RefusesTargetsThatAreNotThere) {
  const Centerline& c = phantom_centerline();
  Target t;
  t.kind = Target::Kind::BranchName;
  t.branch_name = "LCCA";
  try {
    plan_route(c, entry(), t);
    FAIL() << "accepted an unknown branch";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("no centerline branch is named \"LCCA\" (names: trunk, main, side)"), std::string::npos)
        << e.what();
  }
  Target self;
  self.end_node = entry();
  EXPECT_THROW(plan_route(c, entry(), self), InvalidInputError);
  Target far_point;
  far_point.kind = Target::Kind::Point;
  far_point.point_mm = Vector3d(0, 100, 0);
  EXPECT_THROW(plan_route(c, entry(), far_point), InvalidInputError);
  const int fork = c.bifurcation_nodes().front();
  EXPECT_THROW(plan_route(c, fork, Target{}), InvalidInputError);
  Target not_end;
  not_end.end_node = fork;
  EXPECT_THROW(plan_route(c, entry(), not_end), InvalidInputError);
}

}  // namespace

namespace {
TEST(Route, FirstNarrowerIsWhereAWireOfThatSizeStops) {
  const Centerline& c = phantom_centerline();
  Target t;
  t.kind = Target::Kind::BranchName;
  t.branch_name = "side";
  const Route r = plan_route(c, entry(), t);
  // A 2.1 mm radius does not pass the stenosis (2 mm) although the side branch is narrower still.
  const Narrowest n = first_narrower(r, 2.1, 0.0, r.goal_arclength_mm);
  EXPECT_EQ(n.branch, branch_named(c, "trunk"));
  EXPECT_LT(n.arclength_mm, r.fork_arclength_mm[0]);
  // 1.8 mm passes the stenosis and stops in the side branch.
  const Narrowest m = first_narrower(r, 1.8, 0.0, r.goal_arclength_mm);
  EXPECT_EQ(m.branch, branch_named(c, "side"));
  EXPECT_EQ(first_narrower(r, 1.0, 0.0, r.goal_arclength_mm).branch, -1);
}
}  // namespace
