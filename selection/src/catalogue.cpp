#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>
#include <gwsim/core/json_fields.h>
#include <gwsim/selection/catalogue.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <ostream>
#include <set>

namespace gwsim::selection {

namespace {

using nlohmann::json;
using nlohmann::ordered_json;
constexpr double kPi = std::numbers::pi;
constexpr double kInch = 25.4;

StiffnessClass parse_stiffness(const json_fields::Reader& rd, const std::string& field, const std::string& s) {
  if (s == "floppy") return StiffnessClass::Floppy;
  if (s == "standard") return StiffnessClass::Standard;
  if (s == "stiff") return StiffnessClass::Stiff;
  if (s == "super-stiff" || s == "superstiff" || s == "super_stiff") return StiffnessClass::SuperStiff;
  rd.fail(field, "must be \"floppy\", \"standard\", \"stiff\" or \"super-stiff\" (got \"" + s + "\")");
}

const char* shape_name(navigation::TipShape s) {
  switch (s) {
    case navigation::TipShape::Straight: return "straight";
    case navigation::TipShape::Angled: return "angled";
    case navigation::TipShape::JShaped: return "j";
  }
  return "straight";
}

double class_modulus_gpa(StiffnessClass c, const ModelRule& r) {
  switch (c) {
    case StiffnessClass::Floppy: return r.floppy_modulus_gpa;
    case StiffnessClass::Standard: return r.standard_modulus_gpa;
    case StiffnessClass::Stiff: return r.stiff_modulus_gpa;
    case StiffnessClass::SuperStiff: return r.super_stiff_modulus_gpa;
  }
  return r.standard_modulus_gpa;
}

void check_rule(const json_fields::Reader& rd, const ModelRule& r) {
  auto positive = [&](double v, const char* name) {
    if (!(v > 0) || !std::isfinite(v)) rd.fail(std::string("model_rule.") + name, "must be > 0");
  };
  positive(r.segment_length_mm, "segment_length_mm");
  positive(r.floppy_modulus_gpa, "floppy_modulus_gpa");
  positive(r.standard_modulus_gpa, "standard_modulus_gpa");
  positive(r.stiff_modulus_gpa, "stiff_modulus_gpa");
  positive(r.super_stiff_modulus_gpa, "super_stiff_modulus_gpa");
  positive(r.reference_bend_radius_mm, "reference_bend_radius_mm");
  if (!(r.bend_radius_exponent >= 0) || r.bend_radius_exponent > 2)
    rd.fail("model_rule.bend_radius_exponent", "must be in 0..2");
  positive(r.min_theta_max_rad, "min_theta_max");
  if (!(r.max_theta_max_rad >= r.min_theta_max_rad) || r.max_theta_max_rad >= kPi)
    rd.fail("model_rule.max_theta_max", "must be >= min_theta_max and < 180 deg");
}

}  // namespace

std::string to_string(StiffnessClass c) {
  switch (c) {
    case StiffnessClass::Floppy: return "floppy";
    case StiffnessClass::Standard: return "standard";
    case StiffnessClass::Stiff: return "stiff";
    case StiffnessClass::SuperStiff: return "super-stiff";
  }
  return "standard";
}

WireCatalogue parse_catalogue(const std::string& text, const std::string& source) {
  const json j = json_fields::parse(text, source);
  const json_fields::Reader rd{source};
  rd.only(j, "", {"format", "version", "description", "sources", "model_rule", "wires"});
  if (rd.string(j, "format", "", "gwsim-wire-catalogue") != "gwsim-wire-catalogue")
    rd.fail("format", "must be \"gwsim-wire-catalogue\"");
  if (rd.integer(j, "version", "", 1) != 1) rd.fail("version", "only version 1 is known");
  WireCatalogue cat;
  cat.source = source;
  if (j.contains("model_rule")) {
    const json& m = j.at("model_rule");
    const std::string p = "model_rule.";
    rd.only(m, p,
            {"segment_length_mm", "floppy_modulus_gpa", "standard_modulus_gpa", "stiff_modulus_gpa",
             "super_stiff_modulus_gpa", "reference_bend_radius_mm", "bend_radius_exponent", "min_theta_max_deg",
             "min_theta_max_rad", "max_theta_max_deg", "max_theta_max_rad", "note"});
    ModelRule& r = cat.rule;
    r.segment_length_mm = rd.number(m, "segment_length_mm", p, r.segment_length_mm);
    r.floppy_modulus_gpa = rd.number(m, "floppy_modulus_gpa", p, r.floppy_modulus_gpa);
    r.standard_modulus_gpa = rd.number(m, "standard_modulus_gpa", p, r.standard_modulus_gpa);
    r.stiff_modulus_gpa = rd.number(m, "stiff_modulus_gpa", p, r.stiff_modulus_gpa);
    r.super_stiff_modulus_gpa = rd.number(m, "super_stiff_modulus_gpa", p, r.super_stiff_modulus_gpa);
    r.reference_bend_radius_mm = rd.number(m, "reference_bend_radius_mm", p, r.reference_bend_radius_mm);
    r.bend_radius_exponent = rd.number(m, "bend_radius_exponent", p, r.bend_radius_exponent);
    r.min_theta_max_rad = rd.angle(m, "min_theta_max", p, r.min_theta_max_rad);
    r.max_theta_max_rad = rd.angle(m, "max_theta_max", p, r.max_theta_max_rad);
  }
  check_rule(rd, cat.rule);
  if (!j.contains("wires") || !j.at("wires").is_array() || j.at("wires").empty())
    rd.fail("wires", "must be a non-empty array");
  std::set<std::string> names;
  for (std::size_t i = 0; i < j.at("wires").size(); ++i) {
    const json& w = j.at("wires")[i];
    const std::string p = "wires[" + std::to_string(i) + "].";
    rd.only(w, p,
            {"name", "description", "diameter_in", "diameter_mm", "tip", "stiffness", "flexural_modulus_gpa", "source"});
    CatalogueWire e;
    e.name = rd.string(w, "name", p, "");
    if (e.name.empty()) rd.fail(p + "name", "must be a non-empty string");
    if (!names.insert(e.name).second) rd.fail(p + "name", "\"" + e.name + "\" appears twice");
    e.description = rd.string(w, "description", p, "");
    e.source = rd.string(w, "source", p, "");
    if (w.contains("diameter_in") == w.contains("diameter_mm")) rd.fail(p + "diameter_in", "give diameter_in or diameter_mm");
    e.outer_diameter_mm = w.contains("diameter_in") ? rd.number(w, "diameter_in", p, 0) * kInch : rd.number(w, "diameter_mm", p, 0);
    if (!(e.outer_diameter_mm >= 0.1 && e.outer_diameter_mm <= 5.0))
      rd.fail(p + (w.contains("diameter_in") ? "diameter_in" : "diameter_mm"), "outer diameter must be 0.1..5 mm");
    if (!w.contains("stiffness")) rd.fail(p + "stiffness", "missing");
    e.stiffness = parse_stiffness(rd, p + "stiffness", rd.string(w, "stiffness", p, ""));
    e.flexural_modulus_gpa = rd.number(w, "flexural_modulus_gpa", p, 0.0);
    if (w.contains("flexural_modulus_gpa") && !(e.flexural_modulus_gpa > 0 && e.flexural_modulus_gpa <= 500))
      rd.fail(p + "flexural_modulus_gpa", "must be in (0, 500] GPa");
    if (w.contains("tip")) {
      const json& t = w.at("tip");
      const std::string tp = p + "tip.";
      rd.only(t, tp, {"shape", "angle_deg", "angle_rad", "radius_mm", "length_mm"});
      const std::string shape = rd.string(t, "shape", tp, "straight");
      if (shape == "straight") e.tip_shape = navigation::TipShape::Straight;
      else if (shape == "angled") e.tip_shape = navigation::TipShape::Angled;
      else if (shape == "j" || shape == "J") e.tip_shape = navigation::TipShape::JShaped;
      else rd.fail(tp + "shape", "must be \"straight\", \"angled\" or \"j\" (got \"" + shape + "\")");
      e.tip_angle_rad = rd.angle(t, "angle", tp, 0.0);
      e.tip_radius_mm = rd.number(t, "radius_mm", tp, 0.0);
      e.tip_length_mm = rd.number(t, "length_mm", tp, 0.0);
      if (e.tip_shape == navigation::TipShape::Angled) {
        if (!(e.tip_angle_rad > 0 && e.tip_angle_rad < kPi)) rd.fail(tp + "angle_deg", "an angled tip needs an angle in (0, 180) deg");
        if (!t.contains("length_mm")) e.tip_length_mm = 3.0;
      }
      if (e.tip_shape == navigation::TipShape::JShaped) {
        if (!(e.tip_radius_mm >= 0.5 && e.tip_radius_mm <= 50)) rd.fail(tp + "radius_mm", "a J tip needs a radius of 0.5..50 mm");
        if (!t.contains("length_mm")) e.tip_length_mm = kPi * e.tip_radius_mm;
      }
      if (!(e.tip_length_mm >= 0 && e.tip_length_mm <= 200)) rd.fail(tp + "length_mm", "must be 0..200 mm");
    }
    cat.wires.push_back(std::move(e));
  }
  return cat;
}

WireCatalogue read_catalogue(const std::filesystem::path& path) {
  const auto bytes = read_file_bytes(path, std::uint64_t{1} << 24);
  return parse_catalogue(std::string(bytes.begin(), bytes.end()), path.string());
}

std::string catalogue_to_json(const WireCatalogue& cat) {
  ordered_json j;
  j["format"] = "gwsim-wire-catalogue";
  j["version"] = 1;
  const ModelRule& r = cat.rule;
  j["model_rule"] = {{"segment_length_mm", r.segment_length_mm},
                     {"floppy_modulus_gpa", r.floppy_modulus_gpa},
                     {"standard_modulus_gpa", r.standard_modulus_gpa},
                     {"stiff_modulus_gpa", r.stiff_modulus_gpa},
                     {"super_stiff_modulus_gpa", r.super_stiff_modulus_gpa},
                     {"reference_bend_radius_mm", r.reference_bend_radius_mm},
                     {"bend_radius_exponent", r.bend_radius_exponent},
                     {"min_theta_max_rad", r.min_theta_max_rad},
                     {"max_theta_max_rad", r.max_theta_max_rad}};
  j["wires"] = ordered_json::array();
  for (const auto& w : cat.wires) {
    ordered_json e;
    e["name"] = w.name;
    if (!w.description.empty()) e["description"] = w.description;
    e["diameter_mm"] = w.outer_diameter_mm;
    ordered_json tip = {{"shape", shape_name(w.tip_shape)}};
    if (w.tip_shape == navigation::TipShape::Angled) tip["angle_rad"] = w.tip_angle_rad;
    if (w.tip_shape == navigation::TipShape::JShaped) tip["radius_mm"] = w.tip_radius_mm;
    if (w.tip_shape != navigation::TipShape::Straight) tip["length_mm"] = w.tip_length_mm;
    e["tip"] = tip;
    e["stiffness"] = to_string(w.stiffness);
    if (w.flexural_modulus_gpa > 0) e["flexural_modulus_gpa"] = w.flexural_modulus_gpa;
    if (!w.source.empty()) e["source"] = w.source;
    j["wires"].push_back(e);
  }
  return j.dump(2);
}

double flexural_rigidity_nmm2(const CatalogueWire& w, const ModelRule& rule) {
  const double modulus_gpa = w.flexural_modulus_gpa > 0 ? w.flexural_modulus_gpa : class_modulus_gpa(w.stiffness, rule);
  const double d = w.outer_diameter_mm;
  return modulus_gpa * 1000.0 * kPi * d * d * d * d / 64.0;  // GPa = 1000 N/mm^2
}

navigation::WireProperties wire_model(const CatalogueWire& w, const ModelRule& rule, int segment_count) {
  const double l = rule.segment_length_mm;
  const double ei = flexural_rigidity_nmm2(w, rule);
  CatalogueWire reference;  // a standard 0.035" wire
  reference.outer_diameter_mm = 0.035 * kInch;
  reference.stiffness = StiffnessClass::Standard;
  const double ei_ref = flexural_rigidity_nmm2(reference, rule);
  const double r_min = rule.reference_bend_radius_mm * std::pow(ei / ei_ref, rule.bend_radius_exponent);

  navigation::WireProperties p;
  p.segment_length_mm = l;
  p.radius_mm = 0.5 * w.outer_diameter_mm;
  p.stiffness = ei / l;
  p.theta_max_rad = std::clamp(l / r_min, rule.min_theta_max_rad, rule.max_theta_max_rad);
  p.segment_count = segment_count;
  p.home_springs.home_spring_stiffness = ei / (l * l * l);
  p.tip.shape = w.tip_shape;
  if (w.tip_shape == navigation::TipShape::Angled) {
    p.tip.angle_rad = w.tip_angle_rad;
    p.tip.segments = std::max(1, static_cast<int>(std::lround(w.tip_length_mm / l)));
  } else if (w.tip_shape == navigation::TipShape::JShaped) {
    p.tip.curvature_per_mm = 1.0 / w.tip_radius_mm;
    p.tip.length_mm = w.tip_length_mm;
  }
  try {
    navigation::validate(p);
  } catch (const InvalidInputError& e) {
    throw InvalidInputError("wire " + w.name, e.what());
  }
  return p;
}

}  // namespace gwsim::selection
