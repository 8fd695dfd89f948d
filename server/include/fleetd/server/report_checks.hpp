// What a robot reports is checked against the plan and the map before fleetd believes it (issue 12): a
// blocked report must name a connection or place the world has, on or next to the reporter's remaining
// route. A pure function of what it is given, so that it is tested without a daemon.
#pragma once

#include <fleetd/api/robot_protocol.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/world.hpp>
#include <fleetd/server/dispatcher.hpp>

#include <optional>
#include <string>
#include <vector>

namespace fleetd::server {

/// Why a report is not believed: the robot gets an `error` with these and nothing changes.
struct ReportRefusal {
  std::string code;     // unknown_connection, unknown_place, not_on_route
  std::string message;  // names what is wrong and where
  std::string field;    // the report's field: connection, place
};

/// The places of robot `actions[index].robot`'s remaining route in `plan_world`: action `index` and every later
/// action of that robot that is not final (moves give both ends), in plan order, without repeats.
[[nodiscard]] std::vector<std::string> remaining_route(const core::World& plan_world,
                                                       const std::vector<core::Action>& actions,
                                                       const std::vector<ActionState>& states, std::size_t index);

/// Checks an action_failed report of action `index` against the plan and `world` (the world as it is now).
/// A blocked connection must exist (either direction) and touch the route; a blocked place must exist and be
/// on the route or connected to a place on it. Breakdowns and `other` are the robot's own business: ok.
[[nodiscard]] std::optional<ReportRefusal> check_failure_report(const core::World& plan_world,
                                                                const std::vector<core::Action>& actions,
                                                                const std::vector<ActionState>& states,
                                                                std::size_t index, const core::WorldSpec& world,
                                                                const api::robot::ActionFailed& report);

}  // namespace fleetd::server
