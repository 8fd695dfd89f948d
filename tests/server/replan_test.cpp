// Integration tests of re-planning on failure (issue 5): a real fleetd on 127.0.0.1:0, the paper's Case 2
// instance 1 (three robots, three deliveries on the 6x6 map), and scripted robots that report a blocked
// connection, a breakdown, or go silent. Every wait is bounded; no wall-clock time is asserted.
#include "server/harness.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>

namespace fleetd::test {
namespace {

const std::string kWorld = source_path("config/worlds/paper-6x6.json");
const std::string kMissions = source_path("config/missions/case2-1.json");
const std::vector<std::string> kRobots = {"robot1", "robot2", "robot3"};

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// Every event of the operator stream, collected on a thread.
class EventLog {
 public:
  explicit EventLog(const TestDaemon& d) : ws_(d.ws("/ws/events")) {
    ok_ = next_of(*ws_, "snapshot").has_value();
    thread_ = std::thread([this] {
      while (!stop_) {
        auto m = ws_->receive(20ms);
        if (!m) {
          if (ws_->closed()) return;
          continue;
        }
        auto j = json::parse(*m);
        std::lock_guard lk(mu_);
        events_.push_back(std::move(j));
      }
    });
  }
  ~EventLog() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    ws_->close();
  }
  [[nodiscard]] bool ok() const { return ok_; }
  [[nodiscard]] std::vector<json> of(const std::string& kind) const {
    std::lock_guard lk(mu_);
    std::vector<json> out;
    for (const auto& e : events_)
      if (e.value("kind", "") == kind) out.push_back(e);
    return out;
  }

 private:
  std::unique_ptr<api::WsClient> ws_;
  std::thread thread_;
  mutable std::mutex mu_;
  std::vector<json> events_;
  std::atomic<bool> stop_{false};
  bool ok_ = false;
};

/// What a robot does with an action it is given.
enum class Do { complete, fail_blocked, fail_breakdown, go_silent };

/// A scripted robot that heartbeats, completes its actions after `delay`, and may fail one of them as its
/// script says. It records every action id it is given, every cancel, and every connection it is sent over.
class Robot {
 public:
  using Script = std::function<Do(const json& action, int index)>;  // index: the how-manieth action (0-based)
  Robot(const TestDaemon& d, std::string name, Script script, std::chrono::milliseconds delay = 10ms)
      : name_(std::move(name)), script_(std::move(script)), delay_(delay) {
    ws_ = d.ws("/ws/robots/" + name_);
    ws_->send(json{{"type", "hello"}, {"robot", name_}, {"protocol", 1}}.dump());
    thread_ = std::thread([this] { run(); });
  }
  ~Robot() { stop(); }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    if (ws_) ws_->close();
  }
  [[nodiscard]] bool welcomed() const { return welcomed_; }
  [[nodiscard]] bool failed() const { return failed_; }
  [[nodiscard]] std::vector<std::string> ids() const {
    std::lock_guard lk(mu_);
    return ids_;
  }
  [[nodiscard]] std::vector<std::string> cancels() const {
    std::lock_guard lk(mu_);
    return cancels_;
  }
  /// Moves given after the failure (from-to pairs).
  [[nodiscard]] std::vector<std::pair<std::string, std::string>> moves_after_failure() const {
    std::lock_guard lk(mu_);
    return moves_after_;
  }
  [[nodiscard]] std::pair<std::string, std::string> blocked() const {
    std::lock_guard lk(mu_);
    return blocked_;
  }

 private:
  void run() {
    auto last_beat = std::chrono::steady_clock::now();
    int index = 0;
    while (!stop_) {
      if (!silent_ && std::chrono::steady_clock::now() - last_beat > 40ms) {
        ws_->send(json{{"type", "heartbeat"}}.dump());
        last_beat = std::chrono::steady_clock::now();
      }
      auto m = ws_->receive(20ms);
      if (!m) {
        if (ws_->closed()) return;
        continue;
      }
      if (silent_) continue;
      auto j = json::parse(*m);
      auto type = j.value("type", "");
      if (type == "welcome") welcomed_ = true;
      if (type == "cancel") {
        std::lock_guard lk(mu_);
        cancels_.push_back(j.value("action_id", ""));
      }
      if (type != "action") continue;
      auto id = j["id"].get<std::string>();
      const auto from = j["args"].value("from", ""), to = j["args"].value("to", "");
      {
        std::lock_guard lk(mu_);
        ids_.push_back(id);
        if (failed_ && j.value("action", "") == "goto_place") moves_after_.emplace_back(from, to);
      }
      auto what = failed_ ? Do::complete : script_(j, index);
      ++index;
      ws_->send(json{{"type", "action_started"}, {"action_id", id}}.dump());
      if (what == Do::go_silent) {
        failed_ = true;
        silent_ = true;
        continue;
      }
      if (what == Do::fail_blocked) {
        {
          std::lock_guard lk(mu_);
          blocked_ = {from, to};
        }
        failed_ = true;
        ws_->send(json{{"type", "action_failed"},
                       {"action_id", id},
                       {"reason", "blocked"},
                       {"connection", {{"from", from}, {"to", to}}}}
                      .dump());
        continue;
      }
      if (what == Do::fail_breakdown) {
        failed_ = true;
        ws_->send(json{{"type", "action_failed"}, {"action_id", id}, {"reason", "breakdown"}}.dump());
        silent_ = true;  // a broken robot does nothing more
        continue;
      }
      std::this_thread::sleep_for(delay_);
      ws_->send(json{{"type", "action_completed"}, {"action_id", id}}.dump());
    }
  }
  std::string name_;
  Script script_;
  std::chrono::milliseconds delay_;
  std::unique_ptr<api::WsClient> ws_;
  std::thread thread_;
  std::atomic<bool> stop_{false}, welcomed_{false}, failed_{false}, silent_{false};
  mutable std::mutex mu_;
  std::vector<std::string> ids_, cancels_;
  std::vector<std::pair<std::string, std::string>> moves_after_;
  std::pair<std::string, std::string> blocked_;
};

/// Fails the robot's `n`-th move (0-based) as `what`; completes everything else.
Robot::Script at_move(int n, Do what) {
  auto moves = std::make_shared<int>(0);
  return [moves, n, what](const json& a, int) {
    if (a.value("action", "") != "goto_place") return Do::complete;
    return (*moves)++ == n ? what : Do::complete;
  };
}
Robot::Script always_complete() {
  return [](const json&, int) { return Do::complete; };
}

std::map<std::string, std::string> statuses(api::HttpClient& c) {
  std::map<std::string, std::string> out;
  auto page = body(c.get("/api/v1/missions?limit=100"));
  for (const auto& m : page["missions"]) out[m["id"].get<std::string>()] = m["status"].get<std::string>();
  return out;
}

bool all_terminal(api::HttpClient& c) {
  auto s = statuses(c);
  if (s.size() != 3) return false;
  return std::all_of(s.begin(), s.end(), [](auto& p) {
    return p.second == "completed" || p.second == "failed" || p.second == "cancelled";
  });
}

/// The group of the first plan that holds `robot`.
std::set<std::string> group_of(api::HttpClient& c, std::int64_t plan, const std::string& robot) {
  auto p = body(c.get("/api/v1/plans/" + std::to_string(plan)));
  for (const auto& g : p["groups"]) {
    std::set<std::string> names;
    for (const auto& r : g) names.insert(r.get<std::string>());
    if (names.count(robot)) return names;
  }
  return {};
}

void show(const json& replan) {
  if (std::getenv("FLEETD_TEST_LOG")) std::printf("replan event: %s\n", replan.dump().c_str());
}

std::set<std::string> as_set(const json& arr) {
  std::set<std::string> out;
  for (const auto& x : arr) out.insert(x.get<std::string>());
  return out;
}

/// Every action id a robot was given is given once: a re-plan does not send kept actions again.
void expect_no_duplicates(const Robot& r, const std::string& name) {
  auto ids = r.ids();
  std::set<std::string> unique(ids.begin(), ids.end());
  EXPECT_EQ(unique.size(), ids.size()) << name << " was sent an action twice";
}

struct Fixture {
  TempDir dir;
  std::unique_ptr<TestDaemon> d;
  explicit Fixture(std::int64_t heartbeat_ms = 60'000) {
    auto cfg = test_config(dir.file("f.db"), kWorld);
    cfg.heartbeat_timeout_ms = heartbeat_ms;
    d = std::make_unique<TestDaemon>(cfg);
  }
};

TEST(Replan, BlockedConnectionReplansOnlyTheReportersGroupAndTheMissionsCompleteByADetour) {
  Fixture f;
  auto& d = *f.d;
  EventLog events(d);
  ASSERT_TRUE(events.ok());
  Robot r1(d, "robot1", at_move(2, Do::fail_blocked)), r2(d, "robot2", always_complete()),
      r3(d, "robot3", always_complete());
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed() && r3.welcomed(); }));
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", read_file(kMissions)).status, 201);
  ASSERT_TRUE(wait_until([&] { return !events.of("replan").empty(); }, 20s)) << "no replan event";
  ASSERT_TRUE(wait_until([&] { return all_terminal(c); }, 30s));
  for (const auto& [id, st] : statuses(c)) EXPECT_EQ(st, "completed") << id;

  auto replans = events.of("replan");
  ASSERT_EQ(replans.size(), 1u);
  const auto& e = replans[0]["data"];
  show(e);
  EXPECT_EQ(e["status"], "replanned");
  EXPECT_EQ(e["trouble"], "blocked");
  EXPECT_EQ(e["scope"], "group");
  EXPECT_EQ(as_set(e["troubled_robots"]), std::set<std::string>{"robot1"});
  auto first_plan = e["previous_plan"].get<std::int64_t>();
  auto group = group_of(c, first_plan, "robot1");
  ASSERT_FALSE(group.empty());
  EXPECT_EQ(as_set(e["replanned_robots"]), group);
  EXPECT_LT(group.size(), kRobots.size()) << "robot1's group is the whole fleet: the test proves nothing";
  // the block is in the world, and robot1 never goes through it again
  auto [from, to] = r1.blocked();
  ASSERT_FALSE(from.empty());
  EXPECT_EQ(body(c.get("/api/v1/world/connections/" + from + "/" + to))["blocked"], true);
  for (const auto& [a, b] : r1.moves_after_failure())
    EXPECT_FALSE((a == from && b == to) || (a == to && b == from)) << "robot1 was sent through " << a << "-" << b;
  EXPECT_FALSE(r1.moves_after_failure().empty()) << "robot1 got no detour";
  // kept robots were neither cancelled nor sent an action twice
  for (const auto* r : {&r2, &r3}) EXPECT_TRUE(r->cancels().empty());
  expect_no_duplicates(r1, "robot1");
  expect_no_duplicates(r2, "robot2");
  expect_no_duplicates(r3, "robot3");
  EXPECT_TRUE(wait_until([&] { return d.daemon->fleet().quiescent(); }, 5s));
}

/// Waits for every mission to end; those the re-plan did not fail must be completed.
void expect_doable_missions_complete(api::HttpClient& c, const json& replan) {
  show(replan);
  ASSERT_TRUE(wait_until([&] { return all_terminal(c); }, 30s));
  auto failed = as_set(replan["failed_missions"]);
  for (const auto& [id, st] : statuses(c)) {
    if (failed.count(id)) {
      EXPECT_EQ(st, "failed") << id;
      auto m = body(c.get("/api/v1/missions/" + id));
      EXPECT_FALSE(m.value("reason", "").empty()) << id << " failed without a reason";
    } else {
      EXPECT_EQ(st, "completed") << id;
    }
  }
}

TEST(Replan, BreakdownReplansTheFleetAndEveryMissionTheOthersCanDoCompletes) {
  Fixture f;
  auto& d = *f.d;
  EventLog events(d);
  ASSERT_TRUE(events.ok());
  Robot r1(d, "robot1", always_complete()), r2(d, "robot2", at_move(1, Do::fail_breakdown)),
      r3(d, "robot3", always_complete());
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed() && r3.welcomed(); }));
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", read_file(kMissions)).status, 201);
  ASSERT_TRUE(wait_until([&] { return !events.of("replan").empty(); }, 20s)) << "no replan event";
  auto e = events.of("replan")[0]["data"];
  EXPECT_EQ(e["status"], "replanned");
  EXPECT_EQ(e["trouble"], "breakdown");
  EXPECT_EQ(e["scope"], "fleet");
  EXPECT_EQ(as_set(e["troubled_robots"]), std::set<std::string>{"robot2"});
  auto replanned = as_set(e["replanned_robots"]);
  EXPECT_FALSE(replanned.count("robot2"));
  EXPECT_EQ(replanned, (std::set<std::string>{"robot1", "robot3"}));
  expect_doable_missions_complete(c, e);
  EXPECT_EQ(body(c.get("/api/v1/robots/robot2"))["status"], "out_of_service");
  EXPECT_EQ(events.of("replan").size(), 1u);
  expect_no_duplicates(r1, "robot1");
  expect_no_duplicates(r3, "robot3");
}

TEST(Replan, ARobotBrokenDownWithItsLoadLeavesTheObjectWhereItStopped) {
  Fixture f;
  auto& d = *f.d;
  EventLog events(d);
  ASSERT_TRUE(events.ok());
  // the first robot to pick up its object breaks down on its next move, the object still on board
  std::string carrier;
  std::mutex carrier_mu;
  auto breaker = [&carrier, &carrier_mu](const std::string& name) -> Robot::Script {
    auto mine = std::make_shared<bool>(false);
    return [mine, name, &carrier, &carrier_mu](const json& a, int) {
      const auto act = a.value("action", "");
      std::lock_guard lk(carrier_mu);
      if (act == "pick_up" && carrier.empty()) {
        carrier = name;
        *mine = true;
        return Do::complete;
      }
      if (*mine && act == "goto_place") {
        *mine = false;
        return Do::fail_breakdown;
      }
      return Do::complete;
    };
  };
  Robot r1(d, "robot1", breaker("robot1")), r2(d, "robot2", breaker("robot2")), r3(d, "robot3", breaker("robot3"));
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed() && r3.welcomed(); }));
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", read_file(kMissions)).status, 201);
  ASSERT_TRUE(wait_until([&] { return !events.of("replan").empty(); }, 20s)) << "no replan event";
  auto e = events.of("replan")[0]["data"];
  std::string broken;
  {
    std::lock_guard lk(carrier_mu);
    broken = carrier;
  }
  EXPECT_EQ(e["scope"], "fleet");
  EXPECT_EQ(as_set(e["troubled_robots"]), std::set<std::string>{broken});
  std::string object, place;
  for (const auto& ch : e["changes"])
    if (ch["kind"] == "object_left") {
      object = ch.value("object", "");
      place = ch.value("place", "");
      EXPECT_EQ(ch.value("robot", ""), broken);
    }
  ASSERT_FALSE(object.empty()) << "no object_left change: " << e.dump();
  expect_doable_missions_complete(c, e);
  // recorded where it stopped; then fetched from there by another robot, or left there with its mission failed
  auto obj = body(c.get("/api/v1/world/objects/" + object));
  auto failed = as_set(e["failed_missions"]);
  const auto page = body(c.get("/api/v1/missions?limit=100"));
  for (const auto& m : page["missions"]) {
    if (m.value("object", "") != object) continue;
    if (failed.count(m["id"].get<std::string>())) {
      EXPECT_EQ(obj.value("place", ""), place);
    } else {
      EXPECT_EQ(obj.value("place", ""), m.value("target", "")) << "delivered by another robot";
    }
  }
  EXPECT_EQ(body(c.get("/api/v1/robots/" + broken))["status"], "out_of_service");
}

TEST(Replan, LostRobotIsABreakdownAfterTheHeartbeatTimeout) {
  Fixture f(300);
  auto& d = *f.d;
  EventLog events(d);
  ASSERT_TRUE(events.ok());
  Robot r1(d, "robot1", always_complete()), r2(d, "robot2", always_complete()),
      r3(d, "robot3", at_move(1, Do::go_silent));
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed() && r3.welcomed(); }));
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", read_file(kMissions)).status, 201);
  ASSERT_TRUE(wait_until([&] { return !events.of("replan").empty(); }, 20s)) << "no replan event";
  auto e = events.of("replan")[0]["data"];
  EXPECT_EQ(e["trouble"], "breakdown");
  EXPECT_EQ(e["scope"], "fleet");
  EXPECT_EQ(as_set(e["troubled_robots"]), std::set<std::string>{"robot3"});
  EXPECT_FALSE(as_set(e["replanned_robots"]).count("robot3"));
  bool lost_event = false;
  for (const auto& s : events.of("robot_status"))
    if (s["data"]["robot"] == "robot3" && s["data"]["status"] == "lost") lost_event = true;
  EXPECT_TRUE(lost_event);
  expect_doable_missions_complete(c, e);
  EXPECT_EQ(body(c.get("/api/v1/robots/robot3"))["status"], "lost");
  expect_no_duplicates(r1, "robot1");
  expect_no_duplicates(r2, "robot2");

  // it went silent having started a move: the place it was entering is blocked, held for it
  std::string held;
  for (const auto& ch : e["changes"])
    if (ch["kind"] == "block_place" && ch.value("robot", "") == "robot3") held = ch["place"];
  ASSERT_FALSE(held.empty()) << "no block for the place robot3 was entering: " << e["changes"].dump();
  EXPECT_EQ(body(c.get("/api/v1/world/places/" + held))["blocked"], true);
  // back, saying where it is: the place is open again
  const std::string here = body(c.get("/api/v1/robots/robot3"))["place"];
  ASSERT_FALSE(here.empty());
  r3.stop();
  auto back = d.ws("/ws/robots/robot3");
  back->send(json{{"type", "hello"}, {"robot", "robot3"}, {"protocol", 1}, {"place", here}}.dump());
  ASSERT_TRUE(wait_until([&] { return !body(c.get("/api/v1/world/places/" + held)).value("blocked", false); }, 20s))
      << held << " is still blocked after robot3's hello";
  EXPECT_TRUE(wait_until([&] {
    for (const auto& w : events.of("world_changed"))
      if (w["data"].value("reason", "").find("robot robot3, lost while entering it") != std::string::npos) return true;
    return false;
  })) << "the unblock is announced";
}

TEST(Replan, TwoFailuresAtOnceMakeOneReplan) {
  Fixture f;
  auto& d = *f.d;
  EventLog events(d);
  ASSERT_TRUE(events.ok());
  // robot1's first move is blocked and robot3 breaks down on its first move, at the same time: each waits
  // (bounded) until the other has its move too, then both report
  auto both = std::make_shared<std::atomic<int>>(0);
  auto together = [both](Robot::Script s) -> Robot::Script {
    return [both, s](const json& a, int i) {
      auto what = s(a, i);
      if (what != Do::complete) {
        ++*both;
        (void)wait_until([&] { return both->load() >= 2; }, 5s);
      }
      return what;
    };
  };
  Robot r1(d, "robot1", together(at_move(0, Do::fail_blocked))), r2(d, "robot2", always_complete()),
      r3(d, "robot3", together(at_move(0, Do::fail_breakdown)));
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed() && r3.welcomed(); }));
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", read_file(kMissions)).status, 201);
  ASSERT_TRUE(wait_until([&] { return !events.of("replan").empty(); }, 20s)) << "no replan event";
  ASSERT_TRUE(wait_until([&] { return r1.failed() && r3.failed(); }, 10s));
  ASSERT_TRUE(wait_until([&] { return all_terminal(c); }, 30s));
  auto replans = events.of("replan");
  ASSERT_EQ(replans.size(), 1u) << replans.back().dump();
  const auto& e = replans[0]["data"];
  EXPECT_EQ(e["trouble"], "breakdown");  // a breakdown among them makes it a fleet re-plan
  EXPECT_EQ(e["scope"], "fleet");
  EXPECT_EQ(as_set(e["troubled_robots"]), (std::set<std::string>{"robot1", "robot3"}));
  expect_doable_missions_complete(c, e);
}

TEST(Replan, OperatorRequestReplansTheFleetAndFleetctlFindsTheRoute) {
  Fixture f;
  auto& d = *f.d;
  EventLog events(d);
  ASSERT_TRUE(events.ok());
  auto c = d.client();
  // the route is in the OpenAPI document, as fleetctl's replan looks for it
  auto doc = body(c.get("/openapi.json"));
  ASSERT_TRUE(doc["paths"].contains("/api/v1/plans/replan"));
  EXPECT_TRUE(doc["paths"]["/api/v1/plans/replan"].contains("post"));
  // nothing in execution: nothing to re-plan
  auto idle = c.post("/api/v1/plans/replan");
  ASSERT_EQ(idle.status, 202) << idle.body;
  EXPECT_EQ(body(idle)["requested"], false);
  Robot r1(d, "robot1", always_complete(), 40ms), r2(d, "robot2", always_complete(), 40ms),
      r3(d, "robot3", always_complete(), 40ms);
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed() && r3.welcomed(); }));
  ASSERT_EQ(c.post("/api/v1/missions", read_file(kMissions)).status, 201);
  ASSERT_TRUE(wait_until([&] { return body(c.get("/healthz"))["plan_open"] == true; }, 10s));
  auto asked = c.post("/api/v1/plans/replan");
  ASSERT_EQ(asked.status, 202) << asked.body;
  if (body(asked)["requested"] == true) {
    ASSERT_TRUE(wait_until([&] { return !events.of("replan").empty(); }, 20s));
    auto e = events.of("replan")[0]["data"];
    EXPECT_EQ(e["trouble"], "requested");
    EXPECT_EQ(e["scope"], "fleet");
  }
  ASSERT_TRUE(wait_until([&] { return all_terminal(c); }, 30s));
  for (const auto& [id, st] : statuses(c)) EXPECT_EQ(st, "completed") << id;
  expect_no_duplicates(r1, "robot1");
  expect_no_duplicates(r2, "robot2");
  expect_no_duplicates(r3, "robot3");
}

}  // namespace
}  // namespace fleetd::test
