// The re-plan coordinator: failure reports (blocked paths, breakdowns, lost robots, an operator's request)
// are coalesced for a short window, then core::ReplanPolicy plans from a snapshot of the execution state on
// the worker pool -- never on the kernel thread -- and its outcome comes back to the kernel to be applied in
// one unit of work. The merged plan is also built, stored (staged: Store::stage_plan) and prepared for the
// dispatcher on the pool; the kernel only puts it in effect.
//
// While the policy runs, the plan in execution keeps going: robots finish what they were given and their
// reports are taken, but nothing new is released (PlanExecution::hold), so the outcome's "running" actions
// are exactly the ones in flight when the snapshot was taken. When the outcome comes back it is reconciled
// with what happened meanwhile:
//   - progress on a carried action (started, completed) is kept: the carried action takes its state as it is
//     now, not as it was in the snapshot;
//   - anything that invalidates the snapshot (a carried action failed or was cancelled, the plan was replaced
//     or drained, the robots' progress moved past what the snapshot knew of, fleetd is stopping) makes the
//     outcome stale: it is dropped, and the policy runs again from the state now, with the reports it had
//     and those that arrived meanwhile.
#pragma once

#include "fleet_metrics.hpp"
#include "kernel_loop.hpp"
#include "mission_ledger.hpp"
#include "plan_execution.hpp"
#include "world_service.hpp"

#include <fleetd/core/clock.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/server/config.hpp>
#include <fleetd/storage/records.hpp>
#include <fleetd/storage/store.hpp>

#include <atomic>
#include <functional>
#include <memory>
#include <set>
#include <string_view>
#include <string>
#include <vector>

namespace fleetd::server {

class WorkerPool;

class ReplanCoordinator {
 public:
  ReplanCoordinator(const Config& cfg, storage::Store& store, WorkerPool& pool, KernelLoop& loop,
                    const core::Clock& clock, WorldService& world, PlanExecution& exec, MissionLedger& ledger,
                    EventBus& bus, FleetMetrics& metrics)
      : cfg_(cfg), store_(store), pool_(pool), loop_(loop), clock_(clock), world_(world), exec_(exec), ledger_(ledger),
        bus_(bus), metrics_(metrics) {}

  /// Without an open plan there is nothing to re-plan around: called to ask for a planning round instead.
  std::function<void()> plan_instead;
  /// Called when the policy starts or stops running on the pool (planning rounds wait for it).
  std::function<void(bool)> busy;

  /// Queues a failure for the next re-plan (coalesced with those within the window).
  void report(core::FailureReport report);
  /// Missions wait in the planning queue while a plan executes: plan them into it (after the window).
  void arrivals();
  /// Takes a mission out of the arrivals being planned (its outcome is then planned again without it).
  /// True if it was among them.
  bool cancel_arrival(const std::string& id);

  /// The planning queue, for arrivals: takes every queued mission (oldest first) / gives missions back.
  std::function<std::vector<storage::MissionRecord>()> take_queued;
  std::function<void(const std::string& mission, const std::string& reason)> requeue;
  /// Robots that may not be given new missions now (not connected, lost, paused).
  std::function<std::vector<std::string>()> unavailable;
  [[nodiscard]] bool in_flight() const { return in_flight_; }
  [[nodiscard]] bool pending() const { return !pending_.empty(); }
  /// Outcomes that arrive from now on are dropped (the plan stays as it is); no new re-plan starts.
  void stop() {
    stopping_ = true;
    cancel_ = true;  // a policy running on the pool stops at its planner's next check
  }
  /// How many outcomes were dropped as stale and re-run (tests, logs).
  [[nodiscard]] std::size_t reruns() const { return reruns_; }

 private:
  struct Job;
  void schedule();
  void fire();
  void start(std::vector<core::FailureReport> reports);
  void start_arrivals();
  /// The job's snapshot of the plan in execution (what both kinds of re-plan start from); false: none.
  bool snapshot(Job& job);
  void run(const std::shared_ptr<Job>& job);
  void finish(const std::shared_ptr<Job>& job);
  /// Why the outcome no longer fits the state, or empty.
  [[nodiscard]] std::string stale(const Job& job) const;
  void apply(Job& job);
  /// On the pool, after the policy: merges a replanned outcome with the carried actions, stages it in the
  /// store and prepares it for execution (reads only the job, never the kernel's state).
  static void merge(Job& job, storage::Store& store, const core::Clock& clock);
  /// An arrival whose every mission waits (deferred, or beyond the commitment horizon): nothing to apply.
  static bool nothing_new(const Job& job);
  void requeue_waiting(const core::ReplanOutcome& out);
  /// A staged plan that will not be put in effect is deleted on the pool.
  void discard_staged(Job& job);

  void fallback(const std::vector<core::FailureReport>& reports, const std::string& trouble, const std::string& why,
                std::string_view status);

  const Config& cfg_;
  storage::Store& store_;
  WorkerPool& pool_;
  KernelLoop& loop_;
  const core::Clock& clock_;
  WorldService& world_;
  PlanExecution& exec_;
  MissionLedger& ledger_;
  EventBus& bus_;
  FleetMetrics& metrics_;

  std::vector<core::FailureReport> pending_;
  bool arrivals_wanted_ = false;
  std::set<std::string> in_flight_arrivals_, cancelled_arrivals_;
  bool scheduled_ = false, in_flight_ = false, stopping_ = false;
  std::atomic<bool> cancel_{false};  // PlanOptions::cancel of the re-plan in flight
  std::size_t reruns_ = 0;
};

}  // namespace fleetd::server
