// The robot WebSocket protocol, version 1 (docs/robot-protocol.md, schemas in docs/schemas/): the
// messages a robot sends, parsed strictly, and the messages the server sends, built as JSON text.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace fleetd::api::robot {

inline constexpr int kProtocolVersion = 1;

// ---- robot -> server
struct Hello {
  std::string robot;
  int protocol = 0;
  std::string place;  // where the robot says it is (may be empty)
};
struct Heartbeat {
  std::string place;           // current leaf place (may be empty)
  std::optional<double> x, y;  // metric position, if the robot knows it
};
struct ActionStarted {
  std::string action_id;
};
struct ActionCompleted {
  std::string action_id;
};
enum class FailureReason { blocked, breakdown, other };
[[nodiscard]] std::string_view to_string(FailureReason r);
struct ActionFailed {
  std::string action_id;
  FailureReason reason = FailureReason::other;
  std::string connection_from, connection_to;  // blocked: the connection, or
  std::string place;                           // blocked: the place
  std::optional<double> expires_in_s;          // blocked: the obstruction should clear after this long
  std::string message;                         // free text (required for "other")
};
using Inbound = std::variant<Hello, Heartbeat, ActionStarted, ActionCompleted, ActionFailed>;

/// A message that breaks the protocol: `code` is bad_json, bad_message, unknown_type or bad_field.
class ProtocolError : public std::runtime_error {
 public:
  ProtocolError(std::string code, const std::string& message, std::string field = {})
      : std::runtime_error(message), code_(std::move(code)), field_(std::move(field)) {}
  [[nodiscard]] const std::string& code() const { return code_; }
  [[nodiscard]] const std::string& field() const { return field_; }

 private:
  std::string code_, field_;
};

[[nodiscard]] Inbound parse(std::string_view text);
[[nodiscard]] std::string_view type_name(const Inbound& m);

// ---- server -> robot
struct ActionOut {
  std::string id;    // "<plan>.<index>", unique per plan
  std::string type;  // goto_place, pick_up, drop_off, charge, surveil, meet, guide, visit, complete
  std::string from, place, object;
  std::int64_t planned_start_ms = 0;  // on the plan's timeline
  std::int64_t duration_ms = 0;
  std::string mission;  // mission id, empty for pure moves
  std::string state;    // released | started: in a welcome's actions (empty: not written)
};

[[nodiscard]] nlohmann::json action_json(const ActionOut& a);
[[nodiscard]] std::string welcome(const std::string& robot, const std::string& place, const std::string& status,
                                  std::int64_t heartbeat_timeout_ms, const std::vector<ActionOut>& in_flight,
                                  bool paused);
[[nodiscard]] std::string action(const ActionOut& a);
[[nodiscard]] std::string cancel(const std::string& action_id, const std::string& reason);
[[nodiscard]] std::string stop(const std::string& reason);
[[nodiscard]] std::string resume();
[[nodiscard]] std::string error(const std::string& code, const std::string& message, const std::string& field = {});

}  // namespace fleetd::api::robot
