// Plans as JSON, for `fleetctl plan --json` and the REST API: fine and coarse actions by name with times in
// seconds, the groups, the mission assignment, the failures and the statistics of the paper's Table 5.
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/world.hpp>
#include <fleetd/json/error.hpp>

#include <nlohmann/json_fwd.hpp>

#include <string>
#include <string_view>
#include <vector>

namespace fleetd::json {

[[nodiscard]] nlohmann::json action_to_json_value(const core::World& world,
                                                  const std::vector<core::MissionSpec>& missions,
                                                  const core::Action& action);
[[nodiscard]] nlohmann::json plan_to_json_value(const core::World& world,
                                                const std::vector<core::MissionSpec>& missions, const core::Plan& plan);
[[nodiscard]] std::string plan_to_json(const core::World& world, const std::vector<core::MissionSpec>& missions,
                                       const core::Plan& plan);

/// The inverse of plan_to_json for the same world and missions (names resolved against them).
/// stats.times and the search counters are read back as written. Throws JsonError.
[[nodiscard]] core::Plan plan_from_json(const core::World& world, const std::vector<core::MissionSpec>& missions,
                                        std::string_view text);

}  // namespace fleetd::json
