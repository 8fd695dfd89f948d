// What the REST API answers about the fleet at run time, as typed values: the kernel fills them (a copy of a
// few fields per robot, cheap on its thread) and the caller's thread turns them into JSON here.
#pragma once

#include <fleetd/api/robot_protocol.hpp>
#include <fleetd/core/world.hpp>

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <cstdint>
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

/// GET /healthz: what the kernel is doing.
struct HealthView {
  std::string world;
  std::size_t queued = 0;            // missions waiting for a planning round
  bool planning = false;             // a round runs
  bool replanning = false;           // a re-plan is in flight
  std::optional<std::int64_t> plan;  // the plan in execution (or the last one)
  bool plan_open = false;            // ... and it still executes
  bool paused = false;               // the fleet (emergency stop)
};

/// POST /plans/replan's 202: whether an operator's fleet re-plan was taken, and of which plan.
struct ReplanRequestView {
  bool requested = false;
  std::string reason;  // why not (nothing executes: the queued missions are planned anyway)
  std::optional<std::int64_t> plan;
};

/// The first frame of an operator's event stream: the fleet as it is when the stream starts (every event
/// after it is one the operator hears). docs/rest-api.md, "Event stream".
struct OperatorSnapshotView {
  struct Mission {
    std::string id, type, status;
  };
  struct Plan {
    std::int64_t id = 0;
    bool open = false;
    std::size_t actions = 0;
  };
  std::vector<RobotView> robots;
  std::vector<Mission> missions;  // the ones not ended
  std::optional<Plan> plan;       // the plan in execution (or the last one)
  bool paused = false;
  std::string world;
  std::vector<std::string> kinds;  // the event kinds the stream carries
};

[[nodiscard]] nlohmann::json to_json(const RobotView& r);
[[nodiscard]] nlohmann::json to_json(const OperatorSnapshotView& s);
[[nodiscard]] nlohmann::json to_json(const FleetView& f);
[[nodiscard]] nlohmann::json to_json(const HealthView& h);
[[nodiscard]] nlohmann::json to_json(const ReplanRequestView& r);

}  // namespace fleetd::api
