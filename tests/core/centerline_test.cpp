#include <gwsim/core/centerline.h>
#include <gwsim/core/error.h>

#include <gtest/gtest.h>

using namespace gwsim;

namespace {
// A Y: trunk 0-1-2, daughters 2-3 and 2-4.
Centerline y_graph() {
  Centerline c;
  const Eigen::Vector3d pts[] = {{0, 0, 0}, {0, 0, 5}, {0, 0, 10}, {5, 0, 15}, {-5, 0, 15}};
  for (const auto& p : pts) c.nodes.push_back({p, 2.0});
  c.nodes[0].radius_mm = 4.0;
  c.branches = {{{0, 1, 2}, "trunk"}, {{2, 3}, "left"}, {{2, 4}, "right"}};
  return c;
}
}  // namespace

TEST(Centerline, GraphNodes) {
  const auto c = y_graph();
  EXPECT_EQ(c.end_nodes(), (std::vector<int>{0, 3, 4}));
  EXPECT_EQ(c.bifurcation_nodes(), (std::vector<int>{2}));
  EXPECT_NEAR(c.branch_length_mm(0), 10.0, 1e-12);
  EXPECT_NEAR(c.total_length_mm(), 10.0 + 2 * std::sqrt(50.0), 1e-12);
}

TEST(Centerline, NearestPointInterpolates) {
  const auto c = y_graph();
  const auto q = nearest_point(c, {1, 0, 2.5});
  EXPECT_EQ(q.branch, 0);
  EXPECT_NEAR(q.distance_mm, 1.0, 1e-12);
  EXPECT_NEAR(q.arclength_mm, 2.5, 1e-12);
  EXPECT_NEAR(q.radius_mm, 3.0, 1e-12);  // halfway along the segment whose radii are 4 and 2
}

TEST(Centerline, ResampleKeepsBifurcationShared) {
  const auto c = y_graph();
  const auto r = resample(c, 1.0);
  EXPECT_EQ(r.branches.size(), 3u);
  EXPECT_EQ(r.bifurcation_nodes().size(), 1u);
  EXPECT_EQ(r.end_nodes().size(), 3u);
  EXPECT_EQ(r.branches[0].nodes.size(), 11u);
  EXPECT_NEAR(r.total_length_mm(), c.total_length_mm(), 1e-9);
  EXPECT_LT(distance_to(r, c).max_mm, 1e-9);
  EXPECT_THROW(resample(c, 0.0), InvalidInputError);
}
