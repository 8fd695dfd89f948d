// check_failure_report: a robot's blocked report is believed only for a connection or place that exists and
// is on or next to its remaining route (issue 12: an impostor's report of a far place re-planned the fleet).
#include <fleetd/json/world_json.hpp>
#include <fleetd/server/report_checks.hpp>

#include <gtest/gtest.h>

namespace fleetd::server {
namespace {

using api::robot::ActionFailed;
using api::robot::FailureReason;

// a1 - a2 - a3 - a4 in A, a4 - b1 into B; r1 at a1, r2 at b1
core::World world() {
  return core::World(fleetd::json::world_from_json(R"({"name": "line", "places": [
    {"name": "A", "type": "area", "position": {"x": 0, "y": 0}},
    {"name": "B", "type": "area", "position": {"x": 10, "y": 0}},
    {"name": "a1", "type": "corridor", "position": {"x": 0, "y": 0}, "inside": "A"},
    {"name": "a2", "type": "corridor", "position": {"x": 1, "y": 0}, "inside": "A"},
    {"name": "a3", "type": "corridor", "position": {"x": 2, "y": 0}, "inside": "A"},
    {"name": "a4", "type": "corridor", "position": {"x": 3, "y": 0}, "inside": "A"},
    {"name": "b1", "type": "corridor", "position": {"x": 10, "y": 0}, "inside": "B"}],
    "connections": [{"from": "a1", "to": "a2", "distance": 1}, {"from": "a2", "to": "a3", "distance": 1},
                    {"from": "a3", "to": "a4", "distance": 1}, {"from": "a4", "to": "b1", "distance": 7}],
    "robots": [{"name": "r1", "place": "a1"}, {"name": "r2", "place": "b1"}]})"));
}

struct Fixture {
  core::World w = world();
  std::vector<core::Action> actions;
  std::vector<ActionState> states;
  Fixture() {
    auto p = [&](const char* n) { return *w.find_place(n); };
    auto move = [&](const char* robot, const char* from, const char* to, core::Millis start) {
      core::Action a;
      a.robot = *w.find_robot(robot);
      a.from = p(from);
      a.place = p(to);
      a.start = start;
      a.duration = 1000;
      return a;
    };
    actions = {move("r1", "a1", "a2", 0), move("r1", "a2", "a3", 1000), move("r2", "b1", "a4", 0)};
    states = {ActionState::released, ActionState::pending, ActionState::released};
  }
  std::optional<ReportRefusal> check(std::size_t index, ActionFailed f) const {
    return check_failure_report(w, actions, states, index, w.spec(), f);
  }
};

ActionFailed connection(const char* from, const char* to) {
  ActionFailed f;
  f.reason = FailureReason::blocked;
  f.connection_from = from;
  f.connection_to = to;
  return f;
}

ActionFailed place(const char* name) {
  ActionFailed f;
  f.reason = FailureReason::blocked;
  f.place = name;
  return f;
}

TEST(ReportChecks, TheRemainingRouteIsTheFailedActionAndTheRobotsLaterOnes) {
  Fixture fx;
  EXPECT_EQ(remaining_route(fx.w, fx.actions, fx.states, 0), (std::vector<std::string>{"a1", "a2", "a3"}));
  EXPECT_EQ(remaining_route(fx.w, fx.actions, fx.states, 2), (std::vector<std::string>{"b1", "a4"}));
  fx.states[1] = ActionState::cancelled;
  EXPECT_EQ(remaining_route(fx.w, fx.actions, fx.states, 0), (std::vector<std::string>{"a1", "a2"}));
}

TEST(ReportChecks, ABlockedConnectionOnOrNextToTheRouteIsBelieved) {
  Fixture fx;
  EXPECT_FALSE(fx.check(0, connection("a1", "a2")));
  EXPECT_FALSE(fx.check(0, connection("a3", "a2"))) << "either direction, later on the route";
  EXPECT_FALSE(fx.check(0, connection("a3", "a4"))) << "touches the route";
}

TEST(ReportChecks, AnUnknownOrFarConnectionIsRefused) {
  Fixture fx;
  auto r = fx.check(0, connection("a1", "a3"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "unknown_connection");
  EXPECT_EQ(r->field, "connection");
  r = fx.check(0, connection("a4", "b1"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "not_on_route");
  EXPECT_NE(r->message.find("a1, a2, a3"), std::string::npos) << r->message;
  EXPECT_FALSE(fx.check(2, connection("a4", "b1"))) << "but it is r2's own move";
}

TEST(ReportChecks, ABlockedPlaceMustExistAndBeOnOrNextToTheRoute) {
  Fixture fx;
  EXPECT_FALSE(fx.check(0, place("a2")));
  EXPECT_FALSE(fx.check(0, place("a4"))) << "next to a3";
  auto r = fx.check(0, place("b1"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "not_on_route");
  EXPECT_EQ(r->field, "place");
  r = fx.check(0, place("nowhere"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "unknown_place");
}

TEST(ReportChecks, BreakdownsAndOtherFailuresAreTheRobotsOwn) {
  Fixture fx;
  ActionFailed f;
  f.reason = FailureReason::breakdown;
  EXPECT_FALSE(fx.check(0, f));
  f.reason = FailureReason::other;
  f.message = "gripper";
  EXPECT_FALSE(fx.check(0, f));
}

}  // namespace
}  // namespace fleetd::server
