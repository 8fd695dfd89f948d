#include <fleetd/rest/mission_views.hpp>

#include <fleetd/json/mission_json.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <string_view>

namespace fleetd::rest {

using nlohmann::json;

json mission_json(const storage::MissionRecord& m, const std::optional<std::string>& assigned_robot) {
  auto j = fleetd::json::mission_to_json_value(m.spec);
  j["status"] = m.status;
  // the record's keys are always there, null when unknown (mission_text writes the same)
  j["robot"] = m.spec.robot.empty() ? json(nullptr) : json(m.spec.robot);
  j["reason"] = m.reason.empty() ? json(nullptr) : json(m.reason);
  j["assigned_robot"] = assigned_robot ? json(*assigned_robot) : json(nullptr);
  j["created_at_ms"] = m.created_at_ms;
  j["updated_at_ms"] = m.updated_at_ms;
  return j;
}

namespace {

/// Appends `s` as a JSON string: plain ASCII as it is, anything else through nlohmann (escapes, UTF-8 checks).
void append_json_string(std::string& out, std::string_view s) {
  const bool plain = std::all_of(s.begin(), s.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u >= 0x20 && u < 0x80 && c != '"' && c != '\\';
  });
  if (!plain) {
    out += json(std::string(s)).dump(-1, ' ', false, json::error_handler_t::replace);
    return;
  }
  out += '"';
  out += s;
  out += '"';
}

}  // namespace

std::string mission_text(const storage::MissionRecord& m) {
  // the mission's JSON view dumped, written directly: every 201 carries it. Keys in the order nlohmann's
  // std::map gives; the format's fields per type as mission_to_json_value has them (a test compares the two).
  const auto& s = m.spec;
  std::string out;
  out.reserve(192);
  auto key = [&out](const char* k) {
    out += out.empty() ? "{\"" : ",\"";
    out += k;
    out += "\":";
  };
  auto text = [&](const char* k, std::string_view v) {
    key(k);
    append_json_string(out, v);
  };
  const bool has_duration = s.type == core::MissionType::surveillance || s.type == core::MissionType::charging;
  key("assigned_robot");  // a new mission has none yet
  out += "null";
  key("created_at_ms");
  out += std::to_string(m.created_at_ms);
  if (has_duration) {
    key("duration_s");
    out += json(static_cast<double>(s.duration_ms) / 1000.0).dump();
  }
  if (s.type == core::MissionType::guidance) text("from", s.from);
  text("id", s.id);
  if (s.type == core::MissionType::delivery) text("object", s.object);
  if (s.type == core::MissionType::surveillance || s.type == core::MissionType::go_to) text("place", s.place);
  if (s.type == core::MissionType::patrol) {
    key("places");
    out += '[';
    for (std::size_t i = 0; i < s.places.size(); ++i) {
      if (i) out += ',';
      append_json_string(out, s.places[i]);
    }
    out += ']';
  }
  key("priority");
  out += std::to_string(s.priority);
  if (m.reason.empty()) {
    key("reason");
    out += "null";
  } else {
    text("reason", m.reason);
  }
  if (s.robot.empty()) {
    key("robot");
    out += "null";
  } else {
    text("robot", s.robot);
  }
  if (s.type == core::MissionType::patrol) {
    key("rounds");
    out += std::to_string(s.rounds);
  }
  text("status", m.status);
  if (s.type == core::MissionType::delivery) text("target", s.target);
  if (s.type == core::MissionType::guidance) text("to", s.to);
  text("type", core::to_string(s.type));
  key("updated_at_ms");
  out += std::to_string(m.updated_at_ms);
  out += '}';
  return out;
}

}  // namespace fleetd::rest
