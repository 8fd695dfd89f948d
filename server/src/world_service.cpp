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

[[noreturn]] void throw_json_error(const fleetd::json::JsonError& e, ErrorKind kind) {
  throw DomainError(kind, e.code, e.what(), e.field);
}

DomainError unknown(core::ElementKind kind, const std::string& name) {
  return DomainError(ErrorKind::not_found, "not_found",
                     "no " + std::string(core::plural(kind)) + " element '" + name + "'");
}

}  // namespace

void WorldService::load(core::WorldSpec spec) {
  spec_ = std::move(spec);
  names_changed();
}

const core::RobotSpec* WorldService::robot(const std::string& name) const {
  auto it = robot_index_.find(name);
  return it == robot_index_.end() ? nullptr : &spec_.robots[it->second];
}

core::RobotSpec* WorldService::robot(const std::string& name) {
  auto it = robot_index_.find(name);
  return it == robot_index_.end() ? nullptr : &spec_.robots[it->second];
}

std::shared_ptr<const core::World> WorldService::names() const {
  std::lock_guard lk(names_mu_);
  return names_;
}

void WorldService::names_changed() {
  robot_index_.clear();
  for (std::size_t i = 0; i < spec_.robots.size(); ++i) robot_index_.emplace(spec_.robots[i].name, i);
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

std::size_t WorldService::index_of(core::ElementKind kind, const std::string& name) const {
  auto i = core::find_element(spec_, kind, name);
  if (!i) throw unknown(kind, name);
  return *i;
}

core::WorldElement WorldService::element(core::ElementKind kind, const std::string& name) const {
  return core::element_at(spec_, kind, index_of(kind, name));
}

core::WorldSpec WorldService::elements(core::ElementKind kind) const { return core::elements_of(spec_, kind); }

core::WorldElement WorldService::add(core::WorldElement e) {
  const auto kind = core::kind_of(e);
  const auto name = core::name_of(e);
  if (core::find_element(spec_, kind, name))
    throw DomainError(ErrorKind::conflict, "duplicate_id",
                      "the " + std::string(core::plural(kind)) + " element '" + name + "' exists already", "name");
  auto next = spec_;
  core::add_element(next, std::move(e));
  save(std::move(next));
  return element(kind, name);
}

core::WorldElement WorldService::edit(core::ElementKind kind, const std::string& name, const Edit& change) {
  const auto i = index_of(kind, name);
  const auto before = core::element_at(spec_, kind, i);
  auto after = change(before);
  if (core::kind_of(after) != kind || core::name_of(after) != core::name_of(before))
    throw DomainError(ErrorKind::bad_input, "bad_value",
                      "an element's name cannot be changed; remove it and add a new one", "name");
  auto next = spec_;
  core::set_element(next, i, std::move(after));
  save(std::move(next));
  return core::element_at(spec_, kind, i);
}

void WorldService::remove(core::ElementKind kind, const std::string& name) {
  const auto i = index_of(kind, name);
  auto next = spec_;
  core::erase_element(next, kind, i);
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

WorldService::BlockResult WorldService::set_blocked(core::ElementKind kind, const std::string& name, bool blocked,
                                                    std::optional<double> expires_in_s) {
  return set_blocked(kind, name, blocked, expires_in_s, " by an operator");
}

WorldService::BlockResult WorldService::set_blocked(core::ElementKind kind, const std::string& name, bool blocked,
                                                    std::optional<double> expires_in_s, const std::string& why) {
  if (kind != core::ElementKind::place && kind != core::ElementKind::connection)
    throw DomainError(ErrorKind::not_found, "not_found", "only places and connections can be blocked");
  const auto i = index_of(kind, name);
  if (expires_in_s && !blocked)
    throw DomainError(ErrorKind::bad_input, "bad_value", "only a block can expire", "expires_in_s");
  if (expires_in_s && !(*expires_in_s > 0 && *expires_in_s <= 7 * 24 * 3600))
    throw DomainError(ErrorKind::bad_input, "bad_value", "'expires_in_s' must be > 0 and at most 604800 (a week)",
                      "expires_in_s");
  BlockResult out;
  std::optional<core::Millis> expires;
  core::FailureReport rep;
  if (kind == core::ElementKind::place) {
    auto& p = spec_.places[i];
    p.blocked = blocked;
    store_.set_place_blocked(p.name, blocked);
    // whoever blocks or unblocks it now decides: a lost robot's hello no longer lifts it
    std::erase_if(lost_holds_, [&](const auto& hold) { return hold.second == p.name; });
    expires = set_expiry({p.name, {}, {}}, blocked ? expires_in_s : std::nullopt);
    rep.kind = core::ReportKind::blocked_place;
    rep.place = p.name;
  } else {
    auto& c = spec_.connections[i];
    c.blocked = blocked;
    store_.set_connection_blocked(c.from, c.to, blocked);
    expires = set_expiry({{}, c.from, c.to}, blocked ? expires_in_s : std::nullopt);
    rep.kind = core::ReportKind::blocked_connection;
    rep.from = c.from;
    rep.to = c.to;
  }
  std::string what =
      (kind == core::ElementKind::place ? "place " : "connection ") + name + (blocked ? " blocked" : " unblocked");
  json changed = {{"reason", what + why}};
  if (expires) changed["expires_in_s"] = static_cast<double>(*expires) / 1000.0;
  bus_.publish(EventKind::world_changed, changed);
  if (blocked) {
    rep.expires_in = expires;
    out.report = std::move(rep);
  }
  out.element = core::element_at(spec_, kind, i);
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
  if (!core::find_element(spec_, core::ElementKind::place, place))
    return false;  // the place is gone (the world was edited)
  spdlog::info("robot {} says where it is: the place held for it, {}, is unblocked", robot, place);
  (void)set_blocked(core::ElementKind::place, place, false, std::nullopt,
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
