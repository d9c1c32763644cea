// The wire catalogue: the shipped file, the catalogue-to-model rule, and refusals that name the field.
#include <gwsim/core/error.h>
#include <gwsim/selection/catalogue.h>

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

using namespace gwsim;
using namespace gwsim::selection;

namespace {

constexpr double kPi = std::numbers::pi;

const WireCatalogue& shipped() {
  static const WireCatalogue c = read_catalogue(std::string(GWSIM_SOURCE_DIR) + "/data/wires.json");
  return c;
}

const CatalogueWire& wire(const std::string& name) {
  for (const auto& w : shipped().wires)
    if (w.name == name) return w;
  throw std::runtime_error("no wire " + name);
}

std::string refusal(const std::string& json) {
  try {
    parse_catalogue(json, "cat.json");
  } catch (const InvalidInputError& e) {
    return e.what();
  }
  return "accepted";
}

std::string one_wire(const std::string& fields) {
  return R"({"format": "gwsim-wire-catalogue", "version": 1, "wires": [{"name": "w", )" + fields + "}]}";
}

TEST(Catalogue, ShippedFileCoversTheDiameterAndStiffnessClasses) {
  const auto& cat = shipped();
  ASSERT_GE(cat.wires.size(), 6u);
  bool d014 = false, d018 = false, d035 = false, floppy = false, super_stiff = false, angled = false, j = false;
  for (const auto& w : cat.wires) {
    d014 |= std::abs(w.outer_diameter_mm - 0.3556) < 1e-9;
    d018 |= std::abs(w.outer_diameter_mm - 0.4572) < 1e-9;
    d035 |= std::abs(w.outer_diameter_mm - 0.889) < 1e-9;
    floppy |= w.stiffness == StiffnessClass::Floppy;
    super_stiff |= w.stiffness == StiffnessClass::SuperStiff;
    angled |= w.tip_shape == navigation::TipShape::Angled;
    j |= w.tip_shape == navigation::TipShape::JShaped;
    EXPECT_FALSE(w.source.empty()) << w.name << ": every entry says where its numbers come from";
  }
  EXPECT_TRUE(d014 && d018 && d035 && floppy && super_stiff && angled && j);
  // Every entry turns into a valid model.
  for (const auto& w : cat.wires) EXPECT_NO_THROW(wire_model(w, cat.rule, 60)) << w.name;
}

TEST(Catalogue, RigidityIsTheModulusTimesTheSolidRodInertia) {
  // Harrison et al. 2011: super stiff 60.3 GPa; 0.035" = 0.889 mm.
  const double d = 0.889;
  EXPECT_NEAR(flexural_rigidity_nmm2(wire("035-super-stiff-straight"), shipped().rule), 60.3e3 * kPi * std::pow(d, 4) / 64,
              1e-9);
  const auto p = wire_model(wire("035-super-stiff-straight"), shipped().rule, 40);
  const double ei = 60.3e3 * kPi * std::pow(d, 4) / 64, l = shipped().rule.segment_length_mm;
  EXPECT_NEAR(p.stiffness, ei / l, 1e-9);
  EXPECT_NEAR(p.home_springs.home_spring_stiffness, ei / (l * l * l), 1e-9);
  EXPECT_NEAR(p.radius_mm, d / 2, 1e-12);
  EXPECT_EQ(p.segment_count, 40);
  // theta_max = l / R_min with R_min = R_ref (EI / EI_ref)^(1/3), EI_ref of a standard 0.035" wire.
  const double ei_ref = 4.0e3 * kPi * std::pow(d, 4) / 64;
  EXPECT_NEAR(p.theta_max_rad, l / (6.0 * std::cbrt(ei / ei_ref)), 1e-6);
}

TEST(Catalogue, StifferAndThickerWiresAreStrongerAndBendLess) {
  const auto& r = shipped().rule;
  const auto floppy = wire_model(wire("035-floppy-angled"), r, 50);
  const auto standard = wire_model(wire("035-standard-angled"), r, 50);
  const auto stiff = wire_model(wire("035-stiff-straight"), r, 50);
  const auto super_stiff = wire_model(wire("035-super-stiff-straight"), r, 50);
  EXPECT_LT(floppy.stiffness, standard.stiffness);
  EXPECT_LT(standard.stiffness, stiff.stiffness);
  EXPECT_LT(stiff.stiffness, super_stiff.stiffness);
  EXPECT_GT(floppy.theta_max_rad, standard.theta_max_rad);
  EXPECT_GT(standard.theta_max_rad, stiff.theta_max_rad);
  EXPECT_GT(stiff.theta_max_rad, super_stiff.theta_max_rad);
  // The same class in a thinner wire bends more.
  const auto thin = wire_model(wire("014-floppy-angled"), r, 50);
  EXPECT_GT(thin.theta_max_rad, floppy.theta_max_rad);
  EXPECT_LE(thin.theta_max_rad, r.max_theta_max_rad + 1e-12);
}

TEST(Catalogue, TipShapesBecomeRestAngles) {
  const auto& r = shipped().rule;
  const auto angled = wire_model(wire("035-standard-angled"), r, 50);
  EXPECT_EQ(angled.tip.shape, navigation::TipShape::Angled);
  EXPECT_NEAR(angled.tip.angle_rad, 45 * kPi / 180, 1e-12);
  EXPECT_EQ(angled.tip.segments, 2);  // 3 mm at l = 1.5 mm
  const auto j = wire_model(wire("035-standard-j3"), r, 50);
  EXPECT_EQ(j.tip.shape, navigation::TipShape::JShaped);
  EXPECT_NEAR(j.tip.curvature_per_mm, 1.0 / 3.0, 1e-12);
  EXPECT_NEAR(j.tip.length_mm, kPi * 3.0, 1e-12);  // a half turn by default
}

TEST(Catalogue, RoundTripsThroughItsCanonicalJson) {
  const WireCatalogue again = parse_catalogue(catalogue_to_json(shipped()), "again");
  ASSERT_EQ(again.wires.size(), shipped().wires.size());
  for (std::size_t i = 0; i < again.wires.size(); ++i) {
    const auto a = wire_model(again.wires[i], again.rule, 30), b = wire_model(shipped().wires[i], shipped().rule, 30);
    EXPECT_EQ(navigation::wire_properties_to_json(a), navigation::wire_properties_to_json(b)) << again.wires[i].name;
  }
}

TEST(Catalogue, RefusesBadEntriesNamingTheField) {
  EXPECT_NE(refusal("{").find("cat.json: not valid JSON"), std::string::npos);
  EXPECT_NE(refusal(R"({"wires": []})").find("wires"), std::string::npos);
  EXPECT_NE(refusal(one_wire(R"("diameter_in": 0.035, "stiffness": "standard", "colour": "red")")).find("wires[0].colour: unknown field"),
            std::string::npos);
  EXPECT_NE(refusal(one_wire(R"("diameter_in": 0.035, "stiffness": "bendy")")).find("wires[0].stiffness"), std::string::npos);
  EXPECT_NE(refusal(one_wire(R"("diameter_in": 0.35, "stiffness": "stiff")")).find("wires[0].diameter_in"), std::string::npos);
  EXPECT_NE(refusal(one_wire(R"("stiffness": "stiff")")).find("wires[0].diameter_in"), std::string::npos);
  EXPECT_NE(refusal(one_wire(R"("diameter_in": 0.035, "stiffness": "stiff", "tip": {"shape": "angled"})")).find("wires[0].tip.angle_deg"),
            std::string::npos);
  EXPECT_NE(refusal(one_wire(R"("diameter_in": 0.035, "stiffness": "stiff", "tip": {"shape": "j", "radius_mm": 0.1})")).find("wires[0].tip.radius_mm"),
            std::string::npos);
  EXPECT_NE(refusal(R"({"wires": [{"name": "a", "diameter_in": 0.035, "stiffness": "stiff"},
                                  {"name": "a", "diameter_in": 0.018, "stiffness": "stiff"}]})")
                .find("wires[1].name: \"a\" appears twice"),
            std::string::npos);
  EXPECT_NE(refusal(R"({"model_rule": {"segment_length_mm": -1}, "wires": [{"name": "a", "diameter_in": 0.035, "stiffness": "stiff"}]})")
                .find("model_rule.segment_length_mm"),
            std::string::npos);
  EXPECT_THROW(read_catalogue("/nonexistent/wires.json"), IoError);
}

}  // namespace
