// The robot protocol against its documentation: every message fleetd builds satisfies its JSON Schema in
// docs/schemas/, every documented robot message parses, and what the schema refuses the parser refuses.
// (A small checker for the schema subset the files use: type, const, enum, required, nested objects, not,
// exclusiveMinimum and maximum.)
#include <fleetd/api/robot_protocol.hpp>

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <fstream>

namespace fleetd::api::robot {
namespace {

using nlohmann::json;

json load_schema(const std::string& type) {
  std::ifstream in(std::string(FLEETD_SOURCE_DIR) + "/docs/schemas/robot." + type + ".schema.json");
  EXPECT_TRUE(in) << "no schema for " << type;
  return json::parse(in);
}

/// Empty when `v` satisfies `s`; otherwise what is wrong.
std::string check(const json& s, const json& v, const std::string& at = "$") {
  if (s.contains("const") && v != s["const"]) return at + ": expected " + s["const"].dump();
  if (s.contains("not") && check(s["not"], v, at).empty()) return at + ": matches what 'not' excludes";
  if (v.is_number() && s.contains("exclusiveMinimum") && !(v.get<double>() > s["exclusiveMinimum"].get<double>()))
    return at + ": not above " + s["exclusiveMinimum"].dump();
  if (v.is_number() && s.contains("maximum") && v.get<double>() > s["maximum"].get<double>())
    return at + ": above " + s["maximum"].dump();
  if (s.contains("enum") && std::find(s["enum"].begin(), s["enum"].end(), v) == s["enum"].end())
    return at + ": not in enum";
  if (s.contains("type")) {
    auto t = s["type"].get<std::string>();
    bool ok = (t == "object" && v.is_object()) || (t == "string" && v.is_string()) ||
              (t == "integer" && v.is_number_integer()) || (t == "number" && v.is_number()) ||
              (t == "boolean" && v.is_boolean()) || (t == "array" && v.is_array());
    if (!ok) return at + ": expected " + t;
    if (t == "string" && s.contains("minLength") && v.get<std::string>().size() < s["minLength"].get<std::size_t>())
      return at + ": too short";
  }
  if (v.is_object()) {
    const json required = s.value("required", json::array()), props = s.value("properties", json::object()),
               all_of = s.value("allOf", json::array());
    for (const auto& r : required)
      if (!v.contains(r.get<std::string>())) return at + ": missing " + r.get<std::string>();
    for (const auto& [k, sub] : props.items())
      if (v.contains(k))
        if (auto e = check(sub, v[k], at + "." + k); !e.empty()) return e;
    for (const auto& rule : all_of)
      if (check(rule["if"], v, at).empty())
        if (auto e = check(rule["then"], v, at); !e.empty() && !rule["then"].contains("anyOf")) return e;
  }
  if (v.is_array() && s.contains("items"))
    for (std::size_t i = 0; i < v.size(); ++i)
      if (auto e = check(s["items"], v[i], at + "[" + std::to_string(i) + "]"); !e.empty()) return e;
  return {};
}

TEST(RobotProtocol, ServerMessagesSatisfyTheirSchemas) {
  ActionOut a;
  a.id = "3.7";
  a.type = "goto_place";
  a.from = "corridor504";
  a.place = "corridor503";
  a.planned_start_ms = 3341;
  a.duration_ms = 3340;
  a.mission = "m1";
  auto in_flight = a;  // a welcome's actions carry their state
  in_flight.state = "started";
  std::vector<std::pair<std::string, std::string>> msgs = {
      {"welcome", welcome("robot1", "corridor504", "busy", 5000, {in_flight}, false)},
      {"action", action(a)},
      {"cancel", cancel("3.7", "re-planning")},
      {"stop", stop("emergency stop")},
      {"resume", resume()},
      {"error", error("bad_field", "'action_id' is required", "action_id")},
  };
  for (const auto& [type, text] : msgs) {
    auto j = json::parse(text);
    EXPECT_EQ(check(load_schema(type), j), "") << type << ": " << text;
  }
  EXPECT_EQ(json::parse(action(a))["args"]["to"], "corridor503");
}

TEST(RobotProtocol, DocumentedRobotMessagesParseAndTheRestIsRefused) {
  std::vector<std::string> good = {
      R"({"type":"hello","robot":"robot1","protocol":1,"place":"corridor504"})",
      R"({"type":"heartbeat","place":"corridor504","position":{"x":1,"y":2.5}})",
      R"({"type":"heartbeat"})",
      R"({"type":"action_started","action_id":"1.0"})",
      R"({"type":"action_completed","action_id":"1.0"})",
      R"({"type":"action_failed","action_id":"1.0","reason":"blocked","connection":{"from":"a","to":"b"}})",
      R"({"type":"action_failed","action_id":"1.0","reason":"blocked","place":"a"})",
      R"({"type":"action_failed","action_id":"1.0","reason":"blocked","place":"a","expires_in_s":30.5})",
      R"({"type":"action_failed","action_id":"1.0","reason":"breakdown"})",
      R"({"type":"action_failed","action_id":"1.0","reason":"other","message":"gripper jammed"})",
  };
  for (const auto& text : good) {
    auto j = json::parse(text);
    EXPECT_EQ(check(load_schema(j["type"]), j), "") << text;
    EXPECT_NO_THROW((void)parse(text)) << text;
  }
  auto f = std::get<ActionFailed>(parse(good[5]));
  EXPECT_EQ(f.reason, FailureReason::blocked);
  EXPECT_EQ(f.connection_to, "b");
  EXPECT_FALSE(f.expires_in_s);
  EXPECT_EQ(std::get<ActionFailed>(parse(good[7])).expires_in_s, 30.5);

  // refused by the schema and by the parser alike
  std::vector<std::string> bad = {
      R"({"type":"hello","robot":"robot1"})",
      R"({"type":"hello","robot":"","protocol":1})",
      R"({"type":"action_started"})",
      R"({"type":"action_completed","action_id":7})",
      R"({"type":"action_failed","action_id":"1.0","reason":"tired"})",
      R"({"type":"heartbeat","position":{"x":1}})",
      R"({"type":"action_failed","action_id":"1.0","reason":"blocked","place":"a","expires_in_s":0})",
      R"({"type":"action_failed","action_id":"1.0","reason":"blocked","place":"a","expires_in_s":1e9})",
      R"({"type":"action_failed","action_id":"1.0","reason":"breakdown","expires_in_s":5})",
  };
  for (const auto& text : bad) {
    auto j = json::parse(text);
    EXPECT_NE(check(load_schema(j["type"]), j), "") << "schema accepts " << text;
    EXPECT_THROW((void)parse(text), ProtocolError) << text;
  }
  for (const auto& text : {"[1,2]", "nope", R"({"type":"dance"})"}) EXPECT_THROW((void)parse(text), ProtocolError);
  try {
    (void)parse(R"({"type":"action_failed","action_id":"1.0","reason":"other"})");
    FAIL();
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.code(), "bad_field");
    EXPECT_EQ(e.field(), "message");
  }
}

}  // namespace
}  // namespace fleetd::api::robot
