#include "events.hpp"

#include <fleetd/core/error.hpp>

#include <algorithm>

namespace fleetd::server {

using nlohmann::json;

namespace {

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

}  // namespace

std::string_view to_string(EventKind k) {
  switch (k) {
    case EventKind::mission_status: return "mission_status";
    case EventKind::plan_created: return "plan_created";
    case EventKind::replan: return "replan";
    case EventKind::action_released: return "action_released";
    case EventKind::action_started: return "action_started";
    case EventKind::action_completed: return "action_completed";
    case EventKind::action_failed: return "action_failed";
    case EventKind::action_cancelled: return "action_cancelled";
    case EventKind::robot_connection: return "robot_connection";
    case EventKind::robot_position: return "robot_position";
    case EventKind::robot_status: return "robot_status";
    case EventKind::fleet_status: return "fleet_status";
    case EventKind::world_changed: return "world_changed";
  }
  return "world_changed";
}

const std::vector<EventKind>& all_event_kinds() {
  static const std::vector<EventKind> k = {
      EventKind::mission_status,   EventKind::plan_created,     EventKind::replan,        EventKind::action_released,
      EventKind::action_started,   EventKind::action_completed, EventKind::action_failed, EventKind::action_cancelled,
      EventKind::robot_connection, EventKind::robot_position,   EventKind::robot_status,  EventKind::fleet_status,
      EventKind::world_changed};
  return k;
}

std::optional<EventKind> event_kind_from_string(std::string_view s) {
  for (auto k : all_event_kinds())
    if (to_string(k) == s) return k;
  return std::nullopt;
}

std::set<EventKind> parse_event_kinds(std::string_view csv) {
  std::set<EventKind> out;
  std::size_t i = 0;
  while (i <= csv.size()) {
    auto j = csv.find(',', i);
    if (j == std::string_view::npos) j = csv.size();
    auto name = csv.substr(i, j - i);
    if (!name.empty()) {
      auto k = event_kind_from_string(name);
      if (!k)
        throw core::DomainError(core::ErrorKind::bad_input, "bad_value",
                                "unknown event kind '" + std::string(name) + "'", "kinds");
      out.insert(*k);
    }
    i = j + 1;
  }
  return out;
}

void EventBus::publish(EventKind kind, json data) {
  ++published_;
  const auto seq = store_.append_event(to_string(kind), dump(data));
  outbox_.event({kind, seq, clock_.system_ms(), std::move(data)});
}

void EventBus::transient(EventKind kind, json data) {
  if (operators_.empty()) return;  // nobody would hear it, and it is not kept
  outbox_.event({kind, 0, clock_.system_ms(), std::move(data)});
}

void EventBus::stored(EventKind kind, std::int64_t seq, json data) {
  ++published_;
  if (operators_.empty()) return;
  outbox_.event({kind, seq, clock_.system_ms(), std::move(data)});
}

void EventBus::add_operator(std::shared_ptr<api::WsConnection> conn, std::set<EventKind> kinds) {
  const auto id = conn->id();
  operators_[id] = Operator{std::move(conn), std::move(kinds)};
}

void EventBus::fan_out(const std::vector<Outbox::Event>& events) {
  for (const auto& e : events) {
    if (operators_.empty()) return;
    std::string text;
    for (auto it = operators_.begin(); it != operators_.end();) {
      auto& op = it->second;
      if (!op.kinds.empty() && !op.kinds.count(e.kind)) {
        ++it;
        continue;
      }
      if (text.empty())
        text = dump(
            json{{"type", "event"}, {"kind", to_string(e.kind)}, {"seq", e.seq}, {"at_ms", e.at_ms}, {"data", e.data}});
      if (!op.conn->send(text)) {
        it = operators_.erase(it);  // closing or too slow: the transport closes it
        continue;
      }
      ++it;
    }
  }
}

void EventBus::close_all(std::uint16_t code, const std::string& reason) {
  for (auto& [id, op] : operators_) op.conn->close(code, reason);
  operators_.clear();
}

}  // namespace fleetd::server
