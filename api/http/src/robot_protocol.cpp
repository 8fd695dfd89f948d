#include <fleetd/api/robot_protocol.hpp>

#include <fleetd/json/error.hpp>
#include <fleetd/json/limits.hpp>

#include <nlohmann/json.hpp>

namespace fleetd::api::robot {

using nlohmann::json;

std::string_view to_string(FailureReason r) {
  switch (r) {
    case FailureReason::blocked: return "blocked";
    case FailureReason::breakdown: return "breakdown";
    case FailureReason::other: return "other";
  }
  return "other";
}

namespace {

std::string req_string(const json& j, const char* key) {
  auto it = j.find(key);
  if (it == j.end()) throw ProtocolError("bad_field", std::string("'") + key + "' is required", key);
  if (!it->is_string() || it->get_ref<const std::string&>().empty())
    throw ProtocolError("bad_field", std::string("'") + key + "' must be a non-empty string", key);
  return it->get<std::string>();
}

std::string opt_string(const json& j, const char* key) {
  auto it = j.find(key);
  if (it == j.end() || it->is_null()) return {};
  if (!it->is_string()) throw ProtocolError("bad_field", std::string("'") + key + "' must be a string", key);
  return it->get<std::string>();
}

constexpr int kMaxBlockSeconds = 7 * 24 * 3600;

std::optional<double> opt_number(const json& j, const char* key, const char* field) {
  auto it = j.find(key);
  if (it == j.end() || it->is_null()) return std::nullopt;
  if (!it->is_number()) throw ProtocolError("bad_field", std::string("'") + field + "' must be a number", field);
  return it->get<double>();
}

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

}  // namespace

Inbound parse(std::string_view text) {
  json j;
  try {
    j = fleetd::json::parse_document(text);
  } catch (const fleetd::json::JsonError& e) {
    if (e.code == fleetd::json::code::malformed_json)
      throw ProtocolError("bad_json", "not valid JSON: " + std::string(e.what()));
    throw ProtocolError(e.code, e.what(), e.field);
  }
  if (!j.is_object()) throw ProtocolError("bad_message", "a message is a JSON object");
  auto type = req_string(j, "type");
  if (type == "hello") {
    Hello h;
    h.robot = req_string(j, "robot");
    auto p = j.find("protocol");
    if (p == j.end() || !p->is_number_integer())
      throw ProtocolError("bad_field", "'protocol' must be an integer", "protocol");
    // range-checked before narrowing: 4294967297 is not protocol 1
    const bool fits = p->is_number_unsigned() ? p->get<std::uint64_t>() <= 1000
                                              : p->get<std::int64_t>() >= 0 && p->get<std::int64_t>() <= 1000;
    if (!fits)
      throw ProtocolError("bad_field", "'protocol' must be an integer in 0..1000 (this server speaks 1)", "protocol");
    h.protocol = static_cast<int>(p->get<std::int64_t>());
    h.place = opt_string(j, "place");
    return h;
  }
  if (type == "heartbeat") {
    Heartbeat h;
    h.place = opt_string(j, "place");
    if (auto pos = j.find("position"); pos != j.end() && !pos->is_null()) {
      if (!pos->is_object()) throw ProtocolError("bad_field", "'position' must be an object {x, y}", "position");
      h.x = opt_number(*pos, "x", "position.x");
      h.y = opt_number(*pos, "y", "position.y");
      if (!h.x || !h.y) throw ProtocolError("bad_field", "'position' needs both x and y", "position");
    }
    return h;
  }
  if (type == "action_started") return ActionStarted{req_string(j, "action_id")};
  if (type == "action_completed") return ActionCompleted{req_string(j, "action_id")};
  if (type == "action_failed") {
    ActionFailed f;
    f.action_id = req_string(j, "action_id");
    auto reason = req_string(j, "reason");
    f.message = opt_string(j, "message");
    if (reason == "blocked") {
      f.reason = FailureReason::blocked;
      f.place = opt_string(j, "place");
      if (auto c = j.find("connection"); c != j.end() && !c->is_null()) {
        if (!c->is_object()) throw ProtocolError("bad_field", "'connection' must be {from, to}", "connection");
        f.connection_from = req_string(*c, "from");
        f.connection_to = req_string(*c, "to");
      }
      if (f.place.empty() && f.connection_from.empty())
        throw ProtocolError("bad_field", "a blocked failure names the 'connection' or the 'place'", "connection");
      f.expires_in_s = opt_number(j, "expires_in_s", "expires_in_s");
      if (f.expires_in_s && !(*f.expires_in_s > 0 && *f.expires_in_s <= kMaxBlockSeconds))
        throw ProtocolError("bad_field",
                            "'expires_in_s' must be > 0 and at most " + std::to_string(kMaxBlockSeconds) + " (a week)",
                            "expires_in_s");
    } else if (reason == "breakdown") {
      f.reason = FailureReason::breakdown;
    } else if (reason == "other") {
      f.reason = FailureReason::other;
      if (f.message.empty()) throw ProtocolError("bad_field", "reason 'other' needs a 'message'", "message");
    } else {
      throw ProtocolError("bad_field", "'reason' must be blocked, breakdown or other", "reason");
    }
    if (f.reason != FailureReason::blocked && j.contains("expires_in_s"))
      throw ProtocolError("bad_field", "'expires_in_s' belongs to a blocked failure", "expires_in_s");
    return f;
  }
  throw ProtocolError("unknown_type", "unknown message type '" + type + "'", "type");
}

std::string_view type_name(const Inbound& m) {
  static constexpr std::string_view names[] = {"hello", "heartbeat", "action_started", "action_completed",
                                               "action_failed"};
  return names[m.index()];
}

json action_json(const ActionOut& a) {
  json args = json::object();
  if (!a.from.empty()) args["from"] = a.from;
  if (!a.place.empty()) args[a.from.empty() ? "place" : "to"] = a.place;
  if (!a.object.empty()) args["object"] = a.object;
  json j = {{"id", a.id},
            {"action", a.type},
            {"args", args},
            {"planned_start_ms", a.planned_start_ms},
            {"duration_ms", a.duration_ms}};
  if (!a.mission.empty()) j["mission"] = a.mission;
  if (!a.state.empty()) j["state"] = a.state;
  return j;
}

std::string welcome(const std::string& robot, const std::string& place, const std::string& status,
                    std::int64_t heartbeat_timeout_ms, const std::vector<ActionOut>& in_flight, bool paused) {
  json acts = json::array();
  for (const auto& a : in_flight) acts.push_back(action_json(a));
  return dump({{"type", "welcome"},
               {"protocol", kProtocolVersion},
               {"robot", robot},
               {"place", place},
               {"status", status},
               {"heartbeat_timeout_ms", heartbeat_timeout_ms},
               {"paused", paused},
               {"actions", acts}});
}

std::string action(const ActionOut& a) {
  auto j = action_json(a);
  j["type"] = "action";
  return dump(j);
}

std::string cancel(const std::string& action_id, const std::string& reason) {
  return dump({{"type", "cancel"}, {"action_id", action_id}, {"reason", reason}});
}

std::string stop(const std::string& reason) { return dump({{"type", "stop"}, {"reason", reason}}); }
std::string resume() { return dump({{"type", "resume"}}); }

std::string error(const std::string& code, const std::string& message, const std::string& field) {
  json j = {{"type", "error"}, {"code", code}, {"message", message}};
  if (!field.empty()) j["field"] = field;
  return dump(j);
}

}  // namespace fleetd::api::robot
