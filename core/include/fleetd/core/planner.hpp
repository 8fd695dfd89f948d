// The planning API, split as OMPL splits it: the request (world, missions, options), a planner with one
// `solve` call, and a status for the expected outcomes. Two implementations: the paper's hierarchical
// planner (coarse over stems, group, fine per group in parallel) and the flat baseline (one fine plan over
// every leaf with every robot).
#pragma once

#include <fleetd/core/clock.hpp>
#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/world.hpp>

#include <functional>
#include <memory>
#include <string_view>
#include <vector>

namespace fleetd::core {

/// Runs a batch of independent jobs and returns when all are done. core owns no threads: the server
/// hands in its worker pool, tests and the CLI the inline executor.
class Executor {
 public:
  virtual ~Executor() = default;
  virtual void run_all(std::vector<std::function<void()>>& jobs) = 0;
};

class InlineExecutor final : public Executor {
 public:
  void run_all(std::vector<std::function<void()>>& jobs) override {
    for (auto& j : jobs) j();
  }
};

/// An action of an earlier plan that is fixed (running, or belonging to a group that is not re-planned).
/// Re-planning treats these as reservations the new plan must respect.
struct Commitment {
  std::vector<Action> actions;  // fine actions of robots that are not re-planned, on the new timeline
};

/// The first plan depends only on the request: its search is bounded by counts (expansions, rounds, CBS
/// nodes), never by the machine's speed. The wall-clock deadline stops the improvement after it, and stops
/// the first plan only as a last guard (then the missions left fail with the reason).
struct PlanOptions {
  std::uint64_t seed = 1;                // picks the neighbourhoods of the improvement phase
  Millis epsilon = 1;                    // separation between dependent actions (PDDL2.1's epsilon, as in the paper)
  std::size_t max_expansions = 200'000;  // per robot search, a guard against pathological inputs
  /// Per group, the expansions after which prioritised rounds and CBS stop trying (the last-resort round,
  /// in which a robot that finds no route gives up its missions, still runs).
  std::size_t group_expansions = 4'000'000;
  Millis deadline_ms = 10'000;        // wall-clock end of the improvement phase, and the last guard of the solve
  bool emit_complete_markers = true;  // the paper's delivery_complete lines
  /// Above the exhaustive size, improve the greedy allocation by local search (relocate, swap). Off: the
  /// allocation of fleetd before issue 13 (for comparisons: `fleet-bench quality`).
  bool allocation_local_search = true;
  /// After the first plan, try other candidates while the deadline allows (docs/planner.md, "Anytime
  /// improvement"); off: the first plan only.
  bool improve = true;
  /// Compute PlanStats::true_lower_bound (~0.1 ms on the paper's cases); re-planning leaves it out.
  bool true_bound = true;
  /// Set (by another thread) to stop the solve: the search stops at its next check and the missions not
  /// planned yet fail with "planning was cancelled". Null: never.
  const std::atomic<bool>* cancel = nullptr;
  /// Where the planner reads the time (stage times, the deadline). Null: the machine's clock.
  const Clock* clock = nullptr;
};

struct PlanRequest {
  const World* world = nullptr;
  std::vector<MissionSpec> missions;
  /// Robots to plan (empty = every available robot). Others are parked where they are, or follow `fixed`.
  std::vector<RobotId> robots;
  /// Actions that must stay as they are (other groups' plans when one group is re-planned).
  std::vector<Action> fixed;
  /// Continuous operation (ReplanPolicy::add_missions): per world robot, when it is free. A robot listed in
  /// `robots` may have fixed actions too: they are its committed work, which ends by this time, and the world
  /// gives the place and objects as that work leaves them. Its new actions start at or after this time.
  /// Empty: every robot is free at t = 0, and the plan is valid on its own. Given (with fixed actions), the
  /// world is the one after the committed work and the plan is valid only after it, so the planner leaves the
  /// check of the merge to its caller (add_missions does it).
  std::vector<Millis> ready_at;
  PlanOptions options;
};

class Planner {
 public:
  virtual ~Planner() = default;
  Planner() = default;
  Planner(const Planner&) = delete;
  Planner& operator=(const Planner&) = delete;
  [[nodiscard]] virtual std::string_view name() const = 0;
  /// Never returns an invalid plan: missions that cannot be planned are listed in Plan::failures.
  [[nodiscard]] virtual Plan solve(const PlanRequest& request, Executor& executor) = 0;
};

[[nodiscard]] std::unique_ptr<Planner> make_hierarchical_planner();
[[nodiscard]] std::unique_ptr<Planner> make_flat_planner();
[[nodiscard]] std::unique_ptr<Planner> make_planner(std::string_view name);  // "hierarchical" | "flat"

}  // namespace fleetd::core
