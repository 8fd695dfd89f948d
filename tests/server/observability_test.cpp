// Logs and metrics (issue 14, item 8): JSON log lines carry the robot, mission, plan and request they are
// about; robot sessions are logged at info; /metrics has a build-info series and gauges of missions and
// robots by status. And the small HTTP contract points that go with them (request ids, 426's Upgrade,
// fleetd's usage exit code).
#include "server/harness.hpp"

#include <fleetd/server/config.hpp>
#include <fleetd/server/logging.hpp>

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <regex>
#include <set>
#include <sstream>
#include <vector>

namespace fleetd::test {
namespace {

const std::string kIntersection = source_path("config/worlds/intersection.json");

/// The JSON log lines in captured stderr (every line must be JSON).
std::vector<json> json_lines(const std::string& text) {
  std::vector<json> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    auto j = json::parse(line, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << "not JSON: " << line;
    if (!j.is_discarded()) out.push_back(std::move(j));
  }
  return out;
}

/// The gauge's value in a Prometheus text (nullopt when the series is missing).
std::optional<double> series_value(const std::string& text, const std::string& series) {
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(series + " ", 0) == 0) return std::stod(line.substr(series.size() + 1));
  return std::nullopt;
}

TEST(Logging, JsonLinesCarryTheFieldsOfTheOpenScopes) {
  server::setup_logging("info", "json");
  testing::internal::CaptureStderr();
  spdlog::info("no scope");
  {
    server::LogScope robot(server::LogFields::of_robot("robot1"));
    spdlog::info("in a robot's scope");
    {
      server::LogScope action(server::LogFields::of_action("m \"1\"", "7"));
      spdlog::warn("in an action's scope");
    }
    spdlog::info("back in the robot's scope");
  }
  spdlog::info("no scope again");
  auto lines = json_lines(testing::internal::GetCapturedStderr());
  server::setup_logging("warn", "text");
  ASSERT_EQ(lines.size(), 5u);
  EXPECT_FALSE(lines[0].contains("robot"));
  EXPECT_EQ(lines[1]["robot"], "robot1");
  EXPECT_FALSE(lines[1].contains("mission"));
  EXPECT_EQ(lines[2]["robot"], "robot1");
  EXPECT_EQ(lines[2]["mission"], "m \"1\"");  // quoted as JSON
  EXPECT_EQ(lines[2]["plan"], "7");
  EXPECT_EQ(lines[2]["level"], "warning");
  EXPECT_EQ(lines[3]["robot"], "robot1");
  EXPECT_FALSE(lines[3].contains("plan"));
  EXPECT_FALSE(lines[4].contains("robot"));
  EXPECT_EQ(lines[4]["msg"], "no scope again");
}

TEST(Logging, RobotSessionsAreLoggedAtInfoWithTheRobotAndPlansWithThePlan) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  server::setup_logging("info", "json");
  testing::internal::CaptureStderr();
  {
    ScriptedRobot r1(d, "robot1", 1ms), r2(d, "robot2", 1ms);
    ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed(); }));
    auto c = d.client();
    ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"g1","type":"goto","robot":"robot1","place":"corridor401"})").status,
              201);
    ASSERT_TRUE(wait_until([&] { return body(c.get("/api/v1/missions/g1"))["status"] == "completed"; }, 30s))
        << c.get("/api/v1/missions/g1").body;
  }
  auto robots = d.client();
  ASSERT_TRUE(wait_until([&] { return body(robots.get("/api/v1/robots/robot1"))["connected"] == false; }));
  auto lines = json_lines(testing::internal::GetCapturedStderr());
  server::setup_logging("warn", "text");
  bool connected = false, disconnected = false, plan = false;
  for (const auto& l : lines) {
    const auto msg = l["msg"].get<std::string>();
    if (msg.find("robot robot1 connected") != std::string::npos) {
      connected = true;
      EXPECT_EQ(l["level"], "info");
      EXPECT_EQ(l["robot"], "robot1");
    }
    if (msg.find("robot robot1 disconnected") != std::string::npos) {
      disconnected = true;
      EXPECT_EQ(l["level"], "info");
      EXPECT_EQ(l["robot"], "robot1");
    }
    if (msg.rfind("plan ", 0) == 0 && msg.find("missions") != std::string::npos) {
      plan = true;
      EXPECT_TRUE(l.contains("plan")) << l.dump();
    }
  }
  EXPECT_TRUE(connected);
  EXPECT_TRUE(disconnected);
  EXPECT_TRUE(plan);
}

TEST(Metrics, BuildInfoAndGaugesOfMissionsAndRobotsByStatus) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  auto m = c.get("/metrics").body;
  std::smatch info;
  ASSERT_TRUE(std::regex_search(m, info, std::regex(R"(fleetd_build_info\{[^}]*version="[0-9.]+"[^}]*\} 1)"))) << m;
  EXPECT_EQ(series_value(m, "fleetd_robots{status=\"idle\"}"), 2.0) << m;
  EXPECT_EQ(series_value(m, "fleetd_missions{status=\"completed\"}"), 0.0) << m;

  // a mission for a robot that is not connected stays planned: the gauges say so while it does
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"g1","type":"goto","robot":"robot1","place":"corridor401"})").status,
            201);
  ASSERT_TRUE(wait_until(
      [&] { return series_value(c.get("/metrics").body, "fleetd_missions{status=\"planned\"}") == 1.0; }, 30s))
      << c.get("/metrics").body;
  EXPECT_EQ(series_value(c.get("/metrics").body, "fleetd_missions{status=\"queued\"}"), 0.0);

  ScriptedRobot r1(d, "robot1", 1ms), r2(d, "robot2", 1ms);  // (the plan may move robot2 out of the way)
  ASSERT_TRUE(wait_until([&] { return body(c.get("/api/v1/missions/g1"))["status"] == "completed"; }, 30s))
      << c.get("/api/v1/missions/g1").body;
  ASSERT_TRUE(wait_until([&] {
    auto text = c.get("/metrics").body;
    return series_value(text, "fleetd_missions{status=\"completed\"}") == 1.0 &&
           series_value(text, "fleetd_missions{status=\"planned\"}") == 0.0 &&
           series_value(text, "fleetd_missions{status=\"executing\"}") == 0.0;
  })) << c.get("/metrics").body;

  // pausing a robot moves it between the robot gauges
  ASSERT_EQ(c.post("/api/v1/robots/robot2/pause", "").status, 200);
  r2.stop();
  ASSERT_TRUE(wait_until([&] {
    return series_value(c.get("/metrics").body, "fleetd_robots{status=\"paused\"}") == 1.0;
  })) << c.get("/metrics").body;

  // after a restart the mission gauges are counted from the store
  r1.stop();
  d.stop();
  d.start();
  auto again = d.client();
  EXPECT_EQ(series_value(again.get("/metrics").body, "fleetd_missions{status=\"completed\"}"), 1.0)
      << again.get("/metrics").body;
}

TEST(Http, EveryAnswerCarriesARequestIdAndA426SaysWhatToUpgradeTo) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  std::set<std::string> ids;
  for (const auto* target : {"/healthz", "/api/v1/robots", "/api/v1/missions/nope", "/api/v1/plans/x"}) {
    auto r = c.get(target);
    auto id = r.header("x-request-id");
    EXPECT_FALSE(id.empty()) << target << " " << r.status;
    ids.insert(id);
  }
  EXPECT_EQ(ids.size(), 4u);  // one per request
  auto posted = c.post("/api/v1/missions", R"({"type":"goto","robot":"robot1","place":"corridor401"})");
  EXPECT_EQ(posted.status, 201);
  EXPECT_FALSE(posted.header("x-request-id").empty());

  auto r = c.get("/ws/events");
  EXPECT_EQ(r.status, 426);
  EXPECT_EQ(r.header("upgrade"), "websocket");
  EXPECT_EQ(body(r)["error"]["code"], "upgrade_required") << r.body;
}

TEST(Config, UsageErrorsExitTwoAndHelpZero) {
  auto none = [](const char*) -> const char* { return nullptr; };
  const char* unknown[] = {"fleetd", "--no-such-flag"};
  testing::internal::CaptureStderr();
  testing::internal::CaptureStdout();
  auto cl = server::parse_command_line(2, const_cast<char**>(unknown), none);
  const char* missing[] = {"fleetd", "--port"};
  auto cl2 = server::parse_command_line(2, const_cast<char**>(missing), none);
  const char* help[] = {"fleetd", "--help"};
  auto cl3 = server::parse_command_line(2, const_cast<char**>(help), none);
  (void)testing::internal::GetCapturedStdout();
  (void)testing::internal::GetCapturedStderr();
  EXPECT_EQ(cl.exit_code, 2);
  EXPECT_EQ(cl2.exit_code, 2);
  EXPECT_EQ(cl3.exit_code, 0);
}

}  // namespace
}  // namespace fleetd::test
