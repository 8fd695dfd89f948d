// Private JSON mapping for storage's JSON columns. Deliberately not the public wire format (api/json): the
// column format only has to round-trip exactly and stay readable by later migrations. Durations are ms.
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/storage/records.hpp>

#include <string>
#include <string_view>
#include <vector>

namespace fleetd::storage::codec {

[[nodiscard]] std::string mission_to_json(const core::MissionSpec& m);
[[nodiscard]] core::MissionSpec mission_from_json(std::string_view text);

[[nodiscard]] std::string strings_to_json(const std::vector<std::string>& v);
[[nodiscard]] std::vector<std::string> strings_from_json(std::string_view text);

[[nodiscard]] std::string groups_to_json(const std::vector<std::vector<std::string>>& groups);
[[nodiscard]] std::vector<std::vector<std::string>> groups_from_json(std::string_view text);

[[nodiscard]] std::string stats_to_json(const core::PlanStats& s);
[[nodiscard]] core::PlanStats stats_from_json(std::string_view text);

[[nodiscard]] std::string failures_to_json(const std::vector<core::MissionFailure>& f);
[[nodiscard]] std::vector<core::MissionFailure> failures_from_json(std::string_view text);

}  // namespace fleetd::storage::codec
