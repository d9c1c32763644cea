#pragma once
// Running the built gwsim program from a test (GWSIM_BINARY, defined for tests/app/ targets).

#include <nlohmann/json.hpp>

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace gwsim::test {

struct CliRun {
  int code = -1;       ///< exit code (-1: killed by a signal)
  std::string output;  ///< stdout and stderr together
};

/// Runs `gwsim ARGS` (shell words) with its output captured through a file in `dir`.
inline CliRun run_gwsim(const std::string& args, const std::filesystem::path& dir) {
  const std::filesystem::path log = dir / "gwsim-output.txt";
  const std::string command = std::string(GWSIM_BINARY) + " " + args + " > '" + log.string() + "' 2>&1";
  const int status = std::system(command.c_str());
  CliRun run;
  run.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  run.output = ss.str();
  std::filesystem::remove(log);
  return run;
}

inline nlohmann::json read_json(const std::filesystem::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

}  // namespace gwsim::test
