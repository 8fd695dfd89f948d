#include "replan_coordinator.hpp"

#include <fleetd/core/planner.hpp>
#include <fleetd/server/logging.hpp>
#include <fleetd/server/worker_pool.hpp>
#include <fleetd/storage/records.hpp>

#include <spdlog/spdlog.h>

#include <algorithm>

namespace fleetd::server {

using nlohmann::json;

struct ReplanCoordinator::Job {
  std::vector<core::FailureReport> reports;
  std::string trouble;  // the reports, for people
  std::int64_t plan_id = 0;
  std::shared_ptr<const core::World> world;
  std::shared_ptr<const core::Plan> plan;  // the plan in execution's, shared
  std::vector<core::MissionSpec> missions;
  core::ExecutionState state;
  std::vector<std::optional<std::size_t>> carried;  // per robot: its in-flight action that keeps running
  std::vector<ActionState> carried_state;           // per robot: that action's state in the snapshot
  std::set<std::string> broken;
  core::ReplanOutcome outcome;
  std::shared_ptr<core::ReplanPolicy> policy;
  // arrivals (continuous operation): the new missions planned into the plan
  bool arrival = false;
  std::vector<core::MissionSpec> arrivals;
  core::ArrivalOptions arrival_options;
  // built on the pool from a replanned outcome (merge): the merged plan, staged in the store and made ready
  // to execute; per carried action (the merged plan's first ones) its index in the plan it replaces
  std::unique_ptr<PlanExecution::Prepared> prepared;
  std::vector<std::size_t> carried_from;
  std::vector<ActionState> carried_stored;  // the state each carried action was staged with
  std::int64_t staged = 0;                  // the staged plan's id, 0: none
  std::string merge_error;                  // why the outcome could not be merged or staged
  double merged_ms = 0, staged_ms = 0, prepared_ms = 0;
};

namespace {

json replan_event_json(const core::ReplanOutcome& out) {
  auto e = core::to_event(out);
  json changes = json::array();
  for (const auto& c : e.changes) {
    json j = {{"kind", c.kind}};
    for (auto [k, v] :
         {std::pair{"from", &c.from}, {"to", &c.to}, {"place", &c.place}, {"robot", &c.robot}, {"object", &c.object}})
      if (!v->empty()) j[k] = *v;
    if (c.expires_in) j["expires_in_ms"] = *c.expires_in;
    changes.push_back(j);
  }
  const bool incremental = out.scope == core::ReplanScope::incremental;
  return {{"status", e.status},
          {"trouble", e.trouble},
          {"scope", e.scope},
          {"mode", incremental ? "incremental" : "policy"},
          {"reason", e.reason},
          {"deferred_missions", out.deferred},
          {"waiting_missions", out.waiting},
          {"escalated", e.escalated},
          {"valid", e.valid},
          {"troubled_robots", e.troubled_robots},
          {"replanned_robots", e.replanned_robots},
          {"failed_missions", e.failed_missions},
          {"completed_missions", e.completed_missions},
          {"changes", changes},
          {"epoch_ms", e.epoch},
          {"makespan_ms", e.makespan},
          {"times",
           {{"state_ms", e.times.state_ms},
            {"coarse_ms", e.times.coarse_ms},
            {"fine_ms", e.times.fine_ms},
            {"planner_ms", e.times.planner_ms},
            {"merge_ms", e.times.merge_ms},
            {"total_ms", e.times.total_ms}}}};
}

std::string describe(const std::vector<core::FailureReport>& reports) {
  std::string out;
  for (const auto& r : reports)
    out += (out.empty() ? "" : ", ") + std::string(core::to_string(r.kind)) + (r.robot.empty() ? "" : " " + r.robot);
  return out;
}

}  // namespace

void ReplanCoordinator::report(core::FailureReport rep) {
  if (stopping_) return;
  if (!exec_.open()) {
    if (plan_instead) plan_instead();
    return;
  }
  if (exec_.draining()) {  // a whole-fleet re-plan is draining the plan: it takes the change in
    exec_.abandon({rep});
    exec_.settle();
    return;
  }
  pending_.push_back(std::move(rep));
  schedule();
}

void ReplanCoordinator::arrivals() {
  if (stopping_) return;
  arrivals_wanted_ = true;
  schedule();
}

bool ReplanCoordinator::cancel_arrival(const std::string& id) {
  if (!in_flight_arrivals_.count(id)) return false;
  cancelled_arrivals_.insert(id);
  return true;
}

void ReplanCoordinator::schedule() {
  if (scheduled_ || in_flight_ || (pending_.empty() && !arrivals_wanted_)) return;
  scheduled_ = true;
  // reports arriving within the window share one re-plan; those arriving while it runs make the next one
  loop_.after(std::chrono::milliseconds(std::max<std::int64_t>(cfg_.batch_window_ms, 50)), [this] {
    scheduled_ = false;
    fire();
  });
}

void ReplanCoordinator::fire() {
  if (in_flight_ || stopping_) return;
  if (!pending_.empty()) return start(std::exchange(pending_, {}));  // trouble first; arrivals wait their turn
  if (arrivals_wanted_) start_arrivals();
}

void ReplanCoordinator::fallback(const std::vector<core::FailureReport>& reports, const std::string& trouble,
                                 const std::string& why, std::string_view status) {
  LogScope scope(LogFields::of_plan(std::to_string(exec_.id())));
  spdlog::warn("policy re-plan of plan {} not used ({}): {}; the whole fleet is re-planned", exec_.id(), status, why);
  exec_.abandon(reports);
  exec_.drain(trouble + ": " + why);
}

bool ReplanCoordinator::snapshot(Job& job) {
  const auto& d = exec_.dispatcher();
  const auto& acts = d.actions();
  if (exec_.plan().actions.size() != acts.size()) return false;
  job.plan_id = exec_.id();
  job.world = exec_.world();
  job.plan = exec_.shared_plan();
  job.missions = exec_.missions();
  const auto& w = *job.world;
  const auto n = w.robot_count();
  // per robot: its actions in start order (as the policy orders them: the dispatcher keeps that order)
  const auto by_robot = [&](std::uint32_t r) -> const std::vector<std::size_t>& {
    return d.of_robot(core::RobotId{r});
  };
  std::set<std::string> blocked_reporters, cancelled;
  for (const auto& r : job.reports) {
    if (r.kind == core::ReportKind::mission_cancelled) cancelled.insert(r.mission);
    if (r.kind == core::ReportKind::breakdown || r.kind == core::ReportKind::lost) job.broken.insert(r.robot);
    if (r.kind == core::ReportKind::blocked_connection || r.kind == core::ReportKind::blocked_place)
      blocked_reporters.insert(r.robot);
  }
  job.carried.assign(n, std::nullopt);
  job.carried_state.assign(n, ActionState::pending);
  job.state = {};
  core::Millis now = 0;
  for (std::uint32_t r = 0; r < n; ++r) {
    const auto& list = by_robot(r);
    const auto& name = w.robot(core::RobotId{r}).name;
    core::RobotProgress p;
    p.robot = name;
    while (p.completed < list.size() && d.state(list[p.completed]) == ActionState::completed) ++p.completed;
    if (p.completed < list.size()) {
      const auto i = list[p.completed];
      const auto st = d.state(i);
      // released counts as running: the robot may be starting it, so it is kept rather than cancelled
      // the mission an action serves: the next one tagged in the robot's list (moves are not tagged)
      std::int32_t m = -1;
      for (std::size_t k = p.completed; k < list.size() && m < 0; ++k) m = acts[list[k]].mission;
      const bool of_cancelled = m >= 0 && static_cast<std::size_t>(m) < job.missions.size() &&
                                cancelled.count(job.missions[static_cast<std::size_t>(m)].id);
      if (st == ActionState::released && of_cancelled) {
        // given for a mission an operator cancelled, and not started: it is cancelled (the robot is told),
        // and the robot is planned from where it stands
      } else if (st == ActionState::released || st == ActionState::started) {
        p.in_progress = true;
        if (!job.broken.count(name)) {
          job.carried[r] = i;
          job.carried_state[r] = st;
        }
      } else if (st == ActionState::failed) {
        // a blocked move never happened (the robot is planned from where it started); a broken robot's
        // action is abandoned where it stopped
        p.in_progress = !blocked_reporters.count(name) || job.broken.count(name);
      }
    }
    for (std::size_t k = 0; k < p.completed; ++k) now = std::max(now, acts[list[k]].end());
    if (p.in_progress) now = std::max(now, acts[list[p.completed]].start);
    job.state.robots.push_back(p);
  }
  job.state.now = now;
  core::ReplanOptions opt;
  opt.plan.seed = cfg_.seed;
  opt.plan.deadline_ms = cfg_.planning_deadline_ms;
  opt.plan.cancel = &cancel_;
  job.policy = std::make_shared<core::ReplanPolicy>(core::make_planner(cfg_.planner), opt);
  return true;
}

void ReplanCoordinator::start(std::vector<core::FailureReport> reports) {
  if (!exec_.open() || !exec_.world()) {
    if (plan_instead) plan_instead();
    return;
  }
  if (exec_.draining()) {
    exec_.abandon(reports);
    exec_.settle();
    return;
  }
  auto job = std::make_shared<Job>();
  job->trouble = describe(reports);
  job->reports = std::move(reports);
  if (!snapshot(*job)) {
    exec_.abandon(job->reports);
    exec_.drain("the plan in execution cannot be re-planned in part");
    return;
  }
  run(job);
}

void ReplanCoordinator::start_arrivals() {
  arrivals_wanted_ = false;
  if (!exec_.open() || !exec_.world() || exec_.draining()) {
    if (plan_instead) plan_instead();  // nothing executes (any more): a planning round takes them
    return;
  }
  auto records = take_queued ? take_queued() : std::vector<storage::MissionRecord>{};
  if (records.empty()) return;
  auto job = std::make_shared<Job>();
  job->arrival = true;
  job->arrival_options.horizon_ms = cfg_.arrival_horizon_ms;
  const auto now_ms = clock_.system_ms();
  for (auto& r : records) {
    job->arrival_options.waited_ms.push_back(std::max<std::int64_t>(0, now_ms - r.created_at_ms));
    job->arrivals.push_back(r.spec);
    in_flight_arrivals_.insert(r.spec.id);
    ledger_.set(r.spec.id, status::planning);
  }
  job->trouble = std::to_string(job->arrivals.size()) + " missions arrived";
  if (unavailable) job->arrival_options.unavailable = unavailable();
  if (!snapshot(*job)) {
    for (const auto& m : job->arrivals) {
      in_flight_arrivals_.erase(m.id);
      if (requeue) requeue(m.id, "");
    }
    exec_.drain("the plan in execution cannot take new missions in part");
    return;
  }
  run(job);
}

void ReplanCoordinator::run(const std::shared_ptr<Job>& job) {
  in_flight_ = true;
  exec_.hold(true);  // nothing new is released while the policy plans from this state
  if (busy) busy(true);
  auto work = [this, job] {
    core::ReplanInput in;
    in.world = job->world.get();
    in.plan = job->plan.get();
    in.missions = &job->missions;
    in.state = job->state;
    in.reports = job->reports;
    try {
      PoolExecutor exec(pool_);
      job->outcome = job->arrival ? job->policy->add_missions(in, job->arrivals, job->arrival_options, exec)
                                  : job->policy->replan(in, exec);
    } catch (const std::exception& e) {
      job->outcome = {};
      job->outcome.status = core::ReplanStatus::rejected;
      job->outcome.reason = std::string("re-planning error: ") + e.what();
    }
    if (job->outcome.status == core::ReplanStatus::replanned && !cancel_ && !nothing_new(*job))
      merge(*job, store_, clock_);
    loop_.post_heavy([this, job] { finish(job); });
  };
  if (!pool_.submit(work)) work();
}

std::string ReplanCoordinator::stale(const Job& job) const {
  if (stopping_) return "fleetd is stopping";
  if (!exec_.open() || exec_.id() != job.plan_id) return "the plan was replaced meanwhile";
  if (exec_.draining()) return "the plan is being drained";
  for (const auto& m : job.arrivals)
    if (cancelled_arrivals_.count(m.id)) return "mission " + m.id + " was cancelled meanwhile";
  const auto& d = exec_.dispatcher();
  for (const auto& c : job.carried) {
    if (!c) continue;
    const auto st = d.state(*c);
    if (st != ActionState::released && st != ActionState::started && st != ActionState::completed)
      return "action " + exec_.action_id(*c) + " is " + std::string(to_string(st)) + " now";
  }
  return {};
}

void ReplanCoordinator::finish(const std::shared_ptr<Job>& job) {
  in_flight_ = false;
  exec_.hold(false);
  if (busy) busy(false);
  // arrivals that are not planned by this outcome go back to the queue (cancelled ones stay cancelled)
  auto give_back = [&](const std::string& reason) {
    for (const auto& m : job->arrivals)
      if (!cancelled_arrivals_.count(m.id) && requeue) requeue(m.id, reason);
  };
  struct Clear {
    ReplanCoordinator& c;
    const Job& j;
    ~Clear() {
      for (const auto& m : j.arrivals) {
        c.in_flight_arrivals_.erase(m.id);
        c.cancelled_arrivals_.erase(m.id);
      }
    }
  } clear{*this, *job};
  if (stopping_) {  // the plan stays as it is; the next start resumes it (and discards what was staged)
    give_back("fleetd stopped while planning");
    return;
  }
  if (auto why = stale(*job); !why.empty()) {
    discard_staged(*job);
    ++reruns_;
    LogScope scope(LogFields::of_plan(std::to_string(job->plan_id)));
    spdlog::info("re-plan of plan {} is stale ({}): planned again from the state now", job->plan_id, why);
    pending_.insert(pending_.begin(), job->reports.begin(), job->reports.end());
    if (job->arrival) {
      give_back("");
      arrivals_wanted_ = true;
    }
    fire();  // at once: the window has passed for these reports
    return;
  }
  if (job->arrival && job->outcome.status != core::ReplanStatus::replanned) {
    // the missions could not be planned into the plan: the old way, drain and plan everything again
    give_back("");
    exec_.pump();
    LogScope scope(LogFields::of_plan(std::to_string(exec_.id())));
    spdlog::warn("new missions not planned into plan {} ({}): {}; the fleet is drained", exec_.id(),
                 core::to_string(job->outcome.status), job->outcome.reason);
    exec_.drain("new missions submitted (" + job->outcome.reason + ")");
    return;
  }
  if (nothing_new(*job)) {
    // every arrival waits (its object still moves, or no robot is free within the horizon): the plan in
    // execution stays as it is, no new plan version
    exec_.pump();
    requeue_waiting(job->outcome);
    schedule();
    return;
  }
  apply(*job);
  schedule();  // reports that arrived meanwhile
}

bool ReplanCoordinator::nothing_new(const Job& job) {
  const auto& out = job.outcome;
  return job.arrival && out.status == core::ReplanStatus::replanned && out.plan.actions.empty() &&
         out.deferred.size() + out.waiting.size() == job.arrivals.size();
}

void ReplanCoordinator::requeue_waiting(const core::ReplanOutcome& out) {
  if (!requeue) return;
  for (const auto& d : out.deferred) requeue(d, "waits until the plan in execution has delivered its object");
  for (const auto& d : out.waiting)
    requeue(d, "waits for a robot whose work ends within the commitment horizon (arrival_horizon_ms)");
}

void ReplanCoordinator::merge(Job& job, storage::Store& store, const core::Clock& clock) {
  const auto t0 = clock.steady_now();
  const auto& out = job.outcome;
  const auto& w = *job.world;
  const auto n = w.robot_count();
  // the new plan on a timeline from the earliest running action (starts >= 0), and the world then
  core::Millis base = 0;
  for (const auto& a : out.running) base = std::min(base, a.start);
  std::vector<core::Action> actions;
  actions.reserve(out.running.size() + out.plan.actions.size());
  for (auto a : out.running) {
    std::optional<std::size_t> old;
    if (a.robot.valid() && a.robot.v < n) old = job.carried[a.robot.v];
    if (!old) {
      job.merge_error = "running action of robot " + w.robot(a.robot).name + " not in flight";
      return;
    }
    a.start -= base;
    actions.push_back(a);
    job.carried_from.push_back(*old);
    job.carried_stored.push_back(job.carried_state[a.robot.v]);
  }
  for (auto a : out.plan.actions) {
    a.start -= base;
    actions.push_back(a);
  }
  core::Plan next = out.plan;
  next.actions = std::move(actions);
  for (auto& a : next.coarse) a.start -= base;
  next.stats.makespan -= base;
  auto start_spec = out.world;
  for (auto it = out.running.rbegin(); it != out.running.rend(); ++it) core::undo_effect(start_spec, w, *it);
  std::shared_ptr<const core::World> next_world;
  storage::PlanRecord record;
  try {
    next_world = std::make_shared<const core::World>(w, start_spec);
    record = storage::to_record(*next_world, next, out.missions);
  } catch (const std::exception& e) {
    job.merge_error = std::string("the merged plan cannot be stored: ") + e.what();
    return;
  }
  record.created_at_ms = clock.system_ms();
  // the carried actions are staged in their state as of the snapshot: applying writes only what changed since
  for (std::size_t k = 0; k < job.carried_stored.size() && k < record.actions.size(); ++k)
    record.actions[k].state = std::string(to_string(job.carried_stored[k]));
  const auto t1 = clock.steady_now();
  try {
    NormalSchedulingScope normal;  // the kernel waits for each of its transactions
    job.staged = store.stage_plan(record);
  } catch (const std::exception& e) {
    job.merge_error = std::string("the merged plan cannot be stored: ") + e.what();
    return;
  }
  const auto t2 = clock.steady_now();
  job.prepared = PlanExecution::prepare(job.staged, next_world, out.missions, std::move(next));
  const auto t3 = clock.steady_now();
  const auto ms = [](auto d) { return std::chrono::duration<double, std::milli>(d).count(); };
  job.merged_ms = ms(t1 - t0);
  job.staged_ms = ms(t2 - t1);
  job.prepared_ms = ms(t3 - t2);
}

void ReplanCoordinator::discard_staged(Job& job) {
  discard_staged_on(pool_, store_, std::exchange(job.staged, 0));
  free_on(pool_, std::move(job.prepared));
}

void ReplanCoordinator::apply(Job& job) {
  const auto started = clock_.steady_now();
  auto& out = job.outcome;
  if (out.status != core::ReplanStatus::replanned) {
    exec_.pump();
    return fallback(job.reports, job.trouble, out.reason.empty() ? "no plan" : out.reason, core::to_string(out.status));
  }
  if (!job.merge_error.empty() || !job.prepared) {
    discard_staged(job);
    exec_.pump();
    return fallback(job.reports, job.trouble, job.merge_error.empty() ? "the merge was cancelled" : job.merge_error,
                    "replanned");
  }
  const auto& d = exec_.dispatcher();
  // reconciled: each carried action takes the state it has now (its robot may have finished it meanwhile)
  std::vector<PlanExecution::Carried> carried;
  carried.reserve(job.carried_from.size());
  for (std::size_t k = 0; k < job.carried_from.size(); ++k) {
    const auto old = job.carried_from[k];
    carried.push_back({old, d.state(old), exec_.action_id(old), job.carried_stored[k]});
  }
  const std::set<std::size_t> kept(job.carried_from.begin(), job.carried_from.end());
  const auto& next = *job.prepared->plan;  // until it is installed
  const auto id = std::exchange(job.staged, 0);
  try {  // first: if it cannot be put in effect, nothing else has changed
    store_.activate_plan(id, clock_.system_ms());
  } catch (const std::exception& e) {
    job.staged = id;
    discard_staged(job);
    exec_.pump();
    return fallback(job.reports, job.trouble, std::string("the merged plan cannot be stored: ") + e.what(),
                    "replanned");
  }
  const auto activated = clock_.steady_now();

  world_.apply_changes(out.changes);
  // the old plan: what is not carried over is cancelled (robots told of released actions, unless broken)
  const auto old_id = exec_.id();
  const auto prepared = clock_.steady_now();
  exec_.cancel_except(kept, job.broken, job.trouble);
  std::map<std::string, std::string> before;
  for (const auto& m : exec_.missions()) before[m.id] = ledger_.status(m.id);
  const auto old_missions = exec_.missions();

  const auto cancelled = clock_.steady_now();
  const auto action_count = next.actions.size();
  const auto makespan = next.stats.makespan;
  const auto groups = next.groups.size();
  const auto plan_status = next.status;
  const auto failures = next.failures;
  const auto saved = clock_.steady_now();
  free_on(pool_, exec_.replace(std::move(job.prepared), carried));
  const auto installed = clock_.steady_now();
  // missions: done before the re-plan, failed by it, or going on
  std::set<std::string> failed;
  for (const auto& f : failures) failed.insert(f.mission);
  std::set<std::string_view> going_on;  // (a set: 1,000 missions against 1,000 took milliseconds of the unit)
  for (const auto& m : out.missions) going_on.insert(m.id);
  for (const auto& m : old_missions) {
    if (going_on.count(m.id)) continue;
    if (!is_terminal(before[m.id])) ledger_.set(m.id, status::completed);
  }
  for (const auto& m : out.missions) {
    auto st = ledger_.status(m.id);
    if (failed.count(m.id)) {
      for (const auto& f : failures)
        if (f.mission == m.id && st != status::failed) ledger_.set(m.id, status::failed, f.reason);
    } else if (st == status::failed || st == status::queued || st == status::planning) {
      ledger_.set(m.id, status::planned, job.arrival ? "" : "re-planned: " + job.trouble);
    }
  }
  requeue_waiting(out);
  auto ev = replan_event_json(out);
  ev["plan"] = id;
  ev["previous_plan"] = old_id;
  ev["reports"] = job.trouble;
  bus_.publish(EventKind::replan, ev);
  metrics_.replan(core::to_string(out.scope));
  bus_.publish(EventKind::plan_created, {{"plan", id},
                                         {"status", core::to_string(plan_status)},
                                         {"actions", action_count},
                                         {"makespan_ms", makespan},
                                         {"groups", groups},
                                         {"replan", core::to_string(out.scope)}});
  LogScope scope(LogFields::of_plan(std::to_string(id)));
  const auto ms = [](auto d) { return std::chrono::duration<double, std::milli>(d).count(); };
  const auto now = clock_.steady_now();
  spdlog::info(
      "plan {} re-planned as plan {} ({} {}; robots re-planned: {}) in {:.2f} ms; off the kernel merged in {:.1f} "
      "ms, staged {:.1f}, dispatcher built {:.1f}; applied in {:.2f} ms (old plan cancelled {:.1f}, activated "
      "{:.1f}, installed {:.1f}, missions and events {:.1f})",
      old_id, id, core::to_string(out.trouble), core::to_string(out.scope), out.replanned_robots.size(),
      out.times.total_ms, job.merged_ms, job.staged_ms, job.prepared_ms, ms(now - started), ms(cancelled - prepared),
      ms(activated - started), ms(installed - saved), ms(now - installed));
  exec_.pump();
  exec_.settle();
}

}  // namespace fleetd::server
