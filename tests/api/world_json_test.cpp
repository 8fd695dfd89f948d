// World JSON: exact round trips, the checked-in config files, and one test per rule the loader enforces
// (format rules and the core::World rules it wraps), each checking the JSON path and the rule code.
#include <fleetd/core/generators.hpp>
#include <fleetd/json/world_json.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

namespace fleetd::json {
namespace {

using nlohmann::json;

const std::filesystem::path kSource = FLEETD_SOURCE_DIR;

/// A small valid world: stems A, B; leaves a1, a2 in A, b1 in B; a1-a2, a2-b1; r1 at a1, r2 at b1; box at a2,
/// a charger in B used from b1.
json small() {
  return json::parse(R"({
    "name": "small",
    "places": [
      {"name": "A", "type": "area", "position": {"x": 0, "y": 0}},
      {"name": "B", "type": "area", "position": {"x": 10, "y": 0}},
      {"name": "a1", "type": "corridor", "position": {"x": 0, "y": 0}, "inside": "A"},
      {"name": "a2", "type": "corridor", "position": {"x": 3, "y": 0}, "inside": ["A"]},
      {"name": "b1", "type": "corridor", "position": {"x": 10, "y": 0}, "inside": "B"}
    ],
    "connections": [
      {"from": "a1", "to": "a2", "distance": 3},
      {"from": "a2", "to": "b1", "distance": 7}
    ],
    "robots": [
      {"name": "r1", "place": "a1", "can_use": ["box", "charger"]},
      {"name": "r2", "place": "b1", "speed": 0.5, "pick_up_s": 2.5}
    ],
    "objects": [
      {"name": "box", "class": "box", "place": "a2"},
      {"name": "charger", "class": "charger", "place": "B", "used_from": ["b1"]}
    ]
  })");
}

void expect_error(const json& doc, const std::string& field, const std::string& code, const std::string& element = "") {
  try {
    (void)world_from_json(doc.dump());
    ADD_FAILURE() << "accepted a world that breaks " << code << ": " << doc.dump();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, code) << e.what();
    EXPECT_EQ(e.field, field) << e.what();
    if (!element.empty()) {
      EXPECT_EQ(e.element, element) << e.what();
    }
    EXPECT_NE(std::string(e.what()).find(code), std::string::npos);
  }
}

TEST(WorldJson, SmallWorldLoadsWithDefaults) {
  const auto s = world_from_json(small().dump());
  ASSERT_EQ(s.places.size(), 5u);
  EXPECT_EQ(s.places[3].inside, "A");  // the array-of-one form
  EXPECT_EQ(s.robots[0].speed, 1.0);
  EXPECT_EQ(s.robots[0].times, core::ActionTimes{});
  EXPECT_EQ(s.robots[1].speed, 0.5);
  EXPECT_EQ(s.robots[1].times.pick_up, 2'500);  // seconds in JSON, ms in core
  EXPECT_EQ(s.robots[1].status, core::RobotStatus::idle);
  EXPECT_EQ(s.objects[1].used_from, std::vector<std::string>{"b1"});
}

TEST(WorldJson, PaperWorldRoundTripIsExact) {
  const auto spec = core::paper_world();
  const auto text = world_to_json(spec);
  EXPECT_EQ(world_from_json(text), spec);
  EXPECT_EQ(world_spec_from_json(world_to_json_value(spec)), spec);
  EXPECT_EQ(world_to_json(world_from_json(text)), text);  // and the text is stable
}

TEST(WorldJson, EveryFieldRoundTrips) {
  core::GridParams p;
  p.stems_x = 7;
  p.stems_y = 5;
  p.robots = 12;
  p.restricted_robots = 3;
  p.narrow_ratio = 0.3;
  p.dead_end_ratio = 0.4;
  p.speed_min = 0.3;
  p.speed_max = 1.7;
  p.chargers = 2;
  auto spec = core::grid_world(p);
  spec.places[40].blocked = true;
  spec.places[41].requires_class = "elevator";
  spec.connections[3].blocked = true;
  spec.connections[4].distance = 0.1 + 0.2;  // not a short decimal: the writer must keep every bit
  spec.places[50].position = {1.0 / 3.0, -2e-7};
  spec.robots[0].times = {1, 2, 3, 4, 5};
  spec.robots[1].status = core::RobotStatus::out_of_service;
  spec.robots[2].status = core::RobotStatus::lost;
  spec.robots[4].can_use.push_back("elevator");
  spec.objects[0].place.clear();
  spec.objects[0].used_by = "robot5";
  const auto back = world_from_json(world_to_json(spec));
  EXPECT_EQ(back, spec);
}

TEST(WorldJson, CheckedInWorldFilesAreTheGenerators) {
  EXPECT_EQ(load_world_file(kSource / "config/worlds/paper-6x6.json").spec(), core::paper_world());
  EXPECT_EQ(load_world_file(kSource / "config/worlds/intersection.json").spec(), core::intersection_world());
  EXPECT_EQ(load_world_file(kSource / "config/worlds/charging.json").spec(), core::charging_world());
}

TEST(WorldJson, MissingFileIsAnIoError) {
  try {
    (void)load_world_file(kSource / "config/worlds/no-such-world.json");
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "io_error");
  }
}

// ---- format rules

TEST(WorldJsonFormat, MalformedJsonNamesByteAndLine) {
  const std::string text = "{\n  \"name\": \"x\",\n  \"places\": [\n    {\"name\": \"A\",, }\n  ]\n}\n";
  try {
    (void)world_from_json(text);
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "malformed_json");
    EXPECT_EQ(e.line, 4u);
    EXPECT_EQ(text[e.byte_offset], ',');  // the second comma is where it stops
    EXPECT_NE(std::string(e.what()).find("line 4"), std::string::npos);
  }
}

TEST(WorldJsonFormat, TruncatedAndEmptyDocuments) {
  for (const std::string text : {"", "{\"places\": [", "nul"}) {
    try {
      (void)world_from_json(text);
      ADD_FAILURE() << text;
    } catch (const JsonError& e) {
      EXPECT_EQ(e.code, "malformed_json") << text;
      EXPECT_EQ(e.line, 1u);
    }
  }
}

TEST(WorldJsonFormat, DuplicateKeyIsRejectedWithItsPath) {
  // a JSON object cannot hold it, so write the text by hand: the second "distance" would silently win
  const std::string text = R"({"places": [
      {"name": "A", "type": "area"}, {"name": "a1", "type": "corridor", "inside": "A"},
      {"name": "a2", "type": "corridor", "inside": "A"}],
    "connections": [{"from": "a1", "to": "a2", "distance": 3}, {"from": "a2", "to": "a1", "distance": 3, "distance": 4}]})";
  try {
    (void)world_from_json(text);
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "duplicate_key");
    EXPECT_EQ(e.field, "connections[1].distance");
  }
  const std::string nested = R"({"places": [{"name": "A", "type": "area", "position": {"x": 1, "y": 2, "x": 3}}]})";
  try {
    (void)world_from_json(nested);
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "duplicate_key");
    EXPECT_EQ(e.field, "places[0].position.x");
  }
}

TEST(WorldJsonFormat, WrongTypes) {
  auto d = small();
  d["places"][0]["name"] = 7;
  expect_error(d, "places[0].name", "wrong_type");
  d = small();
  d["places"][2]["position"]["x"] = "0";
  expect_error(d, "places[2].position.x", "wrong_type");
  d = small();
  d["connections"][1]["blocked"] = "yes";
  expect_error(d, "connections[1].blocked", "wrong_type");
  d = small();
  d["robots"][0]["can_use"] = {"box", 3};
  expect_error(d, "robots[0].can_use[1]", "wrong_type");
  d = small();
  d["objects"] = json::object();
  expect_error(d, "objects", "wrong_type");
  expect_error(json::array(), "", "wrong_type");
  d = small();
  d["places"][4]["inside"] = 12;
  expect_error(d, "places[4].inside", "wrong_type");
}

TEST(WorldJsonFormat, MissingFields) {
  auto d = small();
  d["places"][1].erase("type");
  expect_error(d, "places[1].type", "missing_field");
  d = small();
  d.erase("places");
  expect_error(d, "places", "missing_field");
  d = small();
  d["connections"][0].erase("distance");
  expect_error(d, "connections[0].distance", "missing_field");
  d = small();
  d["robots"][1].erase("place");
  expect_error(d, "robots[1].place", "missing_field");
  d = small();
  d["objects"][0].erase("class");
  expect_error(d, "objects[0].class", "missing_field");
}

TEST(WorldJsonFormat, UnknownFieldsAreRejectedByName) {
  auto d = small();
  d["places"][2]["colour"] = "red";
  expect_error(d, "places[2].colour", "unknown_field");
  d = small();
  d["planets"] = json::array();
  expect_error(d, "planets", "unknown_field");
  d = small();
  d["robots"][0]["sped"] = 2;  // a typo must not silently become the default speed
  expect_error(d, "robots[0].sped", "unknown_field");
  d = small();
  d["places"][0]["position"]["z"] = 1;
  expect_error(d, "places[0].position.z", "unknown_field");
}

TEST(WorldJsonFormat, InsideTwoStems) {
  auto d = small();
  d["places"][4]["inside"] = {"A", "B"};
  expect_error(d, "places[4].inside", "inside_two_stems");
  d["places"][4]["inside"] = json::array();  // an empty list: inside nothing, a stem
  const auto s = world_spec_from_json(d);
  EXPECT_TRUE(s.places[4].inside.empty());
}

TEST(WorldJsonFormat, BadStatusAndAbsurdTimes) {
  auto d = small();
  d["robots"][0]["status"] = "asleep";
  expect_error(d, "robots[0].status", "bad_value");
  d = small();
  d["robots"][0]["meet_s"] = 1e300;
  expect_error(d, "robots[0].meet_s", "bad_value");
}

// ---- core::World rules, wrapped with their JSON path

TEST(WorldJsonCoreRules, DuplicateId) {
  auto d = small();
  d["places"].push_back({{"name", "a1"}, {"type", "corridor"}, {"inside", "A"}});
  expect_error(d, "places[5].name", "duplicate_id", "place a1");
  d = small();
  d["objects"][0]["name"] = "r2";
  expect_error(d, "objects[0].name", "duplicate_id", "object r2");
}

TEST(WorldJsonCoreRules, MissingId) {
  auto d = small();
  d["robots"][1]["name"] = "";
  expect_error(d, "robots[1].name", "missing_id");
}

TEST(WorldJsonCoreRules, InsideItself) {
  auto d = small();
  d["places"][3]["inside"] = "a2";
  expect_error(d, "places[3].inside", "inside_itself", "place a2");
}

TEST(WorldJsonCoreRules, NestedTooDeep) {
  auto d = small();
  d["places"].push_back({{"name", "a3"}, {"type", "corridor"}, {"inside", "a1"}});
  expect_error(d, "places[5].inside", "nested_too_deep", "place a3");
}

TEST(WorldJsonCoreRules, UnknownReferences) {
  auto d = small();
  d["places"][4]["inside"] = "C";
  expect_error(d, "places[4].inside", "unknown_reference", "place b1");
  d = small();
  d["connections"][1]["to"] = "b9";
  expect_error(d, "connections[1].to", "unknown_reference", "connection a2-b9");
  d = small();
  d["robots"][1]["can_go_through"] = {"corridor", "swamp"};
  expect_error(d, "robots[1].can_go_through[1]", "unknown_reference", "robot r2");
  d = small();
  d["robots"][0]["place"] = "z1";
  expect_error(d, "robots[0].place", "unknown_reference", "robot r1");
  d = small();
  d["objects"][0]["place"] = "z1";
  expect_error(d, "objects[0].place", "unknown_reference", "object box");
  d = small();
  d["objects"][0].erase("place");
  d["objects"][0]["used_by"] = "r7";
  expect_error(d, "objects[0].used_by", "unknown_reference", "object box");
  d = small();
  d["objects"][1]["used_from"] = {"b1", "b2"};
  expect_error(d, "objects[1].used_from[1]", "unknown_reference", "object charger");
}

TEST(WorldJsonCoreRules, SelfConnection) {
  auto d = small();
  d["connections"].push_back({{"from", "b1"}, {"to", "b1"}, {"distance", 1}});
  expect_error(d, "connections[2].to", "self_connection", "connection b1-b1");
}

TEST(WorldJsonCoreRules, BadDistance) {
  for (double v : {0.0, -2.0}) {
    auto d = small();
    d["connections"][1]["distance"] = v;
    expect_error(d, "connections[1].distance", "bad_distance", "connection a2-b1");
  }
}

TEST(WorldJsonCoreRules, ConnectionToStem) {
  auto d = small();
  d["connections"].push_back({{"from", "a1"}, {"to", "B"}, {"distance", 1}});
  expect_error(d, "connections[2].to", "connection_to_stem", "connection a1-B");
}

TEST(WorldJsonCoreRules, DuplicateConnection) {
  auto d = small();
  d["connections"].push_back({{"from", "a2"}, {"to", "a1"}, {"distance", 1}});
  expect_error(d, "connections[2]", "duplicate_connection", "connection a2-a1");
}

TEST(WorldJsonCoreRules, BadSpeed) {
  auto d = small();
  d["robots"][1]["speed"] = 0;
  expect_error(d, "robots[1].speed", "bad_speed", "robot r2");
}

TEST(WorldJsonCoreRules, BadDuration) {
  auto d = small();
  d["robots"][0]["drop_off_s"] = -1;
  expect_error(d, "robots[0].drop_off_s", "bad_duration", "robot r1");
}

TEST(WorldJsonCoreRules, RobotInStem) {
  auto d = small();
  d["robots"][0]["place"] = "A";
  expect_error(d, "robots[0].place", "robot_in_stem", "robot r1");
}

TEST(WorldJsonCoreRules, CannotGoThrough) {
  auto d = small();
  d["places"][4]["requires"] = "elevator";
  expect_error(d, "robots[1].place", "cannot_go_through", "robot r2");
}

TEST(WorldJsonCoreRules, PlaceOccupied) {
  auto d = small();
  d["robots"][1]["place"] = "a1";
  expect_error(d, "robots[1].place", "place_occupied", "robot r2");
}

TEST(WorldJsonCoreRules, ObjectLocation) {
  auto d = small();
  d["objects"][0]["used_by"] = "r1";
  expect_error(d, "objects[0].used_by", "object_location", "object box");
  d = small();
  d["objects"][0].erase("place");
  expect_error(d, "objects[0]", "object_location", "object box");
}

TEST(WorldJsonCoreRules, UsedFromStem) {
  auto d = small();
  d["objects"][1]["used_from"] = {"B"};
  expect_error(d, "objects[1].used_from[0]", "used_from_stem", "object charger");
}

TEST(WorldJsonCoreRules, ObjectInStem) {
  auto d = small();
  d["objects"][1].erase("used_from");
  expect_error(d, "objects[1].place", "object_in_stem", "object charger");
}

TEST(WorldJsonCoreRules, ChecksRunOnLoadedFilesToo) {
  const auto dir = std::filesystem::temp_directory_path() / "fleetd-world-json-test";
  std::filesystem::create_directories(dir);
  auto d = small();
  d["robots"][1]["place"] = "a1";
  { std::ofstream(dir / "bad.json") << d.dump(2); }
  try {
    (void)load_world_file(dir / "bad.json");
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "place_occupied");
    EXPECT_EQ(e.field, "robots[1].place");
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fleetd::json
