// fleetd assembled: store, worker pool, metrics, fleet service, router and HTTP server, started and stopped
// in the right order. main() and the integration tests both run this, so the tests exercise the daemon.
#pragma once

#include <fleetd/server/config.hpp>

#include <cstdint>
#include <memory>

namespace fleetd::api {
class Router;
class Metrics;
}  // namespace fleetd::api

namespace fleetd::server {

class Fleet;

class Daemon {
 public:
  explicit Daemon(Config config);
  ~Daemon();  // stop()
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  /// Opens the store, loads or imports the world, resumes, starts planning and listening.
  void start();
  /// Stops accepting, finishes or requeues the planning round, closes sockets with close frames, flushes
  /// and closes the store. Idempotent.
  void stop();

  [[nodiscard]] std::uint16_t port() const;
  [[nodiscard]] Fleet& fleet();
  [[nodiscard]] const api::Router& router() const;
  [[nodiscard]] api::Metrics& metrics();

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace fleetd::server
