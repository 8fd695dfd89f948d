// The WebSocket seam between the Beast transport and fleetd's protocols: a connection handle that any
// thread may send on (the transport serialises on the session's strand), and the callbacks of a session.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

namespace fleetd::api {

class WsConnection {
 public:
  virtual ~WsConnection() = default;
  /// Queues a text frame. Thread-safe. Returns false when the connection is closing or its bounded queue
  /// is full (the transport then closes it: a client that cannot keep up is dropped, not buffered forever).
  virtual bool send(std::string text) = 0;
  /// Sends a close frame with `code` (1000 normal, 1001 going away, 1008 policy) after queued frames.
  virtual void close(std::uint16_t code, std::string reason) = 0;
  [[nodiscard]] virtual std::uint64_t id() const = 0;
  [[nodiscard]] virtual std::string remote() const = 0;
};

struct WsHandlers {
  std::function<void(std::string_view text)> on_message;  // on the session's strand, one at a time
  std::function<void()> on_close;                         // once, after the last message
};

}  // namespace fleetd::api
