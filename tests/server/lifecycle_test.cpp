// Integration tests of the parts of a robot's life that go wrong: lost heartbeats, a blocked path that makes
// fleetd re-plan, a cancelled mission, and the fleetd binary's clean stop on SIGTERM.
#include "server/harness.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <iostream>
#include <mutex>
#include <set>
#include <csignal>
#include <cstdio>
#include <optional>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

extern char** environ;

namespace fleetd::test {
namespace {

const std::string kIntersection = source_path("config/worlds/intersection.json");

std::string status_of(api::HttpClient& c, const std::string& id) {
  auto r = c.get("/api/v1/missions/" + id);
  return r.status == 200 ? body(r)["status"].get<std::string>() : "http " + std::to_string(r.status);
}

/// robot1, driven by hand over `r1`, says hello; mission m (robot1 to corridor401) is submitted. Returns
/// robot1's first action (none if any step failed).
std::optional<json> robot1_to_401(const TestDaemon& d, api::HttpClient& c, std::unique_ptr<api::WsClient>& r1) {
  r1 = d.ws("/ws/robots/robot1");
  r1->send(R"({"type":"hello","robot":"robot1","protocol":1})");
  if (!next_of(*r1, "welcome")) return std::nullopt;
  if (c.post("/api/v1/missions", R"({"id":"m","type":"goto","robot":"robot1","place":"corridor401"})").status != 201)
    return std::nullopt;
  return next_of(*r1, "action");
}

/// Reports each action robot1 gets as started and completed (beginning with `next`, if given) until mission m
/// is completed, at most 200 rounds. True when one of those moves went over from-to, either way.
bool drive_robot1(api::HttpClient& c, api::WsClient& r1, const std::string& from, const std::string& to,
                  std::optional<json> next = std::nullopt) {
  bool used = false;
  for (int i = 0; i < 200 && status_of(c, "m") != "completed"; ++i) {
    if (!next) next = next_of(r1, "action", 200ms);
    if (!next) continue;
    auto f = (*next)["args"].value("from", ""), t = (*next)["args"].value("to", "");
    used = used || (f == from && t == to) || (f == to && t == from);
    r1.send(json{{"type", "action_started"}, {"action_id", (*next)["id"]}}.dump());
    r1.send(json{{"type", "action_completed"}, {"action_id", (*next)["id"]}}.dump());
    next.reset();
  }
  return used;
}

TEST(Lifecycle, SilentRobotIsLostAndComesBackWithAHeartbeat) {
  TempDir dir;
  auto cfg = test_config(dir.file("f.db"), kIntersection);
  cfg.heartbeat_timeout_ms = 200;
  TestDaemon d(cfg);
  auto events = d.ws("/ws/events?kinds=robot_status,robot_connection");
  ASSERT_TRUE(next_of(*events, "snapshot"));
  auto c = d.client();
  auto r1 = d.ws("/ws/robots/robot1");
  r1->send(R"({"type":"hello","robot":"robot1","protocol":1})");
  ASSERT_TRUE(next_of(*r1, "welcome"));
  auto connected = next_of(*events, "event");
  ASSERT_TRUE(connected);
  EXPECT_EQ((*connected)["kind"], "robot_connection");
  auto lost = next_of(*events, "event", 3s);
  ASSERT_TRUE(lost);
  EXPECT_EQ((*lost)["kind"], "robot_status");
  EXPECT_EQ((*lost)["data"]["status"], "lost");
  EXPECT_EQ(body(c.get("/api/v1/robots/robot1"))["status"], "lost");
  r1->send(R"({"type":"heartbeat","place":"corridor504","position":{"x":1.5,"y":2.5}})");
  auto back = next_of(*events, "event", 3s);
  ASSERT_TRUE(back);
  EXPECT_EQ((*back)["data"]["status"], "idle");
  auto robot = body(c.get("/api/v1/robots/robot1"));
  EXPECT_EQ(robot["position"]["x"], 1.5);
  EXPECT_EQ(robot["connected"], true);
}

TEST(Lifecycle, BlockedPathIsMarkedAndTheMissionIsReplannedAroundIt) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto events = d.ws("/ws/events?kinds=replan,world_changed");
  ASSERT_TRUE(next_of(*events, "snapshot"));
  auto c = d.client();
  std::unique_ptr<api::WsClient> r1;
  auto a = robot1_to_401(d, c, r1);
  ASSERT_TRUE(a);
  ASSERT_EQ((*a)["action"], "goto_place");
  auto from = (*a)["args"]["from"].get<std::string>(), to = (*a)["args"]["to"].get<std::string>();
  auto first_plan = body(c.get("/api/v1/plans/current"))["id"].get<int>();
  r1->send(json{{"type", "action_started"}, {"action_id", (*a)["id"]}}.dump());
  r1->send(json{{"type", "action_failed"},
                {"action_id", (*a)["id"]},
                {"reason", "blocked"},
                {"connection", {{"from", from}, {"to", to}}}}
               .dump());
  auto changed = next_of(*events, "event");
  ASSERT_TRUE(changed);
  EXPECT_EQ((*changed)["kind"], "world_changed");
  auto replan = next_of(*events, "event");
  ASSERT_TRUE(replan);
  EXPECT_EQ((*replan)["kind"], "replan");
  EXPECT_EQ(body(c.get("/api/v1/world/connections/" + from + "/" + to))["blocked"], true);
  // a new plan that avoids the blocked connection, and the robot completes it
  EXPECT_FALSE(drive_robot1(c, *r1, from, to));
  EXPECT_EQ(status_of(c, "m"), "completed");
  EXPECT_GT(body(c.get("/api/v1/plans/current"))["id"].get<int>(), first_plan);
  EXPECT_EQ(body(c.get("/api/v1/plans"))["total"], 2);
}

// A block with an expiry lifts by itself, in the world, the store and the event stream: reported by a robot
// (`expires_in_s` on a blocked failure) or set by an operator (`{"expires_in_s": N}` on /block).
TEST(Lifecycle, TimedBlocksLiftByThemselves) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto events = d.ws("/ws/events?kinds=world_changed");
  ASSERT_TRUE(next_of(*events, "snapshot"));
  auto c = d.client();
  std::unique_ptr<api::WsClient> r1;
  auto a = robot1_to_401(d, c, r1);
  ASSERT_TRUE(a);
  auto from = (*a)["args"]["from"].get<std::string>(), to = (*a)["args"]["to"].get<std::string>();
  const auto conn = "/api/v1/world/connections/" + from + "/" + to;
  r1->send(json{{"type", "action_started"}, {"action_id", (*a)["id"]}}.dump());
  r1->send(json{
      {"type", "action_failed"},
      {"action_id", (*a)["id"]},
      {"reason", "blocked"},
      {"connection", {{"from", from}, {"to", to}}},
      {"expires_in_s",
       0.4}}.dump());
  auto blocked = next_of(*events, "event");
  ASSERT_TRUE(blocked);
  EXPECT_EQ((*blocked)["data"]["expires_in_s"], 0.4);
  EXPECT_EQ(body(c.get(conn))["blocked"], true);
  // the robot carries on around it; the block lifts on its own meanwhile
  (void)drive_robot1(c, *r1, from, to);
  EXPECT_EQ(status_of(c, "m"), "completed");
  EXPECT_TRUE(wait_until([&] { return !body(c.get(conn)).value("blocked", false); }));
  auto lifted = next_of(*events, "event");
  ASSERT_TRUE(lifted);
  EXPECT_NE((*lifted)["data"]["reason"].get<std::string>().find("expired"), std::string::npos) << lifted->dump();

  // an operator's timed block, and the bodies it refuses
  const std::string place = "/api/v1/world/places/corridor401";
  EXPECT_EQ(c.post(place + "/block", R"({"expires_in_s":-1})").status, 400);
  EXPECT_EQ(c.post(place + "/block", R"({"expires":3})").status, 400);
  EXPECT_EQ(c.post(place + "/block", R"({"expires_in_s":"soon"})").status, 400);
  EXPECT_EQ(body(c.get(place)).value("blocked", false), false) << "a refused block changes nothing";
  ASSERT_EQ(c.post(place + "/block", R"({"expires_in_s":0.3})").status, 200);
  EXPECT_EQ(body(c.get(place)).value("blocked", false), true);
  EXPECT_TRUE(wait_until([&] { return body(c.get(place)).value("blocked", false) == false; }));
  // a block without an expiry replaces a timed one: it stays, also across a restart
  ASSERT_EQ(c.post(place + "/block", R"({"expires_in_s":0.2})").status, 200);
  ASSERT_EQ(c.post(place + "/block").status, 200);
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(body(c.get(place)).value("blocked", false), true);
  d.stop();
  d.start();
  auto c2 = d.client();
  EXPECT_EQ(body(c2.get(place)).value("blocked", false), true);
}

// An operator's block while a plan runs goes to the re-planning policy, not a drain of the whole fleet: the
// robot whose remaining route uses it is re-planned around it (scope group), a block nobody's route uses
// re-plans nobody, and the robot finishes without ever crossing the blocked connection.
TEST(Lifecycle, AnOperatorsBlockReplansOnlyTheRobotsWhoseRoutesUseIt) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto events = d.ws("/ws/events?kinds=replan");
  ASSERT_TRUE(next_of(*events, "snapshot"));
  auto c = d.client();
  ScriptedRobot r2(d, "robot2", 5ms);  // steps aside when told to
  std::unique_ptr<api::WsClient> r1;
  auto a = robot1_to_401(d, c, r1);
  ASSERT_TRUE(a);
  // a move robot1 still has to make, after the one it was just given, and robot1's group
  auto plan = body(c.get("/api/v1/plans/current"));
  std::string from, to;
  int moves = 0;
  for (const auto& act : plan_actions(plan, "robot1"))
    if (act["type"] == "goto_place" && ++moves == 2) {
      from = act["from"].get<std::string>();
      to = act["place"].get<std::string>();
    }
  ASSERT_FALSE(from.empty()) << "robot1's route is too short for this test: " << plan.dump();
  json group;
  for (const auto& g : plan["groups"])
    if (std::find(g.begin(), g.end(), json("robot1")) != g.end()) group = g;
  // nobody's route uses corridor3003: nobody is re-planned, and the plan goes on
  ASSERT_EQ(c.post("/api/v1/world/places/corridor3003/block").status, 200);
  auto none = next_of(*events, "event");
  ASSERT_TRUE(none);
  EXPECT_EQ((*none)["data"]["scope"], "group") << none->dump();
  EXPECT_TRUE((*none)["data"]["replanned_robots"].empty()) << none->dump();
  EXPECT_EQ((*none)["data"]["mode"], "policy") << "not a drain: " << none->dump();
  // robot1's route uses from-to: robot1 is re-planned around it
  ASSERT_EQ(c.post("/api/v1/world/connections/" + from + "/" + to + "/block").status, 200);
  auto around = next_of(*events, "event");
  ASSERT_TRUE(around);
  EXPECT_EQ((*around)["data"]["scope"], "group") << around->dump();
  EXPECT_EQ((*around)["data"]["replanned_robots"], group) << around->dump();
  EXPECT_EQ((*around)["data"]["mode"], "policy") << "not a drain: " << around->dump();
  EXPECT_EQ((*around)["data"]["valid"], true) << around->dump();
  EXPECT_FALSE(drive_robot1(c, *r1, from, to, a));
  EXPECT_EQ(status_of(c, "m"), "completed");
}

TEST(Lifecycle, CancellingAnExecutingMissionCancelsItsActions) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  std::unique_ptr<api::WsClient> r1;
  auto a = robot1_to_401(d, c, r1);
  ASSERT_TRUE(a);
  auto cancelled = c.post("/api/v1/missions/m/cancel");
  ASSERT_EQ(cancelled.status, 200) << cancelled.body;
  EXPECT_EQ(body(cancelled)["status"], "cancelled");
  auto told = next_of(*r1, "cancel");
  ASSERT_TRUE(told);
  EXPECT_EQ((*told)["action_id"], (*a)["id"]);
  EXPECT_TRUE(wait_until([&] { return body(c.get("/healthz"))["plan_open"] == false; }));
  EXPECT_EQ(status_of(c, "m"), "cancelled");
  auto page = body(c.get("/api/v1/missions?status=cancelled&type=goto"));
  EXPECT_EQ(page["total"], 1);
  EXPECT_EQ(body(c.get("/api/v1/missions?status=queued"))["total"], 0);
}

// Continuous operation (arrivals: incremental): b is planned into the plan in execution; a, which robot1 is
// doing, is not touched (no drain, nothing cancelled).
TEST(Lifecycle, MissionsSubmittedDuringExecutionArePlannedWithoutWaitingForThePlanToEnd) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto events = d.ws("/ws/events?kinds=mission_status,replan,action_cancelled");
  ASSERT_TRUE(next_of(*events, "snapshot"));
  ScriptedRobot r1(d, "robot1", 60ms), r2(d, "robot2", 60ms);
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed(); }));
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"a","type":"goto","robot":"robot1","place":"corridor401"})").status,
            201);
  ASSERT_TRUE(wait_until([&] { return status_of(c, "a") == "executing"; }));
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"b","type":"goto","robot":"robot2","place":"corridor501"})").status,
            201);
  std::vector<std::string> order;  // "a:completed", "b:planned", "replan", ...
  // event by event until both have completed; a stream silent for a minute ends the wait (and fails below)
  while (!(std::count(order.begin(), order.end(), "a:completed") &&
           std::count(order.begin(), order.end(), "b:completed"))) {
    auto m = events->receive(60s);
    if (!m) break;
    auto j = json::parse(*m);
    if (j["kind"] == "replan") order.push_back("replan:" + j["data"].value("mode", std::string("?")));
    if (j["kind"] == "action_cancelled") order.push_back("cancelled");
    if (j["kind"] == "mission_status")
      order.push_back(j["data"]["mission"].get<std::string>() + ":" + j["data"]["status"].get<std::string>());
  }
  auto at = [&](const std::string& e) { return std::find(order.begin(), order.end(), e) - order.begin(); };
  ASSERT_LT(at("a:completed"), static_cast<long>(order.size()));
  ASSERT_LT(at("b:completed"), static_cast<long>(order.size()));
  EXPECT_LT(at("replan:incremental"), static_cast<long>(order.size()));
  EXPECT_EQ(at("replan:drain"), static_cast<long>(order.size())) << "no drain";
  EXPECT_EQ(at("cancelled"), static_cast<long>(order.size())) << "nothing robots were given is cancelled";
  EXPECT_LT(at("b:planned"), at("a:completed")) << "b was planned while a was still under way";
  EXPECT_EQ(body(c.get("/api/v1/robots/robot1"))["place"], "corridor401");
  EXPECT_EQ(body(c.get("/api/v1/robots/robot2"))["place"], "corridor501");
}

/// The fleetd binary on an ephemeral port, its JSON log read from a pipe until it names the port.
struct Binary {
  pid_t pid = 0;
  int port = 0;
  FILE* log = nullptr;

  Binary(const std::string& db, std::vector<std::string> env) {
    const std::string bin = std::string(FLEETD_BINARY_DIR) + "/server/fleetd";
    int err[2];
    if (pipe(err) != 0) return;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, err[1], 2);
    posix_spawn_file_actions_addclose(&fa, err[0]);
    env.push_back("FLEETD_DB_PATH=" + db);
    env.push_back("FLEETD_PORT=0");
    env.push_back("FLEETD_LOG_FORMAT=json");
    env.push_back("FLEETD_INSECURE_NO_AUTH=1");
    std::vector<char*> envp;
    for (auto& e : env) envp.push_back(e.data());
    envp.push_back(nullptr);
    std::vector<std::string> args_s = {bin, "--listen", "127.0.0.1"};
    std::vector<char*> argv;
    for (auto& a : args_s) argv.push_back(a.data());
    argv.push_back(nullptr);
    int rc = posix_spawn(&pid, bin.c_str(), &fa, nullptr, argv.data(), envp.data());
    posix_spawn_file_actions_destroy(&fa);
    close(err[1]);
    log = fdopen(err[0], "r");
    if (rc != 0) {
      pid = 0;
      return;
    }
    char line[4096];
    for (int i = 0; i < 20 && port == 0 && fgets(line, sizeof line, log); ++i) {
      auto j = json::parse(line, nullptr, false);
      if (j.is_discarded()) {
        ADD_FAILURE() << "a log line that is not JSON: " << line;
        continue;
      }
      auto msg = j.value("msg", "");
      if (auto p = msg.find("listening on 127.0.0.1:"); p != std::string::npos) port = std::stoi(msg.substr(p + 23));
    }
  }
  /// Sends `sig` and waits up to 5 s; returns the wait status, or -1 if it had to be killed.
  int stop(int sig) {
    kill(pid, sig);
    int status = 0;
    for (int i = 0; i < 500; ++i) {
      if (waitpid(pid, &status, WNOHANG) == pid) return status;
      std::this_thread::sleep_for(10ms);
    }
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
    return -1;
  }
  ~Binary() {
    if (log) fclose(log);
  }
};

bool have_binary() { return access((std::string(FLEETD_BINARY_DIR) + "/server/fleetd").c_str(), X_OK) == 0; }

TEST(Lifecycle, BinaryStopsCleanlyOnSigterm) {
  ASSERT_TRUE(have_binary()) << "the fleetd binary is not built";
  TempDir dir;
  Binary b(dir.file("bin.db"), {"FLEETD_WORLD_FILE=" + kIntersection});
  ASSERT_GT(b.port, 0);
  auto port = static_cast<std::uint16_t>(b.port);
  {
    api::HttpClient c("127.0.0.1", port);
    EXPECT_EQ(c.get("/healthz").status, 200);
  }
  auto ws = std::make_unique<api::WsClient>("127.0.0.1", port, "/ws/events");
  ASSERT_TRUE(next_of(*ws, "snapshot"));
  int status = b.stop(SIGTERM);
  ASSERT_NE(status, -1) << "fleetd did not stop within 5 s";
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_TRUE(wait_until([&] { return ws->closed(); }, 2s));
  EXPECT_EQ(ws->close_code(), 1001) << "operators get a going-away close frame";
}

// DESIGN.md invariant 2: a mission answered with 201 survives kill -9.
TEST(Lifecycle, MissionsAnsweredWith201SurviveKill9) {
  ASSERT_TRUE(have_binary()) << "the fleetd binary is not built";
  TempDir dir;
  std::vector<std::string> ids;
  {
    Binary b(dir.file("bin.db"), {"FLEETD_WORLD_FILE=" + kIntersection});
    ASSERT_GT(b.port, 0);
    api::HttpClient c("127.0.0.1", static_cast<std::uint16_t>(b.port));
    ASSERT_EQ(c.post("/api/v1/fleet/pause").status, 200);  // keep them queued: nothing else writes
    for (int i = 0; i < 20; ++i) {
      auto r = c.post("/api/v1/missions", R"({"type":"goto","robot":"robot1","place":"corridor503"})");
      ASSERT_EQ(r.status, 201);
      ids.push_back(body(r)["missions"][0]["id"]);
    }
    EXPECT_NE(b.stop(SIGKILL), -1);
  }
  TestDaemon d(test_config(dir.file("bin.db"), kIntersection));
  auto c = d.client();
  for (const auto& id : ids) EXPECT_EQ(c.get("/api/v1/missions/" + id).status, 200) << id;
  EXPECT_EQ(body(c.get("/api/v1/missions"))["total"], 20);
}

TEST(Lifecycle, Kill9DuringASubmissionBurstKeepsExactlyTheAcknowledgedMissions) {
  // issue 12, item 8: a bounded burst from 4 clients, kill -9 in the middle of it, restart; every 201 is
  // stored, nothing is stored twice, and what is stored beyond the 201s is only what was in flight
  ASSERT_TRUE(have_binary()) << "the fleetd binary is not built";
  TempDir dir;
  std::mutex mu;
  std::set<std::string> sent, acked;
  {
    Binary b(dir.file("burst.db"), {"FLEETD_WORLD_FILE=" + kIntersection});
    ASSERT_GT(b.port, 0);
    {
      api::HttpClient c("127.0.0.1", static_cast<std::uint16_t>(b.port));
      ASSERT_EQ(c.post("/api/v1/fleet/pause").status, 200);  // nothing but the submissions writes
    }
    std::atomic<bool> killed{false};
    std::vector<std::thread> clients;
    for (int t = 0; t < 4; ++t)
      clients.emplace_back([&, t] {
        try {
          api::HttpClient c("127.0.0.1", static_cast<std::uint16_t>(b.port), 10s);
          for (int i = 0; i < 300 && !killed; ++i) {
            const auto id = "k" + std::to_string(t) + "-" + std::to_string(i);
            {
              std::lock_guard lk(mu);
              sent.insert(id);
            }
            auto r = c.post("/api/v1/missions",
                            R"({"id":")" + id + R"(","type":"goto","robot":"robot1","place":"corridor503"})");
            if (r.status != 201) return;
            std::lock_guard lk(mu);
            acked.insert(id);
          }
        } catch (const std::exception&) {
          // the connection died with the process
        }
      });
    ASSERT_TRUE(wait_until(
        [&] {
          std::lock_guard lk(mu);
          return acked.size() >= 200;
        },
        60s));
    EXPECT_NE(b.stop(SIGKILL), -1);
    killed = true;
    for (auto& th : clients) th.join();
  }
  TestDaemon d(test_config(dir.file("burst.db"), kIntersection));
  auto c = d.client();
  std::set<std::string> stored;
  std::size_t rows = 0;
  for (int offset = 0;; offset += 1000) {
    auto page = body(c.get("/api/v1/missions?limit=1000&offset=" + std::to_string(offset)));
    for (const auto& m : page["missions"]) {
      stored.insert(m["id"].get<std::string>());
      ++rows;
    }
    if (page["missions"].size() < 1000) break;
  }
  EXPECT_EQ(rows, stored.size()) << "a mission stored twice";
  for (const auto& id : acked) EXPECT_TRUE(stored.count(id)) << "acknowledged but lost: " << id;
  std::size_t extra = 0;
  for (const auto& id : stored) {
    EXPECT_TRUE(sent.count(id)) << "stored but never sent: " << id;
    extra += acked.count(id) == 0;
  }
  EXPECT_LE(extra, 4u) << "only the requests in flight at the kill may be stored without their 201";
  std::cout << "kill -9 burst: " << acked.size() << " acknowledged, " << stored.size() << " stored, " << extra
            << " stored without their 201 (in flight)\n";
}

// Issue 11, item 4: once robots have connected, a mission that names no robot is not given to a robot that
// has never connected (here robot2, the nearer one to corridor401): the one plan gives it to robot1, and no
// re-plan for a lost robot2 is needed.
TEST(Lifecycle, AMissionIsNotGivenToARobotThatNeverConnected) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  ScriptedRobot r1(d, "robot1", 5ms);
  ASSERT_TRUE(wait_until([&] { return r1.welcomed(); }));
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"g","type":"goto","place":"corridor401"})").status, 201);
  ASSERT_TRUE(wait_until([&] { return status_of(c, "g") == "completed" || status_of(c, "g") == "failed"; }));
  EXPECT_EQ(status_of(c, "g"), "completed");
  EXPECT_EQ(body(c.get("/api/v1/robots/robot1"))["place"], "corridor401") << "robot1, the connected one, went";
  EXPECT_EQ(body(c.get("/api/v1/plans"))["total"], 1) << "one plan, no re-plan: " << c.get("/api/v1/plans").body;
}

}  // namespace
}  // namespace fleetd::test
