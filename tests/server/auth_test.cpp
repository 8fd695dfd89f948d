// Who may do what (issue 12, item 1): bearer tokens with roles, robot tokens bound to their robot, hashes
// (never tokens) in the tokens file, 401/403 in the JSON error shape and counted in /metrics.
#include "server/harness.hpp"

#include <fleetd/api/router.hpp>

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

namespace fleetd::test {
namespace {

const std::string kIntersection = source_path("config/worlds/intersection.json");

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct AuthDaemon {
  TempDir dir;
  server::Config cfg;
  std::unique_ptr<TestDaemon> d;
  std::string admin;
  AuthDaemon() {
    cfg = test_config(dir.file("f.db"), kIntersection);
    cfg.insecure_no_auth = false;
    cfg.tokens_file = dir.file("tokens.json");
    d = std::make_unique<TestDaemon>(cfg);
    admin = read_file(cfg.tokens_file + ".admin-token");
    while (!admin.empty() && admin.back() == '\n') admin.pop_back();
  }
  std::unique_ptr<api::HttpClient> client(const std::string& token) const {
    auto c = std::make_unique<api::HttpClient>("127.0.0.1", d->port());
    if (!token.empty()) c->set_header("Authorization", "Bearer " + token);
    return c;
  }
  std::string issue(const std::string& name, const std::string& role, const std::string& robot = {}) const {
    json b = {{"name", name}, {"role", role}};
    if (!robot.empty()) b["robot"] = robot;
    auto r = client(admin)->post("/api/v1/tokens", b.dump());
    EXPECT_EQ(r.status, 201) << r.body;
    return body(r)["token"].get<std::string>();
  }
  std::string upgrade(const std::string& target, const std::string& token) const {
    std::map<std::string, std::string> h;
    if (!token.empty()) h["Authorization"] = "Bearer " + token;
    try {
      api::WsClient ws("127.0.0.1", d->port(), target, 10s, h);
      return "open";
    } catch (const std::exception& e) {
      return e.what();
    }
  }
};

std::string code_of(const api::ClientResponse& r) { return body(r)["error"]["code"].get<std::string>(); }

TEST(Auth, EveryMutationWithoutAValidTokenIsRefused) {
  AuthDaemon a;
  ASSERT_EQ(a.admin.size(), 64u) << "the bootstrap admin token";
  auto anon = a.client("");
  EXPECT_EQ(anon->get("/healthz").status, 200) << "liveness stays open";
  struct Call {
    const char* method;
    const char* target;
    const char* body;
  };
  const Call calls[] = {
      {"POST", "/api/v1/missions", R"({"type":"goto","place":"corridor401"})"},
      {"POST", "/api/v1/missions/x/cancel", ""},
      {"PUT", "/api/v1/world", "{}"},
      {"POST", "/api/v1/fleet/pause", ""},
      {"POST", "/api/v1/world/places/corridor101/block", ""},
      {"PATCH", "/api/v1/world/robots/robot1", R"({"speed":2})"},
      {"DELETE", "/api/v1/world/places/corridor101", ""},
      {"POST", "/api/v1/plans/replan", ""},
      {"GET", "/api/v1/missions", ""},
      {"GET", "/metrics", ""},
  };
  for (const auto& c : calls) {
    for (const std::string& token : std::vector<std::string>{"", "not-a-token", a.admin + "x"}) {
      auto cl = a.client(token);
      auto r = cl->request(c.method, c.target, c.body);
      EXPECT_EQ(r.status, 401) << c.method << " " << c.target << " with '" << token << "': " << r.body;
      EXPECT_EQ(code_of(r), "unauthorized");
      EXPECT_EQ(r.header("www-authenticate"), "Bearer");
    }
  }
  auto admin = a.client(a.admin);
  EXPECT_EQ(body(admin->get("/healthz"))["paused"], false);
  EXPECT_EQ(body(admin->get("/api/v1/missions"))["total"], 0);
  EXPECT_EQ(body(admin->get("/api/v1/world/places/corridor101")).value("blocked", false), false);
  EXPECT_NE(admin->get("/metrics").body.find("fleetd_auth_refusals_total{status=\"401\"} 30"), std::string::npos)
      << admin->get("/metrics").body.substr(0, 4000);
}

TEST(Auth, RolesDecideWhatATokenMayDo) {
  AuthDaemon a;
  auto viewer = a.client(a.issue("dash", "viewer"));
  auto op = a.client(a.issue("ops", "operator"));
  auto admin = a.client(a.admin);
  EXPECT_EQ(viewer->get("/api/v1/missions").status, 200);
  EXPECT_EQ(viewer->get("/api/v1/world").status, 200);
  auto r = viewer->post("/api/v1/missions", R"({"type":"goto","place":"corridor401"})");
  EXPECT_EQ(r.status, 403);
  EXPECT_EQ(code_of(r), "forbidden");
  EXPECT_NE(body(r)["error"]["message"].get<std::string>().find("needs operator"), std::string::npos) << r.body;
  EXPECT_EQ(op->post("/api/v1/missions", R"({"id":"m","type":"goto","place":"corridor401"})").status, 201);
  EXPECT_EQ(op->post("/api/v1/missions/m/cancel").status, 200);
  EXPECT_EQ(op->post("/api/v1/world/places/corridor101/block").status, 200) << "blocks are the operator's";
  EXPECT_EQ(op->request("PATCH", "/api/v1/world/robots/robot1", R"({"speed":2})").status, 403)
      << "edits are the admin's";
  EXPECT_EQ(op->get("/api/v1/tokens").status, 403);
  // the world is edited only between plans: the round that m's submission started may still be running
  // (under a sanitizer, on a loaded machine), so wait for fleetd to be idle first
  EXPECT_TRUE(wait_until(
      [&] {
        const auto h = body(admin->get("/healthz"));
        return h["planning"] == false && h["plan_open"] == false && h["replanning"] == false && h["queued"] == 0;
      },
      60s))
      << admin->get("/healthz").body;
  EXPECT_EQ(admin->request("PATCH", "/api/v1/world/robots/robot1", R"({"speed":2})").status, 200);
  EXPECT_EQ(a.upgrade("/ws/events", "dash-not-a-token").find("401") != std::string::npos, true);
  auto events_token = a.issue("wall", "viewer");
  EXPECT_EQ(a.upgrade("/ws/events", events_token), "open");
  EXPECT_NE(a.upgrade("/ws/events", "").find("401"), std::string::npos);
  EXPECT_NE(admin->get("/metrics").body.find("fleetd_auth_refusals_total{status=\"403\"}"), std::string::npos);
}

TEST(Auth, ARobotConnectsAsItselfOnly) {
  AuthDaemon a;
  const auto r1 = a.issue("robot1", "robot", "robot1");
  EXPECT_EQ(a.upgrade("/ws/robots/robot1", r1), "open");
  auto other = a.upgrade("/ws/robots/robot2", r1);  // an impostor took over robot2's session before
  EXPECT_NE(other.find("403"), std::string::npos) << other;
  EXPECT_NE(other.find("robot1"), std::string::npos) << other;
  EXPECT_NE(a.upgrade("/ws/robots/robot1", "").find("401"), std::string::npos);
  EXPECT_NE(a.upgrade("/ws/robots/robot1", a.admin).find("403"), std::string::npos) << "not even an admin token";
  EXPECT_EQ(a.client(r1)->get("/api/v1/missions").status, 403) << "a robot token is for its session only";
}

TEST(Auth, TokensAreStoredHashedRevokedAtOnceAndSurviveARestart) {
  AuthDaemon a;
  const auto t = a.issue("ops", "operator");
  const auto file = read_file(a.cfg.tokens_file);
  EXPECT_EQ(file.find(t), std::string::npos) << "no token in the file";
  EXPECT_EQ(file.find(a.admin), std::string::npos);
  EXPECT_NE(file.find("\"ops\""), std::string::npos);
  auto admin = a.client(a.admin);
  auto list = body(admin->get("/api/v1/tokens"));
  EXPECT_EQ(list["tokens"].size(), 2u);
  EXPECT_EQ(list.dump().find("hash"), std::string::npos);
  auto r = admin->post("/api/v1/tokens", R"({"name":"ops","role":"viewer"})");
  EXPECT_EQ(r.status, 409);
  r = admin->post("/api/v1/tokens", R"({"name":"a/b","role":"viewer"})");
  EXPECT_EQ(code_of(r), "bad_name");
  r = admin->post("/api/v1/tokens", R"({"name":"r","role":"robot"})");
  EXPECT_EQ(body(r)["error"]["field"], "robot");
  EXPECT_EQ(admin->request("DELETE", "/api/v1/tokens/admin").status, 409) << "the last admin token stays";

  a.d->stop();
  a.d->start();
  EXPECT_EQ(a.client(t)->get("/api/v1/missions").status, 200) << "the hashes were kept";
  EXPECT_EQ(a.client(a.admin)->request("DELETE", "/api/v1/tokens/ops").status, 204);
  EXPECT_EQ(a.client(t)->get("/api/v1/missions").status, 401) << "revoked at once";
}

TEST(Auth, TheRoleTableCoversEveryRoute) {
  using api::Method;
  using api::Role;
  EXPECT_EQ(api::Router::needed_role(Method::get, "/healthz"), std::nullopt);
  EXPECT_EQ(api::Router::needed_role(Method::get, "/ws/robots/{robot_id}"), Role::robot);
  EXPECT_EQ(api::Router::needed_role(Method::get, "/ws/events"), Role::viewer);
  EXPECT_EQ(api::Router::needed_role(Method::put, "/api/v1/world"), Role::admin);
  EXPECT_EQ(api::Router::needed_role(Method::post, "/api/v1/world/places/{name}/block"), Role::operator_);
  EXPECT_EQ(api::Router::needed_role(Method::post, "/api/v1/missions"), Role::operator_);
  EXPECT_EQ(api::Router::needed_role(Method::get, "/api/v1/tokens"), Role::admin);
  EXPECT_TRUE(api::role_covers(Role::admin, Role::viewer));
  EXPECT_FALSE(api::role_covers(Role::viewer, Role::operator_));
  EXPECT_FALSE(api::role_covers(Role::admin, Role::robot));
  EXPECT_FALSE(api::role_covers(Role::robot, Role::viewer));
}

}  // namespace
}  // namespace fleetd::test
