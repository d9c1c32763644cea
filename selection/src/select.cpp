#include <gwsim/core/error.h>
#include <gwsim/core/json_fields.h>
#include <gwsim/navigation/script.h>
#include <gwsim/selection/select.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <exception>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>
#include <set>
#include <sstream>
#include <thread>

namespace gwsim::selection {

namespace {

using nlohmann::json;
using nlohmann::ordered_json;
constexpr double kDeg = std::numbers::pi / 180.0;

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string tip_text(const navigation::WireProperties& p) {
  switch (p.tip.shape) {
    case navigation::TipShape::Straight: return "straight";
    case navigation::TipShape::Angled:
      return "angled " + fmt("%.0f", p.tip.angle_rad / kDeg) + " deg over " + std::to_string(p.tip.segments) +
             (p.tip.segments == 1 ? " joint" : " joints");
    case navigation::TipShape::JShaped:
      return "J r=" + fmt("%.1f", 1.0 / p.tip.curvature_per_mm) + " mm over " + fmt("%.1f", p.tip.length_mm) + " mm";
  }
  return "straight";
}

struct Fnv {
  std::uint64_t h = 1469598103934665603ull;
  void add(const std::string& s) {
    for (unsigned char c : s) {
      h ^= c;
      h *= 1099511628211ull;
    }
    h ^= 0xff;
    h *= 1099511628211ull;
  }
  void add(double v) { add(fmt("%.17g", v)); }
};

std::string branch_label(const Centerline& cl, int b) {
  if (b < 0) return "";
  return cl.branches[b].name.empty() ? "branch " + std::to_string(b) : cl.branches[b].name;
}

navigation::WireProperties model_of(const Sweep& sweep, const Job& job, const Route& route, const Entry& entry) {
  ModelRule rule = sweep.catalogue.rule;
  const Variant& v = sweep.variants[job.variant_index];
  if (v.segment_length_mm > 0) rule.segment_length_mm = v.segment_length_mm;
  const int n = segments_for_route(route, entry, rule.segment_length_mm, sweep.extra_length_mm);
  return wire_model(sweep.catalogue.wires[job.wire_index], rule, n);
}

WireRecord make_record(const Sweep& sweep, const Job& job, const Route& route, const navigation::WireProperties& p,
                       const TrialResult& t) {
  const SelectionCase& c = sweep.cases[job.case_index];
  const CatalogueWire& w = sweep.catalogue.wires[job.wire_index];
  WireRecord r;
  r.job = job.index;
  r.case_name = c.name;
  r.variant = sweep.variants[job.variant_index].name;
  r.wire = w.name;
  r.wire_description = w.description;
  r.stiffness_class = to_string(w.stiffness);
  r.diameter_mm = w.outer_diameter_mm;
  r.theta_max_deg = p.theta_max_rad / kDeg;
  r.stiffness_nmm_per_rad2 = p.stiffness;
  r.home_spring_n_per_mm = p.home_springs.home_spring_stiffness;
  r.segment_length_mm = p.segment_length_mm;
  r.segment_count = p.segment_count;
  r.tip = tip_text(p);
  r.target = describe(c.target);
  r.reached = t.reached;
  r.blocked = t.blocked;
  r.unsuitable = t.unsuitable_at_once;
  if (t.blocked) {
    r.block_reason = navigation::to_string(t.verdict.reason);
    r.block_segment = t.verdict.segment;
    r.block_position_mm = {t.verdict.position_mm.x(), t.verdict.position_mm.y(), t.verdict.position_mm.z()};
    r.block_branch = t.verdict.nearest_branch_name.empty() ? branch_label(c.centerline, t.verdict.nearest_branch)
                                                           : t.verdict.nearest_branch_name;
  }
  r.stop_position_mm = {t.stop_position_mm.x(), t.stop_position_mm.y(), t.stop_position_mm.z()};
  r.stop_branch = branch_label(c.centerline, t.stop_branch);
  r.outcome = t.outcome;
  r.goal_depth_mm = t.goal_depth_mm;
  r.reached_depth_mm = t.reached_depth_mm;
  r.route_progress_mm = t.route_progress_mm;
  r.route_length_mm = route.goal_arclength_mm;
  r.tip_to_goal_mm = t.tip_to_goal_mm;
  r.forks_passed = t.forks_passed;
  r.forks_total = static_cast<int>(route.fork_arclength_mm.size());
  for (double a : t.twists_rad) r.twists_deg.push_back(a / kDeg);
  r.mean_deviation_mm = t.mean_deviation_mm;
  r.max_deviation_mm = t.max_deviation_mm;
  r.bending_before_nmm = t.bending_before_nmm;
  r.bending_after_nmm = t.bending_after_nmm;
  r.relax_energy_before_nmm = t.relaxed.energy_before_nmm;
  r.relax_energy_after_nmm = t.relaxed.energy_after_nmm;
  r.relax_status = t.unsuitable_at_once ? "not run" : relax::to_string(t.relaxed.status);
  r.relax_iterations = t.relaxed.iterations;
  r.relax_start_feasible = t.unsuitable_at_once || t.relaxed.start_feasible;
  r.wall_contacts = t.wall_contacts;
  r.collisions = t.kept.collisions;
  r.cancellations = t.kept.cancellations;
  r.ap_events = t.kept.ap_events;
  r.substeps = t.kept.substeps;
  r.run_time_s = t.seconds;
  r.wire_before_mm = t.before.joint_positions_mm;
  r.wire_after_mm = t.after.joint_positions_mm;
  r.wire_radius_mm = p.radius_mm;
  r.first_inside_joint = navigation::first_inside_segment(t.after);
  r.commands = t.commands;
  r.navigation_target_branch = t.target_branch;
  r.wire_model_json = navigation::wire_properties_to_json(p);
  return r;
}

// --- records <-> JSON ------------------------------------------------------------------------

ordered_json points_json(const std::vector<Eigen::Vector3d>& pts) {
  ordered_json a = ordered_json::array();
  for (const auto& p : pts) a.push_back({p.x(), p.y(), p.z()});
  return a;
}

ordered_json record_json(const WireRecord& r, bool with_polylines) {
  ordered_json j;
  j["job"] = r.job;
  j["case"] = r.case_name;
  j["variant"] = r.variant;
  j["wire"] = r.wire;
  j["wire_description"] = r.wire_description;
  j["stiffness_class"] = r.stiffness_class;
  j["diameter_mm"] = r.diameter_mm;
  j["theta_max_deg"] = r.theta_max_deg;
  j["stiffness_nmm_per_rad2"] = r.stiffness_nmm_per_rad2;
  j["home_spring_n_per_mm"] = r.home_spring_n_per_mm;
  j["segment_length_mm"] = r.segment_length_mm;
  j["segment_count"] = r.segment_count;
  j["tip"] = r.tip;
  j["target"] = r.target;
  j["reached"] = r.reached;
  j["blocked"] = r.blocked;
  j["unsuitable"] = r.unsuitable;
  j["block_reason"] = r.block_reason;
  j["block_segment"] = r.block_segment;
  j["block_position_mm"] = r.block_position_mm;
  j["block_branch"] = r.block_branch;
  j["stop_position_mm"] = r.stop_position_mm;
  j["stop_branch"] = r.stop_branch;
  j["outcome"] = r.outcome;
  j["goal_depth_mm"] = r.goal_depth_mm;
  j["reached_depth_mm"] = r.reached_depth_mm;
  j["route_progress_mm"] = r.route_progress_mm;
  j["route_length_mm"] = r.route_length_mm;
  j["tip_to_goal_mm"] = r.tip_to_goal_mm;
  j["forks_passed"] = r.forks_passed;
  j["forks_total"] = r.forks_total;
  j["twists_deg"] = r.twists_deg;
  j["mean_deviation_mm"] = r.mean_deviation_mm;
  j["max_deviation_mm"] = r.max_deviation_mm;
  j["bending_before_nmm"] = r.bending_before_nmm;
  j["bending_after_nmm"] = r.bending_after_nmm;
  j["relax_energy_before_nmm"] = r.relax_energy_before_nmm;
  j["relax_energy_after_nmm"] = r.relax_energy_after_nmm;
  j["relax_status"] = r.relax_status;
  j["relax_iterations"] = r.relax_iterations;
  j["relax_start_feasible"] = r.relax_start_feasible;
  j["wall_contacts"] = r.wall_contacts;
  j["collisions"] = r.collisions;
  j["cancellations"] = r.cancellations;
  j["ap_events"] = r.ap_events;
  j["substeps"] = r.substeps;
  j["run_time_s"] = r.run_time_s;
  j["wire_radius_mm"] = r.wire_radius_mm;
  j["first_inside_joint"] = r.first_inside_joint;
  j["render"] = r.render;
  j["navigation_target_branch"] = r.navigation_target_branch;
  j["commands"] = ordered_json::parse(navigation::commands_to_json(r.commands));
  j["wire_model"] = ordered_json::parse(r.wire_model_json.empty() ? "null" : r.wire_model_json);
  if (with_polylines) {
    j["wire_before_mm"] = points_json(r.wire_before_mm);
    j["wire_after_mm"] = points_json(r.wire_after_mm);
  }
  return j;
}

WireRecord record_from_json(const json& j, const std::string& where) {
  WireRecord r;
  auto points = [](const json& a) {
    std::vector<Eigen::Vector3d> v;
    for (const auto& p : a) v.emplace_back(p.at(0).get<double>(), p.at(1).get<double>(), p.at(2).get<double>());
    return v;
  };
  r.job = j.at("job").get<int>();
  r.case_name = j.at("case").get<std::string>();
  r.variant = j.at("variant").get<std::string>();
  r.wire = j.at("wire").get<std::string>();
  r.wire_description = j.at("wire_description").get<std::string>();
  r.stiffness_class = j.at("stiffness_class").get<std::string>();
  r.diameter_mm = j.at("diameter_mm").get<double>();
  r.theta_max_deg = j.at("theta_max_deg").get<double>();
  r.stiffness_nmm_per_rad2 = j.at("stiffness_nmm_per_rad2").get<double>();
  r.home_spring_n_per_mm = j.at("home_spring_n_per_mm").get<double>();
  r.segment_length_mm = j.at("segment_length_mm").get<double>();
  r.segment_count = j.at("segment_count").get<int>();
  r.tip = j.at("tip").get<std::string>();
  r.target = j.at("target").get<std::string>();
  r.reached = j.at("reached").get<bool>();
  r.blocked = j.at("blocked").get<bool>();
  r.unsuitable = j.at("unsuitable").get<bool>();
  r.block_reason = j.at("block_reason").get<std::string>();
  r.block_segment = j.at("block_segment").get<int>();
  r.block_position_mm = j.at("block_position_mm").get<std::vector<double>>();
  r.block_branch = j.at("block_branch").get<std::string>();
  r.stop_position_mm = j.at("stop_position_mm").get<std::vector<double>>();
  r.stop_branch = j.at("stop_branch").get<std::string>();
  r.outcome = j.at("outcome").get<std::string>();
  r.goal_depth_mm = j.at("goal_depth_mm").get<double>();
  r.reached_depth_mm = j.at("reached_depth_mm").get<double>();
  r.route_progress_mm = j.at("route_progress_mm").get<double>();
  r.route_length_mm = j.at("route_length_mm").get<double>();
  r.tip_to_goal_mm = j.at("tip_to_goal_mm").get<double>();
  r.forks_passed = j.at("forks_passed").get<int>();
  r.forks_total = j.at("forks_total").get<int>();
  r.twists_deg = j.at("twists_deg").get<std::vector<double>>();
  r.mean_deviation_mm = j.at("mean_deviation_mm").get<double>();
  r.max_deviation_mm = j.at("max_deviation_mm").get<double>();
  r.bending_before_nmm = j.at("bending_before_nmm").get<double>();
  r.bending_after_nmm = j.at("bending_after_nmm").get<double>();
  r.relax_energy_before_nmm = j.at("relax_energy_before_nmm").get<double>();
  r.relax_energy_after_nmm = j.at("relax_energy_after_nmm").get<double>();
  r.relax_status = j.at("relax_status").get<std::string>();
  r.relax_iterations = j.at("relax_iterations").get<int>();
  r.relax_start_feasible = j.at("relax_start_feasible").get<bool>();
  r.wall_contacts = j.at("wall_contacts").get<int>();
  r.collisions = j.at("collisions").get<int>();
  r.cancellations = j.at("cancellations").get<int>();
  r.ap_events = j.at("ap_events").get<int>();
  r.substeps = j.at("substeps").get<int>();
  r.run_time_s = j.at("run_time_s").get<double>();
  r.wire_radius_mm = j.at("wire_radius_mm").get<double>();
  r.first_inside_joint = j.at("first_inside_joint").get<int>();
  r.render = j.at("render").get<std::string>();
  r.navigation_target_branch = j.at("navigation_target_branch").get<int>();
  r.commands = navigation::parse_commands_json(j.at("commands").dump(), where + ".commands");
  if (!j.at("wire_model").is_null()) r.wire_model_json = navigation::wire_properties_to_json(
      navigation::wire_properties_from_json(j.at("wire_model").dump(), "wire_model"));
  if (j.contains("wire_before_mm")) r.wire_before_mm = points(j.at("wire_before_mm"));
  if (j.contains("wire_after_mm")) r.wire_after_mm = points(j.at("wire_after_mm"));
  return r;
}

// Records grouped by (case, variant), groups in order of their first job.
std::vector<std::vector<std::size_t>> groups_of(const std::vector<WireRecord>& records) {
  std::vector<std::vector<std::size_t>> groups;
  std::map<std::pair<std::string, std::string>, std::size_t> where;
  std::vector<std::size_t> order(records.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return records[a].job < records[b].job; });
  for (std::size_t i : order) {
    const auto key = std::make_pair(records[i].case_name, records[i].variant);
    auto it = where.find(key);
    if (it == where.end()) {
      where[key] = groups.size();
      groups.push_back({i});
    } else {
      groups[it->second].push_back(i);
    }
  }
  return groups;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string md_cell(std::string s) {
  for (auto& c : s)
    if (c == '|' || c == '\n') c = ' ';
  return s;
}

}  // namespace

std::vector<Job> sweep_jobs(const Sweep& sweep) {
  std::vector<Job> jobs;
  int index = 0;
  for (int c = 0; c < static_cast<int>(sweep.cases.size()); ++c)
    for (int v = 0; v < static_cast<int>(sweep.variants.size()); ++v)
      for (int w = 0; w < static_cast<int>(sweep.catalogue.wires.size()); ++w) jobs.push_back({index++, c, v, w});
  return jobs;
}

Shard parse_shard(const std::string& text, const std::string& field) {
  Shard s;
  char extra = 0;
  if (std::sscanf(text.c_str(), "%d/%d%c", &s.index, &s.count, &extra) != 2 || s.count < 1 || s.index < 0 ||
      s.index >= s.count || s.count > 100000)
    throw InvalidInputError(field, "\"" + text + "\": give K/N with 0 <= K < N (e.g. 0/4)");
  return s;
}

std::vector<Job> shard_jobs(const std::vector<Job>& jobs, const Shard& shard) {
  std::vector<Job> out;
  for (const Job& j : jobs)
    if (j.index % shard.count == shard.index) out.push_back(j);
  return out;
}

std::string sweep_fingerprint(const Sweep& sweep) {
  Fnv f;
  f.add(catalogue_to_json(sweep.catalogue));
  for (const auto& c : sweep.cases) {
    f.add(c.name);
    f.add(c.description);
    f.add(std::to_string(c.wall.faces.size()) + "/" + std::to_string(c.wall.vertices.size()) + "/" +
          std::to_string(c.centerline.nodes.size()));
    double sum = 0;
    for (const auto& v : c.wall.vertices) sum += v.sum();
    f.add(sum);
    f.add(std::to_string(c.entry_node));
    f.add(c.entry_inset_mm);
    if (c.entry) {
      for (int a = 0; a < 3; ++a) f.add(c.entry->point_mm[a]);
      for (int a = 0; a < 3; ++a) f.add(c.entry->direction[a]);
    }
    f.add(describe(c.target));
    f.add(c.target.tolerance_mm);
    f.add(c.target.end_inset_mm);
  }
  for (const auto& v : sweep.variants) {
    f.add(v.name);
    f.add(v.segment_length_mm);
  }
  for (double a : sweep.trial.twist_offsets_rad) f.add(a);
  for (double b : sweep.trial.twist_before_fork_mm) f.add(b);
  f.add(sweep.trial.aim_past_fork_mm);
  f.add(sweep.trial.probe_past_fork_mm);
  f.add(sweep.trial.relax ? "relax" : "no relax");
  f.add(sweep.extra_length_mm);
  char buf[20];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(f.h));
  return buf;
}

std::vector<WireRecord> run_jobs(const Sweep& sweep, const std::vector<Job>& jobs, int threads,
                                 const std::function<void(const WireRecord&, std::size_t, std::size_t)>& on_done) {
  // Routes and entries first, on this thread: a bad target fails before any work.
  std::vector<Route> routes;
  std::vector<Entry> entries;
  for (const auto& c : sweep.cases) {
    entries.push_back(c.entry ? *c.entry : entry_at_end(c.centerline, c.entry_node, c.entry_inset_mm));
    routes.push_back(plan_route(c.centerline, c.entry_node, c.target));
  }
  std::vector<WireRecord> records(jobs.size());
  if (jobs.empty()) return records;
  for (const Job& j : jobs)
    if (j.case_index < 0 || j.case_index >= static_cast<int>(sweep.cases.size()) || j.wire_index < 0 ||
        j.wire_index >= static_cast<int>(sweep.catalogue.wires.size()) || j.variant_index < 0 ||
        j.variant_index >= static_cast<int>(sweep.variants.size()))
      throw InvalidInputError("jobs", "job " + std::to_string(j.index) + " refers to no case, wire or variant");
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads = std::min<int>(threads, static_cast<int>(jobs.size()));

  std::atomic<std::size_t> next{0};
  std::mutex lock;
  std::size_t done = 0;
  std::exception_ptr failure;
  auto worker = [&] {
    // One wall-distance structure per case and thread (their queries keep scratch state).
    std::map<int, std::unique_ptr<relax::MeshWallDistance>> walls;
    for (;;) {
      const std::size_t i = next.fetch_add(1);
      if (i >= jobs.size()) return;
      try {
        const Job& job = jobs[i];
        const SelectionCase& c = sweep.cases[job.case_index];
        auto& wall = walls[job.case_index];
        if (!wall) wall = std::make_unique<relax::MeshWallDistance>(c.wall, relax::MeshSign::FaceNormals);
        const Route& route = routes[job.case_index];
        const auto props = model_of(sweep, job, route, entries[job.case_index]);
        const VesselRef vessel{&c.wall, &c.lumen, &c.centerline};
        const TrialResult t = run_trial(vessel, route, entries[job.case_index], props, *wall, sweep.trial);
        records[i] = make_record(sweep, job, route, props, t);
        std::lock_guard<std::mutex> g(lock);
        ++done;
        if (on_done) on_done(records[i], done, jobs.size());
      } catch (...) {
        std::lock_guard<std::mutex> g(lock);
        if (!failure) failure = std::current_exception();
        next = jobs.size();
        return;
      }
    }
  };
  if (threads == 1) {
    worker();
  } else {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
    for (auto& t : pool) t.join();
  }
  if (failure) std::rethrow_exception(failure);
  return records;
}

std::vector<std::size_t> rank(const std::vector<WireRecord>& records) {
  std::vector<std::size_t> order(records.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t ia, std::size_t ib) {
    const WireRecord& a = records[ia];
    const WireRecord& b = records[ib];
    if (a.unsuitable != b.unsuitable) return !a.unsuitable;
    if (a.reached != b.reached) return a.reached;
    if (!a.reached && a.route_progress_mm != b.route_progress_mm) return a.route_progress_mm > b.route_progress_mm;
    if (a.bending_after_nmm != b.bending_after_nmm) return a.bending_after_nmm < b.bending_after_nmm;
    if (a.wall_contacts != b.wall_contacts) return a.wall_contacts < b.wall_contacts;
    return a.wire < b.wire;
  });
  return order;
}

std::string results_to_json(const ResultsFile& results) {
  ordered_json j;
  j["format"] = "gwsim-selection-results";
  j["version"] = 1;
  j["fingerprint"] = results.fingerprint;
  j["shard"] = {results.shard.index, results.shard.count};
  j["jobs_total"] = results.jobs_total;
  j["records"] = ordered_json::array();
  for (const auto& r : results.records) j["records"].push_back(record_json(r, true));
  return j.dump(1);
}

ResultsFile results_from_json(const std::string& text, const std::string& source) {
  const json j = json_fields::parse(text, source);
  ResultsFile f;
  try {
    if (j.at("format").get<std::string>() != "gwsim-selection-results")
      throw InvalidInputError(source, "format: not a gwsim selection results file");
    f.fingerprint = j.at("fingerprint").get<std::string>();
    f.shard.index = j.at("shard").at(0).get<int>();
    f.shard.count = j.at("shard").at(1).get<int>();
    f.jobs_total = j.at("jobs_total").get<int>();
    const json& records = j.at("records");
    for (std::size_t i = 0; i < records.size(); ++i) {
      try {
        f.records.push_back(record_from_json(records[i], source + ": records[" + std::to_string(i) + "]"));
      } catch (const json::exception& e) {
        throw InvalidInputError(source, "records[" + std::to_string(i) + "]: " + e.what());
      }
    }
  } catch (const json::exception& e) {
    throw InvalidInputError(source, std::string("malformed results: ") + e.what());
  }
  if (f.shard.count < 1 || f.shard.index < 0 || f.shard.index >= f.shard.count)
    throw InvalidInputError(source, "shard: must be [K, N] with 0 <= K < N");
  return f;
}

ResultsFile merge_results(const std::vector<ResultsFile>& shards, const std::vector<std::string>& sources) {
  if (shards.empty()) throw InvalidInputError("merge", "no shard results given");
  auto src = [&](std::size_t i) { return i < sources.size() ? sources[i] : "shard " + std::to_string(i); };
  ResultsFile out;
  out.fingerprint = shards[0].fingerprint;
  out.jobs_total = shards[0].jobs_total;
  out.shard = {0, 1};
  std::map<int, std::size_t> seen_shard;
  for (std::size_t i = 0; i < shards.size(); ++i) {
    const auto& s = shards[i];
    if (s.fingerprint != out.fingerprint)
      throw InvalidInputError(src(i), "comes from another sweep (fingerprint " + s.fingerprint + ", " + src(0) + " has " +
                                          out.fingerprint + ")");
    if (s.shard.count != shards[0].shard.count || s.jobs_total != out.jobs_total)
      throw InvalidInputError(src(i), "shard count or job total differs from " + src(0));
    if (seen_shard.count(s.shard.index))
      throw InvalidInputError(src(i), "shard " + std::to_string(s.shard.index) + " is also given by " +
                                          src(seen_shard[s.shard.index]));
    seen_shard[s.shard.index] = i;
  }
  const int n = shards[0].shard.count;
  for (int k = 0; k < n; ++k)
    if (!seen_shard.count(k))
      throw InvalidInputError("merge", "shard " + std::to_string(k) + "/" + std::to_string(n) + " is missing");
  std::set<int> jobs;
  for (std::size_t i = 0; i < shards.size(); ++i)
    for (const auto& r : shards[i].records) {
      if (!jobs.insert(r.job).second) throw InvalidInputError(src(i), "job " + std::to_string(r.job) + " appears twice");
      out.records.push_back(r);
    }
  if (static_cast<int>(jobs.size()) != out.jobs_total)
    throw InvalidInputError("merge", std::to_string(jobs.size()) + " of " + std::to_string(out.jobs_total) +
                                         " jobs present: a shard is incomplete");
  std::sort(out.records.begin(), out.records.end(), [](const WireRecord& a, const WireRecord& b) { return a.job < b.job; });
  return out;
}

std::string ranking_csv(const std::vector<WireRecord>& records) {
  std::ostringstream os;
  os << "case,variant,rank,wire,diameter_mm,stiffness_class,tip,theta_max_deg,reached,unsuitable,blocked,block_reason,"
        "block_branch,stop_x_mm,stop_y_mm,stop_z_mm,stop_branch,reached_depth_mm,goal_depth_mm,route_progress_mm,tip_to_goal_mm,forks_passed,forks_total,"
        "mean_deviation_mm,max_deviation_mm,bending_before_nmm,bending_after_nmm,relax_status,wall_contacts,"
        "collisions,cancellations,ap_events,outcome,run_time_s\n";
  for (const auto& group : groups_of(records)) {
    std::vector<WireRecord> g;
    for (std::size_t i : group) g.push_back(records[i]);
    const auto order = rank(g);
    for (std::size_t k = 0; k < order.size(); ++k) {
      const WireRecord& r = g[order[k]];
      char nums[600];
      std::snprintf(nums, sizeof nums, "%.4f,%.4f,%.4f,%.4f,%d,%d,%.4f,%.4f,%.6g,%.6g", r.reached_depth_mm,
                    r.goal_depth_mm, r.route_progress_mm, r.tip_to_goal_mm, r.forks_passed, r.forks_total,
                    r.mean_deviation_mm, r.max_deviation_mm, r.bending_before_nmm, r.bending_after_nmm);
      os << csv_field(r.case_name) << ',' << csv_field(r.variant) << ',' << k + 1 << ',' << csv_field(r.wire) << ','
         << fmt("%.4f", r.diameter_mm) << ',' << r.stiffness_class << ',' << csv_field(r.tip) << ','
         << fmt("%.3f", r.theta_max_deg) << ',' << (r.reached ? 1 : 0) << ',' << (r.unsuitable ? 1 : 0) << ','
         << (r.blocked ? 1 : 0) << ',' << r.block_reason << ',' << csv_field(r.block_branch) << ','
         << fmt("%.3f", r.stop_position_mm.at(0)) << ',' << fmt("%.3f", r.stop_position_mm.at(1)) << ','
         << fmt("%.3f", r.stop_position_mm.at(2)) << ',' << csv_field(r.stop_branch) << ',' << nums << ','
         << r.relax_status << ',' << r.wall_contacts << ',' << r.collisions << ',' << r.cancellations << ','
         << r.ap_events << ',' << csv_field(r.outcome) << ',' << fmt("%.3f", r.run_time_s) << '\n';
    }
  }
  return os.str();
}

std::string report_markdown(const std::vector<WireRecord>& records, const std::string& title) {
  std::ostringstream os;
  os << "# " << title << "\n\n"
     << "Ranking rule: wires that reach the target first; among them the lowest bending energy after relaxation, "
        "then the fewest wall contacts, then the name. Wires that do not reach follow, farthest along the route "
        "first. Wires thicker than the lumen on the route are unsuitable at once and come last.\n\n";
  for (const auto& group : groups_of(records)) {
    std::vector<WireRecord> g;
    for (std::size_t i : group) g.push_back(records[i]);
    const auto order = rank(g);
    const WireRecord& first = g.front();
    os << "## " << first.case_name << (first.variant == "default" ? "" : " (" + first.variant + ")") << ": to "
       << first.target << "\n\n";
    int reached = 0;
    for (const auto& r : g) reached += r.reached ? 1 : 0;
    os << reached << " of " << g.size() << " wires reach the target.\n\n";
    os << "| rank | wire | tip | θmax (deg) | reached | depth / goal (mm) | outcome | deviation mean / max (mm) | "
          "bending before → after (N·mm) | contacts | AP | time (s) |\n"
       << "|---:|---|---|---:|:---:|---:|---|---:|---:|---:|---:|---:|\n";
    for (std::size_t k = 0; k < order.size(); ++k) {
      const WireRecord& r = g[order[k]];
      os << "| " << k + 1 << " | " << md_cell(r.wire) << " | " << md_cell(r.tip) << " | " << fmt("%.1f", r.theta_max_deg)
         << " | " << (r.reached ? "yes" : r.unsuitable ? "unsuitable" : "no") << " | " << fmt("%.1f", r.reached_depth_mm)
         << " / " << fmt("%.1f", r.goal_depth_mm) << " | " << md_cell(r.outcome) << " | "
         << fmt("%.2f", r.mean_deviation_mm) << " / " << fmt("%.2f", r.max_deviation_mm) << " | "
         << fmt("%.4g", r.bending_before_nmm) << " → " << fmt("%.4g", r.bending_after_nmm) << " | " << r.wall_contacts
         << " | " << r.ap_events << " | " << fmt("%.2f", r.run_time_s) << " |\n";
    }
    os << "\n";
    for (std::size_t k = 0; k < order.size(); ++k) {
      const WireRecord& r = g[order[k]];
      if (!r.render.empty()) os << "![" << md_cell(r.wire) << "](" << r.render << ")\n";
    }
    os << "\n";
  }
  return os.str();
}

std::string ranking_json(const std::vector<WireRecord>& records) {
  ordered_json j;
  j["rule"] = "reached first; then lowest bending energy after relaxation, fewest wall contacts, name; not reached: "
              "farthest route progress first; unsuitable last";
  j["groups"] = ordered_json::array();
  for (const auto& group : groups_of(records)) {
    std::vector<WireRecord> g;
    for (std::size_t i : group) g.push_back(records[i]);
    const auto order = rank(g);
    ordered_json gj;
    gj["case"] = g.front().case_name;
    gj["variant"] = g.front().variant;
    gj["target"] = g.front().target;
    gj["ranking"] = ordered_json::array();
    for (std::size_t k = 0; k < order.size(); ++k) {
      ordered_json r = record_json(g[order[k]], false);
      r["rank"] = k + 1;
      gj["ranking"].push_back(r);
    }
    j["groups"].push_back(gj);
  }
  return j.dump(2);
}

}  // namespace gwsim::selection
