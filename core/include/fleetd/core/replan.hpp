// The re-planning policy of the seed paper (Section 3.2.2, Figure 8; Table 6): when a robot reports trouble
// during execution, classify it and re-plan only what must be re-planned, from the current state.
//   blocked path  (a connection or a place is blocked): block it in the map and re-plan the failed robot's
//                 group (Plan::groups); every other group keeps its remaining plan, passed to the planner
//                 as PlanRequest::fixed.
//   breakdown     (the robot says so, or it is lost: no heartbeat): take the robot out of service, leave
//                 what it carried where it stopped, and re-plan the whole fleet with the remaining robots.
// Several reports at once give one re-plan (a breakdown among them makes it a fleet re-plan).
//
// One component with one job: it takes the state, returns a ReplanOutcome, and changes nothing itself (the
// caller persists the world changes and records the event). Pure C++, no threads of its own: the planner
// runs on the executor it is given. The rules and the state model are documented in docs/replanning.md.
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/validator.hpp>
#include <fleetd/core/world.hpp>

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fleetd::core {

// ---- the effects of actions on the plain world (one copy of the rules: re-planning and the server's
// execution both use these)

/// The effect of a finished fine action: a goto moves the robot, a pick-up puts the object in its hands, a
/// drop-off puts it down where the robot is. `w` names the ids; elements are found by name in `s`.
void apply_effect(WorldSpec& s, const World& w, const Action& a);
/// The opposite of apply_effect (the world before `a` happened).
void undo_effect(WorldSpec& s, const World& w, const Action& a);

// ---- what robots report

enum class ReportKind {
  blocked_connection,  // `from`-`to` cannot be passed
  blocked_place,       // `place` cannot be entered
  breakdown,           // the robot cannot go on; `place` (optional): where it stopped
  lost,                // no heartbeat within the configured time; `place` (optional): last known place
  operator_request,    // an operator asks for a fleet re-plan
  mission_cancelled,   // an operator cancelled `mission`: its robot's group is re-planned without it
};
[[nodiscard]] std::string_view to_string(ReportKind k);
[[nodiscard]] std::optional<ReportKind> report_kind_from_string(std::string_view s);

struct FailureReport {
  ReportKind kind = ReportKind::blocked_connection;
  std::string robot;     // who reports, or who is lost (empty for operator_request, and for an operator's block)
  std::string from, to;  // blocked_connection
  std::string place;     // blocked_place: the place; breakdown / lost: where the robot is (optional)
  std::optional<Millis> expires_in;  // blocked_*: the block lifts after this many ms (the caller unblocks)
  std::string mission = {};          // mission_cancelled: its id
};

/// The classification of a batch of reports. A breakdown dominates: it needs the whole fleet. `cancelled`
/// (a mission was cancelled) re-plans a group like a block; `arrival` is ReplanPolicy::add_missions.
enum class Trouble { blocked, breakdown, requested, cancelled, arrival };
[[nodiscard]] std::string_view to_string(Trouble t);
/// `incremental`: new missions planned into the plan in execution, which stays as it is (add_missions).
enum class ReplanScope { group, fleet, incremental };
[[nodiscard]] std::string_view to_string(ReplanScope s);

// ---- the execution state at time `now`

/// How far one robot is in its part of the plan. Its actions are the plan's fine actions of that robot in
/// start order; the first `completed` are done; with `in_progress` the next one is running.
struct RobotProgress {
  std::string robot;
  std::size_t completed = 0;
  bool in_progress = false;
  std::optional<Millis> started;  // when the running action really started (plan timeline); default as planned
  std::string place;              // optional: where the robot says it is; must agree with the plan
};

/// Robots not listed have done nothing yet. `now` is on the plan's timeline (ms since the plan's t = 0).
struct ExecutionState {
  Millis now = 0;
  std::vector<RobotProgress> robots;
};

/// The state if the plan ran exactly on time: actions that ended by `now` are completed, one that started
/// and has not ended is in progress.
[[nodiscard]] ExecutionState nominal_state(const World& world, const Plan& plan, Millis now);

// ---- the outcome

/// A change to the semantic map that the caller persists.
struct WorldChange {
  enum class Kind { block_connection, block_place, robot_out_of_service, robot_lost, object_left };
  Kind kind = Kind::block_connection;
  std::string from, to;  // block_connection
  std::string place;     // block_place; robot_*: where it stays; object_left: where the object now is
  std::string robot;     // robot_*; object_left: who carried it; block_place: the lost robot that may be there
  std::string object;    // object_left
  std::optional<Millis> expires_in;  // block_*
  bool operator==(const WorldChange&) const = default;
};
[[nodiscard]] std::string_view to_string(WorldChange::Kind k);

enum class ReplanStatus {
  replanned,  // `plan` is the new plan (it may list mission failures)
  rejected,   // the reports or the state do not fit the plan (see `reason`); nothing changes
  failed,     // a new plan was made but did not pass the validator (see `check`); do not dispatch it
};
[[nodiscard]] std::string_view to_string(ReplanStatus s);

struct ReplanTimes {
  double state_ms = 0;    // state at now, world changes, scope, the planning request
  double coarse_ms = 0;   // the planner's goal generation, allocation, coarse plan and grouping
  double fine_ms = 0;     // the planner's fine plans and its own merge and validation
  double planner_ms = 0;  // the planner's solve call as a whole
  double merge_ms = 0;    // merging kept and new actions, and validating the merged plan
  double total_ms = 0;    // the whole replan() call
};

struct ReplanOutcome {
  ReplanStatus status = ReplanStatus::rejected;
  std::string reason;  // one line for people: why this scope, or why rejected/failed
  Trouble trouble = Trouble::blocked;
  ReplanScope scope = ReplanScope::group;
  bool escalated = false;  // a group re-plan was widened to the fleet, or arrivals to every robot (see reason)
  std::vector<std::string> troubled_robots;     // reporters, in world order
  std::vector<std::string> replanned_robots;    // robots given new actions, in world order
  std::vector<std::string> completed_missions;  // ids, done before `now`
  std::vector<WorldChange> changes;
  /// The world the new plan starts from: robots and objects where they are when their running actions end,
  /// with the changes applied. `validate(World(world), missions, plan)` holds.
  WorldSpec world;
  /// The missions not yet completed; `plan`'s mission indices and assignment refer to this list.
  std::vector<MissionSpec> missions;
  /// The merged plan on the new timeline (t = 0 is `now`): kept groups' remaining actions and the
  /// re-planned robots' new actions. Actions already running are not in it; see `running`.
  Plan plan;
  /// The actions running at `now`, each kept until it ends, with start relative to now (negative).
  std::vector<Action> running;
  /// When the re-planned robots start their new actions (the end of their running actions, new timeline).
  Millis epoch = 0;
  /// The validator's verdict on the merged plan with the running actions (validate_with_running).
  ValidationResult check;
  ReplanTimes times;
  /// add_missions: new missions left out of this plan because the plan in execution still moves their
  /// object (they can be planned once that delivery is done); ids, in arrival order.
  std::vector<std::string> deferred;
  /// add_missions under the commitment horizon (ArrivalOptions::horizon_ms): new missions that no robot free
  /// within it took this time; planned again when work completes. Ids, in arrival order.
  std::vector<std::string> waiting;
};

/// Checks a plan that starts while some actions are still running: `start` is the world when the running
/// actions have ended (ReplanOutcome::world), `running` their actions with starts relative to the plan's
/// t = 0 (negative). The running actions are put back into the plan on a timeline that starts with the
/// earliest of them, on a world where they have not happened yet, and the validator checks it all.
[[nodiscard]] ValidationResult validate_with_running(const World& start, const std::vector<MissionSpec>& missions,
                                                     const Plan& plan, const std::vector<Action>& running);

/// The outcome as an event record: names, numbers and strings only (api maps it to JSON 1:1).
struct ReplanEvent {
  std::string status, trouble, scope, reason;
  bool escalated = false;
  bool valid = false;
  std::vector<std::string> troubled_robots, replanned_robots, failed_missions, completed_missions;
  struct Change {
    std::string kind, from, to, place, robot, object;
    std::optional<Millis> expires_in;
  };
  std::vector<Change> changes;
  Millis epoch = 0, makespan = 0;
  ReplanTimes times;
};
[[nodiscard]] ReplanEvent to_event(const ReplanOutcome& outcome);

// ---- the policy

/// Re-planning is latency-critical (robots wait for it), so its solves plan the first plan only, without
/// the true lower bound.
inline PlanOptions first_plan_only() {
  PlanOptions o;
  o.improve = false;
  o.true_bound = false;
  return o;
}

struct ReplanOptions {
  /// options of the planner's solve; no anytime improvement and no true bound by default
  PlanOptions plan = first_plan_only();
  bool always_fleet = false;  // re-plan every robot whatever the trouble (the paper's "previous method")
  /// When a group re-plan cannot plan a mission the group had planned, or its merged plan does not validate,
  /// re-plan the fleet instead.
  bool escalate = true;
  /// A broken robot still stands in its place, so an object it carried is fetched from the places next to it.
  /// Off: only from the place itself (which the broken robot blocks, so the mission fails).
  bool fetch_from_neighbours = true;
};

/// How missions that arrive during execution are planned into it (ReplanPolicy::add_missions).
struct ArrivalOptions {
  /// Robots considered per new mission: those that can be at its first place soonest (when their committed
  /// work ends, plus the straight-line drive from where it leaves them). When the missions cannot all be
  /// planned with these, every available robot is tried. 0: every available robot at once.
  std::size_t candidates = 6;
  /// The commitment horizon (ms, 0: none, every robot's whole remaining plan is committed and a new mission
  /// goes to the robot that can start it soonest): a robot takes new work only when its committed work ends
  /// within it, one new mission per robot per call, the nearest first; the others come back in `waiting`.
  /// A mission that names its robot is planned at once.
  Millis horizon_ms = 0;
  /// Per arrival (same order; may be empty): how long it has waited since it was submitted, in ms. Under the
  /// horizon a mission that has waited goes before a nearer one (ReplanPolicy: kHorizonAgeWeight).
  std::vector<Millis> waited_ms;
  /// Robots that may not take new work (not connected, lost), unless a mission names them.
  std::vector<std::string> unavailable;
};

/// The inputs of one re-plan. The pointers must stay valid for the call.
struct ReplanInput {
  const World* world = nullptr;                        // the world the plan was made for (its t = 0)
  const Plan* plan = nullptr;                          // fine actions on the plan's timeline
  const std::vector<MissionSpec>* missions = nullptr;  // the plan's missions (its mission indices)
  ExecutionState state;
  std::vector<FailureReport> reports;
};

/// Not copyable; holds the planner it re-plans with. Not for use from two threads at once.
class ReplanPolicy {
 public:
  explicit ReplanPolicy(std::unique_ptr<Planner> planner, ReplanOptions options = {});
  ReplanPolicy(const ReplanPolicy&) = delete;
  ReplanPolicy& operator=(const ReplanPolicy&) = delete;

  [[nodiscard]] const ReplanOptions& options() const { return options_; }
  /// Classifies the reports, chooses the scope, and re-plans. Expected outcomes (bad reports, a plan that
  /// cannot be made) come back as a status; a null pointer in `input` throws std::invalid_argument.
  [[nodiscard]] ReplanOutcome replan(const ReplanInput& input, Executor& executor);
  /// Continuous operation: plans `arrivals` into the plan in execution. Nothing of that plan changes (every
  /// robot keeps its remaining actions, which are fixed reservations for the new ones); each robot is free
  /// for new work when its committed work ends, where that work leaves it. `input.reports` is not read. The
  /// outcome has scope `incremental`, the merged plan (remaining + new actions) and its validator verdict;
  /// new missions whose object the plan still moves come back in `deferred`.
  [[nodiscard]] ReplanOutcome add_missions(const ReplanInput& input, const std::vector<MissionSpec>& arrivals,
                                           const ArrivalOptions& arrival, Executor& executor);

 private:
  std::unique_ptr<Planner> planner_;
  ReplanOptions options_;
};

}  // namespace fleetd::core
