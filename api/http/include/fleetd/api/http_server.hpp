// The HTTP/1.1 + WebSocket server (Boost.Beast over Asio, after Beast's advanced server example): a listener,
// one HTTP session per connection and one WebSocket session per upgrade, each on its own strand, with a
// body limit, read timeouts, a message size limit and a bounded write queue. Beast stays inside the .cpp.
#pragma once

#include <fleetd/api/http.hpp>
#include <fleetd/api/router.hpp>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace fleetd::api {

struct ServerOptions {
  std::string address = "127.0.0.1";
  std::uint16_t port = 0;   // 0: an ephemeral port (read it back with port())
  std::size_t threads = 1;  // I/O threads
  /// Threads that run the routes' handlers (0: the I/O threads run them). A handler may wait for shared
  /// state (fleetd's kernel loop); on a handler thread that wait holds up no socket.
  std::size_t handler_threads = 2;
  std::size_t body_limit = 1 << 20;                 // bytes; larger bodies get 413
  std::chrono::milliseconds read_timeout{30'000};   // a request (headers and body) must arrive within this
  std::size_t ws_message_limit = 64 * 1024;         // bytes per WebSocket message
  std::size_t ws_queue_limit = 4096;                // frames queued for one client before it is dropped
  std::chrono::milliseconds shutdown_grace{3'000};  // time for close handshakes at stop()
  /// TLS: with a certificate (PEM, the server's first, then any intermediates) and its private key (PEM), the
  /// listener speaks HTTPS and WSS only (TLS 1.2 or later); a client that does not start a TLS handshake is
  /// answered 400 `tls_required` in plain text and closed. Empty: plain HTTP and WS. Both or neither.
  std::string tls_cert_file;
  std::string tls_key_file;
  /// Told about an exception that escaped a handler (the session it came from is closed; the server runs on).
  std::function<void(const std::string&)> on_error;
};

/// Called after every HTTP response: the request, the matched route pattern, status and handling time.
using RequestObserver = std::function<void(const Request&, const std::string& route, int status, double seconds)>;

class HttpServer {
 public:
  HttpServer(ServerOptions options, const Router& router, RequestObserver observer = {});
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  /// Binds, listens and starts the I/O threads. Throws std::system_error when the address cannot be bound,
  /// std::runtime_error when the TLS certificate or key cannot be read or do not match.
  void start();
  /// Stops accepting, sends WebSocket close frames (1001 going away), closes HTTP connections, waits up to
  /// shutdown_grace for the handshakes, then joins the threads. Idempotent.
  void stop();

  [[nodiscard]] std::uint16_t port() const;
  [[nodiscard]] std::size_t connection_count() const;

  struct Impl;  // public only so that the sessions in the .cpp can name it

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace fleetd::api
