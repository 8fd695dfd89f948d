// A plan: timed actions per robot at the coarse (stem) and fine (leaf) level, the robot groups,
// and the statistics the paper's Table 5 reports.
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/types.hpp>

#include <string>
#include <string_view>
#include <vector>

namespace fleetd::core {

enum class ActionType {
  // fine level (leaf places)
  goto_place,
  pick_up,
  drop_off,
  charge,
  surveil,
  meet,
  guide,
  visit,
  // coarse level (stem places)
  move,
  move_same,
  take,
  give,
  // mission-complete marker (the paper's delivery_complete; 1 ms)
  complete,
};
[[nodiscard]] std::string_view to_string(ActionType t);
[[nodiscard]] bool is_move(ActionType t);

struct Action {
  RobotId robot;
  ActionType type = ActionType::goto_place;
  PlaceId from;     // moves: where from; others: invalid
  PlaceId place;    // moves: where to; others: where it happens
  ObjectId object;  // pick_up/drop_off/charge/take/give; invalid otherwise
  Millis start = 0;
  Millis duration = 0;
  std::int32_t mission = -1;  // index into the request's missions, -1 for pure moves
  [[nodiscard]] Millis end() const { return start + duration; }
  bool operator==(const Action&) const = default;
};

struct StageTimes {
  double goals_ms = 0, allocation_ms = 0, coarse_ms = 0, grouping_ms = 0, fine_ms = 0, merge_ms = 0, total_ms = 0;
};

struct PlanStats {
  std::size_t places_coarse = 0;  // stem places in the coarse problem
  std::size_t places_fine = 0;    // leaf places in the fine problems (sum over groups' sub-maps, distinct)
  Millis makespan = 0;            // end of the last action
  Millis total_duration = 0;      // sum over robots of the end of their last action
  /// Max over robots of the best time alone for the missions fleetd gave it: the fine planner's overhead
  /// over fleetd's own allocation, not a bound of the problem (a better assignment can be below it).
  /// Written as `lower_bound_s` (its old name, kept) and `assignment_solo_s` in plan JSON.
  Millis assignment_solo = 0;
  /// A lower bound of the problem, independent of fleetd's choices: no valid plan of the missions that can
  /// be done ends sooner (docs/planner.md, "Bounds"). `true_lower_bound_s` in plan JSON.
  Millis true_lower_bound = 0;
  /// The exhaustive search over every assignment and order ran: the bound includes the best of them, robots
  /// alone, with drop-offs at one place taking turns (docs/planner.md, "Bounds").
  bool true_lower_bound_exact = false;
  /// That search's best makespan with the robots alone and no turns (the plain brute-force fleet bound);
  /// 0 where it did not run. `fleet_bound_s` in plan JSON.
  Millis fleet_bound = 0;
  StageTimes times;                    // of the plan kept; total_ms is the whole solve, improvement included
  double first_plan_ms = 0;            // the first valid plan (deterministic budgets), before any improvement
  std::size_t improvement_rounds = 0;  // candidate plans tried after the first (anytime improvement)
  std::size_t fine_expansions = 0;     // search effort, for benchmarks
  std::size_t search_expansions = 0;   // every fine search of the solve, failed and improvement ones included
  std::size_t merge_rounds = 0;        // times groups had to be merged and re-planned
};

enum class PlanStatus {
  complete,  // every mission planned
  partial,   // some missions failed (see failures), the rest are planned
  failed,    // nothing could be planned
};
[[nodiscard]] std::string_view to_string(PlanStatus s);

struct Plan {
  PlanStatus status = PlanStatus::complete;
  std::vector<Action> coarse;   // stem-level actions, sorted by (start, robot)
  std::vector<Action> actions;  // leaf-level actions, sorted by (start, robot)
  std::vector<std::vector<RobotId>> groups;
  std::vector<std::int32_t> assignment;  // mission index -> robot index, -1 if failed
  std::vector<MissionFailure> failures;
  PlanStats stats;
};

/// The order a plan lists its actions in: by start, then by robot.
[[nodiscard]] bool by_start_then_robot(const Action& a, const Action& b);
/// A plan put together from several (merged, or with actions appended): `base`'s stats, with the makespan
/// and total duration of the whole actions, and the status its failures and assignment give.
void summarise_merged(Plan& p, const PlanStats& base);

}  // namespace fleetd::core
