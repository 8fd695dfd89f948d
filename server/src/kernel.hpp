// Fleet::Impl: the kernel's components wired together (fleet.hpp lists them). Internal to server/.
#pragma once

#include <fleetd/api/views.hpp>

#include "events.hpp"
#include "fleet_metrics.hpp"
#include "kernel_loop.hpp"
#include "mission_intake.hpp"
#include "mission_ledger.hpp"
#include "plan_execution.hpp"
#include "planning_service.hpp"
#include "replan_coordinator.hpp"
#include "robot_sessions.hpp"
#include "world_service.hpp"

#include <fleetd/api/robot_protocol.hpp>
#include <fleetd/server/fleet.hpp>

#include <condition_variable>
#include <mutex>
#include <string_view>
#include <variant>

namespace fleetd::server {

struct Fleet::Impl {
  Impl(const Config& c, storage::Store& s, WorkerPool& p, api::Metrics& m, const core::Clock& clk);

  Config cfg;
  storage::Store& store;
  WorkerPool& pool;
  const core::Clock& clock;
  FleetMetrics metrics;
  KernelLoop loop;
  Outbox outbox;
  EventBus bus;
  RobotSessions sessions;
  WorldService world;
  MissionLedger ledger;
  PlanExecution exec;
  PlanningService planning;
  ReplanCoordinator replans;
  MissionIntake intake;

  bool started = false;   // under life_mu
  bool stopping = false;  // kernel thread only
  bool halted = false;    // fleet paused (emergency stop); kernel thread only
  KernelLoop::TimerId heartbeat_timer = 0, expiry_timer = 0;
  std::mutex life_mu;  // start/stop
  // in-flight work (a round, a re-plan) ended: stop() waits for it
  std::mutex idle_mu;
  std::condition_variable idle_cv;
  bool busy_round = false, busy_replan = false;  // under idle_mu
  // what the status gauges were last set from (after_unit)
  std::uint64_t gauges_missions_version = ~std::uint64_t{0}, gauges_events = ~std::uint64_t{0};
  // the robots' gauges look at every robot: counted at most every kRobotGaugesEvery, the last change after it
  static constexpr std::chrono::milliseconds kRobotGaugesEvery{250};
  std::optional<core::Clock::SteadyTime> gauges_robots_at;
  bool gauges_robots_due = false;  // a timer will count them again
  bool pump_posted = false;        // a unit that releases what the last one could not is queued

  // ---- kernel-thread work (kernel.cpp)
  void recover();
  void stored(std::vector<storage::MissionRecord> records, std::vector<std::int64_t> seqs);
  void ensure_not_executing(const char* what) const;
  void after_world_edit();
  void arm_expiry();
  void after_unit();
  void set_busy(bool replan, bool busy);
  /// arrivals: incremental (missions that arrive during execution are planned into the plan).
  [[nodiscard]] bool incremental() const { return cfg.arrivals == "incremental"; }

  // ---- robots (robot_reports.cpp)
  /// A robot's frame as read on the I/O thread: the message, or the error frame that answers it.
  using RobotFrame = std::variant<api::robot::Inbound, std::string>;
  static RobotFrame parse_robot_frame(std::string_view text);
  void robot_message(const std::string& name, const std::shared_ptr<api::WsConnection>& conn, const RobotFrame& frame);
  void hello(const std::string& name, const std::shared_ptr<api::WsConnection>& conn, const api::robot::Hello& h);
  void robot_closed(const std::string& name, const std::shared_ptr<api::WsConnection>& conn);
  void action_failed(const std::string& robot, std::size_t index, const api::robot::ActionFailed& f);
  void check_heartbeats();
  void arm_heartbeat();
  void back_from_lost(const std::string& name);
  [[nodiscard]] std::string robot_status(const std::string& name) const;
  [[nodiscard]] api::RobotView robot_view(const core::RobotSpec& r) const;
  [[nodiscard]] api::OperatorSnapshotView snapshot() const;
};

}  // namespace fleetd::server
