// The planning service: queued missions become planning rounds on the worker pool, and each round's plan,
// validated there, comes back to the kernel to be stored and put into execution. The kernel's state never
// waits for a round: the round plans from a snapshot (world, missions) taken when it starts.
#pragma once

#include "fleet_metrics.hpp"
#include "kernel_loop.hpp"
#include "mission_ledger.hpp"
#include "plan_execution.hpp"
#include "robot_sessions.hpp"
#include "world_service.hpp"

#include <fleetd/core/clock.hpp>
#include <fleetd/server/config.hpp>
#include <fleetd/storage/records.hpp>
#include <fleetd/storage/store.hpp>

#include <atomic>
#include <functional>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace fleetd::server {

class WorkerPool;

class PlanningService {
 public:
  PlanningService(const Config& cfg, storage::Store& store, WorkerPool& pool, KernelLoop& loop,
                  const core::Clock& clock, WorldService& world, RobotSessions& sessions, PlanExecution& exec,
                  MissionLedger& ledger, EventBus& bus, FleetMetrics& metrics)
      : cfg_(cfg), store_(store), pool_(pool), loop_(loop), clock_(clock), world_(world), sessions_(sessions),
        exec_(exec), ledger_(ledger), bus_(bus), metrics_(metrics) {}

  /// Called when a round starts (true) and when its result has been applied (false).
  std::function<void(bool)> busy;

  /// Missions to plan (stored; oldest first). The next round takes them.
  void enqueue(storage::MissionRecord record);
  /// A mission goes back to the queue (status queued with `reason`).
  void requeue(const std::string& id, const std::string& reason);
  /// Asks for a round: it starts after the batch window, when nothing is executing or being planned.
  void request();
  /// Empties the queue (highest priority first, then oldest): missions planned into the running plan.
  std::vector<storage::MissionRecord> take_queue();
  /// Takes a mission out of the queue or of the round being planned. True if it was there.
  bool cancel(const std::string& id);
  [[nodiscard]] bool queued(const std::string& id) const;
  [[nodiscard]] std::size_t queue_size() const { return queue_.size(); }
  [[nodiscard]] bool planning() const { return planning_; }
  [[nodiscard]] bool wanted() const { return wanted_; }
  /// Whether a round could start now (the planner is free, nothing executes, missions wait, not halted).
  [[nodiscard]] bool can_plan() const;
  void set_halted(bool halted) { halted_ = halted; }
  /// Something else (a re-plan) is being computed: rounds wait for it.
  void set_busy(bool busy) { busy_ = busy; }
  /// No new rounds; a round in flight is cancelled (PlanOptions::cancel) and its missions are queued again.
  void stop() {
    stopping_ = true;
    cancel_ = true;
  }

 private:
  struct Outcome {
    std::optional<core::Plan> plan;
    std::string error;  // the planner threw, or the plan broke a rule
    double seconds = 0;
    // the plan stored (staged) and prepared for execution on the pool; record: to store it on the kernel
    // instead, should activating the staged one fail
    std::int64_t staged = 0;
    std::unique_ptr<PlanExecution::Prepared> prepared;
    storage::PlanRecord record;
  };
  struct Round {
    std::shared_ptr<const core::World> world;
    std::vector<core::MissionSpec> missions;
    std::vector<core::RobotId> robots;  // the robots planned (empty: every available one)
  };
  void start_round();
  void finish_round(const Round& round, Outcome outcome);
  /// On the pool: stores the round's plan staged and prepares it for execution (on failure, neither).
  static void stage(Outcome& out, const Round& round, storage::Store& store, const core::Clock& clock);
  /// A staged plan that will not be put in effect is deleted on the pool.
  void discard_staged(Outcome& out);
  static Outcome run_round(const Config& cfg, WorkerPool& pool, const core::Clock& clock, const Round& round,
                           const std::atomic<bool>* cancel);

  const Config& cfg_;
  storage::Store& store_;
  WorkerPool& pool_;
  KernelLoop& loop_;
  const core::Clock& clock_;
  WorldService& world_;
  RobotSessions& sessions_;
  PlanExecution& exec_;
  MissionLedger& ledger_;
  EventBus& bus_;
  FleetMetrics& metrics_;

  std::vector<storage::MissionRecord> queue_;  // oldest first
  std::set<std::string> round_missions_, cancelled_in_round_;
  bool wanted_ = false, scheduled_ = false, planning_ = false, halted_ = false, busy_ = false, stopping_ = false;
  std::atomic<bool> cancel_{false};  // the planner of a round in flight reads it (set by stop())
};

}  // namespace fleetd::server
