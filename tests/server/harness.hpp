// Test harness for fleetd integration tests: a real Daemon on 127.0.0.1:0 with a temporary database,
// blocking HTTP/WebSocket clients, scripted robots, and bounded waits.
#pragma once

#include <fleetd/api/http_client.hpp>
#include <fleetd/server/config.hpp>
#include <fleetd/server/daemon.hpp>
#include <fleetd/server/fleet.hpp>
#include <fleetd/server/logging.hpp>

#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <thread>

namespace fleetd::test {

using nlohmann::json;
using namespace std::chrono_literals;

inline std::string source_path(const std::string& rel) { return std::string(FLEETD_SOURCE_DIR) + "/" + rel; }

struct TempDir {
  std::filesystem::path path;
  TempDir() {
    std::random_device rd;
    path = std::filesystem::temp_directory_path() / ("fleetd-test-" + std::to_string(rd()) + std::to_string(rd()));
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  [[nodiscard]] std::string file(const std::string& name) const { return (path / name).string(); }
};

inline server::Config test_config(const std::string& db, const std::string& world_file) {
  server::Config c;
  c.listen_address = "127.0.0.1";
  c.port = 0;
  c.db_path = db;
  c.world_file = world_file;
  c.worker_threads = 2;
  c.batch_window_ms = 5;
  c.heartbeat_timeout_ms = 60'000;
  c.insecure_no_auth = true;  // on loopback; tests/server/auth_test.cpp turns it on
  c.log_level = std::getenv("FLEETD_TEST_LOG") ? std::getenv("FLEETD_TEST_LOG") : "warn";
  return c;
}

/// Polls `pred` every 5 ms for at most `timeout`.
inline bool wait_until(const std::function<bool()>& pred, std::chrono::milliseconds timeout = 10s) {
  auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(5ms);
  }
  return pred();
}

struct TestDaemon {
  server::Config config;
  std::unique_ptr<server::Daemon> daemon;

  explicit TestDaemon(server::Config c) : config(std::move(c)) {
    server::setup_logging(config.log_level, "text");
    start();
  }
  ~TestDaemon() { stop(); }
  void start() {
    daemon = std::make_unique<server::Daemon>(config);
    daemon->start();
  }
  void stop() {
    if (daemon) daemon->stop();
    daemon.reset();
  }
  [[nodiscard]] std::uint16_t port() const { return daemon->port(); }
  [[nodiscard]] api::HttpClient client() const { return api::HttpClient("127.0.0.1", port()); }
  [[nodiscard]] std::unique_ptr<api::WsClient> ws(const std::string& target) const {
    return std::make_unique<api::WsClient>("127.0.0.1", port(), target);
  }
};

inline json body(const api::ClientResponse& r) { return json::parse(r.body); }

/// One robot's actions in a plan (API 1.2: `robots` is [{robot, actions}]); an empty array when it has none.
inline json plan_actions(const json& plan, const std::string& robot) {
  for (const auto& r : plan.at("robots"))
    if (r.at("robot") == robot) return r.at("actions");
  return json::array();
}

/// Reads messages until one of `type` arrives (others are handed to `other` if set), bounded by `timeout`.
inline std::optional<json> next_of(api::WsClient& ws, const std::string& type, std::chrono::milliseconds timeout = 10s,
                                   const std::function<void(const json&)>& other = {}) {
  auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
    auto m = ws.receive(std::max(left, 1ms));
    if (!m) return std::nullopt;
    auto j = json::parse(*m);
    if (j.value("type", "") == type) return j;
    if (other) other(j);
  }
  return std::nullopt;
}

/// A scripted robot: says hello, then for every action it is given reports started, waits `delay`, and
/// reports completed. Runs on its own thread until stopped; bounded by the WebSocket receive timeouts.
class ScriptedRobot {
 public:
  using Hook = std::function<void(const std::string& robot, const json& msg)>;
  /// on_message: every message as it arrives; before_complete: an action, just before its completion is sent.
  ScriptedRobot(const TestDaemon& d, std::string name, std::chrono::milliseconds delay, Hook on_message = {},
                Hook before_complete = {})
      : name_(std::move(name)), delay_(delay), on_message_(std::move(on_message)),
        before_complete_(std::move(before_complete)) {
    ws_ = d.ws("/ws/robots/" + name_);
    ws_->send(json{{"type", "hello"}, {"robot", name_}, {"protocol", 1}}.dump());
    thread_ = std::thread([this] { run(); });
  }
  ~ScriptedRobot() { stop(); }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    if (ws_) ws_->close();
  }
  [[nodiscard]] int completed() const { return completed_; }
  [[nodiscard]] bool welcomed() const { return welcomed_; }

 private:
  void run() {
    while (!stop_) {
      auto m = ws_->receive(20ms);
      if (!m) {
        if (ws_->closed()) return;
        continue;
      }
      auto j = json::parse(*m);
      if (on_message_) on_message_(name_, j);
      auto type = j.value("type", "");
      if (type == "welcome") welcomed_ = true;
      if (type != "action") continue;
      auto id = j["id"].get<std::string>();
      ws_->send(json{{"type", "action_started"}, {"action_id", id}}.dump());
      std::this_thread::sleep_for(delay_);
      if (before_complete_) before_complete_(name_, j);
      ws_->send(json{{"type", "action_completed"}, {"action_id", id}}.dump());
      ++completed_;
    }
  }
  std::string name_;
  std::chrono::milliseconds delay_;
  Hook on_message_, before_complete_;
  std::unique_ptr<api::WsClient> ws_;
  std::thread thread_;
  std::atomic<bool> stop_{false}, welcomed_{false};
  std::atomic<int> completed_{0};
};

}  // namespace fleetd::test
