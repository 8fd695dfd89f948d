// What the REST API answers about the fleet at run time, as typed values: the kernel fills them (a copy of a
// few fields per robot, cheap on its thread) and the caller's thread turns them into JSON here.
#pragma once

#include <fleetd/api/robot_protocol.hpp>
#include <fleetd/core/world.hpp>

#include <nlohmann/json_fwd.hpp>

#include <optional>
#include <string>
#include <vector>

namespace fleetd::api {

/// One robot as GET /robots/{id} shows it (components.json, RobotRuntime).
struct RobotView {
  std::string name, place, status;
  bool connected = false, paused = false;
  std::optional<core::Position> position;          // null until the robot has said
  std::string reported_place;                      // empty: null
  std::optional<robot::ActionOut> current_action;  // with its state
};

/// GET /robots: every robot in the world's order, and whether the fleet is paused.
struct FleetView {
  std::vector<RobotView> robots;
  bool paused = false;
};

[[nodiscard]] nlohmann::json to_json(const RobotView& r);
[[nodiscard]] nlohmann::json to_json(const FleetView& f);

}  // namespace fleetd::api
