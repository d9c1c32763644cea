#pragma once
// Strict reading of JSON objects for gwsim's file formats (wire descriptions, catalogues,
// sweeps): unknown fields refused, wrong types and non-finite numbers refused, every error an
// InvalidInputError "<source>: <field>: <reason>". Header-only; the includer links
// nlohmann_json.

#include <gwsim/core/error.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <set>
#include <string>

namespace gwsim::json_fields {

/// Parses `text` as JSON; InvalidInputError(source, "not valid JSON: ...") otherwise.
inline nlohmann::json parse(const std::string& text, const std::string& source) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInputError(source, std::string("not valid JSON: ") + e.what());
  }
}

/// Field readers of one source (a file name); `prefix` is the dotted path of the object read
/// ("tip.", "wires[3].").
struct Reader {
  std::string source;

  [[noreturn]] void fail(const std::string& field, const std::string& reason) const {
    throw InvalidInputError(source, field + ": " + reason);
  }
  /// `obj` must be an object whose keys are all in `allowed`.
  void only(const nlohmann::json& obj, const std::string& prefix, const std::set<std::string>& allowed) const {
    if (!obj.is_object()) fail(prefix.empty() ? "(top level)" : prefix, "must be an object");
    for (const auto& [key, value] : obj.items())
      if (!allowed.count(key)) fail(prefix + key, "unknown field");
  }
  double number(const nlohmann::json& obj, const std::string& key, const std::string& prefix, double fallback) const {
    if (!obj.contains(key)) return fallback;
    const nlohmann::json& v = obj.at(key);
    if (!v.is_number()) fail(prefix + key, "must be a number");
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(prefix + key, "must be finite");
    return d;
  }
  int integer(const nlohmann::json& obj, const std::string& key, const std::string& prefix, int fallback) const {
    if (!obj.contains(key)) return fallback;
    const nlohmann::json& v = obj.at(key);
    if (!v.is_number_integer()) fail(prefix + key, "must be an integer");
    const auto i = v.get<std::int64_t>();
    if (i < -1000000000 || i > 1000000000) fail(prefix + key, "out of range");
    return static_cast<int>(i);
  }
  std::string string(const nlohmann::json& obj, const std::string& key, const std::string& prefix,
                     const std::string& fallback) const {
    if (!obj.contains(key)) return fallback;
    const nlohmann::json& v = obj.at(key);
    if (!v.is_string()) fail(prefix + key, "must be a string");
    return v.get<std::string>();
  }
  /// An angle given either as <base>_rad or <base>_deg (not both); returned in radians.
  double angle(const nlohmann::json& obj, const std::string& base, const std::string& prefix, double fallback) const {
    const bool r = obj.contains(base + "_rad"), d = obj.contains(base + "_deg");
    if (r && d) fail(prefix + base, "give either " + base + "_rad or " + base + "_deg, not both");
    if (r) return number(obj, base + "_rad", prefix, fallback);
    if (d) return number(obj, base + "_deg", prefix, fallback) * std::numbers::pi / 180.0;
    return fallback;
  }
};

}  // namespace gwsim::json_fields
