#include <fleetd/json/mission_json.hpp>
#include <fleetd/json/world_json.hpp>

#include "reader.hpp"

#include <fleetd/json/limits.hpp>

#include <unordered_map>

namespace fleetd::json {

using detail::index;
using detail::Object;
using nlohmann::json;
using nlohmann::ordered_json;

namespace {

/// The fields each mission type has, beyond id, type, robot and priority.
const std::vector<std::string_view>& fields_of(core::MissionType t) {
  using core::MissionType;
  static const std::vector<std::string_view> delivery{"id", "type", "robot", "priority", "object", "target"};
  static const std::vector<std::string_view> guidance{"id", "type", "robot", "priority", "from", "to"};
  static const std::vector<std::string_view> surveillance{"id", "type", "robot", "priority", "place", "duration_s"};
  static const std::vector<std::string_view> patrol{"id", "type", "robot", "priority", "places", "rounds"};
  static const std::vector<std::string_view> charging{"id", "type", "robot", "priority", "duration_s"};
  static const std::vector<std::string_view> go_to{"id", "type", "robot", "priority", "place"};
  switch (t) {
    case MissionType::delivery: return delivery;
    case MissionType::guidance: return guidance;
    case MissionType::surveillance: return surveillance;
    case MissionType::patrol: return patrol;
    case MissionType::charging: return charging;
    case MissionType::go_to: return go_to;
  }
  return delivery;
}

core::Millis positive_duration(const Object& o) {
  if (!(o.number("duration_s") <= limits::max_action_seconds))
    detail::fail(o.path("duration_s"), code::bad_value,
                 "duration_s is at most " + detail::number_text(limits::max_action_seconds) + " s");
  const auto ms = detail::seconds_to_ms(o.number("duration_s"), o.path("duration_s"));
  if (ms <= 0) detail::fail(o.path("duration_s"), code::bad_value, "duration_s must be at least 0.001 s");
  return ms;
}

std::string non_empty(const Object& o, std::string_view key) {
  auto s = o.string(key);
  if (s.empty()) detail::fail(o.path(key), code::bad_value, "'" + std::string(key) + "' must not be empty");
  return s;
}

}  // namespace

namespace {

/// A mission without "id" gets m<idx+1> with `default_id`, an empty id without.
core::MissionSpec read_mission(const json& j, const std::string& path, std::size_t idx, bool default_id);

/// Any of the three document forms; ids given are unique (a default id counts as given).
core::MissionSubmission read_document(const json& j, bool default_ids);

}  // namespace

core::MissionSpec mission_from_json(const json& j, const std::string& path, std::size_t idx) {
  return read_mission(j, path, idx, true);
}

std::vector<core::MissionSpec> missions_from_json(const json& j) { return read_document(j, true).missions; }

core::MissionSubmission submission_from_json(const json& j) { return read_document(j, false); }

namespace {

core::MissionSpec read_mission(const json& j, const std::string& path, std::size_t idx, bool default_id) {
  if (!j.is_object())
    detail::fail(path, code::wrong_type,
                 std::string("expected a mission (a JSON object), got ") + detail::type_name(j));
  // the type decides which fields are known, so read it before the strict check
  auto type_it = j.find("type");
  if (type_it == j.end())
    detail::fail(detail::join(path, "type"), code::missing_field, "required field 'type' is missing");
  const auto type_name = detail::as_string(*type_it, detail::join(path, "type"));
  const auto type = core::mission_type_from_string(type_name);
  if (!type)
    detail::fail(detail::join(path, "type"), code::bad_value,
                 "unknown mission type '" + type_name + "' (delivery, guidance, surveillance, patrol, charging, goto)");
  Object o(j, path, fields_of(*type), "a " + type_name + " mission");

  core::MissionSpec m;
  m.type = *type;
  if (o.has("id")) {
    m.id = non_empty(o, "id");
    detail::check_name(m.id, o.path("id"));
  } else if (default_id) {
    m.id = "m" + std::to_string(idx + 1);
  }
  m.robot = o.string_or("robot", "");
  m.priority = static_cast<int>(o.integer_or("priority", 0));
  switch (*type) {
    case core::MissionType::delivery:
      m.object = non_empty(o, "object");
      m.target = non_empty(o, "target");
      break;
    case core::MissionType::guidance:
      m.from = non_empty(o, "from");
      m.to = non_empty(o, "to");
      break;
    case core::MissionType::surveillance:
      m.place = non_empty(o, "place");
      m.duration_ms = positive_duration(o);
      break;
    case core::MissionType::patrol: {
      if (const json* p = o.find("places"); p && p->is_array() && p->size() > limits::max_patrol_places)
        detail::fail(o.path("places"), code::bad_value,
                     "a patrol visits at most " + std::to_string(limits::max_patrol_places) + " places, not " +
                         std::to_string(p->size()));
      m.places = o.strings_or("places");
      if (!o.has("places")) (void)o.require("places");
      if (m.places.empty()) detail::fail(o.path("places"), code::bad_value, "a patrol visits at least one place");
      m.rounds = static_cast<int>(o.integer_or("rounds", 1));
      if (m.rounds < 1) detail::fail(o.path("rounds"), code::bad_value, "rounds must be at least 1");
      // each round is planned as moves: the rounds bound the planner's work and memory
      if (m.rounds > limits::max_rounds)
        detail::fail(
            o.path("rounds"), code::bad_value,
            "rounds must be at most " + std::to_string(limits::max_rounds) + ", not " + std::to_string(m.rounds));
      if (m.places.size() * static_cast<std::size_t>(m.rounds) > limits::max_patrol_visits)
        detail::fail(o.path("rounds"), code::bad_value,
                     "a patrol makes at most " + std::to_string(limits::max_patrol_visits) +
                         " visits (places x rounds), not " +
                         std::to_string(m.places.size() * static_cast<std::size_t>(m.rounds)));
      break;
    }
    case core::MissionType::charging: m.duration_ms = positive_duration(o); break;
    case core::MissionType::go_to: m.place = non_empty(o, "place"); break;
  }
  return m;
}

core::MissionSubmission read_document(const json& j, bool default_ids) {
  core::MissionSubmission sub;
  auto& out = sub.missions;
  const json* list = nullptr;
  if (j.is_array()) {
    list = &j;
  } else if (j.is_object() && j.contains("missions")) {
    Object o(j, "", {"missions"}, "a mission list");
    list = &o.array("missions");
  } else if (j.is_object()) {
    out.push_back(read_mission(j, "", 0, default_ids));
    sub.listed = false;
    return sub;
  } else {
    detail::fail(
        "", code::wrong_type,
        std::string("expected a mission, an array of missions or {\"missions\": [...]}, got ") + detail::type_name(j));
  }
  if (list->size() > limits::max_missions)
    detail::fail("missions", code::bad_value,
                 "a document has at most " + std::to_string(limits::max_missions) + " missions, not " +
                     std::to_string(list->size()));
  std::unordered_map<std::string, std::size_t> ids;
  for (std::size_t i = 0; i < list->size(); ++i) {
    const auto path = index("missions", i);
    out.push_back(read_mission((*list)[i], path, i, default_ids));
    if (out.back().id.empty()) continue;
    if (auto [it, fresh] = ids.emplace(out.back().id, i); !fresh)
      detail::fail(
          path + ".id", code::duplicate_id,
          "mission id '" + out.back().id + "' is already used by missions[" + std::to_string(it->second) + "]");
  }
  return sub;
}

}  // namespace

std::vector<core::MissionSpec> missions_from_json(std::string_view text) {
  return missions_from_json(detail::parse(text));
}

namespace {

/// The mission's format fields, built straight into either JSON type (a file keeps the format's order).
template <class J>
J mission_object(const core::MissionSpec& m) {
  J j;
  j["id"] = m.id;
  j["type"] = std::string(core::to_string(m.type));
  switch (m.type) {
    case core::MissionType::delivery:
      j["object"] = m.object;
      j["target"] = m.target;
      break;
    case core::MissionType::guidance:
      j["from"] = m.from;
      j["to"] = m.to;
      break;
    case core::MissionType::surveillance:
      j["place"] = m.place;
      j["duration_s"] = detail::ms_to_seconds(m.duration_ms);
      break;
    case core::MissionType::patrol:
      j["places"] = m.places;
      j["rounds"] = m.rounds;
      break;
    case core::MissionType::charging: j["duration_s"] = detail::ms_to_seconds(m.duration_ms); break;
    case core::MissionType::go_to: j["place"] = m.place; break;
  }
  if (!m.robot.empty()) j["robot"] = m.robot;
  j["priority"] = m.priority;
  return j;
}

}  // namespace

json mission_to_json_value(const core::MissionSpec& m) { return mission_object<json>(m); }

std::string missions_to_json(const std::vector<core::MissionSpec>& missions) {
  std::string out = "{\n  \"missions\": [";
  for (std::size_t i = 0; i < missions.size(); ++i) {
    out += i == 0 ? "\n    " : ",\n    ";
    out += mission_object<ordered_json>(missions[i]).dump();
  }
  out += missions.empty() ? "]\n}\n" : "\n  ]\n}\n";
  return out;
}

std::vector<core::MissionSpec> load_missions_file(const std::filesystem::path& path) {
  return missions_from_json(std::string_view(read_text_file(path)));
}

}  // namespace fleetd::json
