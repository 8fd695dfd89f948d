// The bounds every reader of client input keeps (docs/security.md): JSON nesting depth, names, and the sizes
// of what one document may ask for. A document is checked against them before any work that grows with its
// depth or its numbers, so no request can drive a recursion deep or a loop long.
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <string>
#include <string_view>

namespace fleetd::json {

namespace limits {
inline constexpr std::size_t max_depth = 32;            // nested arrays/objects in one document
inline constexpr std::size_t max_name_length = 128;     // bytes of an id (place, robot, object, mission, type)
inline constexpr std::size_t max_text_length = 1024;    // bytes of free text (a world's name)
inline constexpr std::size_t max_missions = 1000;       // missions in one document (one POST)
inline constexpr std::size_t max_patrol_places = 100;   // places one patrol visits per round
inline constexpr int max_rounds = 100;                  // rounds of one patrol
inline constexpr std::size_t max_patrol_visits = 1000;  // places x rounds of one patrol
inline constexpr double max_coordinate = 1e6;           // metres, |x| and |y| of a place
inline constexpr double max_distance = 1e6;             // metres, a connection's length
inline constexpr double min_speed = 1e-3;               // m/s
inline constexpr double max_speed = 100;                // m/s
inline constexpr double max_action_seconds = 1e6;       // a robot's pick_up_s etc., a mission's duration_s
}  // namespace limits

/// Codes of the bounds (the other codes are in error.hpp).
namespace code {
inline constexpr const char* too_deep = "too_deep";  // nested deeper than limits::max_depth
inline constexpr const char* bad_name = "bad_name";  // an id too long or with a character ids may not have
}  // namespace code

/// The deepest nesting of arrays and objects in `text`, counting only until `stop_at` is exceeded (strings
/// and their escapes are skipped; the text need not be valid JSON). Linear, no allocation, no recursion.
[[nodiscard]] std::size_t nesting_depth(std::string_view text, std::size_t stop_at = limits::max_depth);

/// Parses a client's document strictly: nesting at most limits::max_depth (checked before parsing), no key
/// twice in one object, numbers that fit a double. Throws JsonError: malformed_json (with byte_offset and
/// line), too_deep, duplicate_key (with the key's path). Never throws anything else but std::bad_alloc.
[[nodiscard]] nlohmann::json parse_document(std::string_view text);

/// Why `name` cannot be an id, or empty if it can: at most limits::max_name_length bytes, no control
/// characters, no space and none of / \ ? # % (an id is a URL path segment and a log word).
[[nodiscard]] std::string name_problem(std::string_view name);

}  // namespace fleetd::json
