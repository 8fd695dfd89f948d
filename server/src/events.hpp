// The event bus: typed domain events, stored in the unit of work that made them, and fanned out to the
// operators' streams only after that unit committed. What a failed commit loses is never announced.
//
// The Outbox collects what a unit of work tells the outside (robot frames and operator events); the
// kernel loop flushes it after the commit, or drops it when the commit (or the task that filled it) failed.
#pragma once

#include <fleetd/api/websocket.hpp>
#include <fleetd/core/clock.hpp>
#include <fleetd/storage/store.hpp>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace fleetd::server {

/// Every kind of event on the operators' stream; each kind has one shape (docs/rest-api.md, "Events").
enum class EventKind {
  mission_status,
  plan_created,
  replan,
  action_released,
  action_started,
  action_completed,
  action_failed,
  action_cancelled,
  robot_connection,
  robot_position,
  robot_status,
  fleet_status,
  world_changed,
};
[[nodiscard]] std::string_view to_string(EventKind k);
[[nodiscard]] std::optional<EventKind> event_kind_from_string(std::string_view s);
[[nodiscard]] const std::vector<EventKind>& all_event_kinds();
/// "a,b,c" -> the kinds; throws core::DomainError bad_input naming an unknown kind. Empty = none given.
[[nodiscard]] std::set<EventKind> parse_event_kinds(std::string_view csv);

/// What a unit of work will tell robots and operators once it is committed.
class Outbox {
 public:
  struct Frame {
    std::shared_ptr<api::WsConnection> conn;
    std::string text;
  };
  struct Event {
    EventKind kind;
    std::int64_t seq = 0;  // 0: a transient event (not stored)
    std::int64_t at_ms = 0;
    nlohmann::json data;
  };
  void send(std::shared_ptr<api::WsConnection> conn, std::string text) {
    frames_.push_back({std::move(conn), std::move(text)});
  }
  void event(Event e) { events_.push_back(std::move(e)); }
  struct Mark {
    std::size_t frames = 0, events = 0;
  };
  [[nodiscard]] Mark mark() const { return {frames_.size(), events_.size()}; }
  /// Forgets what was added after `m` (the task that added it failed).
  void rollback_to(Mark m) {
    frames_.resize(m.frames);
    events_.resize(m.events);
  }
  void clear() {
    frames_.clear();
    events_.clear();
  }
  [[nodiscard]] bool empty() const { return frames_.empty() && events_.empty(); }
  std::vector<Frame> take_frames() { return std::exchange(frames_, {}); }
  std::vector<Event> take_events() { return std::exchange(events_, {}); }

 private:
  std::vector<Frame> frames_;
  std::vector<Event> events_;
};

class EventBus {
 public:
  EventBus(storage::Store& store, const core::Clock& clock, Outbox& outbox)
      : store_(store), clock_(clock), outbox_(outbox) {}

  /// Appends the event to the store (in the current unit of work) and queues it for the operators.
  void publish(EventKind kind, nlohmann::json data);
  /// Queues an event that is not stored (positions: many, and worthless after the next one).
  void transient(EventKind kind, nlohmann::json data);
  /// Queues an event that is already stored under `seq` (a submission's, stored by the group commit).
  void stored(EventKind kind, std::int64_t seq, nlohmann::json data);

  void add_operator(std::shared_ptr<api::WsConnection> conn, std::set<EventKind> kinds);
  void remove_operator(std::uint64_t id) { operators_.erase(id); }
  [[nodiscard]] bool has_operators() const { return !operators_.empty(); }
  [[nodiscard]] std::size_t operator_count() const { return operators_.size(); }
  /// Events published or stored so far (transient ones not counted): changes whenever something changed.
  [[nodiscard]] std::uint64_t published() const { return published_; }
  /// Sends committed events to the operators that want them (a stream that cannot keep up is dropped).
  void fan_out(const std::vector<Outbox::Event>& events);
  void close_all(std::uint16_t code, const std::string& reason);

 private:
  struct Operator {
    std::shared_ptr<api::WsConnection> conn;
    std::set<EventKind> kinds;  // empty: all
  };
  storage::Store& store_;
  const core::Clock& clock_;
  Outbox& outbox_;
  std::map<std::uint64_t, Operator> operators_;
  std::uint64_t published_ = 0;
};

}  // namespace fleetd::server
