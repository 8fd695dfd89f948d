// Small blocking HTTP and WebSocket clients over Beast, for tests, fleetctl and fleetsim. The WebSocket
// client reads on its own I/O thread and queues messages, so receive() can wait with a timeout. Both speak
// TLS (https, wss) when given ClientTls{.enabled = true}; OpenSSL stays inside the .cpp.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>

namespace fleetd::api {

struct ClientResponse {
  int status = 0;
  std::string body;
  std::map<std::string, std::string> headers;  // names lower case
  [[nodiscard]] std::string header(const std::string& lower_name) const;
};

/// TLS for a client. The server's certificate must chain to `ca_file` (PEM: a CA, or the server's
/// self-signed certificate itself), or to the system's CAs when `ca_file` is empty, and must name the host
/// (DNS name or IP address). `insecure` checks nothing (self-signed certificates in experiments only).
struct ClientTls {
  bool enabled = false;
  std::string ca_file;
  bool insecure = false;
};

class HttpClient {
 public:
  /// Connects (keep-alive; with TLS, also the handshake). Every call below is bounded by `timeout`; a timeout
  /// throws std::runtime_error, as does a TLS handshake that fails ("tls handshake: certificate verify failed").
  HttpClient(const std::string& host, std::uint16_t port, std::chrono::milliseconds timeout = std::chrono::seconds(10),
             const ClientTls& tls = {});
  ~HttpClient();
  HttpClient(const HttpClient&) = delete;
  HttpClient& operator=(const HttpClient&) = delete;

  ClientResponse request(const std::string& method, const std::string& target, const std::string& body = {},
                         const std::string& content_type = "application/json");
  ClientResponse get(const std::string& target) { return request("GET", target); }
  ClientResponse post(const std::string& target, const std::string& body = {}) { return request("POST", target, body); }
  /// A header sent with every later request (an empty value removes it): Authorization, Origin.
  void set_header(const std::string& name, const std::string& value);
  /// Writes `bytes` as they are and reads one response (malformed or oversized requests in tests).
  ClientResponse raw(const std::string& bytes);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class WsClient {
 public:
  /// Connects and performs the handshake on `target`; throws std::runtime_error with the HTTP status
  /// (e.g. "websocket handshake: 404") when the server refuses.
  WsClient(const std::string& host, std::uint16_t port, const std::string& target,
           std::chrono::milliseconds timeout = std::chrono::seconds(10),
           const std::map<std::string, std::string>& headers = {}, const ClientTls& tls = {});
  ~WsClient();
  WsClient(const WsClient&) = delete;
  WsClient& operator=(const WsClient&) = delete;

  void send(const std::string& text);
  /// A binary frame (fleetd refuses them; for tests).
  void send_binary(const std::string& bytes);
  /// The next message, or nullopt on timeout or once the connection is closed and drained.
  std::optional<std::string> receive(std::chrono::milliseconds timeout);
  /// Sends a close frame and waits (bounded) for the server's.
  void close();
  [[nodiscard]] bool closed() const;
  /// The close code the server sent (1001 at shutdown), 0 if none yet.
  [[nodiscard]] int close_code() const;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace fleetd::api
