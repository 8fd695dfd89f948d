#include "planning_service.hpp"

#include <fleetd/core/planner.hpp>
#include <fleetd/core/validator.hpp>
#include <fleetd/server/logging.hpp>
#include <fleetd/server/worker_pool.hpp>

#include <spdlog/spdlog.h>

#include <algorithm>

namespace fleetd::server {

using nlohmann::json;

void PlanningService::enqueue(storage::MissionRecord record) { queue_.push_back(std::move(record)); }

void PlanningService::requeue(const std::string& id, const std::string& reason) {
  ledger_.set(id, status::queued, reason);
  if (auto rec = store_.get_mission(id)) queue_.push_back(*rec);
}

std::vector<storage::MissionRecord> PlanningService::take_queue() {
  std::stable_sort(queue_.begin(), queue_.end(),
                   [](const auto& a, const auto& b) { return a.spec.priority > b.spec.priority; });
  return std::exchange(queue_, {});
}

bool PlanningService::queued(const std::string& id) const {
  return std::any_of(queue_.begin(), queue_.end(), [&](auto& r) { return r.spec.id == id; });
}

bool PlanningService::cancel(const std::string& id) {
  auto q = std::find_if(queue_.begin(), queue_.end(), [&](auto& r) { return r.spec.id == id; });
  bool found = false;
  if (q != queue_.end()) {
    queue_.erase(q);
    found = true;
  }
  if (round_missions_.count(id)) {
    cancelled_in_round_.insert(id);
    found = true;
  }
  return found;
}

bool PlanningService::can_plan() const {
  return !stopping_ && !planning_ && !busy_ && !exec_.open() && !halted_ && !queue_.empty();
}

void PlanningService::request() {
  wanted_ = true;
  if (scheduled_ || !can_plan()) return;
  scheduled_ = true;
  // let a burst of submissions share the round
  loop_.after(std::chrono::milliseconds(cfg_.batch_window_ms), [this] {
    scheduled_ = false;
    if (!wanted_) return;
    if (!can_plan()) return;  // asked again when what blocks it ends
    wanted_ = false;
    start_round();
  });
}

void PlanningService::start_round() {
  Round round;
  try {
    auto planning_spec = world_.spec();
    for (auto& r : planning_spec.robots) {
      const auto* live = sessions_.find(r.name);
      if (live && live->lost && r.status != core::RobotStatus::out_of_service) r.status = core::RobotStatus::lost;
      if (live && live->paused && r.status != core::RobotStatus::out_of_service) r.status = core::RobotStatus::paused;
    }
    round.world = std::make_shared<const core::World>(std::move(planning_spec));
  } catch (const std::exception& e) {
    spdlog::error("planning round not started: {}", e.what());
    return;
  }
  std::stable_sort(queue_.begin(), queue_.end(),
                   [](const auto& a, const auto& b) { return a.spec.priority > b.spec.priority; });
  round_missions_.clear();
  cancelled_in_round_.clear();
  for (const auto& m : queue_) {
    round.missions.push_back(m.spec);
    round_missions_.insert(m.spec.id);
  }
  // A robot that has not connected since fleetd started gets no mission that does not name it, once some
  // robot has connected (before that, every robot is planned: robots usually connect after the first
  // submissions). It would be declared lost only after kFirstConnectGrace, and its missions re-planned.
  {
    const auto& w = *round.world;
    bool any_connected = false;
    for (const auto& [name, live] : sessions_.all()) any_connected = any_connected || live.ever_connected;
    std::set<std::string> named;
    for (const auto& m : round.missions)
      if (!m.robot.empty()) named.insert(m.robot);
    bool left_out = false;
    for (std::uint32_t r = 0; r < w.robot_count(); ++r) {
      const auto& name = w.robot(core::RobotId{r}).name;
      const auto* live = sessions_.find(name);
      if (any_connected && (!live || !live->ever_connected) && !named.count(name)) {
        left_out = true;
        continue;
      }
      round.robots.push_back(core::RobotId{r});
    }
    if (!left_out) round.robots.clear();  // every available robot, as the planner takes them by default
  }
  queue_.clear();
  for (const auto& m : round.missions) ledger_.set(m.id, status::planning);
  metrics_.round("started");
  planning_ = true;
  if (busy) busy(true);
  auto shared = std::make_shared<Round>(std::move(round));
  const Config& cfg = cfg_;
  WorkerPool& pool = pool_;
  const core::Clock& clock = clock_;
  storage::Store& store = store_;
  auto job = [this, shared, &cfg, &pool, &clock, &store] {
    auto outcome = run_round(cfg, pool, clock, *shared, &cancel_);
    if (outcome.plan && !cancel_) stage(outcome, *shared, store, clock);
    auto out = std::make_shared<Outcome>(std::move(outcome));
    // back to the kernel; if it is stopping, the round's missions stay "planning" in the store and are
    // queued again at the next start (the start-up recovery does that)
    loop_.post_heavy([this, shared, out] { finish_round(*shared, std::move(*out)); });
  };
  if (!pool_.submit(job)) job();  // the pool is stopping: plan on this thread
}

PlanningService::Outcome PlanningService::run_round(const Config& cfg, WorkerPool& pool, const core::Clock& clock,
                                                    const Round& round, const std::atomic<bool>* cancel) {
  const auto started = clock.steady_now();
  Outcome out;
  try {
    auto planner = core::make_planner(cfg.planner);
    core::PlanRequest req;
    req.world = round.world.get();
    req.missions = round.missions;
    req.robots = round.robots;
    req.options.seed = cfg.seed;
    req.options.deadline_ms = cfg.planning_deadline_ms;
    req.options.cancel = cancel;  // stop() ends the round at the planner's next check
    PoolExecutor exec(pool);
    auto plan = planner->solve(req, exec);
    auto check = core::validate(*round.world, round.missions, plan);
    if (!check.ok()) {
      const auto& v = *check.violation;
      out.error = "the plan broke rule '" + v.rule + "' (" + v.message + ")";
    } else {
      out.plan = std::move(plan);
    }
  } catch (const std::exception& e) {
    out.error = std::string("planner error: ") + e.what();
  }
  out.seconds = std::chrono::duration<double>(clock.steady_now() - started).count();
  return out;
}

void PlanningService::stage(Outcome& out, const Round& round, storage::Store& store, const core::Clock& clock) {
  try {
    out.record = storage::to_record(*round.world, *out.plan, round.missions);
    out.record.created_at_ms = clock.system_ms();
    {
      NormalSchedulingScope normal;  // the kernel waits for each of its transactions
      out.staged = store.stage_plan(out.record);
    }
    out.prepared = PlanExecution::prepare(out.staged, round.world, round.missions, *out.plan);
  } catch (const std::exception& e) {  // finish_round stores it on the kernel, as without staging
    spdlog::warn("plan not staged off the kernel: {}", e.what());
    if (out.staged != 0) {
      try {
        store.discard_staged_plan(std::exchange(out.staged, 0));
      } catch (const std::exception&) {  // the next start discards it
      }
    }
    out.prepared.reset();
  }
}

void PlanningService::discard_staged(Outcome& out) {
  discard_staged_on(pool_, store_, std::exchange(out.staged, 0));
  free_on(pool_, std::move(out.prepared));
}

namespace {
/// The planner saw PlanOptions::cancel: the missions it had not planned failed with "planning was cancelled".
bool was_cancelled(const auto& outcome) {
  if (outcome.error.find("cancelled") != std::string::npos) return true;
  if (!outcome.plan) return false;
  return std::any_of(outcome.plan->failures.begin(), outcome.plan->failures.end(),
                     [](const auto& f) { return f.reason.find("cancelled") != std::string::npos; });
}
}  // namespace

void PlanningService::finish_round(const Round& round, Outcome outcome) {
  struct Idle {
    PlanningService& s;
    ~Idle() {
      if (s.busy) s.busy(false);
    }
  } idle{*this};
  planning_ = false;
  metrics_.planning_seconds("round", outcome.seconds);
  if (stopping_ && was_cancelled(outcome)) metrics_.round("cancelled");  // stop() cut the planner short
  if (!cancelled_in_round_.empty() || stopping_) {
    // a mission of the round was cancelled meanwhile (or we are stopping, and the planner was cancelled):
    // plan the rest again later
    for (const auto& m : round.missions)
      if (!cancelled_in_round_.count(m.id)) requeue(m.id, stopping_ ? "fleetd stopped while planning" : "");
    if (!stopping_) discard_staged(outcome);  // at a stop the next start discards it
    round_missions_.clear();
    cancelled_in_round_.clear();
    request();
    return;
  }
  round_missions_.clear();
  if (!outcome.plan) {
    spdlog::error("planning round failed: {}", outcome.error);
    metrics_.round("error");
    for (const auto& m : round.missions) ledger_.set(m.id, status::failed, outcome.error);
    request();
    return;
  }
  auto& plan = *outcome.plan;
  const auto& t = plan.stats.times;
  for (auto [stage, ms] : {std::pair{"goals", t.goals_ms},
                           {"allocation", t.allocation_ms},
                           {"coarse", t.coarse_ms},
                           {"grouping", t.grouping_ms},
                           {"fine", t.fine_ms},
                           {"merge", t.merge_ms},
                           {"total", t.total_ms}})
    metrics_.planning_seconds(stage, ms / 1000.0);
  std::int64_t id = 0;
  if (outcome.staged != 0) {
    try {
      store_.activate_plan(outcome.staged, clock_.system_ms());
      id = std::exchange(outcome.staged, 0);
    } catch (const std::exception& e) {
      spdlog::warn("staged plan {} not put in effect ({}): stored again", outcome.staged, e.what());
      discard_staged(outcome);
    }
  }
  if (id == 0) {
    auto record = outcome.prepared ? std::move(outcome.record) : storage::to_record(*round.world, plan, round.missions);
    record.created_at_ms = clock_.system_ms();
    id = store_.save_plan(record);
    outcome.prepared.reset();
  }
  metrics_.round(core::to_string(plan.status));
  std::set<std::string> failed;
  for (const auto& f : plan.failures) {
    failed.insert(f.mission);
    ledger_.set(f.mission, status::failed, f.reason);
  }
  const auto actions = plan.actions.size();
  const auto makespan = plan.stats.makespan;
  const auto groups = plan.groups.size();
  const auto plan_status = plan.status;
  if (outcome.prepared) {
    free_on(pool_, exec_.install(std::move(outcome.prepared)));
  } else {
    exec_.install(id, round.world, round.missions, std::move(plan));
  }
  for (const auto& m : round.missions)
    if (!failed.count(m.id)) ledger_.set(m.id, status::planned);
  bus_.publish(EventKind::plan_created, {{"plan", id},
                                         {"status", core::to_string(plan_status)},
                                         {"actions", actions},
                                         {"makespan_ms", makespan},
                                         {"groups", groups},
                                         {"replan", nullptr}});
  LogScope scope(LogFields::of_plan(std::to_string(id)));
  spdlog::info("plan {} ({}): {} missions, {} actions, makespan {} ms, planned in {:.1f} ms", id,
               core::to_string(plan_status), round.missions.size(), actions, makespan, outcome.seconds * 1000);
  exec_.pump();
  exec_.settle();
}

}  // namespace fleetd::server
