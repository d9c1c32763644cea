#include "cli_common.h"

#include <gwsim/core/error.h>
#include <gwsim/core/file_util.h>

#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <sstream>

namespace gwsim::app {

namespace fs = std::filesystem;

void Progress::begin(const std::string& stage) {
  stage_ = stage;
  start_ = std::chrono::steady_clock::now();
  if (!quiet_) std::fprintf(stderr, "[gwsim] %s ...\n", stage.c_str());
}

double Progress::end(const std::string& detail) {
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  timings_[stage_] = seconds;
  if (!quiet_)
    std::fprintf(stderr, "[gwsim] %s done in %.2f s%s%s\n", stage_.c_str(), seconds, detail.empty() ? "" : ": ",
                 detail.c_str());
  return seconds;
}

void Progress::note(const std::string& message) const {
  if (!quiet_) std::fprintf(stderr, "[gwsim] %s\n", message.c_str());
}

StagedOutput::StagedOutput(fs::path final_dir) : final_(std::move(final_dir)) {
  if (final_.empty()) throw InvalidInputError("--out", "output folder is empty");
  std::error_code ec;
  if (fs::exists(final_, ec) && !fs::is_directory(final_, ec))
    throw InvalidInputError(final_.string(), "exists and is not a folder");
  const fs::path parent = fs::absolute(final_).parent_path();
  fs::create_directories(parent, ec);
  if (ec) throw IoError(parent.string(), "cannot create folder: " + ec.message());
  staging_ = parent / ("." + final_.filename().string() + ".partial-" + std::to_string(::getpid()));
  fs::remove_all(staging_, ec);
  fs::create_directories(staging_, ec);
  if (ec) throw IoError(staging_.string(), "cannot create staging folder: " + ec.message());
}

StagedOutput::~StagedOutput() {
  if (!committed_) {
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
}

void StagedOutput::commit() {
  std::error_code ec;
  fs::create_directories(final_, ec);
  if (ec) throw IoError(final_.string(), "cannot create folder: " + ec.message());
  for (const auto& entry : fs::directory_iterator(staging_)) {
    const fs::path target = final_ / entry.path().filename();
    if (entry.is_directory()) fs::remove_all(target, ec);
    fs::rename(entry.path(), target, ec);
    if (ec) throw IoError(target.string(), "cannot move output into place: " + ec.message());
  }
  fs::remove_all(staging_, ec);
  committed_ = true;
}

void write_json(const fs::path& path, const nlohmann::ordered_json& json) {
  write_file_atomically(path, [&](std::ostream& os) { os << json.dump(2) << '\n'; });
}

Eigen::Vector3d parse_vec3(const std::string& text, const std::string& field) {
  std::string s = text;
  for (char& c : s)
    if (c == ',' || c == ';') c = ' ';
  std::istringstream in(s);
  Eigen::Vector3d v;
  if (!(in >> v.x() >> v.y() >> v.z()) || !v.allFinite())
    throw InvalidInputError(field, "expected three numbers x,y,z (mm), got '" + text + "'");
  std::string rest;
  if (in >> rest) throw InvalidInputError(field, "expected three numbers x,y,z (mm), got '" + text + "'");
  return v;
}

nlohmann::ordered_json to_json(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

double peak_rss_mib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // Linux: KiB
}

}  // namespace gwsim::app
