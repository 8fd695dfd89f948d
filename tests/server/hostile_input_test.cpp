// The inputs that crashed, stalled or fooled fleetd (issue 12), each against a live daemon: after each one
// the daemon answers, with the JSON error that names what is wrong and where, and nothing changed.
#include "server/harness.hpp"

#include <fleetd/server/config.hpp>

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace fleetd::test {
namespace {

const std::string kIntersection = source_path("config/worlds/intersection.json");

std::string error_code(const api::ClientResponse& r) {
  try {
    return body(r)["error"]["code"].get<std::string>();
  } catch (const std::exception&) {
    return "(no JSON error: " + r.body.substr(0, 200) + ")";
  }
}

void expect_alive(const TestDaemon& d) {
  auto c = d.client();
  EXPECT_EQ(c.get("/healthz").status, 200);
}

/// A robot session that has said hello (the welcome read).
std::unique_ptr<api::WsClient> hello(const TestDaemon& d, const std::string& robot) {
  auto ws = d.ws("/ws/robots/" + robot);
  ws->send(json{{"type", "hello"}, {"robot", robot}, {"protocol", 1}}.dump());
  EXPECT_TRUE(next_of(*ws, "welcome"));
  return ws;
}

std::string deep_arrays(std::size_t n) { return std::string(n, '[') + std::string(n, ']'); }
std::string deep_objects(std::size_t n) {
  std::string s;
  for (std::size_t i = 0; i < n; ++i) s += "{\"a\":";
  return s + "1" + std::string(n, '}');
}

TEST(HostileInput, AnOverflowingNumberInARobotFrameIsAnErrorNotAnAbort) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto ws = d.ws("/ws/robots/robot1");
  ws->send("1e999");  // before any hello: nlohmann's out_of_range reached std::terminate
  auto e = next_of(*ws, "error");
  ASSERT_TRUE(e);
  EXPECT_EQ((*e)["code"], "bad_json");
  EXPECT_NE((*e)["message"].get<std::string>().find("number overflow"), std::string::npos) << e->dump();
  ws->send(R"({"type":"heartbeat","position":{"x":1e999,"y":0}})");
  EXPECT_EQ((*next_of(*ws, "error"))["code"], "bad_json");
  ws->send(deep_arrays(20'000));  // within ws_message_limit
  EXPECT_EQ((*next_of(*ws, "error"))["code"], "too_deep");
  ws->send(R"({"type":"hello","robot":"robot1","robot":"robot2","protocol":1})");
  EXPECT_EQ((*next_of(*ws, "error"))["code"], "duplicate_key");
  expect_alive(d);
  ws->send(json{{"type", "hello"}, {"robot", "robot1"}, {"protocol", 1}}.dump());
  EXPECT_TRUE(next_of(*ws, "welcome")) << "the session is still usable";
}

TEST(HostileInput, DeeplyNestedBodiesAreRefusedBeforeAnyRecursion) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  const auto before = c.get("/api/v1/world").body;
  // 10^5 nested arrays in a field (recursive copy) and 10^5 nested objects in a merge patch: SIGSEGV before
  auto r = c.post("/api/v1/world/places",
                  R"({"name":"x1","type":"corridor","position":{"x":0,"y":0},"inside":)" + deep_arrays(100'000) + "}");
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(error_code(r), "too_deep");
  r = c.request("PATCH", "/api/v1/world/places/corridor101", R"({"blocked":)" + deep_objects(100'000) + "}");
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(error_code(r), "too_deep");
  r = c.request("PUT", "/api/v1/world", deep_objects(150'000));  // within body_limit
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(error_code(r), "too_deep");
  r = c.post("/api/v1/missions", R"({"type":"goto","place":"corridor401","x":1e999})");
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(error_code(r), "bad_json");
  EXPECT_EQ(c.get("/api/v1/world").body, before);
  expect_alive(d);
}

TEST(HostileInput, DuplicateKeysInAMissionAreRefusedAsTheFormatPromises) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  auto r = c.post("/api/v1/missions", R"({"missions":[{"type":"goto","place":"corridor401","place":"corridor101"}]})");
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_EQ(error_code(r), "duplicate_key");
  EXPECT_EQ(body(r)["error"]["field"], "missions[0].place");
  EXPECT_EQ(body(c.get("/api/v1/missions"))["total"], 0);
}

TEST(HostileInput, AnEscapedSlashIsPartOfTheNameNotARoute) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  // places/corridor101%2Fblock blocked corridor101 when the path was decoded before routing
  auto r = c.post("/api/v1/world/places/corridor101%2Fblock");
  EXPECT_EQ(r.status, 405) << r.body;
  EXPECT_FALSE(body(c.get("/api/v1/world/places/corridor101")).value("blocked", false));
  EXPECT_EQ(c.get("/api/v1/world/places/corridor101%2Fblock").status, 404);
  EXPECT_EQ(c.get("/api/v1/world/places/corridor%31%30%31").status, 200) << "parameters are still decoded";
  // and an id with '/' or a control character is never stored
  r = c.post("/api/v1/world/places", R"({"name":"x/y","type":"corridor","position":{"x":0,"y":0},"inside":"area1"})");
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(error_code(r), "bad_name");
  EXPECT_EQ(body(r)["error"]["field"], "name");
  r = c.post("/api/v1/missions", R"({"id":"a\u0001b","type":"goto","place":"corridor401"})");
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(error_code(r), "bad_name");
  EXPECT_EQ(body(r)["error"]["field"], "id");
}

TEST(HostileInput, AbsurdNumbersInTheWorldAndInMissionsAreRefused) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto c = d.client();
  auto r = c.request("PATCH", "/api/v1/world/robots/robot1", R"({"speed":1e-300})");
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_EQ(error_code(r), "bad_speed");
  EXPECT_EQ(body(c.get("/api/v1/world/robots/robot1"))["speed"], 1.0);
  r = c.request("PATCH", "/api/v1/world/robots/robot1", R"({"speed":"fast"})");
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_EQ(body(r)["error"]["field"], "speed") << "named within the element, not within a wrapper document";
  EXPECT_EQ(body(r)["error"]["message"].get<std::string>().find("robots[0]"), std::string::npos) << r.body;
  auto start = std::chrono::steady_clock::now();
  r = c.post("/api/v1/missions", R"({"type":"patrol","places":["corridor401","corridor101"],"rounds":10000000})");
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(error_code(r), "bad_value");
  EXPECT_EQ(body(r)["error"]["field"], "rounds");
  EXPECT_LT(std::chrono::steady_clock::now() - start, 5s) << "refused without planning it";
  EXPECT_EQ(body(c.get("/api/v1/missions"))["total"], 0);
  // a mission without an id gets the server's, which cannot meet a client's m1 (the file format's default)
  r = c.post("/api/v1/missions",
             R"({"missions":[{"type":"goto","place":"corridor101"},{"id":"m1","type":"goto","place":"corridor401"}]})");
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(body(r)["missions"][0]["id"].get<std::string>().rfind("m-", 0), 0U) << r.body;
  EXPECT_EQ(body(r)["missions"][1]["id"], "m1");
}

TEST(HostileInput, HelloProtocolNumbersAreRangeCheckedNotTruncated) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto ws = d.ws("/ws/robots/robot1");
  ws->send(R"({"type":"hello","robot":"robot1","protocol":4294967297})");  // was read as 1
  auto e = next_of(*ws, "error", 10s, [](const json& m) { ADD_FAILURE() << "unexpected " << m.dump(); });
  ASSERT_TRUE(e);
  EXPECT_EQ((*e)["code"], "bad_field");
  EXPECT_EQ((*e)["field"], "protocol");
  ws->send(R"({"type":"hello","robot":"robot1","protocol":-4294967295})");
  EXPECT_EQ((*next_of(*ws, "error"))["field"], "protocol");
  ws->send(R"({"type":"hello","robot":"robot1","protocol":2})");
  EXPECT_EQ((*next_of(*ws, "error"))["code"], "unsupported_protocol");
}

TEST(HostileInput, BinaryFramesAreRefused) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto ws = d.ws("/ws/robots/robot1");
  ws->send_binary(json{{"type", "hello"}, {"robot", "robot1"}, {"protocol", 1}}.dump());
  auto e = next_of(*ws, "error", 10s, [](const json& m) { ADD_FAILURE() << "unexpected " << m.dump(); });
  ASSERT_TRUE(e);
  EXPECT_EQ((*e)["code"], "binary_frame");
  EXPECT_FALSE(body(d.client().get("/api/v1/robots/robot1"))["connected"]) << "the binary hello was not handled";
  auto events = d.ws("/ws/events");
  ASSERT_TRUE(next_of(*events, "snapshot"));
  events->send_binary("\x01\x02");
  EXPECT_EQ((*next_of(*events, "error"))["code"], "binary_frame");
}

TEST(HostileInput, AnActionCannotBeCompletedBeforeItStarted) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto ws = hello(d, "robot1");
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"g","type":"goto","robot":"robot1","place":"corridor401"})").status,
            201);
  auto a = next_of(*ws, "action", 20s);
  ASSERT_TRUE(a);
  const auto id = (*a)["id"].get<std::string>();
  ws->send(json{{"type", "action_completed"}, {"action_id", id}}.dump());
  auto e = next_of(*ws, "error");
  ASSERT_TRUE(e);
  EXPECT_EQ((*e)["code"], "out_of_order");
  EXPECT_EQ((*e)["field"], "action_id");
  EXPECT_EQ(body(c.get("/api/v1/robots/robot1"))["current_action"]["state"], "released");
  // in order it is accepted
  ws->send(json{{"type", "action_started"}, {"action_id", id}}.dump());
  ws->send(json{{"type", "action_completed"}, {"action_id", id}}.dump());
  EXPECT_TRUE(wait_until([&] {
    auto cur = body(c.get("/api/v1/robots/robot1"))["current_action"];
    return cur.is_null() || cur["id"] != id;
  }));
}

TEST(HostileInput, ABlockedReportMustNameSomethingOnTheRobotsRoute) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  auto ws = hello(d, "robot1");
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"g","type":"goto","robot":"robot1","place":"corridor401"})").status,
            201);
  auto a = next_of(*ws, "action", 20s);
  ASSERT_TRUE(a);
  const auto id = (*a)["id"].get<std::string>();
  ws->send(json{{"type", "action_started"}, {"action_id", id}}.dump());
  auto fail = [&](json what) {
    json m = {{"type", "action_failed"}, {"action_id", id}, {"reason", "blocked"}};
    m.update(what);
    ws->send(m.dump());
    auto e = next_of(*ws, "error");
    return e ? (*e)["code"].get<std::string>() + " " + (*e)["field"].get<std::string>() : std::string("no error");
  };
  // each of these blocked something and re-planned the fleet before
  EXPECT_EQ(fail({{"connection", {{"from", "corridor504"}, {"to", "corridor2601"}}}}), "unknown_connection connection");
  EXPECT_EQ(fail({{"connection", {{"from", "corridor2601"}, {"to", "corridor2603"}}}}), "not_on_route connection");
  EXPECT_EQ(fail({{"place", "nowhere"}}), "unknown_place place");
  EXPECT_EQ(fail({{"place", "corridor2603"}}), "not_on_route place");
  EXPECT_FALSE(body(c.get("/api/v1/world/connections/corridor2601/corridor2603")).value("blocked", false));
  EXPECT_FALSE(body(c.get("/api/v1/world/places/corridor2603")).value("blocked", false));
  EXPECT_EQ(body(c.get("/api/v1/robots/robot1"))["current_action"]["state"], "started") << "the action carries on";
}

TEST(HostileInput, ListenTakesAnAddressWithAPort) {
  auto parse = [](std::vector<std::string> args) {
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    return server::parse_command_line(static_cast<int>(argv.size()), argv.data(),
                                      [](const char*) -> const char* { return nullptr; });
  };
  auto cl = parse({"fleetd", "--listen", "127.0.0.1:8081"});  // failed with "Invalid argument [system:22]"
  EXPECT_EQ(cl.config.listen_address, "127.0.0.1");
  EXPECT_EQ(cl.config.port, 8081);
  cl = parse({"fleetd", "--listen", "[::1]:9000"});
  EXPECT_EQ(cl.config.listen_address, "::1");
  EXPECT_EQ(cl.config.port, 9000);
  cl = parse({"fleetd", "--listen", "::1", "--port", "7000"});
  EXPECT_EQ(cl.config.listen_address, "::1");
  EXPECT_EQ(cl.config.port, 7000);
  for (const char* bad : {"localhost", "127.0.0.1:99999", "127.0.0.1:", "[::1", "1.2.3.4.5"}) {
    try {
      (void)parse({"fleetd", "--listen", bad});
      ADD_FAILURE() << bad << " accepted";
    } catch (const server::ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("listen"), std::string::npos) << e.what();
    }
  }
  // and the daemon really listens there
  TempDir dir;
  auto config = test_config(dir.file("f.db"), kIntersection);
  server::apply_json(config, R"({"listen_address": "127.0.0.1:0"})");
  TestDaemon d(config);
  expect_alive(d);
}

}  // namespace
}  // namespace fleetd::test
