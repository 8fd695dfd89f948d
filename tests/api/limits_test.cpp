// The bounds of every client document (fleetd/json/limits.hpp): nesting depth checked before parsing,
// duplicate keys, numbers no double holds, names, the numeric ranges of a world and the sizes of a mission
// document. Each input here once crashed or stalled fleetd (issue 12) or is its neighbour.
#include <fleetd/json/error.hpp>
#include <fleetd/json/limits.hpp>
#include <fleetd/json/mission_json.hpp>
#include <fleetd/json/world_json.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <string>
#include <vector>

namespace fleetd::json {
namespace {

using nlohmann::json;

template <class F>
JsonError error_of(F f) {
  try {
    f();
  } catch (const JsonError& e) {
    return e;
  }
  ADD_FAILURE() << "no JsonError";
  return JsonError("", "none", "none");
}

std::string nested(std::size_t depth, char open, char close, const std::string& inner = "1") {
  return std::string(depth, open) + inner + std::string(depth, close);
}

const char* kWorld = R"({"name": "w", "places": [
  {"name": "A", "type": "area", "position": {"x": 0, "y": 0}},
  {"name": "a1", "type": "corridor", "position": {"x": 0, "y": 0}, "inside": "A"},
  {"name": "a2", "type": "corridor", "position": {"x": 3, "y": 0}, "inside": "A"}],
  "connections": [{"from": "a1", "to": "a2", "distance": 3}],
  "robots": [{"name": "r1", "place": "a1"}]})";

json world() { return json::parse(kWorld); }

TEST(Limits, NestingDepthIsCountedOutsideStringsOnly) {
  EXPECT_EQ(nesting_depth("[]"), 1u);
  EXPECT_EQ(nesting_depth(R"({"a": [[{"b": 1}]]})"), 4u);
  EXPECT_EQ(nesting_depth(R"(["[[[[", "\"[[[["])"), 1u);
  EXPECT_EQ(nesting_depth("]]]]["), 1u) << "unbalanced text does not underflow";
  EXPECT_EQ(nesting_depth(std::string(1'000'000, '['), 40), 41u) << "stops counting past the limit";
}

TEST(Limits, DeepDocumentsAreRefusedBeforeParsing) {
  // 10^5 nested arrays overflowed the stack of a recursive copy (issue 12); refused in linear time now
  for (auto [open, close] : {std::pair{'[', ']'}, {'{', '}'}}) {
    std::string text = open == '[' ? nested(100'000, '[', ']') : [] {
      std::string s;
      for (int i = 0; i < 100'000; ++i) s += "{\"a\":";
      return s + "1" + std::string(100'000, '}');
    }();
    // refused by the depth scan before any recursive parse (no time is asserted: machines here are shared)
    auto e = error_of([&] { (void)parse_document(text); });
    EXPECT_EQ(e.code, code::too_deep);
  }
  EXPECT_NO_THROW((void)parse_document(nested(limits::max_depth, '[', ']')));
  EXPECT_EQ(error_of([&] { (void)parse_document(nested(limits::max_depth + 1, '[', ']')); }).code, code::too_deep);
}

TEST(Limits, ADeepDocumentWithADuplicateKeyIsRefusedQuickly) {
  // ~5*10^5 deep with a duplicate key held the I/O thread for 26 s building the key's path
  std::string text;
  for (int i = 0; i < 500'000; ++i) text += "{\"a\":";
  text += "{\"k\":1,\"k\":2}" + std::string(500'000, '}');
  // too_deep, not duplicate_key: the depth is refused before any key's path is built
  EXPECT_EQ(error_of([&] { (void)world_from_json(text); }).code, code::too_deep);
}

TEST(Limits, DuplicateKeysNameTheirPathAlsoInLargeObjects) {
  auto e = error_of([] { (void)parse_document(R"({"missions": [{"a": 1}, {"place": "x", "place": "y"}]})"); });
  EXPECT_EQ(e.code, code::duplicate_key);
  EXPECT_EQ(e.field, "missions[1].place");
  std::string big = "{";
  for (int i = 0; i < 20'000; ++i) big += "\"k" + std::to_string(i) + "\":1,";
  big += "\"k7\":2}";
  EXPECT_EQ(error_of([&] { (void)parse_document(big); }).code, code::duplicate_key);
}

TEST(Limits, ANumberNoDoubleHoldsIsMalformedNotAnException) {
  for (const char* text : {"1e999", "[-1e999]", R"({"x": 1e400})"}) {
    auto e = error_of([&] { (void)parse_document(text); });
    EXPECT_EQ(e.code, code::malformed_json) << text;
    EXPECT_NE(std::string(e.what()).find("number overflow"), std::string::npos) << e.what();
  }
}

TEST(Limits, NamesWithSlashesControlCharactersOrTooLongAreRefused) {
  EXPECT_EQ(name_problem("corridor101"), "");
  EXPECT_EQ(name_problem("robot-1_a.b:c@d"), "");
  EXPECT_EQ(name_problem("\xc3\xa9tage"), "") << "UTF-8 letters are fine";
  for (const std::string& bad : std::vector<std::string>{"a/b", "a b", "a\tb", std::string("a\0b", 3), "a%2Fb", "a?b",
                                                         "a#b", "a\\b", std::string(limits::max_name_length + 1, 'x')})
    EXPECT_NE(name_problem(bad), "") << bad;

  auto w = world();
  w["places"][1]["name"] = "a1/block";
  auto e = error_of([&] { (void)world_from_json(w.dump()); });
  EXPECT_EQ(e.code, code::bad_name);
  EXPECT_EQ(e.field, "places[1].name");
  EXPECT_NE(std::string(e.what()).find("'/'"), std::string::npos) << e.what();

  w = world();
  w["robots"][0]["name"] = "r\x01";
  EXPECT_EQ(error_of([&] { (void)world_from_json(w.dump()); }).field, "robots[0].name");
  auto m =
      error_of([] { (void)missions_from_json(std::string_view(R"({"id": "x/y", "type": "goto", "place": "a"})")); });
  EXPECT_EQ(m.code, code::bad_name);
  EXPECT_EQ(m.field, "id");
}

TEST(Limits, EveryNumberOfAWorldHasASaneRange) {
  struct Case {
    const char* pointer;
    json value;
    const char* field;
    const char* code;
  };
  const Case cases[] = {
      {"/robots/0/speed", 1e-300, "robots[0].speed", "bad_speed"},  // overflowed the planner's integers
      {"/robots/0/speed", 1e6, "robots[0].speed", "bad_speed"},
      {"/robots/0/speed", 0, "robots[0].speed", "bad_speed"},
      {"/robots/0/pick_up_s", 1e8, "robots[0].pick_up_s", "bad_value"},
      {"/connections/0/distance", 1e12, "connections[0].distance", "bad_distance"},
      {"/places/1/position/x", 1e300, "places[1].position.x", "bad_position"},
      {"/places/1/position/y", -1e7, "places[1].position.y", "bad_position"},
  };
  for (const auto& c : cases) {
    auto w = world();
    w[json::json_pointer(c.pointer)] = c.value;
    auto e = error_of([&] { (void)world_from_json(w.dump()); });
    EXPECT_EQ(e.field, c.field) << c.pointer;
    EXPECT_EQ(e.code, c.code) << c.pointer << ": " << e.what();
  }
  auto w = world();
  w["robots"][0]["speed"] = 2.5;
  EXPECT_NO_THROW((void)world_from_json(w.dump()));
}

TEST(Limits, AMissionDocumentAsksForBoundedWork) {
  auto err = [](const std::string& text) {
    return error_of([&] { (void)missions_from_json(std::string_view(text)); });
  };
  // 10^7 rounds stalled fleetd for 24 s at ~1 GB, 10^8 aborted it
  for (const char* rounds : {"10000000", "100000000", "101"}) {
    auto e = err(std::string(R"({"type": "patrol", "places": ["a", "b"], "rounds": )") + rounds + "}");
    EXPECT_EQ(e.code, code::bad_value) << rounds;
    EXPECT_EQ(e.field, "rounds");
  }
  EXPECT_NO_THROW(
      (void)missions_from_json(std::string_view(R"({"type": "patrol", "places": ["a", "b"], "rounds": 100})")));
  json places = json::array();
  for (std::size_t i = 0; i <= limits::max_patrol_places; ++i) places.push_back("p");
  EXPECT_EQ(err(json{{"type", "patrol"}, {"places", places}}.dump()).field, "places");
  json twenty = json::array();
  for (int i = 0; i < 20; ++i) twenty.push_back("p");
  EXPECT_EQ(err(json{{"type", "patrol"}, {"places", twenty}, {"rounds", 60}}.dump()).field, "rounds")
      << "20 places x 60 rounds is over the visits a patrol makes";
  json many = json::array();
  for (std::size_t i = 0; i <= limits::max_missions; ++i) many.push_back({{"type", "goto"}, {"place", "a"}});
  EXPECT_EQ(err(json{{"missions", many}}.dump()).field, "missions");
  EXPECT_EQ(err(R"({"type": "charging", "duration_s": 1e8})").field, "duration_s");
}

}  // namespace
}  // namespace fleetd::json
