// Plan JSON: what fleetctl --json and the REST API emit (names, seconds, groups, failures, stats), and the
// reader that takes it back.
#include <fleetd/core/generators.hpp>
#include <fleetd/json/plan_json.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace fleetd::json {
namespace {

using nlohmann::json;

struct Fixture {
  core::World world{core::paper_world()};
  std::vector<core::MissionSpec> missions;
  core::Plan plan;

  core::PlaceId p(const char* n) const { return *world.find_place(n); }
  core::RobotId r(const char* n) const { return *world.find_robot(n); }

  Fixture() {
    core::MissionSpec water;
    water.id = "deliver-water";
    water.object = "water";
    water.target = "corridor2101";
    core::MissionSpec coffee = water;
    coffee.id = "deliver-coffee";
    coffee.object = "coffee";
    coffee.target = "corridor1202";
    missions = {water, coffee};
    const auto w = *world.find_object("water");
    using core::ActionType;
    plan.status = core::PlanStatus::partial;
    plan.actions = {
        {r("robot1"), ActionType::goto_place, p("corridor3003"), p("corridor3002"), {}, 0, 3'340, -1},
        {r("robot1"), ActionType::goto_place, p("corridor3002"), p("corridor2404"), {}, 3'341, 3'340, -1},
        {r("robot1"), ActionType::pick_up, {}, p("corridor2001"), w, 20'000, 10'000, 0},
        {r("robot1"), ActionType::complete, {}, p("corridor2101"), w, 45'001, 1, 0},
    };
    plan.coarse = {{r("robot1"), ActionType::move, p("area30"), p("area24"), {}, 0, 10'020, -1},
                   {r("robot1"), ActionType::take, {}, p("area20"), w, 30'060, 0, 0}};
    plan.groups = {{r("robot1")}, {r("robot2"), r("robot3")}};
    plan.assignment = {0, -1};
    plan.failures = {{"deliver-coffee", "no robot can reach it"}};
    plan.stats.places_coarse = 36;
    plan.stats.places_fine = 106;
    plan.stats.makespan = 45'002;
    plan.stats.total_duration = 45'002;
    plan.stats.assignment_solo = 40'000;
    plan.stats.true_lower_bound = 38'500;
    plan.stats.true_lower_bound_exact = true;
    plan.stats.fleet_bound = 36'250;
    plan.stats.times = {0.25, 0.5, 12.0, 0.125, 80.5, 1.0, 94.375};
    plan.stats.fine_expansions = 1234;
    plan.stats.merge_rounds = 1;
  }
};

TEST(PlanJson, FieldsByNameInSeconds) {
  Fixture f;
  const auto j = json::parse(plan_to_json(f.world, f.missions, f.plan));
  EXPECT_EQ(j["status"], "partial");
  ASSERT_EQ(j["actions"].size(), 4u);
  const auto& a0 = j["actions"][0];
  EXPECT_EQ(a0["robot"], "robot1");
  EXPECT_EQ(a0["type"], "goto_place");
  EXPECT_EQ(a0["from"], "corridor3003");
  EXPECT_EQ(a0["place"], "corridor3002");
  EXPECT_EQ(a0["start_s"], 0.0);
  EXPECT_EQ(a0["duration_s"], 3.34);
  EXPECT_FALSE(a0.contains("mission"));
  EXPECT_FALSE(a0.contains("object"));
  EXPECT_EQ(j["actions"][1]["start_s"], 3.341);
  const auto& pick = j["actions"][2];
  EXPECT_EQ(pick["object"], "water");
  EXPECT_EQ(pick["mission"], "deliver-water");
  EXPECT_FALSE(pick.contains("from"));
  EXPECT_EQ(j["coarse"][0]["type"], "move");
  EXPECT_EQ(j["coarse"][0]["place"], "area24");
  EXPECT_EQ(j["groups"], json::parse(R"([["robot1"],["robot2","robot3"]])"));
  EXPECT_EQ(j["assignment"][0]["robot"], "robot1");
  EXPECT_TRUE(j["assignment"][1]["robot"].is_null());
  EXPECT_EQ(j["failures"][0]["mission"], "deliver-coffee");
  EXPECT_EQ(j["failures"][0]["reason"], "no robot can reach it");
  const auto& s = j["stats"];
  EXPECT_EQ(s["places_coarse"], 36);
  EXPECT_EQ(s["places_fine"], 106);
  EXPECT_EQ(s["makespan_s"], 45.002);
  EXPECT_EQ(s["lower_bound_s"], 40.0);  // the old key keeps its meaning: the assignment's solo time
  EXPECT_EQ(s["assignment_solo_s"], 40.0);
  EXPECT_EQ(s["true_lower_bound_s"], 38.5);
  EXPECT_EQ(s["true_lower_bound_exact"], true);
  EXPECT_EQ(s["fleet_bound_s"], 36.25);
  EXPECT_EQ(s["times_ms"]["fine"], 80.5);
  EXPECT_EQ(s["times_ms"]["total"], 94.375);
  EXPECT_EQ(j, plan_to_json_value(f.world, f.missions, f.plan));
  EXPECT_EQ(action_to_json_value(f.world, f.missions, f.plan.actions[3])["type"], "complete");
}

TEST(PlanJson, RoundTrip) {
  Fixture f;
  const auto back = plan_from_json(f.world, f.missions, plan_to_json(f.world, f.missions, f.plan));
  EXPECT_EQ(back.status, f.plan.status);
  EXPECT_EQ(back.actions, f.plan.actions);
  EXPECT_EQ(back.coarse, f.plan.coarse);
  EXPECT_EQ(back.groups, f.plan.groups);
  EXPECT_EQ(back.assignment, f.plan.assignment);
  EXPECT_EQ(back.failures, f.plan.failures);
  EXPECT_EQ(back.stats.places_fine, 106u);
  EXPECT_EQ(back.stats.makespan, 45'002);
  EXPECT_EQ(back.stats.assignment_solo, 40'000);
  EXPECT_EQ(back.stats.true_lower_bound, 38'500);
  EXPECT_TRUE(back.stats.true_lower_bound_exact);
  EXPECT_EQ(back.stats.fleet_bound, 36'250);
  EXPECT_EQ(back.stats.times.coarse_ms, 12.0);
  EXPECT_EQ(back.stats.fine_expansions, 1234u);
  EXPECT_EQ(back.stats.merge_rounds, 1u);
}

TEST(PlanJson, EmptyPlan) {
  Fixture f;
  const core::Plan empty;
  const auto j = plan_to_json_value(f.world, f.missions, empty);
  EXPECT_EQ(j["status"], "complete");
  EXPECT_TRUE(j["actions"].is_array());
  EXPECT_TRUE(j["actions"].empty());
  EXPECT_TRUE(j["groups"].empty());
}

TEST(PlanJson, ReaderRejectsUnknownNamesWithTheirPath) {
  Fixture f;
  auto j = plan_to_json_value(f.world, f.missions, f.plan);
  j["actions"][1]["robot"] = "robot9";
  try {
    (void)plan_from_json(f.world, f.missions, j.dump());
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "unknown_reference");
    EXPECT_EQ(e.field, "actions[1].robot");
  }
  j = plan_to_json_value(f.world, f.missions, f.plan);
  j["actions"][2]["type"] = "teleport";
  try {
    (void)plan_from_json(f.world, f.missions, j.dump());
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "bad_value");
    EXPECT_EQ(e.field, "actions[2].type");
  }
  j = plan_to_json_value(f.world, f.missions, f.plan);
  j["actions"][0]["mission"] = "deliver-tea";
  try {
    (void)plan_from_json(f.world, f.missions, j.dump());
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.field, "actions[0].mission");
  }
  j = plan_to_json_value(f.world, f.missions, f.plan);
  j["actions"][0]["speed"] = 1;
  try {
    (void)plan_from_json(f.world, f.missions, j.dump());
    ADD_FAILURE();
  } catch (const JsonError& e) {
    EXPECT_EQ(e.code, "unknown_field");
    EXPECT_EQ(e.field, "actions[0].speed");
  }
}

}  // namespace
}  // namespace fleetd::json
