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
  std::string problem;  // problem file text
};

/// Coarse problem over stem places with all robots; fine problems, one per group of `plan`, over that
/// group's sub-map; and the flat problem over every leaf with every robot.
[[nodiscard]] PddlProblem coarse_pddl(const World& world, const std::vector<MissionSpec>& missions);
[[nodiscard]] std::vector<PddlProblem> fine_pddl(const World& world, const std::vector<MissionSpec>& missions,
                                                 const Plan& plan);
[[nodiscard]] PddlProblem flat_pddl(const World& world, const std::vector<MissionSpec>& missions);

}  // namespace fleetd::core
