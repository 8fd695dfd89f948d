// Private helpers of fleetd_json: strict reading of JSON objects with a path for every error.
#pragma once

#include <fleetd/core/types.hpp>
#include <fleetd/json/error.hpp>

#include <nlohmann/json.hpp>

#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fleetd::json::detail {

using nlohmann::json;

[[noreturn]] void fail(const std::string& field, const char* code, const std::string& message);

/// Parses text; malformed JSON becomes JsonError{code malformed_json, byte_offset, line}.
[[nodiscard]] json parse(std::string_view text);

[[nodiscard]] std::string join(const std::string& path, std::string_view key);
[[nodiscard]] std::string index(const std::string& path, std::size_t i);
[[nodiscard]] const char* type_name(const json& j);

/// Seconds (JSON) to milliseconds (core), rounded to the nearest ms; rejects non-finite or absurd values.
[[nodiscard]] core::Millis seconds_to_ms(double s, const std::string& field);
[[nodiscard]] double ms_to_seconds(core::Millis ms);
/// A limit as people write it: 1000000, 0.001.
[[nodiscard]] std::string number_text(double v);
/// Fails with bad_name at `field` if `name` cannot be an id.
void check_name(std::string_view name, const std::string& field);

/// A JSON object at `path` whose keys must all be in `known`; accessors fail with the field's path.
class Object {
 public:
  Object(const json& j, std::string path, const std::vector<std::string_view>& known, std::string_view what = "object");

  [[nodiscard]] bool has(std::string_view key) const;
  [[nodiscard]] const json* find(std::string_view key) const;
  [[nodiscard]] const json& require(std::string_view key) const;
  [[nodiscard]] std::string path(std::string_view key) const { return join(path_, key); }
  [[nodiscard]] const std::string& path() const { return path_; }

  [[nodiscard]] std::string string(std::string_view key) const;  // required
  [[nodiscard]] std::string string_or(std::string_view key, std::string fallback) const;
  /// A required string that is an id (fleetd::json::name_problem); empty is left to core's missing_id.
  [[nodiscard]] std::string name(std::string_view key) const;
  [[nodiscard]] double number(std::string_view key) const;  // required
  [[nodiscard]] double number_or(std::string_view key, double fallback) const;
  [[nodiscard]] std::int64_t integer_or(std::string_view key, std::int64_t fallback) const;
  [[nodiscard]] bool boolean_or(std::string_view key, bool fallback) const;
  [[nodiscard]] std::vector<std::string> strings_or(std::string_view key) const;  // absent = empty
  [[nodiscard]] const json& array(std::string_view key) const;                    // required
  [[nodiscard]] const json* array_or_null(std::string_view key) const;

 private:
  const json& j_;
  std::string path_;
};

[[nodiscard]] std::string as_string(const json& v, const std::string& field);
[[nodiscard]] double as_number(const json& v, const std::string& field);

}  // namespace fleetd::json::detail
