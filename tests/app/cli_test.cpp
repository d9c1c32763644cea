// The gwsim program end to end: help, exit codes, error messages that name the file or option,
// no half-written output, and the phantom -> pipeline -> navigate chain on generated data.

#include "run_gwsim.h"
#include "test_support.h"

#include <nlohmann/json.hpp>

#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

namespace fs = std::filesystem;
using nlohmann::json;
using gwsim::test::CliRun;
using gwsim::test::read_json;
using gwsim::test::run_gwsim;

namespace {

std::size_t entries(const fs::path& dir) {
  return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator{}));
}

}  // namespace

TEST(Cli, HelpListsEverySubcommand) {
  const auto dir = gwsim::test::scratch_dir();
  const CliRun r = run_gwsim("--help", dir);
  EXPECT_EQ(r.code, 0);
  for (const char* sub : {"phantom", "segment", "surface", "centerline", "pipeline", "navigate", "demo"}) {
    EXPECT_NE(r.output.find(sub), std::string::npos) << sub;
    EXPECT_EQ(run_gwsim(std::string(sub) + " --help", dir).code, 0) << sub;
  }
}

TEST(Cli, UsageErrorsExitWithTwo) {
  const auto dir = gwsim::test::scratch_dir();
  EXPECT_EQ(run_gwsim("", dir).code, 2);
  EXPECT_EQ(run_gwsim("segment --no-such-option", dir).code, 2);
  const CliRun r = run_gwsim("segment in.mha --out m.mha --connectivity 7", dir);
  EXPECT_EQ(r.code, 2);
}

TEST(Cli, BadInputNamesTheFileAndWritesNothing) {
  const auto dir = gwsim::test::scratch_dir();
  const fs::path missing = dir / "missing.mha";
  CliRun r = run_gwsim("segment '" + missing.string() + "' --out '" + (dir / "mask.mha").string() + "'", dir);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("missing.mha"), std::string::npos) << r.output;

  // A MetaImage whose data is cut short.
  const fs::path truncated = dir / "truncated.mha";
  {
    std::ofstream out(truncated, std::ios::binary);
    out << "ObjectType = Image\nNDims = 3\nDimSize = 10 10 10\nElementSpacing = 1 1 1\nElementType = MET_SHORT\n"
           "ElementDataFile = LOCAL\n";
    out << std::string(100, '\0');
  }
  r = run_gwsim("segment '" + truncated.string() + "' --out '" + (dir / "mask.mha").string() + "'", dir);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("truncated.mha"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "mask.mha"));

  r = run_gwsim("pipeline '" + truncated.string() + "' --out '" + (dir / "out").string() + "'", dir);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_FALSE(fs::exists(dir / "out"));
  EXPECT_EQ(entries(dir), 1u) << "only the input file may remain: no staging folder, no partial output";

  r = run_gwsim("navigate --mesh '" + (dir / "none.stl").string() + "' --mask x.mha --push 5 --entry 0,0,0 --direction 0,0,1 "
            "--out '" + (dir / "nav").string() + "'", dir);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("none.stl"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "nav"));
}

TEST(Cli, PhantomPipelineNavigate) {
  const auto dir = gwsim::test::scratch_dir();
  const fs::path phantom = dir / "phantom", pipeline = dir / "pipeline", nav = dir / "nav";
  CliRun r = run_gwsim("-q phantom --spacing 0.6 --out '" + phantom.string() + "'", dir);
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* f : {"ct/gwsim-stack.json", "ct.mha", "truth-mask.mha", "centerline.json", "centerline.vtp", "phantom.json"})
    EXPECT_TRUE(fs::exists(phantom / f)) << f;

  // A window that selects nothing: a clear error, and no output folder.
  r = run_gwsim("-q pipeline '" + (phantom / "ct").string() + "' --window 5000,6000 --out '" + pipeline.string() + "'", dir);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_FALSE(fs::exists(pipeline));

  r = run_gwsim("-q pipeline '" + (phantom / "ct").string() + "' --out '" + pipeline.string() + "' --truth-mask '" +
                (phantom / "truth-mask.mha").string() + "' --reference-centerline '" +
                (phantom / "centerline.json").string() + "'",
            dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const json s = read_json(pipeline / "summary.json");
  EXPECT_GE(s["segmentation"]["dice_vs_reference"].get<double>(), 0.9);
  EXPECT_TRUE(s["surface"]["watertight"].get<bool>());
  EXPECT_TRUE(s["surface"]["consistently_oriented"].get<bool>());
  EXPECT_EQ(s["centerline"]["bifurcations"].get<int>(), 1);
  EXPECT_EQ(s["centerline"]["ends"].get<int>(), 3);
  EXPECT_LT(s["centerline"]["distance_to_reference_mm"]["mean"].get<double>(), 0.6);
  for (const char* stage : {"read", "segment", "surface", "centerline"}) EXPECT_TRUE(s["timings_s"].contains(stage));
  for (const char* f : {"mask.mha", "surface.stl", "surface.vtp", "centerline.vtp", "centerline.json"})
    EXPECT_TRUE(fs::exists(pipeline / f)) << f;

  // Enter the trunk at its first axis point, along the axis.
  const json model = read_json(phantom / "phantom.json")["model"];
  const auto& axis = model["branches"][0]["axis_mm"];
  std::ostringstream entry, direction;
  entry << axis[2][0].get<double>() << "," << axis[2][1].get<double>() << "," << axis[2][2].get<double>();
  direction << axis[3][0].get<double>() - axis[2][0].get<double>() << ","
            << axis[3][1].get<double>() - axis[2][1].get<double>() << ","
            << axis[3][2].get<double>() - axis[2][2].get<double>();
  r = run_gwsim("-q navigate --case '" + pipeline.string() + "' --entry " + entry.str() + " --direction " + direction.str() +
                " --push 30 --segments 40 --segment-length 1.5 --radius 0.4 --no-render --out '" + nav.string() + "'",
            dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const json n = read_json(nav / "summary.json");
  EXPECT_GT(n["reached_depth_mm"].get<double>(), 10.0);
  EXPECT_EQ(n["counts"]["exact_collisions_after"].get<int>(), 0);
  for (const char* f : {"steps.csv", "joints.csv", "steps.json", "wire.vtp", "wire.json"})
    EXPECT_TRUE(fs::exists(nav / f)) << f;
}
