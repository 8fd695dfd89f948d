#include "world_service.hpp"

#include <fleetd/core/error.hpp>
#include <fleetd/json/error.hpp>
#include <fleetd/json/world_json.hpp>

#include <spdlog/spdlog.h>

#include <cmath>

namespace fleetd::server {

using core::DomainError;
using core::ErrorKind;
using nlohmann::json;

namespace {

/// "robots[0].speed" -> "speed": element bodies are parsed inside a wrapper document.
std::string strip_wrapper(const std::string& field, const std::string& array) {
  auto prefix = array + "[0]";
  if (field.rfind(prefix, 0) != 0) return field;
  auto rest = field.substr(prefix.size());
  return rest.empty() ? std::string{} : rest.substr(1);
}

[[noreturn]] void throw_json_error(const fleetd::json::JsonError& e, ErrorKind kind, const std::string& array = {}) {
  throw DomainError(kind, e.code, e.what(), array.empty() ? e.field : strip_wrapper(e.field, array));
}

std::pair<std::string, std::string> split_connection(const std::string& name) {
  auto slash = name.find('/');
  if (slash == std::string::npos) throw DomainError(ErrorKind::not_found, "not_found", "a connection is named from/to");
  return {name.substr(0, slash), name.substr(slash + 1)};
}

/// Index of the element `name` in spec's `array`, or nullopt.
std::optional<std::size_t> find_element(const core::WorldSpec& s, const std::string& array, const std::string& name) {
  auto by_name = [&](const auto& v) -> std::optional<std::size_t> {
    for (std::size_t i = 0; i < v.size(); ++i)
      if (v[i].name == name) return i;
    return std::nullopt;
  };
  if (array == "places") return by_name(s.places);
  if (array == "robots") return by_name(s.robots);
  if (array == "objects") return by_name(s.objects);
  auto [from, to] = split_connection(name);
  for (std::size_t i = 0; i < s.connections.size(); ++i) {
    const auto& c = s.connections[i];
    if ((c.from == from && c.to == to) || (c.from == to && c.to == from)) return i;
  }
  return std::nullopt;
}

json element_value(const core::WorldSpec& s, const std::string& array, std::size_t i) {
  core::WorldSpec one;
  if (array == "places") one.places.push_back(s.places[i]);
  if (array == "robots") one.robots.push_back(s.robots[i]);
  if (array == "objects") one.objects.push_back(s.objects[i]);
  if (array == "connections") one.connections.push_back(s.connections[i]);
  return fleetd::json::world_to_json_value(one)[array][0];
}

/// Parses one element body with the world format's own reader (strict fields, JSON paths).
core::WorldSpec parse_element(const std::string& array, const json& body) {
  if (!body.is_object()) throw DomainError(ErrorKind::bad_input, "wrong_type", "the body must be a JSON object");
  json doc = {{"places", json::array()}};
  doc[array] = json::array({body});
  try {
    return fleetd::json::world_spec_from_json(doc);
  } catch (const fleetd::json::JsonError& e) {
    throw_json_error(e, ErrorKind::bad_input, array);
  }
}

std::string element_name(const core::WorldSpec& one, const std::string& array) {
  if (array == "places") return one.places[0].name;
  if (array == "robots") return one.robots[0].name;
  if (array == "objects") return one.objects[0].name;
  return one.connections[0].from + "/" + one.connections[0].to;
}

DomainError unknown(const std::string& kind, const std::string& name) {
  return DomainError(ErrorKind::not_found, "not_found", "no " + kind + " element '" + name + "'");
}

}  // namespace

const std::string& WorldService::kind_of(const std::string& kind) {
  if (kind == "places" || kind == "robots" || kind == "objects" || kind == "connections") return kind;
  throw DomainError(ErrorKind::not_found, "not_found", "no element kind '" + kind + "'");
}

void WorldService::load(core::WorldSpec spec) {
  spec_ = std::move(spec);
  names_changed();
}

const core::RobotSpec* WorldService::robot(const std::string& name) const {
  for (const auto& r : spec_.robots)
    if (r.name == name) return &r;
  return nullptr;
}

core::RobotSpec* WorldService::robot(const std::string& name) {
  for (auto& r : spec_.robots)
    if (r.name == name) return &r;
  return nullptr;
}

std::shared_ptr<const core::World> WorldService::names() const {
  std::lock_guard lk(names_mu_);
  return names_;
}

void WorldService::names_changed() {
  std::shared_ptr<const core::World> next;
  try {
    next = std::make_shared<const core::World>(spec_);
  } catch (const std::exception& e) {
    spdlog::warn("the world is not plannable ({}): missions are refused until it is", e.what());
  }
  std::lock_guard lk(names_mu_);
  names_ = std::move(next);
}

void WorldService::save(core::WorldSpec next) {
  try {
    (void)fleetd::json::checked_world(next);
  } catch (const fleetd::json::JsonError& e) {
    throw_json_error(e, ErrorKind::conflict);
  }
  store_.save_world(next);
  spec_ = std::move(next);
  names_changed();
  bus_.publish(EventKind::world_changed, {{"name", spec_.name}, {"reason", "the world was edited"}});
}

void WorldService::replace(core::WorldSpec next) {
  try {
    (void)fleetd::json::checked_world(next);
  } catch (const fleetd::json::JsonError& e) {
    throw_json_error(e, ErrorKind::bad_input);
  }
  expiry_.clear();
  lost_holds_.clear();  // a new world: its blocks are its own
  save(std::move(next));
}

json WorldService::element(const std::string& kind, const std::string& name) const {
  const auto& array = kind_of(kind);
  auto i = find_element(spec_, array, name);
  if (!i) throw unknown(kind, name);
  return element_value(spec_, array, *i);
}

json WorldService::elements(const std::string& kind) const {
  const auto& array = kind_of(kind);
  auto all = fleetd::json::world_to_json_value(spec_);
  return {{array, all.contains(array) ? all[array] : json::array()}};
}

json WorldService::add(const std::string& kind, const json& body) {
  const auto& array = kind_of(kind);
  auto one = parse_element(array, body);
  auto name = element_name(one, array);
  if (find_element(spec_, array, name))
    throw DomainError(ErrorKind::conflict, "duplicate_id", "the " + kind + " element '" + name + "' exists already",
                      "name");
  auto next = spec_;
  if (array == "places") next.places.push_back(one.places[0]);
  if (array == "robots") next.robots.push_back(one.robots[0]);
  if (array == "objects") next.objects.push_back(one.objects[0]);
  if (array == "connections") next.connections.push_back(one.connections[0]);
  save(std::move(next));
  return element_value(spec_, array, *find_element(spec_, array, name));
}

json WorldService::patch(const std::string& kind, const std::string& name, const json& patch) {
  const auto& array = kind_of(kind);
  if (!patch.is_object())
    throw DomainError(ErrorKind::bad_input, "wrong_type", "a patch is a JSON object (RFC 7386 merge patch)");
  auto i = find_element(spec_, array, name);
  if (!i) throw unknown(kind, name);
  auto merged = element_value(spec_, array, *i);
  merged.merge_patch(patch);
  auto one = parse_element(array, merged);
  if (element_name(one, array) != element_name(parse_element(array, element_value(spec_, array, *i)), array))
    throw DomainError(ErrorKind::bad_input, "bad_value",
                      "an element's name cannot be changed; remove it and add a new one", "name");
  auto next = spec_;
  if (array == "places") next.places[*i] = one.places[0];
  if (array == "robots") next.robots[*i] = one.robots[0];
  if (array == "objects") next.objects[*i] = one.objects[0];
  if (array == "connections") next.connections[*i] = one.connections[0];
  save(std::move(next));
  return element_value(spec_, array, *i);
}

void WorldService::remove(const std::string& kind, const std::string& name) {
  const auto& array = kind_of(kind);
  auto i = find_element(spec_, array, name);
  if (!i) throw unknown(kind, name);
  auto next = spec_;
  auto at = [&](auto& v) { v.erase(v.begin() + static_cast<std::ptrdiff_t>(*i)); };
  if (array == "places") at(next.places);
  if (array == "robots") at(next.robots);
  if (array == "objects") at(next.objects);
  if (array == "connections") at(next.connections);
  save(std::move(next));  // conflict when something still refers to it
}

core::ConnectionSpec* WorldService::find_connection(const std::string& a, const std::string& b) {
  for (auto& c : spec_.connections)
    if ((c.from == a && c.to == b) || (c.from == b && c.to == a)) return &c;
  return nullptr;
}

std::optional<core::Millis> WorldService::set_expiry(const BlockKey& key, std::optional<double> expires_in_s) {
  if (!expires_in_s) {
    expiry_.erase(key);
    return std::nullopt;
  }
  auto ms = static_cast<core::Millis>(std::llround(*expires_in_s * 1000.0));
  expiry_[key] = clock_.steady_now() + std::chrono::milliseconds(ms);
  return ms;
}

WorldService::BlockResult WorldService::set_blocked(const std::string& kind, const std::string& name, bool blocked,
                                                    std::optional<double> expires_in_s) {
  return set_blocked(kind, name, blocked, expires_in_s, " by an operator");
}

WorldService::BlockResult WorldService::set_blocked(const std::string& kind, const std::string& name, bool blocked,
                                                    std::optional<double> expires_in_s, const std::string& why) {
  const auto& array = kind_of(kind);
  if (array != "places" && array != "connections")
    throw DomainError(ErrorKind::not_found, "not_found", "only places and connections can be blocked");
  auto i = find_element(spec_, array, name);
  if (!i) throw unknown(kind, name);
  if (expires_in_s && !blocked)
    throw DomainError(ErrorKind::bad_input, "bad_value", "only a block can expire", "expires_in_s");
  if (expires_in_s && !(*expires_in_s > 0 && *expires_in_s <= 7 * 24 * 3600))
    throw DomainError(ErrorKind::bad_input, "bad_value", "'expires_in_s' must be > 0 and at most 604800 (a week)",
                      "expires_in_s");
  BlockResult out;
  std::optional<core::Millis> expires;
  core::FailureReport rep;
  if (array == "places") {
    auto& p = spec_.places[*i];
    p.blocked = blocked;
    store_.set_place_blocked(p.name, blocked);
    // whoever blocks or unblocks it now decides: a lost robot's hello no longer lifts it
    std::erase_if(lost_holds_, [&](const auto& hold) { return hold.second == p.name; });
    expires = set_expiry({p.name, {}, {}}, blocked ? expires_in_s : std::nullopt);
    rep.kind = core::ReportKind::blocked_place;
    rep.place = p.name;
  } else {
    auto& c = spec_.connections[*i];
    c.blocked = blocked;
    store_.set_connection_blocked(c.from, c.to, blocked);
    expires = set_expiry({{}, c.from, c.to}, blocked ? expires_in_s : std::nullopt);
    rep.kind = core::ReportKind::blocked_connection;
    rep.from = c.from;
    rep.to = c.to;
  }
  std::string what = (array == "places" ? "place " : "connection ") + name + (blocked ? " blocked" : " unblocked");
  json changed = {{"reason", what + why}};
  if (expires) changed["expires_in_s"] = static_cast<double>(*expires) / 1000.0;
  bus_.publish(EventKind::world_changed, changed);
  if (blocked) {
    rep.expires_in = expires;
    out.report = std::move(rep);
  }
  out.element = element_value(spec_, array, *i);
  return out;
}

std::optional<core::Millis> WorldService::block_reported(const std::string& from, const std::string& to,
                                                         const std::string& place, std::optional<double> expires_in_s,
                                                         const std::string& why) {
  std::optional<core::Millis> expires;
  if (!from.empty()) {
    if (auto* c = find_connection(from, to)) {
      c->blocked = true;
      expires = set_expiry({{}, c->from, c->to}, expires_in_s);
      store_.set_connection_blocked(c->from, c->to, true);
    }
  } else {
    for (auto& p : spec_.places)
      if (p.name == place) {
        p.blocked = true;
        expires = set_expiry({p.name, {}, {}}, expires_in_s);
        store_.set_place_blocked(p.name, true);
      }
  }
  json changed = {{"reason", why}};
  if (expires) changed["expires_in_s"] = static_cast<double>(*expires) / 1000.0;
  bus_.publish(EventKind::world_changed, changed);
  return expires;
}

bool WorldService::lift_expired() {
  const auto now = clock_.steady_now();
  bool any = false;
  for (auto it = expiry_.begin(); it != expiry_.end();) {
    if (it->second > now) {
      ++it;
      continue;
    }
    const BlockKey key = it->first;
    it = expiry_.erase(it);
    std::string what;
    if (!key.place.empty()) {
      for (auto& p : spec_.places)
        if (p.name == key.place && p.blocked) {
          p.blocked = false;
          store_.set_place_blocked(key.place, false);
          what = "place " + key.place;
        }
    } else if (auto* c = find_connection(key.from, key.to); c && c->blocked) {
      c->blocked = false;
      store_.set_connection_blocked(c->from, c->to, false);
      what = "connection " + c->from + "-" + c->to;
    }
    if (what.empty()) continue;  // unblocked or removed meanwhile
    spdlog::info("{} unblocked: its block expired", what);
    bus_.publish(EventKind::world_changed, {{"reason", what + " unblocked: its block expired"}});
    any = true;
  }
  return any;
}

std::optional<core::Clock::SteadyTime> WorldService::next_expiry() const {
  std::optional<core::Clock::SteadyTime> next;
  for (const auto& [key, at] : expiry_)
    if (!next || at < *next) next = at;
  return next;
}

void WorldService::apply_completion(const core::World& w, const core::Action& a) {
  if (!a.robot.valid() || a.robot.v >= w.robot_count()) return;
  const auto& name = w.robot(a.robot).name;
  auto* r = robot(name);
  if (!r) return;
  const auto before = *r;
  core::apply_effect(spec_, w, a);
  if (r->place != before.place) {
    store_.set_robot_state(name, r->place, r->status);
    bus_.transient(EventKind::robot_position, {{"robot", name}, {"place", r->place}});
  }
  if (a.object.valid() && a.object.v < w.object_count() &&
      (a.type == core::ActionType::pick_up || a.type == core::ActionType::drop_off)) {
    const auto& object = w.object(a.object).name;
    for (const auto& o : spec_.objects)
      if (o.name == object) store_.set_object_location(o.name, o.place, o.used_by);
  }
}

void WorldService::set_robot_status(const std::string& name, core::RobotStatus status, const std::string& place) {
  auto* r = robot(name);
  if (!r) return;
  r->status = status;
  if (!place.empty()) r->place = place;
  store_.set_robot_state(name, r->place, r->status);
}

bool WorldService::release_lost_hold(const std::string& robot) {
  auto it = lost_holds_.find(robot);
  if (it == lost_holds_.end()) return false;
  const auto place = it->second;
  lost_holds_.erase(it);
  if (!find_element(spec_, "places", place)) return false;  // the place is gone (the world was edited)
  spdlog::info("robot {} says where it is: the place held for it, {}, is unblocked", robot, place);
  (void)set_blocked("places", place, false, std::nullopt,
                    ": robot " + robot + ", lost while entering it, says where it is");
  return true;
}

void WorldService::apply_changes(const std::vector<core::WorldChange>& changes) {
  for (const auto& c : changes) {
    using K = core::WorldChange::Kind;
    if (c.kind == K::block_connection) {
      for (auto& sc : spec_.connections)
        if ((sc.from == c.from && sc.to == c.to) || (sc.from == c.to && sc.to == c.from)) sc.blocked = true;
      store_.set_connection_blocked(c.from, c.to, true);
    } else if (c.kind == K::block_place) {
      for (auto& sp : spec_.places)
        if (sp.name == c.place) sp.blocked = true;
      store_.set_place_blocked(c.place, true);
      if (!c.robot.empty()) {
        lost_holds_[c.robot] = c.place;
        spdlog::warn(
            "place {} blocked: robot {} was lost while entering it and may be there (unblocked when it says "
            "where it is, or by an operator)",
            c.place, c.robot);
      }
    } else if (c.kind == K::robot_out_of_service || c.kind == K::robot_lost) {
      set_robot_status(c.robot, c.kind == K::robot_lost ? core::RobotStatus::lost : core::RobotStatus::out_of_service,
                       c.place);
    } else if (c.kind == K::object_left) {
      for (auto& o : spec_.objects)
        if (o.name == c.object) {
          o.place = c.place;
          o.used_by.clear();
          o.used_from.clear();
          store_.set_object_location(o.name, o.place, o.used_by);
        }
      bus_.publish(EventKind::world_changed,
                   {{"reason", "object " + c.object + " left by robot " + c.robot + " in " + c.place}});
    }
  }
}

}  // namespace fleetd::server
