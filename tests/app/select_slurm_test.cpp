// A sweep run for real on Slurm: a one-node cluster on this machine (tools/slurm/local-cluster:
// its own munge, slurmctld and slurmd), the sweep submitted as a job array plus a merge job
// (tools/slurm/submit-select-sweep), and the merged result compared with one process's.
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

#include <cstdio>
#include <fstream>
#include <numbers>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace gwsim;

namespace {

std::string shell_output(const std::string& command, int* code) {
  std::string out;
  FILE* p = popen(command.c_str(), "r");
  if (!p) return out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int status = pclose(p);
  *code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

std::string missing_slurm() {
  if (geteuid() != 0) return "not root (slurmd runs jobs as their user)";
  for (const char* p : {"munged", "mungekey", "slurmctld", "slurmd", "sbatch", "sinfo"}) {
    int code = 0;
    shell_output(std::string("command -v ") + p + " >/dev/null 2>&1", &code);
    if (code != 0) return std::string(p) + " not found (tools/install-deps installs slurmctld slurmd slurm-client munge)";
  }
  return "";
}

/// Starts the local cluster; stops it when destroyed, whatever the test did.
struct LocalCluster {
  std::string tools = std::string(GWSIM_SOURCE_DIR) + "/tools/slurm";
  std::string dir;
  std::string error;
  LocalCluster() {
    int code = 0;
    const std::string out = shell_output("'" + tools + "/local-cluster' start 2>&1", &code);
    if (code == 0) {
      dir = out.substr(0, out.find('\n'));
    } else {
      error = out;
    }
  }
  ~LocalCluster() {
    if (dir.empty()) return;
    int code = 0;
    shell_output("'" + tools + "/local-cluster' stop '" + dir + "' 2>&1", &code);
  }
  std::string env() const { return "SLURM_CONF='" + dir + "/slurm.conf' GWSIM='" + std::string(GWSIM_BINARY) + "' "; }
};


TEST(SelectSlurm, AJobArraySweepMergesToTheSingleProcessResult) {
  const std::string why = missing_slurm();
  if (!why.empty()) GTEST_SKIP() << "no local Slurm cluster: " << why;
  const auto dir = test::scratch_dir();
  // The vessel: a short Y, written as a user's files.
  const auto model = segmentation::y_bifurcation(25.0, 20.0, 35 * std::numbers::pi / 180, 3.0, 2.2);
  geometry::write_mesh(dir / "surface.ply", test::sdf_tube_mesh(model, 0.35));
  segmentation::write_metaimage(dir / "mask.mha", segmentation::rasterize(model, segmentation::grid_for(model, 0.3, 2.0)));
  const Centerline c = model.centerline();
  geometry::write_centerline(dir / "centerline.json", c);
  int entry = -1;
  for (int e : c.end_nodes())
    if (entry < 0 || c.nodes[e].position_mm.z() < c.nodes[entry].position_mm.z()) entry = e;
  const fs::path sweep = dir / "sweep.json";
  json cases = json::array();
  for (const char* target : {"left", "right"})
    cases.push_back({{"name", std::string("y-") + target},
                     {"mesh", "surface.ply"},
                     {"mask", "mask.mha"},
                     {"centerline", "centerline.json"},
                     {"entry_end", entry},
                     {"target_branch", target}});
  std::ofstream(sweep) << json{{"format", "gwsim-selection-sweep"},
                               {"wires", {"014-floppy-angled", "035-standard-angled", "035-super-stiff-straight"}},
                               {"cases", cases}}
                              .dump(1);

  LocalCluster cluster;
  ASSERT_FALSE(cluster.dir.empty()) << "the local cluster did not start:\n" << cluster.error;
  int code = 0;
  const fs::path out = dir / "slurm";
  const std::string log = shell_output(cluster.env() + "'" + cluster.tools + "/submit-select-sweep' --wait 3 '" +
                                           sweep.string() + "' '" + out.string() + "' --no-render 2>&1",
                                       &code);
  ASSERT_EQ(code, 0) << log;
  EXPECT_NE(log.find("array job"), std::string::npos) << log;
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(fs::exists(out / ("shard-" + std::to_string(k)) / "results.json")) << k;
  // Each array task ran as shard K/3 of the same sweep.
  const json s1 = test::read_json(out / "shard-1" / "summary.json");
  EXPECT_EQ(s1["shard"], json::array({1, 3}));
  EXPECT_EQ(s1["jobs"].get<int>(), 2);

  const fs::path one = dir / "one";
  const auto single = test::run_gwsim("-q select --sweep '" + sweep.string() + "' --no-render --out '" + one.string() + "'", dir);
  ASSERT_EQ(single.code, 0) << single.output;
  json a = test::read_json(one / "results.json"), b = test::read_json(out / "merged" / "results.json");
  a["shard"] = b["shard"] = nullptr;
  EXPECT_EQ(test::without_times(a), test::without_times(b));
  EXPECT_EQ(test::without_times(test::read_json(one / "ranking.json")), test::without_times(test::read_json(out / "merged" / "ranking.json")));
  EXPECT_EQ(test::expect_consistent_report(out / "merged"), 6);
}

}  // namespace
