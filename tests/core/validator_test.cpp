// The validator is the oracle of every planner test, so each of its rules is proven here on a hand-made
// bad plan (rule, robot, time and place), next to the valid plan it must accept.
#include <fleetd/core/validator.hpp>

#include <gtest/gtest.h>

#include <chrono>
#include <random>
#include <string>
#include <vector>

namespace fleetd::core {
namespace {

constexpr Millis kMove = 3'340;  // 3.34 m at 1 m/s, the paper's leaf-to-leaf move

// Two stems and a line of leaves with side arms:
//
//        p4            q3 (room)   q4
//        |             |           |
//   p1 - p2 - p3 ----- q1 -------- +-- (q4 hangs off q1)
//                      |
//                      q2
//   area1: p1..p4   area2: q1..q4
//
// box at p4 (used from p4 and p2), charger at q3 (used from q3 and q1).
// r1 at p1, r2 at q2, r3 at q4; r3 may only go through corridors and may use nothing.
class ValidatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    spec.name = "test";
    spec.places.push_back({"area1", "area", {0, 0}, "", "", false});
    spec.places.push_back({"area2", "area", {10, 0}, "", "", false});
    for (auto n : {"p1", "p2", "p3", "p4"}) spec.places.push_back({n, "corridor", {0, 0}, "area1", "", false});
    for (auto n : {"q1", "q2", "q4"}) spec.places.push_back({n, "corridor", {10, 0}, "area2", "", false});
    spec.places.push_back({"q3", "room", {10, 3}, "area2", "", false});
    for (auto [a, b] : std::vector<std::pair<const char*, const char*>>{
             {"p1", "p2"}, {"p2", "p3"}, {"p2", "p4"}, {"p3", "q1"}, {"q1", "q2"}, {"q1", "q3"}, {"q1", "q4"}})
      spec.connections.push_back({a, b, 3.34, false});
    RobotSpec r1{"r1", 1.0, {}, {"box", "charger"}, {}, "p1", RobotStatus::idle};
    RobotSpec r2{"r2", 1.0, {}, {"box", "charger"}, {}, "q2", RobotStatus::idle};
    RobotSpec r3{"r3", 1.0, {"corridor"}, {}, {}, "q4", RobotStatus::idle};
    spec.robots = {r1, r2, r3};
    spec.objects.push_back({"box", "box", "p4", "", {"p4", "p2"}});
    spec.objects.push_back({"charger", "charger", "q3", "", {"q3", "q1"}});
  }

  const World& world() {
    if (!built) built.emplace(spec);
    return *built;
  }
  PlaceId P(const char* n) { return *world().find_place(n); }
  RobotId R(const char* n) { return *world().find_robot(n); }
  ObjectId O(const char* n) { return *world().find_object(n); }

  Action go(const char* r, const char* from, const char* to, Millis start, Millis dur = kMove) {
    Action a;
    a.robot = R(r);
    a.type = ActionType::goto_place;
    a.from = P(from);
    a.place = P(to);
    a.start = start;
    a.duration = dur;
    return a;
  }
  Action act(ActionType t, const char* r, const char* place, Millis start, Millis dur, const char* object = nullptr,
             std::int32_t mission = -1) {
    Action a;
    a.robot = R(r);
    a.type = t;
    a.place = P(place);
    if (object) a.object = O(object);
    a.start = start;
    a.duration = dur;
    a.mission = mission;
    return a;
  }

  ValidationResult check(std::vector<Action> actions, std::vector<Action> fixed = {}) {
    Plan plan;
    plan.actions = std::move(actions);
    return validate(world(), missions, plan, fixed);
  }

  static void expect(const ValidationResult& res, const std::string& rule, const std::string& robot, Millis time,
                     const std::string& place) {
    ASSERT_FALSE(res.ok()) << "expected " << rule;
    const auto& v = *res.violation;
    EXPECT_EQ(v.rule, rule) << v.message;
    EXPECT_EQ(v.robot, robot) << v.message;
    EXPECT_EQ(v.time, time) << v.message;
    EXPECT_EQ(v.place, place) << v.message;
    EXPECT_FALSE(v.message.empty());
  }

  static std::string why(const ValidationResult& r) {
    return r.ok() ? "" : r.violation->rule + ": " + r.violation->message;
  }

  WorldSpec spec;
  std::optional<World> built;
  std::vector<MissionSpec> missions;
};

MissionSpec delivery(std::string id, std::string object, std::string target) {
  MissionSpec m;
  m.id = std::move(id);
  m.type = MissionType::delivery;
  m.object = std::move(object);
  m.target = std::move(target);
  return m;
}
MissionSpec go_to(std::string id, std::string robot, std::string place) {
  MissionSpec m;
  m.id = std::move(id);
  m.type = MissionType::go_to;
  m.robot = std::move(robot);
  m.place = std::move(place);
  return m;
}
MissionSpec timed(std::string id, MissionType t, std::string robot, std::string place, Millis d) {
  MissionSpec m;
  m.id = std::move(id);
  m.type = t;
  m.robot = std::move(robot);
  m.place = std::move(place);
  m.duration_ms = d;
  return m;
}

// ---------------------------------------------------------------- a valid plan

TEST_F(ValidatorTest, AcceptsAValidPlanWithEveryKindOfAction) {
  missions = {delivery("d", "box", "p3"), go_to("g", "r2", "q3"), timed("c", MissionType::charging, "r2", "", 10'000),
              timed("s", MissionType::surveillance, "r3", "q4", 10'000)};
  std::vector<Action> plan = {
      go("r1", "p1", "p2", 0),
      go("r1", "p2", "p4", kMove),
      act(ActionType::pick_up, "r1", "p4", 2 * kMove, 10'000, "box", 0),
      go("r1", "p4", "p2", 2 * kMove + 10'000),
      go("r1", "p2", "p3", 3 * kMove + 10'000),
      act(ActionType::drop_off, "r1", "p3", 4 * kMove + 10'000, 10'000, "box", 0),
      act(ActionType::complete, "r1", "p3", 4 * kMove + 20'000, 1, "box", 0),
      go("r2", "q2", "q1", 0),
      go("r2", "q1", "q3", kMove),
      act(ActionType::charge, "r2", "q3", 2 * kMove, 10'000, "charger", 2),
      act(ActionType::surveil, "r3", "q4", 0, 10'000, nullptr, 3),
  };
  EXPECT_TRUE(check(plan).ok()) << why(check(plan));
}

TEST_F(ValidatorTest, AnEmptyPlanWithoutMissionsIsValid) { EXPECT_TRUE(check({}).ok()); }

// ---------------------------------------------------------------- occupancy

TEST_F(ValidatorTest, FollowingIntoAPlaceBeforeItIsReleasedIsAnOccupancyConflict) {
  spec.robots[0].place = "p2";
  spec.robots[1].place = "p3";
  // r2 leaves p3 for q1 during [0, 3340); r1 follows into p3 at 3000, before p3 is free
  auto res = check({go("r2", "p3", "q1", 0), go("r1", "p2", "p3", 3'000)});
  expect(res, "occupancy", "r1", 3'000, "p3");
}

TEST_F(ValidatorTest, FollowingIntoAPlaceAtTheMomentItIsReleasedIsFine) {
  spec.robots[1].place = "p3";
  auto res = check({go("r2", "p3", "q1", 0), go("r1", "p1", "p2", 0), go("r1", "p2", "p3", kMove)});
  EXPECT_TRUE(res.ok()) << why(res);  // half-open intervals: released at 3340, entered at 3340
}

TEST_F(ValidatorTest, SwappingThroughEachOtherIsAnOccupancyConflict) {
  spec.robots[1].place = "p2";
  auto res = check({go("r1", "p1", "p2", 0), go("r2", "p2", "p1", 0)});
  expect(res, "occupancy", "r1", 0, "p2");
}

TEST_F(ValidatorTest, EnteringAParkedRobotsPlaceIsAnOccupancyConflict) {
  spec.robots[1].place = "p3";  // r2 has no actions: it stays in p3 for ever
  auto res = check({go("r1", "p1", "p2", 0), go("r1", "p2", "p3", kMove)});
  expect(res, "occupancy", "r1", kMove, "p3");
}

TEST_F(ValidatorTest, AParkedRobotKeepsItsFinalPlaceForEver) {
  // r2 drives to q1 and stops; r1 arrives in q1 long after
  auto res = check(
      {go("r2", "q2", "q1", 0), go("r1", "p1", "p2", 0), go("r1", "p2", "p3", kMove), go("r1", "p3", "q1", 100'000)});
  expect(res, "occupancy", "r1", 100'000, "q1");
}

// ---------------------------------------------------------------- moves

TEST_F(ValidatorTest, MovingFromAPlaceTheRobotIsNotInIsNotThere) {
  auto res = check({go("r1", "p2", "p3", 0)});
  expect(res, "not_there", "r1", 0, "p2");
}

TEST_F(ValidatorTest, MovingBetweenUnconnectedPlacesBreaksConnectivity) {
  auto res = check({go("r1", "p1", "p3", 0)});
  expect(res, "connectivity", "r1", 0, "p3");
}

TEST_F(ValidatorTest, MovingThroughABlockedConnectionIsBlocked) {
  spec.connections[0].blocked = true;  // p1-p2
  auto res = check({go("r1", "p1", "p2", 0)});
  expect(res, "blocked", "r1", 0, "p2");
}

TEST_F(ValidatorTest, EnteringABlockedPlaceIsBlocked) {
  spec.places[3].blocked = true;  // p2
  ASSERT_EQ(spec.places[3].name, "p2");
  auto res = check({go("r1", "p1", "p2", 0)});
  expect(res, "blocked", "r1", 0, "p2");
}

TEST_F(ValidatorTest, EnteringAPlaceTheRobotMayNotGoThroughIsCaught) {
  // r3 may go through corridors only; q3 is a room
  auto res = check({go("r3", "q4", "q1", 0), go("r3", "q1", "q3", kMove)});
  expect(res, "can_go_through", "r3", kMove, "q3");
}

TEST_F(ValidatorTest, AMoveShorterThanTheTravelTimeIsTooFast) {
  auto res = check({go("r1", "p1", "p2", 0, kMove - 1)});
  expect(res, "too_fast", "r1", 0, "p2");
  EXPECT_TRUE(check({go("r1", "p1", "p2", 0, kMove)}).ok());  // equality is fine
}

TEST_F(ValidatorTest, TravelTimeFollowsTheRobotsSpeed) {
  spec.robots[0].speed = 0.5;
  auto res = check({go("r1", "p1", "p2", 0, kMove)});
  expect(res, "too_fast", "r1", 0, "p2");
  EXPECT_TRUE(check({go("r1", "p1", "p2", 0, 2 * kMove)}).ok());
}

TEST_F(ValidatorTest, ARobotsOwnActionsMustNotOverlap) {
  auto res = check({go("r1", "p1", "p2", 0), go("r1", "p2", "p3", 3'000)});
  expect(res, "overlap", "r1", 3'000, "p3");
}

TEST_F(ValidatorTest, ActionsAreCheckedInStartOrderWhateverTheirOrderInThePlan) {
  auto res = check({go("r1", "p2", "p3", kMove), go("r1", "p1", "p2", 0)});
  EXPECT_TRUE(res.ok()) << why(res);
}

// ---------------------------------------------------------------- objects

TEST_F(ValidatorTest, PickingUpWhereTheObjectIsNotIsObjectNotThere) {
  auto res = check({go("r1", "p1", "p2", 0), go("r1", "p2", "p3", kMove),
                    act(ActionType::pick_up, "r1", "p3", 2 * kMove, 10'000, "box")});
  expect(res, "object_not_there", "r1", 2 * kMove, "p3");
}

TEST_F(ValidatorTest, PickingUpFromAUsePlaceOtherThanTheObjectsOwnIsFine) {
  auto res = check({go("r1", "p1", "p2", 0), act(ActionType::pick_up, "r1", "p2", kMove, 10'000, "box")});
  EXPECT_TRUE(res.ok()) << why(res);
}

TEST_F(ValidatorTest, PickingUpAfterTheObjectWasDroppedElsewhereIsObjectNotThere) {
  // r1 takes the box from p2 to p3; r2 then looks for it at p4, where it no longer is
  spec.robots[1].place = "p4";
  auto res = check({go("r1", "p1", "p2", 0), act(ActionType::pick_up, "r1", "p2", kMove, 10'000, "box"),
                    go("r1", "p2", "p3", kMove + 10'000),
                    act(ActionType::drop_off, "r1", "p3", 2 * kMove + 10'000, 10'000, "box"),
                    act(ActionType::pick_up, "r2", "p4", 50'000, 10'000, "box")});
  expect(res, "object_not_there", "r2", 50'000, "p4");
}

TEST_F(ValidatorTest, PickingUpAnObjectTheRobotMayNotUseBreaksCanUse) {
  spec.robots[2].place = "p4";
  auto res = check({act(ActionType::pick_up, "r3", "p4", 0, 10'000, "box")});
  expect(res, "can_use", "r3", 0, "p4");
}

TEST_F(ValidatorTest, PickingUpABoxAnotherRobotHoldsIsObjectInUse) {
  spec.robots[0].place = "p4";
  spec.robots[1].place = "p2";
  auto res = check({act(ActionType::pick_up, "r1", "p4", 0, 10'000, "box"),
                    act(ActionType::pick_up, "r2", "p2", 5'000, 10'000, "box")});
  expect(res, "object_in_use", "r2", 5'000, "p2");
}

TEST_F(ValidatorTest, ChargingWhileAnotherRobotChargesIsObjectInUse) {
  spec.robots[0].place = "q3";
  spec.robots[1].place = "q1";
  auto res = check({act(ActionType::charge, "r2", "q1", 0, 20'000, "charger"),
                    act(ActionType::charge, "r1", "q3", 5'000, 10'000, "charger")});
  expect(res, "object_in_use", "r1", 5'000, "q3");
}

TEST_F(ValidatorTest, ChargingAfterTheOtherRobotIsDoneIsFine) {
  spec.robots[0].place = "q3";
  spec.robots[1].place = "q1";
  auto res = check({act(ActionType::charge, "r2", "q1", 0, 20'000, "charger"),
                    act(ActionType::charge, "r1", "q3", 20'000, 10'000, "charger")});
  EXPECT_TRUE(res.ok()) << why(res);
}

TEST_F(ValidatorTest, ChargingFromAPlaceTheChargerIsNotUsedFromIsObjectNotThere) {
  spec.robots[1].place = "q4";
  spec.robots[2].place = "q2";
  auto res = check({act(ActionType::charge, "r2", "q4", 0, 20'000, "charger")});
  expect(res, "object_not_there", "r2", 0, "q4");
}

TEST_F(ValidatorTest, ChargingWithoutCanUseIsCaught) {
  spec.robots[2].place = "q1";
  spec.robots[2].can_go_through = {};
  auto res = check({act(ActionType::charge, "r3", "q1", 0, 20'000, "charger")});
  expect(res, "can_use", "r3", 0, "q1");
}

TEST_F(ValidatorTest, DroppingOffWhatTheRobotDoesNotHoldIsNotHolding) {
  auto res = check({go("r1", "p1", "p2", 0), act(ActionType::drop_off, "r1", "p2", kMove, 10'000, "box")});
  expect(res, "not_holding", "r1", kMove, "p2");
}

TEST_F(ValidatorTest, AnObjectHeldAtTheStartCanBeDroppedByItsHolder) {
  spec.objects[0].place = "";
  spec.objects[0].used_by = "r1";
  spec.objects[0].used_from = {};
  missions = {delivery("d", "box", "p2")};
  auto ok = check({go("r1", "p1", "p2", 0), act(ActionType::drop_off, "r1", "p2", kMove, 10'000, "box", 0)});
  EXPECT_TRUE(ok.ok()) << why(ok);
  spec.robots[1].place = "p2";
  built.reset();
  auto bad = check({act(ActionType::drop_off, "r2", "p2", 0, 10'000, "box", 0)});
  expect(bad, "not_holding", "r2", 0, "p2");
}

TEST_F(ValidatorTest, PickingUpDuringAnotherRobotsDropOffIsObjectInUse) {
  spec.robots[1].place = "p3";
  auto res = check({go("r1", "p1", "p2", 0), act(ActionType::pick_up, "r1", "p2", kMove, 10'000, "box"),
                    act(ActionType::drop_off, "r1", "p2", kMove + 10'000, 10'000, "box"),
                    // r1 holds the box until its drop-off ends at 23340
                    act(ActionType::pick_up, "r2", "p3", kMove + 15'000, 10'000, "box")});
  expect(res, "object_in_use", "r2", kMove + 15'000, "p3");
}

// ---------------------------------------------------------------- goals

TEST_F(ValidatorTest, ADeliveryWhoseObjectNeverArrivesIsNotReached) {
  missions = {delivery("d", "box", "p3")};
  auto res = check({go("r1", "p1", "p2", 0), act(ActionType::pick_up, "r1", "p2", kMove, 10'000, "box", 0),
                    act(ActionType::drop_off, "r1", "p2", kMove + 10'000, 10'000, "box", 0)});
  expect(res, "goal_not_reached", "r1", kMove + 20'000, "p3");
}

TEST_F(ValidatorTest, ADeliveryToAStemIsReachedInAnyOfItsLeaves) {
  missions = {delivery("d", "box", "area1")};
  auto res = check({go("r1", "p1", "p2", 0), act(ActionType::pick_up, "r1", "p2", kMove, 10'000, "box", 0),
                    go("r1", "p2", "p3", kMove + 10'000),
                    act(ActionType::drop_off, "r1", "p3", 2 * kMove + 10'000, 10'000, "box", 0)});
  EXPECT_TRUE(res.ok()) << why(res);
  missions = {delivery("d", "box", "area2")};
  expect(check({go("r1", "p1", "p2", 0), act(ActionType::pick_up, "r1", "p2", kMove, 10'000, "box", 0)}),
         "goal_not_reached", "r1", kMove + 10'000, "area2");
}

TEST_F(ValidatorTest, ADeliveryStillHeldAtTheEndIsNotReached) {
  missions = {delivery("d", "box", "p2")};
  auto res = check({go("r1", "p1", "p2", 0), act(ActionType::pick_up, "r1", "p2", kMove, 10'000, "box", 0)});
  expect(res, "goal_not_reached", "r1", kMove + 10'000, "p2");
}

TEST_F(ValidatorTest, AFailedMissionIsNotRequired) {
  missions = {delivery("d", "box", "p3")};
  Plan plan;
  plan.status = PlanStatus::failed;
  plan.failures = {{"d", "no robot"}};
  EXPECT_TRUE(validate(world(), missions, plan).ok());
}

TEST_F(ValidatorTest, AGotoMissionWhoseRobotStopsElsewhereIsNotReached) {
  missions = {go_to("g", "r1", "p3")};
  expect(check({go("r1", "p1", "p2", 0)}), "goal_not_reached", "r1", kMove, "p3");
  EXPECT_TRUE(check({go("r1", "p1", "p2", 0), go("r1", "p2", "p3", kMove)}).ok());
}

TEST_F(ValidatorTest, AGotoMissionWithoutANamedRobotUsesTheRobotActingForIt) {
  missions = {go_to("g", "", "p3")};
  auto a = go("r1", "p1", "p2", 0);
  a.mission = 0;
  expect(check({a}), "goal_not_reached", "r1", kMove, "p3");
}

TEST_F(ValidatorTest, ASurveillanceTooShortIsNotReached) {
  missions = {timed("s", MissionType::surveillance, "r3", "q4", 10'000)};
  expect(check({act(ActionType::surveil, "r3", "q4", 0, 9'999, nullptr, 0)}), "goal_not_reached", "r3", 9'999, "q4");
  EXPECT_TRUE(check({act(ActionType::surveil, "r3", "q4", 0, 10'000, nullptr, 0)}).ok());
}

TEST_F(ValidatorTest, AChargeTooShortOrByAnotherRobotIsNotReached) {
  missions = {timed("c", MissionType::charging, "r1", "", 10'000)};
  spec.robots[0].place = "q3";
  spec.robots[1].place = "q1";
  expect(check({act(ActionType::charge, "r1", "q3", 0, 5'000, "charger", 0)}), "goal_not_reached", "r1", 5'000, "");
  expect(check({act(ActionType::charge, "r2", "q1", 0, 10'000, "charger", 0)}), "goal_not_reached", "r1", 10'000, "");
  EXPECT_TRUE(check({act(ActionType::charge, "r1", "q3", 0, 10'000, "charger", 0)}).ok());
}

TEST_F(ValidatorTest, APatrolOutOfOrderOrShortOfRoundsIsNotReached) {
  MissionSpec m;
  m.id = "p";
  m.type = MissionType::patrol;
  m.robot = "r1";
  m.places = {"p2", "p1"};
  m.rounds = 2;
  missions = {m};
  auto there = go("r1", "p1", "p2", 0);
  auto back = go("r1", "p2", "p1", 2 * kMove);
  auto again = go("r1", "p1", "p2", 4 * kMove);
  auto home = go("r1", "p2", "p1", 6 * kMove);
  auto v = [&](const char* place, Millis t) { return act(ActionType::visit, "r1", place, t, 1'000, nullptr, 0); };
  EXPECT_TRUE(
      check({there, v("p2", kMove), back, v("p1", 3 * kMove), again, v("p2", 5 * kMove), home, v("p1", 7 * kMove)})
          .ok());
  // one round only
  expect(check({there, v("p2", kMove), back, v("p1", 3 * kMove)}), "goal_not_reached", "r1", 3 * kMove + 1'000, "p2");
  // p1 first, then p2: the p1 visit comes before any p2, so only p2 counts and p1 is missing next
  expect(check({v("p1", 0), go("r1", "p1", "p2", 1'000), v("p2", 1'000 + kMove)}), "goal_not_reached", "r1",
         2'000 + kMove, "p1");
}

TEST_F(ValidatorTest, AGuidanceNeedsAMeetThenAGuideByTheSameRobot) {
  MissionSpec m;
  m.id = "gd";
  m.type = MissionType::guidance;
  m.from = "p2";
  m.to = "p3";
  missions = {m};
  auto meet = act(ActionType::meet, "r1", "p2", kMove, 5'000, nullptr, 0);
  auto lead = go("r1", "p2", "p3", kMove + 5'000);
  auto guide = act(ActionType::guide, "r1", "p3", 2 * kMove + 5'000, 1'000, nullptr, 0);
  EXPECT_TRUE(check({go("r1", "p1", "p2", 0), meet, lead, guide}).ok());
  expect(check({go("r1", "p1", "p2", 0), meet, lead}), "goal_not_reached", "r1", 2 * kMove + 5'000, "p3");
  expect(check({go("r1", "p1", "p2", 0), go("r1", "p2", "p3", kMove),
                act(ActionType::guide, "r1", "p3", 2 * kMove, 1'000, nullptr, 0)}),
         "goal_not_reached", "r1", 2 * kMove + 1'000, "p2");
}

// ---------------------------------------------------------------- plan shape, fixed actions, status

TEST_F(ValidatorTest, CoarseActionsInTheFinePlanAreBadActions) {
  Action a;
  a.robot = R("r1");
  a.type = ActionType::move;
  a.from = P("area1");
  a.place = P("area2");
  a.start = 7;
  a.duration = 10;
  expect(check({a}), "bad_action", "r1", 7, "area2");
}

TEST_F(ValidatorTest, ConflictsWithFixedActionsOfOtherGroupsAreCaught) {
  spec.robots[1].place = "p3";
  // r2's kept plan takes it from p3 into p2 at 1000; the new plan sends r1 into p2 at 2000
  auto res = check({go("r1", "p1", "p2", 2'000)}, {go("r2", "p3", "p2", 1'000)});
  expect(res, "occupancy", "r1", 2'000, "p2");
  // and the charger r2 holds in its kept plan
  spec.robots[0].place = "q3";
  spec.robots[1].place = "q1";
  built.reset();
  auto res2 = check({act(ActionType::charge, "r1", "q3", 0, 10'000, "charger")},
                    {act(ActionType::charge, "r2", "q1", 0, 30'000, "charger")});
  expect(res2, "object_in_use", "r1", 0, "q3");
}

TEST_F(ValidatorTest, ActionsForARobotOutOfServiceAreCaught) {
  spec.robots[0].status = RobotStatus::out_of_service;
  expect(check({go("r1", "p1", "p2", 0)}), "robot_unavailable", "r1", 0, "p1");
}

TEST_F(ValidatorTest, TheFirstViolationInTimeIsReported) {
  // listed first but later: r1 too fast at 10 s; listed second but earlier: r2 not there at 1 s
  auto res = check({go("r1", "p1", "p2", 10'000, 1), go("r2", "q1", "q2", 1'000)});
  expect(res, "not_there", "r2", 1'000, "q1");
}

TEST_F(ValidatorTest, ACompleteMarkerChecksOnlyTimeOrder) {
  missions = {delivery("d", "box", "p4")};  // already there
  EXPECT_TRUE(check({act(ActionType::complete, "r1", "p4", 0, 1, "box", 0)}).ok());
  // a marker without an object (mission_complete robot place) is in the robot's time order
  expect(check({go("r1", "p1", "p2", 0), act(ActionType::complete, "r1", "p4", 100, 1, nullptr, 0)}), "overlap", "r1",
         100, "p4");
}

// The paper's delivery_complete line names no robot, and POPF starts it while the robot drives on: it is not
// the robot's busy time, even when the parser charges it to the robot that dropped the object (issue 15 D6).
TEST_F(ValidatorTest, ADeliveryMarkerIsNotTheRobotsBusyTime) {
  missions = {delivery("d", "box", "p4")};  // already there
  EXPECT_TRUE(check({go("r1", "p1", "p2", 0), act(ActionType::complete, "r1", "p4", 100, 1, "box", 0)}).ok());
}

// ---------------------------------------------------------------- the paper's intersection (Figures 12–13)

WorldSpec intersection_world() {
  WorldSpec s;
  s.name = "intersection";
  s.places.push_back({"area4", "area", {0, 0}, "", "", false});
  s.places.push_back({"area5", "area", {10, 0}, "", "", false});
  for (int a : {4, 5})
    for (int l = 1; l <= 5; ++l)
      s.places.push_back({"corridor" + std::to_string(a) + "0" + std::to_string(l),
                          "corridor",
                          {0, 0},
                          "area" + std::to_string(a),
                          "",
                          false});
  for (int a : {4, 5})
    for (int arm : {1, 2, 4, 5}) {
      auto c = "corridor" + std::to_string(a) + "0";
      s.connections.push_back({c + std::to_string(arm), c + "3", 3.34, false});
    }
  s.connections.push_back({"corridor401", "corridor505", 3.34, false});  // area4's east arm to area5's west arm
  s.robots.push_back({"robot1", 1.0, {}, {}, {}, "corridor504", RobotStatus::idle});
  s.robots.push_back({"robot2", 1.0, {}, {}, {}, "corridor505", RobotStatus::idle});
  return s;
}

TEST(ValidatorPaper, Figure13StepAsidePlanIsValid) {
  World w(intersection_world());
  std::vector<MissionSpec> missions = {go_to("m1", "robot1", "corridor401"), go_to("m2", "robot2", "corridor504")};
  auto g = [&](const char* r, const char* a, const char* b, Millis t) {
    Action x;
    x.robot = *w.find_robot(r);
    x.from = *w.find_place(a);
    x.place = *w.find_place(b);
    x.start = t;
    x.duration = kMove;
    return x;
  };
  Plan plan;
  plan.actions = {
      g("robot2", "corridor505", "corridor503", 0),      g("robot2", "corridor503", "corridor501", 3'341),
      g("robot1", "corridor504", "corridor503", 6'682),  g("robot1", "corridor503", "corridor505", 10'023),
      g("robot2", "corridor501", "corridor503", 13'364), g("robot1", "corridor505", "corridor401", 13'364),
      g("robot2", "corridor503", "corridor504", 16'705),
  };
  auto res = validate(w, missions, plan);
  EXPECT_TRUE(res.ok()) << res.violation->rule << ": " << res.violation->message;

  // robot1 entering the centre one millisecond before robot2 has left it is caught
  plan.actions[2].start = 6'680;
  plan.actions[3].start = 10'021;
  res = validate(w, missions, plan);
  ASSERT_FALSE(res.ok());
  EXPECT_EQ(res.violation->rule, "occupancy");
  EXPECT_EQ(res.violation->robot, "robot1");
  EXPECT_EQ(res.violation->time, 6'680);
  EXPECT_EQ(res.violation->place, "corridor503");
}

TEST(ValidatorPaper, Figure12PlanWithoutOccupancyIsRejected) {
  World w(intersection_world());
  std::vector<MissionSpec> missions = {go_to("m1", "robot1", "corridor401"), go_to("m2", "robot2", "corridor504")};
  auto g = [&](const char* r, const char* a, const char* b, Millis t) {
    Action x;
    x.robot = *w.find_robot(r);
    x.from = *w.find_place(a);
    x.place = *w.find_place(b);
    x.start = t;
    x.duration = kMove;
    return x;
  };
  Plan plan;
  plan.actions = {
      g("robot2", "corridor505", "corridor503", 0),     g("robot1", "corridor504", "corridor503", 0),
      g("robot1", "corridor503", "corridor505", 3'341), g("robot2", "corridor503", "corridor504", 3'341),
      g("robot1", "corridor505", "corridor401", 6'682),
  };
  auto res = validate(w, missions, plan);
  ASSERT_FALSE(res.ok());
  EXPECT_EQ(res.violation->rule, "occupancy");
  EXPECT_EQ(res.violation->robot, "robot2");  // both enter at 0; the tie goes to the later-listed robot
  EXPECT_EQ(res.violation->time, 0);
  EXPECT_EQ(res.violation->place, "corridor503");
}

// ---------------------------------------------------------------- the paper's charging (Figures 14–15)

// area2, area3 and area9 of the paper world: robot1 at corridor203, robot2 at corridor904, charger1 in
// area3 used from corridor305 and corridor304 (one robot at a time).
WorldSpec charging_piece() {
  WorldSpec s;
  s.name = "charging";
  for (int a : {2, 3, 9}) s.places.push_back({"area" + std::to_string(a), "area", {0, 0}, "", "", false});
  for (int a : {2, 3, 9})
    for (int l = 1; l <= 5; ++l)
      s.places.push_back({"corridor" + std::to_string(a) + "0" + std::to_string(l),
                          "corridor",
                          {0, 0},
                          "area" + std::to_string(a),
                          "",
                          false});
  for (int a : {2, 3, 9})
    for (int arm : {1, 2, 4, 5}) {
      auto c = "corridor" + std::to_string(a) + "0";
      s.connections.push_back({c + std::to_string(arm), c + "3", 3.34, false});
    }
  s.connections.push_back({"corridor201", "corridor305", 3.34, false});  // area2 east arm - area3 west arm
  s.connections.push_back({"corridor304", "corridor902", 3.34, false});  // area3 south arm - area9 north arm
  s.robots.push_back({"robot1", 1.0, {}, {"charger"}, {}, "corridor203", RobotStatus::idle});
  s.robots.push_back({"robot2", 1.0, {}, {"charger"}, {}, "corridor904", RobotStatus::idle});
  s.objects.push_back({"charger1", "charger", "area3", "", {"corridor305", "corridor304"}});
  return s;
}

TEST(ValidatorPaper, Figure14BothRobotsAtCharger1AtOnceIsObjectInUse) {
  World w(charging_piece());
  std::vector<MissionSpec> missions = {timed("c1", MissionType::charging, "robot1", "", 20'000),
                                       timed("c2", MissionType::charging, "robot2", "", 20'000)};
  auto g = [&](const char* r, const char* a, const char* b, Millis t) {
    Action x;
    x.robot = *w.find_robot(r);
    x.from = *w.find_place(a);
    x.place = *w.find_place(b);
    x.start = t;
    x.duration = kMove;
    return x;
  };
  auto charge = [&](const char* r, const char* p, Millis t) {
    Action x;
    x.robot = *w.find_robot(r);
    x.type = ActionType::charge;
    x.place = *w.find_place(p);
    x.object = *w.find_object("charger1");
    x.start = t;
    x.duration = 20'000;
    x.mission = x.robot.v == 0 ? 0 : 1;
    return x;
  };
  Plan plan;
  plan.actions = {g("robot1", "corridor203", "corridor201", 0),     g("robot2", "corridor904", "corridor903", 0),
                  g("robot1", "corridor201", "corridor305", 3'341), g("robot2", "corridor903", "corridor902", 3'341),
                  charge("robot1", "corridor305", 6'682),           g("robot2", "corridor902", "corridor304", 6'682),
                  charge("robot2", "corridor304", 10'023)};
  auto res = validate(w, missions, plan);
  ASSERT_FALSE(res.ok());
  EXPECT_EQ(res.violation->rule, "object_in_use");
  EXPECT_EQ(res.violation->robot, "robot2");
  EXPECT_EQ(res.violation->time, 10'023);
  EXPECT_EQ(res.violation->place, "corridor304");

  // Figure 15a: robot2 waits at corridor304 until robot1 is done with charger1
  plan.actions.back().start = 26'682;
  res = validate(w, missions, plan);
  EXPECT_TRUE(res.ok()) << res.violation->rule << ": " << res.violation->message;
}

// ---------------------------------------------------------------- property: the sweep against brute force

// Random timetables of legal moves (connected, exact travel time, no overlap per robot) on a 4 x 4 grid of
// leaves with 4 robots: the only rule they can break is occupancy. The validator's verdict and time must
// equal the earliest overlap found by comparing every pair of stays.
TEST(ValidatorProperty, OccupancyVerdictMatchesBruteForceOnRandomPlans) {
  constexpr int kSide = 4, kRobots = 4;
  WorldSpec s;
  s.name = "grid";
  s.places.push_back({"g", "area", {0, 0}, "", "", false});
  auto name = [](int x, int y) { return "c" + std::to_string(x) + std::to_string(y); };
  for (int y = 0; y < kSide; ++y)
    for (int x = 0; x < kSide; ++x) s.places.push_back({name(x, y), "corridor", {0, 0}, "g", "", false});
  for (int y = 0; y < kSide; ++y)
    for (int x = 0; x < kSide; ++x) {
      if (x + 1 < kSide) s.connections.push_back({name(x, y), name(x + 1, y), 1.0, false});
      if (y + 1 < kSide) s.connections.push_back({name(x, y), name(x, y + 1), 1.0, false});
    }
  for (int r = 0; r < kRobots; ++r)
    s.robots.push_back({"r" + std::to_string(r), 1.0, {}, {}, {}, name(r, r), RobotStatus::idle});
  World w(std::move(s));

  std::mt19937_64 rng(42);
  int conflicts = 0, valid = 0;
  for (int trial = 0; trial < 2'000; ++trial) {
    struct Stay {
      std::uint32_t place, robot;
      Millis from, to;
    };
    std::vector<Stay> stays;
    Plan plan;
    for (std::uint32_t r = 0; r < kRobots; ++r) {
      PlaceId at = w.robot_place(RobotId{r});
      Millis t = static_cast<Millis>(rng() % 3'000), since = 0;
      const int moves = static_cast<int>(rng() % 6);
      for (int k = 0; k < moves; ++k) {
        const auto& nbs = w.neighbours(at);
        const auto& nb = nbs[rng() % nbs.size()];
        Action a;
        a.robot = RobotId{r};
        a.from = at;
        a.place = nb.place;
        a.start = t;
        a.duration = 1'000 + static_cast<Millis>(rng() % 2) * 500;  // at least the travel time
        plan.actions.push_back(a);
        stays.push_back({at.v, r, since, a.end()});
        since = a.start;
        at = nb.place;
        t = a.end() + static_cast<Millis>(rng() % 3) * 500;
      }
      stays.push_back({at.v, r, since, kForever});
    }
    std::shuffle(plan.actions.begin(), plan.actions.end(), rng);
    Millis first = kForever;
    for (std::size_t i = 0; i < stays.size(); ++i)
      for (std::size_t j = i + 1; j < stays.size(); ++j) {
        const auto &a = stays[i], &b = stays[j];
        if (a.place != b.place || a.robot == b.robot) continue;
        const Millis lo = std::max(a.from, b.from), hi = std::min(a.to, b.to);
        if (lo < hi) first = std::min(first, lo);
      }
    const auto res = validate(w, {}, plan);
    if (first == kForever) {
      ++valid;
      EXPECT_TRUE(res.ok()) << "trial " << trial << ": " << res.violation->rule << ": " << res.violation->message;
    } else {
      ++conflicts;
      ASSERT_FALSE(res.ok()) << "trial " << trial << " has an overlap at " << first;
      EXPECT_EQ(res.violation->rule, "occupancy") << "trial " << trial << ": " << res.violation->message;
      EXPECT_EQ(res.violation->time, first) << "trial " << trial << ": " << res.violation->message;
    }
  }
  // both outcomes are well represented, so the comparison means something
  EXPECT_GT(conflicts, 200);
  EXPECT_GT(valid, 200);
}

// ---------------------------------------------------------------- scale

// 1,000 robots in a convoy round a ring of 2,000 leaves, 100 moves each: 100,000 actions. Each robot enters
// the place ahead the instant the robot in front has left it, so every occupancy interval touches the next.
// Its speed is measured by fleet-bench (validate_ms), never asserted here: CI machines are shared and noisy.
TEST(ValidatorScale, HundredThousandActionsValidate) {
  constexpr int kRobots = 1'000, kPlaces = 2 * kRobots, kSteps = 100;
  WorldSpec s;
  s.name = "ring";
  s.places.push_back({"ring", "area", {0, 0}, "", "", false});
  for (int i = 0; i < kPlaces; ++i)
    s.places.push_back({"c" + std::to_string(i), "corridor", {0, 0}, "ring", "", false});
  for (int i = 0; i < kPlaces; ++i)
    s.connections.push_back({"c" + std::to_string(i), "c" + std::to_string((i + 1) % kPlaces), 3.34, false});
  for (int r = 0; r < kRobots; ++r)
    s.robots.push_back({"r" + std::to_string(r), 1.0, {}, {}, {}, "c" + std::to_string(2 * r), RobotStatus::idle});
  World w(std::move(s));
  Plan plan;
  plan.actions.reserve(kRobots * kSteps);
  for (int k = 0; k < kSteps; ++k)
    for (int r = 0; r < kRobots; ++r) {
      Action a;
      a.robot = RobotId{static_cast<std::uint32_t>(r)};
      a.from = PlaceId{static_cast<std::uint32_t>(1 + (2 * r + k) % kPlaces)};
      a.place = PlaceId{static_cast<std::uint32_t>(1 + (2 * r + k + 1) % kPlaces)};
      a.start = k * kMove;
      a.duration = kMove;
      plan.actions.push_back(a);
    }
  auto res = validate(w, {}, plan);
  EXPECT_TRUE(res.ok()) << res.violation->rule << ": " << res.violation->message;

  // r1 leaves c100 one millisecond late at its 99th step: r0, right behind, enters c100 while it is there
  plan.actions[static_cast<std::size_t>(kSteps - 2) * kRobots + 1].duration += 1;
  res = validate(w, {}, plan);
  ASSERT_FALSE(res.ok());
  EXPECT_EQ(res.violation->rule, "occupancy");
  EXPECT_EQ(res.violation->robot, "r0");
  EXPECT_EQ(res.violation->time, (kSteps - 1) * kMove);
  EXPECT_EQ(res.violation->place, "c100");
}

}  // namespace
}  // namespace fleetd::core
