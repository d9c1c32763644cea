#pragma once
// Helpers shared by the tests: where the real data lives, a scratch folder per test.

#include <gwsim/core/error.h>

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

namespace gwsim::test {

/// ../shared/data beside the repository (GWSIM_SHARED_DATA_DIR at build time,
/// overridable with the environment variable GWSIM_SHARED_DATA).
inline std::filesystem::path shared_data_dir() {
  if (const char* env = std::getenv("GWSIM_SHARED_DATA")) return env;
  return GWSIM_SHARED_DATA_DIR;
}

/// Path of a file under ../shared/data, or an empty path when the folder is absent.
inline std::filesystem::path shared_file(const std::string& relative) {
  const auto p = shared_data_dir() / relative;
  return std::filesystem::exists(p) ? p : std::filesystem::path{};
}

/// A fresh, empty scratch folder for the running test (under the build tree's temp dir).
inline std::filesystem::path scratch_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  auto dir = std::filesystem::temp_directory_path() / "gwsim-tests" /
             (std::string(info->test_suite_name()) + "." + info->name());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// Expects `read()` to throw InvalidInputError whose message names the file of `path` and, when
/// given, contains `what`.
template <class Read>
void expect_invalid_input(const std::filesystem::path& path, Read&& read, const std::string& what = "") {
  try {
    read();
    ADD_FAILURE() << path << " was accepted";
  } catch (const InvalidInputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path.filename().string()), std::string::npos) << msg;
    if (!what.empty()) {
      EXPECT_NE(msg.find(what), std::string::npos) << "expected '" << what << "' in: " << msg;
    }
  }
}

}  // namespace gwsim::test

/// Skips the current test with a clear message when a ../shared/data file is missing.
#define GWSIM_REQUIRE_SHARED(var, relative)                                                      \
  const std::filesystem::path var = ::gwsim::test::shared_file(relative);                       \
  if (var.empty()) GTEST_SKIP() << "shared data absent: " << (::gwsim::test::shared_data_dir() / (relative)) \
                                << " (tests that need ../shared/data run in CI)"
