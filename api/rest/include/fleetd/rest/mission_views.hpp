// A mission record as the REST API shows it (components.json, Mission).
#pragma once

#include <fleetd/storage/records.hpp>

#include <nlohmann/json_fwd.hpp>

#include <optional>
#include <string>

namespace fleetd::rest {

/// The record's JSON view; `assigned_robot` is the robot its plan gave it (Fleet::assigned_robot).
[[nodiscard]] nlohmann::json mission_json(const storage::MissionRecord& m,
                                          const std::optional<std::string>& assigned_robot);
/// mission_json(m, none).dump(), written directly without building the value: the 201 of every submission
/// carries it (a new mission has no robot assigned yet).
[[nodiscard]] std::string mission_text(const storage::MissionRecord& m);

}  // namespace fleetd::rest
