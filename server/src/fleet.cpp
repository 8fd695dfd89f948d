#include <fleetd/server/fleet.hpp>

#include <fleetd/api/robot_protocol.hpp>
#include <fleetd/core/mission.hpp>
#include <fleetd/core/pddl.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/core/validator.hpp>
#include <fleetd/json/error.hpp>
#include <fleetd/json/mission_json.hpp>
#include <fleetd/json/world_json.hpp>
#include <fleetd/server/dispatcher.hpp>
#include <fleetd/server/report_checks.hpp>
#include <fleetd/server/worker_pool.hpp>
#include <fleetd/storage/records.hpp>
#include <fleetd/storage/sqlite.hpp>  // storage::Error

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <atomic>
#include <future>
#include <map>
#include <mutex>
#include <random>
#include <thread>
#include <unordered_map>

namespace fleetd::server {

using api::ApiError;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

bool is_terminal(const std::string& status) {
  return status == "completed" || status == "failed" || status == "cancelled";
}

/// Server-chosen mission ids: "m-" + the time in ms (11 hex digits) + a 5-hex-digit sequence that starts at a
/// random point each millisecond. Time first, so that ids sort in creation order and the primary-key index
/// grows at its right edge (a batch dirties one index page, not one per mission); the sequence makes the ids
/// of one process unique, and two processes in the same millisecond unlikely to meet. A client's ids share
/// the namespace; the primary key is the backstop.
std::string new_mission_id() {
  static std::mutex mu;
  static std::mt19937_64 gen{std::random_device{}()};
  static unsigned long long last_ms = 0, seq = 0;
  const auto now = static_cast<unsigned long long>(
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count());
  std::lock_guard lk(mu);
  if (now > last_ms) {
    last_ms = now;
    seq = gen() & 0x7ffffULL;  // the lower half: at least half a million ids left in this millisecond
  } else if (++seq > 0xfffffULL) {  // the clock went back, or a million ids in a millisecond: borrow the next
    ++last_ms;
    seq = 0;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, "m-%011llx%05llx", last_ms & 0xfffffffffffULL, seq);
  return buf;
}

/// "robots[0].speed" -> "speed": element bodies are parsed inside a wrapper document.
std::string strip_wrapper(const std::string& field, const std::string& array) {
  auto prefix = array + "[0]";
  if (field.rfind(prefix, 0) != 0) return field;
  auto rest = field.substr(prefix.size());
  return rest.empty() ? std::string{} : rest.substr(1);
}

[[noreturn]] void throw_json_error(const fleetd::json::JsonError& e, int status, const std::string& array = {}) {
  std::string field = array.empty() ? e.field : strip_wrapper(e.field, array);
  throw ApiError(status, e.code, e.what(), field);
}

}  // namespace

const std::vector<std::string>& Fleet::event_kinds() {
  static const std::vector<std::string> k = {
      "mission_status", "plan_created",   "replan",          "action_released", "action_started",
      "action_completed", "action_failed", "action_cancelled", "robot_connection", "robot_position",
      "robot_status",   "fleet_status",   "world_changed"};
  return k;
}

std::set<std::string> Fleet::parse_kinds(const std::string& csv) {
  std::set<std::string> out;
  std::size_t i = 0;
  while (i <= csv.size()) {
    auto j = csv.find(',', i);
    if (j == std::string::npos) j = csv.size();
    auto k = csv.substr(i, j - i);
    if (!k.empty()) {
      if (std::find(event_kinds().begin(), event_kinds().end(), k) == event_kinds().end())
        throw ApiError(400, "bad_value", "unknown event kind '" + k + "'", "kinds");
      out.insert(k);
    }
    i = j + 1;
  }
  return out;
}

// ============================================================================ state
struct RobotLive {
  std::shared_ptr<api::WsConnection> conn;  // the session that said hello; null when disconnected
  bool paused = false;
  bool lost = false;
  Clock::time_point last_seen = Clock::now();
  std::optional<core::Position> position;
};

struct Operator {
  std::shared_ptr<api::WsConnection> conn;
  std::set<std::string> kinds;
};

/// What a mission of the current plan spans: its robot's actions from after the previous mission's end to
/// its own last tagged action (all the robot's remaining actions if none is tagged).
struct MissionSpan {
  std::string id;
  core::RobotId robot;
  std::vector<std::size_t> actions;
};

struct Fleet::Impl {
  Config cfg;
  storage::Store& store;
  WorkerPool& pool;
  api::Metrics& metrics;

  mutable std::mutex mu;
  std::condition_variable cv;
  bool stopping = false;
  bool started = false;
  std::thread planner_thread, monitor_thread;

  core::WorldSpec spec;
  // which names the spec has: changes when the world is replaced or edited (not when robots move or places
  // are blocked); unique across Fleet instances, so a per-thread cache can key on it alone
  std::uint64_t names_generation = 0;
  void names_changed() {
    static std::atomic<std::uint64_t> counter{0};
    names_generation = ++counter;
  }
  std::map<std::string, RobotLive> live;  // by robot name
  std::vector<storage::MissionRecord> queued;  // oldest first
  std::set<std::string> round_missions;        // ids in the round being planned
  std::set<std::string> cancelled_in_round;
  bool plan_wanted = false;
  bool planning = false;

  // the current plan
  std::int64_t plan_id = 0;
  std::shared_ptr<const core::World> plan_world;
  std::vector<core::MissionSpec> plan_missions;
  std::vector<MissionSpan> spans;
  std::map<std::string, std::string> mission_status;  // of the plan's missions (cache of the store)
  core::Plan plan_core;                      // the plan the dispatcher runs (its actions are dispatcher.actions())
  std::vector<std::string> ext_ids;          // per action: the id robots know it by (kept across a re-plan)
  std::map<std::string, std::size_t> ext_index;
  Dispatcher dispatcher;
  // failure reports waiting for the next policy re-plan (coalesced: one re-plan for a burst)
  std::vector<core::FailureReport> pending_reports;
  Clock::time_point reports_due;
  std::unique_ptr<core::ReplanPolicy> policy;
  bool plan_open = false;       // the current plan still has actions to finish
  std::string replan_reason;    // set: when the plan has drained, its unfinished missions are queued again
  bool halted = false;          // fleet paused (emergency stop)

  std::map<std::uint64_t, Operator> operators;

  // Blocks that lift by themselves (a robot's report or an operator said for how long): a place, or a
  // connection in the world's order. Kept in memory only: after a restart such a block stays until someone
  // unblocks it, which errs on the safe side.
  struct BlockKey {
    std::string place, from, to;  // place set, or from and to
    auto operator<=>(const BlockKey&) const = default;
  };
  std::map<BlockKey, Clock::time_point> block_expiry;
  std::uint64_t expiry_changes = 0;  // wakes the monitor when an earlier expiry is set

  Impl(const Config& c, storage::Store& s, WorkerPool& p, api::Metrics& m) : cfg(c), store(s), pool(p), metrics(m) {}

  // ---------------------------------------------------------------- events
  void publish(const std::string& kind, json data, bool durable = true) {
    std::int64_t seq = durable ? store.append_event(kind, data.dump(-1, ' ', false, json::error_handler_t::replace)) : 0;
    broadcast(kind, std::move(data), seq);
  }

  /// Sends an event (already in the store under `seq`, or 0 for the transient kinds) to the operators.
  void broadcast(const std::string& kind, json data, std::int64_t seq) {
    if (operators.empty()) return;
    json ev = {{"type", "event"}, {"kind", kind}, {"seq", seq}, {"at_ms", now_ms()}, {"data", std::move(data)}};
    std::string text;
    for (auto it = operators.begin(); it != operators.end();) {
      auto& op = it->second;
      if (!op.kinds.empty() && !op.kinds.count(kind)) {
        ++it;
        continue;
      }
      if (text.empty()) text = ev.dump(-1, ' ', false, json::error_handler_t::replace);
      if (!op.conn->send(text)) {
        it = operators.erase(it);  // closing or too slow: the transport closes it
        continue;
      }
      ++it;
    }
  }

  void set_mission_status(const std::string& id, const std::string& status, const std::string& reason = {}) {
    store.update_mission_status(id, status, reason);
    mission_status[id] = status;
    json d = {{"mission", id}, {"status", status}};
    if (!reason.empty()) d["reason"] = reason;
    publish("mission_status", d);
    metrics.add("fleetd_missions_total", {{"status", status}});
  }

  // ---------------------------------------------------------------- group commit of submissions
  // Validated submissions wait in commit_queue; a flush stores everything queued in one transaction and
  // answers each (its 201, or the error that refused it) only after that commit. Over HTTP the flush is
  // posted to the I/O thread behind the requests already read, so the submissions that arrive together
  // share one WAL write instead of one each. SQLite writes without the fleet's lock, so with several I/O
  // threads the others go on validating and answering meanwhile (docs/rest-api.md, "Group commit").
  struct Submission {
    std::vector<storage::MissionRecord> records;
    Fleet::SubmitDone done;
  };
  std::mutex commit_order_mu;  // held by a flush while it stores and announces (before the locks below)
  std::mutex commit_mu;        // guards commit_queue only (taken after mu or alone, never before mu)
  std::vector<Submission> commit_queue;
  bool committing = false;             // under mu: submissions are taken (false before start, after stop)
  std::set<std::string> pending_ids;   // under mu: ids queued but not yet in memory (a second use is a 409)
  std::set<std::string> cancelled_pending;  // under mu: pending ids an operator cancelled once stored

  void flush() {
    std::vector<Submission> take;
    std::vector<std::exception_ptr> errors;
    {
      std::lock_guard order(commit_order_mu);  // flushes store and announce in turn, in seq order
      {
        std::lock_guard clk(commit_mu);
        take.swap(commit_queue);
      }
      if (take.empty()) return;
      errors = commit(take);
    }
    for (std::size_t i = 0; i < take.size(); ++i) {
      if (errors[i]) {
        spdlog::log(is_api_error(errors[i]) ? spdlog::level::info : spdlog::level::err,
                    "mission submission not stored: {}", describe(errors[i]));
        take[i].done({}, errors[i]);
      } else {
        take[i].done(std::move(take[i].records), nullptr);
      }
    }
  }

  /// Stores the submissions (each all or nothing, the lot in one commit) and queues the stored ones for
  /// planning. Returns each one's error, if it was refused.
  std::vector<std::exception_ptr> commit(std::vector<Submission>& take) {
    const auto queued_event = [](const std::string& id) { return json{{"mission", id}, {"status", "queued"}}; };
    std::vector<std::exception_ptr> errors(take.size());
    std::vector<std::vector<std::int64_t>> seqs(take.size());
    // Durable first, without the fleet's lock (the store has its own): what the rest of the fleet sees of
    // them comes after, under the lock.
    try {
      storage::Store::Batch batch(store);
      for (std::size_t i = 0; i < take.size(); ++i) {
        std::vector<storage::NewEvent> events;
        for (const auto& r : take[i].records) {
          // the same text queued_event(id).dump() gives, without building the value for every submission
          events.push_back({"mission_status", "{\"mission\":" + json(r.spec.id).dump(-1, ' ', false, json::error_handler_t::replace) +
                                                  ",\"status\":\"queued\"}"});
        }
        try {
          seqs[i] = store.insert_missions(take[i].records, events);  // all or nothing, on its own
        } catch (const storage::Error& e) {
          errors[i] = e.is_constraint() ? std::make_exception_ptr(ApiError(409, "conflict", e.what()))
                                        : std::current_exception();
        } catch (...) {
          errors[i] = std::current_exception();
        }
      }
      batch.commit();  // durable from here
    } catch (...) {
      // the commit failed: nothing of the batch is stored, and every submission in it says so
      for (auto& e : errors)
        if (!e) e = std::current_exception();
    }
    {
      std::lock_guard lk(mu);
      std::size_t stored = 0;
      for (std::size_t i = 0; i < take.size(); ++i) {
        for (const auto& r : take[i].records) pending_ids.erase(r.spec.id);
        if (errors[i]) continue;
        // operators hear of them once they are durable
        for (std::size_t k = 0; k < take[i].records.size(); ++k) {
          const auto& r = take[i].records[k];
          if (!operators.empty()) broadcast("mission_status", queued_event(r.spec.id), seqs[i][k]);
          // cancelled between its commit and now (cancel saw it stored): it is not planned
          if (cancelled_pending.erase(r.spec.id)) continue;
          queued.push_back(r);
          ++stored;
        }
      }
      if (stored > 0) {
        metrics.add("fleetd_missions_total", {{"status", "queued"}}, static_cast<double>(stored));
        // new missions are planned together with what the fleet is doing: running actions finish, the rest
        // of the current plan is planned again with them (rather than waiting behind a long plan)
        if (plan_open && replan_reason.empty()) replan("new missions submitted");
        plan_wanted = true;
        // wake the planner only when it can start a round (not while the fleet is paused, say)
        if (can_plan()) cv.notify_all();
      }
    }
    return errors;
  }

  static bool is_api_error(const std::exception_ptr& e) {
    try {
      std::rethrow_exception(e);
    } catch (const ApiError&) {
      return true;
    } catch (...) {
      return false;
    }
  }

  static std::string describe(const std::exception_ptr& e) {
    try {
      std::rethrow_exception(e);
    } catch (const std::exception& x) {
      return x.what();
    } catch (...) {
      return "unknown error";
    }
  }

  // ---------------------------------------------------------------- robots
  const core::RobotSpec* robot_spec(const std::string& name) const {
    for (const auto& r : spec.robots)
      if (r.name == name) return &r;
    return nullptr;
  }
  core::RobotSpec* robot_spec_mut(const std::string& name) {
    for (auto& r : spec.robots)
      if (r.name == name) return &r;
    return nullptr;
  }

  std::optional<core::RobotId> plan_robot(const std::string& name) const {
    if (!plan_world) return std::nullopt;
    return plan_world->find_robot(name);
  }

  std::string robot_status(const std::string& name) const {
    const auto* r = robot_spec(name);
    if (!r) return "unknown";
    if (r->status == core::RobotStatus::out_of_service) return "out_of_service";
    auto it = live.find(name);
    if (it != live.end() && it->second.lost) return "lost";
    if (it != live.end() && it->second.paused) return "paused";
    if (auto id = plan_robot(name); id && plan_open && dispatcher.current(*id)) return "busy";
    return "idle";
  }

  void update_ready(const std::string& name) {
    auto id = plan_robot(name);
    if (!id) return;
    auto it = live.find(name);
    bool ready = it != live.end() && it->second.conn && !it->second.paused && !it->second.lost;
    dispatcher.set_ready(*id, ready);
  }

  void send_to_robot(const std::string& name, const std::string& text) {
    auto it = live.find(name);
    if (it != live.end() && it->second.conn) it->second.conn->send(text);
  }

  std::string action_id(std::size_t i) const {
    return i < ext_ids.size() ? ext_ids[i] : std::to_string(plan_id) + "." + std::to_string(i);
  }

  api::robot::ActionOut action_out(std::size_t i) const {
    const auto& a = dispatcher.actions()[i];
    const auto& w = *plan_world;
    api::robot::ActionOut o;
    o.id = action_id(i);
    o.type = std::string(core::to_string(a.type));
    if (a.from.valid()) o.from = w.place(a.from).name;
    if (a.place.valid()) o.place = w.place(a.place).name;
    if (a.object.valid()) o.object = w.object(a.object).name;
    o.planned_start_ms = a.start;
    o.duration_ms = a.duration;
    if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < plan_missions.size()) o.mission = plan_missions[a.mission].id;
    return o;
  }

  json action_event(std::size_t i) const {
    auto j = api::robot::action_json(action_out(i));
    j["robot"] = plan_world->robot(dispatcher.actions()[i].robot).name;
    j["plan"] = plan_id;
    return j;
  }

  void set_action_state(std::size_t i, ActionState s) { store.update_action_state(plan_id, static_cast<std::int64_t>(i), to_string(s)); }

  /// Releases whatever the dependency graph allows and sends it.
  void pump() {
    if (!plan_open) return;
    for (auto i : dispatcher.release()) {
      set_action_state(i, ActionState::released);
      const auto& robot = plan_world->robot(dispatcher.actions()[i].robot).name;
      send_to_robot(robot, api::robot::action(action_out(i)));
      publish("action_released", action_event(i));
      metrics.add("fleetd_actions_total", {{"event", "released"}});
    }
  }

  // ---------------------------------------------------------------- the current plan
  void build_spans() {
    spans.clear();
    std::map<std::uint32_t, std::vector<std::size_t>> per_robot;
    const auto& acts = dispatcher.actions();
    std::vector<std::size_t> order(acts.size());
    for (std::size_t i = 0; i < acts.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](auto a, auto b) { return acts[a].start < acts[b].start; });
    for (auto i : order) per_robot[acts[i].robot.v].push_back(i);
    for (std::size_t m = 0; m < plan_missions.size(); ++m) {
      // the robot: the plan's assignment, else the robot of any tagged action
      std::optional<core::RobotId> robot;
      for (std::size_t i = 0; i < acts.size(); ++i)
        if (acts[i].mission == static_cast<std::int32_t>(m)) robot = acts[i].robot;
      if (!robot) continue;
      spans.push_back({plan_missions[m].id, *robot, {}});
    }
    for (auto& [r, list] : per_robot) {
      std::size_t from = 0;
      // missions of this robot in the order their last tagged action appears
      std::vector<std::pair<std::size_t, MissionSpan*>> ends;
      for (auto& s : spans) {
        if (s.robot.v != r) continue;
        std::size_t last = 0;
        bool any = false;
        for (std::size_t k = 0; k < list.size(); ++k)
          if (acts[list[k]].mission >= 0 && plan_missions[acts[list[k]].mission].id == s.id) last = k, any = true;
        ends.emplace_back(any ? last : list.size() - 1, &s);
      }
      std::sort(ends.begin(), ends.end(), [](auto& a, auto& b) { return a.first < b.first; });
      for (auto& [end, s] : ends) {
        for (std::size_t k = from; k <= end && k < list.size(); ++k) s->actions.push_back(list[k]);
        from = std::max(from, end + 1);
      }
    }
  }

  void track_missions() {
    for (const auto& s : spans) {
      auto st = mission_status[s.id];
      if (is_terminal(st)) continue;
      bool any_started = false, all_done = !s.actions.empty();
      for (auto i : s.actions) {
        auto a = dispatcher.state(i);
        if (a == ActionState::started || a == ActionState::completed) any_started = true;
        if (a != ActionState::completed) all_done = false;
      }
      if (all_done) {
        set_mission_status(s.id, "completed");
      } else if (any_started && st == "planned") {
        set_mission_status(s.id, "executing");
      }
    }
  }

  /// Called after every change of the plan's state: closes a drained plan and asks for the next round.
  void settle() {
    if (!plan_open) return;
    track_missions();
    if (!dispatcher.finished()) return;
    plan_open = false;
    for (const auto& m : plan_missions) {
      auto st = mission_status[m.id];
      if (is_terminal(st)) continue;
      bool has_work = std::any_of(spans.begin(), spans.end(), [&](auto& s) { return s.id == m.id && !s.actions.empty(); });
      if (!replan_reason.empty()) {
        requeue(m.id, "re-planned: " + replan_reason);
      } else if (!has_work) {
        set_mission_status(m.id, "completed");  // planned with nothing to do (the robot was there already)
      } else {
        set_mission_status(m.id, "failed", "the plan ended without completing it");
      }
    }
    replan_reason.clear();
    plan_wanted = true;
    cv.notify_all();
  }

  void requeue(const std::string& id, const std::string& reason) {
    set_mission_status(id, "queued", reason);
    if (auto rec = store.get_mission(id)) queued.push_back(*rec);
  }

  /// Cancels what has not started; once started actions finish, the unfinished missions are planned again.
  void replan(const std::string& reason) {
    if (!plan_open) return;
    replan_reason = reason;
    const auto before = dispatcher.states();
    for (auto i : dispatcher.cancel_unstarted()) {
      const auto& robot = plan_world->robot(dispatcher.actions()[i].robot).name;
      send_to_robot(robot, api::robot::cancel(action_id(i), "re-planning: " + reason));
    }
    for (std::size_t i = 0; i < dispatcher.actions().size(); ++i)
      if (dispatcher.state(i) == ActionState::cancelled && before[i] != ActionState::cancelled) {
        set_action_state(i, ActionState::cancelled);
        publish("action_cancelled", action_event(i));
      }
    publish("replan", {{"plan", plan_id}, {"reason", reason}, {"scope", "fleet"}, {"mode", "drain"}});
    metrics.add("fleetd_replans_total", {{"scope", "drain"}});
    settle();
  }

  void install_plan(std::int64_t id, std::shared_ptr<const core::World> world, std::vector<core::MissionSpec> missions,
                    std::vector<core::Action> actions, std::vector<ActionState> states) {
    plan_id = id;
    plan_world = std::move(world);
    plan_missions = std::move(missions);
    mission_status.clear();
    dispatcher.load(std::move(actions), std::move(states), plan_world->robot_count());
    dispatcher.set_halted(halted);
    ext_ids.clear();
    ext_index.clear();
    for (std::size_t i = 0; i < dispatcher.actions().size(); ++i) {
      ext_ids.push_back(std::to_string(plan_id) + "." + std::to_string(i));
      ext_index[ext_ids.back()] = i;
    }
    plan_open = true;
    build_spans();
    for (const auto& r : spec.robots) update_ready(r.name);
  }

  // ---------------------------------------------------------------- re-planning on failure (core::ReplanPolicy)
  /// The robot has an action of the current plan that is not final.
  bool robot_has_work(core::RobotId r) const {
    const auto& acts = dispatcher.actions();
    for (std::size_t i = 0; i < acts.size(); ++i)
      if (acts[i].robot == r && !is_final(dispatcher.state(i))) return true;
    return false;
  }

  /// A lost robot that talks again is back in service (the plan it was left out of stays as it is).
  void restore_if_lost(const std::string& name) {
    if (auto* rs = robot_spec_mut(name); rs && rs->status == core::RobotStatus::lost) {
      rs->status = live[name].paused ? core::RobotStatus::paused : core::RobotStatus::idle;
      store.set_robot_state(name, rs->place, rs->status);
    }
  }

  /// Queues a failure for the next policy re-plan. Without an open plan there is nothing to re-plan around:
  /// the next planning round starts from the changed world. While a whole-fleet re-plan is draining the
  /// plan, that re-plan takes the change in.
  void report_trouble(core::FailureReport rep, const std::string& why) {
    if (!plan_open) {
      plan_wanted = true;
      cv.notify_all();
      return;
    }
    if (!replan_reason.empty()) {
      abandon_troubled({rep});
      settle();
      return;
    }
    (void)why;
    if (pending_reports.empty())
      reports_due = Clock::now() + std::chrono::milliseconds(std::max<std::int64_t>(cfg.batch_window_ms, 50));
    pending_reports.push_back(std::move(rep));
    cv.notify_all();
  }

  /// Broken and lost robots will not end their actions: mark them failed so a draining plan can close.
  void abandon_troubled(const std::vector<core::FailureReport>& reports) {
    for (const auto& rep : reports) {
      if (rep.kind != core::ReportKind::breakdown && rep.kind != core::ReportKind::lost) continue;
      auto id = plan_robot(rep.robot);
      if (!id) continue;
      for (auto i : dispatcher.in_flight(*id))
        if (dispatcher.failed(*id, i) == Dispatcher::Refusal::none) set_action_state(i, ActionState::failed);
    }
  }

  /// The world before `a` happened (the opposite of its effect on robots and objects).
  static void unapply(core::WorldSpec& s, const core::World& w, const core::Action& a) {
    if (!a.robot.valid() || a.robot.v >= s.robots.size()) return;
    auto& rs = s.robots[a.robot.v];
    if (a.type == core::ActionType::goto_place && a.from.valid()) rs.place = w.place(a.from).name;
    if (a.object.valid() && a.object.v < s.objects.size()) {
      auto& o = s.objects[a.object.v];
      if (a.type == core::ActionType::pick_up) {
        o.place = w.place(a.place).name;
        o.used_by.clear();
        o.used_from.clear();
      } else if (a.type == core::ActionType::drop_off) {
        o.place.clear();
        o.used_by = rs.name;
        o.used_from.clear();
      }
    }
  }

  json replan_event_json(const core::ReplanOutcome& out) const {
    auto e = core::to_event(out);
    json changes = json::array();
    for (const auto& c : e.changes) {
      json j = {{"kind", c.kind}};
      for (auto [k, v] : {std::pair{"from", &c.from}, {"to", &c.to}, {"place", &c.place}, {"robot", &c.robot}, {"object", &c.object}})
        if (!v->empty()) j[k] = *v;
      if (c.expires_in) j["expires_in_ms"] = *c.expires_in;
      changes.push_back(j);
    }
    return {{"status", e.status}, {"trouble", e.trouble}, {"scope", e.scope}, {"reason", e.reason},
            {"escalated", e.escalated}, {"valid", e.valid}, {"troubled_robots", e.troubled_robots},
            {"replanned_robots", e.replanned_robots}, {"failed_missions", e.failed_missions},
            {"completed_missions", e.completed_missions}, {"changes", changes}, {"epoch_ms", e.epoch},
            {"makespan_ms", e.makespan},
            {"times", {{"state_ms", e.times.state_ms}, {"coarse_ms", e.times.coarse_ms}, {"fine_ms", e.times.fine_ms},
                       {"planner_ms", e.times.planner_ms}, {"merge_ms", e.times.merge_ms}, {"total_ms", e.times.total_ms}}}};
  }

  /// One re-plan for every report pending: the policy chooses the scope (the troubled group, or the fleet
  /// for a breakdown or an operator's request) and plans from the dispatcher's state. Kept robots' remaining
  /// actions continue; an action that is released or running when the re-plan happens keeps its id and
  /// state, so its robot is neither told again nor cancelled. Runs under the lock (a re-plan takes about a
  /// millisecond), so the state it plans from cannot move meanwhile.
  void policy_replan() {
    auto reports = std::move(pending_reports);
    pending_reports.clear();
    if (reports.empty()) return;
    if (!plan_open || !plan_world) {
      plan_wanted = true;
      return;
    }
    if (!replan_reason.empty()) {  // a whole-fleet re-plan is draining the plan: it takes the changes in
      abandon_troubled(reports);
      settle();
      return;
    }
    const auto& w = *plan_world;
    const auto& acts = dispatcher.actions();
    if (plan_core.actions.size() != acts.size()) {
      abandon_troubled(reports);
      return replan("the plan in execution cannot be re-planned in part");
    }
    // per robot: its actions in start order (as the policy and the dependency graph order them)
    const auto n = w.robot_count();
    std::vector<std::vector<std::size_t>> by_robot(n);
    {
      std::vector<std::size_t> order(acts.size());
      for (std::size_t i = 0; i < acts.size(); ++i) order[i] = i;
      std::stable_sort(order.begin(), order.end(), [&](auto a, auto b) { return acts[a].start < acts[b].start; });
      for (auto i : order)
        if (acts[i].robot.valid() && acts[i].robot.v < n) by_robot[acts[i].robot.v].push_back(i);
    }
    std::set<std::string> broken, blocked_reporters;
    for (const auto& r : reports) {
      if (r.kind == core::ReportKind::breakdown || r.kind == core::ReportKind::lost) broken.insert(r.robot);
      if (r.kind == core::ReportKind::blocked_connection || r.kind == core::ReportKind::blocked_place)
        blocked_reporters.insert(r.robot);
    }
    core::ReplanInput in;
    in.world = plan_world.get();
    in.plan = &plan_core;
    in.missions = &plan_missions;
    in.reports = reports;
    std::vector<std::optional<std::size_t>> carried(n);  // the robot's in-flight action that keeps running
    core::Millis now = 0;
    for (std::uint32_t r = 0; r < n; ++r) {
      const auto& list = by_robot[r];
      const auto& name = w.robot(core::RobotId{r}).name;
      core::RobotProgress p;
      p.robot = name;
      while (p.completed < list.size() && dispatcher.state(list[p.completed]) == ActionState::completed) ++p.completed;
      if (p.completed < list.size()) {
        const auto i = list[p.completed];
        const auto st = dispatcher.state(i);
        // released counts as running: the robot may be starting it, so it is kept rather than cancelled
        if (st == ActionState::released || st == ActionState::started) {
          p.in_progress = true;
          if (!broken.count(name)) carried[r] = i;
        } else if (st == ActionState::failed) {
          // a blocked move never happened (the robot is planned from where it started); a broken robot's
          // action is abandoned where it stopped
          p.in_progress = !blocked_reporters.count(name) || broken.count(name);
        }
      }
      for (std::size_t k = 0; k < p.completed; ++k) now = std::max(now, acts[list[k]].end());
      if (p.in_progress) now = std::max(now, acts[list[p.completed]].start);
      in.state.robots.push_back(p);
    }
    in.state.now = now;
    if (!policy) {
      core::ReplanOptions opt;
      opt.plan.seed = cfg.seed;
      opt.plan.deadline_ms = cfg.planning_deadline_ms;
      policy = std::make_unique<core::ReplanPolicy>(core::make_planner(cfg.planner), opt);
    }
    core::InlineExecutor exec;  // the lock is held: the planner must not wait for pool threads
    core::ReplanOutcome out;
    std::string trouble;
    for (const auto& r : reports)
      trouble += (trouble.empty() ? "" : ", ") + std::string(core::to_string(r.kind)) + (r.robot.empty() ? "" : " " + r.robot);
    try {
      out = policy->replan(in, exec);
    } catch (const std::exception& e) {
      out.status = core::ReplanStatus::rejected;
      out.reason = std::string("re-planning error: ") + e.what();
    }
    const auto fallback = [&](const std::string& why) {
      spdlog::warn("policy re-plan of plan {} not used ({}): {}; the whole fleet is re-planned", plan_id,
                   core::to_string(out.status), why);
      abandon_troubled(reports);
      replan(trouble + ": " + why);
    };
    if (out.status != core::ReplanStatus::replanned) return fallback(out.reason.empty() ? "no plan" : out.reason);

    // the new plan on a timeline from the earliest running action (starts >= 0), and the world then
    core::Millis base = 0;
    for (const auto& a : out.running) base = std::min(base, a.start);
    std::vector<core::Action> actions;
    std::vector<ActionState> states;
    std::vector<std::string> carried_ids;
    std::vector<std::size_t> carried_old;
    for (auto a : out.running) {
      std::optional<std::size_t> old;
      if (a.robot.valid() && a.robot.v < n) old = carried[a.robot.v];
      if (!old) return fallback("running action of robot " + w.robot(a.robot).name + " not in flight");
      a.start -= base;
      actions.push_back(a);
      states.push_back(dispatcher.state(*old));
      carried_ids.push_back(action_id(*old));
      carried_old.push_back(*old);
    }
    for (auto a : out.plan.actions) {
      a.start -= base;
      actions.push_back(a);
      states.push_back(ActionState::pending);
    }
    core::Plan next = out.plan;
    next.actions = actions;
    for (auto& a : next.coarse) a.start -= base;
    next.stats.makespan -= base;
    auto start_spec = out.world;
    for (auto it = out.running.rbegin(); it != out.running.rend(); ++it) unapply(start_spec, w, *it);
    std::shared_ptr<const core::World> next_world;
    storage::PlanRecord record;
    try {
      next_world = std::make_shared<const core::World>(start_spec);
      record = storage::to_record(*next_world, next, out.missions);
    } catch (const std::exception& e) {
      return fallback(std::string("the merged plan cannot be stored: ") + e.what());
    }
    record.created_at_ms = now_ms();

    // the world changes: blocks (already in the map), broken and lost robots, objects left behind
    for (const auto& c : out.changes) {
      using K = core::WorldChange::Kind;
      if (c.kind == K::block_connection) {
        for (auto& sc : spec.connections)
          if ((sc.from == c.from && sc.to == c.to) || (sc.from == c.to && sc.to == c.from)) sc.blocked = true;
        store.set_connection_blocked(c.from, c.to, true);
      } else if (c.kind == K::block_place) {
        for (auto& sp : spec.places)
          if (sp.name == c.place) sp.blocked = true;
        store.set_place_blocked(c.place, true);
      } else if (c.kind == K::robot_out_of_service || c.kind == K::robot_lost) {
        if (auto* rs = robot_spec_mut(c.robot)) {
          rs->status = c.kind == K::robot_lost ? core::RobotStatus::lost : core::RobotStatus::out_of_service;
          if (!c.place.empty()) rs->place = c.place;
          store.set_robot_state(c.robot, rs->place, rs->status);
        }
      } else if (c.kind == K::object_left) {
        for (auto& o : spec.objects)
          if (o.name == c.object) {
            o.place = c.place;
            o.used_by.clear();
            o.used_from.clear();
            store.set_object_location(o.name, o.place, o.used_by);
          }
        publish("world_changed", {{"reason", "object " + c.object + " left by robot " + c.robot + " in " + c.place}});
      }
    }

    // the old plan: what is not carried over is cancelled (robots told of released actions)
    const auto old_id = plan_id;
    std::set<std::size_t> kept(carried_old.begin(), carried_old.end());
    for (std::size_t i = 0; i < acts.size(); ++i) {
      const auto st = dispatcher.state(i);
      if (is_final(st) || kept.count(i)) continue;
      if (st == ActionState::released || st == ActionState::started) {
        const auto& robot = w.robot(acts[i].robot).name;
        if (!broken.count(robot)) send_to_robot(robot, api::robot::cancel(action_id(i), "re-planned: " + trouble));
        publish("action_cancelled", action_event(i));
      }
      set_action_state(i, ActionState::cancelled);
    }
    std::map<std::string, std::string> before = mission_status;
    const auto old_missions = plan_missions;

    auto id = store.save_plan(record);
    install_plan(id, next_world, out.missions, actions, states);
    plan_core = std::move(next);
    for (std::size_t k = 0; k < carried_ids.size(); ++k) {
      ext_index.erase(ext_ids[k]);
      ext_ids[k] = carried_ids[k];
      ext_index[ext_ids[k]] = k;
      set_action_state(k, states[k]);
    }
    // missions: done before the re-plan, failed by it, or going on
    std::set<std::string> failed;
    for (const auto& f : plan_core.failures) failed.insert(f.mission);
    for (const auto& m : old_missions) {
      if (std::any_of(out.missions.begin(), out.missions.end(), [&](auto& x) { return x.id == m.id; })) continue;
      auto st = before.count(m.id) ? before[m.id] : std::string();
      mission_status[m.id] = st;
      if (!is_terminal(st)) set_mission_status(m.id, "completed");
    }
    for (std::size_t k = 0; k < out.missions.size(); ++k) {
      const auto& m = out.missions[k];
      auto rec = store.get_mission(m.id);
      std::string st = rec ? rec->status : (before.count(m.id) ? before[m.id] : "planned");
      mission_status[m.id] = st;
      if (failed.count(m.id)) {
        for (const auto& f : plan_core.failures)
          if (f.mission == m.id && st != "failed") set_mission_status(m.id, "failed", f.reason);
      } else if (st == "failed" || st == "queued" || st == "planning") {
        set_mission_status(m.id, "planned", "re-planned: " + trouble);
      }
    }
    auto ev = replan_event_json(out);
    ev["plan"] = id;
    ev["previous_plan"] = old_id;
    ev["reports"] = trouble;
    publish("replan", ev);
    metrics.add("fleetd_replans_total", {{"scope", std::string(core::to_string(out.scope))}});
    publish("plan_created", {{"plan", id}, {"status", core::to_string(plan_core.status)}, {"actions", actions.size()},
                             {"makespan_ms", plan_core.stats.makespan}, {"groups", plan_core.groups.size()},
                             {"replan", core::to_string(out.scope)}});
    spdlog::info("plan {} re-planned as plan {} ({} {}; robots re-planned: {}) in {:.2f} ms", old_id, id,
                 core::to_string(out.trouble), core::to_string(out.scope), out.replanned_robots.size(),
                 out.times.total_ms);
    pump();
    settle();
  }

  // ---------------------------------------------------------------- world changes from execution
  void apply_completion(std::size_t i) {
    const auto& a = dispatcher.actions()[i];
    const auto& w = *plan_world;
    const auto& robot = w.robot(a.robot).name;
    auto* r = robot_spec_mut(robot);
    if (!r) return;
    if (core::is_move(a.type) && a.place.valid()) {
      r->place = w.place(a.place).name;
      store.set_robot_state(robot, r->place, r->status);
      json d = {{"robot", robot}, {"place", r->place}};
      publish("robot_position", d, false);
    }
    if (a.object.valid() && (a.type == core::ActionType::pick_up || a.type == core::ActionType::drop_off)) {
      const auto& name = w.object(a.object).name;
      for (auto& o : spec.objects)
        if (o.name == name) {
          if (a.type == core::ActionType::pick_up) {
            o.place.clear();
            o.used_by = robot;
          } else {
            o.place = w.place(a.place).name;
            o.used_by.clear();
          }
          store.set_object_location(o.name, o.place, o.used_by);
        }
    }
  }

  // ---------------------------------------------------------------- planning loop
  struct Round {
    std::shared_ptr<const core::World> world;
    std::vector<core::MissionSpec> missions;
  };

  bool can_plan() const { return !plan_open && !halted && !queued.empty(); }

  void planning_loop() {
    std::unique_lock lk(mu);
    while (!stopping) {
      cv.wait(lk, [&] { return stopping || (plan_wanted && can_plan()) || !pending_reports.empty(); });
      if (stopping) break;
      if (!pending_reports.empty()) {
        // reports arriving within the window share one re-plan (so do those arriving while it runs: they
        // wait for the lock and make the next one)
        cv.wait_until(lk, reports_due, [&] { return stopping; });
        if (stopping) break;
        policy_replan();
        cv.notify_all();
        continue;
      }
      // let a burst of submissions share the round
      cv.wait_for(lk, std::chrono::milliseconds(cfg.batch_window_ms), [&] { return stopping; });
      if (stopping) break;
      plan_wanted = false;
      if (!can_plan()) continue;
      Round round;
      try {
        round = prepare_round();
      } catch (const std::exception& e) {
        spdlog::error("planning round not started: {}", e.what());
        continue;
      }
      planning = true;
      lk.unlock();
      auto outcome = run_round(round);
      lk.lock();
      planning = false;
      finish_round(round, std::move(outcome));
      cv.notify_all();
    }
  }

  Round prepare_round() {
    auto planning_spec = spec;
    for (auto& r : planning_spec.robots) {
      auto it = live.find(r.name);
      if (it != live.end() && it->second.lost && r.status != core::RobotStatus::out_of_service) r.status = core::RobotStatus::lost;
      if (it != live.end() && it->second.paused && r.status != core::RobotStatus::out_of_service) r.status = core::RobotStatus::paused;
    }
    Round round;
    round.world = std::make_shared<const core::World>(std::move(planning_spec));
    std::stable_sort(queued.begin(), queued.end(), [](const auto& a, const auto& b) { return a.spec.priority > b.spec.priority; });
    round_missions.clear();
    cancelled_in_round.clear();
    for (const auto& m : queued) {
      round.missions.push_back(m.spec);
      round_missions.insert(m.spec.id);
    }
    queued.clear();
    for (const auto& m : round.missions) set_mission_status(m.id, "planning");
    metrics.add("fleetd_planning_rounds_total", {{"outcome", "started"}});
    return round;
  }

  struct Outcome {
    std::optional<core::Plan> plan;
    std::string error;       // planner threw, or the plan broke a rule
    double seconds = 0;
  };

  Outcome run_round(const Round& round) {
    auto started_at = Clock::now();
    auto task = std::make_shared<std::packaged_task<Outcome()>>([this, &round] {
      Outcome out;
      try {
        auto planner = core::make_planner(cfg.planner);
        core::PlanRequest req;
        req.world = round.world.get();
        req.missions = round.missions;
        req.options.seed = cfg.seed;
        req.options.deadline_ms = cfg.planning_deadline_ms;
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
      return out;
    });
    auto fut = task->get_future();
    if (!pool.submit([task] { (*task)(); })) (*task)();  // the pool is stopping: plan on this thread
    auto out = fut.get();
    out.seconds = std::chrono::duration<double>(Clock::now() - started_at).count();
    return out;
  }

  void finish_round(const Round& round, Outcome outcome) {
    metrics.observe("fleetd_planning_seconds", {{"stage", "round"}}, outcome.seconds);
    if (!cancelled_in_round.empty() || (stopping && outcome.plan)) {
      // a mission of the round was cancelled meanwhile (or we are stopping): plan the rest again later
      for (const auto& m : round.missions)
        if (!cancelled_in_round.count(m.id)) requeue(m.id, stopping ? "fleetd stopped while planning" : "");
      round_missions.clear();
      cancelled_in_round.clear();
      plan_wanted = true;
      return;
    }
    round_missions.clear();
    if (!outcome.plan) {
      spdlog::error("planning round failed: {}", outcome.error);
      metrics.add("fleetd_planning_rounds_total", {{"outcome", "error"}});
      for (const auto& m : round.missions) set_mission_status(m.id, "failed", outcome.error);
      return;
    }
    auto& plan = *outcome.plan;
    const auto& t = plan.stats.times;
    for (auto [stage, ms] : {std::pair{"goals", t.goals_ms}, {"allocation", t.allocation_ms}, {"coarse", t.coarse_ms},
                             {"grouping", t.grouping_ms}, {"fine", t.fine_ms}, {"merge", t.merge_ms}, {"total", t.total_ms}})
      metrics.observe("fleetd_planning_seconds", {{"stage", stage}}, ms / 1000.0);
    auto record = storage::to_record(*round.world, plan, round.missions);
    record.created_at_ms = now_ms();
    auto id = store.save_plan(record);
    metrics.add("fleetd_planning_rounds_total", {{"outcome", std::string(core::to_string(plan.status))}});
    std::set<std::string> failed;
    for (const auto& f : plan.failures) {
      failed.insert(f.mission);
      set_mission_status(f.mission, "failed", f.reason);
    }
    install_plan(id, round.world, round.missions, plan.actions, {});
    plan_core = plan;
    for (const auto& m : round.missions) mission_status[m.id] = failed.count(m.id) ? "failed" : "planning";
    for (const auto& m : round.missions)
      if (!failed.count(m.id)) set_mission_status(m.id, "planned");
    json summary = {{"plan", id}, {"status", core::to_string(plan.status)}, {"actions", plan.actions.size()},
                    {"makespan_ms", plan.stats.makespan}, {"groups", plan.groups.size()}};
    publish("plan_created", summary);
    spdlog::info("plan {} ({}): {} missions, {} actions, makespan {} ms, planned in {:.1f} ms", id,
                 core::to_string(plan.status), round.missions.size(), plan.actions.size(), plan.stats.makespan,
                 outcome.seconds * 1000);
    pump();
    settle();
  }

  // ---------------------------------------------------------------- heartbeat monitor
  static BlockKey place_key(const std::string& name) { return {name, {}, {}}; }
  static BlockKey connection_key(const core::ConnectionSpec& c) { return {{}, c.from, c.to}; }
  core::ConnectionSpec* find_connection(const std::string& a, const std::string& b) {
    for (auto& c : spec.connections)
      if ((c.from == a && c.to == b) || (c.from == b && c.to == a)) return &c;
    return nullptr;
  }

  /// Records when the block `key` lifts (none: it stays until unblocked); returns the ms, for reports.
  std::optional<core::Millis> set_expiry(const BlockKey& key, std::optional<double> expires_in_s) {
    if (!expires_in_s) {
      block_expiry.erase(key);
      return std::nullopt;
    }
    auto ms = static_cast<core::Millis>(std::llround(*expires_in_s * 1000.0));
    block_expiry[key] = Clock::now() + std::chrono::milliseconds(ms);
    ++expiry_changes;  // the monitor may be asleep until a later time
    cv.notify_all();
    return ms;
  }

  /// Lifts the blocks whose time has come: in the world, the store and the event stream; the next planning
  /// round may use them again (the plan in execution keeps its way around).
  void lift_expired_blocks(Clock::time_point now) {
    for (auto it = block_expiry.begin(); it != block_expiry.end();) {
      if (it->second > now) {
        ++it;
        continue;
      }
      const BlockKey key = it->first;
      it = block_expiry.erase(it);
      std::string what;
      if (!key.place.empty()) {
        for (auto& p : spec.places)
          if (p.name == key.place && p.blocked) {
            p.blocked = false;
            store.set_place_blocked(key.place, false);
            what = "place " + key.place;
          }
      } else {
        if (auto* c = find_connection(key.from, key.to); c && c->blocked) {
          c->blocked = false;
          store.set_connection_blocked(c->from, c->to, false);
          what = "connection " + c->from + "-" + c->to;
        }
      }
      if (what.empty()) continue;  // unblocked or removed meanwhile
      spdlog::info("{} unblocked: its block expired", what);
      publish("world_changed", {{"reason", what + " unblocked: its block expired"}});
      plan_wanted = true;
      cv.notify_all();
    }
  }

  void monitor_loop() {
    std::unique_lock lk(mu);
    const auto timeout = std::chrono::milliseconds(cfg.heartbeat_timeout_ms);
    const auto tick = std::max(std::chrono::milliseconds(20), timeout / 5);
    while (!stopping) {
      // wake for the next heartbeat check, or sooner for the next block that lifts
      auto wake = Clock::now() + tick;
      for (const auto& [key, at] : block_expiry) wake = std::min(wake, at);
      const auto seen = expiry_changes;
      cv.wait_until(lk, wake, [&] { return stopping || expiry_changes != seen; });
      if (stopping) break;
      auto now = Clock::now();
      {
        storage::Store::Batch batch(store);
        lift_expired_blocks(now);
      }
      for (auto& [name, r] : live) {
        if (r.lost || now - r.last_seen < timeout) continue;
        // a robot is lost when it went silent on an open session, or went away with work in flight;
        // one that is merely offline with nothing to do is not
        auto id = plan_robot(name);
        bool has_work = id && plan_open && dispatcher.current(*id).has_value();
        if (!r.conn && !has_work) continue;
        r.lost = true;
        update_ready(name);
        spdlog::warn("robot {} lost: no heartbeat for {} ms", name, cfg.heartbeat_timeout_ms);
        publish("robot_status", {{"robot", name}, {"status", "lost"}});
        // with work left in the plan, it is a breakdown: the fleet is re-planned without it
        if (id && plan_open && robot_has_work(*id)) {
          if (auto* rs = robot_spec_mut(name); rs && rs->status != core::RobotStatus::out_of_service) {
            rs->status = core::RobotStatus::lost;
            store.set_robot_state(name, rs->place, rs->status);
          }
          core::FailureReport rep;
          rep.kind = core::ReportKind::lost;
          rep.robot = name;
          report_trouble(std::move(rep), "robot " + name + " lost");
        }
      }
    }
  }

  // ---------------------------------------------------------------- robot messages
  void robot_message(const std::string& name, const std::shared_ptr<api::WsConnection>& conn, std::string_view text) {
    metrics.add("fleetd_robot_messages_total");
    api::robot::Inbound msg;
    try {
      msg = api::robot::parse(text);
    } catch (const api::robot::ProtocolError& e) {
      conn->send(api::robot::error(e.code(), e.what(), e.field()));
      return;
    }
    auto& r = live[name];
    const bool active = r.conn == conn;
    if (auto* h = std::get_if<api::robot::Hello>(&msg)) return hello(name, conn, *h);
    if (!active) {
      conn->send(api::robot::error("hello_first", "say hello before anything else"));
      return;
    }
    r.last_seen = Clock::now();
    if (r.lost) {
      r.lost = false;
      restore_if_lost(name);
      update_ready(name);
      publish("robot_status", {{"robot", name}, {"status", robot_status(name)}});
      pump();
    }
    if (auto* hb = std::get_if<api::robot::Heartbeat>(&msg)) {
      if (hb->x && hb->y) r.position = core::Position{*hb->x, *hb->y};
      json d = {{"robot", name}};
      if (!hb->place.empty()) d["reported_place"] = hb->place;
      if (const auto* rs = robot_spec(name)) d["place"] = rs->place;
      if (r.position) d["position"] = {{"x", r.position->x}, {"y", r.position->y}};
      publish("robot_position", d, false);
      return;
    }
    std::string id;
    std::visit([&](const auto& m) {
      if constexpr (requires { m.action_id; }) id = m.action_id;
    }, msg);
    auto index = resolve_action(name, id, conn);
    if (!index) return;
    Dispatcher::Refusal refusal = Dispatcher::Refusal::none;
    auto robot = *plan_robot(name);
    if (std::holds_alternative<api::robot::ActionStarted>(msg)) {
      refusal = dispatcher.started(robot, *index);
      if (refusal == Dispatcher::Refusal::none) {
        set_action_state(*index, ActionState::started);
        publish("action_started", action_event(*index));
      }
    } else if (std::holds_alternative<api::robot::ActionCompleted>(msg)) {
      refusal = dispatcher.completed(robot, *index);
      if (refusal == Dispatcher::Refusal::none) {
        set_action_state(*index, ActionState::completed);
        apply_completion(*index);
        publish("action_completed", action_event(*index));
        metrics.add("fleetd_actions_total", {{"event", "completed"}});
        pump();
      }
    } else if (auto* f = std::get_if<api::robot::ActionFailed>(&msg)) {
      // believed only if the plan and the map make it possible (report_checks.hpp)
      if (auto bad = check_failure_report(*plan_world, dispatcher.actions(), dispatcher.states(), *index, spec, *f))
        return (void)conn->send(api::robot::error(bad->code, bad->message, bad->field));
      refusal = dispatcher.failed(robot, *index);
      if (refusal == Dispatcher::Refusal::none) {
        set_action_state(*index, ActionState::failed);
        metrics.add("fleetd_actions_total", {{"event", "failed"}});
        auto ev = action_event(*index);
        ev["reason"] = api::robot::to_string(f->reason);
        if (!f->message.empty()) ev["message"] = f->message;
        publish("action_failed", ev);
        action_failed(name, *index, *f);
      }
    }
    if (refusal != Dispatcher::Refusal::none) {
      static const char* codes[] = {"", "unknown_action", "not_your_action", "out_of_order"};
      conn->send(api::robot::error(codes[static_cast<int>(refusal)],
                                   "action " + id + " is " + std::string(to_string(dispatcher.state(*index))) +
                                       "; the report is ignored",
                                   "action_id"));
      return;
    }
    settle();
  }

  std::optional<std::size_t> resolve_action(const std::string& name, const std::string& id,
                                            const std::shared_ptr<api::WsConnection>& conn) {
    auto it = ext_index.find(id);
    if (it == ext_index.end() || !plan_world || it->second >= dispatcher.actions().size()) {
      conn->send(api::robot::error("unknown_action", "no action '" + id + "' in the current plan", "action_id"));
      return std::nullopt;
    }
    const auto i = it->second;
    if (plan_world->robot(dispatcher.actions()[i].robot).name != name) {
      conn->send(api::robot::error("not_your_action", "action '" + id + "' belongs to another robot", "action_id"));
      return std::nullopt;
    }
    return i;
  }

  void action_failed(const std::string& robot, std::size_t index, const api::robot::ActionFailed& f) {
    using api::robot::FailureReason;
    const auto& a = dispatcher.actions()[index];
    std::string why;
    if (f.reason == FailureReason::blocked) {
      std::optional<core::Millis> expires;
      if (!f.connection_from.empty()) {
        auto* c = find_connection(f.connection_from, f.connection_to);
        if (c) {
          c->blocked = true;
          expires = set_expiry(connection_key(*c), f.expires_in_s);
        }
        store.set_connection_blocked(f.connection_from, f.connection_to, true);
        why = "connection " + f.connection_from + "-" + f.connection_to + " blocked";
      } else {
        bool known = false;
        for (auto& p : spec.places)
          if (p.name == f.place) p.blocked = known = true;
        if (known) expires = set_expiry(place_key(f.place), f.expires_in_s);
        store.set_place_blocked(f.place, true);
        why = "place " + f.place + " blocked";
      }
      json changed = {{"reason", why}};
      if (expires) changed["expires_in_s"] = static_cast<double>(*expires) / 1000.0;
      publish("world_changed", changed);
      core::FailureReport rep;
      rep.robot = robot;
      rep.expires_in = expires;
      if (!f.connection_from.empty()) {
        rep.kind = core::ReportKind::blocked_connection;
        rep.from = f.connection_from;
        rep.to = f.connection_to;
      } else {
        rep.kind = core::ReportKind::blocked_place;
        rep.place = f.place;
      }
      spdlog::warn("action {} failed: {}", action_id(index), why);
      return report_trouble(std::move(rep), why);
    } else if (f.reason == FailureReason::breakdown) {
      if (auto* r = robot_spec_mut(robot)) {
        r->status = core::RobotStatus::out_of_service;
        store.set_robot_state(robot, r->place, r->status);
      }
      publish("robot_status", {{"robot", robot}, {"status", "out_of_service"}});
      why = "robot " + robot + " broke down";
      core::FailureReport rep;
      rep.kind = core::ReportKind::breakdown;
      rep.robot = robot;
      spdlog::warn("action {} failed: {}", action_id(index), why);
      return report_trouble(std::move(rep), why);
    } else {
      why = "robot " + robot + " failed: " + f.message;
      // the mission the action served fails for good; the rest is planned again
      if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < plan_missions.size())
        set_mission_status(plan_missions[a.mission].id, "failed", f.message);
    }
    spdlog::warn("action {} failed: {}", action_id(index), why);
    replan(why);
  }

  void hello(const std::string& name, const std::shared_ptr<api::WsConnection>& conn, const api::robot::Hello& h) {
    if (h.robot != name) {
      conn->send(api::robot::error("robot_mismatch", "this connection is for robot '" + name + "', not '" + h.robot + "'", "robot"));
      return;
    }
    if (h.protocol != api::robot::kProtocolVersion) {
      conn->send(api::robot::error("unsupported_protocol", "this server speaks protocol " +
                                                               std::to_string(api::robot::kProtocolVersion), "protocol"));
      return;
    }
    auto& r = live[name];
    if (r.conn && r.conn != conn) {
      spdlog::warn("robot {}: a second session from {} replaces the one from {}", name, conn->remote(), r.conn->remote());
      r.conn->close(1008, "replaced by a new connection");
    }
    r.conn = conn;
    r.last_seen = Clock::now();
    bool was_lost = r.lost;
    r.lost = false;
    restore_if_lost(name);
    const auto* rs = robot_spec(name);
    if (rs && !h.place.empty() && h.place != rs->place)
      spdlog::warn("robot {} says it is in {}, fleetd has it in {}", name, h.place, rs->place);
    std::vector<api::robot::ActionOut> in_flight;
    if (auto id = plan_robot(name); id && plan_open)
      for (auto i : dispatcher.in_flight(*id)) in_flight.push_back(action_out(i));
    conn->send(api::robot::welcome(name, rs ? rs->place : "", robot_status(name), cfg.heartbeat_timeout_ms, in_flight,
                                   r.paused || halted));
    publish("robot_connection", {{"robot", name}, {"connected", true}, {"remote", conn->remote()}});
    if (was_lost) publish("robot_status", {{"robot", name}, {"status", robot_status(name)}});
    update_ready(name);
    pump();
  }

  void robot_closed(const std::string& name, const std::shared_ptr<api::WsConnection>& conn) {
    auto it = live.find(name);
    if (it == live.end() || it->second.conn != conn) return;
    it->second.conn.reset();
    it->second.last_seen = Clock::now();
    update_ready(name);
    publish("robot_connection", {{"robot", name}, {"connected", false}});
  }

  // ---------------------------------------------------------------- snapshots
  json robot_json(const core::RobotSpec& r) const {
    json j = {{"name", r.name}, {"place", r.place}, {"status", robot_status(r.name)}};
    auto it = live.find(r.name);
    bool connected = it != live.end() && it->second.conn;
    j["connected"] = connected;
    j["paused"] = it != live.end() && it->second.paused;
    if (it != live.end() && it->second.position) j["position"] = {{"x", it->second.position->x}, {"y", it->second.position->y}};
    j["current_action"] = nullptr;
    if (auto id = plan_robot(r.name); id && plan_open)
      if (auto cur = dispatcher.current(*id)) {
        auto a = api::robot::action_json(action_out(*cur));
        a["state"] = to_string(dispatcher.state(*cur));
        j["current_action"] = a;
      }
    return j;
  }

  json snapshot() const {
    json robots = json::array();
    for (const auto& r : spec.robots) robots.push_back(robot_json(r));
    json missions = json::array();
    for (const auto& m : store.missions_with_status({"queued", "planning", "planned", "executing"}))
      missions.push_back({{"id", m.spec.id}, {"type", core::to_string(m.spec.type)}, {"status", m.status}});
    json plan = nullptr;
    if (plan_id) plan = {{"id", plan_id}, {"open", plan_open}, {"actions", dispatcher.actions().size()}};
    return {{"type", "snapshot"}, {"robots", robots}, {"missions", missions}, {"plan", plan}, {"paused", halted},
            {"world", spec.name}};
  }

  void ensure_not_executing(const char* what) const {
    if (plan_open || planning)
      throw ApiError(409, "plan_executing",
                     std::string("cannot ") + what + " while a plan is being planned or executed (pause and cancel first)");
  }

  void save_world(core::WorldSpec next) {
    try {
      (void)fleetd::json::checked_world(next);
    } catch (const fleetd::json::JsonError& e) {
      throw_json_error(e, 409);
    }
    store.save_world(next);
    spec = std::move(next);
    names_changed();
    for (const auto& r : spec.robots) live.try_emplace(r.name);
    for (auto it = live.begin(); it != live.end();)
      it = robot_spec(it->first) ? std::next(it) : live.erase(it);
    publish("world_changed", {{"name", spec.name}});
    plan_wanted = true;
    cv.notify_all();
  }
};

// ============================================================================ Fleet
Fleet::Fleet(const Config& config, storage::Store& store, WorkerPool& pool, api::Metrics& metrics)
    : impl_(std::make_unique<Impl>(config, store, pool, metrics)) {
  auto* im = impl_.get();
  metrics.describe("fleetd_planning_seconds", api::Metrics::Kind::histogram, "Planning time by stage",
                   {0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30});
  metrics.describe("fleetd_actions_total", api::Metrics::Kind::counter, "Actions released, completed, failed");
  metrics.describe("fleetd_missions_total", api::Metrics::Kind::counter, "Mission status changes");
  metrics.describe("fleetd_planning_rounds_total", api::Metrics::Kind::counter, "Planning rounds by outcome");
  metrics.describe("fleetd_robot_messages_total", api::Metrics::Kind::counter, "Messages received from robots");
  metrics.describe("fleetd_robot_message_seconds", api::Metrics::Kind::histogram,
                   "Handling time of a robot message, lock wait and store commit included",
                   {25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2.5e-3, 5e-3, 10e-3, 25e-3, 50e-3, 0.1, 0.25, 1});
  metrics.describe("fleetd_replans_total", api::Metrics::Kind::counter, "Re-plans by scope (group, fleet: the policy; drain: the whole fleet after the plan drained)");
  metrics.gauge_fn("fleetd_planning_queue_depth", "Missions queued for the next planning round", [im] {
    std::lock_guard lk(im->mu);
    return static_cast<double>(im->queued.size());
  });
  metrics.gauge_fn("fleetd_robots_connected", "Robots with an open session", [im] {
    std::lock_guard lk(im->mu);
    return static_cast<double>(std::count_if(im->live.begin(), im->live.end(), [](auto& r) { return r.second.conn != nullptr; }));
  });
  metrics.gauge_fn("fleetd_operators_connected", "Operator event streams", [im] {
    std::lock_guard lk(im->mu);
    return static_cast<double>(im->operators.size());
  });
}

Fleet::~Fleet() { stop(); }

void Fleet::start() {
  auto& im = *impl_;
  std::unique_lock lk(im.mu);
  if (im.started) return;
  auto stored = im.store.load_world();
  if (!stored) {
    if (im.cfg.world_file.empty()) {
      spdlog::warn("the database has no world and no world_file is configured: starting with an empty world");
      stored = core::WorldSpec{};
    } else {
      auto world = fleetd::json::load_world_file(im.cfg.world_file);
      stored = world.spec();
      im.store.save_world(*stored);
      spdlog::info("imported world '{}' from {} ({} places, {} robots)", stored->name, im.cfg.world_file,
                   stored->places.size(), stored->robots.size());
    }
  }
  im.spec = *stored;
  im.names_changed();
  for (const auto& r : im.spec.robots) {
    auto& l = im.live[r.name];
    l.paused = r.status == core::RobotStatus::paused;
    l.last_seen = Clock::now();
  }

  // resume the current plan if it has unfinished actions
  if (auto rec = im.store.current_plan()) {
    std::vector<core::MissionSpec> missions;
    bool open = false;
    for (const auto& a : rec->actions)
      if (auto s = action_state_from_string(a.state); s && !is_final(*s)) open = true;
    for (const auto& id : rec->missions)
      if (auto m = im.store.get_mission(id)) missions.push_back(m->spec);
    if (open && missions.size() == rec->missions.size()) {
      try {
        // the plan's own start state: robots where the plan had them is not known any more, so the World
        // is today's; the dispatcher needs only the ids
        auto world = std::make_shared<const core::World>(im.spec);
        auto plan = storage::to_plan(*world, *rec, missions);
        std::vector<ActionState> states;
        for (const auto& a : rec->actions) states.push_back(action_state_from_string(a.state).value_or(ActionState::pending));
        im.install_plan(rec->id, world, missions, plan.actions, states);
        im.plan_core = plan;
        // cancelled actions mean the plan was being replaced when fleetd stopped: finish that
        if (std::find(states.begin(), states.end(), ActionState::cancelled) != states.end())
          im.replan_reason = "fleetd restarted during a re-plan";
        for (const auto& m : missions)
          if (auto r = im.store.get_mission(m.id)) im.mission_status[m.id] = r->status;
        spdlog::info("resumed plan {} ({} actions)", rec->id, plan.actions.size());
        im.settle();
      } catch (const std::exception& e) {
        spdlog::error("cannot resume plan {}: {}; its missions are planned again", rec->id, e.what());
        for (const auto& m : missions)
          if (auto r = im.store.get_mission(m.id); r && !is_terminal(r->status)) im.requeue(m.id, "fleetd restarted");
      }
    }
  }
  // missions that were queued or being planned when fleetd stopped, and planned ones of a plan that is gone
  for (auto& m : im.store.missions_with_status({"queued", "planning", "planned", "executing"})) {
    if (im.mission_status.count(m.spec.id) && im.plan_open) continue;
    if (std::any_of(im.queued.begin(), im.queued.end(), [&](auto& q) { return q.spec.id == m.spec.id; })) continue;
    if (m.status != "queued") {
      im.store.update_mission_status(m.spec.id, "queued", "fleetd restarted");
      m.status = "queued";
    }
    im.queued.push_back(m);
  }
  if (im.plan_open && !im.queued.empty() && im.replan_reason.empty()) im.replan("missions were queued at restart");
  im.plan_wanted = !im.queued.empty();
  im.started = true;
  im.stopping = false;
  im.committing = true;  // submissions are taken from here on
  lk.unlock();
  im.planner_thread = std::thread([&im] { im.planning_loop(); });
  im.monitor_thread = std::thread([&im] { im.monitor_loop(); });
}

void Fleet::stop() {
  auto& im = *impl_;
  {
    std::lock_guard lk(im.mu);
    if (!im.started) return;
    im.stopping = true;
    im.committing = false;  // new submissions get 503
  }
  im.flush();  // the queued ones are still stored and answered
  im.cv.notify_all();
  if (im.planner_thread.joinable()) im.planner_thread.join();
  if (im.monitor_thread.joinable()) im.monitor_thread.join();
  std::lock_guard lk(im.mu);
  for (auto& [name, r] : im.live)
    if (r.conn) {
      r.conn->close(1001, "fleetd is shutting down");
      r.conn.reset();
    }
  for (auto& [id, op] : im.operators) op.conn->close(1001, "fleetd is shutting down");
  im.operators.clear();
  im.started = false;
}

// ---- world
json Fleet::world_json() const {
  std::lock_guard lk(impl_->mu);
  return fleetd::json::world_to_json_value(impl_->spec);
}

void Fleet::replace_world(core::WorldSpec spec) {
  std::lock_guard lk(impl_->mu);
  impl_->ensure_not_executing("replace the world");
  try {
    (void)fleetd::json::checked_world(spec);
  } catch (const fleetd::json::JsonError& e) {
    throw_json_error(e, 400);
  }
  impl_->save_world(std::move(spec));
}

namespace {

/// A world element kind is the name of its array in the world format: places, robots, objects, connections.
const std::string& kind_of(const std::string& kind) {
  if (kind == "places" || kind == "robots" || kind == "objects" || kind == "connections") return kind;
  throw ApiError(404, "not_found", "no element kind '" + kind + "'");
}

std::pair<std::string, std::string> split_connection(const std::string& name) {
  auto slash = name.find('/');
  if (slash == std::string::npos) throw ApiError(404, "not_found", "a connection is named from/to");
  return {name.substr(0, slash), name.substr(slash + 1)};
}

/// Index of the element `name` in spec's `array`, or nullopt.
std::optional<std::size_t> find_element(const core::WorldSpec& s, const std::string& array, const std::string& name) {
  auto by_name = [&](const auto& v) -> std::optional<std::size_t> {
    for (std::size_t i = 0; i < v.size(); ++i)
      if (v[i].name == name) return i;
    return std::nullopt;
  };
  if (array == "places") return by_name(s.places);
  if (array == "robots") return by_name(s.robots);
  if (array == "objects") return by_name(s.objects);
  auto [from, to] = split_connection(name);
  for (std::size_t i = 0; i < s.connections.size(); ++i) {
    const auto& c = s.connections[i];
    if ((c.from == from && c.to == to) || (c.from == to && c.to == from)) return i;
  }
  return std::nullopt;
}

json element_value(const core::WorldSpec& s, const std::string& array, std::size_t i) {
  core::WorldSpec one;
  if (array == "places") one.places.push_back(s.places[i]);
  if (array == "robots") one.robots.push_back(s.robots[i]);
  if (array == "objects") one.objects.push_back(s.objects[i]);
  if (array == "connections") one.connections.push_back(s.connections[i]);
  return fleetd::json::world_to_json_value(one)[array][0];
}

/// Parses one element body with the world format's own reader (strict fields, JSON paths).
core::WorldSpec parse_element(const std::string& array, const json& body) {
  if (!body.is_object()) throw ApiError(400, "wrong_type", "the body must be a JSON object");
  json doc = {{"places", json::array()}};
  doc[array] = json::array({body});
  try {
    return fleetd::json::world_spec_from_json(doc);
  } catch (const fleetd::json::JsonError& e) {
    throw_json_error(e, 400, array);
  }
}

std::string element_name(const core::WorldSpec& one, const std::string& array) {
  if (array == "places") return one.places[0].name;
  if (array == "robots") return one.robots[0].name;
  if (array == "objects") return one.objects[0].name;
  return one.connections[0].from + "/" + one.connections[0].to;
}

}  // namespace

json Fleet::element_json(const std::string& kind, const std::string& name) const {
  const auto& array = kind_of(kind);
  std::lock_guard lk(impl_->mu);
  auto i = find_element(impl_->spec, array, name);
  if (!i) throw ApiError(404, "not_found", "no " + kind + " element '" + name + "'");
  return element_value(impl_->spec, array, *i);
}

json Fleet::elements_json(const std::string& kind) const {
  const auto& array = kind_of(kind);
  std::lock_guard lk(impl_->mu);
  auto all = fleetd::json::world_to_json_value(impl_->spec);
  return {{array, all.contains(array) ? all[array] : json::array()}};
}

json Fleet::add_element(const std::string& kind, const json& body) {
  const auto& array = kind_of(kind);
  auto one = parse_element(array, body);
  std::lock_guard lk(impl_->mu);
  impl_->ensure_not_executing("change the world");
  auto name = element_name(one, array);
  if (find_element(impl_->spec, array, name))
    throw ApiError(409, "duplicate_id", "the " + kind + " element '" + name + "' exists already", "name");
  auto next = impl_->spec;
  if (array == "places") next.places.push_back(one.places[0]);
  if (array == "robots") next.robots.push_back(one.robots[0]);
  if (array == "objects") next.objects.push_back(one.objects[0]);
  if (array == "connections") next.connections.push_back(one.connections[0]);
  impl_->save_world(std::move(next));
  return element_value(impl_->spec, array, *find_element(impl_->spec, array, name));
}

json Fleet::patch_element(const std::string& kind, const std::string& name, const json& patch) {
  const auto& array = kind_of(kind);
  if (!patch.is_object()) throw ApiError(400, "wrong_type", "a patch is a JSON object (RFC 7386 merge patch)");
  std::lock_guard lk(impl_->mu);
  impl_->ensure_not_executing("change the world");
  auto i = find_element(impl_->spec, array, name);
  if (!i) throw ApiError(404, "not_found", "no " + kind + " element '" + name + "'");
  auto merged = element_value(impl_->spec, array, *i);
  merged.merge_patch(patch);
  auto one = parse_element(array, merged);
  if (element_name(one, array) != element_name(parse_element(array, element_value(impl_->spec, array, *i)), array))
    throw ApiError(400, "bad_value", "an element's name cannot be changed; remove it and add a new one", "name");
  auto next = impl_->spec;
  if (array == "places") next.places[*i] = one.places[0];
  if (array == "robots") next.robots[*i] = one.robots[0];
  if (array == "objects") next.objects[*i] = one.objects[0];
  if (array == "connections") next.connections[*i] = one.connections[0];
  impl_->save_world(std::move(next));
  return element_value(impl_->spec, array, *i);
}

void Fleet::remove_element(const std::string& kind, const std::string& name) {
  const auto& array = kind_of(kind);
  std::lock_guard lk(impl_->mu);
  impl_->ensure_not_executing("change the world");
  auto i = find_element(impl_->spec, array, name);
  if (!i) throw ApiError(404, "not_found", "no " + kind + " element '" + name + "'");
  auto next = impl_->spec;
  auto at = [&](auto& v) { v.erase(v.begin() + static_cast<std::ptrdiff_t>(*i)); };
  if (array == "places") at(next.places);
  if (array == "robots") at(next.robots);
  if (array == "objects") at(next.objects);
  if (array == "connections") at(next.connections);
  impl_->save_world(std::move(next));  // 409 when something still refers to it
}

json Fleet::set_blocked(const std::string& kind, const std::string& name, bool blocked, std::optional<double> expires_in_s) {
  const auto& array = kind_of(kind);
  if (array != "places" && array != "connections")
    throw ApiError(404, "not_found", "only places and connections can be blocked");
  std::lock_guard lk(impl_->mu);
  auto& im = *impl_;
  auto i = find_element(im.spec, array, name);
  if (!i) throw ApiError(404, "not_found", "no " + kind + " element '" + name + "'");
  if (expires_in_s && !blocked) throw ApiError(400, "bad_value", "only a block can expire", "expires_in_s");
  if (expires_in_s && !(*expires_in_s > 0 && *expires_in_s <= 7 * 24 * 3600))
    throw ApiError(400, "bad_value", "'expires_in_s' must be > 0 and at most 604800 (a week)", "expires_in_s");
  storage::Store::Batch batch(im.store);
  std::optional<core::Millis> expires;
  if (array == "places") {
    im.spec.places[*i].blocked = blocked;
    im.store.set_place_blocked(im.spec.places[*i].name, blocked);
    expires = im.set_expiry(Impl::place_key(im.spec.places[*i].name), blocked ? expires_in_s : std::nullopt);
  } else {
    auto& c = im.spec.connections[*i];
    c.blocked = blocked;
    im.store.set_connection_blocked(c.from, c.to, blocked);
    expires = im.set_expiry(Impl::connection_key(c), blocked ? expires_in_s : std::nullopt);
  }
  std::string what = (array == "places" ? "place " : "connection ") + name + (blocked ? " blocked" : " unblocked");
  json changed = {{"reason", what + " by an operator"}};
  if (expires) changed["expires_in_s"] = static_cast<double>(*expires) / 1000.0;
  im.publish("world_changed", changed);
  // the plan in execution may use it: the re-planning policy plans again, from where the robots are, only the
  // groups whose remaining routes use it (a report without a reporter); the others keep their actions
  if (blocked && im.plan_open) {
    core::FailureReport rep;
    if (array == "places") {
      rep.kind = core::ReportKind::blocked_place;
      rep.place = im.spec.places[*i].name;
    } else {
      rep.kind = core::ReportKind::blocked_connection;
      rep.from = im.spec.connections[*i].from;
      rep.to = im.spec.connections[*i].to;
    }
    rep.expires_in = expires;
    im.report_trouble(std::move(rep), what + " by an operator");
  }
  im.plan_wanted = true;
  im.cv.notify_all();
  return element_value(im.spec, array, *i);
}

// ---- missions
void Fleet::submit_async(json doc, SubmitDone done, const std::function<void(std::function<void()>)>& later) {
  // ids are the server's when the client gives none (the format's default m1, m2... would collide)
  std::set<std::string> ours;  // ids given here: new, so the store need not be asked
  auto give_id = [&ours](json& m) {
    if (!m.is_object() || m.contains("id")) return;
    m["id"] = *ours.insert(new_mission_id()).first;
  };
  if (doc.is_object() && doc.contains("missions")) {
    if (doc["missions"].is_array())
      for (auto& m : doc["missions"]) give_id(m);
  } else if (doc.is_array()) {
    for (auto& m : doc) give_id(m);
  } else {
    give_id(doc);
  }
  std::vector<core::MissionSpec> specs;
  try {
    specs = fleetd::json::missions_from_json(doc);
  } catch (const fleetd::json::JsonError& e) {
    throw ApiError(400, e.code, e.what(), e.field);
  }
  if (specs.empty()) throw ApiError(400, "bad_value", "no mission in the request", "missions");
  const bool batch = !(doc.is_object() && !doc.contains("missions"));
  auto path = [&](std::size_t i, const std::string& f) {
    return batch ? "missions[" + std::to_string(i) + "]." + f : f;
  };

  std::unique_lock lk(impl_->mu);
  auto& im = *impl_;
  // names that do not exist in the world are the client's mistake: refuse them now, field by field
  {
    // Building a World costs more than the rest of a submission. Only names matter to this check (where the
    // robots are and what is blocked is for planning to weigh), so each thread keeps the World it built
    // until the world's names change.
    thread_local std::unique_ptr<core::World> cached;
    thread_local std::uint64_t cached_generation = 0;
    if (!cached || cached_generation != im.names_generation) {
      cached = std::make_unique<core::World>(im.spec);
      cached_generation = im.names_generation;
    }
    const core::World& world = *cached;
    auto d = core::decompose(world, specs);
    for (const auto& f : d.failures) {
      if (f.reason.empty() || f.reason.front() != '\'') continue;  // availability, not input: planning decides
      auto end = f.reason.find('\'', 1);
      auto field = f.reason.substr(1, end - 1);
      std::size_t i = 0;
      while (i < specs.size() && specs[i].id != f.mission) ++i;
      throw ApiError(400, "bad_reference", "mission '" + f.mission + "': " + f.reason, path(i, field));
    }
  }
  if (!im.committing) throw ApiError(503, "shutting_down", "fleetd is shutting down");
  for (std::size_t i = 0; i < specs.size(); ++i) {
    bool twice = false;
    for (std::size_t j = 0; j < i; ++j) twice = twice || specs[j].id == specs[i].id;
    if (twice || im.pending_ids.count(specs[i].id) || (!ours.count(specs[i].id) && im.store.get_mission(specs[i].id)))
      throw ApiError(409, "duplicate_id", "a mission with id '" + specs[i].id + "' exists already", path(i, "id"));
  }
  Impl::Submission sub;
  auto now = now_ms();
  for (auto& s : specs) {
    storage::MissionRecord r;
    r.spec = std::move(s);
    r.created_at_ms = r.updated_at_ms = now;
    im.pending_ids.insert(r.spec.id);
    sub.records.push_back(std::move(r));
  }
  sub.done = std::move(done);
  bool first = false;
  {
    std::lock_guard clk(im.commit_mu);
    first = im.commit_queue.empty();
    im.commit_queue.push_back(std::move(sub));
  }
  lk.unlock();
  // one flush per batch: the first submission schedules it behind the requests already read, the rest join
  // the queue before it runs
  if (first) {
    if (later) {
      later([&im] { im.flush(); });
    } else {
      im.flush();
    }
  }
}

std::vector<storage::MissionRecord> Fleet::submit(const json& body) {
  std::promise<std::vector<storage::MissionRecord>> answer;
  auto future = answer.get_future();
  submit_async(body, [&answer](std::vector<storage::MissionRecord> records, std::exception_ptr error) {
    if (error) {
      answer.set_exception(error);
    } else {
      answer.set_value(std::move(records));
    }
  });
  return future.get();
}

json Fleet::mission_json(const storage::MissionRecord& m) const {
  auto j = fleetd::json::mission_to_json_value(m.spec);
  j["status"] = m.status;
  if (!m.reason.empty()) j["reason"] = m.reason;
  j["created_at_ms"] = m.created_at_ms;
  j["updated_at_ms"] = m.updated_at_ms;
  return j;
}

namespace {

/// Appends `s` as a JSON string: plain ASCII as it is, anything else through nlohmann (escapes, UTF-8 checks).
void append_json_string(std::string& out, std::string_view s) {
  const bool plain = std::all_of(s.begin(), s.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u >= 0x20 && u < 0x80 && c != '"' && c != '\\';
  });
  if (!plain) {
    out += json(std::string(s)).dump(-1, ' ', false, json::error_handler_t::replace);
    return;
  }
  out += '"';
  out += s;
  out += '"';
}

}  // namespace

std::string Fleet::mission_text(const storage::MissionRecord& m) const {
  // mission_json(m).dump(), written directly: every 201 carries it. Keys in the order nlohmann's std::map
  // gives; the format's fields per type as mission_to_json_value has them (a test compares the two).
  const auto& s = m.spec;
  std::string out;
  out.reserve(192);
  auto key = [&out](const char* k) {
    out += out.empty() ? "{\"" : ",\"";
    out += k;
    out += "\":";
  };
  auto text = [&](const char* k, std::string_view v) {
    key(k);
    append_json_string(out, v);
  };
  const bool has_duration = s.type == core::MissionType::surveillance || s.type == core::MissionType::charging;
  key("created_at_ms");
  out += std::to_string(m.created_at_ms);
  if (has_duration) {
    key("duration_s");
    out += json(static_cast<double>(s.duration_ms) / 1000.0).dump();
  }
  if (s.type == core::MissionType::guidance) text("from", s.from);
  text("id", s.id);
  if (s.type == core::MissionType::delivery) text("object", s.object);
  if (s.type == core::MissionType::surveillance || s.type == core::MissionType::go_to) text("place", s.place);
  if (s.type == core::MissionType::patrol) {
    key("places");
    out += '[';
    for (std::size_t i = 0; i < s.places.size(); ++i) {
      if (i) out += ',';
      append_json_string(out, s.places[i]);
    }
    out += ']';
  }
  key("priority");
  out += std::to_string(s.priority);
  if (!m.reason.empty()) text("reason", m.reason);
  if (!s.robot.empty()) text("robot", s.robot);
  if (s.type == core::MissionType::patrol) {
    key("rounds");
    out += std::to_string(s.rounds);
  }
  text("status", m.status);
  if (s.type == core::MissionType::delivery) text("target", s.target);
  if (s.type == core::MissionType::guidance) text("to", s.to);
  text("type", core::to_string(s.type));
  key("updated_at_ms");
  out += std::to_string(m.updated_at_ms);
  out += '}';
  return out;
}

storage::MissionRecord Fleet::mission(const std::string& id) const {
  auto m = impl_->store.get_mission(id);
  if (!m) throw ApiError(404, "not_found", "no mission '" + id + "'");
  return *m;
}

storage::MissionPage Fleet::missions(const storage::MissionFilter& f, std::int64_t limit, std::int64_t offset) const {
  return impl_->store.list_missions(f, limit, offset);
}

storage::MissionRecord Fleet::cancel(const std::string& id) {
  std::lock_guard lk(impl_->mu);
  auto& im = *impl_;
  auto m = im.store.get_mission(id);
  if (!m) throw ApiError(404, "not_found", "no mission '" + id + "'");
  if (is_terminal(m->status)) throw ApiError(409, "mission_finished", "mission '" + id + "' is already " + m->status);
  // stored by a flush a moment ago and not yet queued in memory: it must not be when it is
  if (im.pending_ids.count(id)) im.cancelled_pending.insert(id);
  auto q = std::find_if(im.queued.begin(), im.queued.end(), [&](auto& r) { return r.spec.id == id; });
  if (q != im.queued.end()) im.queued.erase(q);
  if (im.round_missions.count(id)) im.cancelled_in_round.insert(id);
  im.set_mission_status(id, "cancelled", "cancelled by an operator");
  if (im.plan_open && im.mission_status.count(id)) im.replan("mission " + id + " cancelled");
  return *im.store.get_mission(id);
}

// ---- plans
storage::PlanRecord Fleet::plan(std::optional<std::int64_t> id) const {
  auto p = id ? impl_->store.get_plan(*id) : impl_->store.current_plan();
  if (!p) throw ApiError(404, "not_found", id ? "no plan " + std::to_string(*id) : std::string("no plan yet"));
  return *p;
}

storage::PlanPage Fleet::plans(std::int64_t limit, std::int64_t offset) const {
  return impl_->store.list_plans(limit, offset);
}

std::string Fleet::plan_text(const storage::PlanRecord& record) const {
  std::vector<core::MissionSpec> missions;
  for (const auto& id : record.missions)
    if (auto m = impl_->store.get_mission(id)) missions.push_back(m->spec);
  std::lock_guard lk(impl_->mu);
  try {
    core::World world(impl_->spec);
    auto plan = storage::to_plan(world, record, missions);
    return core::plan_to_text(world, plan.actions);
  } catch (const std::exception& e) {
    throw ApiError(409, "world_changed", std::string("the plan no longer matches the world: ") + e.what());
  }
}

json Fleet::request_replan() {
  std::lock_guard lk(impl_->mu);
  auto& im = *impl_;
  if (!im.plan_open) {
    // nothing in execution: queued missions are planned in the next round anyway
    im.plan_wanted = true;
    im.cv.notify_all();
    return {{"requested", false}, {"reason", "no plan is executing"}, {"plan", im.plan_id ? json(im.plan_id) : json(nullptr)}};
  }
  core::FailureReport rep;
  rep.kind = core::ReportKind::operator_request;
  im.report_trouble(std::move(rep), "an operator asked for a re-plan");
  return {{"requested", true}, {"scope", "fleet"}, {"plan", im.plan_id}};
}

// ---- robots
json Fleet::robots_json() const {
  std::lock_guard lk(impl_->mu);
  json out = json::array();
  for (const auto& r : impl_->spec.robots) out.push_back(impl_->robot_json(r));
  return {{"robots", out}, {"paused", impl_->halted}};
}

json Fleet::robot_json(const std::string& name) const {
  std::lock_guard lk(impl_->mu);
  const auto* r = impl_->robot_spec(name);
  if (!r) throw ApiError(404, "not_found", "no robot '" + name + "'");
  return impl_->robot_json(*r);
}

json Fleet::pause_robot(const std::string& name, bool paused) {
  std::lock_guard lk(impl_->mu);
  auto& im = *impl_;
  if (!im.robot_spec(name)) throw ApiError(404, "not_found", "no robot '" + name + "'");
  auto& r = im.live[name];
  if (r.paused != paused) {
    r.paused = paused;
    // durable: a paused robot stays paused across a restart, and planning leaves it out
    if (auto* rs = im.robot_spec_mut(name); rs && rs->status != core::RobotStatus::out_of_service) {
      rs->status = paused ? core::RobotStatus::paused : core::RobotStatus::idle;
      im.store.set_robot_state(name, rs->place, rs->status);
    }
    im.update_ready(name);
    im.send_to_robot(name, paused ? api::robot::stop("paused by an operator") : api::robot::resume());
    im.publish("robot_status", {{"robot", name}, {"status", im.robot_status(name)}});
    if (!paused) im.pump();
  }
  return im.robot_json(*im.robot_spec(name));
}

json Fleet::pause_fleet(bool paused) {
  std::lock_guard lk(impl_->mu);
  auto& im = *impl_;
  if (im.halted != paused) {
    im.halted = paused;
    im.dispatcher.set_halted(paused);
    for (const auto& r : im.spec.robots)
      im.send_to_robot(r.name, paused ? api::robot::stop("emergency stop") : api::robot::resume());
    im.publish("fleet_status", {{"paused", paused}});
    spdlog::warn("fleet {}", paused ? "paused (emergency stop)" : "resumed");
    if (!paused) {
      im.pump();
      im.plan_wanted = true;
      im.cv.notify_all();
    }
  }
  return {{"paused", im.halted}};
}

// ---- sessions
std::optional<api::Response> Fleet::check_robot(const std::string& name) const {
  std::lock_guard lk(impl_->mu);
  if (!impl_->robot_spec(name)) return api::error_response(404, "not_found", "no robot '" + name + "'");
  return std::nullopt;
}

api::WsHandlers Fleet::open_robot(const std::string& name, std::shared_ptr<api::WsConnection> conn) {
  auto* im = impl_.get();
  api::WsHandlers h;
  h.on_message = [im, name, conn](std::string_view text) {
    const auto started = Clock::now();
    {
      std::lock_guard lk(im->mu);
      if (im->stopping) return;
      storage::Store::Batch batch(im->store);  // a report's writes (action state, robot, event): one commit
      im->robot_message(name, conn, text);
    }
    // from the frame read to its handling done (replies queued), lock wait and commit included
    im->metrics.observe("fleetd_robot_message_seconds", {},
                        std::chrono::duration<double>(Clock::now() - started).count());
  };
  h.on_close = [im, name, conn] {
    std::lock_guard lk(im->mu);
    storage::Store::Batch batch(im->store);
    im->robot_closed(name, conn);
  };
  return h;
}

api::WsHandlers Fleet::open_operator(std::set<std::string> kinds, std::shared_ptr<api::WsConnection> conn) {
  auto* im = impl_.get();
  {
    std::lock_guard lk(im->mu);
    auto snap = im->snapshot();
    snap["kinds"] = kinds.empty() ? json(event_kinds()) : json(kinds);
    conn->send(snap.dump(-1, ' ', false, json::error_handler_t::replace));
    if (!im->stopping) im->operators[conn->id()] = Operator{conn, std::move(kinds)};
  }
  api::WsHandlers h;
  h.on_message = [conn](std::string_view) {
    conn->send(R"({"type":"error","code":"read_only","message":"the event stream takes no messages"})");
  };
  h.on_close = [im, id = conn->id()] {
    std::lock_guard lk(im->mu);
    im->operators.erase(id);
  };
  return h;
}

json Fleet::health() const {
  std::lock_guard lk(impl_->mu);
  auto& im = *impl_;
  return {{"status", "ok"}, {"world", im.spec.name}, {"queued", im.queued.size()}, {"planning", im.planning},
          {"plan", im.plan_id ? json(im.plan_id) : json(nullptr)}, {"plan_open", im.plan_open}, {"paused", im.halted}};
}

bool Fleet::quiescent() const {
  std::lock_guard lk(impl_->mu);
  auto& im = *impl_;
  return !im.planning && !(im.plan_wanted && im.can_plan()) && !im.plan_open;
}

}  // namespace fleetd::server
