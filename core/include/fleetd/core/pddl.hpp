// PDDL text: the paper's plan format, `0.000: (goto_place robot1 corridor1802 corridor1803) [3.340]`, its
// parser, and PDDL2.1 domain/problem files (coarse, fine per group, flat) in the subset POPF and OPTIC
// parse (a `free` predicate per place instead of `forall` over robots).
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/world.hpp>

#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace fleetd::core {

/// One line per action, sorted by start time: `S.SSS: (name args...) [D.DDD]`.
[[nodiscard]] std::string plan_to_text(const World& world, const std::vector<Action>& actions);

class PlanParseError : public std::runtime_error {
 public:
  PlanParseError(std::size_t line, const std::string& message)
      : std::runtime_error("line " + std::to_string(line) + ": " + message), line_(line) {}
  [[nodiscard]] std::size_t line() const { return line_; }

 private:
  std::size_t line_;
};

/// Parses plan text back into actions (fine and coarse action names). Mission indices are recovered for
/// pick_up/drop_off/charge/... by matching `missions`. Throws PlanParseError naming the line.
[[nodiscard]] std::vector<Action> plan_from_text(const World& world, const std::vector<MissionSpec>& missions,
                                                 std::string_view text);

struct PddlProblem {
  std::string name;     // "coarse", "fine-group-1", "flat"
  std::string domain;   // domain file text
  std::string problem;  // problem file text; empty when there is no goal (POPF cannot parse `(:goal (and ))`)
  std::string note;     // why `problem` is empty: "no goal: ..."
};

/// Coarse problem over stem places with all robots; fine problems, one per group of `plan`, over that
/// group's sub-map (robots of other groups in it leave and enter at `plan`'s times: timed initial literals);
/// and the flat problem over every leaf with every robot. A problem without a goal has an empty `problem`
/// and a `note` instead.
[[nodiscard]] PddlProblem coarse_pddl(const World& world, const std::vector<MissionSpec>& missions);
[[nodiscard]] std::vector<PddlProblem> fine_pddl(const World& world, const std::vector<MissionSpec>& missions,
                                                 const Plan& plan);
[[nodiscard]] PddlProblem flat_pddl(const World& world, const std::vector<MissionSpec>& missions);

/// fleetd's coarse plan in the coarse problem's own time model, so that VAL can check it against
/// coarse_pddl's files: each robot's `plan.coarse` actions in their order (a charger's take and give become
/// one `charge`; a `visit` where its fine plan surveils, visits, meets or guides), timed with the problem's
/// stem-centre distances and take/give/charge times, one epsilon (1 ms) apart, with a `delivery_complete`
/// marker after each give that delivers; `move` or `move_same` by the stem's occupants at the new start.
/// plan.coarse itself keeps the coarse planner's times (leaf hops, pick-up and drop-off times).
[[nodiscard]] std::vector<Action> coarse_pddl_plan(const World& world, const std::vector<MissionSpec>& missions,
                                                   const Plan& plan);

}  // namespace fleetd::core
