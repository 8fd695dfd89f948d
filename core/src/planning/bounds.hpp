// A lower bound of the makespan of the problem itself, independent of fleetd's allocation and fine plans:
// no valid plan of these tasks by these robots ends sooner. Internal to core (PlanStats reports it).
#pragma once

#include "tuning.hpp"

#include <fleetd/core/mission.hpp>
#include <fleetd/core/world.hpp>

#include <cstddef>
#include <vector>

namespace fleetd::core::planning {

/// One task to bound: its steps, the robots that can do it (can_reach checked), and whether it is a goto
/// (which ends a robot's sequence).
struct BoundTask {
  const Task* task = nullptr;
  std::vector<RobotId> capable;
  bool go_to = false;
};

/// Every part is a lower bound on its own; `value` is their maximum. Times are the robots' travel over
/// shortest routes (each connection rounded as the validator rounds it) and their action times, with no
/// epsilon and no completion marker, so the bound holds for any plan the validator accepts.
struct ProblemBound {
  Millis value = 0;
  Millis lone = 0;     // (a) max over tasks of the fastest capable robot's time alone for it, from its start
  Millis work = 0;     // (b) total minimal work (approach + the task's own legs and actions) / robots
  Millis flow = 0;     // (c) smallest M at which that work fits robots of capacity M, each task only on
                       //     robots that can finish it alone by M (a fractional assignment, by max-flow)
  Millis turns = 0;    // (d) deliveries to one place take turns: their drop-offs one after another, with a
                       //     robot's move out and the next one's move in between (each drop-off's earliest
                       //     start by its fastest robot alone)
  Millis fleet = 0;    // the exact fleet bound: the best assignment and order, robots alone (0: not computed)
  bool exact = false;  // the exhaustive search ran: value includes the best assignment and order, robots
                       // alone except that drop-offs at one place take turns as in (d)
};

/// `from_rest`: every robot stands in its world place from t = 0 (no committed work before the plan); then
/// a robot's arrival in a place another robot stands in waits for that robot to make room (small problems).
/// `exact_limit`: the exhaustive search runs when tasks! x robots^tasks is at most this.
[[nodiscard]] ProblemBound problem_bound(const World& w, const std::vector<BoundTask>& tasks, bool from_rest = true,
                                         double exact_limit = tuning::kBoundExhaustiveCombos);

}  // namespace fleetd::core::planning
