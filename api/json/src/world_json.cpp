#include <fleetd/json/world_json.hpp>

#include "reader.hpp"

#include <fleetd/json/limits.hpp>

#include <cmath>
#include <fstream>
#include <optional>
#include <set>
#include <sstream>
#include <unordered_set>

namespace fleetd::json {

using detail::index;
using detail::Object;
using nlohmann::json;
using nlohmann::ordered_json;

namespace {

// ---- reading

core::PlaceSpec read_place(const json& j, const std::string& path) {
  Object o(j, path, {"name", "type", "position", "inside", "requires", "blocked"}, "a place");
  core::PlaceSpec p;
  p.name = o.name("name");
  p.type = o.name("type");
  if (const json* pos = o.find("position")) {
    Object po(*pos, o.path("position"), {"x", "y"}, "a position {\"x\": .., \"y\": ..}");
    p.position = {po.number("x"), po.number("y")};
    for (auto [key, v] : {std::pair{"x", p.position.x}, {"y", p.position.y}})
      if (!(std::fabs(v) <= limits::max_coordinate))
        detail::fail(po.path(key), "bad_position",
                     "a coordinate is at most " + detail::number_text(limits::max_coordinate) + " m from the origin");
  }
  if (const json* in = o.find("inside")) {
    // a leaf is inside exactly one stem: a string, or an array of at most one (the TOSM relation's form)
    if (in->is_string()) {
      p.inside = in->get<std::string>();
    } else if (in->is_array()) {
      if (in->size() >= 2)
        detail::fail(o.path("inside"), code::inside_two_stems,
                     "place '" + p.name + "' is inside " + std::to_string(in->size()) +
                         " places; a leaf is inside exactly one stem");
      if (in->size() == 1) p.inside = detail::as_string((*in)[0], index(o.path("inside"), 0));
    } else {
      detail::fail(o.path("inside"), code::wrong_type,
                   std::string("expected a place name or an array of one, got ") + detail::type_name(*in));
    }
  }
  p.requires_class = o.string_or("requires", "");
  p.blocked = o.boolean_or("blocked", false);
  return p;
}

core::ConnectionSpec read_connection(const json& j, const std::string& path) {
  Object o(j, path, {"from", "to", "distance", "blocked"}, "a connection");
  core::ConnectionSpec c;
  c.from = o.string("from");
  c.to = o.string("to");
  c.distance = o.number("distance");
  if (c.distance > limits::max_distance)
    detail::fail(o.path("distance"), "bad_distance",
                 "a connection is at most " + detail::number_text(limits::max_distance) + " m long");
  c.blocked = o.boolean_or("blocked", false);
  return c;
}

core::RobotSpec read_robot(const json& j, const std::string& path) {
  Object o(j, path,
           {"name", "speed", "can_go_through", "can_use", "pick_up_s", "drop_off_s", "take_s", "give_s", "meet_s",
            "place", "status"},
           "a robot");
  core::RobotSpec r;
  r.name = o.name("name");
  r.speed = o.number_or("speed", r.speed);
  // a speed far from a robot's makes travel times that overflow the planner's integer milliseconds
  // (zero and below are core's bad_speed)
  if (r.speed > 0 && !(r.speed >= limits::min_speed && r.speed <= limits::max_speed))
    throw JsonError(o.path("speed"), "bad_speed",
                    "speed must be in " + detail::number_text(limits::min_speed) + ".." +
                        detail::number_text(limits::max_speed) + " m/s",
                    "robot " + r.name);
  r.can_go_through = o.strings_or("can_go_through");
  r.can_use = o.strings_or("can_use");
  auto time = [&](std::string_view key, core::Millis& out) {
    if (!o.has(key)) return;
    const double s = o.number(key);
    if (!(s <= limits::max_action_seconds))
      detail::fail(o.path(key), code::bad_value,
                   "an action takes at most " + detail::number_text(limits::max_action_seconds) + " s");
    out = detail::seconds_to_ms(s, o.path(key));
  };
  time("pick_up_s", r.times.pick_up);
  time("drop_off_s", r.times.drop_off);
  time("take_s", r.times.take);
  time("give_s", r.times.give);
  time("meet_s", r.times.meet);
  r.place = o.string("place");
  if (o.has("status")) {
    const auto s = o.string("status");
    auto st = core::robot_status_from_string(s);
    if (!st)
      detail::fail(o.path("status"), code::bad_value,
                   "unknown robot status '" + s + "' (idle, busy, paused, out_of_service, lost)");
    r.status = *st;
  }
  return r;
}

core::ObjectSpec read_object(const json& j, const std::string& path) {
  Object o(j, path, {"name", "class", "place", "used_by", "used_from"}, "an object");
  core::ObjectSpec ob;
  ob.name = o.name("name");
  ob.cls = o.name("class");
  ob.place = o.string_or("place", "");
  ob.used_by = o.string_or("used_by", "");
  ob.used_from = o.strings_or("used_from");
  return ob;
}

// ---- locating a core::WorldError in the spec, so that the error names a JSON path

bool is_stem_name(const core::WorldSpec& s, const std::string& name) {
  for (const auto& p : s.places)
    if (p.name == name) return p.inside.empty();
  return false;
}

bool is_place(const core::WorldSpec& s, const std::string& name) {
  for (const auto& p : s.places)
    if (p.name == name) return true;
  return false;
}

template <class Vec>
std::size_t first_empty_name(const Vec& v) {
  for (std::size_t i = 0; i < v.size(); ++i)
    if (v[i].name.empty()) return i;
  return 0;
}

/// The element that claims a name already claimed (core claims places, then robots, then objects).
std::string duplicate_path(const core::WorldSpec& s, const std::string& kind, const std::string& name) {
  std::unordered_set<std::string> seen;
  auto scan = [&](const auto& v, const char* array) -> std::string {
    for (std::size_t i = 0; i < v.size(); ++i)
      if (!seen.insert(v[i].name).second && v[i].name == name) return index(array, i) + ".name";
    return {};
  };
  for (auto [k, array] : {std::pair{"place", "places"}, {"robot", "robots"}, {"object", "objects"}}) {
    std::string found = k == std::string("place")   ? scan(s.places, array)
                        : k == std::string("robot") ? scan(s.robots, array)
                                                    : scan(s.objects, array);
    if (!found.empty() && kind == k) return found;
  }
  return {};
}

template <class Vec>
std::optional<std::size_t> by_name(const Vec& v, const std::string& name) {
  for (std::size_t i = 0; i < v.size(); ++i)
    if (v[i].name == name) return i;
  return std::nullopt;
}

std::string connection_path(const core::WorldSpec& s, const std::string& label, const std::string& rule) {
  std::set<std::pair<std::string, std::string>> seen;
  for (std::size_t i = 0; i < s.connections.size(); ++i) {
    const auto& c = s.connections[i];
    const auto key = c.from < c.to ? std::pair{c.from, c.to} : std::pair{c.to, c.from};
    const bool dup = !seen.insert(key).second;
    if (c.from + "-" + c.to != label) continue;
    const std::string at = index("connections", i);
    if (rule == "unknown_reference") {
      if (!is_place(s, c.from)) return at + ".from";
      if (!is_place(s, c.to)) return at + ".to";
    } else if (rule == "self_connection") {
      if (c.from == c.to) return at + ".to";
    } else if (rule == "bad_distance") {
      if (!(std::isfinite(c.distance) && c.distance > 0)) return at + ".distance";
    } else if (rule == "connection_to_stem") {
      if (is_stem_name(s, c.from)) return at + ".from";
      if (is_stem_name(s, c.to)) return at + ".to";
    } else if (rule == "duplicate_connection") {
      if (dup) return at;
    } else {
      return at;
    }
  }
  return "connections";
}

std::string robot_field(const core::WorldSpec& s, const core::RobotSpec& r, const std::string& rule) {
  if (rule == "bad_speed") return ".speed";
  if (rule == "bad_duration") {
    const std::pair<core::Millis, const char*> times[] = {{r.times.pick_up, ".pick_up_s"},
                                                          {r.times.drop_off, ".drop_off_s"},
                                                          {r.times.take, ".take_s"},
                                                          {r.times.give, ".give_s"},
                                                          {r.times.meet, ".meet_s"}};
    for (const auto& [t, f] : times)
      if (t < 0) return f;
    return "";
  }
  if (rule == "unknown_reference") {
    for (std::size_t j = 0; j < r.can_go_through.size(); ++j) {
      const auto& g = r.can_go_through[j];
      bool known = false;
      for (const auto& p : s.places) known = known || p.name == g || p.type == g;
      if (!known) return index(".can_go_through", j);
    }
    return ".place";
  }
  return ".place";  // robot_in_stem, cannot_go_through, place_occupied
}

std::string object_field(const core::WorldSpec& s, const core::ObjectSpec& o, const std::string& rule) {
  if (rule == "object_location") return o.place.empty() ? "" : ".used_by";
  if (rule == "object_in_stem") return ".place";
  if (rule == "unknown_reference") {
    if (!o.place.empty() && !is_place(s, o.place)) return ".place";
    if (!o.used_by.empty() && !by_name(s.robots, o.used_by)) return ".used_by";
  }
  for (std::size_t j = 0; j < o.used_from.size(); ++j) {
    if (rule == "unknown_reference" && !is_place(s, o.used_from[j])) return index(".used_from", j);
    if (rule == "used_from_stem" && is_stem_name(s, o.used_from[j])) return index(".used_from", j);
  }
  return "";
}

std::string locate(const core::WorldSpec& s, const core::WorldError& e) {
  const auto& el = e.element();
  const auto space = el.find(' ');
  const std::string kind = el.substr(0, space), rest = space == std::string::npos ? "" : el.substr(space + 1);
  const std::string& rule = e.rule();
  if (rule == "missing_id") {
    if (kind == "place") return index("places", first_empty_name(s.places)) + ".name";
    if (kind == "robot") return index("robots", first_empty_name(s.robots)) + ".name";
    return index("objects", first_empty_name(s.objects)) + ".name";
  }
  if (rule == "duplicate_id") return duplicate_path(s, kind, rest);
  if (kind == "connection") return connection_path(s, rest, rule);
  if (kind == "place") {
    auto i = by_name(s.places, rest);
    if (!i) return "places";
    return index("places", *i) + (rule == "bad_position" ? ".position" : ".inside");
  }
  if (kind == "robot") {
    auto i = by_name(s.robots, rest);
    if (!i) return "robots";
    return index("robots", *i) + robot_field(s, s.robots[*i], rule);
  }
  if (kind == "object") {
    auto i = by_name(s.objects, rest);
    if (!i) return "objects";
    return index("objects", *i) + object_field(s, s.objects[*i], rule);
  }
  return {};
}

// ---- writing

ordered_json place_json(const core::PlaceSpec& p) {
  ordered_json j;
  j["name"] = p.name;
  j["type"] = p.type;
  j["position"] = {{"x", p.position.x}, {"y", p.position.y}};
  if (!p.inside.empty()) j["inside"] = p.inside;
  if (!p.requires_class.empty()) j["requires"] = p.requires_class;
  if (p.blocked) j["blocked"] = true;
  return j;
}

ordered_json connection_json(const core::ConnectionSpec& c) {
  ordered_json j;
  j["from"] = c.from;
  j["to"] = c.to;
  j["distance"] = c.distance;
  if (c.blocked) j["blocked"] = true;
  return j;
}

ordered_json robot_json(const core::RobotSpec& r) {
  ordered_json j;
  j["name"] = r.name;
  j["speed"] = r.speed;
  if (!r.can_go_through.empty()) j["can_go_through"] = r.can_go_through;
  j["can_use"] = r.can_use;
  j["pick_up_s"] = detail::ms_to_seconds(r.times.pick_up);
  j["drop_off_s"] = detail::ms_to_seconds(r.times.drop_off);
  j["take_s"] = detail::ms_to_seconds(r.times.take);
  j["give_s"] = detail::ms_to_seconds(r.times.give);
  j["meet_s"] = detail::ms_to_seconds(r.times.meet);
  j["place"] = r.place;
  j["status"] = std::string(core::to_string(r.status));
  return j;
}

ordered_json object_json(const core::ObjectSpec& o) {
  ordered_json j;
  j["name"] = o.name;
  j["class"] = o.cls;
  if (!o.place.empty()) j["place"] = o.place;
  if (!o.used_by.empty()) j["used_by"] = o.used_by;
  if (!o.used_from.empty()) j["used_from"] = o.used_from;
  return j;
}

template <class Vec, class F>
void write_array(std::string& out, const char* key, const Vec& v, F to_json, bool last) {
  out += "  \"";
  out += key;
  out += "\": [";
  for (std::size_t i = 0; i < v.size(); ++i) {
    out += i == 0 ? "\n    " : ",\n    ";
    out += to_json(v[i]).dump();
  }
  out += v.empty() ? "]" : "\n  ]";
  out += last ? "\n" : ",\n";
}

}  // namespace

core::WorldSpec world_spec_from_json(const json& j) {
  Object o(j, "", {"name", "places", "connections", "robots", "objects"}, "a world");
  core::WorldSpec s;
  s.name = o.string_or("name", "");
  if (s.name.size() > limits::max_text_length)
    detail::fail("name", code::bad_value,
                 "a world's name has at most " + std::to_string(limits::max_text_length) + " bytes");
  for (char c : s.name)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      detail::fail("name", code::bad_value, "a world's name has no control characters");
  const json& places = o.array("places");
  for (std::size_t i = 0; i < places.size(); ++i) s.places.push_back(read_place(places[i], index("places", i)));
  if (const json* a = o.array_or_null("connections"))
    for (std::size_t i = 0; i < a->size(); ++i)
      s.connections.push_back(read_connection((*a)[i], index("connections", i)));
  if (const json* a = o.array_or_null("robots"))
    for (std::size_t i = 0; i < a->size(); ++i) s.robots.push_back(read_robot((*a)[i], index("robots", i)));
  if (const json* a = o.array_or_null("objects"))
    for (std::size_t i = 0; i < a->size(); ++i) s.objects.push_back(read_object((*a)[i], index("objects", i)));
  return s;
}

core::World checked_world(const core::WorldSpec& spec) {
  try {
    return core::World(spec);
  } catch (const core::WorldError& e) {
    // core's message ends in " [rule]" already; JsonError adds its own
    std::string message = e.what();
    const std::string suffix = " [" + e.rule() + "]";
    if (message.size() >= suffix.size() && message.compare(message.size() - suffix.size(), suffix.size(), suffix) == 0)
      message.resize(message.size() - suffix.size());
    throw JsonError(locate(spec, e), e.rule(), message, e.element());
  }
}

core::WorldSpec world_from_json(std::string_view text) {
  auto spec = world_spec_from_json(detail::parse(text));
  (void)checked_world(spec);
  return spec;
}

json world_to_json_value(const core::WorldSpec& spec) { return json::parse(world_to_json(spec)); }

json element_to_json_value(const core::WorldElement& e) {
  core::WorldSpec one;
  core::add_element(one, e);
  return world_to_json_value(one)[std::string(core::plural(core::kind_of(e)))][0];
}

core::WorldElement element_from_json(core::ElementKind kind, const json& j) {
  if (!j.is_object())
    detail::fail("", code::wrong_type, std::string("expected an object, got ") + detail::type_name(j));
  const std::string array(core::plural(kind));
  json doc = {{"places", json::array()}};
  doc[array] = json::array({j});
  try {
    return core::element_at(world_spec_from_json(doc), kind, 0);
  } catch (const JsonError& e) {
    // "robots[0].speed" -> "speed": the element was read inside a wrapper document
    const auto prefix = array + "[0]";
    if (e.field.rfind(prefix, 0) != 0) throw;
    auto field = e.field.substr(prefix.size());
    if (!field.empty()) field.erase(0, 1);
    throw JsonError(field, e.code, e.message, e.element);
  }
}

std::string world_to_json(const core::WorldSpec& spec) {
  std::string out = "{\n  \"name\": " + json(spec.name).dump() + ",\n";
  write_array(out, "places", spec.places, place_json, false);
  write_array(out, "connections", spec.connections, connection_json, false);
  write_array(out, "robots", spec.robots, robot_json, false);
  write_array(out, "objects", spec.objects, object_json, true);
  out += "}\n";
  return out;
}

std::string read_text_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw JsonError(path.string(), code::io_error, "cannot open '" + path.string() + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw JsonError(path.string(), code::io_error, "cannot read '" + path.string() + "'");
  return ss.str();
}

core::World load_world_file(const std::filesystem::path& path) {
  return checked_world(world_spec_from_json(detail::parse(read_text_file(path))));
}

}  // namespace fleetd::json
