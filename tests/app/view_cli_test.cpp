// `gwsim view` without a display: a clear message and exit code 4 (backend unavailable).
#include <gtest/gtest.h>

#include "run_gwsim.h"
#include "test_support.h"

#include <cstdlib>

TEST(ViewCli, WithoutADisplaySaysSoAndExitsWithCode4) {
  const auto dir = gwsim::test::scratch_dir();
  unsetenv("DISPLAY");  // the child gwsim inherits this process's environment
  unsetenv("WAYLAND_DISPLAY");
  const auto run = gwsim::test::run_gwsim("view --phantom-spacing 1.0 --segments 20", dir);
  EXPECT_EQ(run.code, 4) << run.output;
  EXPECT_NE(run.output.find("DISPLAY"), std::string::npos) << run.output;
}
