#pragma once
// A catalogue of guidewire types (diameter class, tip shape, stiffness class) and the rule that
// turns a catalogue entry into the simulation model's parameters (navigation::WireProperties).
//
// The model rule (each constant a field of ModelRule, overridable in the catalogue file):
//  - radius r = outer diameter / 2 (0.014" = 0.3556 mm, 0.018" = 0.4572 mm, 0.035" = 0.889 mm).
//  - flexural rigidity EI = E_f * pi d^4 / 64 (N mm^2), with E_f the flexural modulus of the
//    stiffness class, treating the wire as a solid rod of its outer diameter d, which is how
//    Harrison et al. (J Endovasc Ther 2011;18:797-801, 3-point bending of intact 0.035" wires)
//    report it. Their measurements give the "stiff" class (Amplatz stiff, 17 GPa) and the
//    "super-stiff" class (Amplatz super stiff, 60.3 GPa). Floppy (1.5 GPa) and standard (4 GPa)
//    are modelling choices below the softest wire they measured (plain Amplatz, 9.5 GPa).
//    An entry may give its own flexural_modulus_gpa.
//  - joint stiffness k = EI / l (N mm / rad^2), the discretisation of a rod of rigidity EI at
//    segment length l (navigation/wire.h).
//  - strength theta_max = clamp(l / R_min, min_theta, max_theta): R_min is the tightest bend
//    radius the wire takes under the wall's push, R_min = R_ref * (EI / EI_ref)^(1/3), with
//    R_ref = 6 mm for a standard 0.035" wire (EI_ref). Modelling choice: a wall that can exert
//    a bounded moment bends a rod to a curvature that falls with EI; the cube root keeps the
//    spread across classes to the 3-4x seen between floppy and super-stiff wires in practice
//    rather than the 40x of the moduli.
//  - home-spring stiffness k_h = EI / l^3 (N/mm): the force of a cantilever of length l
//    deflected at its end, up to the factor 3. Modelling choice.
//  - tip: angled = `tip.angle` over round(tip.length / l) joints (at least 1); J = rest
//    curvature 1 / tip.radius over tip.length (default: a half turn, pi * radius).
//  - the soft distal part of real wires (their "tip length") is not modelled: the model's
//    stiffness is uniform along the wire.

#include <gwsim/navigation/wire.h>

#include <filesystem>
#include <string>
#include <vector>

namespace gwsim::selection {

enum class StiffnessClass { Floppy, Standard, Stiff, SuperStiff };
/// "floppy", "standard", "stiff", "super-stiff".
std::string to_string(StiffnessClass c);

/// One wire type of a catalogue.
struct CatalogueWire {
  std::string name;                        ///< unique in its catalogue
  std::string description;                 ///< free text (use, coating, ...)
  double outer_diameter_mm = 0.889;        ///< 0.035"
  navigation::TipShape tip_shape = navigation::TipShape::Straight;
  double tip_angle_rad = 0.0;              ///< angled tip: total bend
  double tip_radius_mm = 0.0;              ///< J tip: radius of the curl
  double tip_length_mm = 0.0;              ///< shaped part's length (angled: over which the angle is spread)
  StiffnessClass stiffness = StiffnessClass::Standard;
  double flexural_modulus_gpa = 0.0;       ///< > 0: overrides the class's modulus
  std::string source;                      ///< citation of measured values, or "modelling choice"
};

/// Constants of the catalogue-to-model rule (see the file comment).
struct ModelRule {
  double segment_length_mm = 1.5;          ///< l
  double floppy_modulus_gpa = 1.5;         ///< modelling choice
  double standard_modulus_gpa = 4.0;       ///< modelling choice
  double stiff_modulus_gpa = 17.0;         ///< Harrison et al. 2011, Amplatz stiff
  double super_stiff_modulus_gpa = 60.3;   ///< Harrison et al. 2011, Amplatz super stiff
  double reference_bend_radius_mm = 6.0;   ///< R_ref: standard 0.035" wire
  double bend_radius_exponent = 1.0 / 3.0;
  double min_theta_max_rad = 0.0174533;    ///< 1 deg
  double max_theta_max_rad = 1.0471976;    ///< 60 deg
};

struct WireCatalogue {
  std::string source;                      ///< file it was read from
  ModelRule rule;
  std::vector<CatalogueWire> wires;
};

/// Parses a catalogue (JSON):
/// {"format": "gwsim-wire-catalogue", "version": 1,
///  "model_rule": {"segment_length_mm": 1.5, ...ModelRule fields...},   (optional)
///  "wires": [{"name": "...", "description": "...", "diameter_in": 0.035 | "diameter_mm": 0.9,
///             "tip": {"shape": "straight"|"angled"|"j", "angle_deg": 45, "radius_mm": 3,
///                     "length_mm": 4},
///             "stiffness": "floppy"|"standard"|"stiff"|"super-stiff",
///             "flexural_modulus_gpa": 9.5, "source": "..."}]}
/// Unknown fields are refused; names must be unique and non-empty; diameters 0.1..5 mm (wires to large catheters).
/// Throws InvalidInputError "<source>: wires[3].tip.angle_deg: ..." naming the field.
WireCatalogue parse_catalogue(const std::string& json_text, const std::string& source = "catalogue");
/// Reads a catalogue file (IoError when unreadable).
WireCatalogue read_catalogue(const std::filesystem::path& path);
/// Canonical JSON of a catalogue (readable by parse_catalogue).
std::string catalogue_to_json(const WireCatalogue& catalogue);

/// Flexural rigidity EI of an entry under `rule` (N mm^2).
double flexural_rigidity_nmm2(const CatalogueWire& wire, const ModelRule& rule);

/// The simulation model of `wire` with `segment_count` segments (wire length N * l), by the rule
/// in the file comment. Throws InvalidInputError when the result is not a valid wire.
navigation::WireProperties wire_model(const CatalogueWire& wire, const ModelRule& rule, int segment_count);

}  // namespace gwsim::selection
