// Re-planning policy tests on the paper's three-robot delivery (Case 2 instance 1, Table 6's setting).
// The oracle is the validator, on a world this file builds on its own from the plan and `now`.
#include <fleetd/core/paper_cases.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/core/validator.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>
#include <set>

using namespace fleetd::core;

namespace {

const PaperCase kCase{2, 1, {3003, 203, 802}, {2001, 3302, 604}, {2101, 2403, 1202}};

struct Delivery {
  World world{paper_case_world(kCase)};
  std::vector<MissionSpec> missions = paper_case_missions(kCase);
  Plan plan;
  InlineExecutor ex;
  Delivery() {
    PlanRequest req;
    req.world = &world;
    req.missions = missions;
    plan = make_hierarchical_planner()->solve(req, ex);
  }
  RobotId robot(int i) const { return RobotId{static_cast<std::uint32_t>(i)}; }
  std::string name(RobotId r) const { return world.robot(r).name; }
  Millis at_fraction(double f) const { return static_cast<Millis>(static_cast<double>(plan.stats.makespan) * f); }

  /// The robot's first move that has not started by `now`.
  std::optional<Action> next_move(RobotId r, Millis now) const {
    for (const auto& a : plan.actions)
      if (a.robot == r && a.type == ActionType::goto_place && a.start >= now) return a;
    return std::nullopt;
  }
  std::vector<RobotId> group_of(RobotId r) const {
    for (const auto& g : plan.groups)
      if (std::find(g.begin(), g.end(), r) != g.end()) return g;
    return {r};
  }
  ReplanOutcome replan(Millis now, std::vector<FailureReport> reports, ReplanOptions opt = {},
                       std::unique_ptr<Planner> planner = make_hierarchical_planner()) const {
    ReplanPolicy policy(std::move(planner), opt);
    ReplanInput in;
    in.world = &world;
    in.plan = &plan;
    in.missions = &missions;
    in.state = nominal_state(world, plan, now);
    in.reports = std::move(reports);
    InlineExecutor inline_ex;
    return policy.replan(in, inline_ex);
  }

  /// The oracle's world: every action that has started by `now` has had its effect (the new plan starts
  /// where running actions end), with the given blocks and broken robots. Written apart from replan.cpp.
  WorldSpec world_at(Millis now, const std::vector<std::pair<std::string, std::string>>& blocked = {}) const {
    WorldSpec s = world.spec();
    std::vector<Action> started;
    for (const auto& a : plan.actions)
      if (a.start <= now) started.push_back(a);
    std::stable_sort(started.begin(), started.end(),
                     [](const Action& a, const Action& b) { return a.start < b.start; });
    for (const auto& a : started) {
      auto& rs = s.robots[a.robot.v];
      if (a.type == ActionType::goto_place) rs.place = world.place(a.place).name;
      if (a.type == ActionType::pick_up) {
        s.objects[a.object.v].place.clear();
        s.objects[a.object.v].used_by = rs.name;
      }
      if (a.type == ActionType::drop_off) {
        s.objects[a.object.v].place = world.place(a.place).name;
        s.objects[a.object.v].used_by.clear();
      }
    }
    for (auto& c : s.connections)
      for (const auto& [x, y] : blocked)
        if ((c.from == x && c.to == y) || (c.from == y && c.to == x)) c.blocked = true;
    return s;
  }
};

FailureReport blocked_connection(const World& w, RobotId robot, const Action& move) {
  FailureReport r;
  r.kind = ReportKind::blocked_connection;
  r.robot = w.robot(robot).name;
  r.from = w.place(move.from).name;
  r.to = w.place(move.place).name;
  return r;
}

FailureReport breakdown(const World& w, RobotId robot) {
  FailureReport r;
  r.kind = ReportKind::breakdown;
  r.robot = w.robot(robot).name;
  return r;
}

std::vector<std::string> names(const World& w, const std::vector<RobotId>& rs) {
  std::vector<std::string> out;
  for (auto r : rs) out.push_back(w.robot(r).name);
  return out;
}

bool uses_connection(const Plan& p, PlaceId a, PlaceId b) {
  return std::any_of(p.actions.begin(), p.actions.end(), [&](const Action& x) {
    return x.type == ActionType::goto_place && ((x.from == a && x.place == b) || (x.from == b && x.place == a));
  });
}

/// A robot's actions that have not started by `now`, on the new timeline.
std::vector<Action> remaining_of(const Plan& p, RobotId r, Millis now) {
  std::vector<Action> out;
  for (auto a : p.actions)
    if (a.robot == r && a.start > now) {
      a.start -= now;
      out.push_back(a);
    }
  return out;
}

std::vector<Action> actions_of(const Plan& p, RobotId r) {
  std::vector<Action> out;
  for (const auto& a : p.actions)
    if (a.robot == r) out.push_back(a);
  return out;
}

bool same_steps(const std::vector<Action>& a, const std::vector<Action>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].type != b[i].type || a[i].from != b[i].from || a[i].place != b[i].place || a[i].object != b[i].object ||
        a[i].start != b[i].start || a[i].duration != b[i].duration)
      return false;
  return true;
}

bool failed(const Plan& p, const std::string& mission) {
  return std::any_of(p.failures.begin(), p.failures.end(),
                     [&](const MissionFailure& f) { return f.mission == mission; });
}

}  // namespace

TEST(Replan, TheInstanceIsPlannedInSeparateGroups) {
  Delivery d;
  ASSERT_EQ(d.plan.status, PlanStatus::complete);
  ASSERT_TRUE(validate(d.world, d.missions, d.plan).ok());
  EXPECT_GE(d.plan.groups.size(), 2u) << "the paper's coarse plan splits the three robots";
}

TEST(Replan, NominalStateCountsFinishedAndRunningActions) {
  Delivery d;
  auto s = nominal_state(d.world, d.plan, 0);
  ASSERT_EQ(s.robots.size(), 3u);
  for (const auto& p : s.robots) {
    EXPECT_EQ(p.completed, 0u);
    EXPECT_TRUE(p.in_progress) << p.robot << " starts moving at 0";
  }
  const auto first = actions_of(d.plan, d.robot(0)).front();
  s = nominal_state(d.world, d.plan, first.end());
  EXPECT_EQ(s.robots[0].completed, 1u);
  EXPECT_FALSE(s.robots[0].in_progress) << "the next move starts an epsilon later";
}

class BlockedEachRobot : public ::testing::TestWithParam<int> {};

TEST_P(BlockedEachRobot, OnlyItsGroupIsReplannedAndTheDetourValidates) {
  Delivery d;
  const RobotId r = d.robot(GetParam());
  const Millis now = d.at_fraction(0.3);
  auto move = d.next_move(r, now);
  ASSERT_TRUE(move) << d.name(r) << " has no move left at 30 %";
  auto out = d.replan(now, {blocked_connection(d.world, r, *move)});

  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.trouble, Trouble::blocked);
  EXPECT_EQ(out.scope, ReplanScope::group);
  EXPECT_FALSE(out.escalated) << out.reason;
  EXPECT_EQ(out.replanned_robots, names(d.world, d.group_of(r)));
  EXPECT_EQ(out.troubled_robots, std::vector<std::string>{d.name(r)});

  // every other group keeps its remaining plan exactly, on the new timeline
  const auto group = d.group_of(r);
  for (std::uint32_t k = 0; k < d.world.robot_count(); ++k) {
    if (std::find(group.begin(), group.end(), RobotId{k}) != group.end()) continue;
    EXPECT_TRUE(same_steps(actions_of(out.plan, RobotId{k}), remaining_of(d.plan, RobotId{k}, now)))
        << d.name(RobotId{k}) << "'s remaining actions changed";
  }
  // the oracle: the world at now with the connection blocked, built here
  const auto from = d.world.place(move->from).name, to = d.world.place(move->place).name;
  World at_now(d.world_at(now, {{from, to}}));
  auto v = validate(at_now, out.missions, out.plan);
  EXPECT_TRUE(v.ok()) << v.violation->rule << ": " << v.violation->message;
  auto exact = validate_with_running(at_now, out.missions, out.plan, out.running);
  EXPECT_TRUE(exact.ok()) << exact.violation->rule << ": " << exact.violation->message;
  EXPECT_TRUE(out.check.ok());
  EXPECT_FALSE(uses_connection(out.plan, move->from, move->place));
  EXPECT_EQ(out.plan.status, PlanStatus::complete) << "the paper world has a detour around one connection";
  // the blocked connection is in the returned world and its changes
  ASSERT_EQ(out.changes.size(), 1u);
  EXPECT_EQ(out.changes[0].kind, WorldChange::Kind::block_connection);
  EXPECT_EQ(out.world.robots, at_now.spec().robots);
  EXPECT_EQ(out.world.objects, at_now.spec().objects);
  EXPECT_EQ(out.world.connections, at_now.spec().connections);
  // the re-planned robots start no earlier than the epoch
  for (const auto& a : out.plan.actions) {
    if (std::find(group.begin(), group.end(), a.robot) != group.end()) {
      EXPECT_GE(a.start, out.epoch);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Robots, BlockedEachRobot, ::testing::Values(0, 1, 2));

TEST(Replan, ABlockedRobotInTheMiddleOfAMoveIsPlannedFromWhereTheMoveEnds) {
  Delivery d;
  const RobotId r = d.robot(0);
  const auto moves = actions_of(d.plan, r);
  ASSERT_GE(moves.size(), 4u);
  const Action running = moves[2];
  ASSERT_EQ(running.type, ActionType::goto_place);
  const Millis now = running.start + running.duration / 2;
  const Action next = moves[3];
  ASSERT_EQ(next.type, ActionType::goto_place);
  auto out = d.replan(now, {blocked_connection(d.world, r, next)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.epoch, running.end() - now);
  auto it = std::find_if(out.running.begin(), out.running.end(), [&](const Action& a) { return a.robot == r; });
  ASSERT_NE(it, out.running.end());
  EXPECT_EQ(it->start, running.start - now);
  EXPECT_EQ(it->place, running.place);
  EXPECT_EQ(out.world.robots[r.v].place, d.world.place(running.place).name);
  auto own = actions_of(out.plan, r);
  ASSERT_FALSE(own.empty());
  EXPECT_GE(own.front().start, out.epoch);
  EXPECT_EQ(own.front().from, running.place);
  World at_now(d.world_at(now, {{d.world.place(next.from).name, d.world.place(next.place).name}}));
  auto exact = validate_with_running(at_now, out.missions, out.plan, out.running);
  EXPECT_TRUE(exact.ok()) << exact.violation->rule << ": " << exact.violation->message;
  EXPECT_FALSE(uses_connection(out.plan, next.from, next.place));
}

TEST(Replan, TheRunningActionsAreCheckedToo) {
  Delivery d;
  const RobotId r = d.robot(0);
  const auto moves = actions_of(d.plan, r);
  const Millis now = moves[2].start + moves[2].duration / 2;
  auto out = d.replan(now, {blocked_connection(d.world, r, moves[3])});
  ASSERT_TRUE(out.check.ok());
  // pretend robot1's new plan starts before its running move has ended: the exact check must catch it
  Plan early = out.plan;
  for (auto& a : early.actions)
    if (a.robot == r) a.start -= out.epoch;
  auto v = validate_with_running(World(out.world), out.missions, early, out.running);
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.violation->rule, "overlap");
}

class BreakdownEachRobot : public ::testing::TestWithParam<int> {};

TEST_P(BreakdownEachRobot, TheFleetIsReplannedWithoutTheBrokenRobot) {
  Delivery d;
  const RobotId r = d.robot(GetParam());
  const Millis now = d.at_fraction(0.3);
  auto out = d.replan(now, {breakdown(d.world, r)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.trouble, Trouble::breakdown);
  EXPECT_EQ(out.scope, ReplanScope::fleet);
  std::vector<std::string> others;
  for (std::uint32_t k = 0; k < 3; ++k)
    if (k != r.v) others.push_back(d.name(RobotId{k}));
  EXPECT_EQ(out.replanned_robots, others);
  EXPECT_TRUE(actions_of(out.plan, r).empty());
  EXPECT_TRUE(std::none_of(out.running.begin(), out.running.end(), [&](const Action& a) { return a.robot == r; }));
  EXPECT_EQ(out.world.robots[r.v].status, RobotStatus::out_of_service);
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
  auto v = validate(World(out.world), out.missions, out.plan);
  EXPECT_TRUE(v.ok()) << v.violation->rule << ": " << v.violation->message;
  // every mission the remaining robots can do is planned: all of them, unless the broken robot holds its object
  for (std::size_t m = 0; m < out.missions.size(); ++m) {
    const auto& obj = out.world.objects[d.world.find_object(out.missions[m].object)->v];
    const bool left = std::any_of(out.changes.begin(), out.changes.end(), [&](const WorldChange& c) {
      return c.kind == WorldChange::Kind::object_left && c.object == obj.name;
    });
    if (!left) {
      EXPECT_FALSE(failed(out.plan, out.missions[m].id)) << out.missions[m].id;
      EXPECT_GE(out.plan.assignment[m], 0);
      EXPECT_NE(out.plan.assignment[m], static_cast<std::int32_t>(r.v));
    }
  }
  // the broken robot stays where it was: the oracle's world has it in the same place
  WorldSpec oracle = d.world_at(now);
  const auto& a = actions_of(d.plan, r);
  auto running = std::find_if(a.begin(), a.end(), [&](const Action& x) { return x.start <= now && now < x.end(); });
  if (running != a.end() && running->type == ActionType::goto_place) {
    EXPECT_EQ(out.world.robots[r.v].place, d.world.place(running->from).name) << "it stopped before arriving";
  } else {
    EXPECT_EQ(out.world.robots[r.v].place, oracle.robots[r.v].place);
  }
}

INSTANTIATE_TEST_SUITE_P(Robots, BreakdownEachRobot, ::testing::Values(0, 1, 2));

class CarriedObject : public ::testing::TestWithParam<int> {};

TEST_P(CarriedObject, IsLeftWhereTheRobotStoppedAndFetchedFromBesideIt) {
  Delivery d;
  const RobotId r = d.robot(GetParam());
  const auto acts = actions_of(d.plan, r);
  auto pick = std::find_if(acts.begin(), acts.end(), [](const Action& a) { return a.type == ActionType::pick_up; });
  ASSERT_NE(pick, acts.end());
  auto drop = std::find_if(pick, acts.end(), [](const Action& a) { return a.type == ActionType::drop_off; });
  ASSERT_NE(drop, acts.end());
  // after the pick-up, when the robot stands between two moves with the object
  Millis now = -1;
  for (auto it = pick + 1; it != drop; ++it)
    if (it->type == ActionType::goto_place && it + 1 != drop) {
      now = it->end();
      break;
    }
  if (now < 0) now = pick->end();
  const std::string object = d.world.object(pick->object).name;

  auto out = d.replan(now, {breakdown(d.world, r)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  const auto& stopped = out.world.robots[r.v].place;
  const auto& obj = out.world.objects[pick->object.v];
  EXPECT_EQ(obj.place, stopped);
  EXPECT_TRUE(obj.used_by.empty());
  EXPECT_FALSE(obj.used_from.empty()) << "fetched from the places next to the broken robot";
  EXPECT_TRUE(std::any_of(out.changes.begin(), out.changes.end(), [&](const WorldChange& c) {
    return c.kind == WorldChange::Kind::object_left && c.object == object && c.place == stopped && c.robot == d.name(r);
  }));
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
  // its mission is re-assigned to a robot that fetches it there, or fails saying why
  auto m =
      std::find_if(out.missions.begin(), out.missions.end(), [&](const MissionSpec& x) { return x.object == object; });
  ASSERT_NE(m, out.missions.end());
  const auto mi = static_cast<std::size_t>(m - out.missions.begin());
  if (failed(out.plan, m->id)) {
    auto f = std::find_if(out.plan.failures.begin(), out.plan.failures.end(),
                          [&](const MissionFailure& x) { return x.mission == m->id; });
    EXPECT_NE(f->reason.find("left by robot " + d.name(r)), std::string::npos) << f->reason;
  } else {
    ASSERT_GE(out.plan.assignment[mi], 0);
    EXPECT_NE(out.plan.assignment[mi], static_cast<std::int32_t>(r.v));
    auto fetch = std::find_if(out.plan.actions.begin(), out.plan.actions.end(), [&](const Action& a) {
      return a.type == ActionType::pick_up && a.object == pick->object;
    });
    ASSERT_NE(fetch, out.plan.actions.end());
    EXPECT_NE(std::find(obj.used_from.begin(), obj.used_from.end(), d.world.place(fetch->place).name),
              obj.used_from.end());
  }

  // without fetching from beside the robot the object is out of reach: the mission fails with the reason
  ReplanOptions strict;
  strict.fetch_from_neighbours = false;
  auto out2 = d.replan(now, {breakdown(d.world, r)}, strict);
  ASSERT_EQ(out2.status, ReplanStatus::replanned) << out2.reason;
  ASSERT_TRUE(failed(out2.plan, m->id));
  EXPECT_TRUE(out2.check.ok());
}

INSTANTIATE_TEST_SUITE_P(Robots, CarriedObject, ::testing::Values(0, 1, 2));

TEST(Replan, TwoReportsAtOnceGiveOneReplan) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  auto m0 = d.next_move(d.robot(0), now);
  auto m1 = d.next_move(d.robot(1), now);
  ASSERT_TRUE(m0 && m1);
  auto out =
      d.replan(now, {blocked_connection(d.world, d.robot(0), *m0), blocked_connection(d.world, d.robot(1), *m1)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.scope, ReplanScope::group);
  std::set<std::string> want;
  for (int i : {0, 1})
    for (auto r : d.group_of(d.robot(i))) want.insert(d.name(r));
  EXPECT_EQ(std::set<std::string>(out.replanned_robots.begin(), out.replanned_robots.end()), want);
  EXPECT_EQ(out.changes.size(), 2u);
  EXPECT_FALSE(uses_connection(out.plan, m0->from, m0->place));
  EXPECT_FALSE(uses_connection(out.plan, m1->from, m1->place));
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;

  // a breakdown among the reports makes it a fleet re-plan
  auto mixed = d.replan(now, {blocked_connection(d.world, d.robot(0), *m0), breakdown(d.world, d.robot(2))});
  ASSERT_EQ(mixed.status, ReplanStatus::replanned) << mixed.reason;
  EXPECT_EQ(mixed.trouble, Trouble::breakdown);
  EXPECT_EQ(mixed.scope, ReplanScope::fleet);
  EXPECT_EQ(mixed.replanned_robots, (std::vector<std::string>{"robot1", "robot2"}));
  EXPECT_FALSE(uses_connection(mixed.plan, m0->from, m0->place));
  EXPECT_TRUE(mixed.check.ok());
}

TEST(Replan, ALostRobotIsABreakdown) {
  Delivery d;
  FailureReport lost;
  lost.kind = ReportKind::lost;
  lost.robot = "robot2";
  auto out = d.replan(d.at_fraction(0.3), {lost});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.trouble, Trouble::breakdown);
  EXPECT_EQ(out.scope, ReplanScope::fleet);
  EXPECT_EQ(out.world.robots[1].status, RobotStatus::lost);
  EXPECT_TRUE(actions_of(out.plan, d.robot(1)).empty());
  EXPECT_EQ(out.replanned_robots, (std::vector<std::string>{"robot1", "robot3"}));
  EXPECT_TRUE(out.check.ok());
}

// Lost in the middle of a move, a robot may be in either place: the one it was entering is blocked too, and
// the new plan sends nobody there (fleetsim's follower saw robot3 driven into a lost robot2's destination).
TEST(Replan, ALostRobotMidMoveBlocksThePlaceItWasEntering) {
  Delivery d;
  std::optional<Action> move;
  for (const auto& a : d.plan.actions)
    if (a.robot == d.robot(1) && a.type == ActionType::goto_place && a.start > d.at_fraction(0.2)) {
      move = a;
      break;
    }
  ASSERT_TRUE(move);
  const Millis now = (move->start + move->end()) / 2;  // robot2 is between the two places
  FailureReport lost;
  lost.kind = ReportKind::lost;
  lost.robot = "robot2";
  auto out = d.replan(now, {lost});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  const auto dest = d.world.place(move->place).name;
  const auto block = std::find_if(out.changes.begin(), out.changes.end(),
                                  [](const WorldChange& c) { return c.kind == WorldChange::Kind::block_place; });
  ASSERT_NE(block, out.changes.end()) << "the place it was entering is blocked";
  EXPECT_EQ(block->place, dest);
  EXPECT_EQ(block->robot, "robot2");
  EXPECT_EQ(block->expires_in, std::nullopt) << "until an operator unblocks it";
  EXPECT_TRUE(std::none_of(out.plan.actions.begin(), out.plan.actions.end(),
                           [&](const Action& a) { return a.type == ActionType::goto_place && a.place == move->place; }))
      << "nobody is sent into " << dest;
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;

  // lost while it stood still (between two actions): nothing more is blocked
  Millis still = -1;
  for (const auto& a : d.plan.actions)
    if (a.robot == d.robot(1) && a.type != ActionType::goto_place && a.start > d.at_fraction(0.1)) {
      still = (a.start + a.end()) / 2;
      break;
    }
  ASSERT_GE(still, 0);
  auto out2 = d.replan(still, {lost});
  ASSERT_EQ(out2.status, ReplanStatus::replanned) << out2.reason;
  EXPECT_TRUE(std::none_of(out2.changes.begin(), out2.changes.end(),
                           [](const WorldChange& c) { return c.kind == WorldChange::Kind::block_place; }));
}

TEST(Replan, ABlockedPlaceIsAvoided) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  auto move = d.next_move(d.robot(0), now);
  ASSERT_TRUE(move);
  FailureReport rep;
  rep.kind = ReportKind::blocked_place;
  rep.robot = "robot1";
  rep.place = d.world.place(move->place).name;
  rep.expires_in = 60'000;
  auto out = d.replan(now, {rep});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  ASSERT_EQ(out.changes.size(), 1u);
  EXPECT_EQ(out.changes[0].kind, WorldChange::Kind::block_place);
  EXPECT_EQ(out.changes[0].expires_in, 60'000);
  EXPECT_TRUE(std::none_of(out.plan.actions.begin(), out.plan.actions.end(), [&](const Action& a) {
    return a.type == ActionType::goto_place && a.place == move->place;
  }));
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
}

TEST(Replan, EverythingWithTheFlatBaseline) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  auto move = d.next_move(d.robot(0), now);
  ReplanOptions opt;
  opt.always_fleet = true;
  auto out = d.replan(now, {blocked_connection(d.world, d.robot(0), *move)}, opt, make_flat_planner());
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.scope, ReplanScope::fleet);
  EXPECT_EQ(out.replanned_robots, (std::vector<std::string>{"robot1", "robot2", "robot3"}));
  EXPECT_EQ(out.times.coarse_ms >= 0, true);
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
  EXPECT_EQ(out.plan.status, PlanStatus::complete);
}

TEST(Replan, TheSameInputGivesTheSamePlan) {
  Delivery d;
  const Millis now = d.at_fraction(0.5);
  auto a = d.replan(now, {breakdown(d.world, d.robot(0))});
  auto b = d.replan(now, {breakdown(d.world, d.robot(0))});
  EXPECT_EQ(a.plan.actions, b.plan.actions);
  EXPECT_EQ(a.world, b.world);
}

TEST(Replan, CompletedMissionsAreNotReplanned) {
  Delivery d;
  // late enough that some delivery is done
  const Millis now = d.at_fraction(0.7);
  auto out = d.replan(now, {breakdown(d.world, d.robot(0))});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  ASSERT_FALSE(out.completed_missions.empty());
  for (const auto& id : out.completed_missions)
    EXPECT_TRUE(
        std::none_of(out.missions.begin(), out.missions.end(), [&](const MissionSpec& m) { return m.id == id; }));
  EXPECT_EQ(out.missions.size() + out.completed_missions.size(), d.missions.size());
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
}

TEST(Replan, BadReportsAndStatesAreRejected) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  FailureReport ghost;
  ghost.kind = ReportKind::breakdown;
  ghost.robot = "robot9";
  EXPECT_EQ(d.replan(now, {ghost}).status, ReplanStatus::rejected);
  FailureReport nowhere;
  nowhere.kind = ReportKind::blocked_connection;
  nowhere.robot = "robot1";
  nowhere.from = "corridor101";
  nowhere.to = "corridor3603";
  auto out = d.replan(now, {nowhere});
  EXPECT_EQ(out.status, ReplanStatus::rejected);
  EXPECT_NE(out.reason.find("no connection"), std::string::npos) << out.reason;
  EXPECT_EQ(d.replan(now, {}).status, ReplanStatus::rejected);

  ReplanPolicy policy(make_hierarchical_planner());
  ReplanInput in;
  in.world = &d.world;
  in.plan = &d.plan;
  in.missions = &d.missions;
  in.state = nominal_state(d.world, d.plan, now);
  in.state.robots[0].completed = d.plan.actions.size() + 1;
  in.reports = {breakdown(d.world, d.robot(1))};
  InlineExecutor ex;
  EXPECT_EQ(policy.replan(in, ex).status, ReplanStatus::rejected);
  in.state = nominal_state(d.world, d.plan, now);
  in.state.robots[0].place = "corridor101";
  EXPECT_EQ(policy.replan(in, ex).status, ReplanStatus::rejected);
  in.missions = nullptr;
  EXPECT_THROW((void)policy.replan(in, ex), std::invalid_argument);
}

TEST(Replan, AnOperatorRequestReplansTheFleet) {
  Delivery d;
  FailureReport req;
  req.kind = ReportKind::operator_request;
  auto out = d.replan(d.at_fraction(0.3), {req});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.trouble, Trouble::requested);
  EXPECT_EQ(out.scope, ReplanScope::fleet);
  EXPECT_EQ(out.replanned_robots.size(), 3u);
  EXPECT_TRUE(out.check.ok());
  auto e = to_event(out);
  EXPECT_EQ(e.trouble, "requested");
  EXPECT_EQ(e.scope, "fleet");
  EXPECT_TRUE(e.valid);
}

TEST(Replan, TheEventNamesWhatHappened) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  auto out = d.replan(now, {breakdown(d.world, d.robot(2))});
  auto e = to_event(out);
  EXPECT_EQ(e.status, "replanned");
  EXPECT_EQ(e.trouble, "breakdown");
  EXPECT_EQ(e.scope, "fleet");
  EXPECT_EQ(e.troubled_robots, std::vector<std::string>{"robot3"});
  ASSERT_FALSE(e.changes.empty());
  EXPECT_EQ(e.changes[0].kind, "robot_out_of_service");
  EXPECT_EQ(e.makespan, out.plan.stats.makespan);
  EXPECT_EQ(report_kind_from_string("lost"), ReportKind::lost);
  EXPECT_FALSE(report_kind_from_string("bogus"));
}

TEST(Replan, AKeptRobotWhoseRouteUsesTheBlockedConnectionIsReplannedToo) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  // a connection robot2 still has to pass, reported by robot1
  auto later = d.next_move(d.robot(1), now + 10'000);
  ASSERT_TRUE(later);
  ASSERT_NE(d.group_of(d.robot(0)), d.group_of(d.robot(1)));
  auto out = d.replan(now, {blocked_connection(d.world, d.robot(0), *later)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.scope, ReplanScope::group);
  std::set<std::string> want;
  for (int i : {0, 1})
    for (auto r : d.group_of(d.robot(i))) want.insert(d.name(r));
  EXPECT_EQ(std::set<std::string>(out.replanned_robots.begin(), out.replanned_robots.end()), want);
  EXPECT_FALSE(uses_connection(out.plan, later->from, later->place));
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
}

// An operator's block has no reporter: the robots re-planned are the groups of those whose remaining route
// uses it, and a block that nobody's route uses re-plans nobody.
TEST(Replan, AnOperatorsBlockReplansOnlyTheGroupsWhoseRoutesUseIt) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  auto later = d.next_move(d.robot(1), now + 10'000);
  ASSERT_TRUE(later);
  FailureReport op;
  op.kind = ReportKind::blocked_connection;
  op.from = d.world.place(later->from).name;
  op.to = d.world.place(later->place).name;
  auto out = d.replan(now, {op});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_EQ(out.scope, ReplanScope::group);
  EXPECT_TRUE(out.troubled_robots.empty());
  // the oracle: every robot with a move over it still to start, and its group
  std::set<std::string> want;
  for (const auto& a : d.plan.actions)
    if (a.type == ActionType::goto_place && a.start > now &&
        ((a.from == later->from && a.place == later->place) || (a.from == later->place && a.place == later->from)))
      for (auto r : d.group_of(a.robot)) want.insert(d.name(r));
  EXPECT_EQ(std::set<std::string>(out.replanned_robots.begin(), out.replanned_robots.end()), want);
  EXPECT_LT(want.size(), d.world.robot_count()) << "the case must leave a group out, or the test shows nothing";
  EXPECT_FALSE(uses_connection(out.plan, later->from, later->place));
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;

  // a connection no remaining move uses
  std::optional<ConnectionSpec> unused;
  for (const auto& c : d.world.connections()) {
    bool used = false;
    for (const auto& a : d.plan.actions)
      if (a.type == ActionType::goto_place && a.start + a.duration > now &&
          ((d.world.place(a.from).name == c.from && d.world.place(a.place).name == c.to) ||
           (d.world.place(a.from).name == c.to && d.world.place(a.place).name == c.from)))
        used = true;
    if (!used) {
      unused = c;
      break;
    }
  }
  ASSERT_TRUE(unused);
  op.from = unused->from;
  op.to = unused->to;
  out = d.replan(now, {op});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_TRUE(out.replanned_robots.empty());
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
  FailureReport ghost = op;
  ghost.from = "nowhere";
  EXPECT_EQ(d.replan(now, {ghost}).status, ReplanStatus::rejected);
}

TEST(Replan, AGroupThatCannotDoItsMissionIsWidenedToTheFleet) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  // block the drink's target: no robot can deliver it, whatever the scope
  FailureReport rep;
  rep.kind = ReportKind::blocked_place;
  rep.robot = "robot1";
  rep.place = "corridor2403";
  auto out = d.replan(now, {rep});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_TRUE(out.escalated);
  EXPECT_EQ(out.scope, ReplanScope::fleet);
  EXPECT_NE(out.reason.find("widened"), std::string::npos) << out.reason;
  EXPECT_TRUE(failed(out.plan, "deliver-drink"));
  EXPECT_EQ(out.plan.status, PlanStatus::partial);
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;

  ReplanOptions stay;
  stay.escalate = false;
  auto group = d.replan(now, {rep}, stay);
  ASSERT_EQ(group.status, ReplanStatus::replanned) << group.reason;
  EXPECT_FALSE(group.escalated);
  EXPECT_EQ(group.scope, ReplanScope::group);
  EXPECT_TRUE(failed(group.plan, "deliver-drink"));
  EXPECT_TRUE(group.check.ok());
}

TEST(Replan, AKeptRobotRunningLateDelaysTheKeptPlansAlike) {
  Delivery d;
  const Millis now = d.at_fraction(0.3);
  auto move = d.next_move(d.robot(0), now);
  ASSERT_TRUE(move);
  ReplanPolicy policy(make_hierarchical_planner());
  ReplanInput in;
  in.world = &d.world;
  in.plan = &d.plan;
  in.missions = &d.missions;
  in.state = nominal_state(d.world, d.plan, now);
  // a running robot of another group is late by half a second
  const auto group = d.group_of(d.robot(0));
  RobotId kept;
  for (std::uint32_t k = 0; k < d.world.robot_count(); ++k)
    if (std::find(group.begin(), group.end(), RobotId{k}) == group.end() && in.state.robots[k].in_progress) {
      kept = RobotId{k};
      break;
    }
  ASSERT_TRUE(kept.valid()) << "no robot of another group is running at 30 %";
  auto& p = in.state.robots[kept.v];
  const auto own = actions_of(d.plan, kept);
  p.started = own[p.completed].start + 500;
  in.reports = {blocked_connection(d.world, d.robot(0), *move)};
  InlineExecutor ex;
  auto out = policy.replan(in, ex);
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  auto shifted = remaining_of(d.plan, kept, now);
  for (auto& a : shifted) a.start += 500;
  EXPECT_TRUE(same_steps(actions_of(out.plan, kept), shifted));
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
}

TEST(Replan, AMoveThroughTheConnectionItsRobotReportsBlockedNeverHappened) {
  Delivery d;
  const RobotId r = d.robot(0);
  const auto own = actions_of(d.plan, r);
  const Action move = own[3];
  ASSERT_EQ(move.type, ActionType::goto_place);
  const Millis now = move.start + move.duration / 2;  // the state says the move runs; the robot says it cannot
  auto out = d.replan(now, {blocked_connection(d.world, r, move)});
  ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
  EXPECT_TRUE(std::none_of(out.running.begin(), out.running.end(), [&](const Action& a) { return a.robot == r; }));
  EXPECT_EQ(out.world.robots[r.v].place, d.world.place(move.from).name);
  EXPECT_FALSE(uses_connection(out.plan, move.from, move.place));
  EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
}

TEST(Replan, EveryTroubleAtEveryTwentiethOfTheMissionValidates) {
  Delivery d;
  int replans = 0;
  for (int step = 0; step <= 20; ++step) {
    const Millis now = d.at_fraction(step / 20.0);
    for (int i = 0; i < 3; ++i) {
      const RobotId r = d.robot(i);
      std::vector<std::vector<FailureReport>> cases{{breakdown(d.world, r)}};
      if (auto m = d.next_move(r, now)) cases.push_back({blocked_connection(d.world, r, *m)});
      for (const auto& reports : cases) {
        auto out = d.replan(now, reports);
        SCOPED_TRACE(std::string(to_string(reports[0].kind)) + " of " + d.name(r) + " at " + std::to_string(now));
        ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
        EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
        auto v = validate(World(out.world), out.missions, out.plan);
        EXPECT_TRUE(v.ok()) << v.violation->rule << ": " << v.violation->message;
        // a mission fails only when its object was left by the broken robot, or the robot stands in its way
        for (const auto& f : out.plan.failures)
          EXPECT_TRUE(f.reason.find("left by robot") != std::string::npos ||
                      f.reason.find("a robot that cannot move (" + d.name(r) + ")") != std::string::npos)
              << f.mission << ": " << f.reason;
        for (std::size_t m = 0; m < out.missions.size(); ++m)
          EXPECT_EQ(out.plan.assignment[m] < 0, failed(out.plan, out.missions[m].id)) << out.missions[m].id;
        ++replans;
      }
    }
  }
  EXPECT_GT(replans, 100);
}

TEST(Replan, EveryPaperCaseSurvivesEveryTroubleOfEveryRobot) {
  std::ifstream f(FLEETD_SOURCE_DIR "/config/paper/table4_cases.json");
  ASSERT_TRUE(f) << "config/paper/table4_cases.json is missing";
  auto j = nlohmann::json::parse(f);
  InlineExecutor ex;
  int replans = 0;
  for (const auto& c : j.at("cases")) {
    PaperCase pc{c.at("case"), c.at("instance"), c.at("robots").get<std::vector<int>>(),
                 c.at("objects").get<std::vector<int>>(), c.at("targets").get<std::vector<int>>()};
    World w(paper_case_world(pc));
    auto ms = paper_case_missions(pc);
    PlanRequest req;
    req.world = &w;
    req.missions = ms;
    auto plan = make_hierarchical_planner()->solve(req, ex);
    ASSERT_EQ(plan.status, PlanStatus::complete);
    for (double at : {0.25, 0.5, 0.75}) {
      const Millis now = static_cast<Millis>(static_cast<double>(plan.stats.makespan) * at);
      for (std::uint32_t r = 0; r < w.robot_count(); ++r) {
        std::vector<FailureReport> reports{breakdown(w, RobotId{r})};
        for (const auto& a : plan.actions)
          if (a.robot.v == r && a.type == ActionType::goto_place && a.start >= now) {
            reports.push_back(blocked_connection(w, RobotId{r}, a));
            break;
          }
        for (const auto& rep : reports) {
          ReplanPolicy policy(make_hierarchical_planner());
          ReplanInput in{&w, &plan, &ms, nominal_state(w, plan, now), {rep}};
          auto out = policy.replan(in, ex);
          SCOPED_TRACE("case " + std::to_string(pc.case_no) + "." + std::to_string(pc.instance) + ", " +
                       std::string(to_string(rep.kind)) + " of " + rep.robot + " at " + std::to_string(now));
          ASSERT_EQ(out.status, ReplanStatus::replanned) << out.reason;
          EXPECT_TRUE(out.check.ok()) << out.check.violation->rule << ": " << out.check.violation->message;
          for (const auto& fl : out.plan.failures) {
            const bool explained = rep.kind == ReportKind::breakdown
                                       ? fl.reason.find("left by robot " + rep.robot) != std::string::npos ||
                                             fl.reason.find("cannot move") != std::string::npos
                                       : fl.reason.find("no available robot can reach") != std::string::npos;
            EXPECT_TRUE(explained) << fl.mission << ": " << fl.reason;
          }
          ++replans;
        }
      }
    }
  }
  EXPECT_GT(replans, 300);
}
