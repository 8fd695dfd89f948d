// The rows fleetd keeps besides the world: missions with their lifecycle, plans with their actions and
// execution state, and the event log. Records hold names, never core's typed indices, so a stored plan still
// means the same thing after the world has been re-imported or re-ordered.
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/world.hpp>

#include <array>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace fleetd::storage {

/// A mission's lifecycle states (the schema's CHECK accepts exactly these).
inline constexpr std::array<std::string_view, 7> kMissionStatuses{"queued",    "planning", "planned",  "executing",
                                                                  "completed", "failed",   "cancelled"};
/// An action's execution states in plan_actions.
inline constexpr std::array<std::string_view, 6> kActionStates{"pending",   "released", "started",
                                                               "completed", "failed",   "cancelled"};
[[nodiscard]] bool is_mission_status(std::string_view s);
[[nodiscard]] bool is_action_state(std::string_view s);

struct MissionRecord {
  core::MissionSpec spec;
  std::string status = "queued";
  std::string reason;              // why it failed or was cancelled; "" otherwise
  std::int64_t created_at_ms = 0;  // Unix epoch milliseconds
  std::int64_t updated_at_ms = 0;
  bool operator==(const MissionRecord&) const = default;
};

/// Every field is optional; set fields are ANDed. `robot` matches the mission's required robot (spec.robot).
/// A status change applied together with other writes (see Store::save_plan).
struct MissionStatusUpdate {
  std::string id;
  std::string status;
  std::string reason;
};

struct MissionFilter {
  std::optional<std::string> status;
  std::optional<std::string> robot;
  std::optional<core::MissionType> type;
};

struct MissionPage {
  std::vector<MissionRecord> missions;  // oldest first (created_at, then insertion order)
  std::int64_t total = 0;               // rows matching the filter, ignoring limit/offset
};

/// One timed action, by names. `place`/`from_place`/`object`/`mission` are "" where the action has none.
struct ActionRecord {
  std::int64_t seq = 0;  // index in the plan's leaf-level action list (the dispatcher's handle)
  std::string robot;
  core::ActionType type = core::ActionType::goto_place;
  std::string from_place;
  std::string place;
  std::string object;
  core::Millis start_ms = 0;
  core::Millis duration_ms = 0;
  std::string mission;            // the mission id this action serves
  std::string state = "pending";  // kActionStates; coarse actions are never dispatched and stay "pending"
  bool operator==(const ActionRecord&) const = default;
};

struct PlanRecord {
  std::int64_t id = 0;  // assigned by Store::save_plan; ignored on input
  std::int64_t created_at_ms = 0;
  core::PlanStatus status = core::PlanStatus::complete;
  std::vector<ActionRecord> actions;             // leaf level, what the dispatcher releases (seq = index)
  std::vector<ActionRecord> coarse;              // stem level, for display
  std::vector<std::vector<std::string>> groups;  // robot names per group
  std::vector<std::string> missions;             // the request's mission ids, in the order the planner indexed them
  std::vector<std::string> assignment;           // robot per entry of `missions`; "" if that mission failed
  std::vector<core::MissionFailure> failures;
  core::PlanStats stats;
  std::optional<std::string> pddl;            // the problem text, when kept for debugging
  std::optional<std::int64_t> superseded_by;  // the plan that replaced this one; none for the current plan
};

/// A plan without its actions, for history listings.
struct PlanSummary {
  std::int64_t id = 0;
  std::int64_t created_at_ms = 0;
  core::PlanStatus status = core::PlanStatus::complete;
  core::PlanStats stats;
  std::size_t action_count = 0;
  std::optional<std::int64_t> superseded_by;
};

struct PlanPage {
  std::vector<PlanSummary> plans;  // newest first
  std::int64_t total = 0;
};

/// An event to append (its seq and time are the store's).
struct NewEvent {
  std::string kind;
  std::string payload;  // JSON text
};

struct EventRecord {
  std::int64_t seq = 0;  // strictly increasing, never reused
  std::int64_t at_ms = 0;
  std::string kind;
  std::string payload;  // JSON text
  bool operator==(const EventRecord&) const = default;
};

/// A record that does not fit the world it is resolved against (a stored plan naming a robot that is gone).
class RecordError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// core::Plan (indices into `world` and into `missions`) -> a record by names. Fields the plan lacks
/// (id, created_at_ms, pddl, superseded_by) are left default.
[[nodiscard]] PlanRecord to_record(const core::World& world, const core::Plan& plan,
                                   const std::vector<core::MissionSpec>& missions);
/// The reverse, resolving names against `world` and mission ids against `missions` (e.g. to resume the
/// current plan after a restart). Throws RecordError naming the first element that does not resolve.
[[nodiscard]] core::Plan to_plan(const core::World& world, const PlanRecord& record,
                                 const std::vector<core::MissionSpec>& missions);

[[nodiscard]] std::optional<core::ActionType> action_type_from_string(std::string_view s);
[[nodiscard]] std::optional<core::PlanStatus> plan_status_from_string(std::string_view s);

}  // namespace fleetd::storage
