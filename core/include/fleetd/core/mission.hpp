// Missions (the paper's mission level, Table 3) and their decomposition into per-robot step lists.
// The JSON form is documented in docs/mission-format.md; this is its plain C++ shape.
#pragma once

#include <fleetd/core/types.hpp>
#include <fleetd/core/world.hpp>

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fleetd::core {

enum class MissionType { delivery, guidance, surveillance, patrol, charging, go_to };
[[nodiscard]] std::string_view to_string(MissionType t);
[[nodiscard]] std::optional<MissionType> mission_type_from_string(std::string_view s);

struct MissionSpec {
  std::string id;  // unique within a request
  MissionType type = MissionType::delivery;
  std::string robot;  // optional: the robot that must do it
  int priority = 0;   // higher is planned first
  // delivery: object -> target
  std::string object;
  std::string target;
  // guidance: meet the person at `from`, lead to `to`
  std::string from;
  std::string to;
  // surveillance: stay at `place` for duration_ms; charging: charge for duration_ms; go_to ("goto"): park at `place`
  std::string place;
  Millis duration_ms = 0;
  // patrol: visit `places` in order, `rounds` times
  std::vector<std::string> places;
  int rounds = 1;
  bool operator==(const MissionSpec&) const = default;
};

/// Missions submitted together. A mission with an empty id is given one by the server. `listed`: they came
/// as a list, and errors name a mission's fields as missions[i].field; one bare mission's fields are named bare.
struct MissionSubmission {
  std::vector<MissionSpec> missions;
  bool listed = true;
};

/// What a robot does at the end of a step (fine-level action types, plus the mission-complete markers).
enum class StepAction { none, pick_up, drop_off, charge, surveil, meet, guide, visit };
[[nodiscard]] std::string_view to_string(StepAction a);

/// One place where a step can be done, and the object used there (invalid for none).
struct Spot {
  PlaceId place;
  ObjectId object;
  bool operator==(const Spot&) const = default;
};

/// Reach one of `spots`, then do `action` there for `duration` ms. Alternatives (e.g. two chargers)
/// are chosen by the planner: the one that completes first.
struct Step {
  std::vector<Spot> spots;
  StepAction action = StepAction::none;
  Millis duration = 0;  // for pick_up/drop_off: the robot's action time, filled in per robot
  bool operator==(const Step&) const = default;
};

/// A mission made concrete against a world: the steps, and the robots that could do it.
struct Task {
  std::size_t mission = 0;       // index into the request's missions
  std::vector<Step> steps;       // the robot-independent steps (durations of pick_up/drop_off are per robot)
  std::vector<RobotId> capable;  // robots that satisfy canGoThrough / canUse for every step
  ObjectId carried;              // delivery: the object moved; invalid otherwise
};

/// Why a mission is not planned, as a value a program can act on (the reason says it in words).
enum class FailureCause {
  invalid,     // the mission itself is wrong (an unknown element, a value out of range, an id twice)
  infeasible,  // the site as it is cannot do it: no available robot can reach or do it (seen without search)
  no_route,    // the search found no conflict-free route among the other robots' plans within its limits;
               // not proven impossible (another moment, or fewer robots in the way, may do)
  deadline,    // the planning deadline passed, or planning was cancelled, before it was planned
  internal,    // a bug: what was planned failed the validator
};
[[nodiscard]] std::string_view to_string(FailureCause c);
[[nodiscard]] std::optional<FailureCause> failure_cause_from_string(std::string_view s);

/// A mission that cannot be done, and why (shown to operators verbatim).
struct MissionFailure {
  std::string mission;
  std::string reason;
  /// Set when the mission itself is wrong (names an unknown element, a value out of range): the client's
  /// input, in the mission format's field names. Empty when the site cannot do it now (availability).
  std::string field = {};
  FailureCause cause = FailureCause::infeasible;
  bool operator==(const MissionFailure&) const = default;
};

/// Goal generation (paper Section 3.2.1, first step): check a mission against the world and make its
/// steps. Returns the failure instead when the mission names unknown elements or no robot can do it.
struct Decomposition {
  std::vector<Task> tasks;
  std::vector<MissionFailure> failures;
};
[[nodiscard]] Decomposition decompose(const World& world, const std::vector<MissionSpec>& missions);

}  // namespace fleetd::core
