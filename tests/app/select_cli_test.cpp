// `gwsim select` on analytic vessels written to files as a user would have them: ranking,
// renders, replayable scripts, refusals, and shards merged into the single run's report.
#include <gwsim/geometry/centerline_io.h>
#include <gwsim/geometry/mesh_io.h>
#include <gwsim/segmentation/image_io.h>
#include <gwsim/segmentation/phantom.h>

#include "run_gwsim.h"
#include "select_checks.h"
#include "test_support.h"
#include "tube_mesh.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <numbers>
#include <regex>
#include <sstream>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace gwsim;

namespace {

struct CaseFiles {
  fs::path mesh, mask, centerline;
  int entry_end = -1;
  std::string args() const {
    return "--mesh '" + mesh.string() + "' --mask '" + mask.string() + "' --centerline '" + centerline.string() + "'";
  }
};

CaseFiles write_case(const segmentation::TubeModel& model, const fs::path& dir) {
  fs::create_directories(dir);
  CaseFiles f{dir / "surface.stl", dir / "mask.mha", dir / "centerline.json"};
  geometry::MeshWriteOptions mo;
  geometry::write_mesh(dir / "surface.ply", test::sdf_tube_mesh(model, 0.35), mo);  // doubles: exact
  f.mesh = dir / "surface.ply";
  segmentation::write_metaimage(f.mask, segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0)));
  const Centerline c = model.centerline();
  geometry::write_centerline(f.centerline, c);
  const Eigen::Vector3d start = model.branches.front().axis_mm.front();
  for (int e : c.end_nodes())
    if (f.entry_end < 0 || (c.nodes[e].position_mm - start).norm() < (c.nodes[f.entry_end].position_mm - start).norm())
      f.entry_end = e;
  return f;
}

// Written once per process, outside the tests' scratch folders (which each test empties).
fs::path fixture_dir(const std::string& name) {
  static const fs::path root = [] {
    const fs::path r = fs::temp_directory_path() / "gwsim-tests" / ("select-cli-fixtures-" + std::to_string(::getpid()));
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(fs::temp_directory_path() / "gwsim-tests" / ("select-cli-fixtures-" + std::to_string(::getpid())), ec);
    });
    return r;
  }();
  const fs::path dir = root / name;
  fs::remove_all(dir);
  return dir;
}
const CaseFiles& phantom() {
  static const CaseFiles f = write_case(segmentation::paper_phantom(), fixture_dir("phantom"));
  return f;
}
const CaseFiles& small_y() {
  static const CaseFiles f =
      write_case(segmentation::y_bifurcation(25.0, 20.0, 35 * std::numbers::pi / 180, 3.0, 2.2), fixture_dir("y"));
  return f;
}

test::CliRun gwsim(const std::string& args, const fs::path& dir) { return test::run_gwsim(args, dir); }

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// Drops what varies from run to run: the CSV's last column, the Markdown table's time column.
std::string csv_without_times(const std::string& csv) { return std::regex_replace(csv, std::regex(",[^,\n]*\n"), "\n"); }
std::string md_without_times(const std::string& md) { return std::regex_replace(md, std::regex(" [0-9.]+ \\|\n"), " |\n"); }

TEST(SelectCli, RanksTheCatalogueOnThePhantomAndEveryRunReplays) {
  const auto dir = test::scratch_dir();
  const auto out = dir / "select";
  const auto run = gwsim("select " + phantom().args() + " --entry-end " + std::to_string(phantom().entry_end) +
                             " --target-branch side --wires 014-floppy-angled,035-super-stiff-straight,035-standard-j3"
                             " --threads 2 --out '" + out.string() + "'",
                         dir);
  ASSERT_EQ(run.code, 0) << run.output;
  EXPECT_NE(run.output.find("of 3 wire runs reached the target"), std::string::npos) << run.output;
  EXPECT_EQ(test::expect_consistent_report(out), 3);
  const json ranking = test::read_json(out / "ranking.json");
  const auto& list = ranking["groups"][0]["ranking"];
  EXPECT_EQ(list[0]["wire"], "014-floppy-angled");
  EXPECT_TRUE(list[0]["reached"].get<bool>());
  for (const auto& r : list) {
    if (r["wire"] == "035-super-stiff-straight") {
      EXPECT_FALSE(r["reached"].get<bool>()) << r["outcome"];
    }
  }
  // A render per wire (when GL is there), named in the report.
  const std::string md = read_text(out / "report.md");
  EXPECT_NE(md.find("Ranking rule: wires that reach the target first"), std::string::npos);
  const json summary = test::read_json(out / "summary.json");
  if (!summary.contains("render")) {
    for (const auto& r : list) {
      EXPECT_TRUE(fs::exists(out / r["render"].get<std::string>())) << r["render"];
      EXPECT_NE(md.find(r["render"].get<std::string>()), std::string::npos);
    }
  }
  // Consistent with its run: `gwsim navigate` replays each kept insertion to the same wire.
  const std::string case_args = phantom().args() + " --entry-end " + std::to_string(phantom().entry_end);
  for (int job = 0; job < 3; ++job) test::expect_replay_matches(out, job, case_args, dir);
}

TEST(SelectCli, RefusesBadInputNamingTheOptionAndWritesNothing) {
  const auto dir = test::scratch_dir();
  const auto out = dir / "out";
  const std::string base = small_y().args() + " --entry-end " + std::to_string(small_y().entry_end) + " --out '" + out.string() + "'";
  struct Case {
    std::string args, expect;
  };
  std::ofstream(dir / "bad.json") << R"({"wires": [{"name": "x", "diameter_in": 0.035, "stiffness": "rubbery"}]})";
  for (const Case& c : std::vector<Case>{
           {"--wires no-such-wire", "--wires: \"no-such-wire\" is not in"},
           {"--catalogue '" + (dir / "bad.json").string() + "'", "bad.json: wires[0].stiffness"},
           {"--catalogue '" + (dir / "absent.json").string() + "'", "absent.json"},
           {"--target-branch LCCA", "no centerline branch is named \"LCCA\" (names: trunk, left, right)"},
           {"--shard 2/2", "--shard: \"2/2\""},
           {"--target-end 0 --target-branch left", "give one of --target-end, --target-branch, --target-point"},
       }) {
    const auto run = gwsim("select " + base + " " + c.args, dir);
    EXPECT_NE(run.code, 0) << c.args;
    EXPECT_LE(run.code, 3) << c.args << ": " << run.output;
    EXPECT_NE(run.output.find(c.expect), std::string::npos) << c.args << ": " << run.output;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
  const auto no_centerline = gwsim("select --mesh '" + small_y().mesh.string() + "' --mask '" + small_y().mask.string() +
                                       "' --entry-end 0 --out '" + out.string() + "'",
                                   dir);
  EXPECT_EQ(no_centerline.code, 2);
  EXPECT_NE(no_centerline.output.find("--centerline"), std::string::npos) << no_centerline.output;
  const auto merge_nothing = gwsim("select merge --out '" + out.string() + "' '" + dir.string() + "'", dir);
  EXPECT_EQ(merge_nothing.code, 2);
  EXPECT_NE(merge_nothing.output.find("no results.json"), std::string::npos) << merge_nothing.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(SelectCli, ShardsMergeIntoTheReportOfOneRun) {
  const auto dir = test::scratch_dir();
  const fs::path sweep = dir / "sweep.json";
  std::ofstream(sweep) << json{{"format", "gwsim-selection-sweep"},
                               {"wires", {"014-floppy-angled", "035-standard-angled", "035-super-stiff-straight"}},
                               {"cases",
                                {{{"name", "y-right"},
                                  {"mesh", small_y().mesh.string()},
                                  {"mask", small_y().mask.string()},
                                  {"centerline", small_y().centerline.string()},
                                  {"entry_end", small_y().entry_end},
                                  {"target_branch", "right"}},
                                 {{"name", "y-left"},
                                  {"mesh", small_y().mesh.string()},
                                  {"mask", small_y().mask.string()},
                                  {"centerline", small_y().centerline.string()},
                                  {"entry_end", small_y().entry_end},
                                  {"target_branch", "left"}}}}}
                              .dump(1);
  const auto one = dir / "one";
  auto r = gwsim("-q select --sweep '" + sweep.string() + "' --threads 2 --out '" + one.string() + "'", dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(test::expect_consistent_report(one), 6);
  std::string merge_args;
  for (int k = 0; k < 4; ++k) {
    const auto shard = dir / ("shard-" + std::to_string(k));
    r = gwsim("-q select --sweep '" + sweep.string() + "' --shard " + std::to_string(k) + "/4 --threads 1 --no-render --out '" +
                  shard.string() + "'",
              dir);
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_FALSE(fs::exists(shard / "report.md")) << "a shard alone has no report";
    merge_args += " '" + shard.string() + "'";
  }
  // A shard missing: refused.
  const auto merged = dir / "merged";
  r = gwsim("-q select merge --out '" + merged.string() + "' '" + (dir / "shard-0").string() + "'", dir);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("shard 1/4 is missing"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(merged));
  r = gwsim("-q select merge --out '" + merged.string() + "'" + merge_args, dir);
  ASSERT_EQ(r.code, 0) << r.output;
  // Same records, ranking and report as the single run (renders aside: the shards had none).
  json a = test::read_json(one / "results.json"), b = test::read_json(merged / "results.json");
  for (auto* j : {&a, &b}) {
    (*j)["shard"] = nullptr;
    for (auto& rec : (*j)["records"]) rec["render"] = "";
  }
  EXPECT_EQ(test::without_times(a), test::without_times(b));
  json ra = test::read_json(one / "ranking.json"), rb = test::read_json(merged / "ranking.json");
  for (auto* j : {&ra, &rb})
    for (auto& g : (*j)["groups"])
      for (auto& rec : g["ranking"]) rec["render"] = "";
  EXPECT_EQ(test::without_times(ra), test::without_times(rb));
  EXPECT_EQ(csv_without_times(read_text(one / "ranking.csv")), csv_without_times(read_text(merged / "ranking.csv")));
  std::string md_one = md_without_times(read_text(one / "report.md"));
  md_one = std::regex_replace(md_one, std::regex("!\\[[^\n]*\\]\\([^)]*\\)\n"), "");
  EXPECT_EQ(md_one, md_without_times(read_text(merged / "report.md")));
  EXPECT_TRUE(fs::exists(merged / "scripts"));
}

}  // namespace
