#include <fleetd/api/views.hpp>

#include <nlohmann/json.hpp>

namespace fleetd::api {

using nlohmann::json;

json to_json(const RobotView& r) {
  json j = {{"name", r.name}, {"place", r.place}, {"status", r.status}};
  j["connected"] = r.connected;
  j["paused"] = r.paused;
  // always there: null until the robot has said
  j["position"] = r.position ? json{{"x", r.position->x}, {"y", r.position->y}} : json(nullptr);
  j["reported_place"] = r.reported_place.empty() ? json(nullptr) : json(r.reported_place);
  j["current_action"] = r.current_action ? robot::action_json(*r.current_action) : json(nullptr);  // with its state
  return j;
}

json to_json(const FleetView& f) {
  json robots = json::array();
  for (const auto& r : f.robots) robots.push_back(to_json(r));
  return {{"robots", std::move(robots)}, {"paused", f.paused}};
}

json to_json(const OperatorSnapshotView& s) {
  json robots = json::array();
  for (const auto& r : s.robots) robots.push_back(to_json(r));
  json missions = json::array();
  for (const auto& m : s.missions) missions.push_back({{"id", m.id}, {"type", m.type}, {"status", m.status}});
  json plan = nullptr;
  if (s.plan) plan = {{"id", s.plan->id}, {"open", s.plan->open}, {"actions", s.plan->actions}};
  return {{"type", "snapshot"}, {"robots", robots}, {"missions", missions}, {"plan", plan},
          {"paused", s.paused}, {"world", s.world}, {"kinds", s.kinds}};
}

json to_json(const HealthView& h) {
  return {{"status", "ok"},           {"world", h.world},           {"queued", h.queued},
          {"planning", h.planning},   {"replanning", h.replanning}, {"plan", h.plan ? json(*h.plan) : json(nullptr)},
          {"plan_open", h.plan_open}, {"paused", h.paused}};
}

json to_json(const ReplanRequestView& r) {
  json j = {{"requested", r.requested}, {"plan", r.plan ? json(*r.plan) : json(nullptr)}};
  if (r.requested) {
    j["scope"] = "fleet";
  } else {
    j["reason"] = r.reason;
  }
  return j;
}

}  // namespace fleetd::api
