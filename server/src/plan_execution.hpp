// The plan in execution: its actions under the dispatcher's dependency graph, the ids robots know them by
// (kept across a re-plan), which mission each action serves and how far each mission is. It releases what
// the graph allows to ready robots, takes their reports, and closes the plan when nothing is left to do.
// Plain state on the kernel thread.
#pragma once

#include "events.hpp"
#include "fleet_metrics.hpp"
#include "mission_ledger.hpp"
#include "robot_sessions.hpp"
#include "world_service.hpp"

#include <fleetd/api/robot_protocol.hpp>
#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/core/world.hpp>
#include <fleetd/server/dispatcher.hpp>
#include <fleetd/storage/store.hpp>

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace fleetd::server {
class WorkerPool;

class PlanExecution {
 public:
  PlanExecution(storage::Store& store, EventBus& bus, RobotSessions& sessions, WorldService& world,
                MissionLedger& ledger, FleetMetrics& metrics)
      : store_(store), bus_(bus), sessions_(sessions), world_(world), ledger_(ledger), metrics_(metrics) {}

  /// Called when a drained plan closed with missions to plan again (they go back to the queue).
  std::function<void(const std::string& mission, const std::string& reason)> requeue;
  /// Called when the plan closed: the next planning round may start.
  std::function<void()> closed;
  /// Called when a mission of the open plan completed (a mission that waits for its object may go now).
  std::function<void()> progressed;

  struct MissionSpan {
    std::string id;
    std::int32_t index = -1;  // in missions
    core::RobotId robot;
    std::vector<std::size_t> actions;
  };
  /// A stored plan made ready to execute: its dependency graph, the ids robots will know its actions by, the
  /// actions each mission spans. Built by prepare() on any thread (for ~120,000 actions it takes the better
  /// part of a second: a re-plan builds it on the worker pool), taken by install() in a moment.
  struct Prepared {
    std::int64_t id = 0;
    std::shared_ptr<const core::World> world;
    std::vector<core::MissionSpec> missions;
    std::shared_ptr<const core::Plan> plan;  // never changed once made: a re-plan's snapshot shares it
    Dispatcher dispatcher;
    std::vector<std::string> ext_ids;  // per action, the id robots know it by: "<plan>.<index>" or a carried one
    std::map<std::string, std::size_t> ext_index;  // the carried ids only (the others are parsed)
    std::vector<MissionSpan> spans;
  };
  /// Pure: touches no state of a PlanExecution.
  [[nodiscard]] static std::unique_ptr<Prepared> prepare(std::int64_t id, std::shared_ptr<const core::World> world,
                                                         std::vector<core::MissionSpec> missions, core::Plan plan,
                                                         std::vector<ActionState> states = {});
  /// Makes `actions` (with `states`, or all pending) of stored plan `id` the plan in execution.
  void install(std::int64_t id, std::shared_ptr<const core::World> world, std::vector<core::MissionSpec> missions,
               core::Plan plan, std::vector<ActionState> states = {});
  /// Makes a prepared plan the plan in execution (a pause carries over); returns the one it replaces (the
  /// caller may free it elsewhere: ~120,000 actions' graph and ids take a while to free too).
  std::unique_ptr<Prepared> install(std::unique_ptr<Prepared> next);
  [[nodiscard]] bool open() const { return open_; }
  [[nodiscard]] std::int64_t id() const { return id_; }
  [[nodiscard]] const std::shared_ptr<const core::World>& world() const { return world_ptr_; }
  [[nodiscard]] const std::vector<core::MissionSpec>& missions() const { return missions_; }
  [[nodiscard]] const core::Plan& plan() const { return *plan_; }
  /// The same, shared (a re-plan's snapshot reads it on the pool instead of copying 120,000 actions).
  [[nodiscard]] std::shared_ptr<const core::Plan> shared_plan() const { return plan_; }
  [[nodiscard]] const Dispatcher& dispatcher() const { return dispatcher_; }
  [[nodiscard]] bool serves(const std::string& mission) const;

  // ---- robots and their actions
  [[nodiscard]] std::optional<core::RobotId> robot_id(const std::string& name) const;
  /// The robot has an action of the plan that is not final.
  [[nodiscard]] bool has_work(const std::string& name) const;
  [[nodiscard]] std::optional<std::size_t> current(const std::string& name) const;
  [[nodiscard]] std::vector<std::size_t> in_flight(const std::string& name) const;
  [[nodiscard]] std::string action_id(std::size_t i) const;
  [[nodiscard]] api::robot::ActionOut action_out(std::size_t i) const;
  [[nodiscard]] nlohmann::json action_event(std::size_t i) const;
  /// The robot may receive actions (sessions say so); re-read after a session or pause changes.
  void update_ready(const std::string& name);
  void update_ready_all();

  // ---- releasing and reports
  /// Releases whatever the graph allows (nothing while held) and sends it: at most kReleasesPerUnit in one
  /// unit of work; if more could go, pump_later is asked to call pump() again in a unit of its own (a fleet
  /// re-plan releases an action to each of 1,000 robots at once: frames of others go in between).
  void pump();
  static constexpr std::size_t kReleasesPerUnit = 128;
  std::function<void()> pump_later;
  /// While held (a re-plan is being computed from this state), nothing new is released.
  void hold(bool held) { held_ = held; }
  [[nodiscard]] bool held() const { return held_; }
  void set_halted(bool halted) { dispatcher_.set_halted(halted); }

  struct Lookup {
    std::optional<std::size_t> index;
    std::string code, message;  // why not, for the robot
  };
  [[nodiscard]] Lookup resolve(const std::string& robot, const std::string& action_id) const;
  /// A robot's report on action i. Returns the dispatcher's refusal (nothing changed then).
  Dispatcher::Refusal started(const std::string& robot, std::size_t i);
  Dispatcher::Refusal completed(const std::string& robot, std::size_t i);
  Dispatcher::Refusal failed(const std::string& robot, std::size_t i, const nlohmann::json& detail);
  /// Broken and lost robots will not end their actions: marks them failed so the plan can close.
  void abandon(const std::vector<core::FailureReport>& reports);
  /// Fails the mission action i serves (a robot's failure with no other reason).
  void fail_mission_of(std::size_t i, const std::string& reason);

  // ---- the plan's life
  /// Mission progress; closes a finished plan.
  void settle();
  /// The whole-fleet re-plan by draining: what has not started is cancelled; once started actions finish,
  /// the unfinished missions are planned again.
  void drain(const std::string& reason);
  [[nodiscard]] bool draining() const { return !drain_reason_.empty(); }
  void set_draining(std::string reason) { drain_reason_ = std::move(reason); }

  /// A re-plan's outcome replaces the plan: the carried actions keep their ids and states.
  struct Carried {
    std::size_t old_index;
    ActionState state;
    std::string ext_id;
    ActionState stored = ActionState::pending;  // its state in the stored plan (written only if different)
  };
  /// `next`'s first carried.size() actions are the carried ones (prepared pending). Returns the plan it
  /// replaces, as install() does.
  std::unique_ptr<Prepared> replace(std::unique_ptr<Prepared> next, const std::vector<Carried>& carried);
  /// Cancels the old plan's actions that are not carried (robots told of released ones, unless broken). Its
  /// pending ones are cancelled in memory only: the store reads them as cancelled once the plan is superseded.
  void cancel_except(const std::set<std::size_t>& kept, const std::set<std::string>& silent, const std::string& why);
  void set_state(std::size_t i, ActionState s);
  [[nodiscard]] std::uint64_t version() const { return version_; }

 private:
  static std::vector<MissionSpan> build_spans(const Prepared& p);
  void track_missions();

  storage::Store& store_;
  EventBus& bus_;
  RobotSessions& sessions_;
  WorldService& world_;
  MissionLedger& ledger_;
  FleetMetrics& metrics_;

  std::int64_t id_ = 0;
  std::shared_ptr<const core::World> world_ptr_;
  std::vector<core::MissionSpec> missions_;
  std::vector<MissionSpan> spans_;
  std::shared_ptr<const core::Plan> plan_ = std::make_shared<const core::Plan>();
  Dispatcher dispatcher_;
  std::vector<std::string> ext_ids_;
  std::map<std::string, std::size_t> ext_index_;  // carried ids; "<plan>.<index>" ones are parsed
  [[nodiscard]] std::optional<std::size_t> index_of(const std::string& action_id) const;
  bool open_ = false;
  bool held_ = false;
  std::string drain_reason_;
  std::uint64_t version_ = 0;  // changes with every state change of an action
};

/// Frees a replaced plan's execution state on the pool (on this thread if the pool is stopping).
void free_on(WorkerPool& pool, std::unique_ptr<PlanExecution::Prepared> p);
/// Deletes staged plan `id` (0: none) on the pool (on this thread if the pool is stopping): its ~160,000 rows
/// take a while. A failure is logged; the next start discards it anyway.
void discard_staged_on(WorkerPool& pool, storage::Store& store, std::int64_t id);

}  // namespace fleetd::server
