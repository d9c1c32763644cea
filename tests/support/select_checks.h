#pragma once
// Checks of a `gwsim select` output folder shared by the app tests: every record consistent with
// its own run, the ranking following the stated rule, and kept insertions replayed through
// `gwsim navigate` giving the same wire.

#include "run_gwsim.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <tuple>

namespace gwsim::test {

/// `j` without its "run_time_s" fields, at any depth (the only values that vary run to run).
inline nlohmann::json without_times(nlohmann::json j) {
  if (j.is_object()) {
    j.erase("run_time_s");
    for (auto& [k, v] : j.items()) v = without_times(v);
  } else if (j.is_array()) {
    for (auto& v : j) v = without_times(v);
  }
  return j;
}

inline bool starts_with(const std::string& s, const std::string& p) { return s.rfind(p, 0) == 0; }

/// The rule of selection/select.h as a sort key (smaller is better).
inline auto rank_key(const nlohmann::json& r) {
  const bool reached = r["reached"].get<bool>();
  return std::make_tuple(r["unsuitable"].get<bool>(), !reached, reached ? 0.0 : -r["route_progress_mm"].get<double>(),
                         r["bending_after_nmm"].get<double>(), r["wall_contacts"].get<int>(), r["wire"].get<std::string>());
}

/// Every record of `out`/ranking.json agrees with itself and with the rule; returns the number of
/// records checked. `tolerance_mm` is the case's target tolerance.
inline int expect_consistent_report(const std::filesystem::path& out, double tolerance_mm = 5.0) {
  for (const char* f : {"ranking.csv", "ranking.json", "report.md", "results.json", "summary.json", "catalogue.json"})
    EXPECT_TRUE(std::filesystem::exists(out / f)) << f;
  const nlohmann::json ranking = read_json(out / "ranking.json");
  int n = 0;
  for (const auto& g : ranking["groups"]) {
    const auto& list = g["ranking"];
    for (std::size_t i = 0; i < list.size(); ++i) {
      const auto& r = list[i];
      const std::string name = r["wire"].get<std::string>(), outcome = r["outcome"].get<std::string>();
      SCOPED_TRACE(g["case"].get<std::string>() + " / " + name + ": " + outcome);
      ++n;
      EXPECT_EQ(r["rank"].get<int>(), static_cast<int>(i) + 1);
      if (i > 0) {
        EXPECT_LE(rank_key(list[i - 1]), rank_key(r)) << "ranking out of the rule's order";
      }
      const bool reached = r["reached"], blocked = r["blocked"], unsuitable = r["unsuitable"];
      if (reached) {
        EXPECT_FALSE(unsuitable);
        EXPECT_LE(r["tip_to_goal_mm"].get<double>(), tolerance_mm + 1e-9);
        EXPECT_TRUE(starts_with(outcome, "reached"));
      } else if (unsuitable) {
        EXPECT_TRUE(blocked);
        EXPECT_EQ(r["substeps"].get<int>(), 0) << "an unsuitable wire is not simulated";
        EXPECT_TRUE(starts_with(outcome, "unsuitable: wire diameter"));
      } else if (blocked) {
        EXPECT_FALSE(r["block_reason"].get<std::string>().empty());
        EXPECT_TRUE(starts_with(outcome, "blocked: "));
        EXPECT_EQ(r["block_position_mm"].size(), 3u);
      } else {
        EXPECT_TRUE(starts_with(outcome, "did not enter") || starts_with(outcome, "went into") ||
                    starts_with(outcome, "stopped short"));
        if (starts_with(outcome, "stopped short")) {
          EXPECT_GT(r["tip_to_goal_mm"].get<double>(), tolerance_mm);
        }
      }
      EXPECT_LE(r["reached_depth_mm"].get<double>(), r["goal_depth_mm"].get<double>() + 1e-6);
      if (!unsuitable) {
        // Relaxation never raises the energy of a wire that was inside the lumen; one that was
        // not (a blocked push can leave the wire a hair closer than r by the relaxation's wall
        // distance) is first restored, which may.
        if (r["relax_start_feasible"].get<bool>()) {
          EXPECT_LE(r["relax_energy_after_nmm"].get<double>(), r["relax_energy_before_nmm"].get<double>() * (1 + 1e-9) + 1e-12);
        }
        EXPECT_NE(r["relax_status"].get<std::string>(), "");
        EXPECT_GE(r["mean_deviation_mm"].get<double>(), 0.0);
        EXPECT_LE(r["mean_deviation_mm"].get<double>(), r["max_deviation_mm"].get<double>() + 1e-12);
      }
      const std::string render = r["render"].get<std::string>();
      if (!render.empty()) {
        EXPECT_TRUE(std::filesystem::exists(out / render)) << render;
      }
    }
  }
  return n;
}

/// Replays record `job` of `out`/results.json with `gwsim navigate` on the case given by
/// `case_args` (--mesh ... --entry-end N) and expects the wire before relaxation bit for bit.
inline void expect_replay_matches(const std::filesystem::path& out, int job, const std::string& case_args,
                                  const std::filesystem::path& dir) {
  const nlohmann::json results = read_json(out / "results.json");
  const nlohmann::json* rec = nullptr;
  for (const auto& r : results["records"])
    if (r["job"].get<int>() == job) rec = &r;
  ASSERT_NE(rec, nullptr) << "job " << job;
  const std::string wire = (*rec)["wire"].get<std::string>(), case_name = (*rec)["case"].get<std::string>();
  std::string stem = case_name;
  if ((*rec)["variant"] != "default") {
    stem += '-';  // (not "-" + string: GCC 12 warns falsely about it, -Wrestrict)
    stem += (*rec)["variant"].get<std::string>();
  }
  stem += "-" + wire;
  const auto scripts = out / "scripts";
  const auto nav = dir / ("replay-" + std::to_string(job));
  const CliRun run = run_gwsim("-q navigate " + case_args + " --wire '" + (scripts / (stem + ".wire.json")).string() +
                                   "' --script '" + (scripts / (stem + ".script.json")).string() + "' --target-branch " +
                                   std::to_string((*rec)["navigation_target_branch"].get<int>()) +
                                   " --no-render --out '" + nav.string() + "'",
                               dir);
  ASSERT_EQ(run.code, 0) << run.output;
  const nlohmann::json steps = read_json(nav / "steps.json");
  const auto& joints = steps["records"].back()["joints_mm"];
  const auto& expected = (*rec)["wire_before_mm"];
  ASSERT_EQ(joints.size(), expected.size());
  for (std::size_t i = 0; i < joints.size(); ++i)
    for (int a = 0; a < 3; ++a) ASSERT_EQ(joints[i][a].get<double>(), expected[i][a].get<double>()) << wire << " joint " << i;
}

}  // namespace gwsim::test
