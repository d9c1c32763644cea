// JSON form of WireProperties (nlohmann-json stays in this file).
#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/core/json_fields.h>
#include <gwsim/navigation/wire.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <numbers>
#include <ostream>

namespace gwsim::navigation {

namespace {

using nlohmann::json;


using json_fields::Reader;

}  // namespace

WireProperties wire_properties_from_json(const std::string& text, const std::string& source) {
  const json j = json_fields::parse(text, source);
  const Reader rd{source};
  rd.only(j, "",
          {"segment_length_mm", "radius_mm", "theta_max_rad", "theta_max_deg", "stiffness", "segment_count",
           "length_mm", "tip", "home_springs"});
  WireProperties p;
  p.segment_length_mm = rd.number(j, "segment_length_mm", "", p.segment_length_mm);
  p.radius_mm = rd.number(j, "radius_mm", "", p.radius_mm);
  p.theta_max_rad = rd.angle(j, "theta_max", "", p.theta_max_rad);
  p.stiffness = rd.number(j, "stiffness", "", p.stiffness);
  if (j.contains("segment_count") && j.contains("length_mm"))
    rd.fail("length_mm", "give either segment_count or length_mm, not both");
  p.segment_count = rd.integer(j, "segment_count", "", p.segment_count);
  if (j.contains("length_mm")) {
    const double len = rd.number(j, "length_mm", "", 0);
    if (!(len > 0) || !(p.segment_length_mm > 0) || len / p.segment_length_mm > 100000)
      rd.fail("length_mm", "must be > 0 and at most 100000 segments");
    p.segment_count = static_cast<int>(std::lround(len / p.segment_length_mm));
  }
  if (j.contains("tip")) {
    const json& t = j.at("tip");
    rd.only(t, "tip.",
            {"shape", "angle_rad", "angle_deg", "segments", "curvature_per_mm", "length_mm"});
    if (t.contains("shape")) {
      const std::string s = rd.string(t, "shape", "tip.", "");
      if (s == "straight") p.tip.shape = TipShape::Straight;
      else if (s == "angled") p.tip.shape = TipShape::Angled;
      else if (s == "j" || s == "J" || s == "j_shaped" || s == "J-shaped") p.tip.shape = TipShape::JShaped;
      else rd.fail("tip.shape", "must be \"straight\", \"angled\" or \"j\" (got \"" + s + "\")");
    }
    p.tip.angle_rad = rd.angle(t, "angle", "tip.", p.tip.angle_rad);
    p.tip.segments = rd.integer(t, "segments", "tip.", p.tip.segments);
    p.tip.curvature_per_mm = rd.number(t, "curvature_per_mm", "tip.", p.tip.curvature_per_mm);
    p.tip.length_mm = rd.number(t, "length_mm", "tip.", p.tip.length_mm);
  }
  if (j.contains("home_springs")) {
    const json& h = j.at("home_springs");
    rd.only(h, "home_springs.", {"home_spring_stiffness", "damping", "time_step_s", "max_iterations", "tolerance_mm"});
    auto& hs = p.home_springs;
    hs.home_spring_stiffness = rd.number(h, "home_spring_stiffness", "home_springs.", hs.home_spring_stiffness);
    hs.damping = rd.number(h, "damping", "home_springs.", hs.damping);
    hs.time_step_s = rd.number(h, "time_step_s", "home_springs.", hs.time_step_s);
    hs.max_iterations = rd.integer(h, "max_iterations", "home_springs.", hs.max_iterations);
    hs.tolerance_mm = rd.number(h, "tolerance_mm", "home_springs.", hs.tolerance_mm);
  }
  try {
    validate(p);
  } catch (const InvalidInputError& e) {
    throw InvalidInputError(source, e.what());
  }
  return p;
}

std::string wire_properties_to_json(const WireProperties& p) {
  json j;
  j["segment_length_mm"] = p.segment_length_mm;
  j["radius_mm"] = p.radius_mm;
  j["theta_max_rad"] = p.theta_max_rad;
  j["stiffness"] = p.stiffness;
  j["segment_count"] = p.segment_count;
  const char* shape = p.tip.shape == TipShape::Angled ? "angled" : p.tip.shape == TipShape::JShaped ? "j" : "straight";
  j["tip"] = {{"shape", shape},
              {"angle_rad", p.tip.angle_rad},
              {"segments", p.tip.segments},
              {"curvature_per_mm", p.tip.curvature_per_mm},
              {"length_mm", p.tip.length_mm}};
  const auto& h = p.home_springs;
  j["home_springs"] = {{"home_spring_stiffness", h.home_spring_stiffness},
                       {"damping", h.damping},
                       {"time_step_s", h.time_step_s},
                       {"max_iterations", h.max_iterations},
                       {"tolerance_mm", h.tolerance_mm}};
  return j.dump(2);
}

WireProperties read_wire_properties(const std::filesystem::path& path) {
  const auto bytes = read_file_bytes(path, std::uint64_t{1} << 24);
  return wire_properties_from_json(std::string(bytes.begin(), bytes.end()), path.string());
}

void write_wire_properties(const std::filesystem::path& path, const WireProperties& properties) {
  validate(properties);
  const std::string text = wire_properties_to_json(properties);
  write_file_atomically(path, [&](std::ostream& os) { os << text << '\n'; });
}

}  // namespace gwsim::navigation
