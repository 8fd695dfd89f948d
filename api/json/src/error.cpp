#include "reader.hpp"

#include <fleetd/json/limits.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <set>
#include <sstream>

namespace fleetd::json::detail {

void fail(const std::string& field, const char* code, const std::string& message) {
  throw JsonError(field, code, message);
}

json parse(std::string_view text) { return parse_document(text); }

std::string join(const std::string& path, std::string_view key) {
  return path.empty() ? std::string(key) : path + "." + std::string(key);
}

std::string index(const std::string& path, std::size_t i) { return path + "[" + std::to_string(i) + "]"; }

const char* type_name(const json& j) { return j.type_name(); }

core::Millis seconds_to_ms(double s, const std::string& field) {
  // a year of seconds is far beyond any action; the bound keeps the ms value exact and away from overflow
  if (!std::isfinite(s) || std::fabs(s) > 1e9) fail(field, code::bad_value, "seconds out of range");
  return static_cast<core::Millis>(std::llround(s * 1000.0));
}

double ms_to_seconds(core::Millis ms) { return static_cast<double>(ms) / 1000.0; }

std::string number_text(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

void check_name(std::string_view name, const std::string& field) {
  if (auto why = name_problem(name); !why.empty()) {
    std::string shown(name.substr(0, 40));
    for (auto& c : shown)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
    fail(field, code::bad_name, "'" + shown + (name.size() > 40 ? "...'" : "'") + " " + why);
  }
}

Object::Object(const json& j, std::string path, const std::vector<std::string_view>& known, std::string_view what)
    : j_(j), path_(std::move(path)) {
  if (!j.is_object())
    fail(path_, code::wrong_type, "expected " + std::string(what) + " (a JSON object), got " + type_name(j));
  for (const auto& [key, value] : j.items()) {
    if (std::find(known.begin(), known.end(), std::string_view(key)) == known.end()) {
      std::string list;
      for (auto k : known) list += (list.empty() ? "" : ", ") + std::string(k);
      fail(join(path_, key), code::unknown_field, "unknown field '" + key + "' (known: " + list + ")");
    }
  }
}

bool Object::has(std::string_view key) const { return find(key) != nullptr; }

const json* Object::find(std::string_view key) const {
  auto it = j_.find(key);
  return it == j_.end() ? nullptr : &*it;
}

const json& Object::require(std::string_view key) const {
  const json* v = find(key);
  if (!v) fail(path(key), code::missing_field, "required field '" + std::string(key) + "' is missing");
  return *v;
}

std::string as_string(const json& v, const std::string& field) {
  if (!v.is_string()) fail(field, code::wrong_type, std::string("expected a string, got ") + type_name(v));
  return v.get<std::string>();
}

double as_number(const json& v, const std::string& field) {
  if (!v.is_number()) fail(field, code::wrong_type, std::string("expected a number, got ") + type_name(v));
  return v.get<double>();
}

std::string Object::string(std::string_view key) const { return as_string(require(key), path(key)); }

std::string Object::name(std::string_view key) const {
  auto s = string(key);
  check_name(s, path(key));
  return s;
}

std::string Object::string_or(std::string_view key, std::string fallback) const {
  const json* v = find(key);
  return v ? as_string(*v, path(key)) : std::move(fallback);
}

double Object::number(std::string_view key) const { return as_number(require(key), path(key)); }

double Object::number_or(std::string_view key, double fallback) const {
  const json* v = find(key);
  return v ? as_number(*v, path(key)) : fallback;
}

std::int64_t Object::integer_or(std::string_view key, std::int64_t fallback) const {
  const json* v = find(key);
  if (!v) return fallback;
  if (!v->is_number_integer())
    fail(path(key), code::wrong_type, std::string("expected an integer, got ") + type_name(*v));
  if (v->is_number_unsigned() && v->get<std::uint64_t>() > static_cast<std::uint64_t>(INT32_MAX))
    fail(path(key), code::bad_value, "integer out of range");
  const auto x = v->get<std::int64_t>();
  if (x > INT32_MAX || x < INT32_MIN) fail(path(key), code::bad_value, "integer out of range");
  return x;
}

bool Object::boolean_or(std::string_view key, bool fallback) const {
  const json* v = find(key);
  if (!v) return fallback;
  if (!v->is_boolean()) fail(path(key), code::wrong_type, std::string("expected true or false, got ") + type_name(*v));
  return v->get<bool>();
}

std::vector<std::string> Object::strings_or(std::string_view key) const {
  const json* v = find(key);
  std::vector<std::string> out;
  if (!v) return out;
  if (!v->is_array())
    fail(path(key), code::wrong_type, std::string("expected an array of strings, got ") + type_name(*v));
  for (std::size_t i = 0; i < v->size(); ++i) out.push_back(as_string((*v)[i], index(path(key), i)));
  return out;
}

const json& Object::array(std::string_view key) const {
  const json& v = require(key);
  if (!v.is_array()) fail(path(key), code::wrong_type, std::string("expected an array, got ") + type_name(v));
  return v;
}

const json* Object::array_or_null(std::string_view key) const {
  const json* v = find(key);
  if (v && !v->is_array()) fail(path(key), code::wrong_type, std::string("expected an array, got ") + type_name(*v));
  return v;
}

}  // namespace fleetd::json::detail
