// Mission JSON: the three document forms, every mission type round trip, default ids, and one test per rule.
#include <fleetd/core/generators.hpp>
#include <fleetd/json/mission_json.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>

namespace fleetd::json {
namespace {

using nlohmann::json;

const std::filesystem::path kSource = FLEETD_SOURCE_DIR;

void expect_error(const std::string& text, const std::string& field, const std::string& code) {
  try {
    (void)missions_from_json(std::string_view(text));
    ADD_FAILURE() << "accepted: " << text;
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, code) << e.what();
    EXPECT_EQ(e.field, field) << e.what();
  }
}

std::vector<core::MissionSpec> one_of_each() {
  using core::MissionType;
  std::vector<core::MissionSpec> ms(6);
  ms[0].id = "d";
  ms[0].type = MissionType::delivery;
  ms[0].object = "water";
  ms[0].target = "corridor2101";
  ms[0].robot = "robot1";
  ms[0].priority = 3;
  ms[1].id = "g";
  ms[1].type = MissionType::guidance;
  ms[1].from = "corridor101";
  ms[1].to = "area9";
  ms[1].priority = -2;
  ms[2].id = "s";
  ms[2].type = MissionType::surveillance;
  ms[2].place = "corridor1503";
  ms[2].duration_ms = 12'345;
  ms[3].id = "p";
  ms[3].type = MissionType::patrol;
  ms[3].places = {"corridor101", "corridor3603", "area20"};
  ms[3].rounds = 4;
  ms[4].id = "c";
  ms[4].type = MissionType::charging;
  ms[4].robot = "robot2";
  ms[4].duration_ms = 150'000;
  ms[5].id = "go";
  ms[5].type = MissionType::go_to;
  ms[5].place = "corridor401";
  return ms;
}

TEST(MissionJson, EveryTypeRoundTrips) {
  const auto ms = one_of_each();
  const auto text = missions_to_json(ms);
  EXPECT_EQ(missions_from_json(std::string_view(text)), ms);
  for (const auto& m : ms) EXPECT_EQ(mission_from_json(mission_to_json_value(m)), m);
}

TEST(MissionJson, ThreeDocumentForms) {
  const std::string m =
      R"({"id":"m1","type":"delivery","object":"water","target":"corridor2101","robot":"robot1","priority":0})";
  const auto single = missions_from_json(std::string_view(m));
  ASSERT_EQ(single.size(), 1u);
  EXPECT_EQ(single[0].object, "water");
  EXPECT_EQ(single[0].robot, "robot1");
  EXPECT_EQ(missions_from_json(std::string_view("[" + m + "]")), single);
  EXPECT_EQ(missions_from_json(std::string_view(R"({"missions":[)" + m + "]}")), single);
  EXPECT_TRUE(missions_from_json(std::string_view("[]")).empty());
}

TEST(MissionJson, DefaultsAndGeneratedIds) {
  const auto ms = missions_from_json(std::string_view(R"([
    {"type": "goto", "place": "corridor401"},
    {"id": "keep", "type": "patrol", "places": ["area1"]},
    {"type": "charging", "duration_s": 0.001}
  ])"));
  ASSERT_EQ(ms.size(), 3u);
  EXPECT_EQ(ms[0].id, "m1");  // m<index+1>
  EXPECT_EQ(ms[1].id, "keep");
  EXPECT_EQ(ms[1].rounds, 1);
  EXPECT_EQ(ms[2].id, "m3");
  EXPECT_EQ(ms[2].duration_ms, 1);
  EXPECT_EQ(ms[0].priority, 0);
  EXPECT_TRUE(ms[0].robot.empty());
}

TEST(MissionJson, CheckedInMissionFilesDecomposeOnTheirWorlds) {
  const core::World paper(core::paper_world());
  const auto case2 = load_missions_file(kSource / "config/missions/case2-1.json");
  ASSERT_EQ(case2.size(), 3u);
  EXPECT_EQ(case2[0].object, "water");
  EXPECT_EQ(case2[0].target, "corridor2101");
  EXPECT_EQ(case2[1].object, "drink");
  EXPECT_EQ(case2[1].target, "corridor2403");
  EXPECT_EQ(case2[2].object, "coffee");
  EXPECT_EQ(case2[2].target, "corridor1202");
  auto d = core::decompose(paper, case2);
  EXPECT_TRUE(d.failures.empty());
  EXPECT_EQ(d.tasks.size(), 3u);

  const core::World crossing(core::intersection_world());
  const auto inter = load_missions_file(kSource / "config/missions/intersection.json");
  ASSERT_EQ(inter.size(), 2u);
  EXPECT_EQ(inter[0].type, core::MissionType::go_to);
  EXPECT_EQ(inter[0].robot, "robot1");
  EXPECT_EQ(inter[0].place, "corridor401");
  EXPECT_EQ(inter[1].robot, "robot2");
  EXPECT_EQ(inter[1].place, "corridor504");
  EXPECT_TRUE(core::decompose(crossing, inter).failures.empty());

  const core::World charging(core::charging_world());
  const auto shortc = load_missions_file(kSource / "config/missions/charging-short.json");
  const auto longc = load_missions_file(kSource / "config/missions/charging-long.json");
  ASSERT_EQ(shortc.size(), 2u);
  ASSERT_EQ(longc.size(), 2u);
  EXPECT_LT(shortc[0].duration_ms, longc[0].duration_ms);
  for (const auto* set : {&shortc, &longc}) {
    const auto dc = core::decompose(charging, *set);
    EXPECT_TRUE(dc.failures.empty());
    ASSERT_EQ(dc.tasks.size(), 2u);
    EXPECT_EQ(dc.tasks[0].steps.front().spots.size(), 3u);  // charger1 from 305 or 304, charger2 from 605
  }
}

TEST(MissionJsonRules, MalformedJson) {
  try {
    (void)missions_from_json(std::string_view("[\n{\"type\": \"goto\" \"place\": \"x\"}]"));
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "malformed_json");
    EXPECT_EQ(e.line, 2u);
  }
}

TEST(MissionJsonRules, DuplicateKey) {
  expect_error(R"({"missions": [{"type": "goto", "place": "x"}, [], {"type": "goto", "place": "y", "place": "z"}]})",
               "missions[2].place", "duplicate_key");
}

TEST(MissionJsonRules, DocumentOfTheWrongShape) {
  expect_error("42", "", "wrong_type");
  expect_error(R"({"missions": 3})", "missions", "wrong_type");
  expect_error(R"({"missions": [], "extra": 1})", "extra", "unknown_field");
  expect_error(R"([1])", "missions[0]", "wrong_type");
}

TEST(MissionJsonRules, MissingType) {
  expect_error(R"([{"type":"goto","place":"x"}, {"place":"y"}])", "missions[1].type", "missing_field");
}

TEST(MissionJsonRules, UnknownType) {
  expect_error(R"([{"type":"teleport"}])", "missions[0].type", "bad_value");
  expect_error(R"([{"type":7}])", "missions[0].type", "wrong_type");
}

TEST(MissionJsonRules, FieldOfAnotherTypeIsUnknown) {
  expect_error(R"([{"type":"goto","place":"x"},{"type":"delivery","object":"o","target":"t","duration_s":5}])",
               "missions[1].duration_s", "unknown_field");
}

TEST(MissionJsonRules, MissingFieldsPerType) {
  expect_error(R"([{"type":"delivery","object":"water"}])", "missions[0].target", "missing_field");
  expect_error(R"([{"type":"guidance","to":"a"}])", "missions[0].from", "missing_field");
  expect_error(R"([{"type":"surveillance","place":"a"}])", "missions[0].duration_s", "missing_field");
  expect_error(R"([{"type":"patrol"}])", "missions[0].places", "missing_field");
  expect_error(R"([{"type":"charging"}])", "missions[0].duration_s", "missing_field");
  expect_error(R"([{"type":"goto"}])", "missions[0].place", "missing_field");
}

TEST(MissionJsonRules, WrongTypes) {
  expect_error(R"([{"type":"goto","place":"x","priority":"high"}])", "missions[0].priority", "wrong_type");
  expect_error(R"([{"type":"goto","place":"x","priority":1.5}])", "missions[0].priority", "wrong_type");
  expect_error(R"([{"type":"goto","place":["x"]}])", "missions[0].place", "wrong_type");
  expect_error(R"([{"type":"charging","duration_s":"10"}])", "missions[0].duration_s", "wrong_type");
  expect_error(R"([{"type":"patrol","places":["a",2]}])", "missions[0].places[1]", "wrong_type");
  expect_error(R"([{"type":"goto","place":"x","robot":1}])", "missions[0].robot", "wrong_type");
}

TEST(MissionJsonRules, DurationMustBePositive) {
  expect_error(R"([{"type":"goto","place":"x"},{"type":"goto","place":"y"},{"type":"charging","duration_s":-5}])",
               "missions[2].duration_s", "bad_value");
  expect_error(R"([{"type":"surveillance","place":"a","duration_s":0}])", "missions[0].duration_s", "bad_value");
  expect_error(R"([{"type":"surveillance","place":"a","duration_s":0.0004}])", "missions[0].duration_s",
               "bad_value");  // rounds to 0 ms
}

TEST(MissionJsonRules, PatrolPlacesAndRounds) {
  expect_error(R"([{"type":"patrol","places":[]}])", "missions[0].places", "bad_value");
  expect_error(R"([{"type":"patrol","places":["a"],"rounds":0}])", "missions[0].rounds", "bad_value");
}

TEST(MissionJsonRules, EmptyStringsAndIds) {
  expect_error(R"([{"type":"goto","place":""}])", "missions[0].place", "bad_value");
  expect_error(R"([{"id":"","type":"goto","place":"x"}])", "missions[0].id", "bad_value");
}

TEST(MissionJsonRules, DuplicateIds) {
  expect_error(R"([{"id":"a","type":"goto","place":"x"},{"id":"a","type":"goto","place":"y"}])", "missions[1].id",
               "duplicate_id");
  // a generated id that collides with a given one is a duplicate as well
  expect_error(R"([{"id":"m2","type":"goto","place":"x"},{"type":"goto","place":"y"}])", "missions[1].id",
               "duplicate_id");
}

TEST(MissionJsonRules, SingleObjectPathsAreBare) {
  expect_error(R"({"type":"charging","duration_s":-1})", "duration_s", "bad_value");
  expect_error(R"({"type":"charging","duration_s":1,"colour":"red"})", "colour", "unknown_field");
}

}  // namespace
}  // namespace fleetd::json
