// The re-planning policy (seed paper Section 3.2.2, Figure 8): classify, choose the scope, re-plan from the
// current state with the planner, merge with the kept groups, validate. docs/replanning.md has the rules.
//
// Timelines. The old plan's t = 0 is when it was made; `now` is on that timeline. The new plan's t = 0 is
// `now`. Actions running at `now` keep their times (negative starts) and are reported apart, because a
// plan's actions may not start before its t = 0. The planner plans every robot from its t = 0, so the
// re-planned robots are planned on a frame that starts at the epoch T = the end of the last of their running
// actions; kept robots enter that frame as fixed reservations (an action that crosses T is cut at T).
#include <fleetd/core/replan.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iterator>
#include <map>
#include <numeric>
#include <set>
#include <stdexcept>

namespace fleetd::core {

std::string_view to_string(ReportKind k) {
  switch (k) {
    case ReportKind::blocked_connection: return "blocked_connection";
    case ReportKind::blocked_place: return "blocked_place";
    case ReportKind::breakdown: return "breakdown";
    case ReportKind::lost: return "lost";
    case ReportKind::operator_request: return "operator_request";
    case ReportKind::mission_cancelled: return "mission_cancelled";
  }
  return "blocked_connection";
}

std::optional<ReportKind> report_kind_from_string(std::string_view s) {
  for (auto k : {ReportKind::blocked_connection, ReportKind::blocked_place, ReportKind::breakdown, ReportKind::lost,
                 ReportKind::operator_request, ReportKind::mission_cancelled})
    if (to_string(k) == s) return k;
  return std::nullopt;
}

std::string_view to_string(Trouble t) {
  switch (t) {
    case Trouble::blocked: return "blocked";
    case Trouble::breakdown: return "breakdown";
    case Trouble::requested: return "requested";
    case Trouble::cancelled: return "cancelled";
    case Trouble::arrival: return "arrival";
  }
  return "blocked";
}

std::string_view to_string(ReplanScope s) {
  switch (s) {
    case ReplanScope::group: return "group";
    case ReplanScope::fleet: return "fleet";
    case ReplanScope::incremental: return "incremental";
  }
  return "group";
}

std::string_view to_string(WorldChange::Kind k) {
  switch (k) {
    case WorldChange::Kind::block_connection: return "block_connection";
    case WorldChange::Kind::block_place: return "block_place";
    case WorldChange::Kind::robot_out_of_service: return "robot_out_of_service";
    case WorldChange::Kind::robot_lost: return "robot_lost";
    case WorldChange::Kind::object_left: return "object_left";
  }
  return "block_connection";
}

std::string_view to_string(ReplanStatus s) {
  switch (s) {
    case ReplanStatus::replanned: return "replanned";
    case ReplanStatus::rejected: return "rejected";
    case ReplanStatus::failed: return "failed";
  }
  return "rejected";
}

namespace {

/// The element of `list` at the index `id` names, checked by name (a spec edited since `w` was built may
/// hold its elements in another order); nullptr when the name is gone.
template <class List>
auto* element(List& list, std::uint32_t index, const std::string& name) {
  if (index < list.size() && list[index].name == name) return &list[index];
  for (auto& e : list)
    if (e.name == name) return &e;
  return static_cast<typename List::value_type*>(nullptr);
}

}  // namespace

void apply_effect(WorldSpec& s, const World& w, const Action& a) {
  if (!a.robot.valid() || a.robot.v >= w.robot_count()) return;
  auto* rs = element(s.robots, a.robot.v, w.robot(a.robot).name);
  if (!rs) return;
  if (a.type == ActionType::goto_place && a.place.valid()) rs->place = w.place(a.place).name;
  if (!a.object.valid() || a.object.v >= w.object_count()) return;
  auto* o = element(s.objects, a.object.v, w.object(a.object).name);
  if (!o) return;
  if (a.type == ActionType::pick_up) {
    o->place.clear();
    o->used_by = rs->name;
    o->used_from.clear();
  } else if (a.type == ActionType::drop_off) {
    o->place = w.place(a.place).name;
    o->used_by.clear();
    o->used_from.clear();
  }
}

void undo_effect(WorldSpec& s, const World& w, const Action& a) {
  if (!a.robot.valid() || a.robot.v >= w.robot_count()) return;
  auto* rs = element(s.robots, a.robot.v, w.robot(a.robot).name);
  if (!rs) return;
  if (a.type == ActionType::goto_place && a.from.valid()) rs->place = w.place(a.from).name;
  if (!a.object.valid() || a.object.v >= w.object_count()) return;
  auto* o = element(s.objects, a.object.v, w.object(a.object).name);
  if (!o) return;
  if (a.type == ActionType::pick_up) {
    o->place = w.place(a.place).name;
    o->used_by.clear();
    o->used_from.clear();
  } else if (a.type == ActionType::drop_off) {
    o->place.clear();
    o->used_by = rs->name;
    o->used_from.clear();
  }
}

namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

/// Speed given to kept robots in the planning frame: they are obstacles with known timelines there, and an
/// action cut at the epoch must not look too fast to the planner's validator. Their own plan is not changed.
constexpr double kObstacleSpeed = 1e9;

/// Under the commitment horizon (ArrivalOptions::horizon_ms) missions go to the robots free within it by the
/// soonest arrival at the pick-up, less this share of how long the mission has waited: nearest first, which
/// saves empty travel, while a mission that has waited a long time is not passed over for ever.
constexpr double kHorizonAgeWeight = 0.1;

/// Each robot's fine actions (indices into plan.actions) in start order.
std::vector<std::vector<std::uint32_t>> actions_by_robot(const World& w, const Plan& plan) {
  std::vector<std::vector<std::uint32_t>> out(w.robot_count());
  for (std::uint32_t i = 0; i < plan.actions.size(); ++i) {
    const auto r = plan.actions[i].robot;
    if (r.valid() && r.v < w.robot_count()) out[r.v].push_back(i);
  }
  for (auto& list : out)
    std::stable_sort(list.begin(), list.end(),
                     [&](std::uint32_t a, std::uint32_t b) { return plan.actions[a].start < plan.actions[b].start; });
  return out;
}

/// validate_with_running() on a plain world; `names` is any World with the same places, robots and objects.
ValidationResult validate_running(const WorldSpec& start, const World& names, const std::vector<MissionSpec>& missions,
                                  const Plan& plan, const std::vector<Action>& running);
/// validate_running() given the world before the running actions began.
ValidationResult validate_from(const World& before, const std::vector<MissionSpec>& missions, const Plan& plan,
                               const std::vector<Action>& running);

/// `a` then `b`, in (start, robot) order, as a stable sort of the two one after the other would give.
/// Each is usually sorted already (a plan's actions are): then it is a merge, not a sort.
std::vector<Action> merged_in_order(std::vector<Action> a, const std::vector<Action>& b) {
  if (std::is_sorted(a.begin(), a.end(), by_start_then_robot) &&
      std::is_sorted(b.begin(), b.end(), by_start_then_robot)) {
    std::vector<Action> out;
    out.reserve(a.size() + b.size());
    std::merge(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out), by_start_then_robot);
    return out;
  }
  a.insert(a.end(), b.begin(), b.end());
  std::stable_sort(a.begin(), a.end(), by_start_then_robot);
  return a;
}

/// A rejected outcome: nothing changes.
ReplanOutcome rejected(std::string why) {
  ReplanOutcome o;
  o.status = ReplanStatus::rejected;
  o.reason = std::move(why);
  return o;
}

class Replanner {
 public:
  Replanner(const ReplanInput& in, Planner& planner, const ReplanOptions& opt, Executor& ex)
      : in_(in), w_(*in.world), plan_(*in.plan), missions_(*in.missions), planner_(planner), opt_(opt), ex_(ex),
        now_(in.state.now) {}

  ReplanOutcome run() {
    const auto t_start = std::chrono::steady_clock::now();
    if (auto why = read_state()) return finish(rejected(*why), t_start);
    if (auto why = read_reports()) return finish(rejected(*why), t_start);
    build_state_at_now();
    if (!state_error_.empty()) return finish(rejected(state_error_), t_start);

    const bool fleet = opt_.always_fleet || trouble_ == Trouble::breakdown || trouble_ == Trouble::requested;
    auto out = attempt(fleet ? ReplanScope::fleet : ReplanScope::group);
    if (out.scope == ReplanScope::group && opt_.escalate && !escalate_why_.empty()) {
      const std::string why = escalate_why_;
      out = attempt(ReplanScope::fleet);
      out.escalated = true;
      out.reason = "group re-plan widened to the fleet: " + why + "; " + out.reason;
    }
    return finish(std::move(out), t_start);
  }

  /// ReplanPolicy::add_missions.
  ReplanOutcome run_arrivals(const std::vector<MissionSpec>& arrivals, const ArrivalOptions& aopt) {
    const auto t_start = std::chrono::steady_clock::now();
    if (auto why = read_state()) return finish(rejected(*why), t_start);
    broken_.assign(w_.robot_count(), 0);
    trouble_ = Trouble::arrival;
    build_state_at_now();
    if (!state_error_.empty()) return finish(rejected(state_error_), t_start);
    return finish(arrive(arrivals, aopt), t_start);
  }

 private:
  ReplanOutcome finish(ReplanOutcome o, std::chrono::steady_clock::time_point t_start) {
    o.times.total_ms = ms_since(t_start);
    return o;
  }

  // ---- inputs
  std::optional<std::string> read_state() {
    by_robot_ = actions_by_robot(w_, plan_);
    const auto n = w_.robot_count();
    completed_.assign(n, 0);
    running_.assign(n, -1);
    started_.assign(n, std::nullopt);
    reported_place_.assign(n, {});
    for (const auto& p : in_.state.robots) {
      auto r = w_.find_robot(p.robot);
      if (!r) return "the execution state names unknown robot '" + p.robot + "'";
      const auto& list = by_robot_[r->v];
      if (p.completed + (p.in_progress ? 1 : 0) > list.size())
        return "robot " + p.robot + " has " + std::to_string(list.size()) +
               " actions in the plan, but the state says " + std::to_string(p.completed) + " are completed" +
               (p.in_progress ? " and one more is running" : "");
      completed_[r->v] = p.completed;
      if (p.in_progress) running_[r->v] = static_cast<std::int64_t>(list[p.completed]);
      started_[r->v] = p.started;
      reported_place_[r->v] = p.place;
    }
    return std::nullopt;
  }

  std::optional<std::string> read_reports() {
    if (in_.reports.empty()) return "no failure report";
    broken_.assign(w_.robot_count(), 0);
    bool any_breakdown = false, any_request = false, any_cancel = false;
    for (const auto& rep : in_.reports) {
      if (rep.kind == ReportKind::mission_cancelled) {
        // the group of the robot that was to do it is re-planned without it
        auto it =
            std::find_if(missions_.begin(), missions_.end(), [&](const MissionSpec& m) { return m.id == rep.mission; });
        if (it == missions_.end())
          return "a cancellation names mission '" + rep.mission + "', which is not in the plan";
        const auto m = static_cast<std::size_t>(it - missions_.begin());
        cancelled_.insert(m);
        if (m < plan_.assignment.size() && plan_.assignment[m] >= 0 &&
            static_cast<std::uint32_t>(plan_.assignment[m]) < w_.robot_count())
          troubled_.insert(static_cast<std::uint32_t>(plan_.assignment[m]));
        any_cancel = true;
        continue;
      }
      std::optional<RobotId> r;
      // an operator's request, or an operator's block, has no reporter: its scope is the robots it concerns
      const bool blocked_kind = rep.kind == ReportKind::blocked_connection || rep.kind == ReportKind::blocked_place;
      const std::string who = rep.robot.empty() ? std::string("an operator") : "robot " + rep.robot;
      if (!rep.robot.empty() || (rep.kind != ReportKind::operator_request && !blocked_kind)) {
        r = w_.find_robot(rep.robot);
        if (!r) return "a " + std::string(to_string(rep.kind)) + " report names unknown robot '" + rep.robot + "'";
        troubled_.insert(r->v);
      }
      switch (rep.kind) {
        case ReportKind::blocked_connection: {
          auto a = w_.find_place(rep.from), b = w_.find_place(rep.to);
          if (!a || !b) return who + " reports a blocked connection between unknown places";
          std::optional<std::size_t> found;
          for (std::size_t c = 0; c < w_.connections().size(); ++c) {
            const auto& cs = w_.connections()[c];
            if ((cs.from == rep.from && cs.to == rep.to) || (cs.from == rep.to && cs.to == rep.from)) found = c;
          }
          if (!found) return who + " reports " + rep.from + "-" + rep.to + " blocked, which is no connection";
          blocked_connections_.push_back({*found, rep.expires_in});
          blocked_pairs_.insert(key(*a, *b));
          break;
        }
        case ReportKind::blocked_place: {
          auto p = w_.find_place(rep.place);
          if (!p) return who + " reports unknown place '" + rep.place + "' blocked";
          blocked_places_.push_back({p->v, rep.expires_in});
          blocked_place_set_.insert(p->v);
          break;
        }
        case ReportKind::breakdown:
        case ReportKind::lost: {
          any_breakdown = true;
          broken_[r->v] = rep.kind == ReportKind::lost ? 2 : std::max<char>(broken_[r->v], 1);
          if (!rep.place.empty()) {
            auto p = w_.find_place(rep.place);
            if (!p) return "robot " + rep.robot + " reports that it stopped in unknown place '" + rep.place + "'";
            stop_place_[r->v] = *p;
          }
          break;
        }
        case ReportKind::operator_request: any_request = true; break;
        case ReportKind::mission_cancelled: break;  // handled above
      }
    }
    trouble_ = any_breakdown                                                           ? Trouble::breakdown
               : any_request                                                           ? Trouble::requested
               : any_cancel && blocked_connections_.empty() && blocked_places_.empty() ? Trouble::cancelled
                                                                                       : Trouble::blocked;
    return std::nullopt;
  }

  static std::uint64_t key(PlaceId a, PlaceId b) {
    auto [lo, hi] = std::minmax(a.v, b.v);
    return (static_cast<std::uint64_t>(lo) << 32) | hi;
  }

  /// Does this move use a blocked connection or place?
  [[nodiscard]] bool crosses_block(const Action& a) const {
    if (a.type != ActionType::goto_place) return false;
    return blocked_pairs_.count(key(a.from, a.place)) || blocked_place_set_.count(a.place.v) ||
           blocked_place_set_.count(a.from.v);
  }

  // ---- the state at now
  void build_state_at_now() {
    const auto n = w_.robot_count();
    abandoned_.assign(n, -1);
    // a reporter's running move through what it reports blocked never really happened; a broken robot's
    // running action is abandoned
    for (std::uint32_t r = 0; r < n; ++r) {
      if (running_[r] < 0) continue;
      const auto& a = plan_.actions[static_cast<std::size_t>(running_[r])];
      if (broken_[r]) abandoned_[r] = running_[r];
      if (broken_[r] || (troubled_.count(r) && crosses_block(a))) running_[r] = -1;
    }
    spec_now_ = w_.spec();
    for (std::uint32_t r = 0; r < n; ++r)
      for (std::size_t k = 0; k < completed_[r]; ++k) apply_effect(spec_now_, w_, plan_.actions[by_robot_[r][k]]);
    // a broken robot stopped where it was, or where its running move was taking it
    for (const auto& [r, p] : stop_place_) {
      const auto& here = spec_now_.robots[r].place;
      const auto dest =
          abandoned_[r] >= 0 && plan_.actions[static_cast<std::size_t>(abandoned_[r])].type == ActionType::goto_place
              ? plan_.actions[static_cast<std::size_t>(abandoned_[r])].place
              : PlaceId{};
      if (w_.place(p).name != here && p != dest) {
        state_error_ = "robot " + w_.robot(RobotId{r}).name + " reports that it stopped in " + w_.place(p).name +
                       ", but by the state it is in " + here;
        return;
      }
    }
    // the robot's own word on where it is must fit the plan
    for (std::uint32_t r = 0; r < n; ++r) {
      const auto& said = reported_place_[r];
      if (said.empty()) continue;
      std::string dest =
          running_[r] >= 0 && plan_.actions[static_cast<std::size_t>(running_[r])].type == ActionType::goto_place
              ? w_.place(plan_.actions[static_cast<std::size_t>(running_[r])].place).name
              : std::string();
      if (said != spec_now_.robots[r].place && said != dest) {
        state_error_ = "robot " + w_.robot(RobotId{r}).name + " says it is in " + said +
                       ", but by the state it is in " + spec_now_.robots[r].place;
        return;
      }
    }
    // running actions on the new timeline
    for (std::uint32_t r = 0; r < n; ++r) {
      if (running_[r] < 0) continue;
      Action a = plan_.actions[static_cast<std::size_t>(running_[r])];
      Millis s = started_[r].value_or(a.start) - now_;
      if (s + a.duration <= 0) s = 1 - a.duration;  // overdue: it ends any moment now
      a.start = s;
      running_new_.push_back(a);
    }
    // missions: completed (every action but the marker done), settled (the rest is running), or open
    mission_state_.assign(missions_.size(), 0);  // 0 open, 1 settled, 2 completed, 3 cancelled
    std::vector<std::vector<std::uint32_t>> of_mission(missions_.size());
    for (std::uint32_t i = 0; i < plan_.actions.size(); ++i) {
      const auto m = plan_.actions[i].mission;
      if (m >= 0 && static_cast<std::size_t>(m) < missions_.size()) of_mission[m].push_back(i);
    }
    std::vector<std::int64_t> rank(plan_.actions.size(), 0);  // position in its robot's list
    for (const auto& list : by_robot_)
      for (std::size_t k = 0; k < list.size(); ++k) rank[list[k]] = static_cast<std::int64_t>(k);
    for (std::size_t m = 0; m < missions_.size(); ++m) {
      if (m >= plan_.assignment.size() || plan_.assignment[m] < 0) continue;
      bool done = true, settled = true;
      for (auto i : of_mission[m]) {
        const auto& a = plan_.actions[i];
        if (a.type == ActionType::complete) continue;
        const auto r = a.robot.v;
        const bool is_done = static_cast<std::size_t>(rank[i]) < completed_[r];
        const bool is_running = running_[r] == static_cast<std::int64_t>(i);
        done = done && is_done;
        settled = settled && (is_done || is_running);
      }
      mission_state_[m] = done ? 2 : settled ? 1 : 0;
    }
    for (auto m : cancelled_)
      if (mission_state_[m] != 2) mission_state_[m] = 3;  // left out of the new plan (a done one stays done)
    remaining_index_.assign(missions_.size(), -1);
    for (std::size_t m = 0; m < missions_.size(); ++m) {
      if (mission_state_[m] == 2) {
        completed_ids_.push_back(missions_[m].id);
      } else if (mission_state_[m] != 3) {
        remaining_index_[m] = static_cast<std::int32_t>(remaining_.size());
        remaining_.push_back(missions_[m]);
      }
    }
    apply_changes();
    spec_start_ = spec_now_;
    for (const auto& a : running_new_) apply_effect(spec_start_, w_, a);
  }

  /// Blocks, broken robots, and what they leave behind, on the state at now.
  void apply_changes() {
    for (const auto& [c, expiry] : blocked_connections_) {
      auto& cs = spec_now_.connections[c];
      cs.blocked = true;
      WorldChange ch;
      ch.kind = WorldChange::Kind::block_connection;
      ch.from = cs.from;
      ch.to = cs.to;
      ch.expires_in = expiry;
      changes_.push_back(ch);
    }
    for (const auto& [p, expiry] : blocked_places_) {
      spec_now_.places[p].blocked = true;
      WorldChange ch;
      ch.kind = WorldChange::Kind::block_place;
      ch.place = spec_now_.places[p].name;
      ch.expires_in = expiry;
      changes_.push_back(ch);
    }
    for (std::uint32_t r = 0; r < w_.robot_count(); ++r) {
      if (!broken_[r]) continue;
      auto& rs = spec_now_.robots[r];
      if (auto it = stop_place_.find(r); it != stop_place_.end()) rs.place = w_.place(it->second).name;
      rs.status = broken_[r] == 2 ? RobotStatus::lost : RobotStatus::out_of_service;
      WorldChange ch;
      ch.kind = broken_[r] == 2 ? WorldChange::Kind::robot_lost : WorldChange::Kind::robot_out_of_service;
      ch.robot = rs.name;
      ch.place = rs.place;
      changes_.push_back(ch);
      // lost during a move: it may be in the place it was entering as well as the one it left (it said
      // neither), so that place is blocked too, until it says where it is or an operator unblocks it
      // (docs/replanning.md)
      if (broken_[r] == 2 && !stop_place_.count(r) && abandoned_[r] >= 0) {
        const auto& a = plan_.actions[static_cast<std::size_t>(abandoned_[r])];
        if (a.type == ActionType::goto_place && w_.place(a.place).name != rs.place &&
            !spec_now_.places[a.place.v].blocked) {
          spec_now_.places[a.place.v].blocked = true;
          WorldChange bc;
          bc.kind = WorldChange::Kind::block_place;
          bc.place = spec_now_.places[a.place.v].name;
          bc.robot = rs.name;  // who may stand there
          changes_.push_back(bc);
        }
      }
      // what it carries stays where it stopped, and so does an object it was about to pick up there
      for (auto& o : spec_now_.objects) {
        const bool carried = o.used_by == rs.name;
        const bool at_it = o.place == rs.place && o.used_from.empty();
        if (!carried && !at_it) continue;
        o.used_by.clear();
        o.place = rs.place;
        o.used_from = opt_.fetch_from_neighbours ? fetch_places(rs.place) : std::vector<std::string>{};
        left_by_.emplace(o.name, rs.name);
        WorldChange oc;
        oc.kind = WorldChange::Kind::object_left;
        oc.object = o.name;
        oc.robot = rs.name;
        oc.place = rs.place;
        changes_.push_back(oc);
      }
    }
  }

  /// Leaf places next to `place` through connections that are not blocked.
  std::vector<std::string> fetch_places(const std::string& place) const {
    std::vector<std::string> out;
    auto leaf = [&](const std::string& name) {
      auto p = w_.find_place(name);
      return p && !spec_now_.places[p->v].inside.empty() && !spec_now_.places[p->v].blocked;
    };
    for (const auto& c : spec_now_.connections) {
      if (c.blocked) continue;
      if (c.from == place && leaf(c.to)) out.push_back(c.to);
      if (c.to == place && leaf(c.from)) out.push_back(c.from);
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

  // ---- one re-plan at a given scope
  std::vector<char> scope_robots(ReplanScope scope) const {
    std::vector<char> in(w_.robot_count(), 0);
    if (scope == ReplanScope::fleet) {
      for (std::uint32_t r = 0; r < w_.robot_count(); ++r) in[r] = broken_[r] ? 0 : 1;
      return in;
    }
    auto add_group_of = [&](std::uint32_t r) {
      in[r] = 1;
      for (const auto& g : plan_.groups)
        if (std::find(g.begin(), g.end(), RobotId{r}) != g.end())
          for (auto m : g) in[m.v] = 1;
    };
    for (auto r : troubled_) add_group_of(r);
    // a kept robot whose remaining route uses the blocked element must be re-planned too, with its group
    for (std::uint32_t r = 0; r < w_.robot_count(); ++r) {
      if (in[r]) continue;
      const auto& list = by_robot_[r];
      for (std::size_t k = completed_[r] + (running_[r] >= 0 ? 1 : 0); k < list.size(); ++k)
        if (crosses_block(plan_.actions[list[k]])) {
          add_group_of(r);
          break;
        }
    }
    return in;
  }

  ReplanOutcome attempt(ReplanScope scope) {
    const auto t0 = std::chrono::steady_clock::now();
    escalate_why_.clear();
    ReplanOutcome out;
    out.trouble = trouble_;
    out.scope = scope;
    out.changes = changes_;
    out.completed_missions = completed_ids_;
    out.world = spec_start_;
    out.missions = remaining_;
    for (auto r : troubled_) out.troubled_robots.push_back(w_.robot(RobotId{r}).name);

    const auto n = w_.robot_count();
    const auto in = scope_robots(scope);
    std::vector<char> planned(n, 0);
    for (std::uint32_t r = 0; r < n; ++r) {
      const auto& st = spec_now_.robots[r].status;
      planned[r] = in[r] && (st == RobotStatus::idle || st == RobotStatus::busy);
      if (planned[r]) out.replanned_robots.push_back(w_.robot(RobotId{r}).name);
    }

    // missions of the scope: open ones whose robot is re-planned (every open one for the fleet)
    std::vector<std::size_t> scope_missions;  // original indices
    for (std::size_t m = 0; m < missions_.size(); ++m) {
      if (mission_state_[m] != 0) continue;
      const auto a = m < plan_.assignment.size() ? plan_.assignment[m] : -1;
      if (scope == ReplanScope::fleet ? true : a >= 0 && in[static_cast<std::uint32_t>(a)]) scope_missions.push_back(m);
    }

    // kept robots' remaining actions on the new timeline, delayed alike when one of them runs late
    Millis lag = 0;
    for (std::uint32_t r = 0; r < n; ++r) {
      if (in[r] || broken_[r]) continue;
      const auto& list = by_robot_[r];
      std::size_t next = completed_[r];
      if (running_[r] >= 0) {
        const auto& a = plan_.actions[static_cast<std::size_t>(running_[r])];
        const auto it =
            std::find_if(running_new_.begin(), running_new_.end(), [&](const Action& x) { return x.robot.v == r; });
        lag = std::max(lag, it->end() - (a.end() - now_));
        ++next;
      } else if (next < list.size()) {
        lag = std::max(lag, now_ - plan_.actions[list[next]].start);
      }
    }
    std::vector<Action> kept;
    for (std::uint32_t r = 0; r < n; ++r) {
      if (in[r] || broken_[r]) continue;
      const auto& list = by_robot_[r];
      for (std::size_t k = completed_[r] + (running_[r] >= 0 ? 1 : 0); k < list.size(); ++k) {
        Action a = plan_.actions[list[k]];
        if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions_.size() && remaining_index_[a.mission] < 0)
          continue;  // the marker of a completed mission
        a.start = a.start - now_ + lag;
        a.mission =
            a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions_.size() ? remaining_index_[a.mission] : -1;
        kept.push_back(a);
      }
    }

    // the epoch: re-planned robots start when the last of their running actions ends
    Millis epoch = 0;
    for (const auto& a : running_new_)
      if (in[a.robot.v]) epoch = std::max(epoch, a.end());
    out.epoch = epoch;

    // the planning frame: the world at the epoch, kept robots as fixed reservations (cut at the epoch)
    WorldSpec frame = spec_now_;
    std::vector<Action> fixed;
    for (const auto& a : running_new_) {
      if (in[a.robot.v] || a.end() <= epoch) {
        apply_effect(frame, w_, a);
      } else {
        Action c = a;
        c.start = 0;
        c.duration = a.end() - epoch;
        c.mission = -1;
        fixed.push_back(c);
      }
    }
    for (const auto& a : kept) {
      if (a.end() <= epoch) {
        apply_effect(frame, w_, a);
      } else {
        Action c = a;
        c.start = std::max<Millis>(0, a.start - epoch);
        c.duration = a.end() - epoch - c.start;
        c.mission = -1;
        fixed.push_back(c);
      }
    }
    for (std::uint32_t r = 0; r < n; ++r)
      if (!in[r] && !broken_[r]) frame.robots[r].speed = kObstacleSpeed;

    PlanRequest req;
    std::optional<World> frame_world;
    try {
      frame_world.emplace(w_, frame);
    } catch (const WorldError& e) {
      out.status = ReplanStatus::failed;
      out.reason = "the state at the epoch is not a valid world (" + e.element() + ": " + e.rule() + ")";
      return out;
    }
    req.world = &*frame_world;
    // a mission with a step whose every place is taken for good by a robot that cannot move fails here:
    // the planner would give it to a robot and lose that robot's other missions with it
    std::vector<MissionFailure> hopeless;
    {
      std::map<std::uint32_t, std::string> parked;  // place -> robot that stays there for ever
      for (std::uint32_t r = 0; r < n; ++r)
        if (!frame_world->robot_available(RobotId{r}))
          parked[frame_world->robot_place(RobotId{r}).v] = frame_world->robot(RobotId{r}).name;
      std::vector<MissionSpec> candidates;
      for (auto m : scope_missions) candidates.push_back(missions_[m]);
      std::vector<char> drop(scope_missions.size(), 0);
      if (!parked.empty()) {
        // the places a planned robot can still reach, with the parked robots as walls (abilities aside)
        std::vector<char> reach(frame_world->place_count(), 0);
        std::vector<PlaceId> todo;
        for (std::uint32_t r = 0; r < n; ++r)
          if (planned[r]) {
            const auto p = frame_world->robot_place(RobotId{r});
            if (!reach[p.v]) todo.push_back(p);
            reach[p.v] = 1;
          }
        while (!todo.empty()) {
          const auto p = todo.back();
          todo.pop_back();
          for (const auto& nb : frame_world->neighbours(p))
            if (!reach[nb.place.v] && !parked.count(nb.place.v)) {
              reach[nb.place.v] = 1;
              todo.push_back(nb.place);
            }
        }
        std::string all_parked;
        for (const auto& [place, who] : parked) all_parked += (all_parked.empty() ? "" : ", ") + who;
        for (const auto& t : decompose(*frame_world, candidates).tasks)
          for (const auto& step : t.steps) {
            std::set<std::string> who;
            bool taken = !step.spots.empty(), reachable = false;
            for (const auto& sp : step.spots) {
              auto it = parked.find(sp.place.v);
              if (it == parked.end())
                taken = false;
              else
                who.insert(it->second);
              reachable = reachable || reach[sp.place.v];
            }
            if (!taken && reachable) continue;
            std::string names;
            for (const auto& x : who) names += (names.empty() ? "" : ", ") + x;
            const std::string act(to_string(step.action));
            hopeless.push_back({candidates[t.mission].id,
                                taken
                                    ? "every place to " + act + " is taken by a robot that cannot move (" + names + ")"
                                    : "no robot can reach a place to " + act +
                                          " any more: robots that cannot move stand in the way (" + all_parked + ")"});
            drop[t.mission] = 1;
            break;
          }
      }
      std::vector<std::size_t> keep;
      for (std::size_t i = 0; i < scope_missions.size(); ++i)
        if (!drop[i]) keep.push_back(scope_missions[i]);
      scope_missions = std::move(keep);
    }
    for (auto m : scope_missions) req.missions.push_back(missions_[m]);
    for (std::uint32_t r = 0; r < n; ++r)
      if (planned[r]) req.robots.push_back(RobotId{r});
    req.fixed = std::move(fixed);
    req.options = opt_.plan;
    out.times.state_ms = ms_since(t0);

    // plan (with no robot to plan, every scope mission fails; the planner would take every robot instead)
    auto t1 = std::chrono::steady_clock::now();
    Plan sub;
    if (!req.robots.empty()) {
      sub = planner_.solve(req, ex_);
    } else if (!req.missions.empty()) {
      sub.status = PlanStatus::failed;
      sub.assignment.assign(req.missions.size(), -1);
      for (const auto& m : req.missions) sub.failures.push_back({m.id, "no robot is left to do it"});
    }
    out.times.planner_ms = ms_since(t1);
    const auto& st = sub.stats.times;
    out.times.coarse_ms = st.goals_ms + st.allocation_ms + st.coarse_ms + st.grouping_ms;
    out.times.fine_ms = st.fine_ms + st.merge_ms;

    // merge
    auto t2 = std::chrono::steady_clock::now();
    Plan& p = out.plan;
    p.assignment.assign(remaining_.size(), -1);
    for (std::size_t m = 0; m < missions_.size(); ++m)
      if (remaining_index_[m] >= 0 && m < plan_.assignment.size())
        p.assignment[static_cast<std::size_t>(remaining_index_[m])] = plan_.assignment[m];
    for (auto m : scope_missions) p.assignment[static_cast<std::size_t>(remaining_index_[m])] = -1;
    for (const auto& f : hopeless)
      for (std::size_t i = 0; i < remaining_.size(); ++i)
        if (remaining_[i].id == f.mission) p.assignment[i] = -1;
    p.actions = kept;
    for (auto a : sub.actions) {
      a.start += epoch;
      if (a.mission >= 0) a.mission = remaining_index_[scope_missions[static_cast<std::size_t>(a.mission)]];
      p.actions.push_back(a);
    }
    for (std::size_t i = 0; i < sub.assignment.size() && i < scope_missions.size(); ++i)
      p.assignment[static_cast<std::size_t>(remaining_index_[scope_missions[i]])] = sub.assignment[i];
    for (const auto& a : plan_.coarse) {
      if (in[a.robot.v] || broken_[a.robot.v] || a.start < now_) continue;
      Action c = a;
      c.start = c.start - now_ + lag;
      c.mission =
          c.mission >= 0 && static_cast<std::size_t>(c.mission) < missions_.size() ? remaining_index_[c.mission] : -1;
      p.coarse.push_back(c);
    }
    for (auto a : sub.coarse) {
      a.start += epoch;
      if (a.mission >= 0) a.mission = remaining_index_[scope_missions[static_cast<std::size_t>(a.mission)]];
      p.coarse.push_back(a);
    }
    std::stable_sort(p.actions.begin(), p.actions.end(), by_start_then_robot);
    std::stable_sort(p.coarse.begin(), p.coarse.end(), by_start_then_robot);
    if (scope == ReplanScope::group)
      for (const auto& g : plan_.groups)
        if (!g.empty() && !in[g.front().v]) p.groups.push_back(g);
    for (const auto& g : sub.groups) p.groups.push_back(g);
    std::sort(p.groups.begin(), p.groups.end());

    // failures: the new ones, with the reason a left object could not be fetched; a group keeps older ones
    std::set<std::string> failed_before;
    for (const auto& f : plan_.failures) failed_before.insert(f.mission);
    auto explain = [&](MissionFailure& f) {
      for (const auto& m : remaining_)
        if (m.id == f.mission && m.type == MissionType::delivery && left_by_.count(m.object))
          f.reason = "object '" + m.object + "' was left by robot " + left_by_.at(m.object) + " in " +
                     spec_now_.objects[w_.find_object(m.object)->v].place + ": " + f.reason;
    };
    for (auto f : sub.failures) {
      explain(f);
      if (!failed_before.count(f.mission)) escalate_why_ = "mission '" + f.mission + "' cannot be done by the group";
      p.failures.push_back(f);
    }
    for (auto f : hopeless) {  // no wider scope helps with these
      explain(f);
      p.failures.push_back(f);
    }
    if (scope == ReplanScope::group)
      for (const auto& f : plan_.failures) {
        auto it =
            std::find_if(remaining_.begin(), remaining_.end(), [&](const MissionSpec& m) { return m.id == f.mission; });
        if (it != remaining_.end()) p.failures.push_back(f);
      }
    summarise_merged(p, sub.stats);

    for (auto a : running_new_) {
      if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions_.size())
        a.mission = remaining_index_[a.mission];
      out.running.push_back(a);
    }
    std::stable_sort(out.running.begin(), out.running.end(), by_start_then_robot);

    // the oracle: the merged plan with the running actions, from the world before they end
    out.check = validate_running(out.world, w_, out.missions, p, out.running);
    out.times.merge_ms = ms_since(t2);
    if (!out.check.ok()) {
      const auto& v = *out.check.violation;
      if (escalate_why_.empty()) escalate_why_ = "the merged plan breaks " + v.rule + " (" + v.message + ")";
      out.status = ReplanStatus::failed;
      out.reason = "the merged plan does not validate: " + v.rule + ": " + v.message;
      return out;
    }
    out.status = ReplanStatus::replanned;
    out.reason =
        scope == ReplanScope::group
            ? (trouble_ == Trouble::cancelled
                   ? "mission cancelled: only the group of its robot is re-planned; the other groups keep their plans"
                   : "blocked path: only the group of the robots in trouble is re-planned; the other groups keep their "
                     "plans")
        : trouble_ == Trouble::breakdown ? "breakdown: every remaining robot and mission is re-planned"
                                         : "the whole fleet is re-planned";
    return out;
  }

  // ---- continuous operation: new missions into the plan in execution
  ReplanOutcome arrive(const std::vector<MissionSpec>& arrivals, const ArrivalOptions& aopt) {
    const auto t0 = std::chrono::steady_clock::now();
    ReplanOutcome out;
    out.trouble = Trouble::arrival;
    out.scope = ReplanScope::incremental;
    out.completed_missions = completed_ids_;
    // out.world (spec_start_) is set once, on the result (a world is large: copied once)
    const auto n = w_.robot_count();
    const Millis eps = opt_.plan.epsilon;

    // every robot keeps its remaining actions, delayed alike when one of them runs late (as in attempt())
    Millis lag = 0;
    for (std::uint32_t r = 0; r < n; ++r) {
      const auto& list = by_robot_[r];
      if (running_[r] >= 0) {
        const auto& a = plan_.actions[static_cast<std::size_t>(running_[r])];
        const auto it =
            std::find_if(running_new_.begin(), running_new_.end(), [&](const Action& x) { return x.robot.v == r; });
        lag = std::max(lag, it->end() - (a.end() - now_));
      } else if (completed_[r] < list.size()) {
        lag = std::max(lag, now_ - plan_.actions[list[completed_[r]]].start);
      }
    }
    std::vector<Action> kept;
    for (std::uint32_t r = 0; r < n; ++r) {
      const auto& list = by_robot_[r];
      for (std::size_t k = completed_[r] + (running_[r] >= 0 ? 1 : 0); k < list.size(); ++k) {
        Action a = plan_.actions[list[k]];
        const bool tagged = a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions_.size();
        if (tagged && remaining_index_[a.mission] < 0) continue;  // the marker of a completed mission
        a.start = a.start - now_ + lag;
        a.mission = tagged ? remaining_index_[a.mission] : -1;
        kept.push_back(a);
      }
    }

    // in (start, robot) order, so that every merge below is a merge, not a sort
    std::stable_sort(kept.begin(), kept.end(), by_start_then_robot);

    // which arrivals can be planned now: not already in the plan, and their object not moved by it any more
    std::set<std::string> known;
    for (const auto& m : missions_) known.insert(m.id);
    std::set<std::uint32_t> moving;
    for (const auto* list : {&running_new_, &kept})
      for (const auto& a : *list)
        if (a.object.valid() && (a.type == ActionType::pick_up || a.type == ActionType::drop_off))
          moving.insert(a.object.v);
    std::vector<MissionSpec> accepted;
    std::vector<double> accepted_waited;  // ms since submission, per accepted mission (ArrivalOptions::waited_ms)
    std::vector<MissionFailure> refused;
    for (const auto& m : arrivals) {
      if (known.count(m.id)) {
        refused.push_back({m.id, "mission '" + m.id + "' is in the plan in execution already"});
        continue;
      }
      if (m.type == MissionType::delivery)
        if (auto o = w_.find_object(m.object); o && moving.count(o->v)) {
          out.deferred.push_back(m.id);
          continue;
        }
      known.insert(m.id);
      accepted.push_back(m);
      const auto k = static_cast<std::size_t>(&m - arrivals.data());
      accepted_waited.push_back(k < aopt.waited_ms.size() ? static_cast<double>(aopt.waited_ms[k]) : 0.0);
    }

    // the frame: t = 0 is now; the world as the committed work leaves it; that work as fixed reservations
    WorldSpec frame = spec_now_;
    const std::vector<Action> committed = merged_in_order(running_new_, kept);
    for (const auto& a : committed) apply_effect(frame, w_, a);
    std::vector<Millis> ready(n, 0);
    std::vector<Action> fixed;
    for (auto c : committed) {
      if (c.start < 0) {  // running: from now on
        c.duration = c.end();
        c.start = 0;
      }
      c.mission = -1;
      ready[c.robot.v] = std::max(ready[c.robot.v], c.end() + eps);
      fixed.push_back(c);
    }
    std::optional<World> frame_world, before;
    try {
      frame_world.emplace(w_, std::move(frame));
    } catch (const WorldError& e) {
      out.status = ReplanStatus::failed;
      out.reason = "the state after the plan in execution is not a valid world (" + e.element() + ": " + e.rule() + ")";
      return out;
    }
    try {  // the world the merged plan is checked from: the state at now, before the running actions' effects
      before.emplace(w_, std::move(spec_now_));
    } catch (const WorldError& e) {
      out.status = ReplanStatus::failed;
      out.reason = "the state at now is not a valid world (" + e.element() + ": " + e.rule() + ")";
      return out;
    }
    const World& fw = *frame_world;
    std::set<std::string> unavailable(aopt.unavailable.begin(), aopt.unavailable.end());
    std::vector<RobotId> free_robots;
    for (std::uint32_t r = 0; r < n; ++r)
      if (fw.robot_available(RobotId{r}) && !unavailable.count(fw.robot(RobotId{r}).name))
        free_robots.push_back(RobotId{r});

    // when robot r can be at task t's first place: free time + straight line / speed (ms)
    auto soonest_at = [&](const Task& t, RobotId r) {
      const auto& at = fw.place(fw.robot_place(r)).position;
      double metres = INFINITY;
      for (const auto& sp : t.steps.front().spots) {
        const auto& q = fw.place(sp.place).position;
        metres = std::min(metres, std::hypot(q.x - at.x, q.y - at.y));
      }
      return static_cast<double>(ready[r.v]) + metres / fw.robot(r).speed * 1000.0;
    };

    // the commitment horizon: a robot takes new work only when its committed work ends within it, one new
    // mission each, the nearest first; the missions no such robot takes wait (`waiting`) for the next round
    if (aopt.horizon_ms > 0 && !accepted.empty()) {
      const auto dec = decompose(fw, accepted);
      std::vector<std::tuple<double, std::size_t, std::uint32_t>> pairs;
      std::vector<char> take(accepted.size(), 0);
      for (const auto& t : dec.tasks) {
        const auto& m = accepted[t.mission];
        if (!m.robot.empty() || t.steps.empty()) {
          take[t.mission] = 1;
          continue;
        }
        for (auto r : t.capable) {
          if (std::find(free_robots.begin(), free_robots.end(), r) == free_robots.end()) continue;
          if (ready[r.v] > aopt.horizon_ms) continue;
          pairs.emplace_back(soonest_at(t, r) - kHorizonAgeWeight * accepted_waited[t.mission], t.mission, r.v);
        }
      }
      std::sort(pairs.begin(), pairs.end());
      std::set<std::uint32_t> busy;
      for (const auto& [cost, mi, r] : pairs) {
        if (take[mi] || busy.count(r)) continue;
        take[mi] = 1;
        busy.insert(r);
      }
      // missions decompose refused stay accepted: the planner reports their failure
      std::vector<char> in_dec(accepted.size(), 0);
      for (const auto& t : dec.tasks) in_dec[t.mission] = 1;
      std::vector<MissionSpec> now_taken;
      for (std::size_t i = 0; i < accepted.size(); ++i) {
        if (take[i] || !in_dec[i]) {
          now_taken.push_back(accepted[i]);
        } else {
          out.waiting.push_back(accepted[i].id);
        }
      }
      accepted = std::move(now_taken);
    }

    // candidates: per mission, the robots that can be at its first place soonest (straight line), and the
    // robot it names
    std::vector<RobotId> candidates;
    {
      std::set<std::uint32_t> chosen;
      const auto dec = decompose(fw, accepted);
      for (const auto& t : dec.tasks) {
        const auto& m = accepted[t.mission];
        if (!m.robot.empty())
          if (auto r = fw.find_robot(m.robot)) chosen.insert(r->v);
        if (t.steps.empty()) continue;
        std::vector<std::pair<double, std::uint32_t>> soonest;
        for (auto r : t.capable) {
          if (std::find(free_robots.begin(), free_robots.end(), r) == free_robots.end()) continue;
          soonest.push_back({soonest_at(t, r), r.v});
        }
        std::sort(soonest.begin(), soonest.end());
        const auto k = aopt.candidates == 0 ? soonest.size() : std::min(soonest.size(), aopt.candidates);
        for (std::size_t i = 0; i < k; ++i) chosen.insert(soonest[i].second);
        // a robot parked on one of the mission's places or next to it would stand in the way as a fixed
        // reservation: in the request, the planner can move it aside
        for (const auto& step : t.steps)
          for (const auto& sp : step.spots)
            for (auto r : free_robots) {
              const auto at = fw.robot_place(r);
              if (at == sp.place) {
                chosen.insert(r.v);
                continue;
              }
              for (const auto& nb : fw.neighbours(sp.place))
                if (nb.place == at) chosen.insert(r.v);
            }
      }
      for (auto r : chosen) candidates.push_back(RobotId{r});
    }
    out.times.state_ms = ms_since(t0);

    auto solve = [&](const std::vector<RobotId>& robots) {
      PlanRequest req;
      req.world = &fw;
      req.missions = accepted;
      req.robots = robots;
      req.fixed = fixed;
      req.ready_at = ready;
      req.options = opt_.plan;
      req.options.true_bound = false;
      req.options.improve = false;
      Plan sub;
      if (accepted.empty()) return sub;
      if (robots.empty()) {
        sub.status = PlanStatus::failed;
        sub.assignment.assign(accepted.size(), -1);
        for (const auto& m : accepted) sub.failures.push_back({m.id, "no robot is available to do it"});
        return sub;
      }
      return planner_.solve(req, ex_);
    };
    auto t1 = std::chrono::steady_clock::now();
    Plan sub = solve(candidates);
    bool widened = false;
    auto merge_and_check = [&](const Plan& part) {
      auto t2 = std::chrono::steady_clock::now();
      ReplanOutcome o = out;
      merge_arrivals(o, kept, accepted, refused, part);
      o.check = validate_from(*before, o.missions, o.plan, o.running);
      o.times.merge_ms = ms_since(t2);
      return o;
    };
    auto result = merge_and_check(sub);
    if ((!sub.failures.empty() || !result.check.ok()) && candidates.size() < free_robots.size()) {
      // the nearest robots could not do it all (boxed in, or parked robots in the way): every robot
      sub = solve(free_robots);
      result = merge_and_check(sub);
      widened = true;
    }
    result.world = std::move(spec_start_);
    result.escalated = widened;
    result.times.planner_ms = ms_since(t1) - result.times.merge_ms;
    const auto& st = sub.stats.times;
    result.times.coarse_ms = st.goals_ms + st.allocation_ms + st.coarse_ms + st.grouping_ms;
    result.times.fine_ms = st.fine_ms + st.merge_ms;
    if (!result.check.ok()) {
      const auto& v = *result.check.violation;
      result.status = ReplanStatus::failed;
      result.reason = "the merged plan does not validate: " + v.rule + ": " + v.message;
      return result;
    }
    result.status = ReplanStatus::replanned;
    result.reason = std::to_string(accepted.size()) + " new missions planned into the plan in execution" +
                    (widened ? " (every available robot considered)" : "") + "; nothing of it changed";
    return result;
  }

  /// The merged plan of add_missions: the kept actions, the new ones, and the missions of both.
  void merge_arrivals(ReplanOutcome& out, const std::vector<Action>& kept, const std::vector<MissionSpec>& accepted,
                      const std::vector<MissionFailure>& refused, const Plan& sub) {
    out.missions = remaining_;
    const auto base = static_cast<std::int32_t>(remaining_.size());
    out.missions.insert(out.missions.end(), accepted.begin(), accepted.end());
    Plan& p = out.plan;
    p = Plan{};
    p.assignment.assign(out.missions.size(), -1);
    for (std::size_t m = 0; m < missions_.size(); ++m)
      if (remaining_index_[m] >= 0 && m < plan_.assignment.size())
        p.assignment[static_cast<std::size_t>(remaining_index_[m])] = plan_.assignment[m];
    for (std::size_t i = 0; i < sub.assignment.size() && i < accepted.size(); ++i)
      p.assignment[static_cast<std::size_t>(base) + i] = sub.assignment[i];
    std::vector<char> given(w_.robot_count(), 0);
    std::vector<Action> fresh;
    fresh.reserve(sub.actions.size());
    for (auto a : sub.actions) {
      if (a.mission >= 0) a.mission += base;
      if (a.robot.v < given.size()) given[a.robot.v] = 1;
      fresh.push_back(a);
    }
    p.actions = merged_in_order(kept, fresh);
    std::vector<Action> coarse_kept, coarse_new;
    for (const auto& a : plan_.coarse) {
      if (a.start < now_) continue;
      Action c = a;
      c.start -= now_;
      const bool tagged = c.mission >= 0 && static_cast<std::size_t>(c.mission) < missions_.size();
      c.mission = tagged ? remaining_index_[c.mission] : -1;
      coarse_kept.push_back(c);
    }
    for (auto a : sub.coarse) {
      if (a.mission >= 0) a.mission += base;
      coarse_new.push_back(a);
    }
    p.coarse = merged_in_order(std::move(coarse_kept), coarse_new);
    // groups: robots planned together in either plan stay together (a later group re-plan takes them all)
    {
      const auto n = w_.robot_count();
      std::vector<std::uint32_t> parent(n);
      std::iota(parent.begin(), parent.end(), 0u);
      auto find = [&](std::uint32_t x) {
        while (parent[x] != x) x = parent[x] = parent[parent[x]];
        return x;
      };
      std::vector<char> in(n, 0);
      for (const auto* gs : {&plan_.groups, &sub.groups})
        for (const auto& g : *gs)
          for (auto r : g) {
            if (r.v >= n) continue;
            in[r.v] = 1;
            parent[find(r.v)] = find(g.front().v);
          }
      std::map<std::uint32_t, std::vector<RobotId>> by_root;
      for (std::uint32_t r = 0; r < n; ++r)
        if (in[r]) by_root[find(r)].push_back(RobotId{r});
      for (auto& [root, g] : by_root) p.groups.push_back(std::move(g));
      std::sort(p.groups.begin(), p.groups.end());
    }
    for (const auto& f : plan_.failures)
      if (std::any_of(remaining_.begin(), remaining_.end(), [&](const MissionSpec& m) { return m.id == f.mission; }))
        p.failures.push_back(f);
    p.failures.insert(p.failures.end(), sub.failures.begin(), sub.failures.end());
    p.failures.insert(p.failures.end(), refused.begin(), refused.end());
    summarise_merged(p, sub.stats);
    out.running.clear();
    for (auto a : running_new_) {
      if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions_.size())
        a.mission = remaining_index_[a.mission];
      out.running.push_back(a);
    }
    std::stable_sort(out.running.begin(), out.running.end(), by_start_then_robot);
    out.replanned_robots.clear();
    for (std::uint32_t r = 0; r < w_.robot_count(); ++r)
      if (given[r]) out.replanned_robots.push_back(w_.robot(RobotId{r}).name);
  }

  const ReplanInput& in_;
  const World& w_;
  const Plan& plan_;
  const std::vector<MissionSpec>& missions_;
  Planner& planner_;
  const ReplanOptions& opt_;
  Executor& ex_;
  Millis now_;

  std::vector<std::vector<std::uint32_t>> by_robot_;
  std::vector<std::size_t> completed_;
  std::vector<std::int64_t> running_;    // index into plan.actions, -1 none
  std::vector<std::int64_t> abandoned_;  // a broken robot's running action, -1 none
  std::vector<std::optional<Millis>> started_;
  std::vector<std::string> reported_place_;

  Trouble trouble_ = Trouble::blocked;
  std::set<std::uint32_t> troubled_;
  std::set<std::size_t> cancelled_;  // missions cancelled by an operator (indices)
  std::vector<char> broken_;         // 1 out of service, 2 lost
  std::map<std::uint32_t, PlaceId> stop_place_;
  std::vector<std::pair<std::size_t, std::optional<Millis>>> blocked_connections_;
  std::vector<std::pair<std::uint32_t, std::optional<Millis>>> blocked_places_;
  std::set<std::uint64_t> blocked_pairs_;
  std::set<std::uint32_t> blocked_place_set_;

  WorldSpec spec_now_, spec_start_;
  std::string state_error_;
  std::vector<Action> running_new_;
  std::vector<char> mission_state_;
  std::vector<std::int32_t> remaining_index_;
  std::vector<MissionSpec> remaining_;
  std::vector<std::string> completed_ids_;
  std::vector<WorldChange> changes_;
  std::map<std::string, std::string> left_by_;  // object -> robot that left it
  std::string escalate_why_;
};

}  // namespace

ExecutionState nominal_state(const World& world, const Plan& plan, Millis now) {
  ExecutionState s;
  s.now = now;
  auto by_robot = actions_by_robot(world, plan);
  for (std::uint32_t r = 0; r < world.robot_count(); ++r) {
    RobotProgress p;
    p.robot = world.robot(RobotId{r}).name;
    const auto& list = by_robot[r];
    while (p.completed < list.size() && plan.actions[list[p.completed]].end() <= now) ++p.completed;
    p.in_progress = p.completed < list.size() && plan.actions[list[p.completed]].start <= now;
    s.robots.push_back(std::move(p));
  }
  return s;
}

ValidationResult validate_with_running(const World& start, const std::vector<MissionSpec>& missions, const Plan& plan,
                                       const std::vector<Action>& running) {
  return validate_running(start.spec(), start, missions, plan, running);
}

namespace {

ValidationResult validate_running(const WorldSpec& start, const World& names, const std::vector<MissionSpec>& missions,
                                  const Plan& plan, const std::vector<Action>& running) {
  WorldSpec before = start;
  Millis origin = 0;
  for (const auto& a : running) {
    if (!a.robot.valid() || a.robot.v >= before.robots.size()) continue;
    undo_effect(before, names, a);
    origin = std::min(origin, a.start);
  }
  std::optional<World> w;
  try {
    w.emplace(names, std::move(before));
  } catch (const WorldError& e) {
    ValidationResult r;
    r.violation =
        Violation{"bad_state", "", 0, "",
                  "the world before the running actions is not valid (" + e.element() + ": " + e.what() + ")"};
    return r;
  }
  return validate_from(*w, missions, plan, running);
}

ValidationResult validate_from(const World& before, const std::vector<MissionSpec>& missions, const Plan& plan,
                               const std::vector<Action>& running) {
  Millis origin = 0;
  for (const auto& a : running)
    if (a.robot.valid() && a.robot.v < before.robot_count()) origin = std::min(origin, a.start);
  Plan shifted;  // what the validator reads of a plan: its actions, failures and assignment
  shifted.assignment = plan.assignment;
  shifted.failures = plan.failures;
  shifted.actions.reserve(running.size() + plan.actions.size());
  for (auto a : running) {
    a.start -= origin;
    shifted.actions.push_back(a);
  }
  for (auto a : plan.actions) {
    a.start -= origin;
    shifted.actions.push_back(a);
  }
  auto r = validate(before, missions, shifted);
  if (r.violation) r.violation->time += origin;
  return r;
}

}  // namespace

ReplanEvent to_event(const ReplanOutcome& o) {
  ReplanEvent e;
  e.status = std::string(to_string(o.status));
  e.trouble = std::string(to_string(o.trouble));
  e.scope = std::string(to_string(o.scope));
  e.reason = o.reason;
  e.escalated = o.escalated;
  e.valid = o.status == ReplanStatus::replanned && o.check.ok();
  e.troubled_robots = o.troubled_robots;
  e.replanned_robots = o.replanned_robots;
  for (const auto& f : o.plan.failures) e.failed_missions.push_back(f.mission);
  e.completed_missions = o.completed_missions;
  for (const auto& c : o.changes)
    e.changes.push_back({std::string(to_string(c.kind)), c.from, c.to, c.place, c.robot, c.object, c.expires_in});
  e.epoch = o.epoch;
  e.makespan = o.plan.stats.makespan;
  e.times = o.times;
  return e;
}

ReplanPolicy::ReplanPolicy(std::unique_ptr<Planner> planner, ReplanOptions options)
    : planner_(std::move(planner)), options_(options) {
  if (!planner_) throw std::invalid_argument("ReplanPolicy needs a planner");
}

ReplanOutcome ReplanPolicy::replan(const ReplanInput& input, Executor& executor) {
  if (!input.world || !input.plan || !input.missions)
    throw std::invalid_argument("ReplanInput needs a world, a plan and its missions");
  return Replanner(input, *planner_, options_, executor).run();
}

ReplanOutcome ReplanPolicy::add_missions(const ReplanInput& input, const std::vector<MissionSpec>& arrivals,
                                         const ArrivalOptions& arrival, Executor& executor) {
  if (!input.world || !input.plan || !input.missions)
    throw std::invalid_argument("ReplanInput needs a world, a plan and its missions");
  return Replanner(input, *planner_, options_, executor).run_arrivals(arrivals, arrival);
}

}  // namespace fleetd::core
