// Continuous operation (ReplanPolicy::add_missions): missions that arrive while a plan executes are planned
// into it. The plan in execution must stay exactly as it is, the new missions must be done, and the merged
// plan, with the actions running at `now`, must pass the validator. Also: a cancelled mission re-plans only
// its robot's group.
#include <fleetd/core/paper_cases.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/core/validator.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

using namespace fleetd::core;

namespace {

const PaperCase kCase{2, 1, {3003, 203, 802}, {2001, 3302, 604}, {2101, 2403, 1202}};

WorldSpec world_with_boxes() {
  auto s = paper_case_world(kCase);
  for (auto [name, where] : {std::pair{"box1", 1503}, {"box2", 2605}, {"box3", 3401}}) {
    ObjectSpec o;
    o.name = name;
    o.cls = "box";
    o.place = paper_corridor(where);
    s.objects.push_back(o);
  }
  return s;
}

MissionSpec delivery(const std::string& object, int target, const std::string& robot = "") {
  MissionSpec m;
  m.id = "deliver-" + object + "-late";
  m.type = MissionType::delivery;
  m.object = object;
  m.target = paper_corridor(target);
  m.robot = robot;
  return m;
}

struct Running {
  World world;
  std::vector<MissionSpec> missions = paper_case_missions(kCase);
  Plan plan;
  explicit Running(WorldSpec spec = world_with_boxes()) : world(std::move(spec)) {
    PlanRequest req;
    req.world = &world;
    req.missions = missions;
    InlineExecutor ex;
    plan = make_hierarchical_planner()->solve(req, ex);
  }
  ReplanInput input(Millis now) const {
    ReplanInput in;
    in.world = &world;
    in.plan = &plan;
    in.missions = &missions;
    in.state = nominal_state(world, plan, now);
    return in;
  }
  ReplanOutcome add(Millis now, const std::vector<MissionSpec>& arrivals, ArrivalOptions opt = {}) const {
    ReplanPolicy policy(make_hierarchical_planner());
    InlineExecutor ex;
    return policy.add_missions(input(now), arrivals, opt, ex);
  }
  Millis at(double f) const { return static_cast<Millis>(static_cast<double>(plan.stats.makespan) * f); }
};

/// The old plan's actions that have not started by `now`, on the new timeline (t = 0 is now).
std::vector<Action> not_started(const Plan& p, Millis now) {
  std::vector<Action> out;
  for (auto a : p.actions)
    if (a.start > now) {
      a.start -= now;
      a.mission = -1;
      out.push_back(a);
    }
  return out;
}

/// Is every one of `old` (mission tags aside) in `merged`, unchanged?
bool keeps_all(const std::vector<Action>& old, const Plan& merged) {
  for (const auto& a : old) {
    const bool found = std::any_of(merged.actions.begin(), merged.actions.end(), [&](Action b) {
      b.mission = -1;
      return b == a;
    });
    if (!found) return false;
  }
  return true;
}

std::size_t index_of(const std::vector<MissionSpec>& ms, const std::string& id) {
  for (std::size_t i = 0; i < ms.size(); ++i)
    if (ms[i].id == id) return i;
  return ms.size();
}

}  // namespace

TEST(Arrivals, NewMissionsArePlannedIntoThePlanWhichStaysAsItIs) {
  Running r;
  ASSERT_EQ(r.plan.status, PlanStatus::complete);
  for (double f : {0.0, 0.1, 0.25, 0.5, 0.75, 0.9}) {
    SCOPED_TRACE("now at " + std::to_string(f) + " of the plan");
    const auto now = r.at(f);
    auto out = r.add(now, {delivery("box1", 1001), delivery("box2", 3605)});
    ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
    EXPECT_EQ(out.scope, ReplanScope::incremental);
    EXPECT_EQ(out.trouble, Trouble::arrival);
    EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
    EXPECT_TRUE(out.plan.failures.empty()) << out.plan.failures.front().reason;
    EXPECT_TRUE(out.deferred.empty());
    // nothing of the plan in execution changed: every action not started is in the merged plan as it was
    EXPECT_TRUE(keeps_all(not_started(r.plan, now), out.plan));
    // the new ones are assigned and picked up exactly once
    for (auto id : {"deliver-box1-late", "deliver-box2-late"}) {
      const auto m = index_of(out.missions, id);
      ASSERT_LT(m, out.missions.size());
      EXPECT_GE(out.plan.assignment[m], 0);
      const auto picks = std::count_if(out.plan.actions.begin(), out.plan.actions.end(), [&](const Action& a) {
        return a.type == ActionType::pick_up && a.mission == static_cast<std::int32_t>(m);
      });
      EXPECT_EQ(picks, 1);
    }
    // and the old missions still are in it, planned as before
    for (const auto& m : r.missions) {
      if (std::count(out.completed_missions.begin(), out.completed_missions.end(), m.id)) continue;
      EXPECT_LT(index_of(out.missions, m.id), out.missions.size()) << m.id;
    }
  }
}

TEST(Arrivals, ABusyRobotNamedByTheMissionStartsItWhenItsWorkIsDone) {
  Running r;
  // the robot with the longest remaining work
  RobotId busiest{0};
  Millis last = 0;
  for (const auto& a : r.plan.actions)
    if (a.end() > last) {
      last = a.end();
      busiest = a.robot;
    }
  const auto now = r.at(0.2);
  const auto name = r.world.robot(busiest).name;
  auto out = r.add(now, {delivery("box3", 1001, name)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  ASSERT_TRUE(out.check.ok()) << out.check.violation->message;
  const auto m = static_cast<std::int32_t>(index_of(out.missions, "deliver-box3-late"));
  Millis kept_end = 0;
  for (const auto& a : not_started(r.plan, now))
    if (a.robot == busiest) kept_end = std::max(kept_end, a.end());
  bool any = false;
  for (const auto& a : out.plan.actions)
    if (a.mission == m) {
      any = true;
      EXPECT_EQ(a.robot, busiest);
      EXPECT_GE(a.start, kept_end) << "a new action starts before the robot's committed work ends";
    }
  EXPECT_TRUE(any);
  EXPECT_EQ(out.replanned_robots, std::vector<std::string>{name});
}

TEST(Arrivals, ADeliveryOfAnObjectThePlanStillMovesIsDeferred) {
  Running r;
  const auto now = r.at(0.1);
  auto again = delivery("water", 3605);
  auto out = r.add(now, {again, delivery("box1", 1001)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.deferred, std::vector<std::string>{again.id});
  EXPECT_EQ(index_of(out.missions, again.id), out.missions.size());
  EXPECT_LT(index_of(out.missions, "deliver-box1-late"), out.missions.size());
}

TEST(Arrivals, AMissionAlreadyInThePlanOrForAnUnavailableRobotFails) {
  Running r;
  auto dup = r.missions.front();
  ArrivalOptions opt;
  for (std::uint32_t i = 0; i < r.world.robot_count(); ++i) opt.unavailable.push_back(r.world.robot(RobotId{i}).name);
  auto out = r.add(r.at(0.3), {dup, delivery("box1", 1001)}, opt);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  std::set<std::string> failed;
  for (const auto& f : out.plan.failures) failed.insert(f.mission);
  EXPECT_TRUE(failed.count(dup.id));
  EXPECT_TRUE(failed.count("deliver-box1-late"));
  EXPECT_TRUE(keeps_all(not_started(r.plan, r.at(0.3)), out.plan));
}

TEST(Arrivals, ArrivalsAtEveryTwentiethOfThePlanValidateWithEveryCandidateCount) {
  Running r;
  for (std::size_t k : {std::size_t{0}, std::size_t{1}, std::size_t{6}})
    for (int i = 0; i <= 20; ++i) {
      const auto now = r.at(i / 20.0);
      ArrivalOptions opt;
      opt.candidates = k;
      auto out = r.add(now, {delivery("box1", 3605), delivery("box3", 1001)}, opt);
      ASSERT_EQ(out.status, ReplanStatus::replanned) << "k " << k << " at " << i << ": " << out.reason;
      EXPECT_TRUE(out.check.ok()) << "k " << k << " at " << i;
      EXPECT_TRUE(keeps_all(not_started(r.plan, now), out.plan)) << "k " << k << " at " << i;
    }
}

TEST(Arrivals, ARobotParkedWhereTheMissionGoesIsMovedAsideWithoutTryingEveryRobot) {
  // robot4 can carry nothing, so it has no work, and it stands on the new delivery's target. It is in
  // the request anyway, so the planner can move it aside: the arrival is planned at the first try, not
  // after a failed try with robot4 as a wall (one that costs a search's whole budget) and then one with
  // every robot
  auto spec = world_with_boxes();
  RobotSpec idle = spec.robots.front();
  idle.name = "robot4";
  idle.can_use.clear();
  idle.place = paper_corridor(1001);
  spec.robots.push_back(idle);
  Running r(spec);
  ASSERT_EQ(r.plan.status, PlanStatus::complete);
  const auto robot4 = *r.world.find_robot("robot4");
  for (const auto& a : r.plan.actions) ASSERT_NE(a.robot, robot4) << "robot4 was given work";
  const auto now = r.at(0.3);
  ArrivalOptions opt;
  opt.candidates = 1;
  auto out = r.add(now, {delivery("box1", 1001)}, opt);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_TRUE(out.check.ok()) << out.check.violation->message;
  EXPECT_TRUE(out.plan.failures.empty()) << out.plan.failures.front().reason;
  EXPECT_FALSE(out.escalated) << out.reason;
  EXPECT_TRUE(keeps_all(not_started(r.plan, now), out.plan));
  const auto m = static_cast<std::int32_t>(index_of(out.missions, "deliver-box1-late"));
  bool delivered = false, moved = false;
  for (const auto& a : out.plan.actions) {
    if (a.mission == m && a.type == ActionType::drop_off)
      delivered = a.place == *r.world.find_place(paper_corridor(1001));
    if (a.robot == robot4 && a.type == ActionType::goto_place) moved = true;
  }
  EXPECT_TRUE(delivered);
  EXPECT_TRUE(moved) << "robot4 steps aside";
}

TEST(Arrivals, TheSameInputGivesTheSamePlan) {
  Running r;
  auto a = r.add(r.at(0.4), {delivery("box1", 1001), delivery("box2", 3605)});
  auto b = r.add(r.at(0.4), {delivery("box1", 1001), delivery("box2", 3605)});
  EXPECT_EQ(a.plan.actions, b.plan.actions);
}

TEST(Cancel, ACancelledMissionReplansOnlyItsRobotsGroup) {
  Running r;
  ASSERT_GE(r.plan.groups.size(), 2u) << "the case is planned in separate groups";
  const auto now = r.at(0.2);
  const auto& victim = r.missions.front();
  const auto robot = static_cast<std::uint32_t>(r.plan.assignment[0]);
  FailureReport rep;
  rep.kind = ReportKind::mission_cancelled;
  rep.mission = victim.id;
  ReplanPolicy policy(make_hierarchical_planner());
  InlineExecutor ex;
  auto in = r.input(now);
  in.reports = {rep};
  auto out = policy.replan(in, ex);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.trouble, Trouble::cancelled);
  EXPECT_EQ(out.scope, ReplanScope::group);
  EXPECT_TRUE(out.check.ok());
  EXPECT_EQ(index_of(out.missions, victim.id), out.missions.size()) << "the cancelled mission is gone";
  EXPECT_FALSE(std::count(out.completed_missions.begin(), out.completed_missions.end(), victim.id));
  // robots outside the victim's group keep their plans
  std::set<std::uint32_t> group;
  for (const auto& g : r.plan.groups)
    if (std::find(g.begin(), g.end(), RobotId{robot}) != g.end())
      for (auto m : g) group.insert(m.v);
  for (const auto& name : out.replanned_robots) EXPECT_TRUE(group.count(r.world.find_robot(name)->v)) << name;
  // a cancellation of a mission that is not in the plan is refused
  rep.mission = "no-such-mission";
  in.reports = {rep};
  EXPECT_EQ(policy.replan(in, ex).status, ReplanStatus::rejected);
}

// The commitment horizon (ArrivalOptions::horizon_ms): a robot takes new work only when its committed work
// ends within it. Early in the plan every robot is busy for longer, so a new mission waits (it is not
// planned, nothing of the plan changes); one that names its robot is planned at once; without the horizon
// the same mission is planned into a busy robot's queue.
TEST(Arrivals, UnderTheCommitmentHorizonAMissionWaitsUntilARobotIsNearlyFree) {
  Running r;
  ASSERT_EQ(r.plan.status, PlanStatus::complete);
  const auto now = r.at(0.1);
  ArrivalOptions horizon;
  horizon.horizon_ms = 5'000;
  auto out = r.add(now, {delivery("box1", 1001)}, horizon);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.waiting, std::vector<std::string>{"deliver-box1-late"});
  EXPECT_EQ(index_of(out.missions, "deliver-box1-late"), out.missions.size());
  EXPECT_TRUE(keeps_all(not_started(r.plan, now), out.plan));
  EXPECT_TRUE(out.check.ok());

  auto named = delivery("box1", 1001, "robot2");
  out = r.add(now, {named}, horizon);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_TRUE(out.waiting.empty());
  const auto m = index_of(out.missions, named.id);
  ASSERT_LT(m, out.missions.size());
  EXPECT_GE(out.plan.assignment[m], 0);

  out = r.add(now, {delivery("box1", 1001)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_TRUE(out.waiting.empty());
  EXPECT_GE(out.plan.assignment[index_of(out.missions, "deliver-box1-late")], 0);

  // after the plan every robot is free: both missions are planned, one robot each
  out = r.add(r.plan.stats.makespan + 1, {delivery("box1", 1001), delivery("box3", 3605)}, horizon);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_TRUE(out.waiting.empty());
  EXPECT_TRUE(out.plan.failures.empty());
}

// Under the horizon a free robot takes the waiting mission it reaches soonest: robot1 (in area30, with no
// work) takes box3's delivery (area34, near) and box1's (area15, far) waits, because robot2 and robot3 are
// busy beyond the horizon. A mission that has waited long enough goes first even so.
TEST(Arrivals, UnderTheCommitmentHorizonTheNearestMissionGoesFirstAndALongWaitWins) {
  auto missions = paper_case_missions(kCase);
  missions.resize(2);
  missions[0].robot = "robot2";
  missions[1].robot = "robot3";
  World world(world_with_boxes());
  PlanRequest req;
  req.world = &world;
  req.missions = missions;
  InlineExecutor ex;
  const auto plan = make_hierarchical_planner()->solve(req, ex);
  ASSERT_EQ(plan.status, PlanStatus::complete);
  ReplanInput in;
  in.world = &world;
  in.plan = &plan;
  in.missions = &missions;
  in.state = nominal_state(world, plan, plan.stats.makespan / 10);
  ArrivalOptions horizon;
  horizon.horizon_ms = 5'000;
  const auto far = delivery("box1", 1001), near = delivery("box3", 3605);
  ReplanPolicy policy(make_hierarchical_planner());
  auto out = policy.add_missions(in, {far, near}, horizon, ex);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.waiting, std::vector<std::string>{far.id});
  const auto m = index_of(out.missions, near.id);
  ASSERT_LT(m, out.missions.size());
  EXPECT_EQ(world.robot(RobotId{static_cast<std::uint32_t>(out.plan.assignment[m])}).name, "robot1");
  EXPECT_TRUE(out.check.ok());

  horizon.waited_ms = {600'000, 0};  // the far one has waited ten minutes
  out = policy.add_missions(in, {far, near}, horizon, ex);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.waiting, std::vector<std::string>{near.id});
}
