// The fleet service: the face the REST routes and the WebSocket sessions see. Behind it is a small kernel
// of single-purpose components (docs/architecture.md, "The kernel"):
//   MissionIntake      checks submissions and stores them in group commits (on the I/O threads)
//   WorldService       the authoritative world, its edits, blocks and their expiry, effects of actions
//   PlanningService    queued missions -> planning rounds on the worker pool -> a validated plan
//   PlanExecution      the plan in execution under the dispatcher, action ids, mission progress
//   ReplanCoordinator  failure reports -> core::ReplanPolicy on the worker pool -> applied, reconciled
//   RobotSessions      hello/welcome, heartbeats and loss, pause, frames to robots
//   EventBus           typed events, stored with the change, fanned out once it is committed
//   FleetMetrics       the metric families, registered once
// Every change of state runs on one thread, the kernel loop, in units of work: what a unit tells robots
// and operators is sent only once it is committed. Nothing holds a lock over planning or over the store.
//
// Errors are core::DomainError (bad_input, not_found, conflict, unavailable); the API maps them to HTTP.
#pragma once

#include <fleetd/api/metrics.hpp>
#include <fleetd/api/views.hpp>
#include <fleetd/api/websocket.hpp>
#include <fleetd/core/clock.hpp>
#include <fleetd/core/mission.hpp>
#include <fleetd/core/world.hpp>
#include <fleetd/core/world_element.hpp>
#include <fleetd/server/config.hpp>
#include <fleetd/storage/store.hpp>

#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace fleetd::server {

class WorkerPool;
class MissionAssignments;

class Fleet {
 public:
  /// `clock`: how the fleet reads time (a core::FakeClock in tests).
  Fleet(const Config& config, storage::Store& store, WorkerPool& pool, api::Metrics& metrics,
        const core::Clock& clock = core::system_clock());
  ~Fleet();
  Fleet(const Fleet&) = delete;
  Fleet& operator=(const Fleet&) = delete;

  /// Loads the world (importing config.world_file into an empty store), requeues interrupted missions,
  /// resumes the current plan, and starts the kernel. Throws on a bad world file.
  void start();
  /// Stops taking submissions, waits for a planning round or re-plan in flight (its result is stored, or
  /// its missions queued again), tells robots and operators to close, and stops the kernel. Idempotent.
  void stop();

  // ---- world (REST)
  /// A copy of the world as it is (the caller makes JSON of it, off the kernel).
  [[nodiscard]] core::WorldSpec world() const;
  void replace_world(core::WorldSpec spec);
  /// One element; throws DomainError not_found. A connection is named "from/to", either way round.
  [[nodiscard]] core::WorldElement element(core::ElementKind kind, const std::string& name) const;
  /// A world holding only the elements of `kind`.
  [[nodiscard]] core::WorldSpec elements(core::ElementKind kind) const;
  /// Adds an element and returns it as stored. conflict when one of that name exists, when the world it
  /// makes breaks a rule, or while a plan executes.
  core::WorldElement add_element(core::WorldElement e);
  /// Changes an element: `edit` gets it as it is and returns it changed, on the kernel, so that no other
  /// change comes between (a JSON merge patch, in the REST API). It may throw DomainError; the name stays.
  using ElementEdit = std::function<core::WorldElement(const core::WorldElement&)>;
  core::WorldElement edit_element(core::ElementKind kind, const std::string& name, const ElementEdit& edit);
  void remove_element(core::ElementKind kind, const std::string& name);
  /// Blocks or unblocks a place or connection; a block with `expires_in_s` lifts by itself then.
  core::WorldElement set_blocked(core::ElementKind kind, const std::string& name, bool blocked,
                                 std::optional<double> expires_in_s = std::nullopt);

  // ---- missions
  /// Called once per submission with the stored records (status queued), or with the error that refused it.
  using SubmitDone = std::function<void(std::vector<storage::MissionRecord>, std::exception_ptr)>;
  /// Checks now (throws before queueing anything), then hands the submission to the group commit: `done` is
  /// called once it is durable. With `later` (api::Request::later) the commit runs there, shared with the
  /// submissions that arrive before it runs; without, at once.
  void submit_async(core::MissionSubmission submission, SubmitDone done,
                    const std::function<void(std::function<void()>)>& later = {});
  /// The same, waiting for the commit. Returns the stored records.
  std::vector<storage::MissionRecord> submit(core::MissionSubmission submission);
  /// The robot the newest plan gave the mission (none while it is queued, or when no plan of this run of
  /// fleetd has it).
  [[nodiscard]] std::optional<std::string> assigned_robot(const storage::MissionRecord& m) const;
  [[nodiscard]] storage::MissionRecord mission(const std::string& id) const;
  [[nodiscard]] storage::MissionPage missions(const storage::MissionFilter& f, std::int64_t limit,
                                              std::int64_t offset) const;
  storage::MissionRecord cancel(const std::string& id);

  // ---- plans
  [[nodiscard]] storage::PlanRecord plan(std::optional<std::int64_t> id) const;  // none = current
  [[nodiscard]] storage::PlanPage plans(std::int64_t limit, std::int64_t offset) const;
  [[nodiscard]] std::string plan_text(const storage::PlanRecord& record) const;
  /// An operator's fleet re-plan of the plan in execution; coalesced with failure reports.
  api::ReplanRequestView request_replan();

  // ---- robots (runtime)
  /// Every robot's view, and whether the fleet is paused (api::to_json makes GET /robots of it).
  [[nodiscard]] api::FleetView robots() const;
  /// Throws DomainError not_found for a robot the world does not have.
  [[nodiscard]] api::RobotView robot(const std::string& name) const;
  /// Returns the robot's view after the change.
  api::RobotView pause_robot(const std::string& name, bool paused);
  /// Returns whether the fleet is paused now.
  bool pause_fleet(bool paused);

  // ---- sessions
  [[nodiscard]] bool has_robot(const std::string& name) const;
  api::WsHandlers open_robot(const std::string& name, const std::shared_ptr<api::WsConnection>& conn);
  /// kinds: the event kinds wanted (empty = all). Throws DomainError bad_input on an unknown kind.
  api::WsHandlers open_operator(const std::string& kinds_csv, std::shared_ptr<api::WsConnection> conn);
  /// Throws DomainError bad_input on an unknown event kind in the list.
  static void check_kinds(const std::string& kinds_csv);

  // ---- health and test support
  [[nodiscard]] api::HealthView health() const;
  /// No round running or wanted, no re-plan pending or running, nothing released or started.
  [[nodiscard]] bool quiescent() const;
  /// Waits until everything handed to the kernel so far has run and committed.
  void drain() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  std::unique_ptr<MissionAssignments> assignments_;  // assigned_robot()
};

}  // namespace fleetd::server
