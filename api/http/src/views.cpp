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

}  // namespace fleetd::api
