// The bad-input catalogue (issue 12, item 7): a table of requests and frames, each with the status and
// error code fleetd must answer, run against one live fleetd with authentication on. After each one the
// daemon answers /healthz, and a refused request left the world, the missions, the pause state and the
// tokens as they were.
#include "server/harness.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

namespace fleetd::test {
namespace {

const std::string kIntersection = source_path("config/worlds/intersection.json");

struct Http {
  std::string name, method, target, body;
  std::string token = "operator";  // viewer, operator, admin, robot1, none, bad
  std::string content_type = "application/json";
  int status;
  std::string code;
  std::string origin = {};
};

struct Frame {
  std::string name, text;
  std::string code;
  bool binary = false;
};

std::string deep_arrays(std::size_t n) { return std::string(n, '[') + std::string(n, ']'); }
std::string deep_objects(std::size_t n) {
  std::string s;
  for (std::size_t i = 0; i < n; ++i) s += "{\"a\":";
  return s + "1" + std::string(n, '}');
}
std::string goto_with(const std::string& extra) { return R"({"type":"goto","place":"corridor401")" + extra + "}"; }

std::vector<Http> http_cases() {
  const std::string m = "/api/v1/missions";
  std::string many = "[";
  for (int i = 0; i < 1001; ++i) many += std::string(i ? "," : "") + R"({"type":"goto","place":"corridor401"})";
  many += "]";
  std::string places = "[";
  for (int i = 0; i < 101; ++i) places += std::string(i ? "," : "") + "\"corridor401\"";
  places += "]";
  return {
      // ---- not JSON, or JSON no reader may walk
      {"empty body", "POST", m, "", "operator", "application/json", 400, "bad_json"},
      {"truncated", "POST", m, "{", "operator", "application/json", 400, "bad_json"},
      {"truncated array", "POST", m, "[1,", "operator", "application/json", 400, "bad_json"},
      {"bare word", "POST", m, "nul", "operator", "application/json", 400, "bad_json"},
      {"number overflow", "POST", m, "1e999", "operator", "application/json", 400, "bad_json"},
      {"overflow in a field", "POST", m, goto_with(R"(,"priority":1e999)"), "operator", "application/json", 400,
       "bad_json"},
      {"open string", "POST", m, "\"abc", "operator", "application/json", 400, "bad_json"},
      {"missing value", "POST", m, R"({"a":})", "operator", "application/json", 400, "bad_json"},
      {"invalid UTF-8", "POST", m, "{\"type\":\"goto\",\"place\":\"\xff\xfe\"}", "operator", "application/json", 400,
       "bad_json"},
      {"33 nested arrays", "POST", m, deep_arrays(33), "operator", "application/json", 400, "too_deep"},
      {"10^5 nested arrays", "POST", m, deep_arrays(100'000), "operator", "application/json", 400, "too_deep"},
      {"10^5 nested objects", "POST", m, deep_objects(100'000), "operator", "application/json", 400, "too_deep"},
      {"duplicate key", "POST", m, R"({"type":"goto","place":"corridor401","place":"corridor101"})", "operator",
       "application/json", 400, "duplicate_key"},
      {"duplicate key in a batch", "POST", m, R"({"missions":[{"type":"goto","type":"goto","place":"corridor401"}]})",
       "operator", "application/json", 400, "duplicate_key"},
      // ---- missions
      {"no type", "POST", m, R"({"place":"corridor401"})", "operator", "application/json", 400, "missing_field"},
      {"unknown type", "POST", m, R"({"type":"fly","place":"corridor401"})", "operator", "application/json", 400,
       "bad_value"},
      {"type not a string", "POST", m, R"({"type":5})", "operator", "application/json", 400, "wrong_type"},
      {"priority a string", "POST", m, goto_with(R"(,"priority":"high")"), "operator", "application/json", 400,
       "wrong_type"},
      {"priority fractional", "POST", m, goto_with(R"(,"priority":1.5)"), "operator", "application/json", 400,
       "wrong_type"},
      {"priority huge", "POST", m, goto_with(R"(,"priority":99999999999)"), "operator", "application/json", 400,
       "bad_value"},
      {"unknown field", "POST", m, goto_with(R"(,"colour":"red")"), "operator", "application/json", 400,
       "unknown_field"},
      {"goto without place", "POST", m, R"({"type":"goto"})", "operator", "application/json", 400, "missing_field"},
      {"empty place", "POST", m, R"({"type":"goto","place":""})", "operator", "application/json", 400, "bad_value"},
      {"unknown place", "POST", m, R"({"type":"goto","place":"nowhere"})", "operator", "application/json", 400,
       "bad_reference"},
      {"unknown robot", "POST", m, goto_with(R"(,"robot":"robot9")"), "operator", "application/json", 400,
       "bad_reference"},
      {"rounds 0", "POST", m, R"({"type":"patrol","places":["corridor401"],"rounds":0})", "operator",
       "application/json", 400, "bad_value"},
      {"rounds 101", "POST", m, R"({"type":"patrol","places":["corridor401"],"rounds":101})", "operator",
       "application/json", 400, "bad_value"},
      {"rounds 10^7", "POST", m, R"({"type":"patrol","places":["corridor401","corridor101"],"rounds":10000000})",
       "operator", "application/json", 400, "bad_value"},
      {"rounds 10^8", "POST", m, R"({"type":"patrol","places":["corridor401"],"rounds":100000000})", "operator",
       "application/json", 400, "bad_value"},
      {"rounds 2^40", "POST", m, R"({"type":"patrol","places":["corridor401"],"rounds":1099511627776})", "operator",
       "application/json", 400, "bad_value"},
      {"101 patrol places", "POST", m, R"({"type":"patrol","places":)" + places + "}", "operator", "application/json",
       400, "bad_value"},
      {"empty patrol", "POST", m, R"({"type":"patrol","places":[]})", "operator", "application/json", 400, "bad_value"},
      {"patrol places not strings", "POST", m, R"({"type":"patrol","places":[1]})", "operator", "application/json", 400,
       "wrong_type"},
      {"negative duration", "POST", m, R"({"type":"charging","duration_s":-1})", "operator", "application/json", 400,
       "bad_value"},
      {"huge duration", "POST", m, R"({"type":"charging","duration_s":1e8})", "operator", "application/json", 400,
       "bad_value"},
      {"zero duration", "POST", m, R"({"type":"surveillance","place":"corridor401","duration_s":0})", "operator",
       "application/json", 400, "bad_value"},
      {"id with slash", "POST", m, goto_with(R"(,"id":"a/b")"), "operator", "application/json", 400, "bad_name"},
      {"id with control", "POST", m, goto_with(R"(,"id":"a\u0007b")"), "operator", "application/json", 400, "bad_name"},
      {"id with NUL", "POST", m, goto_with(R"(,"id":"a\u0000b")"), "operator", "application/json", 400, "bad_name"},
      {"id with space", "POST", m, goto_with(R"(,"id":"a b")"), "operator", "application/json", 400, "bad_name"},
      {"id with percent", "POST", m, goto_with(R"(,"id":"a%2Fb")"), "operator", "application/json", 400, "bad_name"},
      {"id 200 bytes", "POST", m, goto_with(R"(,"id":")" + std::string(200, 'x') + "\""), "operator",
       "application/json", 400, "bad_name"},
      {"empty id", "POST", m, goto_with(R"(,"id":"")"), "operator", "application/json", 400, "bad_value"},
      {"duplicate ids", "POST", m,
       R"([{"id":"d","type":"goto","place":"corridor401"},{"id":"d","type":"goto","place":"corridor401"}])", "operator",
       "application/json", 400, "duplicate_id"},
      {"1001 missions", "POST", m, many, "operator", "application/json", 400, "bad_value"},
      {"no missions", "POST", m, "[]", "operator", "application/json", 400, "bad_value"},
      {"a number", "POST", m, "42", "operator", "application/json", 400, "wrong_type"},
      {"missions not a list", "POST", m, R"({"missions":5})", "operator", "application/json", 400, "wrong_type"},
      {"a mission not an object", "POST", m, "[1]", "operator", "application/json", 400, "wrong_type"},
      // ---- the world (core's rules on an element edit are 409: the edit would leave an invalid world)
      {"speed 1e-300", "PATCH", "/api/v1/world/robots/robot1", R"({"speed":1e-300})", "admin", "application/json", 400,
       "bad_speed"},
      {"speed 1e6", "PATCH", "/api/v1/world/robots/robot1", R"({"speed":1e6})", "admin", "application/json", 400,
       "bad_speed"},
      {"speed negative", "PATCH", "/api/v1/world/robots/robot1", R"({"speed":-1})", "admin", "application/json", 409,
       "bad_speed"},
      {"speed a string", "PATCH", "/api/v1/world/robots/robot1", R"({"speed":"fast"})", "admin", "application/json",
       400, "wrong_type"},
      {"pick_up_s 1e9", "PATCH", "/api/v1/world/robots/robot1", R"({"pick_up_s":1e9})", "admin", "application/json",
       400, "bad_value"},
      {"position 1e300", "PATCH", "/api/v1/world/places/corridor101", R"({"position":{"x":1e300,"y":0}})", "admin",
       "application/json", 400, "bad_position"},
      {"distance 1e12", "PATCH", "/api/v1/world/connections/corridor101/corridor103", R"({"distance":1e12})", "admin",
       "application/json", 400, "bad_distance"},
      {"distance 0", "PATCH", "/api/v1/world/connections/corridor101/corridor103", R"({"distance":0})", "admin",
       "application/json", 409, "bad_distance"},
      {"patch not an object", "PATCH", "/api/v1/world/places/corridor101", "[1]", "admin", "application/json", 400,
       "wrong_type"},
      {"patch renames", "PATCH", "/api/v1/world/places/corridor101", R"({"name":"corridor999"})", "admin",
       "application/json", 400, "bad_value"},
      {"patch 10^5 deep", "PATCH", "/api/v1/world/places/corridor101", R"({"blocked":)" + deep_objects(100'000) + "}",
       "admin", "application/json", 400, "too_deep"},
      {"patch unknown element", "PATCH", "/api/v1/world/places/nowhere", R"({"blocked":true})", "admin",
       "application/json", 404, "not_found"},
      {"place with slash", "POST", "/api/v1/world/places", R"({"name":"x/y","type":"corridor","inside":"area1"})",
       "admin", "application/json", 400, "bad_name"},
      {"place with space", "POST", "/api/v1/world/places", R"({"name":"x y","type":"corridor","inside":"area1"})",
       "admin", "application/json", 400, "bad_name"},
      {"place type with slash", "POST", "/api/v1/world/places", R"({"name":"xy","type":"a/b","inside":"area1"})",
       "admin", "application/json", 400, "bad_name"},
      {"place exists", "POST", "/api/v1/world/places", R"({"name":"corridor101","type":"corridor","inside":"area1"})",
       "admin", "application/json", 409, "duplicate_id"},
      {"place inside two", "POST", "/api/v1/world/places",
       R"({"name":"xy","type":"corridor","inside":["area1","area2"]})", "admin", "application/json", 400,
       "inside_two_stems"},
      {"place 10^5 nested", "POST", "/api/v1/world/places",
       R"({"name":"xy","type":"corridor","inside":)" + deep_arrays(100'000) + "}", "admin", "application/json", 400,
       "too_deep"},
      {"world overflow", "PUT", "/api/v1/world", "1e999", "admin", "application/json", 400, "malformed_json"},
      {"world not an object", "PUT", "/api/v1/world", "[]", "admin", "application/json", 400, "wrong_type"},
      {"world without places", "PUT", "/api/v1/world", R"({"name":"w"})", "admin", "application/json", 400,
       "missing_field"},
      {"world deep with duplicate", "PUT", "/api/v1/world", deep_objects(150'000), "admin", "application/json", 400,
       "too_deep"},
      {"block expires negative", "POST", "/api/v1/world/places/corridor101/block", R"({"expires_in_s":-1})", "operator",
       "application/json", 400, "bad_value"},
      {"block expires a string", "POST", "/api/v1/world/places/corridor101/block", R"({"expires_in_s":"soon"})",
       "operator", "application/json", 400, "wrong_type"},
      {"block unknown field", "POST", "/api/v1/world/places/corridor101/block", R"({"until":5})", "operator",
       "application/json", 400, "unknown_field"},
      {"block unknown place", "POST", "/api/v1/world/places/nowhere/block", "", "operator", "application/json", 404,
       "not_found"},
      // ---- routing
      {"unknown route", "GET", "/api/v1/nothing", "", "viewer", "", 404, "not_found"},
      {"wrong method", "DELETE", "/api/v1/missions", "", "operator", "", 405, "method_not_allowed"},
      {"escaped slash to block", "POST", "/api/v1/world/places/corridor101%2Fblock", "", "operator", "application/json",
       405, "method_not_allowed"},
      {"escaped slash read", "GET", "/api/v1/world/places/corridor101%2Fblock", "", "viewer", "", 404, "not_found"},
      {"escaped NUL", "GET", "/api/v1/world/places/corridor101%00", "", "viewer", "", 404, "not_found"},
      {"unknown mission", "GET", "/api/v1/missions/nope", "", "viewer", "", 404, "not_found"},
      {"cancel unknown", "POST", "/api/v1/missions/nope/cancel", "", "operator", "application/json", 404, "not_found"},
      {"plan not a number", "GET", "/api/v1/plans/abc", "", "viewer", "", 404, "not_found"},
      {"plan overflow", "GET", "/api/v1/plans/99999999999999999999", "", "viewer", "", 404, "not_found"},
      {"limit 0", "GET", "/api/v1/missions?limit=0", "", "viewer", "", 400, "bad_value"},
      {"limit text", "GET", "/api/v1/missions?limit=abc", "", "viewer", "", 400, "bad_value"},
      {"offset negative", "GET", "/api/v1/missions?offset=-1", "", "viewer", "", 400, "bad_value"},
      {"bad status filter", "GET", "/api/v1/missions?status=bogus", "", "viewer", "", 400, "bad_value"},
      {"bad type filter", "GET", "/api/v1/missions?type=fly", "", "viewer", "", 400, "bad_value"},
      {"plain GET on a WebSocket route", "GET", "/ws/events", "", "viewer", "", 426, "upgrade_required"},
      {"unknown robot", "GET", "/api/v1/robots/robot9", "", "viewer", "", 404, "not_found"},
      // ---- content types
      {"form post pauses", "POST", "/api/v1/fleet/pause", "x=1", "operator", "application/x-www-form-urlencoded", 415,
       "unsupported_media_type"},
      {"text/plain pause", "POST", "/api/v1/fleet/pause", "", "operator", "text/plain", 415, "unsupported_media_type"},
      {"text/plain mission", "POST", m, goto_with(""), "operator", "text/plain", 415, "unsupported_media_type"},
      {"body without a type", "POST", m, goto_with(""), "operator", "", 415, "unsupported_media_type"},
      {"multipart world", "PUT", "/api/v1/world", "--x", "admin", "multipart/form-data", 415, "unsupported_media_type"},
      // ---- who may
      {"no token submits", "POST", m, goto_with(""), "none", "application/json", 401, "unauthorized"},
      {"bad token submits", "POST", m, goto_with(""), "bad", "application/json", 401, "unauthorized"},
      {"no token reads", "GET", m, "", "none", "", 401, "unauthorized"},
      {"no token pauses", "POST", "/api/v1/fleet/pause", "", "none", "application/json", 401, "unauthorized"},
      {"no token replaces the world", "PUT", "/api/v1/world", "{}", "none", "application/json", 401, "unauthorized"},
      {"viewer submits", "POST", m, goto_with(""), "viewer", "application/json", 403, "forbidden"},
      {"viewer pauses", "POST", "/api/v1/fleet/pause", "", "viewer", "application/json", 403, "forbidden"},
      {"viewer blocks", "POST", "/api/v1/world/places/corridor101/block", "", "viewer", "application/json", 403,
       "forbidden"},
      {"operator replaces the world", "PUT", "/api/v1/world", "{}", "operator", "application/json", 403, "forbidden"},
      {"operator edits a robot", "PATCH", "/api/v1/world/robots/robot1", R"({"speed":2})", "operator",
       "application/json", 403, "forbidden"},
      {"operator deletes a place", "DELETE", "/api/v1/world/places/corridor101", "", "operator", "", 403, "forbidden"},
      {"operator lists tokens", "GET", "/api/v1/tokens", "", "operator", "", 403, "forbidden"},
      {"operator issues a token", "POST", "/api/v1/tokens", R"({"name":"x","role":"admin"})", "operator",
       "application/json", 403, "forbidden"},
      {"robot token reads", "GET", m, "", "robot1", "", 403, "forbidden"},
      {"robot token submits", "POST", m, goto_with(""), "robot1", "application/json", 403, "forbidden"},
      {"token with slash", "POST", "/api/v1/tokens", R"({"name":"a/b","role":"viewer"})", "admin", "application/json",
       400, "bad_name"},
      {"token unknown role", "POST", "/api/v1/tokens", R"({"name":"t","role":"root"})", "admin", "application/json",
       400, "bad_value"},
      {"robot token without robot", "POST", "/api/v1/tokens", R"({"name":"t","role":"robot"})", "admin",
       "application/json", 400, "bad_value"},
      {"token exists", "POST", "/api/v1/tokens", R"({"name":"operator","role":"viewer"})", "admin", "application/json",
       409, "duplicate_id"},
      {"revoke unknown token", "DELETE", "/api/v1/tokens/nope", "", "admin", "", 404, "not_found"},
      {"revoke the last admin", "DELETE", "/api/v1/tokens/admin", "", "admin", "", 409, "last_admin"},
      // ---- browsers
      {"other origin pauses", "POST", "/api/v1/fleet/pause", "{}", "operator", "application/json", 403,
       "origin_not_allowed", "http://evil.example"},
      {"other origin submits", "POST", m, goto_with(""), "operator", "application/json", 403, "origin_not_allowed",
       "null"},
      {"other origin preflight", "OPTIONS", m, "", "none", "", 403, "origin_not_allowed", "http://evil.example"},
  };
}

std::vector<Frame> frame_cases() {
  return {
      {"number overflow", "1e999", "bad_json"},
      {"overflow in a field", R"({"type":"heartbeat","position":{"x":1e999,"y":1}})", "bad_json"},
      {"empty", "", "bad_json"},
      {"not JSON", "hello", "bad_json"},
      {"invalid JSON", "{\"type\":", "bad_json"},
      {"an array", "[]", "bad_message"},
      {"null", "null", "bad_message"},
      {"a string", "\"hello\"", "bad_message"},
      {"33 deep", deep_arrays(33), "too_deep"},
      {"20000 deep", deep_arrays(20'000), "too_deep"},
      {"duplicate key", R"({"type":"hello","robot":"robot1","robot":"robot2","protocol":1})", "duplicate_key"},
      {"no type", "{}", "bad_field"},
      {"type a number", R"({"type":5})", "bad_field"},
      {"unknown type", R"({"type":"teleport"})", "unknown_type"},
      {"hello for another robot", R"({"type":"hello","robot":"robot2","protocol":1})", "robot_mismatch"},
      {"protocol 4294967297", R"({"type":"hello","robot":"robot1","protocol":4294967297})", "bad_field"},
      {"protocol -1", R"({"type":"hello","robot":"robot1","protocol":-1})", "bad_field"},
      {"protocol 2", R"({"type":"hello","robot":"robot1","protocol":2})", "unsupported_protocol"},
      {"protocol a string", R"({"type":"hello","robot":"robot1","protocol":"1"})", "bad_field"},
      {"protocol fractional", R"({"type":"hello","robot":"robot1","protocol":1.5})", "bad_field"},
      {"hello without robot", R"({"type":"hello","protocol":1})", "bad_field"},
      {"position not an object", R"({"type":"heartbeat","position":"here"})", "bad_field"},
      {"position without y", R"({"type":"heartbeat","position":{"x":1}})", "bad_field"},
      {"started unknown action", R"({"type":"action_started","action_id":"999.0"})", "unknown_action"},
      {"started without id", R"({"type":"action_started"})", "bad_field"},
      {"completed unknown", R"({"type":"action_completed","action_id":"x"})", "unknown_action"},
      {"failed without reason", R"({"type":"action_failed","action_id":"999.0"})", "bad_field"},
      {"failed bogus reason", R"({"type":"action_failed","action_id":"999.0","reason":"bored"})", "bad_field"},
      {"blocked names nothing", R"({"type":"action_failed","action_id":"999.0","reason":"blocked"})", "bad_field"},
      {"blocked expires 0",
       R"({"type":"action_failed","action_id":"9.0","reason":"blocked","place":"corridor101","expires_in_s":0})",
       "bad_field"},
      {"blocked expires 1e9",
       R"({"type":"action_failed","action_id":"9.0","reason":"blocked","place":"corridor101","expires_in_s":1e9})",
       "bad_field"},
      {"other without message", R"({"type":"action_failed","action_id":"9.0","reason":"other"})", "bad_field"},
      {"breakdown with expiry", R"({"type":"action_failed","action_id":"9.0","reason":"breakdown","expires_in_s":5})",
       "bad_field"},
      {"connection not an object",
       R"({"type":"action_failed","action_id":"9.0","reason":"blocked","connection":"a-b"})", "bad_field"},
      {"binary frame", R"({"type":"heartbeat"})", "binary_frame", true},
  };
}

struct Live {
  TempDir dir;
  server::Config cfg;
  std::unique_ptr<TestDaemon> d;
  std::map<std::string, std::string> tokens;
  Live() {
    cfg = test_config(dir.file("f.db"), kIntersection);
    cfg.insecure_no_auth = false;
    cfg.tokens_file = dir.file("tokens.json");
    cfg.allowed_origins = {"https://ops.example"};
    d = std::make_unique<TestDaemon>(cfg);
    std::ifstream in(cfg.tokens_file + ".admin-token");
    std::getline(in, tokens["admin"]);
    auto admin = client("admin");
    for (auto [name, role, robot] :
         {std::tuple{"viewer", "viewer", ""}, {"operator", "operator", ""}, {"robot1", "robot", "robot1"}}) {
      json b = {{"name", name}, {"role", role}};
      if (*robot) b["robot"] = robot;
      tokens[name] = body(admin->post("/api/v1/tokens", b.dump()))["token"];
    }
    tokens["bad"] = std::string(64, 'f');
  }
  std::unique_ptr<api::HttpClient> client(const std::string& who) {
    auto c = std::make_unique<api::HttpClient>("127.0.0.1", d->port());
    if (tokens.count(who)) c->set_header("Authorization", "Bearer " + tokens[who]);
    return c;
  }
  /// What a refused request must not change.
  std::string state() {
    auto c = client("admin");
    return c->get("/api/v1/world").body + "|" + c->get("/api/v1/missions").body + "|" +
           body(c->get("/healthz")).dump() + "|" + c->get("/api/v1/tokens").body;
  }
};

TEST(Catalogue, EveryBadRequestAndFrameGetsItsErrorAndChangesNothing) {
  Live live;
  const auto cases = http_cases();
  const auto frames = frame_cases();
  ASSERT_GE(cases.size() + frames.size() + 4, 100u);
  const auto before = live.state();
  for (const auto& k : cases) {
    SCOPED_TRACE(k.name);
    auto c = live.client(k.token);
    if (!k.origin.empty()) c->set_header("Origin", k.origin);
    auto r = c->request(k.method, k.target, k.body, k.content_type);
    EXPECT_EQ(r.status, k.status) << k.name << ": " << r.body.substr(0, 300);
    std::string code;
    try {
      code = json::parse(r.body)["error"]["code"].get<std::string>();
    } catch (const std::exception&) {
      code = "(no JSON error)";
    }
    EXPECT_EQ(code, k.code) << k.name << ": " << r.body.substr(0, 300);
    EXPECT_EQ(live.client("none")->get("/healthz").status, 200) << "after " << k.name;
    EXPECT_EQ(live.state(), before) << "changed by " << k.name;
  }
  // raw HTTP the parser refuses
  for (const std::string& raw :
       {std::string("GARBAGE\r\n\r\n"), std::string("GET / HTTP/1.1\r\nHost: x\r\nContent-Length: -5\r\n\r\n"),
        "GET /healthz HTTP/1.1\r\nX: " + std::string(20'000, 'a') + "\r\n\r\n"}) {
    auto c = live.client("none");
    auto r = c->raw(raw);
    EXPECT_EQ(r.status, 400) << raw.substr(0, 40);
    EXPECT_EQ(live.client("none")->get("/healthz").status, 200);
  }
  {
    auto c = live.client("operator");
    auto r = c->post("/api/v1/missions", std::string(2 << 20, ' '));
    EXPECT_EQ(r.status, 413);
  }
  // robot frames, on robot1's own authenticated session
  auto ws = std::make_unique<api::WsClient>(
      "127.0.0.1", live.d->port(), "/ws/robots/robot1", 10s,
      std::map<std::string, std::string>{{"Authorization", "Bearer " + live.tokens["robot1"]}});
  ws->send(R"({"type":"hello","robot":"robot1","protocol":1})");
  ASSERT_TRUE(next_of(*ws, "welcome"));
  for (const auto& f : frames) {
    SCOPED_TRACE(f.name);
    if (f.binary) {
      ws->send_binary(f.text);
    } else {
      ws->send(f.text);
    }
    auto e = next_of(*ws, "error");
    ASSERT_TRUE(e) << f.name << ": no error (session closed: " << ws->closed() << ")";
    EXPECT_EQ((*e)["code"], f.code) << f.name << ": " << e->dump();
  }
  EXPECT_EQ(live.state(), before) << "changed by a frame";
  // upgrades that are refused
  auto upgrade = [&](const std::string& target, const std::string& who, const std::string& origin = {}) -> std::string {
    std::map<std::string, std::string> h;
    if (live.tokens.count(who)) h["Authorization"] = "Bearer " + live.tokens[who];
    if (!origin.empty()) h["Origin"] = origin;
    try {
      api::WsClient c("127.0.0.1", live.d->port(), target, 10s, h);
      return "open";
    } catch (const std::exception& e) {
      return e.what();
    }
  };
  EXPECT_NE(upgrade("/ws/robots/robot2", "robot1").find("403"), std::string::npos) << "another robot's token";
  EXPECT_NE(upgrade("/ws/robots/robot1", "none").find("401"), std::string::npos);
  EXPECT_NE(upgrade("/ws/robots/robot1", "admin").find("403"), std::string::npos);
  EXPECT_NE(upgrade("/ws/events", "robot1", "http://evil.example").find("403"), std::string::npos);
  EXPECT_NE(upgrade("/ws/nothing", "viewer").find("404"), std::string::npos);
  EXPECT_EQ(live.client("none")->get("/healthz").status, 200);
  EXPECT_EQ(live.state(), before);
  std::cout << "catalogue: " << cases.size() << " requests, 4 raw/oversized, " << frames.size()
            << " frames, 5 upgrades\n";
}

}  // namespace
}  // namespace fleetd::test
