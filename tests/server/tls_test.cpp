// TLS (issue 12, item 2): with a certificate and key in the config, fleetd's one port speaks HTTPS and WSS
// only. Each test makes its own self-signed certificate (tests/server/test_cert.hpp) and runs fleetd with
// authentication on, on 127.0.0.1 and a port the system picks.
#include "server/harness.hpp"
#include "server/test_cert.hpp"

#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <fstream>
#include <sstream>

namespace fleetd::test {
namespace {

const std::string kIntersection = source_path("config/worlds/intersection.json");

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream ss;
  ss << in.rdbuf();
  auto s = ss.str();
  while (!s.empty() && s.back() == '\n') s.pop_back();
  return s;
}

struct TlsDaemon {
  TempDir dir;
  server::Config cfg;
  std::unique_ptr<TestDaemon> d;
  std::string admin;
  api::ClientTls tls;

  explicit TlsDaemon(std::int64_t read_timeout_ms = 30'000) {
    write_self_signed(dir.file("cert.pem"), dir.file("key.pem"));
    cfg = test_config(dir.file("f.db"), kIntersection);
    cfg.insecure_no_auth = false;
    cfg.tokens_file = dir.file("tokens.json");
    cfg.tls_cert_file = dir.file("cert.pem");
    cfg.tls_key_file = dir.file("key.pem");
    cfg.read_timeout_ms = read_timeout_ms;
    d = std::make_unique<TestDaemon>(cfg);
    admin = read_file(cfg.tokens_file + ".admin-token");
    tls.enabled = true;
    tls.ca_file = dir.file("cert.pem");  // the self-signed certificate is its own CA
  }
  [[nodiscard]] std::unique_ptr<api::HttpClient> https(const std::string& token) const {
    auto c = std::make_unique<api::HttpClient>("127.0.0.1", d->port(), 10s, tls);
    if (!token.empty()) c->set_header("Authorization", "Bearer " + token);
    return c;
  }
  [[nodiscard]] std::string issue(const std::string& name, const std::string& role,
                                  const std::string& robot = {}) const {
    json b = {{"name", name}, {"role", role}};
    if (!robot.empty()) b["robot"] = robot;
    auto r = https(admin)->post("/api/v1/tokens", b.dump());
    EXPECT_EQ(r.status, 201) << r.body;
    return body(r)["token"].get<std::string>();
  }
  [[nodiscard]] bool alive() const { return https("")->get("/healthz").status == 200; }
};

TEST(Tls, RestOverHttpsWorksWithTheTokenAndStillNeedsIt) {
  TlsDaemon t;
  ASSERT_EQ(t.admin.size(), 64u);
  EXPECT_EQ(t.https("")->get("/api/v1/world").status, 401) << "TLS does not replace the token";
  auto c = t.https(t.admin);
  auto w = c->get("/api/v1/world");
  ASSERT_EQ(w.status, 200) << w.body;
  EXPECT_TRUE(body(w).contains("places"));
  auto r = c->post("/api/v1/missions", R"({"id":"m1","type":"goto","robot":"robot1","place":"corridor503"})");
  EXPECT_EQ(r.status / 100, 2) << r.body;
  EXPECT_EQ(c->get("/api/v1/missions/m1").status, 200) << "the keep-alive connection carries on over TLS";
}

TEST(Tls, ARobotSessionRunsOverWss) {
  TlsDaemon t;
  const auto token = t.issue("robot1", "robot", "robot1");
  api::WsClient ws("127.0.0.1", t.d->port(), "/ws/robots/robot1", 10s, {{"Authorization", "Bearer " + token}}, t.tls);
  ws.send(json{{"type", "hello"}, {"robot", "robot1"}, {"protocol", 1}}.dump());
  auto welcome = next_of(ws, "welcome");
  ASSERT_TRUE(welcome) << "no welcome over wss";
  EXPECT_EQ((*welcome)["robot"], "robot1");
  ws.send(json{{"type", "heartbeat"}}.dump());
  auto robots = body(t.https(t.admin)->get("/api/v1/robots"));
  EXPECT_FALSE(robots.empty());
  // the event stream too (viewer)
  api::WsClient events("127.0.0.1", t.d->port(), "/ws/events", 10s, {{"Authorization", "Bearer " + t.admin}}, t.tls);
  EXPECT_TRUE(next_of(events, "snapshot"));
}

TEST(Tls, PlainHttpOnTheTlsPortIsRefusedCleanlyAndTheDaemonCarriesOn) {
  TlsDaemon t;
  {
    api::HttpClient plain("127.0.0.1", t.d->port());
    auto r = plain.get("/healthz");
    EXPECT_EQ(r.status, 400);
    EXPECT_EQ(body(r)["error"]["code"], "tls_required") << r.body;
  }
  try {
    api::WsClient ws("127.0.0.1", t.d->port(), "/ws/events", 10s, {{"Authorization", "Bearer " + t.admin}});
    ADD_FAILURE() << "a ws:// upgrade on the TLS port was accepted";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("400"), std::string::npos) << e.what();
  }
  {
    // garbage that is neither HTTP nor TLS
    api::HttpClient raw("127.0.0.1", t.d->port());
    try {
      auto r = raw.raw(std::string("\x16\x03\x01\x00\x05hello", 10) + std::string(64, '\xff'));
      EXPECT_NE(r.status, 200);
    } catch (const std::exception&) {
      // closed without an answer: a failed handshake
    }
  }
  EXPECT_TRUE(t.alive());
  EXPECT_EQ(t.https(t.admin)->get("/api/v1/world").status, 200);
}

/// Connects a raw TCP socket, sends `bytes`, and says whether the server closed it (recv 0 or reset)
/// within the guard; false if the guard passed with the connection still open.
bool closed_by_server(std::uint16_t port, const std::string& bytes, std::chrono::seconds guard) {
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return false;
  }
  if (!bytes.empty()) (void)::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
  timeval tv{static_cast<time_t>(guard.count()), 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  char buf[256];
  bool closed = false;
  for (;;) {
    auto n = ::recv(fd, buf, sizeof buf, 0);
    if (n > 0) continue;  // an alert, then the end
    closed = n == 0 || errno == ECONNRESET;
    break;
  }
  ::close(fd);
  return closed;
}

TEST(Tls, AHandshakeThatNeverFinishesIsClosedByTheReadTimeout) {
  TlsDaemon t(300);  // read_timeout_ms: the sweep closes what has not finished within it
  const auto port = t.d->port();
  EXPECT_TRUE(closed_by_server(port, "", 20s)) << "a client that sends nothing";
  // the first bytes of a ClientHello (record header and the start of the handshake), then silence
  EXPECT_TRUE(closed_by_server(port, std::string("\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03", 11), 20s))
      << "a ClientHello that never ends";
  EXPECT_TRUE(t.alive());
}

TEST(Tls, TheClientChecksTheCertificate) {
  TlsDaemon t;
  // another self-signed certificate: not the server's, so the handshake fails verification
  write_self_signed(t.dir.file("other.pem"), t.dir.file("other-key.pem"), 2);
  api::ClientTls wrong = t.tls;
  wrong.ca_file = t.dir.file("other.pem");
  try {
    api::HttpClient c("127.0.0.1", t.d->port(), 10s, wrong);
    ADD_FAILURE() << "a certificate from an untrusted issuer was accepted";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("tls handshake"), std::string::npos) << e.what();
  }
  api::ClientTls insecure = wrong;
  insecure.insecure = true;
  api::HttpClient c("127.0.0.1", t.d->port(), 10s, insecure);
  EXPECT_EQ(c.get("/healthz").status, 200) << "--tls-insecure checks nothing";
  EXPECT_TRUE(t.alive());
}

TEST(Tls, ConfigPathsAreRelativeToTheConfigFileAndComeInPairs) {
  TempDir dir;
  {
    std::ofstream out(dir.file("fleetd.json"));
    out << R"({"tls_cert_file": "certs/fleetd.pem", "tls_key_file": "/etc/fleetd/key.pem"})";
  }
  server::Config c;
  server::apply_file(c, dir.file("fleetd.json"));
  EXPECT_EQ(c.tls_cert_file, (dir.path / "certs/fleetd.pem").lexically_normal().string());
  EXPECT_EQ(c.tls_key_file, "/etc/fleetd/key.pem") << "absolute paths stay";
  server::Config env;
  server::apply_env(env, [](const char* name) -> const char* {
    return std::string(name) == "FLEETD_TLS_CERT_FILE" ? "cert.pem" : nullptr;
  });
  EXPECT_EQ(env.tls_cert_file, "cert.pem") << "from the environment: relative to the working directory";
  EXPECT_THROW(server::validate(env), server::ConfigError) << "a certificate without its key";
}

TEST(Tls, AKeyThatDoesNotMatchTheCertificateStopsTheStart) {
  TempDir dir;
  write_self_signed(dir.file("a.pem"), dir.file("a-key.pem"), 1);
  write_self_signed(dir.file("b.pem"), dir.file("b-key.pem"), 2);
  auto cfg = test_config(dir.file("f.db"), kIntersection);
  cfg.tls_cert_file = dir.file("a.pem");
  cfg.tls_key_file = dir.file("b-key.pem");
  server::setup_logging(cfg.log_level, "text");
  server::Daemon d(cfg);
  try {
    d.start();
    ADD_FAILURE() << "fleetd started with a key that is not the certificate's";
  } catch (const std::exception& e) {
    // OpenSSL finds it when the key is loaded: "TLS key 'b-key.pem': key values mismatch (x509 ...)"
    EXPECT_NE(std::string(e.what()).find("TLS key"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("mismatch"), std::string::npos) << e.what();
  }
  cfg.tls_key_file = dir.file("missing.pem");
  server::Daemon d2(cfg);
  EXPECT_THROW(d2.start(), std::exception);
}

}  // namespace
}  // namespace fleetd::test
