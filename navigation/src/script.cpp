// Scripted insertion and the step log.
#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/core/json_fields.h>
#include <gwsim/navigation/script.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <iomanip>
#include <numbers>
#include <ostream>
#include <sstream>

namespace gwsim::navigation {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// Parses "push 10", "push 10mm", "twist 30 deg" (already stripped of comments).
WireCommand parse_line(const std::string& line, const std::string& where) {
  std::istringstream is(line);
  std::string verb;
  is >> verb;
  verb = lower(verb);
  std::string rest;
  std::getline(is, rest);
  rest.erase(std::remove_if(rest.begin(), rest.end(), [](unsigned char c) { return std::isspace(c); }), rest.end());
  rest = lower(rest);
  if (rest.empty()) throw InvalidInputError(where, "\"" + verb + "\" needs a value");
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(rest, &used);
  } catch (const std::exception&) {
    throw InvalidInputError(where, "bad number \"" + rest + "\"");
  }
  const std::string unit = rest.substr(used);
  if (!std::isfinite(v)) throw InvalidInputError(where, "value must be finite");
  WireCommand c;
  if (verb == "push" || verb == "pull") {
    c.kind = verb == "push" ? WireCommand::Kind::Push : WireCommand::Kind::Pull;
    if (!unit.empty() && unit != "mm") throw InvalidInputError(where, "length unit must be mm (got \"" + unit + "\")");
    if (v < 0) throw InvalidInputError(where, "length must be >= 0 (use pull / push)");
    c.value = v;
  } else if (verb == "twist") {
    c.kind = WireCommand::Kind::Twist;
    if (unit == "deg" || unit == "°") c.value = v * kDeg;
    else if (unit == "rad") c.value = v;
    else throw InvalidInputError(where, "twist needs a unit, deg or rad (got \"" + unit + "\")");
  } else {
    throw InvalidInputError(where, "unknown command \"" + verb + "\" (push, pull, twist)");
  }
  return c;
}

StepRecord record_of(const Guidewire& w, int index, int command_index, const std::string& command,
                     const StepStats& stats) {
  StepRecord r;
  r.index = index;
  r.command_index = command_index;
  r.command = command;
  r.stats = stats;
  r.insertion_depth_mm = w.insertion_depth_mm;
  r.twist_rad = w.twist_rad;
  r.energy_nmm = bending_energy(w);
  r.max_bend_rad = max_free_joint_deviation(w);
  r.first_free_joint = first_free_joint(w);
  r.joint_positions_mm = w.joint_positions_mm;
  r.joint_angles_rad = w.joint_angles_rad;
  return r;
}

void add(StepStats& into, const StepStats& s) {
  into.substeps += s.substeps;
  into.moved_mm += s.moved_mm;
  into.twisted_rad += s.twisted_rad;
  into.collisions += s.collisions;
  into.cancellations += s.cancellations;
  into.ap_events += s.ap_events;
  into.ap_joints_moved += s.ap_joints_moved;
  into.tip_recoveries += s.tip_recoveries;
  into.cancelled_segments.insert(into.cancelled_segments.end(), s.cancelled_segments.begin(), s.cancelled_segments.end());
  into.ap_segments.insert(into.ap_segments.end(), s.ap_segments.begin(), s.ap_segments.end());
  into.limit_reached = into.limit_reached || s.limit_reached;
  if (s.verdict.blocked && !into.verdict.blocked) into.verdict = s.verdict;
}

}  // namespace

std::string to_string(const WireCommand& c) {
  std::ostringstream os;
  os << std::setprecision(10);
  switch (c.kind) {
    case WireCommand::Kind::Push: os << "push " << c.value << " mm"; break;
    case WireCommand::Kind::Pull: os << "pull " << c.value << " mm"; break;
    case WireCommand::Kind::Twist: os << "twist " << c.value / kDeg << " deg"; break;
  }
  return os.str();
}

std::vector<WireCommand> parse_commands_text(const std::string& text, const std::string& source) {
  std::vector<WireCommand> out;
  std::istringstream is(text);
  std::string line;
  int number = 0;
  while (std::getline(is, line)) {
    ++number;
    if (const auto h = line.find('#'); h != std::string::npos) line.erase(h);
    if (std::all_of(line.begin(), line.end(), [](unsigned char c) { return std::isspace(c); })) continue;
    out.push_back(parse_line(line, source + ": line " + std::to_string(number)));
  }
  return out;
}

std::vector<WireCommand> parse_commands_json(const std::string& text, const std::string& source) {
  nlohmann::json j = json_fields::parse(text, source);
  if (j.is_object() && j.contains("commands")) j = j.at("commands");
  if (!j.is_array()) throw InvalidInputError(source, "expected an array of commands (or {\"commands\": [...]})");
  std::vector<WireCommand> out;
  for (std::size_t i = 0; i < j.size(); ++i) {
    const std::string where = source + ": commands[" + std::to_string(i) + "]";
    const auto& item = j[i];
    if (item.is_string()) {
      out.push_back(parse_line(item.get<std::string>(), where));
      continue;
    }
    if (!item.is_object() || !item.contains("command") || !item.at("command").is_string())
      throw InvalidInputError(where, "expected a string or an object with a \"command\" string");
    const std::string verb = lower(item.at("command").get<std::string>());
    auto num = [&](const char* key) {
      const auto& v = item.at(key);
      if (!v.is_number() || !std::isfinite(v.get<double>()))
        throw InvalidInputError(where, std::string(key) + ": must be a finite number");
      return v.get<double>();
    };
    for (const auto& [key, value] : item.items())
      if (key != "command" && key != "length_mm" && key != "angle_deg" && key != "angle_rad")
        throw InvalidInputError(where, key + ": unknown field");
    WireCommand c;
    if (verb == "push" || verb == "pull") {
      c.kind = verb == "push" ? WireCommand::Kind::Push : WireCommand::Kind::Pull;
      if (!item.contains("length_mm")) throw InvalidInputError(where, "length_mm: missing");
      c.value = num("length_mm");
      if (c.value < 0) throw InvalidInputError(where, "length_mm: must be >= 0");
    } else if (verb == "twist") {
      c.kind = WireCommand::Kind::Twist;
      const bool d = item.contains("angle_deg"), r = item.contains("angle_rad");
      if (d == r) throw InvalidInputError(where, "give exactly one of angle_deg, angle_rad");
      c.value = d ? num("angle_deg") * kDeg : num("angle_rad");
    } else {
      throw InvalidInputError(where, "command: unknown \"" + verb + "\" (push, pull, twist)");
    }
    out.push_back(c);
  }
  return out;
}

std::string commands_to_json(const std::vector<WireCommand>& commands) {
  nlohmann::ordered_json a = nlohmann::ordered_json::array();
  for (const auto& c : commands)
    a.push_back(c.kind == WireCommand::Kind::Twist
                    ? nlohmann::ordered_json{{"command", "twist"}, {"angle_rad", c.value}}
                    : nlohmann::ordered_json{{"command", c.kind == WireCommand::Kind::Push ? "push" : "pull"},
                                             {"length_mm", c.value}});
  return a.dump(1);
}

std::vector<WireCommand> read_commands(const std::filesystem::path& path) {
  const auto bytes = read_file_bytes(path, std::uint64_t{1} << 26);
  const std::string text(bytes.begin(), bytes.end());
  if (lower_extension(path) == ".json") return parse_commands_json(text, path.string());
  return parse_commands_text(text, path.string());
}

ScriptResult run_script(Navigator& nav, const Guidewire& start, const std::vector<WireCommand>& commands,
                        const ScriptOptions& options) {
  ScriptResult res;
  res.wire = start;
  StepStats initial;
  if (options.settle_first) initial = nav.settle(res.wire);
  else update_positions(res.wire);
  res.log.push_back(record_of(res.wire, 0, -1, "initial", initial));
  if (initial.blocked()) res.blocked = true, res.first_block = initial.verdict;
  const double step = nav.options().step_mm, twist_step = nav.options().twist_step_rad;
  for (std::size_t ci = 0; ci < commands.size(); ++ci) {
    const WireCommand& c = commands[ci];
    const std::string name = to_string(c);
    StepStats total;
    auto run_piece = [&](double amount) {
      switch (c.kind) {
        case WireCommand::Kind::Push: return nav.push(res.wire, amount);
        case WireCommand::Kind::Pull: return nav.pull(res.wire, amount);
        case WireCommand::Kind::Twist: return nav.twist(res.wire, amount);
      }
      return StepStats{};
    };
    if (!options.log_substeps) {
      total = run_piece(c.value);
      res.log.push_back(record_of(res.wire, static_cast<int>(res.log.size()), static_cast<int>(ci), name, total));
    } else {
      const double piece = c.kind == WireCommand::Kind::Twist ? twist_step : step;
      double remaining = c.value;
      while (std::abs(remaining) > 1e-12) {
        const double amount = std::clamp(remaining, -piece, piece);
        const StepStats s = run_piece(amount);
        add(total, s);
        res.log.push_back(record_of(res.wire, static_cast<int>(res.log.size()), static_cast<int>(ci), name, s));
        remaining -= amount;
        if (s.blocked() || s.limit_reached) break;
      }
    }
    ++res.commands_run;
    if (total.blocked() && !res.blocked) res.blocked = true, res.first_block = total.verdict;
    if (total.blocked() && options.stop_when_blocked) break;
  }
  return res;
}

void write_step_log_csv(const std::filesystem::path& path, const std::vector<StepRecord>& log) {
  write_file_atomically(path, [&](std::ostream& os) {
    os << std::setprecision(10);
    os << "index,command_index,command,depth_mm,twist_rad,energy_nmm,max_bend_rad,substeps,collisions,"
          "cancellations,ap_events,ap_joints_moved,tip_recoveries,blocked,block_reason,block_segment,"
          "tip_x_mm,tip_y_mm,tip_z_mm\n";
    for (const auto& r : log) {
      const Eigen::Vector3d tip = r.joint_positions_mm.empty() ? Eigen::Vector3d::Zero() : r.joint_positions_mm.back();
      os << r.index << ',' << r.command_index << ",\"" << r.command << "\"," << r.insertion_depth_mm << ','
         << r.twist_rad << ',' << r.energy_nmm << ',' << r.max_bend_rad << ',' << r.stats.substeps << ','
         << r.stats.collisions << ',' << r.stats.cancellations << ',' << r.stats.ap_events << ','
         << r.stats.ap_joints_moved << ',' << r.stats.tip_recoveries << ',' << (r.stats.blocked() ? 1 : 0) << ','
         << to_string(r.stats.verdict.reason) << ',' << r.stats.verdict.segment << ',' << tip.x() << ',' << tip.y()
         << ',' << tip.z() << '\n';
    }
  });
}

void write_joint_log_csv(const std::filesystem::path& path, const std::vector<StepRecord>& log) {
  write_file_atomically(path, [&](std::ostream& os) {
    os << std::setprecision(10);
    os << "index,joint,x_mm,y_mm,z_mm,theta_x_rad,theta_y_rad\n";
    for (const auto& r : log)
      for (std::size_t j = 0; j < r.joint_positions_mm.size(); ++j) {
        const auto& p = r.joint_positions_mm[j];
        const Eigen::Vector2d th = j < r.joint_angles_rad.size() ? r.joint_angles_rad[j] : Eigen::Vector2d::Zero();
        os << r.index << ',' << j << ',' << p.x() << ',' << p.y() << ',' << p.z() << ',' << th.x() << ','
           << th.y() << '\n';
      }
  });
}

std::string step_log_to_json(const std::vector<StepRecord>& log) {
  nlohmann::json records = nlohmann::json::array();
  for (const auto& r : log) {
    nlohmann::json j;
    j["index"] = r.index;
    j["command_index"] = r.command_index;
    j["command"] = r.command;
    j["depth_mm"] = r.insertion_depth_mm;
    j["twist_rad"] = r.twist_rad;
    j["energy_nmm"] = r.energy_nmm;
    j["max_bend_rad"] = r.max_bend_rad;
    j["first_free_joint"] = r.first_free_joint;
    j["substeps"] = r.stats.substeps;
    j["moved_mm"] = r.stats.moved_mm;
    j["twisted_rad"] = r.stats.twisted_rad;
    j["collisions"] = r.stats.collisions;
    j["cancellations"] = r.stats.cancellations;
    j["ap_events"] = r.stats.ap_events;
    j["ap_joints_moved"] = r.stats.ap_joints_moved;
    j["tip_recoveries"] = r.stats.tip_recoveries;
    j["limit_reached"] = r.stats.limit_reached;
    j["blocked"] = r.stats.blocked();
    if (r.stats.blocked()) {
      const auto& v = r.stats.verdict;
      j["verdict"] = {{"reason", to_string(v.reason)},
                      {"segment", v.segment},
                      {"position_mm", {v.position_mm.x(), v.position_mm.y(), v.position_mm.z()}},
                      {"nearest_branch", v.nearest_branch},
                      {"nearest_branch_name", v.nearest_branch_name},
                      {"distance_to_centerline_mm", v.distance_to_centerline_mm},
                      {"required_bend_rad", v.required_bend_rad},
                      {"message", v.message}};
    }
    nlohmann::json joints = nlohmann::json::array(), angles = nlohmann::json::array();
    for (const auto& p : r.joint_positions_mm) joints.push_back({p.x(), p.y(), p.z()});
    for (const auto& a : r.joint_angles_rad) angles.push_back({a.x(), a.y()});
    j["joints_mm"] = std::move(joints);
    j["angles_rad"] = std::move(angles);
    records.push_back(std::move(j));
  }
  return nlohmann::json{{"records", records}}.dump(1);
}

void write_step_log_json(const std::filesystem::path& path, const std::vector<StepRecord>& log) {
  const std::string text = step_log_to_json(log);
  write_file_atomically(path, [&](std::ostream& os) { os << text << '\n'; });
}

}  // namespace gwsim::navigation
