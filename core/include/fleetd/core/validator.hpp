// The independent plan validator: checks a fine plan against the world on its own, sharing no code with
// the planners (only the data types). It is the oracle of every planner test and the last gate before a
// plan is stored or dispatched.
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/world.hpp>

#include <optional>
#include <string>
#include <vector>

namespace fleetd::core {

struct Violation {
  std::string rule;     // stable code: connectivity, can_go_through, occupancy, object_in_use, can_use,
                        // object_not_there, goal_not_reached, overlap, bad_action, blocked, ...
  std::string robot;    // robot name
  Millis time = 0;      // when it happens
  std::string place;    // where (place name), may be empty
  std::string message;  // one sentence for people
};

struct ValidationResult {
  std::optional<Violation> violation;  // the first violation in time order; empty = valid
  [[nodiscard]] bool ok() const { return !violation.has_value(); }
};

/// Checks `plan.actions` (fine level) against `world` (start state: robot places, object places/holders,
/// blocked elements) and the missions. Missions listed in plan.failures are not required to be reached.
/// `fixed` are actions of robots outside the plan (kept groups) that the plan must not conflict with.
[[nodiscard]] ValidationResult validate(const World& world, const std::vector<MissionSpec>& missions, const Plan& plan,
                                        const std::vector<Action>& fixed = {});

}  // namespace fleetd::core
