// Mission files: JSON <-> core::MissionSpec, in the format of docs/mission-format.md. A document is one
// mission object, an array of them, or {"missions": [...]}; errors name the path as `missions[2].duration_s`
// (a single object's fields are named bare: `duration_s`). Durations are seconds in JSON, ms in core.
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/json/error.hpp>

#include <nlohmann/json_fwd.hpp>

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace fleetd::json {

/// One mission object; `path` prefixes error fields ("missions[2]"), `index` makes the default id m<index+1>.
[[nodiscard]] core::MissionSpec mission_from_json(const nlohmann::json& j, const std::string& path = {},
                                                  std::size_t index = 0);
/// Any of the three document forms. Ids are unique (duplicate_id otherwise).
[[nodiscard]] std::vector<core::MissionSpec> missions_from_json(const nlohmann::json& j);
[[nodiscard]] std::vector<core::MissionSpec> missions_from_json(std::string_view text);
/// A submission (POST /missions): any of the three forms; a mission without "id" keeps an empty one, for
/// the server to give.
[[nodiscard]] core::MissionSubmission submission_from_json(const nlohmann::json& j);

[[nodiscard]] nlohmann::json mission_to_json_value(const core::MissionSpec& m);
/// {"missions": [...]}, one mission per line.
[[nodiscard]] std::string missions_to_json(const std::vector<core::MissionSpec>& missions);

[[nodiscard]] std::vector<core::MissionSpec> load_missions_file(const std::filesystem::path& path);

}  // namespace fleetd::json
