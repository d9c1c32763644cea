// Guidewire selection: catalogue wires run along a centerline route, relaxed, ranked; sweeps run
// on any number of threads and split into shards that merge into the same results.
#include <gwsim/core/error.h>
#include <gwsim/navigation/script.h>
#include <gwsim/segmentation/phantom.h>
#include <gwsim/selection/select.h>

#include <gtest/gtest.h>

#include "test_support.h"
#include "tube_mesh.h"

#include <cmath>
#include <numbers>

using namespace gwsim;
using namespace gwsim::selection;
using Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;

const WireCatalogue& shipped() {
  static const WireCatalogue c = read_catalogue(std::string(GWSIM_SOURCE_DIR) + "/data/wires.json");
  return c;
}

WireCatalogue subset(const std::vector<std::string>& names) {
  WireCatalogue c = shipped();
  c.wires.clear();
  for (const auto& n : names)
    for (const auto& w : shipped().wires)
      if (w.name == n) c.wires.push_back(w);
  EXPECT_EQ(c.wires.size(), names.size());
  return c;
}

SelectionCase case_of(const segmentation::TubeModel& model, const std::string& name, const std::string& target_branch) {
  SelectionCase s;
  s.name = name;
  s.description = name + " (analytic)";
  s.wall = test::sdf_tube_mesh(model, 0.35);
  s.lumen = segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0));
  s.centerline = model.centerline();
  s.entry_node = nearest_end_node(s.centerline, model.branches.front().axis_mm.front());
  s.target.kind = Target::Kind::BranchName;
  s.target.branch_name = target_branch;
  return s;
}

// paper_phantom: an S-shaped trunk with a 50% stenosis, a wide main branch and a narrow side
// branch (r 2 -> 1.5 mm) leaving at about 50 degrees.
const SelectionCase& phantom_side() {
  static const SelectionCase c = case_of(segmentation::paper_phantom(), "phantom", "side");
  return c;
}

// A short Y (trunk 25 mm, branches 20 mm at +-35 deg): cheap runs for the sweep mechanics.
const SelectionCase& small_y() {
  static const SelectionCase c = case_of(segmentation::y_bifurcation(25.0, 20.0, 35 * kPi / 180, 3.0, 2.2), "y", "right");
  return c;
}

const WireRecord& record(const std::vector<WireRecord>& records, const std::string& wire) {
  for (const auto& r : records)
    if (r.wire == wire) return r;
  throw std::runtime_error("no record for " + wire);
}

std::string without_times(ResultsFile f) {
  for (auto& r : f.records) r.run_time_s = 0;
  return results_to_json(f);
}

TEST(Select, ThinFloppyWireReachesTheNarrowSideBranchASuperStiffOneCannot) {
  Sweep sweep;
  sweep.cases.push_back(phantom_side());
  sweep.catalogue = subset({"014-floppy-angled", "035-super-stiff-straight"});
  const auto records = run_jobs(sweep, sweep_jobs(sweep), 2);
  const WireRecord& floppy = record(records, "014-floppy-angled");
  const WireRecord& stiff = record(records, "035-super-stiff-straight");
  EXPECT_TRUE(floppy.reached) << floppy.outcome;
  EXPECT_LE(floppy.tip_to_goal_mm, 5.0);
  EXPECT_EQ(floppy.forks_passed, 1);
  EXPECT_FALSE(stiff.reached) << stiff.outcome;
  // Where it went wrong: at the fork into the side branch (55, 10, 0).
  ASSERT_EQ(stiff.stop_position_mm.size(), 3u);
  EXPECT_LT((Vector3d(stiff.stop_position_mm[0], stiff.stop_position_mm[1], stiff.stop_position_mm[2]) - Vector3d(55, 10, 0)).norm(), 3.0)
      << stiff.outcome;
  EXPECT_EQ(stiff.stop_branch, "side");
  EXPECT_NE(stiff.outcome.find("did not enter side at the fork"), std::string::npos) << stiff.outcome;
  // Ranked by the rule: reaching first.
  const auto order = rank(records);
  EXPECT_EQ(records[order[0]].wire, "014-floppy-angled");
  // The stiffer wire bends less and stores more energy per unit of bend.
  EXPECT_LT(stiff.theta_max_deg, floppy.theta_max_deg);
  for (const auto& r : records) {
    EXPECT_LE(r.bending_after_nmm, r.bending_before_nmm * (1 + 1e-12) + 1e-12) << r.wire;
    EXPECT_GT(r.substeps, 0);
  }
}

TEST(Select, AWireThickerThanTheLumenIsUnsuitableAtOnce) {
  Sweep sweep;
  sweep.cases.push_back(phantom_side());
  sweep.catalogue = subset({"035-standard-angled"});
  CatalogueWire sheath = sweep.catalogue.wires.front();
  sheath.name = "14F-sheath";
  sheath.outer_diameter_mm = 4.67;  // wider than the 4 mm stenosis
  sweep.catalogue.wires = {sheath};
  const auto records = run_jobs(sweep, sweep_jobs(sweep), 1);
  ASSERT_EQ(records.size(), 1u);
  const WireRecord& r = records[0];
  EXPECT_TRUE(r.unsuitable);
  EXPECT_FALSE(r.reached);
  EXPECT_EQ(r.block_reason, navigation::to_string(navigation::BlockReason::WireThickerThanLumen));
  EXPECT_EQ(r.substeps, 0) << "not simulated";
  EXPECT_EQ(r.stop_branch, "trunk");
  // The stenosis is at 45% of the trunk: x about 25 mm.
  EXPECT_NEAR(r.stop_position_mm[0], 0.45 * 55, 4.0) << r.outcome;
  EXPECT_NE(r.outcome.find("unsuitable: wire diameter 4.67 mm is not less than the lumen diameter"), std::string::npos)
      << r.outcome;
}

TEST(Select, KeptCommandsReplayToTheSameWire) {
  Sweep sweep;
  sweep.cases.push_back(small_y());
  sweep.catalogue = subset({"035-floppy-angled"});
  const auto records = run_jobs(sweep, sweep_jobs(sweep), 1);
  const WireRecord& r = records.front();
  ASSERT_FALSE(r.commands.empty());
  const auto props = navigation::wire_properties_from_json(r.wire_model_json, "model");
  navigation::NavigationOptions options;
  options.target_branch = r.navigation_target_branch;
  const SelectionCase& c = small_y();
  navigation::Navigator nav(c.wall, c.lumen, &c.centerline, options);
  const Entry e = entry_at_end(c.centerline, c.entry_node);
  const auto replay = navigation::run_script(nav, navigation::make_guidewire(props, e.point_mm, e.direction, 0.0), r.commands);
  ASSERT_EQ(replay.wire.joint_positions_mm.size(), r.wire_before_mm.size());
  for (std::size_t i = 0; i < r.wire_before_mm.size(); ++i)
    EXPECT_EQ(replay.wire.joint_positions_mm[i], r.wire_before_mm[i]) << "joint " << i;
}

TEST(Select, ResultsDoNotDependOnTheThreadCountAndShardsMergeToTheWholeRun) {
  Sweep sweep;
  sweep.cases.push_back(small_y());
  sweep.catalogue = subset({"014-floppy-angled", "035-standard-angled", "035-super-stiff-straight"});
  sweep.variants = {Variant{"l1.5", 1.5}, Variant{"l2", 2.0}};
  const auto jobs = sweep_jobs(sweep);
  ASSERT_EQ(jobs.size(), 6u);
  ResultsFile one{sweep_fingerprint(sweep), {0, 1}, 6, run_jobs(sweep, jobs, 1)};
  ResultsFile two{sweep_fingerprint(sweep), {0, 1}, 6, run_jobs(sweep, jobs, 2)};
  EXPECT_EQ(without_times(one), without_times(two));
  // Shards, through their files.
  std::vector<ResultsFile> shards;
  for (int k = 0; k < 3; ++k) {
    const Shard s{k, 3};
    ResultsFile f{sweep_fingerprint(sweep), s, 6, run_jobs(sweep, shard_jobs(jobs, s), 2)};
    EXPECT_EQ(f.records.size(), 2u);
    shards.push_back(results_from_json(results_to_json(f), "shard" + std::to_string(k)));
  }
  const ResultsFile merged = merge_results({shards[2], shards[0], shards[1]}, {"s2", "s0", "s1"});
  EXPECT_EQ(without_times(merged), without_times(one));
  // The reports are the same too (they never show the polylines; times are zeroed).
  ResultsFile a = merged, b = one;
  for (auto* f : {&a, &b})
    for (auto& r : f->records) r.run_time_s = 0;
  EXPECT_EQ(ranking_csv(a.records), ranking_csv(b.records));
  EXPECT_EQ(report_markdown(a.records, "t"), report_markdown(b.records, "t"));
  EXPECT_EQ(ranking_json(a.records), ranking_json(b.records));
  // Variants differ in the model.
  EXPECT_NE(one.records[0].segment_length_mm, one.records[3].segment_length_mm);

  // Refusals: a missing shard, a shard twice, a shard of another sweep.
  EXPECT_THROW(merge_results({shards[0], shards[1]}, {"s0", "s1"}), InvalidInputError);
  EXPECT_THROW(merge_results({shards[0], shards[1], shards[1]}, {"s0", "s1", "s1b"}), InvalidInputError);
  ResultsFile other = shards[2];
  other.fingerprint = "0000000000000000";
  try {
    merge_results({shards[0], shards[1], other}, {"s0", "s1", "other.json"});
    FAIL() << "merged shards of two sweeps";
  } catch (const InvalidInputError& e) {
    EXPECT_NE(std::string(e.what()).find("other.json: comes from another sweep"), std::string::npos) << e.what();
  }
}

TEST(Select, FingerprintChangesWithWhatDeterminesTheResults) {
  Sweep a;
  a.cases.push_back(small_y());
  a.catalogue = subset({"035-standard-angled"});
  Sweep b = a;
  EXPECT_EQ(sweep_fingerprint(a), sweep_fingerprint(b));
  b.catalogue.wires[0].tip_angle_rad += 0.1;
  EXPECT_NE(sweep_fingerprint(a), sweep_fingerprint(b));
  Sweep c = a;
  c.cases[0].target.tolerance_mm = 3;
  EXPECT_NE(sweep_fingerprint(a), sweep_fingerprint(c));
}

WireRecord synthetic(const std::string& wire, bool reached, double progress, double energy, int contacts, bool unsuitable = false) {
  WireRecord r;
  r.case_name = "c";
  r.variant = "default";
  r.wire = wire;
  r.reached = reached;
  r.route_progress_mm = progress;
  r.bending_after_nmm = energy;
  r.wall_contacts = contacts;
  r.unsuitable = unsuitable;
  r.stop_position_mm = {0, 0, 0};
  return r;
}

TEST(Select, RankingFollowsTheStatedRule) {
  const std::vector<WireRecord> records = {
      synthetic("not-far", false, 40, 0.1, 0),   synthetic("reached-high-energy", true, 100, 5.0, 0),
      synthetic("unsuitable", false, 0, 0, 0, true), synthetic("reached-low-energy-many-contacts", true, 100, 1.0, 9),
      synthetic("reached-low-energy-few-contacts", true, 100, 1.0, 2), synthetic("not-farther", false, 80, 9.0, 5)};
  const auto order = rank(records);
  std::vector<std::string> names;
  for (auto i : order) names.push_back(records[i].wire);
  EXPECT_EQ(names, (std::vector<std::string>{"reached-low-energy-few-contacts", "reached-low-energy-many-contacts",
                                             "reached-high-energy", "not-farther", "not-far", "unsuitable"}));
}

TEST(Select, ShardsAreParsedAndSpreadRoundRobin) {
  EXPECT_EQ(parse_shard("2/5").index, 2);
  EXPECT_EQ(parse_shard("2/5").count, 5);
  for (const char* bad : {"5/5", "-1/3", "1", "a/b", "1/0", "1/2x"}) EXPECT_THROW(parse_shard(bad), InvalidInputError) << bad;
  std::vector<Job> jobs(10);
  for (int i = 0; i < 10; ++i) jobs[i].index = i;
  std::vector<int> seen(10, 0);
  for (int k = 0; k < 3; ++k)
    for (const Job& j : shard_jobs(jobs, {k, 3})) {
      EXPECT_EQ(j.index % 3, k);
      ++seen[j.index];
    }
  for (int n : seen) EXPECT_EQ(n, 1);
}

TEST(Select, BadTargetsFailBeforeAnyWork) {
  Sweep sweep;
  sweep.cases.push_back(small_y());
  sweep.cases[0].target.branch_name = "LCCA";
  sweep.catalogue = subset({"035-standard-angled"});
  EXPECT_THROW(run_jobs(sweep, sweep_jobs(sweep), 2), InvalidInputError);
}

}  // namespace
