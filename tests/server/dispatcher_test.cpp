// The action dependency graph and the dispatcher, without sockets: hand-made plans for each edge kind, and
// the real planner's intersection plan executed with random robot delays against an occupancy oracle.
#include <fleetd/core/generators.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/server/dispatcher.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

namespace fleetd::server {
namespace {

using core::Action;
using core::ActionType;
using core::ObjectId;
using core::PlaceId;
using core::RobotId;

Action move(std::uint32_t robot, std::uint32_t from, std::uint32_t to, core::Millis start) {
  Action a;
  a.robot = RobotId{robot};
  a.type = ActionType::goto_place;
  a.from = PlaceId{from};
  a.place = PlaceId{to};
  a.start = start;
  a.duration = 10;
  return a;
}

Action use(std::uint32_t robot, ActionType t, std::uint32_t place, std::uint32_t object, core::Millis start) {
  Action a;
  a.robot = RobotId{robot};
  a.type = t;
  a.place = PlaceId{place};
  a.object = ObjectId{object};
  a.start = start;
  a.duration = 10;
  return a;
}

bool has(const std::vector<std::size_t>& v, std::size_t x) { return std::find(v.begin(), v.end(), x) != v.end(); }

TEST(DependencyGraph, OwnPreviousActionMovesOutOfTheTargetAndObjectUsers) {
  std::vector<Action> acts = {
      move(0, 1, 2, 0),                      // 0: robot0 leaves 1 for 2
      move(1, 3, 1, 20),                     // 1: robot1 enters 1 once robot0 has left it
      move(0, 2, 4, 20),                     // 2: robot0's next move
      use(0, ActionType::charge, 4, 0, 40),  // 3: robot0 charges at charger 0
      use(1, ActionType::charge, 1, 0, 60),  // 4: robot1 uses the same charger afterwards
      move(1, 1, 5, 80),                     // 5: robot1 moves on
  };
  auto g = build_dependency_graph(acts);
  EXPECT_TRUE(g.deps[0].empty());
  EXPECT_EQ(g.deps[1], (std::vector<std::size_t>{0}));  // the move out of place 1
  EXPECT_EQ(g.deps[2], (std::vector<std::size_t>{0}));  // own previous
  EXPECT_EQ(g.deps[3], (std::vector<std::size_t>{2}));
  EXPECT_TRUE(has(g.deps[4], 1) && has(g.deps[4], 3));  // own previous and the charger's previous user
  EXPECT_EQ(g.deps[5], (std::vector<std::size_t>{4}));
  EXPECT_TRUE(has(g.dependents[0], 1) && has(g.dependents[0], 2));
  // every edge points back in time: the graph is acyclic
  for (std::size_t i = 0; i < acts.size(); ++i)
    for (auto d : g.deps[i]) EXPECT_LE(acts[d].start, acts[i].start);
}

TEST(Dispatcher, ReleasesOnlyWhenDependenciesCompleteAndRobotIsReady) {
  Dispatcher d;
  d.load({move(0, 1, 2, 0), move(1, 3, 1, 20), move(0, 2, 4, 20)}, {}, 2);
  EXPECT_TRUE(d.release().empty()) << "no robot is ready";
  d.set_ready(RobotId{1}, true);
  EXPECT_TRUE(d.release().empty()) << "robot1 must wait for robot0 to leave place 1";
  d.set_ready(RobotId{0}, true);
  EXPECT_EQ(d.release(), (std::vector<std::size_t>{0}));
  EXPECT_TRUE(d.release().empty()) << "released once";
  EXPECT_EQ(d.started(RobotId{0}, 0), Dispatcher::Refusal::none);
  EXPECT_TRUE(d.release().empty()) << "started is not completed";
  EXPECT_EQ(d.completed(RobotId{0}, 0), Dispatcher::Refusal::none);
  auto next = d.release();
  EXPECT_EQ(next, (std::vector<std::size_t>{1, 2}));
  EXPECT_FALSE(d.finished());
  EXPECT_EQ(d.started(RobotId{1}, 1), Dispatcher::Refusal::none);
  EXPECT_EQ(d.completed(RobotId{1}, 1), Dispatcher::Refusal::none);
  EXPECT_EQ(d.started(RobotId{0}, 2), Dispatcher::Refusal::none);
  EXPECT_EQ(d.completed(RobotId{0}, 2), Dispatcher::Refusal::none);
  EXPECT_TRUE(d.finished());
}

TEST(Dispatcher, ReleasesAtMostTheLimitAndKeepsTheRestForTheNextCall) {
  Dispatcher d;
  std::vector<Action> plan;
  for (std::uint32_t r = 0; r < 5; ++r) plan.push_back(move(r, 10 + r, 20 + r, 0));  // five robots, apart
  d.load(plan, {}, 5);
  d.set_ready(RobotId{2}, true);
  d.set_ready(RobotId{3}, true);
  d.set_ready(RobotId{4}, true);
  EXPECT_TRUE(d.releasable());
  EXPECT_EQ(d.release(2), (std::vector<std::size_t>{2, 3}));
  EXPECT_TRUE(d.releasable()) << "robot4's action is still to go";
  EXPECT_EQ(d.release(2), (std::vector<std::size_t>{4}));
  EXPECT_FALSE(d.releasable()) << "robots 0 and 1 are not ready";
  d.set_ready(RobotId{0}, true);
  d.set_halted(true);
  EXPECT_FALSE(d.releasable()) << "halted";
  d.set_halted(false);
  EXPECT_EQ(d.release(), (std::vector<std::size_t>{0}));
}

TEST(Dispatcher, RefusesForeignOutOfOrderAndUnknownReports) {
  Dispatcher d;
  d.load({move(0, 1, 2, 0), move(0, 2, 4, 20)}, {}, 2);
  d.set_ready(RobotId{0}, true);
  ASSERT_EQ(d.release().size(), 1u);
  EXPECT_EQ(d.completed(RobotId{1}, 0), Dispatcher::Refusal::not_yours);
  EXPECT_EQ(d.completed(RobotId{0}, 1), Dispatcher::Refusal::out_of_order) << "never released";
  EXPECT_EQ(d.completed(RobotId{0}, 7), Dispatcher::Refusal::unknown_action);
  EXPECT_EQ(d.completed(RobotId{0}, 0), Dispatcher::Refusal::out_of_order) << "completed before started";
  EXPECT_EQ(d.state(0), ActionState::released);
  EXPECT_EQ(d.started(RobotId{0}, 0), Dispatcher::Refusal::none);
  EXPECT_EQ(d.completed(RobotId{0}, 0), Dispatcher::Refusal::none);
  EXPECT_EQ(d.completed(RobotId{0}, 0), Dispatcher::Refusal::out_of_order) << "twice";
  EXPECT_EQ(d.state(0), ActionState::completed);
}

TEST(Dispatcher, HaltAndCancelAndResumeFromStoredStates) {
  Dispatcher d;
  d.load({move(0, 1, 2, 0), move(0, 2, 4, 20), move(1, 5, 6, 0)}, {}, 2);
  d.set_ready(RobotId{0}, true);
  d.set_ready(RobotId{1}, true);
  d.set_halted(true);
  EXPECT_TRUE(d.release().empty());
  d.set_halted(false);
  EXPECT_EQ(d.release().size(), 2u);
  ASSERT_EQ(d.started(RobotId{0}, 0), Dispatcher::Refusal::none);
  auto told = d.cancel_unstarted();
  EXPECT_EQ(told, (std::vector<std::size_t>{2})) << "released but not started: the robot is told";
  EXPECT_EQ(d.state(1), ActionState::cancelled);
  EXPECT_FALSE(d.finished()) << "the started action runs to its end";
  EXPECT_EQ(d.completed(RobotId{0}, 0), Dispatcher::Refusal::none);
  EXPECT_TRUE(d.finished());

  // a restart: action 0 completed, action 1 released before the crash
  Dispatcher r;
  r.load({move(0, 1, 2, 0), move(0, 2, 4, 20)}, {ActionState::completed, ActionState::released}, 1);
  r.set_ready(RobotId{0}, true);
  EXPECT_TRUE(r.release().empty()) << "already released: given back in the welcome, not again";
  EXPECT_EQ(r.in_flight(RobotId{0}), (std::vector<std::size_t>{1}));
  EXPECT_EQ(r.started(RobotId{0}, 1), Dispatcher::Refusal::none);
  EXPECT_EQ(r.completed(RobotId{0}, 1), Dispatcher::Refusal::none);
  EXPECT_TRUE(r.finished());
}

// The planner's plan for the paper's intersection, executed by robots with random delays: every release must
// find its target place free (no other robot there or moving there), whatever the timing.
TEST(Dispatcher, IntersectionPlanStaysSafeUnderRandomDelays) {
  core::World world(core::intersection_world());
  core::MissionSpec a, b;
  a.id = "a";
  a.type = core::MissionType::go_to;
  a.robot = "robot1";
  a.place = "corridor401";
  b.id = "b";
  b.type = core::MissionType::go_to;
  b.robot = "robot2";
  b.place = "corridor504";
  core::PlanRequest req;
  req.world = &world;
  req.missions = {a, b};
  core::InlineExecutor exec;
  auto plan = core::make_planner("hierarchical")->solve(req, exec);
  ASSERT_TRUE(plan.failures.empty());
  ASSERT_GT(plan.actions.size(), 4u);

  for (std::uint64_t seed = 1; seed <= 50; ++seed) {
    std::mt19937_64 rng(seed);
    Dispatcher d;
    d.load(plan.actions, {}, world.robot_count());
    std::vector<PlaceId> at(world.robot_count());
    std::vector<std::optional<PlaceId>> going(world.robot_count());
    for (std::uint32_t r = 0; r < world.robot_count(); ++r) {
      at[r] = world.robot_place(RobotId{r});
      d.set_ready(RobotId{r}, true);
    }
    std::vector<std::size_t> running;
    for (int step = 0; step < 10'000 && !d.finished(); ++step) {
      for (auto i : d.release()) {
        const auto& act = d.actions()[i];
        if (core::is_move(act.type))
          for (std::uint32_t o = 0; o < world.robot_count(); ++o) {
            if (o == act.robot.v) continue;
            ASSERT_NE(at[o], act.place) << "seed " << seed << ": released into a place robot" << o + 1 << " occupies";
            ASSERT_FALSE(going[o] && *going[o] == act.place) << "seed " << seed << ": two robots moving into one place";
          }
        if (core::is_move(act.type)) going[act.robot.v] = act.place;
        running.push_back(i);
      }
      ASSERT_FALSE(running.empty()) << "seed " << seed << ": deadlock";
      // a random running action finishes
      auto k = std::uniform_int_distribution<std::size_t>(0, running.size() - 1)(rng);
      auto i = running[k];
      running.erase(running.begin() + static_cast<std::ptrdiff_t>(k));
      const auto& act = d.actions()[i];
      ASSERT_EQ(d.started(act.robot, i), Dispatcher::Refusal::none);
      ASSERT_EQ(d.completed(act.robot, i), Dispatcher::Refusal::none);
      if (core::is_move(act.type)) at[act.robot.v] = act.place;
      going[act.robot.v].reset();
    }
    ASSERT_TRUE(d.finished()) << "seed " << seed;
    EXPECT_EQ(world.place(at[0]).name, "corridor401");
    EXPECT_EQ(world.place(at[1]).name, "corridor504");
  }
}

}  // namespace
}  // namespace fleetd::server
