// The one error type of the JSON mapping: what is wrong (a stable rule code) and where (a JSON path such as
// `places[3].inside` or `missions[2].duration_s`). The REST layer turns it into a 4xx body as it is.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>

namespace fleetd::json {

/// Rule codes of the mapping itself; a world that breaks a core::World rule keeps core's code
/// (duplicate_id, bad_distance, place_occupied, ...).
namespace code {
inline constexpr const char* malformed_json = "malformed_json";      // not JSON at all; see byte_offset/line
inline constexpr const char* duplicate_key = "duplicate_key";        // one key twice in one JSON object
inline constexpr const char* wrong_type = "wrong_type";              // e.g. a string where a number belongs
inline constexpr const char* missing_field = "missing_field";        // a required field is absent
inline constexpr const char* unknown_field = "unknown_field";        // a field the format does not have
inline constexpr const char* bad_value = "bad_value";                // right type, value out of its set/range
inline constexpr const char* inside_two_stems = "inside_two_stems";  // `inside` lists two or more places
inline constexpr const char* duplicate_id = "duplicate_id";          // two missions with one id
inline constexpr const char* io_error = "io_error";                  // a file could not be read
}  // namespace code

struct JsonError : std::runtime_error {
  JsonError(std::string field_, std::string code_, const std::string& message, std::string element_ = {})
      : std::runtime_error((field_.empty() ? std::string("(document)") : field_) + ": " + message + " [" + code_ + "]"),
        field(std::move(field_)), code(std::move(code_)), message(message), element(std::move(element_)) {}

  std::string field;            // JSON path of the offending value; empty = the whole document
  std::string code;             // stable rule code (see `code` above, or core::WorldError::rule())
  std::string message;          // what() without the field and the code
  std::string element;          // the world element core names ("place corridor101"), when core found the problem
  std::size_t byte_offset = 0;  // malformed_json: where parsing stopped (0-based byte offset)
  std::size_t line = 0;         // malformed_json: 1-based line of byte_offset; 0 otherwise
};

}  // namespace fleetd::json
