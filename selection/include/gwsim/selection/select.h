#pragma once
// Guidewire selection over a sweep: every case x variant x catalogue wire is one job (a trial,
// trial.h); jobs run in parallel on all cores and split into shards for a cluster; the results
// are plain records, written as JSON, from which the ranking and the reports are made, so one
// run and the merge of its shards give the same report.
//
// Ranking rule (per case and variant): wires that reach the target first; among them the lowest
// bending energy after relaxation, then the fewest wall contacts, then the name. Wires that do
// not reach follow, by route progress (farther first), then the same keys. Unsuitable-at-once
// wires (thicker than the lumen) come last.

#include <gwsim/selection/catalogue.h>
#include <gwsim/selection/route.h>
#include <gwsim/selection/trial.h>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace gwsim::selection {

/// A vessel with where the wire enters and what it should reach.
struct SelectionCase {
  std::string name;            ///< unique in a sweep; used in file names
  std::string description;     ///< where it came from (paths), for the report and the fingerprint
  TriangleMesh wall;
  Mask lumen;
  Centerline centerline;
  int entry_node = -1;         ///< centerline end node the route starts from
  double entry_inset_mm = -1;  ///< entry_at_end's inset (< 0: the node's radius)
  std::optional<Entry> entry;  ///< an explicit entry point and direction instead of entry_at_end
                               ///< (the route still starts at entry_node, e.g. nearest_end_node)
  Target target;
};

/// A variation of the model applied to every wire (e.g. a finer segment length).
struct Variant {
  std::string name = "default";
  double segment_length_mm = 0.0;  ///< > 0: overrides the catalogue rule's l
};

struct Sweep {
  std::vector<SelectionCase> cases;
  WireCatalogue catalogue;
  std::vector<Variant> variants{Variant{}};
  TrialOptions trial;
  double extra_length_mm = 20.0;   ///< simulated wire length = route to the goal + this
};

/// One job: a (case, variant, wire) triple, numbered case-major, then variant, then wire.
struct Job {
  int index = 0;
  int case_index = 0, variant_index = 0, wire_index = 0;
};
std::vector<Job> sweep_jobs(const Sweep& sweep);

/// Shard K of N (0 <= K < N): the jobs whose index % N == K (round robin spreads expensive
/// cases over the shards).
struct Shard {
  int index = 0;
  int count = 1;
};
/// Parses "K/N"; throws InvalidInputError naming `field`.
Shard parse_shard(const std::string& text, const std::string& field = "--shard");
std::vector<Job> shard_jobs(const std::vector<Job>& jobs, const Shard& shard);

/// A 64-bit fingerprint of what determines the results (catalogue, cases, variants, options):
/// shards of different sweeps are refused by the merge. Hex string.
std::string sweep_fingerprint(const Sweep& sweep);

/// The result of one job as written to and read from results files.
struct WireRecord {
  int job = 0;
  std::string case_name, variant, wire;
  std::string wire_description;
  std::string stiffness_class;
  double diameter_mm = 0, theta_max_deg = 0, stiffness_nmm_per_rad2 = 0, home_spring_n_per_mm = 0;
  double segment_length_mm = 0;
  int segment_count = 0;
  std::string tip;                     ///< "straight", "angled 45 deg over 2 joints", "J r=3 mm"
  std::string target;                  ///< describe(Target)
  bool reached = false, blocked = false, unsuitable = false;
  std::string block_reason;            ///< navigation::to_string(BlockReason) when blocked
  int block_segment = -1;
  std::vector<double> block_position_mm;  ///< x, y, z when blocked
  std::string block_branch;            ///< nearest branch (name or index) when blocked
  std::vector<double> stop_position_mm;  ///< x, y, z where it went wrong (block, fork left, or the tip)
  std::string stop_branch;             ///< centerline branch there (name or "branch N")
  std::string outcome;                 ///< one line
  double goal_depth_mm = 0, reached_depth_mm = 0, route_progress_mm = 0, route_length_mm = 0, tip_to_goal_mm = 0;
  int forks_passed = 0, forks_total = 0;
  std::vector<double> twists_deg;
  double mean_deviation_mm = 0, max_deviation_mm = 0;
  double bending_before_nmm = 0, bending_after_nmm = 0;
  double relax_energy_before_nmm = 0, relax_energy_after_nmm = 0;
  std::string relax_status;
  bool relax_start_feasible = true;    ///< false: the relaxation first had to restore the wire (energy may rise)
  int relax_iterations = 0;
  int wall_contacts = 0, collisions = 0, cancellations = 0, ap_events = 0, substeps = 0;
  double run_time_s = 0;               ///< the only field that varies from run to run
  std::vector<Eigen::Vector3d> wire_before_mm, wire_after_mm;  ///< joint positions
  /// The kept insertion: navigation::run_script of `commands` on a fresh Navigator with
  /// target_branch = `navigation_target_branch`, from make_guidewire(model, entry, depth 0),
  /// reproduces wire_before_mm (TrialResult::commands).
  std::vector<navigation::WireCommand> commands;
  int navigation_target_branch = -1;
  std::string wire_model_json;         ///< navigation::wire_properties_to_json of the model
  double wire_radius_mm = 0;
  int first_inside_joint = 0;          ///< wire_*_mm[i] for i < this lie in the sheath, behind the entry
  std::string render;                  ///< file name of the render ("" when none)
};

/// Runs `jobs` of `sweep` on `threads` threads (<= 0: all cores). Records come back in job
/// order and are identical (but for run_time_s) whatever the thread count. `on_done` (may be
/// empty) is called after each job, from the worker thread, under a lock.
std::vector<WireRecord> run_jobs(const Sweep& sweep, const std::vector<Job>& jobs, int threads,
                                 const std::function<void(const WireRecord&, std::size_t done, std::size_t total)>& on_done = {});

/// Ranking of the records of one (case, variant) group by the rule in the file comment:
/// indices into `records`, best first.
std::vector<std::size_t> rank(const std::vector<WireRecord>& records);

/// Results file: {"format": "gwsim-selection-results", "fingerprint", "shard": [K, N],
/// "jobs_total", "records": [...]} (doubles round-trip exactly).
struct ResultsFile {
  std::string fingerprint;
  Shard shard;
  int jobs_total = 0;
  std::vector<WireRecord> records;
};
std::string results_to_json(const ResultsFile& results);
/// Throws InvalidInputError naming `source` and the field for a malformed file.
ResultsFile results_from_json(const std::string& text, const std::string& source);

/// Combines shard results into the results of the whole sweep. Throws InvalidInputError when the
/// shards come from different sweeps (fingerprint or N differ), a shard is missing or given
/// twice, or a job is missing or duplicated.
ResultsFile merge_results(const std::vector<ResultsFile>& shards, const std::vector<std::string>& sources);

/// Report texts of complete results, grouped by case and variant in job order, ranked:
/// CSV (one row per wire with its rank), Markdown (the rule, one table per group, the renders),
/// JSON (ranking + records without the wire polylines). Equal records give equal texts but for
/// the run times (the CSV's run_time_s column, the JSON's run_time_s fields, the Markdown's
/// time column): the ranking never depends on them.
std::string ranking_csv(const std::vector<WireRecord>& records);
std::string report_markdown(const std::vector<WireRecord>& records, const std::string& title);
std::string ranking_json(const std::vector<WireRecord>& records);

}  // namespace gwsim::selection
