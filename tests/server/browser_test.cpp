// Browser safety (issue 12, item 3): a page of another site can neither open a WebSocket to fleetd nor
// change anything with a form post or a fetch; CORS answers only the configured origins.
#include "server/harness.hpp"

#include <gtest/gtest.h>

namespace fleetd::test {
namespace {

const std::string kIntersection = source_path("config/worlds/intersection.json");
const std::string kOps = "https://ops.example:8443";

server::Config config(const TempDir& dir) {
  auto c = test_config(dir.file("f.db"), kIntersection);
  c.allowed_origins = {kOps};
  return c;
}

std::string code_of(const api::ClientResponse& r) { return body(r)["error"]["code"].get<std::string>(); }

TEST(Browser, WebSocketUpgradesFromOtherOriginsAreRefused) {
  TempDir dir;
  TestDaemon d(config(dir));
  auto upgrade = [&](const std::string& target, const std::string& origin) -> std::string {
    std::map<std::string, std::string> h;
    if (!origin.empty()) h["Origin"] = origin;
    try {
      api::WsClient ws("127.0.0.1", d.port(), target, 10s, h);
      return "open";
    } catch (const std::exception& e) {
      return e.what();
    }
  };
  for (const char* target : {"/ws/robots/robot1", "/ws/events"}) {
    auto refused = upgrade(target, "http://evil.example");
    EXPECT_NE(refused.find("403"), std::string::npos) << target << ": " << refused;
    EXPECT_NE(refused.find("origin_not_allowed"), std::string::npos) << refused;
    EXPECT_EQ(upgrade(target, kOps), "open") << target;
    EXPECT_EQ(upgrade(target, ""), "open") << target << ": robots send no Origin";
  }
  EXPECT_FALSE(body(d.client().get("/api/v1/robots/robot1"))["connected"]);
}

TEST(Browser, AFormPostChangesNothing) {
  TempDir dir;
  TestDaemon d(config(dir));
  auto c = d.client();
  // a cross-site form post paused the fleet
  auto r = c.request("POST", "/api/v1/fleet/pause", "x=1", "application/x-www-form-urlencoded");
  EXPECT_EQ(r.status, 415);
  EXPECT_EQ(code_of(r), "unsupported_media_type");
  r = c.request("POST", "/api/v1/fleet/pause", "", "text/plain");
  EXPECT_EQ(r.status, 415) << "the declared type counts even without a body";
  r = c.request("POST", "/api/v1/missions", R"({"type":"goto","place":"corridor401"})", "text/plain");
  EXPECT_EQ(r.status, 415);
  EXPECT_EQ(body(c.get("/healthz"))["paused"], false);
  EXPECT_EQ(body(c.get("/api/v1/missions"))["total"], 0);
}

TEST(Browser, MutationsFromOtherOriginsAreRefusedAndCorsIsForTheAllowedOnly) {
  TempDir dir;
  TestDaemon d(config(dir));
  auto evil = d.client();
  evil.set_header("Origin", "http://evil.example");
  auto r = evil.post("/api/v1/fleet/pause", "{}");
  EXPECT_EQ(r.status, 403);
  EXPECT_EQ(code_of(r), "origin_not_allowed");
  EXPECT_EQ(body(r)["error"]["field"], "Origin");
  EXPECT_EQ(body(evil.get("/healthz"))["paused"], false);
  EXPECT_EQ(evil.get("/healthz").header("access-control-allow-origin"), "") << "no CORS for others";
  r = evil.request("OPTIONS", "/api/v1/fleet/pause", "", "");
  EXPECT_EQ(r.status, 403);

  auto ops = d.client();
  ops.set_header("Origin", kOps);
  auto h = ops.get("/healthz");
  EXPECT_EQ(h.header("access-control-allow-origin"), kOps);
  EXPECT_EQ(h.header("vary"), "Origin");
  auto pre = ops.request("OPTIONS", "/api/v1/missions", "", "");
  EXPECT_EQ(pre.status, 204);
  EXPECT_NE(pre.header("access-control-allow-methods").find("POST"), std::string::npos);
  EXPECT_NE(pre.header("access-control-allow-headers").find("Authorization"), std::string::npos);
  EXPECT_EQ(pre.header("access-control-allow-origin"), kOps);
  r = ops.post("/api/v1/missions", R"({"type":"goto","place":"corridor401"})");
  EXPECT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(r.header("access-control-allow-origin"), kOps) << "also on an asynchronous route's answer";

  auto plain = d.client();  // no Origin: not a browser
  EXPECT_EQ(plain.post("/api/v1/fleet/pause").status, 200);
}

}  // namespace
}  // namespace fleetd::test
