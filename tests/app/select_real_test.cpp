// `gwsim select` on the real vessels of ../shared/data (skipped when absent): the vmtk abdominal
// aorta into each iliac branch, and the stEVE aortic arch from the descending aorta into the
// carotids named by its 3D Slicer curves. The report must be produced, every wire's verdict
// consistent with its run (replayed with `gwsim navigate`), the ranking by the stated rule.
#include "run_gwsim.h"
#include "select_checks.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <fstream>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

double mean_radius(const json& c, const json& branch) {
  double sum = 0;
  for (int n : branch["nodes"]) sum += c["nodes"][n]["radius_mm"].get<double>();
  return sum / static_cast<double>(branch["nodes"].size());
}

TEST(SelectReal, VmtkAortaIntoEachIliac) {
  GWSIM_REQUIRE_SHARED(surface, "vmtk-aorta/aorta-surface.stl");
  GWSIM_REQUIRE_SHARED(levelset, "vmtk-aorta/aorta-final-levelset.mha");
  const auto dir = gwsim::test::scratch_dir();
  const fs::path centerline = dir / "centerline.json";
  auto r = gwsim::test::run_gwsim("-q centerline '" + surface.string() + "' --input-frame ras --out '" + centerline.string() + "'", dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const json c = gwsim::test::read_json(centerline);
  ASSERT_EQ(c["end_nodes"].size(), 3u);
  // The inlet is the end of the widest branch (the aorta); the other two ends are the iliacs.
  int aorta = 0;
  for (int b = 1; b < 3; ++b)
    if (mean_radius(c, c["branches"][b]) > mean_radius(c, c["branches"][aorta])) aorta = b;
  const int fork = c["bifurcation_nodes"][0];
  const auto& ab = c["branches"][aorta]["nodes"];
  const int inlet = ab.front().get<int>() == fork ? ab.back().get<int>() : ab.front().get<int>();
  const std::string case_args = "--mesh '" + surface.string() + "' --input-frame ras --mask '" + levelset.string() +
                                "' --mask-rule levelset --centerline '" + centerline.string() + "'";
  int reached = 0;
  for (int e : c["end_nodes"]) {
    if (e == inlet) continue;
    const auto out = dir / ("iliac-" + std::to_string(e));
    r = gwsim::test::run_gwsim("-q select " + case_args + " --entry-end " + std::to_string(inlet) + " --target-end " +
                                   std::to_string(e) +
                                   " --wires 014-floppy-angled,035-standard-angled,035-super-stiff-straight,035-standard-j3"
                                   " --threads 2 --out '" + out.string() + "'",
                               dir);
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_EQ(gwsim::test::expect_consistent_report(out), 4);
    const json ranking = gwsim::test::read_json(out / "ranking.json");
    for (const auto& rec : ranking["groups"][0]["ranking"]) reached += rec["reached"].get<bool>() ? 1 : 0;
    for (int job = 0; job < 4; ++job) gwsim::test::expect_replay_matches(out, job, case_args + " --entry-end " + std::to_string(inlet), dir);
  }
  // An angled 0.035" wire is the clinical standard here: both iliacs are reachable by some wire.
  EXPECT_GE(reached, 2);
}

TEST(SelectReal, SteveArchFromTheDescendingAortaIntoTheCarotids) {
  GWSIM_REQUIRE_SHARED(obj, "steve-arch/vessel_architecture_collision.obj");
  GWSIM_REQUIRE_SHARED(lcca, "steve-arch/centerlines/Centerline curve - LCCA.mrk.json");
  GWSIM_REQUIRE_SHARED(rcca, "steve-arch/centerlines/Centerline curve - RCCA.mrk.json");
  const auto dir = gwsim::test::scratch_dir();
  const fs::path centerline = dir / "centerline.json";
  auto r = gwsim::test::run_gwsim("-q centerline '" + obj.string() + "' --out '" + centerline.string() + "'", dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const json c = gwsim::test::read_json(centerline);
  // The descending aorta's end: the end node farthest (in x, the body axis of this model) from
  // the head, where the carotid curves end.
  const json curve = gwsim::test::read_json(lcca);
  const double head_x = curve["markups"][0]["controlPoints"].back()["position"][0].get<double>();
  int entry = -1;
  double best = -1;
  for (int e : c["end_nodes"]) {
    const double d = std::abs(c["nodes"][e]["position_mm"][0].get<double>() - head_x);
    if (d > best) best = d, entry = e;
  }
  ASSERT_GE(entry, 0);
  const std::string case_args = "--mesh '" + obj.string() + "' --centerline '" + centerline.string() + "'";
  const fs::path sweep = dir / "sweep.json";
  json cases = json::array();
  for (const auto& [name, file] : {std::pair<std::string, fs::path>{"LCCA", lcca}, {"RCCA", rcca}})
    cases.push_back({{"name", "steve-" + name},
                     {"mesh", obj.string()},
                     {"centerline", centerline.string()},
                     {"entry_end", entry},
                     {"target_curve", file.string()}});
  std::ofstream(sweep) << json{{"format", "gwsim-selection-sweep"},
                               {"wires", {"035-floppy-angled", "035-standard-angled", "035-super-stiff-straight"}},
                               {"cases", cases}}
                              .dump(1);
  const auto out = dir / "select";
  r = gwsim::test::run_gwsim("-q select --sweep '" + sweep.string() + "' --threads 2 --out '" + out.string() + "'", dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(gwsim::test::expect_consistent_report(out), 6);
  const json ranking = gwsim::test::read_json(out / "ranking.json");
  ASSERT_EQ(ranking["groups"].size(), 2u);
  for (const auto& g : ranking["groups"]) {
    EXPECT_NE(g["target"].get<std::string>().find("CCA"), std::string::npos) << "the curve is the target branch";
    for (const auto& rec : g["ranking"]) std::printf("steve %s: %s: %s\n", g["case"].get<std::string>().c_str(),
                                                     rec["wire"].get<std::string>().c_str(), rec["outcome"].get<std::string>().c_str());
  }
  // The same wire replays to the same place. (Replays need the curve attached: the records of
  // the first case run on its augmented centerline, which `gwsim navigate` cannot build; the
  // vmtk test replays through navigate, here the script and wire files must at least exist.)
  for (const auto& g : ranking["groups"])
    for (const auto& rec : g["ranking"]) {
      const std::string stem = g["case"].get<std::string>() + "-" + rec["wire"].get<std::string>();
      EXPECT_TRUE(fs::exists(out / "scripts" / (stem + ".script.json"))) << stem;
      EXPECT_TRUE(fs::exists(out / "scripts" / (stem + ".wire.json"))) << stem;
    }
}

}  // namespace
