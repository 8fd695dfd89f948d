// Dispatch that keeps a plan safe when robots run late: the plan's fine actions become an action dependency
// graph (after the temporal-plan execution monitors of Lima et al. and Hönig et al.'s action dependency
// graphs), and an action is released only when every action it depends on has been reported complete:
//  - the robot's own previous action;
//  - for a move into place B, every other robot's move out of B that precedes it in the plan (the robot
//    that must leave B has left it);
//  - for an action on an object (charger, box), the previous use of that object by each other robot.
// Every edge points to an action earlier in (start, index) order, so the graph is acyclic by construction.
// The Dispatcher is a plain state machine over that graph: no threads, no locks (the caller holds one).
#pragma once

#include <fleetd/core/plan.hpp>

#include <cstddef>
#include <optional>
#include <string_view>
#include <vector>

namespace fleetd::server {

struct DependencyGraph {
  std::vector<std::vector<std::size_t>> deps;        // deps[i]: actions that must complete before i starts
  std::vector<std::vector<std::size_t>> dependents;  // the reverse edges
};
[[nodiscard]] DependencyGraph build_dependency_graph(const std::vector<core::Action>& actions);

enum class ActionState { pending, released, started, completed, failed, cancelled };
[[nodiscard]] std::string_view to_string(ActionState s);
[[nodiscard]] std::optional<ActionState> action_state_from_string(std::string_view s);
[[nodiscard]] inline bool is_final(ActionState s) {
  return s == ActionState::completed || s == ActionState::failed || s == ActionState::cancelled;
}

class Dispatcher {
 public:
  /// Why a report was refused (the robot gets an error message; nothing changes).
  enum class Refusal { none, unknown_action, not_yours, out_of_order };

  Dispatcher() = default;
  /// Loads a plan; `states` (one per action, or empty = all pending) resumes one after a restart: actions
  /// that were released or started stay so (the robot gets them again on reconnect).
  void load(std::vector<core::Action> actions, std::vector<ActionState> states, std::size_t robot_count);
  void clear() { load({}, {}, ready_.size()); }

  /// A robot may receive actions (connected, not paused, not lost).
  void set_ready(core::RobotId r, bool ready);
  /// The state of action i as it is known elsewhere (a re-plan carries a running action over into a new
  /// plan and learns its state only when it is installed): its dependents wait for it accordingly.
  void restore(std::size_t i, ActionState s);
  [[nodiscard]] bool ready(core::RobotId r) const { return r.v < ready_.size() && ready_[r.v]; }
  /// Emergency stop: nothing is released while set.
  void set_halted(bool halted) { halted_ = halted; }
  [[nodiscard]] bool halted() const { return halted_; }

  /// Marks every action whose dependencies are complete, and whose robot is ready, released (at most `limit`
  /// of them; the others stay candidates for the next call); returns them in plan order.
  [[nodiscard]] std::vector<std::size_t> release(std::size_t limit = SIZE_MAX);
  /// Some action could be released now (a candidate whose robot is ready).
  [[nodiscard]] bool releasable() const;

  Refusal started(core::RobotId r, std::size_t action);
  Refusal completed(core::RobotId r, std::size_t action);
  Refusal failed(core::RobotId r, std::size_t action);

  /// Cancels every pending and released action (of everyone): the plan is being replaced. Returns the ones
  /// that were released, so their robots are told. Started actions run to their end.
  std::vector<std::size_t> cancel_unstarted();

  [[nodiscard]] const std::vector<core::Action>& actions() const { return actions_; }
  [[nodiscard]] ActionState state(std::size_t i) const { return states_[i]; }
  [[nodiscard]] const std::vector<ActionState>& states() const { return states_; }
  [[nodiscard]] const DependencyGraph& graph() const { return graph_; }
  /// Released or started actions of robot r (what a reconnecting robot is given back).
  [[nodiscard]] std::vector<std::size_t> in_flight(core::RobotId r) const;
  /// Robot r's actions in (start, index) order.
  [[nodiscard]] const std::vector<std::size_t>& of_robot(core::RobotId r) const;
  /// Robot r has an action that is not final.
  [[nodiscard]] bool has_open(core::RobotId r) const;
  /// The robot's action that is released or started, if any (at most one: own-previous edges).
  [[nodiscard]] std::optional<std::size_t> current(core::RobotId r) const;
  /// Nothing left to do or wait for: every action completed, failed or cancelled.
  [[nodiscard]] bool finished() const { return open_ == 0; }
  [[nodiscard]] bool empty() const { return actions_.empty(); }

 private:
  Refusal report(core::RobotId r, std::size_t action, ActionState to);
  std::vector<core::Action> actions_;
  std::vector<ActionState> states_;
  std::vector<std::size_t> waiting_;  // per action: deps not yet completed
  DependencyGraph graph_;
  std::vector<char> ready_;
  bool halted_ = false;
  std::size_t open_ = 0;
  // per robot: its actions in (start, index) order; candidates: pending actions with nothing left to wait
  // for, whose robot may not be ready yet (release() looks at these only, not at every action)
  std::vector<std::vector<std::size_t>> by_robot_;
  std::vector<std::size_t> candidates_;
};

}  // namespace fleetd::server
