// Plans: saved whole with their actions, the previous current plan superseded, history, action states,
// and the conversion between core::Plan (indices) and PlanRecord (names).
#include <fleetd/storage/sqlite_store.hpp>

#include "storage/test_support.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

namespace fleetd::storage {
namespace {

ActionRecord action(std::string robot, core::ActionType type, std::string from, std::string place, core::Millis start,
                    core::Millis duration, std::string mission = "", std::string object = "") {
  ActionRecord a;
  a.robot = std::move(robot);
  a.type = type;
  a.from_place = std::move(from);
  a.place = std::move(place);
  a.object = std::move(object);
  a.start_ms = start;
  a.duration_ms = duration;
  a.mission = std::move(mission);
  return a;
}

PlanRecord sample_plan(core::Millis offset = 0) {
  using core::ActionType;
  PlanRecord p;
  p.created_at_ms = 1'700'000'000'000 + offset;
  p.status = core::PlanStatus::partial;
  p.actions = {
      action("robot1", ActionType::goto_place, "corridor101", "corridor102", offset, 3340),
      action("robot1", ActionType::pick_up, "", "corridor102", offset + 3340, 12345, "d1", "box1"),
      action("robot1", ActionType::complete, "", "corridor102", offset + 15685, 1, "d1"),
  };
  for (std::size_t i = 0; i < p.actions.size(); ++i) p.actions[i].seq = static_cast<std::int64_t>(i);
  p.coarse = {action("robot1", ActionType::take, "", "corridor1", offset, 0, "d1", "box1")};
  p.groups = {{"robot1"}, {"robot2", "robot3"}};
  p.missions = {"d1", "d2"};
  p.assignment = {"robot1", ""};
  p.failures = {{"d2", "robot2 found no conflict-free route", "", core::FailureCause::no_route}};
  p.stats.places_coarse = 2;
  p.stats.places_fine = 7;
  p.stats.makespan = 15686;
  p.stats.total_duration = 15686;
  p.stats.assignment_solo = 15000;
  p.stats.true_lower_bound = 14000;
  p.stats.true_lower_bound_exact = true;
  p.stats.fleet_bound = 12500;
  p.stats.times = {0.1, 0.2, 1.0 / 3.0, 4e-7, 12.5, 0.0, 17.25};
  p.stats.fine_expansions = 12345678901;
  p.stats.merge_rounds = 1;
  p.pddl = "(define (problem p))";
  return p;
}

void expect_same_content(const PlanRecord& got, const PlanRecord& want) {
  EXPECT_EQ(got.created_at_ms, want.created_at_ms);
  EXPECT_EQ(got.status, want.status);
  EXPECT_EQ(got.actions, want.actions);
  EXPECT_EQ(got.coarse, want.coarse);
  EXPECT_EQ(got.groups, want.groups);
  EXPECT_EQ(got.missions, want.missions);
  EXPECT_EQ(got.assignment, want.assignment);
  EXPECT_EQ(got.failures, want.failures);
  EXPECT_EQ(got.pddl, want.pddl);
  const auto &a = got.stats, &b = want.stats;
  EXPECT_EQ(a.places_coarse, b.places_coarse);
  EXPECT_EQ(a.places_fine, b.places_fine);
  EXPECT_EQ(a.makespan, b.makespan);
  EXPECT_EQ(a.total_duration, b.total_duration);
  EXPECT_EQ(a.assignment_solo, b.assignment_solo);
  EXPECT_EQ(a.true_lower_bound, b.true_lower_bound);
  EXPECT_EQ(a.true_lower_bound_exact, b.true_lower_bound_exact);
  EXPECT_EQ(a.fleet_bound, b.fleet_bound);
  EXPECT_EQ(a.fine_expansions, b.fine_expansions);
  EXPECT_EQ(a.merge_rounds, b.merge_rounds);
  EXPECT_EQ(a.times.goals_ms, b.times.goals_ms);
  EXPECT_EQ(a.times.allocation_ms, b.times.allocation_ms);
  EXPECT_EQ(a.times.coarse_ms, b.times.coarse_ms);  // 1/3, bit for bit through JSON
  EXPECT_EQ(a.times.grouping_ms, b.times.grouping_ms);
  EXPECT_EQ(a.times.fine_ms, b.times.fine_ms);
  EXPECT_EQ(a.times.merge_ms, b.times.merge_ms);
  EXPECT_EQ(a.times.total_ms, b.times.total_ms);
}

class PlanStoreTest : public ::testing::TestWithParam<testing::Backend> {
 protected:
  std::int64_t clock_ms = 42;
  testing::TempDbPath path;
  std::unique_ptr<Store> store = GetParam().open(path.str(), [this] { return clock_ms; });
};

TEST_P(PlanStoreTest, NoPlanYet) {
  EXPECT_EQ(store->current_plan(), std::nullopt);
  EXPECT_EQ(store->get_plan(1), std::nullopt);
  EXPECT_EQ(store->list_plans(10, 0).total, 0);
}

TEST_P(PlanStoreTest, SaveAndLoadExactly) {
  const auto p = sample_plan();
  const auto id = store->save_plan(p);
  EXPECT_GT(id, 0);
  auto got = store->get_plan(id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->id, id);
  EXPECT_EQ(got->superseded_by, std::nullopt);
  expect_same_content(*got, p);
  auto cur = store->current_plan();
  ASSERT_TRUE(cur);
  EXPECT_EQ(cur->id, id);
}

TEST_P(PlanStoreTest, EmptyPlanWithoutPddlAndWithClockTime) {
  PlanRecord p;
  p.status = core::PlanStatus::failed;
  const auto id = store->save_plan(p);
  auto got = store->get_plan(id);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->created_at_ms, 42);
  EXPECT_EQ(got->pddl, std::nullopt);
  EXPECT_TRUE(got->actions.empty());
  EXPECT_TRUE(got->groups.empty());
  EXPECT_EQ(got->status, core::PlanStatus::failed);
}

TEST_P(PlanStoreTest, NewPlanSupersedesTheCurrentOneAndKeepsHistory) {
  const auto a = store->save_plan(sample_plan(0));
  const auto b = store->save_plan(sample_plan(100));
  const auto c = store->save_plan(sample_plan(200));
  EXPECT_LT(a, b);
  EXPECT_LT(b, c);
  EXPECT_EQ(store->current_plan()->id, c);
  EXPECT_EQ(store->get_plan(a)->superseded_by, b);
  EXPECT_EQ(store->get_plan(b)->superseded_by, c);
  EXPECT_EQ(store->get_plan(c)->superseded_by, std::nullopt);
  // Old plans keep their own actions; what never left the store reads as cancelled with its plan.
  auto was = sample_plan(0);
  for (auto& act : was.actions) act.state = "cancelled";
  expect_same_content(*store->get_plan(a), was);

  auto page = store->list_plans(2, 0);
  EXPECT_EQ(page.total, 3);
  ASSERT_EQ(page.plans.size(), 2u);
  EXPECT_EQ(page.plans[0].id, c);  // newest first
  EXPECT_EQ(page.plans[1].id, b);
  EXPECT_EQ(page.plans[1].superseded_by, c);
  EXPECT_EQ(page.plans[0].action_count, 3u);
  EXPECT_EQ(page.plans[0].status, core::PlanStatus::partial);
  EXPECT_EQ(page.plans[0].stats.makespan, 15686);
  auto rest = store->list_plans(2, 2);
  ASSERT_EQ(rest.plans.size(), 1u);
  EXPECT_EQ(rest.plans[0].id, a);
}

TEST_P(PlanStoreTest, FailedSaveChangesNothing) {
  const auto a = store->save_plan(sample_plan(0));
  auto bad = sample_plan(100);
  bad.actions[2].state = "exploded";  // CHECK violation on the last row, after the plan row and supersede
  EXPECT_THROW(store->save_plan(bad), Error);
  EXPECT_EQ(store->current_plan()->id, a);
  EXPECT_EQ(store->get_plan(a)->superseded_by, std::nullopt);
  EXPECT_EQ(store->list_plans(10, 0).total, 1);
  auto negative = sample_plan(100);
  negative.actions[0].duration_ms = -1;
  EXPECT_THROW(store->save_plan(negative), Error);
  EXPECT_EQ(store->list_plans(10, 0).total, 1);
}

TEST_P(PlanStoreTest, ActionStateUpdates) {
  const auto a = store->save_plan(sample_plan(0));
  const auto b = store->save_plan(sample_plan(100));
  EXPECT_TRUE(store->update_action_state(b, 0, "released"));
  EXPECT_TRUE(store->update_action_state(b, 0, "started"));
  EXPECT_TRUE(store->update_action_state(b, 1, "failed"));
  EXPECT_FALSE(store->update_action_state(b, 3, "completed"));  // no such action
  EXPECT_FALSE(store->update_action_state(999, 0, "completed"));
  EXPECT_THROW(store->update_action_state(b, 2, "done-ish"), Error);
  auto got = store->get_plan(b);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->actions[0].state, "started");
  EXPECT_EQ(got->actions[1].state, "failed");
  EXPECT_EQ(got->actions[2].state, "pending");
  // The other plan's actions are untouched: the superseded plan's pending ones read as cancelled, the one
  // that left the store keeps its state.
  EXPECT_TRUE(store->update_action_state(a, 0, "completed"));
  const auto other = store->get_plan(a);  // held: a range-for over a temporary's member would dangle
  ASSERT_TRUE(other);
  EXPECT_EQ(other->actions[0].state, "completed");
  for (std::size_t i = 1; i < other->actions.size(); ++i) EXPECT_EQ(other->actions[i].state, "cancelled");
}

PlanRecord many_actions(std::size_t n) {
  PlanRecord p = sample_plan(0);
  p.actions.clear();
  for (std::size_t i = 0; i < n; ++i) {
    p.actions.push_back(action("robot" + std::to_string(i % 7), core::ActionType::goto_place, "corridor101",
                               "corridor102", static_cast<core::Millis>(i), 10));
    p.actions.back().seq = static_cast<std::int64_t>(i);
  }
  return p;
}

TEST_P(PlanStoreTest, AStagedPlanIsNotCurrentListedOrReadUntilActivated) {
  const auto a = store->save_plan(sample_plan(0));
  const auto want = many_actions(1000);  // several of stage_plan's transactions
  const auto s = store->stage_plan(want);
  EXPECT_GT(s, a);
  EXPECT_EQ(store->current_plan()->id, a);
  EXPECT_EQ(store->get_plan(s), std::nullopt);
  EXPECT_EQ(store->list_plans(10, 0).total, 1);
  EXPECT_EQ(store->list_plans(10, 0).plans.size(), 1u);
  EXPECT_EQ(store->get_plan(a)->superseded_by, std::nullopt);

  store->activate_plan(s, 1'800'000'000'000);
  EXPECT_EQ(store->current_plan()->id, s);
  EXPECT_EQ(store->get_plan(a)->superseded_by, s);
  auto got = store->get_plan(s);
  ASSERT_TRUE(got);
  auto expected = want;
  expected.created_at_ms = 1'800'000'000'000;
  expect_same_content(*got, expected);
  EXPECT_EQ(store->list_plans(10, 0).total, 2);
  EXPECT_THROW(store->activate_plan(s, 0), Error);  // no longer staged
  EXPECT_FALSE(store->discard_staged_plan(s));      // nor discarded: it is the current plan
  EXPECT_EQ(store->current_plan()->id, s);
}

TEST_P(PlanStoreTest, AStagedPlanIsActivatedInTheCallersUnitOfWorkOrNotAtAll) {
  const auto a = store->save_plan(sample_plan(0));
  const auto s = store->stage_plan(sample_plan(100));
  {
    Store::UnitOfWork unit(*store);
    store->activate_plan(s, 0);
    EXPECT_TRUE(store->update_action_state(s, 0, "started"));
  }  // rolled back
  EXPECT_EQ(store->current_plan()->id, a);
  EXPECT_EQ(store->get_plan(s), std::nullopt);
  {
    Store::UnitOfWork unit(*store);
    store->activate_plan(s, 0);
    EXPECT_TRUE(store->update_action_state(s, 0, "started"));
    unit.commit();
  }
  EXPECT_EQ(store->current_plan()->id, s);
  EXPECT_EQ(store->get_plan(s)->created_at_ms, 42);  // 0: the store's clock
  EXPECT_EQ(store->get_plan(s)->actions[0].state, "started");
}

TEST_P(PlanStoreTest, StagingInsideABatchIsRefusedAndWritesNothing) {
  Store::UnitOfWork unit(*store);
  EXPECT_THROW(store->stage_plan(sample_plan(0)), Error);
  unit.commit();
  EXPECT_EQ(store->discard_staged_plans(), 0);
}

TEST_P(PlanStoreTest, AStagedPlanOlderThanTheCurrentOneIsNotActivated) {
  const auto s = store->stage_plan(sample_plan(0));
  const auto b = store->save_plan(sample_plan(100));  // the plan was replaced while s was being staged
  EXPECT_EQ(store->current_plan()->id, b);
  EXPECT_THROW(store->activate_plan(s, 0), Error);
  EXPECT_EQ(store->current_plan()->id, b);
  EXPECT_EQ(store->get_plan(b)->superseded_by, std::nullopt);
  EXPECT_TRUE(store->discard_staged_plan(s));
  EXPECT_EQ(store->list_plans(10, 0).total, 1);
}

TEST_P(PlanStoreTest, DiscardedStagedPlansLeaveNothing) {
  const auto a = store->save_plan(sample_plan(0));
  const auto s1 = store->stage_plan(many_actions(300));
  const auto s2 = store->stage_plan(sample_plan(5));
  EXPECT_TRUE(store->discard_staged_plan(s1));
  EXPECT_FALSE(store->discard_staged_plan(s1));
  EXPECT_FALSE(store->discard_staged_plan(a));  // not staged: kept
  EXPECT_EQ(store->discard_staged_plans(), 1);  // s2, as at a restart
  EXPECT_THROW(store->activate_plan(s2, 0), Error);
  EXPECT_EQ(store->current_plan()->id, a);
  EXPECT_EQ(store->list_plans(10, 0).total, 1);
  expect_same_content(*store->get_plan(a), sample_plan(0));
  // the ids of discarded plans may be given again; the plan saved next is current
  const auto c = store->save_plan(sample_plan(9));
  EXPECT_EQ(store->current_plan()->id, c);
  EXPECT_EQ(store->get_plan(a)->superseded_by, c);
}

// Staging runs on a planning thread while the kernel's units of work go on: each waits for one of the
// staging's short transactions at most, and both end whole (run under ThreadSanitizer too).
TEST_P(PlanStoreTest, UnitsOfWorkOnAnotherThreadGoOnWhileAPlanIsStaged) {
  const auto a = store->save_plan(sample_plan(0));
  std::atomic<bool> staged{false};
  std::int64_t s = 0;
  std::thread stager([&] {
    s = store->stage_plan(many_actions(3000));
    staged = true;
  });
  int units = 0;
  for (; units < 2000 && !staged; ++units) {
    Store::UnitOfWork unit(*store);
    store->update_action_state(a, units % 3, units % 2 ? "released" : "started");
    unit.commit();
  }
  stager.join();
  EXPECT_GT(units, 0);
  EXPECT_EQ(store->current_plan()->id, a);
  store->activate_plan(s, 0);
  auto got = store->get_plan(s);
  ASSERT_TRUE(got);
  ASSERT_EQ(got->actions.size(), 3000u);
  for (std::size_t i = 0; i < got->actions.size(); ++i) ASSERT_EQ(got->actions[i].seq, static_cast<std::int64_t>(i));
}

TEST_P(PlanStoreTest, SaveAppliesMissionStatusUpdatesInTheSameTransaction) {
  MissionRecord d1, d2;
  d1.spec.id = "d1";
  d2.spec.id = "d2";
  d1.status = d2.status = "planning";
  store->insert_missions({d1, d2});
  clock_ms = 77;
  const auto id =
      store->save_plan(sample_plan(), {{"d1", "planned", ""}, {"d2", "failed", "robot2 is out of service"}});
  EXPECT_EQ(store->current_plan()->id, id);
  EXPECT_EQ(store->get_mission("d1")->status, "planned");
  auto m2 = store->get_mission("d2");
  ASSERT_TRUE(m2);
  EXPECT_EQ(m2->status, "failed");
  EXPECT_EQ(m2->reason, "robot2 is out of service");
  EXPECT_EQ(m2->updated_at_ms, 77);

  // An update that cannot apply takes the plan down with it, and the first update too.
  EXPECT_THROW(store->save_plan(sample_plan(5), {{"d1", "executing", ""}, {"ghost", "planned", ""}}), Error);
  EXPECT_THROW(store->save_plan(sample_plan(5), {{"d1", "executing", ""}, {"d2", "weird", ""}}), Error);
  EXPECT_EQ(store->current_plan()->id, id);
  EXPECT_EQ(store->list_plans(10, 0).total, 1);
  EXPECT_EQ(store->get_mission("d1")->status, "planned");
}

TEST_P(PlanStoreTest, BatchStatusUpdatesAreAllOrNothing) {
  MissionRecord a, b;
  a.spec.id = "a";
  b.spec.id = "b";
  store->insert_missions({a, b});
  store->update_mission_statuses({{"a", "planning", ""}, {"b", "planning", ""}});
  EXPECT_EQ(store->get_mission("b")->status, "planning");
  EXPECT_THROW(store->update_mission_statuses({{"a", "planned", ""}, {"zzz", "planned", ""}}), Error);
  EXPECT_EQ(store->get_mission("a")->status, "planning");
}

// ---- core::Plan <-> PlanRecord

TEST(PlanRecordConversion, RoundTripsThroughNamesAndTheStore) {
  const core::World world(testing::small_world());
  const auto r1 = *world.find_robot("robot1");
  const auto r2 = *world.find_robot("robot2");
  const auto p101 = *world.find_place("corridor101");
  const auto p102 = *world.find_place("corridor102");
  const auto c1 = *world.find_place("corridor1");
  const auto box1 = *world.find_object("box1");

  std::vector<core::MissionSpec> missions(2);
  missions[0].id = "d1";
  missions[1].id = "g1";
  missions[1].type = core::MissionType::guidance;

  core::Plan plan;
  plan.status = core::PlanStatus::partial;
  plan.actions = {
      {r1, core::ActionType::goto_place, p101, p102, {}, 0, 10'020, -1},
      {r1, core::ActionType::pick_up, {}, p102, box1, 10'020, 12'345, 0},
  };
  plan.coarse = {{r1, core::ActionType::take, {}, c1, box1, 0, 0, 0}};
  plan.groups = {{r1}, {r2}};
  plan.assignment = {static_cast<std::int32_t>(r1.v), -1};
  plan.failures = {{"g1", "robot2 is out of service"}};
  plan.stats.makespan = 22'365;

  auto rec = to_record(world, plan, missions);
  EXPECT_EQ(rec.actions[0].robot, "robot1");
  EXPECT_EQ(rec.actions[0].from_place, "corridor101");
  EXPECT_EQ(rec.actions[0].mission, "");
  EXPECT_EQ(rec.actions[1].object, "box1");
  EXPECT_EQ(rec.actions[1].mission, "d1");
  EXPECT_EQ(rec.actions[1].seq, 1);
  EXPECT_EQ(rec.groups, (std::vector<std::vector<std::string>>{{"robot1"}, {"robot2"}}));
  EXPECT_EQ(rec.assignment, (std::vector<std::string>{"robot1", ""}));

  auto store = open_sqlite_store(":memory:");
  auto loaded = store->get_plan(store->save_plan(rec));
  ASSERT_TRUE(loaded);
  auto back = to_plan(world, *loaded, missions);
  EXPECT_EQ(back.status, plan.status);
  EXPECT_EQ(back.actions, plan.actions);
  EXPECT_EQ(back.coarse, plan.coarse);
  EXPECT_EQ(back.groups, plan.groups);
  EXPECT_EQ(back.assignment, plan.assignment);
  EXPECT_EQ(back.failures, plan.failures);
  EXPECT_EQ(back.stats.makespan, plan.stats.makespan);
}

TEST(PlanRecordConversion, UnknownNamesAreReported) {
  const core::World world(testing::small_world());
  PlanRecord rec;
  rec.actions = {action("robot9", core::ActionType::goto_place, "corridor101", "corridor102", 0, 1)};
  try {
    (void)to_plan(world, rec, {});
    FAIL();
  } catch (const RecordError& e) {
    EXPECT_NE(std::string(e.what()).find("robot9"), std::string::npos);
  }
  rec.actions = {action("robot1", core::ActionType::pick_up, "", "corridor102", 0, 1, "d7", "box1")};
  EXPECT_THROW((void)to_plan(world, rec, {}), RecordError);  // mission not in the request
}

INSTANTIATE_TEST_SUITE_P(Backends, PlanStoreTest, ::testing::ValuesIn(testing::backends()), testing::backend_name);

}  // namespace
}  // namespace fleetd::storage
