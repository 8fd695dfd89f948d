// Integration tests: a real fleetd (Daemon) on 127.0.0.1:0 with a temporary SQLite database, driven over
// real HTTP and WebSocket connections.
#include "server/harness.hpp"

#include <fleetd/api/router.hpp>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <gtest/gtest.h>

#include <poll.h>

#include <algorithm>
#include <functional>
#include <map>
#include <mutex>
#include <regex>
#include <set>
#include <thread>
#include <vector>

namespace fleetd::test {
namespace {

const std::string kPaper = source_path("config/worlds/paper-6x6.json");
const std::string kIntersection = source_path("config/worlds/intersection.json");

std::string mission_status(api::HttpClient& c, const std::string& id) {
  auto r = c.get("/api/v1/missions/" + id);
  return r.status == 200 ? body(r)["status"].get<std::string>() : "http " + std::to_string(r.status);
}

TEST(Daemon, ServesHealthAndImportsTheWorldOnFirstStart) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kPaper));
  auto c = d.client();
  auto h = c.get("/healthz");
  ASSERT_EQ(h.status, 200);
  EXPECT_EQ(body(h)["status"], "ok");
  EXPECT_EQ(body(h)["world"], "paper-6x6");
  auto w = c.get("/api/v1/world");
  ASSERT_EQ(w.status, 200);
  EXPECT_EQ(body(w)["places"].size(), 216u);
  EXPECT_EQ(body(w)["robots"].size(), 3u);
}

TEST(Daemon, MissionRoundTripThroughEveryStatusWithScriptedRobots) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto events = d.ws("/ws/events?kinds=mission_status,plan_created");
  auto snap = next_of(*events, "snapshot");
  ASSERT_TRUE(snap);
  EXPECT_EQ((*snap)["robots"].size(), 2u);

  ScriptedRobot r1(d, "robot1", 5ms), r2(d, "robot2", 5ms);
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed(); }));
  auto c = d.client();
  auto res = c.post("/api/v1/missions", R"({"id":"go1","type":"goto","robot":"robot1","place":"corridor401"})");
  ASSERT_EQ(res.status, 201) << res.body;
  EXPECT_EQ(body(res)["missions"][0]["status"], "queued");

  std::vector<std::string> seen;
  bool plan_created = false;
  auto deadline = std::chrono::steady_clock::now() + 20s;
  while (std::chrono::steady_clock::now() < deadline && (seen.empty() || seen.back() != "completed")) {
    auto m = events->receive(1s);
    if (!m) continue;
    auto j = json::parse(*m);
    if (j["kind"] == "plan_created") plan_created = true;
    if (j["kind"] == "mission_status" && j["data"]["mission"] == "go1") seen.push_back(j["data"]["status"]);
  }
  EXPECT_TRUE(plan_created);
  EXPECT_EQ(seen, (std::vector<std::string>{"queued", "planning", "planned", "executing", "completed"}));
  EXPECT_EQ(mission_status(c, "go1"), "completed");
  EXPECT_GT(r1.completed(), 0);
  // the store followed the robot: it is where the mission sent it
  EXPECT_EQ(body(c.get("/api/v1/robots/robot1"))["place"], "corridor401");
  auto plan = body(c.get("/api/v1/plans/current"));
  for (const auto& a : plan_actions(plan, "robot1")) EXPECT_EQ(a["state"], "completed") << a.dump();
  auto metrics = c.get("/metrics").body;
  EXPECT_NE(metrics.find("fleetd_actions_total{event=\"completed\"}"), std::string::npos);
  EXPECT_NE(metrics.find("fleetd_http_request_duration_seconds_bucket{route=\"/api/v1/missions\""), std::string::npos);
  EXPECT_NE(metrics.find("fleetd_planning_seconds_count{stage=\"fine\"}"), std::string::npos);
  EXPECT_NE(metrics.find("fleetd_robots_connected 2"), std::string::npos);
}

// The paper's intersection (Fig. 12-13): robot1 corridor504 -> corridor401, robot2 corridor505 -> corridor504.
// robot1 is slow; the server must still never release a move into a place another robot occupies (its
// current place, or the target of a move it has been given and not yet finished).
TEST(Daemon, IntersectionWithADelayedRobotReleasesNothingEarly) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  std::mutex mu;
  std::map<std::string, std::string> place = {{"robot1", "corridor504"}, {"robot2", "corridor505"}};
  std::map<std::string, std::string> moving_to;  // robot -> target of its released, unfinished move
  std::vector<std::string> violations;
  int releases = 0;
  auto on_release = [&](const std::string& robot, const json& m) {
    if (m.value("type", "") != "action") return;
    std::lock_guard lk(mu);
    ++releases;
    if (!moving_to[robot].empty()) violations.push_back(robot + " got an action before finishing its last");
    if (m["action"] != "goto_place") return;
    auto target = m["args"]["to"].get<std::string>();
    for (const auto& [other, p] : place)
      if (other != robot && (p == target || moving_to[other] == target))
        violations.push_back(robot + " released into " + target + " held by " + other);
    moving_to[robot] = target;
  };
  // recorded before the robot reports completion, so this bookkeeping is never behind the server's
  auto before_complete = [&](const std::string& robot, const json& m) {
    std::lock_guard lk(mu);
    if (m["action"] == "goto_place") place[robot] = m["args"]["to"];
    moving_to[robot].clear();
  };
  // robot1 takes 150 ms per action, robot2 none: a time-driven dispatcher would run robot2 into robot1
  ScriptedRobot r1(d, "robot1", 150ms, on_release, before_complete);
  ScriptedRobot r2(d, "robot2", 0ms, on_release, before_complete);
  ASSERT_TRUE(wait_until([&] { return r1.welcomed() && r2.welcomed(); }));
  auto c = d.client();
  auto res = c.post("/api/v1/missions", R"([{"id":"a","type":"goto","robot":"robot1","place":"corridor401"},
                                            {"id":"b","type":"goto","robot":"robot2","place":"corridor504"}])");
  ASSERT_EQ(res.status, 201) << res.body;
  ASSERT_TRUE(
      wait_until([&] { return mission_status(c, "a") == "completed" && mission_status(c, "b") == "completed"; }, 30s))
      << mission_status(c, "a") << " " << mission_status(c, "b");
  std::lock_guard lk(mu);
  EXPECT_TRUE(violations.empty()) << violations.front();
  EXPECT_GT(releases, 4);
  EXPECT_EQ(body(c.get("/api/v1/robots/robot1"))["place"], "corridor401");
  EXPECT_EQ(body(c.get("/api/v1/robots/robot2"))["place"], "corridor504");
}

TEST(Daemon, RestartKeepsMissionsPlansAndInFlightActions) {
  TempDir dir;
  auto cfg = test_config(dir.file("f.db"), kIntersection);
  std::string first_action;
  {
    TestDaemon d(cfg);
    auto c = d.client();
    ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"m1","type":"goto","robot":"robot1","place":"corridor401"})").status,
              201);
    ASSERT_TRUE(wait_until([&] { return mission_status(c, "m1") == "planned"; }));
    // robot1 takes its first action and starts it, then fleetd goes down
    auto ws = d.ws("/ws/robots/robot1");
    ws->send(R"({"type":"hello","robot":"robot1","protocol":1})");
    auto action = next_of(*ws, "action");
    ASSERT_TRUE(action);
    first_action = (*action)["id"];
    ws->send(json{{"type", "action_started"}, {"action_id", first_action}}.dump());
    ASSERT_TRUE(wait_until([&] { return mission_status(c, "m1") == "executing"; }));
    // a second mission, queued behind the running plan
    ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"m2","type":"goto","robot":"robot2","place":"corridor503"})").status,
              201);
    d.stop();
    EXPECT_TRUE(wait_until([&] { return ws->closed(); }, 5s));
    EXPECT_EQ(ws->close_code(), 1001);
  }
  TestDaemon d(cfg);
  auto c = d.client();
  EXPECT_EQ(mission_status(c, "m1"), "executing");
  // m2 survived the restart, not yet done: queued, or already being planned into the running plan (arrivals
  // are planned incrementally; how far that has got when this asks depends on the machine)
  const auto m2 = mission_status(c, "m2");
  EXPECT_TRUE(m2 == "queued" || m2 == "planning" || m2 == "planned") << m2;
  auto plan = body(c.get("/api/v1/plans/current"));
  EXPECT_EQ(plan_actions(plan, "robot1")[0]["state"], "started");
  // the robot reconnects and gets its action back in the welcome
  auto ws = d.ws("/ws/robots/robot1");
  ws->send(R"({"type":"hello","robot":"robot1","protocol":1})");
  auto welcome = next_of(*ws, "welcome");
  ASSERT_TRUE(welcome);
  ASSERT_EQ((*welcome)["actions"].size(), 1u);
  EXPECT_EQ((*welcome)["actions"][0]["id"], first_action);
  ws.reset();
  ScriptedRobot r1(d, "robot1", 0ms), r2(d, "robot2", 0ms);
  // finish the started action by hand through the scripted robot's next session: report it completed
  {
    auto ws2 = d.ws("/ws/robots/robot1");
    ws2->send(R"({"type":"hello","robot":"robot1","protocol":1})");
    ASSERT_TRUE(next_of(*ws2, "welcome"));
    ws2->send(json{{"type", "action_completed"}, {"action_id", first_action}}.dump());
    // it now holds robot1's session; the rest of the plan comes to it
    for (int i = 0; i < 200 && mission_status(c, "m1") != "completed"; ++i) {
      auto a = next_of(*ws2, "action", 100ms);
      if (!a) continue;
      ws2->send(json{{"type", "action_started"}, {"action_id", (*a)["id"]}}.dump());
      ws2->send(json{{"type", "action_completed"}, {"action_id", (*a)["id"]}}.dump());
    }
  }
  EXPECT_TRUE(wait_until([&] { return mission_status(c, "m1") == "completed"; }, 20s)) << mission_status(c, "m1");
}

TEST(Daemon, ErrorsAreJsonWithTheRightStatus) {
  TempDir dir;
  auto cfg = test_config(dir.file("f.db"), kPaper);
  cfg.body_limit = 4096;
  TestDaemon d(cfg);
  auto c = d.client();
  auto expect_error = [](const api::ClientResponse& r, int status, const std::string& code,
                         const std::string& field = {}) {
    EXPECT_EQ(r.status, status) << r.body;
    auto j = json::parse(r.body, nullptr, false);
    ASSERT_TRUE(j.is_object()) << r.body;
    EXPECT_EQ(j["error"]["code"], code) << r.body;
    EXPECT_FALSE(j["error"]["message"].get<std::string>().empty());
    if (!field.empty()) {
      EXPECT_EQ(j["error"].value("field", ""), field) << r.body;
    }
  };
  expect_error(c.post("/api/v1/missions", "{not json"), 400, "bad_json");
  expect_error(c.post("/api/v1/missions", R"({"type":"goto","place":42})"), 400, "wrong_type", "place");
  expect_error(c.post("/api/v1/missions",
                      R"([{"id":"x","type":"goto","place":"corridor401"},{"id":"y","type":"goto","place":"nowhere"}])"),
               400, "bad_reference", "missions[1].place");
  expect_error(c.get("/api/v1/nothing"), 404, "not_found");
  expect_error(c.get("/api/v1/missions/nope"), 404, "not_found");
  expect_error(c.get("/api/v1/plans/99"), 404, "not_found");
  expect_error(c.get("/api/v1/robots/robot9"), 404, "not_found");
  auto m = c.request("DELETE", "/api/v1/missions");
  expect_error(m, 405, "method_not_allowed");
  EXPECT_EQ(m.header("allow"), "GET, POST");
  expect_error(c.request("POST", "/api/v1/missions", R"({"type":"goto","place":"corridor401"})", "text/plain"), 415,
               "unsupported_media_type", "Content-Type");
  // a declared body over the limit is refused before it is read
  {
    api::HttpClient raw("127.0.0.1", d.port());
    auto r = raw.raw(
        "POST /api/v1/missions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: "
        "100000\r\n\r\n");
    expect_error(r, 413, "payload_too_large");
  }
  // conflicts: a duplicate mission id, a finished mission cancelled, a world edit that breaks a reference
  ASSERT_EQ(c.post("/api/v1/fleet/pause").status, 200);  // keep the mission queued
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"dup","type":"goto","place":"corridor401"})").status, 201);
  expect_error(c.post("/api/v1/missions", R"({"id":"dup","type":"goto","place":"corridor401"})"), 409, "duplicate_id",
               "id");
  ASSERT_EQ(c.post("/api/v1/missions/dup/cancel").status, 200);
  expect_error(c.post("/api/v1/missions/dup/cancel"), 409, "mission_finished");
  expect_error(c.request("DELETE", "/api/v1/world/places/corridor3003"), 409, "unknown_reference");
  expect_error(c.request("POST", "/api/v1/world/places",
                         R"({"name":"corridor101","type":"corridor","position":{"x":0,"y":0},"inside":"area1"})"),
               409, "duplicate_id", "name");
  expect_error(c.get("/api/v1/missions?status=lost"), 400, "bad_value", "status");
  expect_error(c.get("/api/v1/missions?limit=0"), 400, "bad_value", "limit");
  // bad input changed nothing: only the one mission exists
  EXPECT_EQ(body(c.get("/api/v1/missions"))["total"], 1);
  // the WebSocket routes refuse unknown robots and bad filters before the upgrade
  try {
    auto ws = d.ws("/ws/robots/robot9");
    ADD_FAILURE() << "handshake should fail";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("404"), std::string::npos) << e.what();
  }
  EXPECT_THROW(d.ws("/ws/events?kinds=nonsense"), std::runtime_error);
}

// Submissions from several keep-alive connections at once share group commits: every 201 is true (stored,
// durable across a restart), each id taken twice gets exactly one 201 and one 409, and nothing is lost.
TEST(Daemon, ConcurrentSubmissionsShareCommitsAndEveryAnswerHolds) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kPaper));
  {
    auto c = d.client();
    ASSERT_EQ(c.post("/api/v1/fleet/pause").status, 200);  // keep them queued: this is about storing them
  }
  constexpr int kThreads = 4, kEach = 40;
  std::mutex mu;
  std::set<std::string> created;
  std::map<std::string, int> created_count, conflicts;
  std::atomic<int> other{0};
  auto work = [&](int t) {
    auto c = d.client();
    for (int i = 0; i < kEach; ++i) {
      // even i: an id of this thread's own; odd i: an id that the neighbouring thread submits too
      const std::string id = i % 2 == 0 ? "own-" + std::to_string(t) + "-" + std::to_string(i)
                                        : "shared-" + std::to_string(t / 2) + "-" + std::to_string(i);
      auto r = c.post("/api/v1/missions", json{{"id", id}, {"type", "goto"}, {"place", "corridor401"}}.dump());
      std::lock_guard lk(mu);
      if (r.status == 201) {
        EXPECT_EQ(body(r)["missions"][0]["id"], id);
        EXPECT_EQ(body(r)["missions"][0]["status"], "queued");
        created.insert(id);
        ++created_count[id];
      } else if (r.status == 409) {
        ++conflicts[id];
      } else {
        ++other;
        ADD_FAILURE() << r.status << " " << r.body;
      }
    }
  };
  std::vector<std::thread> ts;
  for (int t = 0; t < kThreads; ++t) ts.emplace_back(work, t);
  for (auto& t : ts) t.join();
  EXPECT_EQ(other, 0);
  for (const auto& [id, n] : created_count) EXPECT_EQ(n, 1) << id;
  // kThreads * kEach / 2 own ids, and each shared id was tried by two threads: one 201 and one 409 each
  EXPECT_EQ(created.size(), static_cast<std::size_t>(kThreads * kEach / 2 + kThreads * kEach / 4));
  EXPECT_EQ(conflicts.size(), static_cast<std::size_t>(kThreads * kEach / 4));
  for (const auto& [id, n] : conflicts) {
    EXPECT_EQ(n, 1) << id;
    EXPECT_TRUE(created.count(id)) << id << ": refused, yet nobody has it";
  }
  auto check = [&] {
    auto c = d.client();
    auto list = body(c.get("/api/v1/missions?limit=1000"));
    EXPECT_EQ(list["total"], created.size());
    std::set<std::string> stored;
    for (const auto& m : list["missions"]) stored.insert(m["id"].get<std::string>());
    EXPECT_EQ(stored, created);
  };
  check();
  d.stop();  // what was answered 201 is in the database
  d.start();
  check();
}

// Ids the server gives are a millisecond and a sequence: unique, and increasing in the order one client
// submitted them (the order they are stored and listed in). The store is not asked about them, so the primary
// key is what would catch a collision.
TEST(Daemon, ServerIdsAreUniqueAndInSubmissionOrder) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kPaper));
  {
    auto c = d.client();
    ASSERT_EQ(c.post("/api/v1/fleet/pause").status, 200);
  }
  json batch = json::array();
  for (int i = 0; i < 300; ++i) batch.push_back(json{{"type", "goto"}, {"place", "corridor401"}});
  std::vector<std::string> mine[2];  // each client's ids, in the order it submitted them
  auto work = [&](std::vector<std::string>& ids) {
    auto c = d.client();
    auto r = c.post("/api/v1/missions", batch.dump());
    ASSERT_EQ(r.status, 201) << r.body;
    const auto answer = body(r);  // a named value: a range-for over body(r)[...] would outlive its temporary
    for (const auto& m : answer["missions"]) ids.push_back(m["id"].get<std::string>());
    for (int i = 0; i < 20; ++i) {
      auto one = c.post("/api/v1/missions", R"({"type":"goto","place":"corridor401"})");
      ASSERT_EQ(one.status, 201) << one.body;
      ids.push_back(body(one)["missions"][0]["id"].get<std::string>());
    }
  };
  std::thread a(work, std::ref(mine[0])), b(work, std::ref(mine[1]));
  a.join();
  b.join();
  std::set<std::string> all;
  const std::regex shape("m-[0-9a-f]{16}");
  for (const auto& ids : mine) {
    ASSERT_EQ(ids.size(), 320u);
    EXPECT_TRUE(std::adjacent_find(ids.begin(), ids.end(), std::greater_equal<>()) == ids.end())
        << "one client's ids do not increase";
    for (const auto& id : ids) EXPECT_TRUE(std::regex_match(id, shape)) << id;
    all.insert(ids.begin(), ids.end());
  }
  EXPECT_EQ(all.size(), 640u);
  auto c = d.client();
  std::vector<std::string> listed;
  for (int offset = 0; offset < 640; offset += 500) {
    auto page = body(c.get("/api/v1/missions?limit=500&offset=" + std::to_string(offset)));
    for (const auto& m : page["missions"]) listed.push_back(m["id"].get<std::string>());
  }
  ASSERT_EQ(listed.size(), 640u);
  for (const auto& ids : mine) {  // the listing keeps each client's order
    std::vector<std::string> theirs;
    std::set<std::string> set(ids.begin(), ids.end());
    for (const auto& id : listed)
      if (set.count(id)) theirs.push_back(id);
    EXPECT_EQ(theirs, ids);
  }
}

// A client that stops sending mid-request, or sits idle on a keep-alive connection, is closed once
// read_timeout_ms has passed (the server's sweep), and not before.
TEST(Daemon, AStalledOrIdleClientIsClosedAfterTheReadTimeout) {
  TempDir dir;
  auto cfg = test_config(dir.file("f.db"), kPaper);
  cfg.read_timeout_ms = 300;
  TestDaemon d(cfg);
  for (const std::string request :
       {"POST /api/v1/missions HTTP/1.1\r\nHost: x\r\nContent-Le", "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"}) {
    SCOPED_TRACE(request);
    boost::asio::io_context io;
    boost::asio::ip::tcp::socket s(io);
    // before connecting: the server's deadline for this connection cannot start earlier than this
    const auto sent = std::chrono::steady_clock::now();
    s.connect({boost::asio::ip::address_v4::loopback(), d.port()});
    boost::asio::write(s, boost::asio::buffer(request));
    std::string got;
    for (;;) {  // until the server closes, at most 10 s
      pollfd p{s.native_handle(), POLLIN, 0};
      ASSERT_GT(::poll(&p, 1, 10'000), 0) << "still open 10 s after a 300 ms read timeout";
      char buf[4096];
      boost::system::error_code ec;
      auto n = s.read_some(boost::asio::buffer(buf), ec);
      if (ec) break;
      got.append(buf, n);
    }
    EXPECT_GE(std::chrono::steady_clock::now() - sent, std::chrono::milliseconds(300)) << "closed before the timeout";
    if (request.rfind("GET", 0) == 0)
      EXPECT_NE(got.find(" 200 "), std::string::npos) << got;  // answered first
    else
      EXPECT_TRUE(got.empty()) << got;
  }
  auto c = d.client();  // and the server goes on serving
  EXPECT_EQ(c.get("/healthz").status, 200);
}

TEST(Daemon, WorldElementsCanBeEditedAndBlocked) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kPaper));
  auto c = d.client();
  auto add = c.post("/api/v1/world/objects", R"({"name":"parcel","class":"box","place":"corridor101"})");
  ASSERT_EQ(add.status, 201) << add.body;
  EXPECT_EQ(body(c.get("/api/v1/world/objects/parcel"))["place"], "corridor101");
  auto patch = c.request("PATCH", "/api/v1/world/objects/parcel", R"({"place":"corridor102"})");
  ASSERT_EQ(patch.status, 200) << patch.body;
  EXPECT_EQ(body(patch)["place"], "corridor102");
  auto blocked = c.post("/api/v1/world/connections/corridor101/corridor103/block");
  ASSERT_EQ(blocked.status, 200) << blocked.body;
  EXPECT_EQ(body(blocked)["blocked"], true);
  EXPECT_EQ(c.request("DELETE", "/api/v1/world/objects/parcel").status, 204);
  EXPECT_EQ(c.get("/api/v1/world/objects/parcel").status, 404);
  // the edits are durable: a restart sees them
  d.stop();
  d.start();
  auto c2 = d.client();
  EXPECT_EQ(c2.get("/api/v1/world/objects/parcel").status, 404);
  EXPECT_EQ(body(c2.get("/api/v1/world/connections/corridor103/corridor101"))["blocked"], true);
}

TEST(Daemon, RobotProtocolRefusesMalformedAndForeignReports) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  ScriptedRobot r2(d, "robot2", 0ms);
  auto r1 = d.ws("/ws/robots/robot1");
  r1->send("this is not json");
  auto e = next_of(*r1, "error");
  ASSERT_TRUE(e);
  EXPECT_EQ((*e)["code"], "bad_json");
  r1->send(R"({"type":"heartbeat"})");
  EXPECT_EQ((*next_of(*r1, "error"))["code"], "hello_first");
  r1->send(R"({"type":"hello","robot":"robot2","protocol":1})");
  EXPECT_EQ((*next_of(*r1, "error"))["code"], "robot_mismatch");
  r1->send(R"({"type":"hello","robot":"robot1","protocol":7})");
  EXPECT_EQ((*next_of(*r1, "error"))["code"], "unsupported_protocol");
  r1->send(R"({"type":"hello","robot":"robot1","protocol":1,"place":"corridor504"})");
  auto w = next_of(*r1, "welcome");
  ASSERT_TRUE(w);
  EXPECT_EQ((*w)["place"], "corridor504");
  r1->send(R"({"type":"teleport"})");
  EXPECT_EQ((*next_of(*r1, "error"))["code"], "unknown_type");
  r1->send(R"({"type":"action_failed","action_id":"1.0","reason":"blocked"})");
  EXPECT_EQ((*next_of(*r1, "error"))["code"], "bad_field");

  ASSERT_EQ(c.post("/api/v1/missions", R"([{"id":"a","type":"goto","robot":"robot1","place":"corridor401"},
                                            {"id":"b","type":"goto","robot":"robot2","place":"corridor504"}])")
                .status,
            201);
  auto a1 = next_of(*r1, "action");
  ASSERT_TRUE(a1);
  // robot2's actions cannot be reported by robot1, and completing out of order is refused
  auto plan = body(c.get("/api/v1/plans/current"));
  auto id2 =
      std::to_string(plan["id"].get<int>()) + "." + std::to_string(plan_actions(plan, "robot2")[0]["seq"].get<int>());
  r1->send(json{{"type", "action_completed"}, {"action_id", id2}}.dump());
  EXPECT_EQ((*next_of(*r1, "error"))["code"], "not_your_action");
  r1->send(json{{"type", "action_completed"}, {"action_id", "999.0"}}.dump());
  EXPECT_EQ((*next_of(*r1, "error"))["code"], "unknown_action");
  // a repeated action_started is accepted (a restarted robot's, docs/robot-protocol.md "Restarts"); a
  // repeated action_completed is out of order
  r1->send(json{{"type", "action_started"}, {"action_id", (*a1)["id"]}}.dump());
  r1->send(json{{"type", "action_started"}, {"action_id", (*a1)["id"]}}.dump());
  r1->send(json{{"type", "action_completed"}, {"action_id", (*a1)["id"]}}.dump());
  r1->send(json{{"type", "action_completed"}, {"action_id", (*a1)["id"]}}.dump());
  bool next_action = false;
  EXPECT_EQ(
      (*next_of(*r1, "error", 10s, [&](const json& m) { next_action |= m.value("type", "") == "action"; }))["code"],
      "out_of_order");
  // the session survived all of it
  EXPECT_TRUE(next_action || next_of(*r1, "action"));
  EXPECT_EQ(body(c.get("/healthz"))["status"], "ok");
}

TEST(Daemon, PauseStopsReleasesAndResumeContinues) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  auto r1 = d.ws("/ws/robots/robot1");
  r1->send(R"({"type":"hello","robot":"robot1","protocol":1})");
  ASSERT_TRUE(next_of(*r1, "welcome"));
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"a","type":"goto","robot":"robot1","place":"corridor503"})").status,
            201);
  auto a = next_of(*r1, "action");
  ASSERT_TRUE(a);
  ASSERT_EQ(c.post("/api/v1/fleet/pause").status, 200);
  EXPECT_TRUE(next_of(*r1, "stop"));
  r1->send(json{{"type", "action_started"}, {"action_id", (*a)["id"]}}.dump());
  r1->send(json{{"type", "action_completed"}, {"action_id", (*a)["id"]}}.dump());
  EXPECT_FALSE(next_of(*r1, "action", 300ms)) << "nothing is released during an emergency stop";
  ASSERT_EQ(c.post("/api/v1/fleet/resume").status, 200);
  EXPECT_TRUE(next_of(*r1, "resume"));
  auto robot = body(c.post("/api/v1/robots/robot1/pause"));
  EXPECT_EQ(robot["status"], "paused");
  EXPECT_EQ(body(c.post("/api/v1/robots/robot1/resume"))["paused"], false);
}

TEST(Daemon, OpenApiDocumentsEveryRouteAndEveryDocumentedRouteIsServed) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kPaper));
  auto c = d.client();
  auto doc = body(c.get("/openapi.json"));
  EXPECT_EQ(doc["openapi"], "3.1.0");
  std::set<std::pair<std::string, std::string>> documented;
  for (const auto& [path, ops] : doc["paths"].items())
    for (const auto& [method, op] : ops.items()) {
      documented.emplace(path, method);
      EXPECT_FALSE(op["summary"].get<std::string>().empty()) << path;
    }
  std::set<std::pair<std::string, std::string>> routed;
  for (const auto& r : d.daemon->router().routes()) {
    std::string m(api::to_string(r.method));
    for (auto& ch : m) ch = static_cast<char>(std::tolower(ch));
    routed.emplace(r.pattern, m);
  }
  EXPECT_EQ(documented, routed);
  // every documented operation is served: no 404 "no route" and no 405 for it
  for (const auto& [path, method] : documented) {
    std::string target = path;
    for (auto [from, to] : {std::pair<std::string, std::string>{"{id}", "x"},
                            {"{name}", "x"},
                            {"{from}", "x"},
                            {"{to}", "y"},
                            {"{robot_id}", "robot1"}})
      for (auto p = target.find(from); p != std::string::npos; p = target.find(from))
        target.replace(p, from.size(), to);
    std::string upper = method;
    for (auto& ch : upper) ch = static_cast<char>(std::toupper(ch));
    auto r = c.request(upper, target, upper == "GET" || upper == "DELETE" ? "" : "{}");
    EXPECT_NE(r.status, 405) << upper << " " << target;
    if (r.status == 404) {
      EXPECT_EQ(body(r)["error"]["message"].get<std::string>().find("no route"), std::string::npos)
          << upper << " " << target << ": " << r.body;
    }
  }
}

}  // namespace
}  // namespace fleetd::test
