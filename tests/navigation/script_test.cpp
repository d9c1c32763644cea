// Scripted insertion: command parsing, run_script and the step log writers.
#include <gwsim/core/error.h>
#include <gwsim/navigation/script.h>
#include <gwsim/segmentation/phantom.h>

#include <gtest/gtest.h>

#include "test_support.h"
#include "tube_mesh.h"

#include <nlohmann/json.hpp>

#include <fstream>
#include <numbers>
#include <sstream>

using namespace gwsim;
using namespace gwsim::navigation;

namespace {
std::string slurp(const std::filesystem::path& p) {
  std::ifstream is(p);
  std::stringstream ss;
  ss << is.rdbuf();
  return ss.str();
}
std::string error_of(const std::string& text) {
  try {
    parse_commands_text(text, "s.txt");
  } catch (const InvalidInputError& e) {
    return e.what();
  }
  return "no error";
}
}  // namespace

TEST(Script, ParsesTextCommands) {
  const auto c = parse_commands_text("# insert\npush 10\n\npush 2.5mm\ntwist 30deg  # turn\npull 5 mm\ntwist -0.5 rad\n");
  ASSERT_EQ(c.size(), 5u);
  EXPECT_EQ(c[0].kind, WireCommand::Kind::Push);
  EXPECT_DOUBLE_EQ(c[0].value, 10.0);
  EXPECT_DOUBLE_EQ(c[1].value, 2.5);
  EXPECT_EQ(c[2].kind, WireCommand::Kind::Twist);
  EXPECT_NEAR(c[2].value, std::numbers::pi / 6, 1e-12);
  EXPECT_EQ(c[3].kind, WireCommand::Kind::Pull);
  EXPECT_DOUBLE_EQ(c[4].value, -0.5);
  EXPECT_EQ(to_string(c[2]), "twist 30 deg");
}

TEST(Script, TextErrorsNameTheLine) {
  EXPECT_NE(error_of("push 1\nshove 3\n").find("line 2"), std::string::npos);
  EXPECT_NE(error_of("twist 30\n").find("deg or rad"), std::string::npos);  // no silent unit
  EXPECT_NE(error_of("push 3 cm\n").find("mm"), std::string::npos);
  EXPECT_NE(error_of("push -3\n").find(">= 0"), std::string::npos);
  EXPECT_NE(error_of("push\n").find("needs a value"), std::string::npos);
  EXPECT_NE(error_of("push abc\n").find("bad number"), std::string::npos);
}

TEST(Script, JsonFormRoundTripsExactly) {
  const std::vector<WireCommand> c = {{WireCommand::Kind::Push, 0.1 + 0.2},
                                      {WireCommand::Kind::Twist, -std::numbers::pi / 7},
                                      {WireCommand::Kind::Pull, 1.0 / 3.0}};
  const auto back = parse_commands_json(commands_to_json(c));
  ASSERT_EQ(back.size(), c.size());
  for (std::size_t i = 0; i < c.size(); ++i) {
    EXPECT_EQ(back[i].kind, c[i].kind);
    EXPECT_EQ(back[i].value, c[i].value);
  }
}

TEST(Script, ParsesJsonCommands) {
  const auto c = parse_commands_json(
      R"({"commands": ["push 4", {"command": "twist", "angle_deg": 90}, {"command": "pull", "length_mm": 1}]})");
  ASSERT_EQ(c.size(), 3u);
  EXPECT_NEAR(c[1].value, std::numbers::pi / 2, 1e-12);
  EXPECT_EQ(c[2].kind, WireCommand::Kind::Pull);
  auto err = [](const std::string& t) {
    try {
      parse_commands_json(t, "s.json");
    } catch (const InvalidInputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(err(R"([{"command": "push"}])").find("commands[0]: length_mm"), std::string::npos);
  EXPECT_NE(err(R"([1, {"command": "twist", "angle_deg": 1, "angle_rad": 1}])").find("commands[0]"), std::string::npos);
  EXPECT_NE(err(R"([{"command": "twist", "angle_deg": 1, "angle_rad": 1}])").find("exactly one"), std::string::npos);
  EXPECT_NE(err(R"([{"command": "push", "length_mm": 1, "speed": 2}])").find("speed"), std::string::npos);
  EXPECT_NE(err("{").find("s.json"), std::string::npos);
}

TEST(Script, RunsAndLogs) {
  const auto model = segmentation::straight_tube(60.0, 2.0);
  const TriangleMesh mesh = test::sweep_tube_mesh(model.branches[0], 32, 1.0);
  const Mask mask = segmentation::rasterize(model, segmentation::grid_for(model, 0.4, 2.0));
  const Centerline cl = model.centerline();
  Navigator nav(mesh, mask, &cl);
  WireProperties p;
  p.segment_count = 30;
  p.segment_length_mm = 1.5;
  const Guidewire w0 = make_guidewire(p, {0, 0, 3}, {0, 0, 1}, 2.0);

  const auto dir = test::scratch_dir();
  {
    std::ofstream os(dir / "script.txt");
    os << "push 10\ntwist 30deg\npull 5\npush 200\n";
  }
  const auto commands = read_commands(dir / "script.txt");
  const ScriptResult r = run_script(nav, w0, commands);
  ASSERT_EQ(r.log.size(), 5u);
  EXPECT_EQ(r.commands_run, 4);
  EXPECT_FALSE(r.blocked);
  EXPECT_EQ(r.log[0].command, "initial");
  EXPECT_NEAR(r.log[1].insertion_depth_mm, 12.0, 1e-9);
  EXPECT_NEAR(r.log[2].twist_rad, std::numbers::pi / 6, 1e-12);
  EXPECT_NEAR(r.log[3].insertion_depth_mm, 7.0, 1e-9);
  // The last push stops at the wire's length (45 mm), still inside the 60 mm tube.
  EXPECT_TRUE(r.log[4].stats.limit_reached);
  EXPECT_NEAR(r.wire.insertion_depth_mm, 45.0, 1e-9);
  EXPECT_EQ(r.log[1].joint_positions_mm.size(), 31u);
  EXPECT_NEAR(r.log[1].joint_positions_mm.back().z(), 15.0, 1e-9);

  ScriptOptions sub;
  sub.log_substeps = true;
  const ScriptResult rs = run_script(nav, w0, {commands[0]}, sub);
  EXPECT_EQ(rs.log.size(), 1u + 20u);  // 10 mm in 0.5 mm sub-steps

  write_step_log_csv(dir / "log.csv", r.log);
  write_joint_log_csv(dir / "joints.csv", r.log);
  write_step_log_json(dir / "log.json", r.log);
  const std::string csv = slurp(dir / "log.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 6);
  EXPECT_NE(csv.find("\"push 10 mm\""), std::string::npos);
  const std::string joints = slurp(dir / "joints.csv");
  EXPECT_EQ(std::count(joints.begin(), joints.end(), '\n'), 1 + 5 * 31);
  const auto j = nlohmann::json::parse(slurp(dir / "log.json"));
  ASSERT_EQ(j["records"].size(), 5u);
  EXPECT_NEAR(j["records"][1]["depth_mm"].get<double>(), 12.0, 1e-9);
  EXPECT_EQ(j["records"][1]["joints_mm"].size(), 31u);
}

TEST(Script, BlockedCommandIsRecordedAndCanStopTheScript) {
  auto model = segmentation::torus_tube(5.0, 1.5, std::numbers::pi / 2, 128);
  const TriangleMesh mesh = test::sweep_tube_mesh(model.branches[0], 40, 0.2);
  const Mask mask = segmentation::rasterize(model, segmentation::grid_for(model, 0.2, 2.0));
  Navigator nav(mesh, mask);
  WireProperties p;
  p.segment_count = 20;
  p.segment_length_mm = 1.0;
  p.radius_mm = 0.4;
  p.theta_max_rad = 0.03;
  const Guidewire w0 = make_guidewire(p, {5 * std::cos(0.05), 5 * std::sin(0.05), 0},
                                      {-std::sin(0.05), std::cos(0.05), 0}, 1.0);
  ScriptOptions stop;
  stop.stop_when_blocked = true;
  const ScriptResult r = run_script(nav, w0, parse_commands_text("push 10\npush 1\n"), stop);
  EXPECT_TRUE(r.blocked);
  EXPECT_EQ(r.first_block.reason, BlockReason::ThetaMaxTooSmall);
  EXPECT_EQ(r.commands_run, 1);
  EXPECT_TRUE(r.log.back().stats.blocked());
  const std::string j = step_log_to_json(r.log);
  EXPECT_NE(j.find("theta_max_too_small"), std::string::npos);
}
