// Fleet: the kernel's wiring, start-up recovery, shutdown, and the calls of the REST routes, each run on the
// kernel loop (fleet.hpp). Robot sessions and their reports are in robot_reports.cpp.
#include "kernel.hpp"
#include "mission_assignments.hpp"

#include <fleetd/core/error.hpp>
#include <fleetd/core/pddl.hpp>
#include <fleetd/json/world_json.hpp>
#include <fleetd/server/logging.hpp>
#include <fleetd/server/worker_pool.hpp>
#include <fleetd/storage/records.hpp>

#include <spdlog/spdlog.h>

#include <future>

namespace fleetd::server {

using core::DomainError;
using core::ErrorKind;
using nlohmann::json;

Fleet::Impl::Impl(const Config& c, storage::Store& s, WorkerPool& p, api::Metrics& m, const core::Clock& clk)
    : cfg(c), store(s), pool(p), clock(clk), metrics(m), loop(clk), bus(s, clk, outbox),
      sessions(clk, std::chrono::milliseconds(c.heartbeat_timeout_ms), outbox), world(s, bus, clk),
      ledger(s, bus, metrics), exec(s, bus, sessions, world, ledger, metrics),
      planning(cfg, s, p, loop, clk, world, sessions, exec, ledger, bus, metrics),
      replans(cfg, s, p, loop, clk, world, exec, ledger, bus, metrics),
      intake(
          s, clk, c.seed ^ static_cast<std::uint64_t>(clk.system_ms()), [this] { return world.names(); },
          [this](std::vector<storage::MissionRecord> records, std::vector<std::int64_t> seqs) {
            auto shared = std::make_shared<std::pair<std::vector<storage::MissionRecord>, std::vector<std::int64_t>>>(
                std::move(records), std::move(seqs));
            loop.post([this, shared] { stored(std::move(shared->first), std::move(shared->second)); });
          }) {
  exec.requeue = [this](const std::string& id, const std::string& reason) { planning.requeue(id, reason); };
  exec.pump_later = [this] {
    if (std::exchange(pump_posted, true)) return;
    loop.post([this] {
      pump_posted = false;
      exec.pump();
    });
  };
  exec.closed = [this] { planning.request(); };
  replans.plan_instead = [this] { planning.request(); };
  replans.take_queued = [this] { return planning.take_queue(); };
  replans.requeue = [this](const std::string& id, const std::string& reason) { planning.requeue(id, reason); };
  replans.unavailable = [this] {
    std::vector<std::string> out;
    for (const auto& r : world.spec().robots) {
      const auto* live = sessions.find(r.name);
      if (!live || !live->conn || live->lost || live->paused) out.push_back(r.name);
    }
    return out;
  };
  // a delivery done may free an object that a waiting mission needs
  exec.progressed = [this] {
    if (incremental() && planning.queue_size() > 0) replans.arrivals();
  };
  replans.busy = [this](bool b) {
    planning.set_busy(b);
    set_busy(true, b);
    if (!b) planning.request();
  };
  planning.busy = [this](bool b) { set_busy(false, b); };
}

void Fleet::Impl::set_busy(bool replan, bool b) {
  {
    std::lock_guard lk(idle_mu);
    (replan ? busy_replan : busy_round) = b;
  }
  idle_cv.notify_all();
}

void Fleet::Impl::after_unit() {
  metrics.queue_depth = static_cast<double>(planning.queue_size());
  metrics.robots_connected = static_cast<double>(sessions.connected());
  metrics.operators_connected = static_cast<double>(bus.operator_count());
  if (ledger.version() != gauges_missions_version) {
    gauges_missions_version = ledger.version();
    metrics.missions_by_status(ledger.counts());
  }
  // a robot's status changes only with an event (its connection, status, actions, the world's robots).
  // Counting looks at every robot (1,000 at a time, after nearly every unit while a fleet executes): at most
  // every kRobotGaugesEvery, and a change within that is counted when it has passed.
  if (bus.published() != gauges_events && !gauges_robots_due) {
    const auto now = clock.steady_now();
    if (gauges_robots_at && now - *gauges_robots_at < kRobotGaugesEvery) {
      // the timer's own unit counts them: after_unit runs after it
      gauges_robots_due = true;
      loop.after(std::chrono::ceil<std::chrono::milliseconds>(kRobotGaugesEvery - (now - *gauges_robots_at)),
                 [this] { gauges_robots_due = false; });
    } else {
      gauges_robots_at = now;
      gauges_events = bus.published();
      std::map<std::string, std::int64_t, std::less<>> robots;
      for (auto s : {"idle", "busy", "paused", "lost", "out_of_service"}) robots[s] = 0;
      for (const auto& r : world.spec().robots) ++robots[robot_status(r.name)];
      metrics.robots_by_status(robots);
    }
  }
}

/// The missions a group commit stored: queued for planning (unless an operator cancelled one since its
/// commit) and announced with the events the commit stored.
void Fleet::Impl::stored(std::vector<storage::MissionRecord> records, std::vector<std::int64_t> seqs) {
  std::size_t queued = 0;
  for (std::size_t k = 0; k < records.size(); ++k) {
    auto& r = records[k];
    if (ledger.status(r.spec.id) == status::cancelled) {
      ledger.adjust(status::queued, 1);  // its cancel took it from a queued count it was never in
      continue;
    }
    bus.stored(EventKind::mission_status, k < seqs.size() ? seqs[k] : 0,
               {{"mission", r.spec.id}, {"status", "queued"}});
    ledger.added(r.spec.id);
    planning.enqueue(std::move(r));
    ++queued;
  }
  if (queued == 0) return;
  metrics.mission_status(status::queued, static_cast<double>(queued));
  // new missions are planned into the plan in execution (arrivals: incremental), or with it: running
  // actions finish, the rest of the plan is planned again with them (arrivals: drain)
  if (exec.open() && !exec.draining()) {
    if (incremental()) return replans.arrivals();
    exec.drain("new missions submitted");
  }
  planning.request();
}

void Fleet::Impl::ensure_not_executing(const char* what) const {
  if (exec.open() || planning.planning())
    throw DomainError(
        ErrorKind::conflict, "plan_executing",
        std::string("cannot ") + what + " while a plan is being planned or executed (pause and cancel first)");
}

void Fleet::Impl::after_world_edit() {
  sessions.sync(world.spec());
  planning.request();
}

void Fleet::Impl::arm_expiry() {
  if (expiry_timer) loop.cancel(expiry_timer);
  expiry_timer = 0;
  auto next = world.next_expiry();
  if (!next) return;
  expiry_timer = loop.at(*next, [this] {
    expiry_timer = 0;
    if (world.lift_expired()) planning.request();
    arm_expiry();
  });
}

void Fleet::Impl::recover() {
  auto stored_world = store.load_world();
  if (!stored_world) {
    if (cfg.world_file.empty()) {
      spdlog::warn("the database has no world and no world_file is configured: starting with an empty world");
      stored_world = core::WorldSpec{};
    } else {
      auto w = fleetd::json::load_world_file(cfg.world_file);
      stored_world = w.spec();
      store.save_world(*stored_world);
      spdlog::info("imported world '{}' from {} ({} places, {} robots)", stored_world->name, cfg.world_file,
                   stored_world->places.size(), stored_world->robots.size());
    }
  }
  world.load(*stored_world);
  sessions.sync(world.spec());

  // a re-plan that was being staged when fleetd stopped was never taken: its rows go
  if (auto n = store.discard_staged_plans(); n > 0)
    spdlog::info("discarded {} staged plan{} that a stopped fleetd had not put in effect", n, n == 1 ? "" : "s");

  // resume the current plan if it has unfinished actions
  std::set<std::string> resumed;
  if (auto rec = store.current_plan()) {
    std::vector<core::MissionSpec> missions;
    bool open = false;
    for (const auto& a : rec->actions)
      if (auto s = action_state_from_string(a.state); s && !is_final(*s)) open = true;
    for (const auto& id : rec->missions)
      if (auto m = store.get_mission(id)) missions.push_back(m->spec);
    if (open && missions.size() == rec->missions.size()) {
      try {
        // the plan's own start state is not known any more, so the World is today's; the dispatcher needs
        // only the ids
        auto w = std::make_shared<const core::World>(world.spec());
        auto plan = storage::to_plan(*w, *rec, missions);
        std::vector<ActionState> states;
        for (const auto& a : rec->actions)
          states.push_back(action_state_from_string(a.state).value_or(ActionState::pending));
        const bool replacing = std::find(states.begin(), states.end(), ActionState::cancelled) != states.end();
        for (const auto& m : missions)
          if (auto r = store.get_mission(m.id)) ledger.remember(m.id, r->status);
        exec.install(rec->id, w, missions, std::move(plan), std::move(states));
        // cancelled actions mean the plan was being replaced when fleetd stopped: finish that
        if (replacing) exec.set_draining("fleetd restarted during a re-plan");
        for (const auto& m : missions) resumed.insert(m.id);
        LogScope scope(LogFields::of_plan(std::to_string(rec->id)));
        spdlog::info("resumed plan {} ({} actions)", rec->id, rec->actions.size());
        exec.settle();
      } catch (const std::exception& e) {
        LogScope scope(LogFields::of_plan(std::to_string(rec->id)));
        spdlog::error("cannot resume plan {}: {}; its missions are planned again", rec->id, e.what());
        resumed.clear();
      }
    }
  }
  // missions that were queued or being planned when fleetd stopped, and planned ones of a plan that is gone
  for (auto& m : store.missions_with_status({"queued", "planning", "planned", "executing"})) {
    if (exec.open() && resumed.count(m.spec.id)) continue;
    if (planning.queued(m.spec.id)) continue;
    if (m.status != status::queued) {
      store.update_mission_status(m.spec.id, status::queued, "fleetd restarted");
      m.status = status::queued;
    }
    ledger.remember(m.spec.id, m.status);
    planning.enqueue(m);
  }
  if (exec.open() && planning.queue_size() > 0 && !exec.draining()) {
    if (incremental())
      replans.arrivals();
    else
      exec.drain("missions were queued at restart");
  }
  ledger.load_counts();
  planning.request();
  arm_heartbeat();
}

// ============================================================================ Fleet
Fleet::Fleet(const Config& config, storage::Store& store, WorkerPool& pool, api::Metrics& metrics,
             const core::Clock& clock)
    : impl_(std::make_unique<Impl>(config, store, pool, metrics, clock)),
      assignments_(std::make_unique<MissionAssignments>(store)) {}

Fleet::~Fleet() { stop(); }

void Fleet::start() {
  auto& im = *impl_;
  std::lock_guard life(im.life_mu);
  if (im.started) return;
  KernelLoop::UnitHooks hooks;
  hooks.begin = [&im] {
    im.outbox.clear();
    im.store.begin_batch();
  };
  hooks.commit = [&im] { im.store.commit_batch(); };
  hooks.flush = [&im] {
    for (auto& f : im.outbox.take_frames()) f.conn->send(std::move(f.text));
    im.bus.fan_out(im.outbox.take_events());
    im.after_unit();
  };
  hooks.discard = [&im] { im.outbox.clear(); };
  hooks.checkpoint = [&im] {
    auto mark = im.outbox.mark();
    return std::function<void()>([&im, mark] { im.outbox.rollback_to(mark); });
  };
  if (auto* fake = dynamic_cast<const core::FakeClock*>(&im.clock)) {
    // a test's clock: the loop looks at its timers again whenever the test moves it
    const_cast<core::FakeClock*>(fake)->on_advance([&im] { im.loop.wake(); });
  }
  im.loop.start(std::move(hooks));
  try {
    im.loop.call([&im] { im.recover(); });
  } catch (...) {
    im.loop.stop();
    throw;
  }
  im.intake.open(true);  // submissions are taken from here on
  im.started = true;
}

void Fleet::stop() {
  auto& im = *impl_;
  std::lock_guard life(im.life_mu);
  if (!im.started) return;
  im.intake.open(false);  // new submissions get 503
  im.intake.flush();      // the queued ones are still stored and answered
  im.loop.call([&im] {
    im.stopping = true;
    im.planning.stop();
    im.replans.stop();
  });
  {
    // a round or a re-plan in flight comes back to the kernel and is applied (or its missions queued again)
    std::unique_lock lk(im.idle_mu);
    im.idle_cv.wait(lk, [&im] { return !im.busy_round && !im.busy_replan; });
  }
  im.loop.call([&im] {
    im.sessions.close_all(1001, "fleetd is shutting down");
    im.bus.close_all(1001, "fleetd is shutting down");
  });
  im.loop.stop();
  im.started = false;
}

// ---- world
core::WorldSpec Fleet::world() const {
  return impl_->loop.call([this] { return impl_->world.spec(); });
}

void Fleet::replace_world(core::WorldSpec spec) {
  impl_->loop.call([&] {
    impl_->ensure_not_executing("replace the world");
    impl_->world.replace(std::move(spec));
    impl_->after_world_edit();
  });
}

core::WorldElement Fleet::element(core::ElementKind kind, const std::string& name) const {
  return impl_->loop.call([&] { return impl_->world.element(kind, name); });
}

core::WorldSpec Fleet::elements(core::ElementKind kind) const {
  return impl_->loop.call([&] { return impl_->world.elements(kind); });
}

core::WorldElement Fleet::add_element(core::WorldElement e) {
  return impl_->loop.call([&] {
    impl_->ensure_not_executing("change the world");
    auto out = impl_->world.add(std::move(e));
    impl_->after_world_edit();
    return out;
  });
}

core::WorldElement Fleet::edit_element(core::ElementKind kind, const std::string& name, const ElementEdit& edit) {
  return impl_->loop.call([&] {
    impl_->ensure_not_executing("change the world");
    auto out = impl_->world.edit(kind, name, edit);
    impl_->after_world_edit();
    return out;
  });
}

void Fleet::remove_element(core::ElementKind kind, const std::string& name) {
  impl_->loop.call([&] {
    impl_->ensure_not_executing("change the world");
    impl_->world.remove(kind, name);
    impl_->after_world_edit();
  });
}

core::WorldElement Fleet::set_blocked(core::ElementKind kind, const std::string& name, bool blocked,
                                      std::optional<double> expires_in_s) {
  return impl_->loop.call([&] {
    auto& im = *impl_;
    auto out = im.world.set_blocked(kind, name, blocked, expires_in_s);
    im.arm_expiry();
    // the plan in execution may use it: the re-planning policy plans again, from where the robots are, only
    // the groups whose remaining routes use it (a report without a reporter); the others keep their actions
    if (out.report && im.exec.open()) im.replans.report(std::move(*out.report));
    im.planning.request();
    return out.element;
  });
}

// ---- missions
void Fleet::submit_async(core::MissionSubmission submission, SubmitDone done,
                         const std::function<void(std::function<void()>)>& later) {
  impl_->intake.submit(std::move(submission), std::move(done), later);
}

std::vector<storage::MissionRecord> Fleet::submit(core::MissionSubmission submission) {
  std::promise<std::vector<storage::MissionRecord>> answer;
  auto future = answer.get_future();
  submit_async(std::move(submission),
               [&answer](std::vector<storage::MissionRecord> records, const std::exception_ptr& error) {
                 if (error) {
                   answer.set_exception(error);
                 } else {
                   answer.set_value(std::move(records));
                 }
               });
  return future.get();
}

std::optional<std::string> Fleet::assigned_robot(const storage::MissionRecord& m) const {
  if (m.status == "queued") return std::nullopt;
  return assignments_->robot_of(m.spec.id);
}

storage::MissionRecord Fleet::mission(const std::string& id) const {
  auto m = impl_->store.get_mission(id);
  if (!m) throw DomainError(ErrorKind::not_found, "not_found", "no mission '" + id + "'");
  return *m;
}

storage::MissionPage Fleet::missions(const storage::MissionFilter& f, std::int64_t limit, std::int64_t offset) const {
  return impl_->store.list_missions(f, limit, offset);
}

storage::MissionRecord Fleet::cancel(const std::string& id) {
  return impl_->loop.call([&] {
    auto& im = *impl_;
    auto m = im.store.get_mission(id);
    if (!m) throw DomainError(ErrorKind::not_found, "not_found", "no mission '" + id + "'");
    const auto now = im.ledger.status(id);
    if (is_terminal(now))
      throw DomainError(ErrorKind::conflict, "mission_finished", "mission '" + id + "' is already " + now);
    im.planning.cancel(id);
    im.replans.cancel_arrival(id);
    im.ledger.set(id, status::cancelled, "cancelled by an operator");
    if (im.exec.open() && im.exec.serves(id) && !im.exec.draining()) {
      if (im.incremental()) {
        // only the robots it concerns are re-planned (its robot's group); the rest keeps going
        core::FailureReport rep;
        rep.kind = core::ReportKind::mission_cancelled;
        rep.mission = id;
        im.replans.report(std::move(rep));
      } else {
        im.exec.drain("mission " + id + " cancelled");
      }
    }
    return *im.store.get_mission(id);
  });
}

// ---- plans
storage::PlanRecord Fleet::plan(std::optional<std::int64_t> id) const {
  auto p = id ? impl_->store.get_plan(*id) : impl_->store.current_plan();
  if (!p)
    throw DomainError(ErrorKind::not_found, "not_found",
                      id ? "no plan " + std::to_string(*id) : std::string("no plan yet"));
  return *p;
}

storage::PlanPage Fleet::plans(std::int64_t limit, std::int64_t offset) const {
  return impl_->store.list_plans(limit, offset);
}

std::string Fleet::plan_text(const storage::PlanRecord& record) const {
  std::vector<core::MissionSpec> missions;
  for (const auto& id : record.missions)
    if (auto m = impl_->store.get_mission(id)) missions.push_back(m->spec);
  auto spec = impl_->loop.call([this] { return impl_->world.spec(); });
  try {
    core::World world(spec);
    auto plan = storage::to_plan(world, record, missions);
    return core::plan_to_text(world, plan.actions);
  } catch (const std::exception& e) {
    throw DomainError(ErrorKind::conflict, "world_changed",
                      std::string("the plan no longer matches the world: ") + e.what());
  }
}

api::ReplanRequestView Fleet::request_replan() {
  return impl_->loop.call([this] {
    auto& im = *impl_;
    api::ReplanRequestView out;
    if (im.exec.id()) out.plan = im.exec.id();
    if (!im.exec.open()) {
      // nothing in execution: queued missions are planned in the next round anyway
      im.planning.request();
      out.reason = "no plan is executing";
      return out;
    }
    core::FailureReport rep;
    rep.kind = core::ReportKind::operator_request;
    im.replans.report(std::move(rep));
    out.requested = true;
    return out;
  });
}

// ---- health and tests
api::HealthView Fleet::health() const {
  return impl_->loop.call([this] {
    auto& im = *impl_;
    api::HealthView h;
    h.world = im.world.spec().name;
    h.queued = im.planning.queue_size();
    h.planning = im.planning.planning();
    h.replanning = im.replans.in_flight();
    if (im.exec.id()) h.plan = im.exec.id();
    h.plan_open = im.exec.open();
    h.paused = im.halted;
    return h;
  });
}

bool Fleet::quiescent() const {
  return impl_->loop.call([this] {
    auto& im = *impl_;
    return !im.planning.planning() && !(im.planning.wanted() && im.planning.can_plan()) && !im.exec.open() &&
           !im.replans.in_flight() && !im.replans.pending();
  });
}

void Fleet::drain() const { impl_->loop.drain(); }

}  // namespace fleetd::server
