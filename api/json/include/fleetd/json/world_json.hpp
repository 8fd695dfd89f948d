// World files: JSON <-> core::WorldSpec, in the format of docs/world-format.md. Loading checks the format
// (types, required and unknown fields, `inside` naming one stem) and then every core::World rule, so a
// file that loads is a valid World; every failure is a JsonError naming the JSON path and the rule.
#pragma once

#include <fleetd/core/world.hpp>
#include <fleetd/core/world_element.hpp>
#include <fleetd/json/error.hpp>

#include <nlohmann/json_fwd.hpp>

#include <filesystem>
#include <string>
#include <string_view>

namespace fleetd::json {

/// Parses and checks the format only (not the core::World rules).
[[nodiscard]] core::WorldSpec world_spec_from_json(const nlohmann::json& j);
/// Parses, checks the format and the core::World rules (the spec is returned only if a World can be built).
[[nodiscard]] core::WorldSpec world_from_json(std::string_view text);
/// Builds the World from a spec, turning core::WorldError into a JsonError with the spec's JSON path.
[[nodiscard]] core::World checked_world(const core::WorldSpec& spec);

[[nodiscard]] nlohmann::json world_to_json_value(const core::WorldSpec& spec);
/// One element per line, fields at their defaults left out; world_from_json(world_to_json(s)) == s.
[[nodiscard]] std::string world_to_json(const core::WorldSpec& spec);

/// One element as it appears in its array of a world file (the REST world resources' bodies).
[[nodiscard]] nlohmann::json element_to_json_value(const core::WorldElement& e);
/// Parses one element of `kind` with the world format's own reader: strict fields, and error fields named
/// within the element ("speed", not "robots[0].speed").
[[nodiscard]] core::WorldElement element_from_json(core::ElementKind kind, const nlohmann::json& j);

/// Reads, parses and validates a world file. JsonError code io_error when it cannot be read.
[[nodiscard]] core::World load_world_file(const std::filesystem::path& path);
[[nodiscard]] std::string read_text_file(const std::filesystem::path& path);

}  // namespace fleetd::json
