// `gwsim navigate` on the vmtk aorta: from the aortic inlet into each iliac branch, with an
// angled tip twisted at the bifurcation, as on the command line a user would do it.

#include "run_gwsim.h"
#include "test_support.h"

#include <nlohmann/json.hpp>

#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <iostream>

namespace fs = std::filesystem;
using nlohmann::json;
using gwsim::test::read_json;

namespace {
/// Runs gwsim quietly (its output captured in `dir`) and returns its exit code.
int run(const std::string& args, const fs::path& dir) { return gwsim::test::run_gwsim("-q " + args, dir).code; }
}  // namespace


TEST(VmtkNavigation, AngledTipEntersEachIliacBranch) {
  GWSIM_REQUIRE_SHARED(surface, "vmtk-aorta/aorta-surface.stl");
  GWSIM_REQUIRE_SHARED(levelset, "vmtk-aorta/aorta-final-levelset.mha");
  const auto dir = gwsim::test::scratch_dir();
  const fs::path centerline = dir / "centerline.json";
  ASSERT_EQ(run("centerline '" + surface.string() + "' --input-frame ras --out '" + centerline.string() + "'", dir), 0);
  const json c = read_json(centerline);
  ASSERT_EQ(c["end_nodes"].size(), 3u);
  ASSERT_EQ(c["bifurcation_nodes"].size(), 1u);
  // The inlet is the end whose branch is widest (the aorta); the other two are the iliacs.
  auto mean_radius = [&](const json& branch) {
    double sum = 0;
    for (int n : branch["nodes"]) sum += c["nodes"][n]["radius_mm"].get<double>();
    return sum / static_cast<double>(branch["nodes"].size());
  };
  int aorta = 0;
  for (int b = 1; b < 3; ++b)
    if (mean_radius(c["branches"][b]) > mean_radius(c["branches"][aorta])) aorta = b;
  const int bifurcation = c["bifurcation_nodes"][0];
  const auto& ab = c["branches"][aorta]["nodes"];
  const int inlet = ab.front().get<int>() == bifurcation ? ab.back().get<int>() : ab.front().get<int>();
  const auto& bif = c["nodes"][bifurcation]["position_mm"];
  const fs::path wire = dir / "wire.json";
  std::ofstream(wire) << R"({"segment_length_mm": 2, "radius_mm": 0.45, "theta_max_deg": 30, "segment_count": 80,
                             "tip": {"shape": "angled", "angle_deg": 45, "segments": 3}})";

  for (int target = 0; target < 3; ++target) {
    if (target == aorta) continue;
    bool entered = false;
    int twist_used = -1;
    double depth = 0, past_fork = 0;
    for (int twist : {0, 90, 180, 270}) {
      const fs::path script = dir / "script.txt";
      std::ofstream(script) << "push 45\ntwist " << twist << "deg\npush 40\n";
      const fs::path out = dir / ("nav-" + std::to_string(target) + "-" + std::to_string(twist));
      ASSERT_EQ(run("navigate --mesh '" + surface.string() + "' --input-frame ras --mask '" + levelset.string() +
                    "' --mask-rule levelset --centerline '" + centerline.string() + "' --entry-end " +
                    std::to_string(inlet) + " --wire '" + wire.string() + "' --script '" + script.string() +
                    "' --target-branch " + std::to_string(target) + " --no-render --out '" + out.string() + "'", dir),
                0);
      const json s = read_json(out / "summary.json");
      // Never inside the wall, whatever the outcome.
      ASSERT_EQ(s["counts"]["exact_collisions_after"].get<int>(), 0);
      EXPECT_LE(s["max_bend_deg"].get<double>(), 30.0 + 1e-6);
      double d = 0;
      for (int a = 0; a < 3; ++a) {
        const double x = s["tip_mm"][a].get<double>() - bif[a].get<double>();
        d += x * x;
      }
      if (s["tip_nearest_branch"].get<int>() == target && std::sqrt(d) > 10.0) {
        entered = true;
        twist_used = twist;
        depth = s["reached_depth_mm"].get<double>();
        past_fork = std::sqrt(d);
        break;
      }
    }
    std::cout << "iliac branch " << target << ": " << (entered ? "entered" : "not entered") << " with twist "
              << twist_used << " deg, depth " << depth << " mm, tip " << past_fork << " mm past the bifurcation\n";
    EXPECT_TRUE(entered) << "iliac branch " << target;
  }
}
