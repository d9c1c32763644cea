// `gwsim reproduce`: the paper's qualitative findings (section 2) on the generated phantom and on
// the shared-data vessels, the outputs it promises, and its refusals. Runs the built binary
// (GWSIM_BINARY).
//
// Findings checked (Zhou et al. 2010, Tables 2-3 and Figs. 9-10): the energy after the home-spring
// relaxation is never above the energy before it (strictly below wherever the wire bends), and
// the wire's behaviour depends on the strength theta_max and the segment length l.

#include "run_gwsim.h"
#include "test_support.h"

#include <nlohmann/json.hpp>

#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace fs = std::filesystem;
using nlohmann::json;
using gwsim::test::CliRun;
using gwsim::test::read_json;
using gwsim::test::run_gwsim;

namespace {


std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

double max_gap(const json& a, const json& b) {
  double gap = 0;
  const std::size_t n = std::min(a.size(), b.size());
  for (std::size_t i = 0; i < n; ++i) {
    double d2 = 0;
    for (int k = 0; k < 3; ++k) d2 += std::pow(a[i][k].get<double>() - b[i][k].get<double>(), 2);
    gap = std::max(gap, std::sqrt(d2));
  }
  return gap;
}

/// Folder entries whose name starts with `prefix` (staging leftovers).
int entries_starting_with(const fs::path& dir, const std::string& prefix) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.path().filename().string().rfind(prefix, 0) == 0 ? 1 : 0;
  return n;
}

}  // namespace

TEST(Reproduce, GeneratedPhantomShowsThePapersFindings) {
  const auto dir = gwsim::test::scratch_dir();
  const fs::path empty_data = dir / "no-data";
  fs::create_directories(empty_data);
  const fs::path out = dir / "repro";
  // vmtk is asked for but its data is absent here: skipped with a message, not a failure.
  const CliRun r = run_gwsim("-q reproduce --quick --cases generated,vmtk --data '" + empty_data.string() +
                                 "' --out '" + out.string() + "'",
                             dir);
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* f : {"table2.csv", "table2.md", "table3.csv", "table3.md", "runs.csv", "wires.json", "timings.json",
                        "timings.md", "summary.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_EQ(entries_starting_with(dir, ".repro.partial"), 0);

  const json summary = read_json(out / "summary.json");
  ASSERT_EQ(summary["cases"].size(), 1u);
  ASSERT_EQ(summary["skipped"].size(), 1u);
  EXPECT_EQ(summary["skipped"][0]["case"], "vmtk");
  EXPECT_NE(summary["skipped"][0]["reason"].get<std::string>().find("data absent"), std::string::npos);
  EXPECT_NE(read_text(out / "table3.md").find("skipped"), std::string::npos);

  const json& c = summary["cases"][0];
  EXPECT_EQ(c["case"], "generated");
  const json& configs = c["configs"];
  ASSERT_EQ(configs.size(), 9u);  // theta_max {10, 20, 30} x l {1, 2, 3}
  std::set<std::pair<double, double>> grid;
  for (const auto& j : configs) {
    const double theta = j["theta_max_deg"], l = j["segment_length_mm"];
    grid.insert({theta, l});
    const double before = j["energy_before_nmm"], after = j["energy_after_nmm"];
    SCOPED_TRACE("theta_max " + std::to_string(theta) + " deg, l " + std::to_string(l) + " mm");
    // The wire went in and bends (the phantom is curved and has a stenosis).
    EXPECT_GT(j["reached_depth_mm"].get<double>(), 20.0);
    EXPECT_LE(j["reached_depth_mm"].get<double>(), 49.0 * l + 1e-9);  // N - 1 segments at most past P0
    EXPECT_GT(before, 1e-6);
    // Relaxation lowers the energy (strictly: the wire bends in every configuration).
    EXPECT_LE(after, before);
    EXPECT_LT(after, before);
    EXPECT_LE(j["bending_energy_after_nmm"].get<double>(), j["bending_energy_before_nmm"].get<double>() + 1e-12);
    // ... and keeps the wire valid: in the lumen, within theta_max, rigid segments. In the lumen
    // also as sampled every micrometre: at most the wall tolerance past r (RelaxOptions).
    EXPECT_LE(j["relax"]["max_wall_violation_mm"].get<double>(), 1e-3);
    EXPECT_LE(j["relax"]["fine_wall_violation_mm"].get<double>(), 1e-5);
    EXPECT_LE(j["relax"]["max_angle_violation_rad"].get<double>(), 1e-6);
    EXPECT_LE(j["relax"]["max_length_error"].get<double>(), 1e-6);
    EXPECT_GT(j["relax"]["iterations"].get<int>(), 0);
    // The navigator leaves a wire the relaxation finds inside the lumen (its rounded tip).
    EXPECT_TRUE(j["relax"]["start_feasible"].get<bool>());
  }
  EXPECT_EQ(grid.size(), 9u);
  EXPECT_EQ(c["findings"]["bent_but_already_stationary"].get<int>(), 0);

  // The wires themselves: segment lengths l before and after, proximal end held.
  const json wires = read_json(out / "wires.json")["generated"];
  ASSERT_EQ(wires.size(), 9u);
  std::map<std::pair<double, double>, json> before_by_config;
  for (const auto& w : wires) {
    const double l = w["segment_length_mm"];
    const json& b = w["joints_before_mm"];
    const json& a = w["joints_after_mm"];
    ASSERT_EQ(b.size(), 51u);
    ASSERT_EQ(a.size(), 51u);
    for (std::size_t i = 0; i + 1 < a.size(); ++i) {
      double d2 = 0;
      for (int k = 0; k < 3; ++k) d2 += std::pow(a[i + 1][k].get<double>() - a[i][k].get<double>(), 2);
      EXPECT_NEAR(std::sqrt(d2), l, 1e-6 * l) << "relaxed segment " << i;
    }
    double p0 = 0;
    for (int k = 0; k < 3; ++k) p0 += std::abs(a[0][k].get<double>() - b[0][k].get<double>());
    EXPECT_LT(p0, 1e-9);
    // Relaxation moved the wire (it is not a no-op).
    EXPECT_GT(max_gap(a, b), 0.1);
    before_by_config[{w["theta_max_deg"].get<double>(), l}] = b;
  }

  // Behaviour depends on theta_max (same l) and on l (same theta_max): different shapes and energies.
  for (double l : {1.0, 2.0, 3.0}) {
    EXPECT_GT(max_gap(before_by_config[{10.0, l}], before_by_config[{30.0, l}]), 0.5) << "l " << l;
  }
  std::map<std::pair<double, double>, double> energy;
  for (const auto& j : configs) energy[{j["theta_max_deg"].get<double>(), j["segment_length_mm"].get<double>()}] = j["energy_before_nmm"];
  auto e = [&](double theta, double l) { return energy[std::make_pair(theta, l)]; };
  for (double theta : {10.0, 20.0, 30.0}) {
    EXPECT_NE(e(theta, 1.0), e(theta, 3.0)) << "theta " << theta;
    // A longer segment reaches deeper with the same N (wire length N l).
    double depth1 = 0, depth3 = 0;
    for (const auto& j : configs)
      if (j["theta_max_deg"] == theta) {
        if (j["segment_length_mm"] == 1.0) depth1 = j["reached_depth_mm"];
        if (j["segment_length_mm"] == 3.0) depth3 = j["reached_depth_mm"];
      }
    EXPECT_GT(depth3, depth1) << "theta " << theta;
  }
  for (double l : {1.0, 2.0, 3.0}) EXPECT_NE(e(10.0, l), e(30.0, l)) << "l " << l;
  EXPECT_TRUE(summary["findings"]["energy_after_le_before_everywhere"].get<bool>());
  EXPECT_TRUE(summary["findings"]["energy_strictly_lower_where_bent"].get<bool>());
  EXPECT_TRUE(summary["findings"]["behaviour_depends_on_theta_max_and_l"].get<bool>());

  // Table 2 lists the same numbers.
  std::istringstream csv(read_text(out / "table2.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.rfind("case,theta_max_deg,segment_length_mm", 0), 0u);
  int rows = 0;
  while (std::getline(csv, line)) rows += line.rfind("generated,", 0) == 0 ? 1 : 0;
  EXPECT_EQ(rows, 9);
  const std::string md = read_text(out / "table2.md");
  EXPECT_NE(md.find("| 20° | 2 |"), std::string::npos);

  // Timings: one entry per case with the three measured costs, next to the paper's figures.
  const json timings = read_json(out / "timings.json");
  ASSERT_EQ(timings["cases"].size(), 1u);
  const json& t = timings["cases"][0];
  EXPECT_GT(t["collision_query_cpu"]["queries"].get<int>(), 0);
  EXPECT_GT(t["collision_query_cpu"]["ms_per_query"].get<double>(), 0.0);
  EXPECT_GT(t["cancellation"]["cancellations"].get<int>(), 0);
  EXPECT_GT(t["relaxation"]["ms_max"].get<double>(), 0.0);
  EXPECT_EQ(timings["paper"]["collision_cancellation_ms"], "about 50");

  // Figure 9: written when GL is available, otherwise the summary says why not.
  const std::string fig = summary["figures"]["generated"];
  if (fig.rfind("skipped", 0) != 0) {
    EXPECT_TRUE(fs::exists(out / fig)) << fig;
  }
}

// The shared-data cases (BeamAdapter phantom, Table 2; vmtk aorta, Table 3) on a wider grid than
// the default, and the same numbers whichever case runs first (the centerline of the BeamAdapter
// phantom once depended on what the process had done before).
TEST(Reproduce, RealVesselsShowThePapersFindingsWhateverRanBefore) {
  GWSIM_REQUIRE_SHARED(beamadapter, "beamadapter/phantom.obj");
  GWSIM_REQUIRE_SHARED(vmtk, "vmtk-aorta/aorta-surface.stl");
  const auto dir = gwsim::test::scratch_dir();
  const std::string grid = " --theta-max-deg 5,15,30 --segment-length-mm 0.5,2,3";
  const std::string data = " --data '" + gwsim::test::shared_data_dir().string() + "'";
  const fs::path first = dir / "beamadapter-first", second = dir / "vmtk-first";
  for (const auto& [cases, out] : {std::pair{"beamadapter,vmtk", first}, std::pair{"vmtk,beamadapter", second}}) {
    const CliRun r = run_gwsim("-q reproduce --quick --no-render --cases " + std::string(cases) + grid + data +
                                   " --out '" + out.string() + "'",
                               dir);
    ASSERT_EQ(r.code, 0) << r.output;
  }
  const json summary = read_json(first / "summary.json");
  ASSERT_EQ(summary["cases"].size(), 2u);
  for (const auto& c : summary["cases"]) {
    SCOPED_TRACE(c["case"].get<std::string>());
    ASSERT_EQ(c["configs"].size(), 9u);
    int relaxed = 0, stopped = 0;
    for (const auto& j : c["configs"]) {
      SCOPED_TRACE("theta_max " + std::to_string(j["theta_max_deg"].get<double>()) + " deg, l " +
                   std::to_string(j["segment_length_mm"].get<double>()) + " mm");
      const double before = j["energy_before_nmm"], after = j["energy_after_nmm"];
      EXPECT_TRUE(j["relax"]["start_feasible"].get<bool>());
      EXPECT_LE(j["relax"]["start_wall_violation_mm"].get<double>(), 1e-5);
      EXPECT_LE(after, before);
      const bool moved = j["relax"]["iterations"].get<int>() > 0;
      if (before > 1e-9 && moved) {
        EXPECT_LT(after, before);
      }
      relaxed += before > 1e-9 && moved ? 1 : 0;
      EXPECT_LE(j["relax"]["max_wall_violation_mm"].get<double>(), 1e-3);
      // Sampled every micrometre, at most the wall tolerance past r: on the faceted BeamAdapter
      // mesh the relaxed wire once lay 34-113 nm past it (15, 25 and 30 deg at l 2 mm) while the
      // relaxation reported 0, its largest wall value on one segment the lower of two peaks 14 um
      // apart.
      EXPECT_LE(j["relax"]["fine_wall_violation_mm"].get<double>(), 1e-5);
      EXPECT_LE(j["relax"]["max_angle_violation_rad"].get<double>(), 1e-6);
      EXPECT_LE(j["relax"]["max_length_error"].get<double>(), 1e-6);
      // Converged, or at most once a case stopped by a line search that found no acceptable step
      // far down (BeamAdapter at 30 deg / 2 mm did so at 5.7% of its energy while that missed
      // peak cut every trial; 15 deg / 2 mm before 5df0f46). A shaped tip at its bend limit in
      // the aorta (theta_max 30 deg, l 3 mm) once stopped after one step at 94% of its energy.
      const std::string status = j["relax"]["status"];
      if (status != "converged") {
        EXPECT_EQ(status, "line_search_failed");
        EXPECT_LT(after, 0.5 * before);
        ++stopped;
      }
    }
    EXPECT_LE(stopped, 1);
    EXPECT_GE(relaxed, 5);
    EXPECT_TRUE(c["findings"]["energy_after_le_before_everywhere"].get<bool>());
    EXPECT_TRUE(c["findings"]["energy_strictly_lower_where_bent"].get<bool>());
    EXPECT_TRUE(c["findings"]["behaviour_depends_on_theta_max_and_l"].get<bool>());
  }
  // Same inputs, same wires and energies, whatever ran before (the relaxation times differ).
  auto rows_without_time = [](const fs::path& csv) {
    std::istringstream in(read_text(csv));
    std::vector<std::string> rows;
    for (std::string line; std::getline(in, line);) {
      std::vector<std::string> cells;
      std::stringstream ls(line);
      for (std::string cell; std::getline(ls, cell, ',');) cells.push_back(cell);
      if (cells.size() > 14) cells.erase(cells.begin() + 14);  // relax_ms
      std::string row;
      for (const auto& cell : cells) row += cell + ",";
      rows.push_back(row);
    }
    return rows;
  };
  for (const char* table : {"table2.csv", "table3.csv"})
    EXPECT_EQ(rows_without_time(first / table), rows_without_time(second / table)) << table;
  EXPECT_EQ(read_json(first / "wires.json"), read_json(second / "wires.json"));
}

TEST(Reproduce, BadOptionsAreRefusedByNameWithoutOutput) {
  const auto dir = gwsim::test::scratch_dir();
  const fs::path out = dir / "never";
  const std::pair<const char*, const char*> cases[] = {
      {"--theta-max-deg 0", "--theta-max-deg"},
      {"--theta-max-deg 10,abc", "--theta-max-deg"},
      {"--segment-length-mm -1", "--segment-length-mm"},
      {"--segment-length-mm 2,100", "--segment-length-mm"},
      {"--segments 1", "--segments"},
      {"--cases generated,heart", "--cases"},
      {"--data /nonexistent/gwsim-data", "--data"},
  };
  for (const auto& [args, option] : cases) {
    const CliRun r = run_gwsim("reproduce --out '" + out.string() + "' " + args, dir);
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_NE(r.output.find(option), std::string::npos) << args << ": " << r.output;
    EXPECT_FALSE(fs::exists(out)) << args;
    EXPECT_EQ(entries_starting_with(dir, ".never.partial"), 0) << args;
  }
  // Every requested case lacks its data: nothing to run, an error naming --cases, no output.
  const fs::path empty_data = dir / "no-data";
  fs::create_directories(empty_data);
  const CliRun r = run_gwsim("reproduce --out '" + out.string() + "' --cases vmtk,beamadapter --data '" +
                                 empty_data.string() + "'",
                             dir);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--cases"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("data absent"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(entries_starting_with(dir, ".never.partial"), 0);
}
