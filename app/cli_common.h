#pragma once
// Shared pieces of the gwsim subcommands: progress, timings, output staging, option parsing.

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <Eigen/Core>

#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace gwsim::app {

/// Progress lines on stderr ("[gwsim] surface: 12.3 s ..."), silenced by --quiet.
class Progress {
 public:
  explicit Progress(bool quiet = false) : quiet_(quiet) {}
  void set_quiet(bool quiet) { quiet_ = quiet; }
  /// A stage starts: prints its name.
  void begin(const std::string& stage);
  /// The current stage ends: prints its wall time and a detail; records the time (s).
  double end(const std::string& detail = {});
  void note(const std::string& message) const;
  /// Stage timings recorded so far, in seconds, in stage order.
  const nlohmann::ordered_json& timings() const { return timings_; }

 private:
  bool quiet_;
  std::string stage_;
  std::chrono::steady_clock::time_point start_{};
  nlohmann::ordered_json timings_ = nlohmann::ordered_json::object();
};

/// An output folder written as a whole: files go into a staging folder beside it and move into
/// place only when commit() is called, so a failed run leaves no half-written output.
class StagedOutput {
 public:
  explicit StagedOutput(std::filesystem::path final_dir);
  ~StagedOutput();  // removes the staging folder if not committed
  StagedOutput(const StagedOutput&) = delete;
  StagedOutput& operator=(const StagedOutput&) = delete;
  /// Path of `name` inside the staging folder.
  std::filesystem::path file(const std::string& name) const { return staging_ / name; }
  const std::filesystem::path& final_dir() const { return final_; }
  /// Moves every staged file into the final folder (replacing same-named files).
  void commit();

 private:
  std::filesystem::path final_;
  std::filesystem::path staging_;
  bool committed_ = false;
};

/// Writes pretty JSON atomically.
void write_json(const std::filesystem::path& path, const nlohmann::ordered_json& json);

/// Parses "x,y,z" (mm) into a vector; throws InvalidInputError naming `field`.
Eigen::Vector3d parse_vec3(const std::string& text, const std::string& field);

/// JSON array of a 3-vector.
nlohmann::ordered_json to_json(const Eigen::Vector3d& v);

/// Peak resident memory of this process so far (MiB).
double peak_rss_mib();

}  // namespace gwsim::app
