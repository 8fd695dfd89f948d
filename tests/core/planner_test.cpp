// Planner tests: the paper's scenarios, its 24 delivery cases with both planners, impossible requests,
// determinism across executors, and a seeded property test. The validator is the oracle throughout.
#include <fleetd/core/generators.hpp>
#include <fleetd/core/paper_cases.hpp>
#include <fleetd/core/pddl.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/validator.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>
#include <map>
#include <random>
#include <thread>
#include <tuple>

using namespace fleetd::core;

namespace {

class ThreadExecutor final : public Executor {
 public:
  void run_all(std::vector<std::function<void()>>& jobs) override {
    std::vector<std::thread> ts;
    for (auto& j : jobs) ts.emplace_back(j);
    for (auto& t : ts) t.join();
  }
};

Plan solve(const World& w, const std::vector<MissionSpec>& ms, std::string_view planner = "hierarchical") {
  PlanRequest req;
  req.world = &w;
  req.missions = ms;
  InlineExecutor ex;
  return make_planner(planner)->solve(req, ex);
}

/// A clock that moves by `step` every time it is read: a loaded machine, without sleeping.
class SteppingClock final : public Clock {
 public:
  explicit SteppingClock(std::chrono::milliseconds step) : step_(step) {}
  [[nodiscard]] std::chrono::steady_clock::time_point steady_now() const override {
    return std::chrono::steady_clock::time_point(step_ * (++reads_));
  }
  [[nodiscard]] std::int64_t system_ms() const override { return 0; }
  mutable std::atomic<std::int64_t> reads_{0};

 private:
  std::chrono::milliseconds step_;
};

Plan solve_with(const World& w, const std::vector<MissionSpec>& ms, const PlanOptions& opt,
                std::string_view planner = "hierarchical") {
  PlanRequest req;
  req.world = &w;
  req.missions = ms;
  req.options = opt;
  InlineExecutor ex;
  return make_planner(planner)->solve(req, ex);
}

/// The first plan only (no anytime improvement).
Plan first_plan(const World& w, const std::vector<MissionSpec>& ms) {
  PlanOptions o;
  o.improve = false;
  return solve_with(w, ms, o);
}

/// The plan after the whole improvement: a clock that stands still, so only the budgets end it.
Plan improved_plan(const World& w, const std::vector<MissionSpec>& ms) {
  FakeClock still;
  PlanOptions o;
  o.clock = &still;
  return solve_with(w, ms, o);
}

MissionSpec go(const std::string& id, const std::string& robot, const std::string& place) {
  MissionSpec m;
  m.id = id;
  m.type = MissionType::go_to;
  m.robot = robot;
  m.place = place;
  return m;
}

MissionSpec charge(const std::string& id, const std::string& robot, Millis ms) {
  MissionSpec m;
  m.id = id;
  m.type = MissionType::charging;
  m.robot = robot;
  m.duration_ms = ms;
  return m;
}

void expect_valid(const World& w, const std::vector<MissionSpec>& ms, const Plan& p) {
  auto v = validate(w, ms, p);
  EXPECT_TRUE(v.ok()) << v.violation->rule << " " << v.violation->robot << " at " << v.violation->time << " in "
                      << v.violation->place << ": " << v.violation->message;
}

std::vector<const Action*> of_robot(const World& w, const Plan& p, const std::string& name) {
  std::vector<const Action*> out;
  auto r = *w.find_robot(name);
  for (const auto& a : p.actions)
    if (a.robot == r) out.push_back(&a);
  return out;
}

std::vector<PaperCase> paper_cases() {
  std::ifstream in(FLEETD_SOURCE_DIR "/config/paper/table4_cases.json");
  std::vector<PaperCase> out;
  if (!in) throw std::runtime_error("config/paper/table4_cases.json is missing");
  auto j = nlohmann::json::parse(in);
  for (const auto& c : j["cases"]) {
    PaperCase pc;
    pc.case_no = c["case"];
    pc.instance = c["instance"];
    pc.robots = c["robots"].get<std::vector<int>>();
    pc.objects = c["objects"].get<std::vector<int>>();
    pc.targets = c["targets"].get<std::vector<int>>();
    out.push_back(pc);
  }
  return out;
}

}  // namespace

TEST(Planner, IntersectionRobot2StepsAside) {
  World w(intersection_world());
  std::vector<MissionSpec> ms{go("a", "robot1", "corridor401"), go("b", "robot2", "corridor504")};
  for (auto planner : {"hierarchical", "flat"}) {
    // the flat baseline's first plan, as in the paper; its improvement may route robot1 around instead
    PlanOptions opt;
    opt.improve = std::string_view(planner) == "hierarchical";
    auto p = solve_with(w, ms, opt, planner);
    ASSERT_EQ(p.status, PlanStatus::complete) << planner;
    EXPECT_LE(solve(w, ms, planner).stats.makespan, p.stats.makespan) << planner;
    expect_valid(w, ms, p);
    // robot2 must leave the corridor robot1 needs, into a dead end, and come back
    auto r2 = of_robot(w, p, "robot2");
    bool stepped_aside = false;
    for (auto* a : r2)
      if (a->type == ActionType::goto_place && w.place(a->place).name != "corridor503" &&
          w.place(a->place).name != "corridor504")
        stepped_aside = true;
    EXPECT_TRUE(stepped_aside) << planner;
    EXPECT_EQ(w.place(r2.back()->place).name, "corridor504");
    EXPECT_EQ(p.groups.size(), 1u);
  }
}

TEST(Planner, ShortChargeWaitsForCharger1) {
  World w(charging_world());
  std::vector<MissionSpec> ms{charge("c1", "robot1", 10'000), charge("c2", "robot2", 10'000)};
  auto p = solve(w, ms);
  ASSERT_EQ(p.status, PlanStatus::complete);
  expect_valid(w, ms, p);
  for (const auto& a : p.actions) {
    if (a.type == ActionType::charge) {
      EXPECT_EQ(w.object(a.object).name, "charger1");
    }
  }
}

// The first plan is the paper's (Figure 15): the choice is made at the coarse level, robot1 takes the near
// charger1 and robot2 drives to the free charger2 instead of waiting. The anytime improvement then finds the
// plan 3.3 s shorter in which the two trade chargers: both still charge at once, nobody waits.
TEST(Planner, LongChargeSendsRobot2ToCharger2) {
  World w(charging_world());
  std::vector<MissionSpec> ms{charge("c1", "robot1", 150'000), charge("c2", "robot2", 150'000)};
  PlanOptions first_only;
  first_only.improve = false;
  auto first = solve_with(w, ms, first_only);
  ASSERT_EQ(first.status, PlanStatus::complete);
  expect_valid(w, ms, first);
  for (const auto& a : first.actions) {
    if (a.type == ActionType::charge) {
      EXPECT_EQ(w.object(a.object).name, w.robot(a.robot).name == "robot1" ? "charger1" : "charger2");
    }
  }
  auto p = solve(w, ms);
  ASSERT_EQ(p.status, PlanStatus::complete);
  expect_valid(w, ms, p);
  EXPECT_LE(p.stats.makespan, first.stats.makespan);
  std::vector<const Action*> charges;
  for (const auto& a : p.actions)
    if (a.type == ActionType::charge) charges.push_back(&a);
  ASSERT_EQ(charges.size(), 2u);
  EXPECT_NE(charges[0]->object, charges[1]->object);
  EXPECT_LT(std::max(charges[0]->start, charges[1]->start), std::min(charges[0]->end(), charges[1]->end()));
}

TEST(Planner, PaperCasesBothPlannersValidate) {
  auto cases = paper_cases();
  ASSERT_EQ(cases.size(), 24u);
  for (const auto& c : cases) {
    World w(paper_case_world(c));
    auto ms = paper_case_missions(c);
    auto h = solve(w, ms, "hierarchical");
    auto f = solve(w, ms, "flat");
    SCOPED_TRACE("case " + std::to_string(c.case_no) + "." + std::to_string(c.instance));
    EXPECT_EQ(h.status, PlanStatus::complete);
    EXPECT_EQ(f.status, PlanStatus::complete);
    expect_valid(w, ms, h);
    expect_valid(w, ms, f);
    EXPECT_LT(h.stats.places_fine, f.stats.places_fine);
    EXPECT_EQ(f.stats.places_fine, 180u);
    EXPECT_GE(h.stats.makespan, h.stats.assignment_solo);
    // the problem's own bound: below every plan, and exact (brute force) on these small cases
    EXPECT_GT(h.stats.true_lower_bound, 0);
    EXPECT_TRUE(h.stats.true_lower_bound_exact);
    EXPECT_GE(h.stats.makespan, h.stats.true_lower_bound);
    EXPECT_GE(f.stats.makespan, h.stats.true_lower_bound);
    EXPECT_EQ(f.stats.true_lower_bound, h.stats.true_lower_bound);
  }
}

TEST(Planner, Case2Instance1GroupsLikeThePaper) {
  World w(paper_world());
  auto cases = paper_cases();
  ASSERT_FALSE(cases.empty());
  PaperCase c{2, 1, {3003, 203, 802}, {2001, 3302, 604}, {2101, 2403, 1202}};
  World cw(paper_case_world(c));
  auto ms = paper_case_missions(c);
  auto p = solve(cw, ms);
  ASSERT_EQ(p.status, PlanStatus::complete);
  expect_valid(cw, ms, p);
  EXPECT_GE(p.groups.size(), 1u);
  EXPECT_FALSE(p.coarse.empty());
}

TEST(Planner, ImpossibleRequestsFailWithReasonsAndTheRestIsPlanned) {
  auto spec = paper_world();
  // isolate area36 by blocking the connections into it
  for (auto& c : spec.connections)
    if ((c.from.rfind("corridor36", 0) == 0) != (c.to.rfind("corridor36", 0) == 0)) c.blocked = true;
  World w(spec);
  MissionSpec unreachable = go("far", "", "corridor3603");
  MissionSpec unknown;
  unknown.id = "ghost";
  unknown.type = MissionType::delivery;
  unknown.object = "no-such-box";
  unknown.target = "corridor101";
  MissionSpec fine;
  fine.id = "water";
  fine.type = MissionType::delivery;
  fine.object = "water";
  fine.target = "corridor2101";
  std::vector<MissionSpec> ms{unreachable, unknown, fine};
  auto p = solve(w, ms);
  EXPECT_EQ(p.status, PlanStatus::partial);
  ASSERT_EQ(p.failures.size(), 2u);
  for (const auto& f : p.failures) EXPECT_FALSE(f.reason.empty());
  // and each says why as a value: the unknown object is the request's fault, the walled-off place the site's
  for (const auto& f : p.failures) {
    if (f.mission == "ghost") {
      EXPECT_EQ(f.cause, FailureCause::invalid) << f.reason;
    }
    if (f.mission == "far") {
      EXPECT_EQ(f.cause, FailureCause::infeasible) << f.reason;
    }
  }
  EXPECT_GE(p.assignment[2], 0);
  expect_valid(w, ms, p);
}

TEST(Planner, DeterministicAcrossExecutors) {
  auto cases = paper_cases();
  ASSERT_FALSE(cases.empty());
  for (std::size_t i : {8u, 16u, 23u}) {
    World w(paper_case_world(cases[i]));
    PlanRequest req;
    req.world = &w;
    req.missions = paper_case_missions(cases[i]);
    InlineExecutor inl;
    ThreadExecutor thr;
    auto a = make_hierarchical_planner()->solve(req, inl);
    auto b = make_hierarchical_planner()->solve(req, thr);
    EXPECT_EQ(a.actions, b.actions);
    EXPECT_EQ(a.groups, b.groups);
  }
}

TEST(Planner, PropertyRandomGridWorldsAlwaysValidate) {
  std::mt19937_64 rng(20261212);
  int planned = 0, failed = 0, blocked_said = 0;
  std::map<std::string, int> reasons;
  for (int i = 0; i < 1000; ++i) {
    GridParams gp;
    gp.stems_x = 2 + static_cast<int>(rng() % 4);
    gp.stems_y = 2 + static_cast<int>(rng() % 3);
    gp.leaves_per_stem = 1 + static_cast<int>(rng() % 6);
    int leaves = gp.stems_x * gp.stems_y * gp.leaves_per_stem;
    gp.robots = 1 + static_cast<int>(rng() % std::min(6, leaves / 2 + 1));
    gp.objects = std::min(3, leaves - 1) > 0 ? static_cast<int>(rng() % 3) : 0;
    gp.chargers = static_cast<int>(rng() % 2);
    gp.seed = rng();
    gp.dead_end_ratio = (rng() % 3) * 0.2;
    gp.narrow_ratio = (rng() % 3) * 0.15;
    gp.speed_min = 0.5;
    gp.speed_max = 1.5;
    gp.restricted_robots = static_cast<int>(rng() % 2);
    WorldSpec spec;
    try {
      spec = grid_world(gp);
    } catch (const std::invalid_argument&) {
      continue;
    }
    World w(spec);
    std::vector<MissionSpec> ms;
    for (const auto& o : spec.objects) {
      if (o.cls != "box") continue;
      MissionSpec m;
      m.id = "d-" + o.name;
      m.type = MissionType::delivery;
      m.object = o.name;
      m.target = spec.places[w.leaves()[rng() % w.leaves().size()].v].name;
      ms.push_back(m);
    }
    if (!spec.robots.empty() && rng() % 2) {
      ms.push_back(go("g", spec.robots.back().name, spec.places[w.leaves()[rng() % w.leaves().size()].v].name));
    }
    if (gp.chargers > 0 && rng() % 2) ms.push_back(charge("c", spec.robots.front().name, 5'000));
    auto p = solve(w, ms);
    SCOPED_TRACE("world " + spec.name);
    auto v = validate(w, ms, p);
    ASSERT_TRUE(v.ok()) << v.violation->rule << ": " << v.violation->message;
    for (const auto& f : p.failures) {
      EXPECT_FALSE(f.reason.empty());
      ++reasons[f.reason.substr(0, 140)];
      // a robot that gives up says what blocks it when another robot parks for ever on its goal
      blocked_said += f.reason.find("; blocked: robot ") != std::string::npos ? 1 : 0;
    }
    planned += p.status == PlanStatus::complete;
    failed += p.status != PlanStatus::complete;
  }
  EXPECT_GT(planned, failed);
  EXPECT_GT(blocked_said, 0);
  std::printf("property: %d complete, %d with failures, %d reasons name a blocker\n", planned, failed, blocked_said);
  for (const auto& [r, n] : reasons) std::printf("  %4d  %s\n", n, r.c_str());
}

// Sub-maps above the exact-heuristic size (3,000 leaves) take the large-map path: landmark bound for the
// coarse routes, weighted SIPP, bounded parking search, local repair of robots boxed in by others' plans.
// Dense enough that robots are boxed in, so the repair runs; every delivery must still be planned.
TEST(Planner, LargeDenseGridPlansEveryDeliveryValidAndDeterministic) {
  GridParams gp;
  gp.stems_x = gp.stems_y = 26;  // 3,380 leaves
  gp.leaves_per_stem = 5;
  gp.robots = 400;
  gp.objects = 400;
  gp.chargers = 2;
  gp.seed = 3;
  gp.dead_end_ratio = 0.1;
  World w(grid_world(gp));
  auto ms = grid_deliveries(w, 5);
  PlanRequest req;
  req.world = &w;
  req.missions = ms;
  InlineExecutor inl;
  ThreadExecutor thr;
  auto a = make_hierarchical_planner()->solve(req, inl);
  expect_valid(w, ms, a);
  EXPECT_EQ(a.status, PlanStatus::complete) << (a.failures.empty() ? "" : a.failures.front().reason);
  EXPECT_GT(a.stats.assignment_solo, 0);
  EXPECT_LE(static_cast<double>(a.stats.makespan), 1.25 * static_cast<double>(a.stats.assignment_solo));
  EXPECT_GT(a.stats.true_lower_bound, 0);
  EXPECT_FALSE(a.stats.true_lower_bound_exact);
  EXPECT_GE(a.stats.makespan, a.stats.true_lower_bound);
  auto b = make_hierarchical_planner()->solve(req, thr);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.groups, b.groups);
}

// The same path with mixed speeds, robots restricted to corridors, narrow stems and more dead ends:
// whatever cannot be planned fails with a reason; what is planned validates.
TEST(Planner, LargeMixedGridValidatesAndFailuresSayWhy) {
  GridParams gp;
  gp.stems_x = 28;
  gp.stems_y = 25;  // 3,500 leaves
  gp.leaves_per_stem = 5;
  gp.robots = 300;
  gp.objects = 300;
  gp.chargers = 3;
  gp.seed = 11;
  gp.dead_end_ratio = 0.3;
  gp.narrow_ratio = 0.1;
  gp.speed_min = 0.5;
  gp.speed_max = 1.5;
  gp.restricted_robots = 30;
  World w(grid_world(gp));
  auto ms = grid_deliveries(w, 13);
  auto p = solve(w, ms);
  expect_valid(w, ms, p);
  EXPECT_NE(p.status, PlanStatus::failed);
  for (const auto& f : p.failures) EXPECT_FALSE(f.reason.empty());
}

// ---- plan quality (issue 13)

namespace {

std::vector<MissionSpec> random_deliveries(const World& w, const WorldSpec& spec, std::mt19937_64& rng) {
  std::vector<MissionSpec> ms;
  for (const auto& o : spec.objects) {
    if (o.cls != "box") continue;
    MissionSpec m;
    m.id = "d-" + o.name;
    m.type = MissionType::delivery;
    m.object = o.name;
    m.target = spec.places[w.leaves()[rng() % w.leaves().size()].v].name;
    ms.push_back(m);
  }
  return ms;
}

}  // namespace

// The true lower bound is the problem's, not fleetd's choice: every explicit assignment plans no shorter,
// and on these tiny instances its exhaustive part is exact: the best assignment's solo time reaches the fleet
// bound (up to the epsilons and completion markers the bound leaves out), and the true bound (which adds
// the turns at shared places) is at least that.
TEST(PlanQuality, TrueLowerBoundIsBelowEveryAssignmentAndExactOnTinyInstances) {
  std::mt19937_64 rng(13);
  int checked = 0;
  for (int i = 0; i < 12; ++i) {
    GridParams gp;
    gp.stems_x = 3;
    gp.stems_y = 2 + static_cast<int>(rng() % 2);
    gp.leaves_per_stem = 4;
    gp.robots = 3;
    gp.objects = 3;
    gp.chargers = 0;
    gp.seed = rng();
    gp.dead_end_ratio = 0.2;
    gp.speed_min = 0.5;
    gp.speed_max = 1.5;
    const auto spec = grid_world(gp);
    World w(spec);
    auto ms = random_deliveries(w, spec, rng);
    const auto free = solve(w, ms);
    SCOPED_TRACE("world " + spec.name);
    if (free.status != PlanStatus::complete) continue;
    ASSERT_TRUE(free.stats.true_lower_bound_exact);
    EXPECT_GE(free.stats.makespan, free.stats.true_lower_bound);
    Millis best_solo = std::numeric_limits<Millis>::max();
    for (int a = 0; a < 27; ++a) {
      auto given = ms;
      for (int k = 0, code = a; k < 3; ++k, code /= 3)
        given[static_cast<std::size_t>(k)].robot = spec.robots[static_cast<std::size_t>(code % 3)].name;
      const auto p = solve(w, given);
      if (p.status != PlanStatus::complete) continue;
      expect_valid(w, given, p);
      EXPECT_GE(p.stats.makespan, free.stats.true_lower_bound);
      EXPECT_GE(p.stats.true_lower_bound, free.stats.true_lower_bound);  // a restriction never lowers it
      best_solo = std::min(best_solo, p.stats.assignment_solo);
    }
    ASSERT_GT(free.stats.fleet_bound, 0);
    EXPECT_GE(free.stats.true_lower_bound, free.stats.fleet_bound);
    EXPECT_GE(best_solo, free.stats.fleet_bound);
    EXPECT_LE(static_cast<double>(best_solo), 1.01 * static_cast<double>(free.stats.fleet_bound));
    ++checked;
  }
  EXPECT_GE(checked, 6);
}

// Above the exhaustive size the bound is the maximum of its cheap parts, still below the plan.
TEST(PlanQuality, TrueLowerBoundOnGreedySizesIsBelowThePlan) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 5; ++i) {
    GridParams gp;
    gp.stems_x = gp.stems_y = 5;
    gp.leaves_per_stem = 5;
    gp.robots = 8;
    gp.objects = 12;
    gp.chargers = 0;
    gp.seed = rng();
    gp.dead_end_ratio = 0.2;
    const auto spec = grid_world(gp);
    World w(spec);
    auto ms = random_deliveries(w, spec, rng);
    const auto p = solve(w, ms);
    SCOPED_TRACE("world " + spec.name);
    expect_valid(w, ms, p);
    EXPECT_FALSE(p.stats.true_lower_bound_exact);
    EXPECT_GT(p.stats.true_lower_bound, 0);
    if (p.status == PlanStatus::complete) {
      EXPECT_GE(p.stats.makespan, p.stats.true_lower_bound);
    }
  }
}

// A delivery whose object already lies at its target (its leaf, or the stem of its leaf) is complete
// without a trip: no action, no robot; the other deliveries are planned as before, and the plan validates.
TEST(PlanQuality, ADeliveryAlreadyAtItsTargetIsDoneWithoutATrip) {
  GridParams gp;
  gp.stems_x = gp.stems_y = 3;
  gp.robots = 2;
  gp.objects = 3;
  gp.chargers = 0;
  gp.seed = 5;
  const auto spec = grid_world(gp);
  World w(spec);
  auto ms = grid_deliveries(w, 9);
  ASSERT_EQ(ms.size(), 3u);
  const auto at0 = *w.object_place(*w.find_object(ms[0].object));
  const auto at1 = *w.object_place(*w.find_object(ms[1].object));
  ms[0].target = w.place(at0).name;             // the leaf it lies on
  ms[1].target = w.place(w.stem_of(at1)).name;  // the stem of that leaf
  const auto p = solve(w, ms);
  expect_valid(w, ms, p);
  EXPECT_EQ(p.status, PlanStatus::complete);
  EXPECT_EQ(p.assignment[0], -1);
  EXPECT_EQ(p.assignment[1], -1);
  EXPECT_GE(p.assignment[2], 0);
  for (const auto& a : p.actions) EXPECT_TRUE(a.mission != 0 && a.mission != 1) << to_string(a.type);
  // only these two: nothing to plan at all, and still complete
  const std::vector<MissionSpec> done{ms[0], ms[1]};
  const auto q = solve(w, done);
  expect_valid(w, done, q);
  EXPECT_EQ(q.status, PlanStatus::complete);
  EXPECT_EQ(q.stats.makespan, 0);
}

// The first plan is bounded by counts, not by the clock: a clock that stands still and one that moves
// 20 ms at every read (a slow machine) give the same plan as the real one, within a 10 s deadline.
TEST(PlanQuality, TheFirstPlanDoesNotDependOnTheClock) {
  for (const auto& c : paper_cases()) {
    if (c.instance % 4 != 0) continue;
    World w(paper_case_world(c));
    auto ms = paper_case_missions(c);
    PlanOptions real;
    FakeClock still;
    SteppingClock slow(std::chrono::milliseconds(20));
    PlanOptions a = real, b = real;
    a.clock = &still;
    b.clock = &slow;
    const auto p = solve_with(w, ms, real), q = solve_with(w, ms, a), r = solve_with(w, ms, b);
    SCOPED_TRACE("case " + std::to_string(c.case_no) + "." + std::to_string(c.instance));
    EXPECT_EQ(p.actions, q.actions);
    EXPECT_EQ(q.stats.times.total_ms, 0.0);  // every stage time is read off the injected clock
    EXPECT_GT(slow.reads_.load(), 0);
    EXPECT_EQ(r.status, PlanStatus::complete);
    // the first plan alone is the same whatever the clock; on the slow one the deadline may cut the
    // improvement (500 reads), and what it keeps is never worse than the first plan
    PlanOptions first = real, first_slow = b;
    first.improve = first_slow.improve = false;
    const auto pf = solve_with(w, ms, first), rf = solve_with(w, ms, first_slow);
    EXPECT_EQ(pf.actions, rf.actions);
    EXPECT_LE(r.stats.makespan, pf.stats.makespan);
    EXPECT_GE(r.stats.makespan, p.stats.makespan);
  }
}

// Cancellation: a set flag stops the solve; the missions fail with the reason, the plan is still valid.
TEST(PlanQuality, ACancelledSolveFailsItsMissionsWithTheReason) {
  const auto ms = paper_case_missions(paper_cases().front());
  std::atomic<bool> cancel{true};
  PlanOptions opt;
  opt.cancel = &cancel;
  for (auto planner : {"hierarchical", "flat"}) {
    World cw(paper_case_world(paper_cases().front()));
    const auto p = solve_with(cw, ms, opt, planner);
    expect_valid(cw, ms, p);
    EXPECT_NE(p.status, PlanStatus::complete);
    ASSERT_FALSE(p.failures.empty());
    for (const auto& f : p.failures) EXPECT_NE(f.reason.find("cancelled"), std::string::npos) << f.reason;
  }
}

// The deadline is the last guard: past it (a clock that jumps an hour a read) nothing is planned, the
// missions say why, and the plan is valid.
TEST(PlanQuality, PastTheDeadlineTheMissionsFailWithTheReason) {
  const auto c = paper_cases().front();
  World w(paper_case_world(c));
  const auto ms = paper_case_missions(c);
  SteppingClock hour(std::chrono::hours(1));
  PlanOptions opt;
  opt.clock = &hour;
  const auto p = solve_with(w, ms, opt);
  expect_valid(w, ms, p);
  EXPECT_NE(p.status, PlanStatus::complete);
  ASSERT_FALSE(p.failures.empty());
  for (const auto& f : p.failures) {
    EXPECT_NE(f.reason.find("deadline"), std::string::npos) << f.reason;
    EXPECT_EQ(f.cause, FailureCause::deadline) << "the plan says it ran out of time, not that it cannot be done";
  }
}

// A tiny group budget still gives a valid plan (prioritised rounds and CBS stop, the last resort runs).
TEST(PlanQuality, ATinySearchBudgetStillPlansValid) {
  for (const auto& c : paper_cases()) {
    if (c.instance % 3 != 0) continue;
    World w(paper_case_world(c));
    auto ms = paper_case_missions(c);
    PlanOptions opt;
    opt.group_expansions = 1;
    const auto p = solve_with(w, ms, opt);
    SCOPED_TRACE("case " + std::to_string(c.case_no) + "." + std::to_string(c.instance));
    expect_valid(w, ms, p);
    for (const auto& f : p.failures) EXPECT_FALSE(f.reason.empty());
  }
}

// Above the exhaustive size the greedy allocation is improved by local search for the makespan: never worse
// than greedy alone (on the robots' solo times), shorter on most of these instances, and the plans validate.
TEST(PlanQuality, AllocationGoesByPathNotByStraightLine) {
  // robot ra stands 10 m from the box as the crow flies but 30 m round the U of corridors; rb stands 15 m
  // from it by both. Straight lines would send ra (20 m to the target against 25); paths send rb (25 m
  // against 40), and the distance searches from the box and the target must reach both robots' places
  WorldSpec s;
  s.name = "u-turn";
  s.places = {{"A", "area", {0, 5}, "", "", false},         {"a0", "corridor", {-15, 0}, "A", "", false},
              {"a1", "corridor", {0, 0}, "A", "", false},   {"a2", "corridor", {0, 10}, "A", "", false},
              {"a3", "corridor", {10, 10}, "A", "", false}, {"a4", "corridor", {10, 0}, "A", "", false}};
  s.connections = {{"a0", "a1", 15, false}, {"a1", "a2", 10, false}, {"a2", "a3", 10, false}, {"a3", "a4", 10, false}};
  RobotSpec r;
  r.can_use = {"box"};
  r.name = "ra";
  r.place = "a4";
  s.robots.push_back(r);
  r.name = "rb";
  r.place = "a0";
  s.robots.push_back(r);
  s.objects = {{"box", "box", "a1", "", {}}};
  const World w(s);
  MissionSpec m;
  m.id = "fetch";
  m.type = MissionType::delivery;
  m.object = "box";
  m.target = "a2";
  const auto p = solve(w, {m});
  ASSERT_EQ(p.status, PlanStatus::complete);
  ASSERT_EQ(p.assignment.size(), 1u);
  EXPECT_EQ(p.assignment[0], static_cast<std::int32_t>(w.find_robot("rb")->v));
  EXPECT_TRUE(validate(w, {m}, p).ok());
  // without rb, ra (the place those searches reach last) does it
  s.robots.pop_back();
  const World alone(s);
  const auto q = solve(alone, {m});
  ASSERT_EQ(q.status, PlanStatus::complete) << (q.failures.empty() ? "" : q.failures.front().reason);
  EXPECT_EQ(q.assignment[0], 0);
  // ra drives 40 m, rb 25 m; the same pick-up and drop-off (and a few ms of the planner's margins)
  EXPECT_NEAR(static_cast<double>(q.stats.makespan - p.stats.makespan), 15'000.0, 10.0);
}

TEST(PlanQuality, LocalSearchAllocationIsNeverWorseThanGreedy) {
  std::mt19937_64 rng(41);
  int shorter = 0, n = 0;
  for (int i = 0; i < 12; ++i) {
    GridParams gp;
    gp.stems_x = gp.stems_y = 4 + static_cast<int>(rng() % 3);
    gp.leaves_per_stem = 5;
    gp.robots = 3 + static_cast<int>(rng() % 6);
    gp.objects = 6 + static_cast<int>(rng() % 10);
    gp.chargers = 0;
    gp.seed = rng();
    gp.dead_end_ratio = 0.2;
    gp.speed_min = 0.6;
    gp.speed_max = 1.4;
    const auto spec = grid_world(gp);
    World w(spec);
    auto ms = random_deliveries(w, spec, rng);
    PlanOptions greedy;
    greedy.allocation_local_search = false;
    const auto g = solve_with(w, ms, greedy);
    const auto l = solve_with(w, ms, PlanOptions{});
    SCOPED_TRACE("world " + spec.name);
    expect_valid(w, ms, g);
    expect_valid(w, ms, l);
    if (g.status != PlanStatus::complete || l.status != PlanStatus::complete) continue;
    ++n;
    EXPECT_LE(l.stats.assignment_solo, g.stats.assignment_solo + 50);  // + the epsilons the estimate leaves out
    EXPECT_GE(l.stats.makespan, l.stats.true_lower_bound);
    shorter += l.stats.assignment_solo + 50 < g.stats.assignment_solo ? 1 : 0;
  }
  EXPECT_GE(n, 8);
  EXPECT_GE(shorter, n / 2);
}

// Anytime improvement: in case 3.7 the first plan is 10 s over the bound; another priority order or more
// room finds the short plan (the flat planner's 93.505 s), still hierarchical (fewer places than flat).
TEST(PlanQuality, AnytimeImprovementFindsTheShortPlanOfCase37) {
  for (const auto& c : paper_cases()) {
    if (!(c.case_no == 3 && c.instance == 7)) continue;
    World w(paper_case_world(c));
    const auto ms = paper_case_missions(c);
    // (the deadline never passes: every candidate is tried until the bound is reached)
    const auto f = first_plan(w, ms), a = improved_plan(w, ms);
    expect_valid(w, ms, f);
    expect_valid(w, ms, a);
    EXPECT_EQ(f.stats.improvement_rounds, 0u);
    EXPECT_GT(a.stats.improvement_rounds, 0u);
    EXPECT_GT(static_cast<double>(f.stats.makespan), 1.05 * static_cast<double>(f.stats.true_lower_bound));
    EXPECT_LE(static_cast<double>(a.stats.makespan), 1.001 * static_cast<double>(a.stats.true_lower_bound));
    EXPECT_LT(a.stats.places_fine, 180u);
    EXPECT_EQ(a.status, PlanStatus::complete);
  }
}

// Case 2.4: the best allocation (86.8 s alone) has robots that meet, and every candidate on it ends at
// 93.5 s. The second-best allocation's candidates end at 96.8 s, but large-neighbourhood rounds on it reach
// 90.2 s, within 1.05 x the bound: the rounds run on the best candidate of each of the best allocations,
// not only on the kept plan's.
TEST(PlanQuality, NeighbourhoodRoundsOnAnotherAllocationShortenCase24) {
  int seen = 0;
  for (const auto& c : paper_cases()) {
    if (!(c.case_no == 2 && c.instance == 4)) continue;
    ++seen;
    World w(paper_case_world(c));
    const auto ms = paper_case_missions(c);
    const auto a = improved_plan(w, ms);
    expect_valid(w, ms, a);
    ASSERT_EQ(a.status, PlanStatus::complete);
    EXPECT_LT(a.stats.makespan, 93'505);
    EXPECT_LE(static_cast<double>(a.stats.makespan), 1.05 * static_cast<double>(a.stats.true_lower_bound));
  }
  EXPECT_EQ(seen, 1);
}

// Small dense instances (3 x 3 stems, 4 robots, 3 boxes, dead ends): the first plan's prioritised round
// makes robots wait for the ones planned before them (83.4 s against a bound of 55.5 s). The improvement's
// CBS candidates (CBS first in each group, then every group in one over their stems) find the plan within
// 1.05 x the bound; before them the improvement stopped at 1.255 x.
TEST(PlanQuality, ConflictBasedSearchCandidatesShortenASmallDensePlan) {
  const auto gp = random_grid_params(185, 3, 4, 4, 4);  // fleet-bench quality's smallest class
  World w(grid_world(gp));
  const auto ms = grid_deliveries(w, gp.seed + 1);
  const auto f = first_plan(w, ms), a = improved_plan(w, ms);
  expect_valid(w, ms, f);
  expect_valid(w, ms, a);
  ASSERT_EQ(f.status, PlanStatus::complete);
  ASSERT_EQ(a.status, PlanStatus::complete);
  ASSERT_TRUE(a.stats.true_lower_bound_exact);
  EXPECT_GT(static_cast<double>(f.stats.makespan), 1.2 * static_cast<double>(f.stats.true_lower_bound));
  EXPECT_LE(static_cast<double>(a.stats.makespan), 1.05 * static_cast<double>(a.stats.true_lower_bound));
}

// The true bound adds what no assignment escapes. Seed 25 of the smallest class sends two boxes to one place:
// their drop-offs take turns there, with a move out and a move in between (52.4 s, where the robots alone
// give 40.0 s). Seed 69 of the 5-8 stem class has its one box on a robot's start in a dead end: whoever
// fetches it waits for that robot to leave the dead end and the place before it (63.2 s, alone 49.7 s).
// In seed 940 the short way to box1 passes the place a slow robot starts in: the fast robot reaches that
// place no sooner than the slow one can have left it (62.4 s, alone 55.9 s; the plan is 72.5 s).
// The plans are within 1.01, 1.04 and 1.17 x the bound. And the bound stays a bound: no plan of any
// explicit assignment of seed 25 (256), or of the class's first 30 instances, ends sooner.
TEST(PlanQuality, TheTrueBoundCountsTurnsAtOnePlaceAndRobotsStandingInTheWay) {
  for (const auto& [seed, small, ratio, near] :
       {std::tuple{25u, true, 1.25, 1.01}, std::tuple{69u, false, 1.2, 1.04}, std::tuple{940u, true, 1.1, 1.17}}) {
    const auto gp = small ? random_grid_params(seed, 3, 4, 4, 4) : random_grid_params(seed, 5, 8, 10, 12);
    World w(grid_world(gp));
    const auto ms = grid_deliveries(w, gp.seed + 1);
    SCOPED_TRACE("seed " + std::to_string(seed));
    const auto p = improved_plan(w, ms);
    expect_valid(w, ms, p);
    ASSERT_EQ(p.status, PlanStatus::complete);
    ASSERT_TRUE(p.stats.true_lower_bound_exact);
    EXPECT_GT(static_cast<double>(p.stats.true_lower_bound), ratio * static_cast<double>(p.stats.fleet_bound));
    EXPECT_GE(p.stats.makespan, p.stats.true_lower_bound);
    EXPECT_LE(static_cast<double>(p.stats.makespan), near * static_cast<double>(p.stats.true_lower_bound));
  }
  const auto gp = random_grid_params(25, 3, 4, 4, 4);
  World w(grid_world(gp));
  const auto ms = grid_deliveries(w, gp.seed + 1);
  const auto bound = first_plan(w, ms).stats.true_lower_bound;
  ASSERT_EQ(ms.size(), 4u);
  ASSERT_EQ(w.robot_count(), 4u);
  int complete = 0;
  for (int a = 0; a < 256; ++a) {
    auto given = ms;
    for (int k = 0, code = a; k < 4; ++k, code /= 4)
      given[static_cast<std::size_t>(k)].robot = w.robot(RobotId{static_cast<std::uint32_t>(code % 4)}).name;
    const auto p = first_plan(w, given);
    if (p.status != PlanStatus::complete) continue;
    ++complete;
    EXPECT_GE(p.stats.makespan, bound) << "assignment " << a;
  }
  EXPECT_GT(complete, 100);
  for (std::uint64_t seed = 1; seed <= 30; ++seed) {
    const auto g = random_grid_params(seed, 3, 4, 4, 4);
    World wi(grid_world(g));
    const auto mi = grid_deliveries(wi, g.seed + 1);
    for (const char* planner : {"hierarchical", "flat"}) {
      PlanOptions o;
      o.improve = false;
      const auto p = solve_with(wi, mi, o, planner);
      if (p.status == PlanStatus::complete) {
        EXPECT_GE(p.stats.makespan, p.stats.true_lower_bound) << planner << " seed " << seed;
      }
    }
  }
}

// Seed 194 of the smallest class: robot1 and robot2 deliver to one place, robot2 first. The CBS candidate
// has robot1 wait early, at corridor803, for a drop-off it only reaches later (61.8 s). The large-
// neighbourhood rounds on the kept candidate plan robot1 again among the others' paths: it goes on and waits
// where it has to, at corridor402 (59.2 s, the bound with the turn at the target is 59.15 s). Deterministic:
// the same request gives the same plan.
TEST(PlanQuality, LargeNeighbourhoodRoundsMoveAWaitToWhereItCostsNothing) {
  const auto gp = random_grid_params(194, 3, 4, 4, 4);
  World w(grid_world(gp));
  const auto ms = grid_deliveries(w, gp.seed + 1);
  const auto a = improved_plan(w, ms), b = improved_plan(w, ms);
  expect_valid(w, ms, a);
  ASSERT_EQ(a.status, PlanStatus::complete);
  EXPECT_LE(static_cast<double>(a.stats.makespan), 1.005 * static_cast<double>(a.stats.true_lower_bound));
  EXPECT_LT(a.stats.makespan, 61'760);
  EXPECT_EQ(plan_to_text(w, a.actions), plan_to_text(w, b.actions));
}

// Alone the allocations that plan shortest are often not the first few: their robots take longer alone and
// meet less. Every allocation the exhaustive search keeps gets the whole program of candidates and the
// large-neighbourhood rounds, not only the first plan's. In seed 1078 of the smallest class eight
// assignments are faster alone than one that plans with no wait at all (94.9 s; before, 119.3 s); in 1506
// the second by time alone plans in 49.1 s (before, 56.6 s), in 253 another in 88.6 s (before, 108.6 s).
TEST(PlanQuality, EveryAllocationKeptGetsTheCandidatesNotOnlyTheFirst) {
  for (const auto& [seed, was] : {std::pair<std::uint64_t, Millis>{1078, 119'278}, {1506, 56'561}, {253, 108'577}}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const auto gp = random_grid_params(seed, 3, 4, 4, 4);
    World w(grid_world(gp));
    const auto ms = grid_deliveries(w, gp.seed + 1);
    const auto f = first_plan(w, ms), a = improved_plan(w, ms);
    expect_valid(w, ms, a);
    ASSERT_EQ(a.status, PlanStatus::complete);
    ASSERT_TRUE(a.stats.true_lower_bound_exact);
    EXPECT_LT(a.stats.makespan, was);
    EXPECT_LE(static_cast<double>(a.stats.makespan), 1.2 * static_cast<double>(a.stats.true_lower_bound));
    // the plan's allocation is slower alone than the first plan's
    EXPECT_GT(a.stats.assignment_solo, f.stats.assignment_solo);
  }
}

// Issue 13, item 5: robots in the way are taken back and planned again before anyone gives up. In 787 robot1
// stands on box1, in a corner whose two ways out robot2 and robot3 stand on, and 8 robots share 36 leaves;
// every round failed and all three deliveries were given up. In 325 one delivery was. The local repair, which
// large groups already had, now runs in small groups' rounds too: the first plan makes every delivery.
TEST(PlanQuality, RobotsInTheWayArePlannedAgainBeforeAnyoneGivesUp) {
  for (std::uint64_t seed : {325u, 787u}) {
    const auto gp = random_grid_params(seed, 3, 5, 8, 8);
    World w(grid_world(gp));
    const auto ms = grid_deliveries(w, gp.seed + 1);
    const auto f = first_plan(w, ms);
    SCOPED_TRACE("seed " + std::to_string(seed));
    expect_valid(w, ms, f);
    EXPECT_TRUE(f.failures.empty());
    EXPECT_EQ(f.status, PlanStatus::complete);
    EXPECT_GE(f.stats.makespan, f.stats.true_lower_bound);
  }
}

// Seed 912 of the 5-8 stems class: the search gives up three deliveries (robots box each other in), though
// one robot at a time can do every one of them (two robots step aside first). Those missions are planned
// again after the plan, one per solve from where it leaves everything: nothing is given up, by either
// planner, and the one plan is valid as a whole. Seed 253 of the 3-4 stems class, flat: after the plan two
// robots stand on the one way from box2 to its target, one of them on the target; they are sent aside
// (to dead ends) in the same solve as the delivery.
TEST(PlanQuality, WhatTheSearchGivesUpIsPlannedOneMissionAtATimeAfterThePlan) {
  for (const auto& [seed, sides, planner] :
       {std::tuple{912u, 5, "hierarchical"}, std::tuple{912u, 5, "flat"}, std::tuple{253u, 3, "flat"}}) {
    const auto gp = sides == 5 ? random_grid_params(seed, 5, 8, 10, 12) : random_grid_params(seed, 3, 4, 4, 4);
    World w(grid_world(gp));
    const auto ms = grid_deliveries(w, gp.seed + 1);
    SCOPED_TRACE(std::string(planner) + " seed " + std::to_string(seed));
    FakeClock still;
    PlanOptions o;
    o.clock = &still;
    const auto p = solve_with(w, ms, o, planner);
    expect_valid(w, ms, p);
    EXPECT_TRUE(p.failures.empty()) << p.failures.front().reason;
    EXPECT_EQ(p.status, PlanStatus::complete);
    for (std::size_t i = 0; i < ms.size(); ++i) {
      const bool already_there = w.object(*w.find_object(ms[i].object)).place == ms[i].target;
      if (!already_there) {
        EXPECT_GE(p.assignment[i], 0) << ms[i].id;
      }
    }
  }
}

// Cases 1.5 and 1.7: the groups planned in their own stems end 3.4 s over the bound; the candidate that
// plans every group as one over their stems reaches it, still with fewer places than the flat planner.
TEST(PlanQuality, OneGroupOverTheGroupsStemsReachesTheBoundOfCases15And17) {
  int seen = 0;
  for (const auto& c : paper_cases()) {
    if (!(c.case_no == 1 && (c.instance == 5 || c.instance == 7))) continue;
    ++seen;
    World w(paper_case_world(c));
    const auto ms = paper_case_missions(c);
    const auto f = first_plan(w, ms), a = improved_plan(w, ms);
    SCOPED_TRACE("case 1." + std::to_string(c.instance));
    expect_valid(w, ms, a);
    EXPECT_GT(static_cast<double>(f.stats.makespan), 1.01 * static_cast<double>(f.stats.true_lower_bound));
    EXPECT_LE(static_cast<double>(a.stats.makespan), 1.001 * static_cast<double>(a.stats.true_lower_bound));
    EXPECT_LT(a.stats.places_fine, 180u);
  }
  EXPECT_EQ(seen, 2);
}

// --seed picks the shuffled priority orders the improvement tries: every seed's plan is valid and no longer
// than the first plan, and the same seed gives the same plan.
TEST(PlanQuality, SeedsPickTheNeighbourhoodsAndNeverMakeThePlanLonger) {
  for (const auto& c : paper_cases()) {
    if (c.instance != 4 && c.instance != 7) continue;
    World w(paper_case_world(c));
    const auto ms = paper_case_missions(c);
    PlanOptions first_only;
    first_only.improve = false;
    const auto f = solve_with(w, ms, first_only);
    for (std::uint64_t seed : {1u, 2u, 99u}) {
      FakeClock still;
      PlanOptions o;
      o.seed = seed;
      o.clock = &still;
      const auto p = solve_with(w, ms, o), q = solve_with(w, ms, o);
      SCOPED_TRACE("case " + std::to_string(c.case_no) + "." + std::to_string(c.instance) + " seed " +
                   std::to_string(seed));
      expect_valid(w, ms, p);
      EXPECT_LE(p.stats.makespan, f.stats.makespan);
      EXPECT_LE(p.failures.size(), f.failures.size());
      EXPECT_EQ(p.actions, q.actions);
    }
  }
}
