#include "plan_execution.hpp"

#include <fleetd/server/worker_pool.hpp>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <charconv>
#include <set>

namespace fleetd::server {

using nlohmann::json;

std::unique_ptr<PlanExecution::Prepared> PlanExecution::prepare(std::int64_t id,
                                                                std::shared_ptr<const core::World> world,
                                                                std::vector<core::MissionSpec> missions,
                                                                core::Plan plan, std::vector<ActionState> states) {
  auto p = std::make_unique<Prepared>();
  p->id = id;
  p->world = std::move(world);
  p->missions = std::move(missions);
  p->dispatcher.load(plan.actions, std::move(states), p->world ? p->world->robot_count() : 0);
  p->plan = std::make_shared<const core::Plan>(std::move(plan));
  const auto n = p->dispatcher.actions().size();
  p->ext_ids.reserve(n);
  const auto prefix = std::to_string(id) + ".";
  for (std::size_t i = 0; i < n; ++i) {
    p->ext_ids.push_back(prefix + std::to_string(i));
  }
  p->spans = build_spans(*p);
  return p;
}

void PlanExecution::install(std::int64_t id, std::shared_ptr<const core::World> world,
                            std::vector<core::MissionSpec> missions, core::Plan plan, std::vector<ActionState> states) {
  install(prepare(id, std::move(world), std::move(missions), std::move(plan), std::move(states)));
}

std::unique_ptr<PlanExecution::Prepared> PlanExecution::install(std::unique_ptr<Prepared> next) {
  next->dispatcher.set_halted(dispatcher_.halted());
  auto old = std::make_unique<Prepared>();
  old->id = std::exchange(id_, next->id);
  old->world = std::exchange(world_ptr_, std::move(next->world));
  old->missions = std::exchange(missions_, std::move(next->missions));
  old->plan = std::exchange(plan_, std::move(next->plan));
  std::swap(dispatcher_, next->dispatcher);
  old->dispatcher = std::move(next->dispatcher);
  old->ext_ids = std::exchange(ext_ids_, std::move(next->ext_ids));
  old->ext_index = std::exchange(ext_index_, std::move(next->ext_index));
  old->spans = std::exchange(spans_, std::move(next->spans));
  open_ = true;
  held_ = false;
  ++version_;
  update_ready_all();
  return old;
}

std::unique_ptr<PlanExecution::Prepared> PlanExecution::replace(std::unique_ptr<Prepared> next,
                                                                const std::vector<Carried>& carried) {
  const auto n = std::min(carried.size(), next->ext_ids.size());
  for (std::size_t k = 0; k < n; ++k) {  // the carried actions keep the ids their robots know them by
    next->ext_ids[k] = carried[k].ext_id;
    next->ext_index[next->ext_ids[k]] = k;
  }
  auto old = install(std::move(next));
  for (std::size_t k = 0; k < n; ++k) {
    dispatcher_.restore(k, carried[k].state);
    if (carried[k].state != carried[k].stored)
      store_.update_action_state(id_, static_cast<std::int64_t>(k), to_string(carried[k].state));
  }
  return old;
}

bool PlanExecution::serves(const std::string& mission) const {
  return std::any_of(missions_.begin(), missions_.end(), [&](auto& m) { return m.id == mission; });
}

std::optional<core::RobotId> PlanExecution::robot_id(const std::string& name) const {
  if (!world_ptr_) return std::nullopt;
  return world_ptr_->find_robot(name);
}

bool PlanExecution::has_work(const std::string& name) const {
  auto r = robot_id(name);
  return r && open_ && dispatcher_.has_open(*r);
}

std::optional<std::size_t> PlanExecution::current(const std::string& name) const {
  auto r = robot_id(name);
  if (!r || !open_) return std::nullopt;
  return dispatcher_.current(*r);
}

std::vector<std::size_t> PlanExecution::in_flight(const std::string& name) const {
  auto r = robot_id(name);
  if (!r || !open_) return {};
  return dispatcher_.in_flight(*r);
}

std::string PlanExecution::action_id(std::size_t i) const {
  return i < ext_ids_.size() ? ext_ids_[i] : std::to_string(id_) + "." + std::to_string(i);
}

api::robot::ActionOut PlanExecution::action_out(std::size_t i) const {
  const auto& a = dispatcher_.actions()[i];
  const auto& w = *world_ptr_;
  api::robot::ActionOut o;
  o.id = action_id(i);
  o.type = std::string(core::to_string(a.type));
  if (a.from.valid()) o.from = w.place(a.from).name;
  if (a.place.valid()) o.place = w.place(a.place).name;
  if (a.object.valid()) o.object = w.object(a.object).name;
  o.planned_start_ms = a.start;
  o.duration_ms = a.duration;
  if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions_.size()) o.mission = missions_[a.mission].id;
  return o;
}

json PlanExecution::action_event(std::size_t i) const {
  auto j = api::robot::action_json(action_out(i));
  j["robot"] = world_ptr_->robot(dispatcher_.actions()[i].robot).name;
  j["plan"] = id_;
  return j;
}

void PlanExecution::update_ready(const std::string& name) {
  if (auto r = robot_id(name)) dispatcher_.set_ready(*r, sessions_.ready(name));
}

void PlanExecution::update_ready_all() {
  if (!world_ptr_) return;
  for (std::uint32_t r = 0; r < world_ptr_->robot_count(); ++r) update_ready(world_ptr_->robot(core::RobotId{r}).name);
}

void PlanExecution::set_state(std::size_t i, ActionState s) {
  store_.update_action_state(id_, static_cast<std::int64_t>(i), to_string(s));
  ++version_;
}

void PlanExecution::pump() {
  if (!open_ || held_) return;
  const auto released = dispatcher_.release(pump_later ? kReleasesPerUnit : SIZE_MAX);
  if (pump_later && released.size() == kReleasesPerUnit && dispatcher_.releasable()) pump_later();
  for (auto i : released) {
    set_state(i, ActionState::released);
    const auto& robot = world_ptr_->robot(dispatcher_.actions()[i].robot).name;
    sessions_.send(robot, api::robot::action(action_out(i)));
    bus_.publish(EventKind::action_released, action_event(i));
    metrics_.action("released");
  }
}

std::optional<std::size_t> PlanExecution::index_of(const std::string& id) const {
  if (auto it = ext_index_.find(id); it != ext_index_.end()) return it->second;
  // "<plan>.<index>" is parsed: a map of the plan's own ids would be 120,000 strings at 1,000 robots, and
  // re-keying it for the carried actions took milliseconds of the unit that puts a re-plan in effect
  const auto prefix = std::to_string(id_) + ".";
  if (id.size() <= prefix.size() || id.compare(0, prefix.size(), prefix) != 0) return std::nullopt;
  std::size_t i = 0;
  const char* end = id.data() + id.size();
  auto [p, ec] = std::from_chars(id.data() + prefix.size(), end, i);
  // exactly the id it was given (no leading zeros, not an index whose action kept its carried id)
  if (ec != std::errc{} || p != end || i >= ext_ids_.size() || ext_ids_[i] != id) return std::nullopt;
  return i;
}

PlanExecution::Lookup PlanExecution::resolve(const std::string& robot, const std::string& id) const {
  const auto found = index_of(id);
  if (!found || !world_ptr_ || *found >= dispatcher_.actions().size())
    return {std::nullopt, "unknown_action", "no action '" + id + "' in the current plan"};
  const auto i = *found;
  if (world_ptr_->robot(dispatcher_.actions()[i].robot).name != robot)
    return {std::nullopt, "not_your_action", "action '" + id + "' belongs to another robot"};
  return {i, {}, {}};
}

Dispatcher::Refusal PlanExecution::started(const std::string& robot, std::size_t i) {
  auto refusal = dispatcher_.started(*robot_id(robot), i);
  if (refusal != Dispatcher::Refusal::none) return refusal;
  set_state(i, ActionState::started);
  bus_.publish(EventKind::action_started, action_event(i));
  return refusal;
}

Dispatcher::Refusal PlanExecution::completed(const std::string& robot, std::size_t i) {
  auto refusal = dispatcher_.completed(*robot_id(robot), i);
  if (refusal != Dispatcher::Refusal::none) return refusal;
  set_state(i, ActionState::completed);
  world_.apply_completion(*world_ptr_, dispatcher_.actions()[i]);
  bus_.publish(EventKind::action_completed, action_event(i));
  metrics_.action("completed");
  pump();
  return refusal;
}

Dispatcher::Refusal PlanExecution::failed(const std::string& robot, std::size_t i, const json& detail) {
  auto refusal = dispatcher_.failed(*robot_id(robot), i);
  if (refusal != Dispatcher::Refusal::none) return refusal;
  set_state(i, ActionState::failed);
  metrics_.action("failed");
  auto ev = action_event(i);
  for (const auto& [k, v] : detail.items()) ev[k] = v;
  bus_.publish(EventKind::action_failed, ev);
  return refusal;
}

void PlanExecution::abandon(const std::vector<core::FailureReport>& reports) {
  for (const auto& rep : reports) {
    if (rep.kind != core::ReportKind::breakdown && rep.kind != core::ReportKind::lost) continue;
    auto r = robot_id(rep.robot);
    if (!r) continue;
    for (auto i : dispatcher_.in_flight(*r))
      if (dispatcher_.failed(*r, i) == Dispatcher::Refusal::none) set_state(i, ActionState::failed);
  }
}

void PlanExecution::fail_mission_of(std::size_t i, const std::string& reason) {
  const auto& a = dispatcher_.actions()[i];
  if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions_.size())
    ledger_.set(missions_[a.mission].id, status::failed, reason);
}

std::vector<PlanExecution::MissionSpan> PlanExecution::build_spans(const Prepared& prep) {
  std::vector<MissionSpan> spans;
  const auto& missions = prep.missions;
  const auto& acts = prep.dispatcher.actions();
  // the robot of each mission: the robot of its tagged actions
  std::vector<std::optional<core::RobotId>> robot_of(missions.size());
  for (const auto& a : acts)
    if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions.size()) robot_of[a.mission] = a.robot;
  std::vector<std::vector<std::size_t>> spans_of(prep.world ? prep.world->robot_count() : 0);
  for (std::size_t m = 0; m < missions.size(); ++m) {
    if (!robot_of[m]) continue;
    if (robot_of[m]->v >= spans_of.size()) spans_of.resize(robot_of[m]->v + 1);
    spans_of[robot_of[m]->v].push_back(spans.size());
    spans.push_back({missions[m].id, static_cast<std::int32_t>(m), *robot_of[m], {}});
  }
  for (std::uint32_t r = 0; r < spans_of.size(); ++r) {
    const auto& list = prep.dispatcher.of_robot(core::RobotId{r});  // in start order
    // each mission spans the robot's actions from after the previous mission's last tagged action to its own
    std::vector<std::pair<std::size_t, std::size_t>> ends;  // (position in list, span)
    for (auto k : spans_of[r]) {
      std::optional<std::size_t> last;
      for (std::size_t p = 0; p < list.size(); ++p)
        if (acts[list[p]].mission == spans[k].index) last = p;
      ends.emplace_back(last ? *last : (list.empty() ? 0 : list.size() - 1), k);
    }
    std::sort(ends.begin(), ends.end());
    std::size_t from = 0;
    for (auto& [end, k] : ends) {
      for (std::size_t p = from; p <= end && p < list.size(); ++p) spans[k].actions.push_back(list[p]);
      from = std::max(from, end + 1);
    }
  }
  return spans;
}

void PlanExecution::track_missions() {
  bool done = false;
  for (const auto& s : spans_) {
    auto st = ledger_.status(s.id);
    if (is_terminal(st)) continue;
    bool any_started = false, all_done = !s.actions.empty();
    for (auto i : s.actions) {
      auto a = dispatcher_.state(i);
      if (a == ActionState::started || a == ActionState::completed) any_started = true;
      if (a != ActionState::completed) all_done = false;
    }
    if (all_done) {
      ledger_.set(s.id, status::completed);
      done = true;
    } else if (any_started && st == status::planned) {
      ledger_.set(s.id, status::executing);
    }
  }
  if (done && progressed) progressed();
}

void PlanExecution::settle() {
  if (!open_) return;
  track_missions();
  if (!dispatcher_.finished()) return;
  open_ = false;
  for (const auto& m : missions_) {
    auto st = ledger_.status(m.id);
    if (is_terminal(st)) continue;
    bool has_work =
        std::any_of(spans_.begin(), spans_.end(), [&](auto& s) { return s.id == m.id && !s.actions.empty(); });
    if (!drain_reason_.empty()) {
      if (requeue) requeue(m.id, "re-planned: " + drain_reason_);
    } else if (!has_work) {
      ledger_.set(m.id, status::completed);  // planned with nothing to do (the robot was there already)
    } else {
      ledger_.set(m.id, status::failed, "the plan ended without completing it");
    }
  }
  drain_reason_.clear();
  if (closed) closed();
}

void PlanExecution::drain(const std::string& reason) {
  if (!open_) return;
  drain_reason_ = reason;
  for (auto i : dispatcher_.cancel_unstarted()) {  // the released ones: their robots are told
    const auto& robot = world_ptr_->robot(dispatcher_.actions()[i].robot).name;
    sessions_.send(robot, api::robot::cancel(action_id(i), "re-planning: " + reason));
    set_state(i, ActionState::cancelled);
    bus_.publish(EventKind::action_cancelled, action_event(i));
  }
  store_.cancel_pending_actions(id_);  // the rest, in one statement
  ++version_;
  bus_.publish(EventKind::replan, {{"plan", id_}, {"reason", reason}, {"scope", "fleet"}, {"mode", "drain"}});
  metrics_.replan("drain");
  settle();
}

void PlanExecution::cancel_except(const std::set<std::size_t>& kept, const std::set<std::string>& silent,
                                  const std::string& why) {
  // the plan is replaced: what robots were given is cancelled one by one (they are told), the rest at once
  const auto& acts = dispatcher_.actions();
  for (std::size_t i = 0; i < acts.size(); ++i) {
    const auto st = dispatcher_.state(i);
    if ((st != ActionState::released && st != ActionState::started) || kept.count(i)) continue;
    const auto& robot = world_ptr_->robot(acts[i].robot).name;
    if (!silent.count(robot)) sessions_.send(robot, api::robot::cancel(action_id(i), "re-planned: " + why));
    bus_.publish(EventKind::action_cancelled, action_event(i));
    set_state(i, ActionState::cancelled);
  }
  // the rest stay pending in the store: a superseded plan's pending actions read as cancelled (its ~120,000
  // rows are not rewritten while robots wait for the kernel)
  ++version_;
}

void discard_staged_on(WorkerPool& pool, storage::Store& store, std::int64_t id) {
  if (id == 0) return;
  auto discard = [&store, id] {
    try {
      store.discard_staged_plan(id);
    } catch (const std::exception& e) {
      spdlog::warn("staged plan {} not discarded ({}); the next start discards it", id, e.what());
    }
  };
  if (!pool.submit(discard)) discard();
}

void free_on(WorkerPool& pool, std::unique_ptr<PlanExecution::Prepared> p) {
  if (!p) return;
  // moved into the job, not copied: a copy left here would be the last one whenever the pool ran the job
  // first, and the plan would be freed on this thread after all
  (void)pool.submit([shared = std::shared_ptr<PlanExecution::Prepared>(std::move(p))]() mutable { shared.reset(); });
}

}  // namespace fleetd::server
