// The independent plan validator (DESIGN.md, "Semantics the planner must keep"; docs/validator.md).
//
// It shares no code with the planners: it reads only the core data types and World queries, and simulates
// the plan on its own. Three sweeps, each O(n log n) in the number of actions:
//   1. per robot, actions in start order: time order, position, connections, abilities, travel time;
//      this also yields every robot's occupancy intervals [from, to) and its final place;
//   2. per place, occupancy intervals in start order: no two robots' intervals overlap;
//   3. per object, uses in start order: where it is, who holds it, who charges at it.
// Every sweep proposes violations; the earliest (time, then robot, then discovery order) is reported.
// Goals are checked last, against the final state, at the plan's makespan.
#include <fleetd/core/validator.hpp>

#include <algorithm>
#include <cstdio>
#include <unordered_map>
#include <unordered_set>

namespace fleetd::core {
namespace {

std::string seconds(Millis t) {
  if (t >= kForever) return "the end of the plan";
  char buf[48];
  const char* sign = t < 0 ? "-" : "";
  Millis a = t < 0 ? -t : t;
  std::snprintf(buf, sizeof buf, "%s%lld.%03lld s", sign, static_cast<long long>(a / 1000),
                static_cast<long long>(a % 1000));
  return buf;
}

/// One robot's stay in one place: [from, to). `entered` is false for the start place (it was there at 0).
struct Stay {
  std::uint32_t place;
  std::uint32_t robot;
  Millis from;
  Millis to;
  bool entered;
};

class Checker {
 public:
  Checker(const World& world, const std::vector<MissionSpec>& missions, const Plan& plan,
          const std::vector<Action>& fixed)
      : w_(world), missions_(missions), plan_(plan) {
    all_.reserve(plan.actions.size() + fixed.size());
    // fixed actions first: at equal start times the commitment was there first, the new plan is blamed
    for (const auto& a : fixed) all_.push_back(&a);
    for (const auto& a : plan.actions) all_.push_back(&a);
    for (const auto* a : all_) makespan_ = std::max(makespan_, a->end());
  }

  ValidationResult run() {
    sweep_robots();
    sweep_places();
    sweep_objects();
    check_goals();
    ValidationResult r;
    if (best_) r.violation = std::move(best_->v);
    return r;
  }

 private:
  struct Candidate {
    Violation v;
    std::uint32_t robot_rank;
    std::size_t seq;
  };

  // ---- reporting: keep only the earliest candidate
  void report(std::string rule, RobotId r, Millis t, PlaceId p, std::string message) {
    const std::uint32_t rank = r.valid() && r.v < w_.robot_count() ? r.v : RobotId::kNone;
    const std::size_t seq = seq_++;
    if (best_ && std::tie(best_->v.time, best_->robot_rank, best_->seq) <= std::tie(t, rank, seq)) return;
    Violation v;
    v.rule = std::move(rule);
    v.robot = rank != RobotId::kNone ? w_.robot(r).name : std::string();
    v.time = t;
    v.place = p.valid() && p.v < w_.place_count() ? w_.place(p).name : std::string();
    v.message = std::move(message);
    best_ = Candidate{std::move(v), rank, seq};
  }

  [[nodiscard]] bool place_ok(PlaceId p) const { return p.valid() && p.v < w_.place_count(); }
  [[nodiscard]] bool object_ok(ObjectId o) const { return o.valid() && o.v < w_.object_count(); }
  [[nodiscard]] const std::string& pname(PlaceId p) const { return w_.place(p).name; }
  [[nodiscard]] const std::string& rname(RobotId r) const { return w_.robot(r).name; }
  [[nodiscard]] const std::string& oname(ObjectId o) const { return w_.object(o).name; }
  [[nodiscard]] std::string what(const Action& a) const {
    return std::string(to_string(a.type)) + " at " + seconds(a.start);
  }

  /// Is a connection between a and b in the map at all (blocked or not)?
  bool connected_at_all(PlaceId a, PlaceId b) {
    if (raw_connections_.empty() && !w_.connections().empty()) {
      for (const auto& c : w_.connections()) {
        auto x = w_.find_place(c.from), y = w_.find_place(c.to);
        if (x && y) raw_connections_.insert(key(*x, *y));
      }
    }
    return raw_connections_.count(key(a, b)) != 0;
  }
  static std::uint64_t key(PlaceId a, PlaceId b) {
    auto [lo, hi] = std::minmax(a.v, b.v);
    return (static_cast<std::uint64_t>(lo) << 32) | hi;
  }

  // ---- sweep 1: each robot's own timeline
  void sweep_robots() {
    std::vector<std::vector<std::uint32_t>> by_robot(w_.robot_count());
    for (std::uint32_t i = 0; i < all_.size(); ++i) {
      const Action& a = *all_[i];
      if (!a.robot.valid() || a.robot.v >= w_.robot_count()) {
        // the completion marker names no one necessarily; anything else needs a robot
        if (a.type != ActionType::complete)
          report("bad_action", RobotId{}, a.start, PlaceId{}, what(a) + " names no robot of this world");
        continue;
      }
      by_robot[a.robot.v].push_back(i);
    }
    final_place_.assign(w_.robot_count(), PlaceId{});
    for (std::uint32_t r = 0; r < w_.robot_count(); ++r) {
      auto& list = by_robot[r];
      std::sort(list.begin(), list.end(), [&](std::uint32_t x, std::uint32_t y) {
        return std::tie(all_[x]->start, x) < std::tie(all_[y]->start, y);
      });
      walk_robot(RobotId{r}, list);
    }
  }

  void walk_robot(RobotId r, const std::vector<std::uint32_t>& list) {
    const RobotSpec& rs = w_.robot(r);
    PlaceId pos = w_.robot_place(r);
    Millis stay_from = 0;
    bool entered = false;
    Millis busy_until = 0;
    const Action* previous = nullptr;
    if (!list.empty() && !w_.robot_available(r)) {
      const Action& a = *all_[list.front()];
      report("robot_unavailable", r, a.start, pos,
             "robot " + rs.name + " is " + std::string(to_string(rs.status)) + " but is given " + what(a) + ".");
    }
    for (auto idx : list) {
      const Action& a = *all_[idx];
      if (a.duration < 0 || a.start < 0) {
        report("bad_action", r, a.start, PlaceId{}, what(a) + " has a negative start or duration.");
        continue;
      }
      // the paper's delivery marker names no robot in its line (a planner starts it while the robot drives on):
      // the robot it is charged to is not busy with it
      if (a.type == ActionType::complete && a.object.valid()) continue;
      if (previous && a.start < busy_until) {
        report("overlap", r, a.start, place_ok(a.place) ? a.place : PlaceId{},
               "robot " + rs.name + " starts " + what(a) + " before its " + std::string(to_string(previous->type)) +
                   " ends at " + seconds(busy_until) + ".");
      }
      busy_until = std::max(busy_until, a.end());
      previous = &a;
      switch (a.type) {
        case ActionType::move:
        case ActionType::move_same:
        case ActionType::take:
        case ActionType::give:
          report("bad_action", r, a.start, place_ok(a.place) ? a.place : PlaceId{},
                 "coarse action " + what(a) + " is in the fine plan; fine plans hold leaf-level actions only.");
          break;
        case ActionType::goto_place: {
          if (!place_ok(a.from) || !place_ok(a.place)) {
            report("bad_action", r, a.start, PlaceId{}, what(a) + " names a place that is not in this world.");
            break;
          }
          check_move(r, a, pos);
          stays_.push_back({pos.v, r.v, stay_from, a.end(), entered});
          pos = a.place;
          stay_from = a.start;
          entered = true;
          break;
        }
        case ActionType::pick_up:
        case ActionType::drop_off:
        case ActionType::charge:
          if (!place_ok(a.place) || !object_ok(a.object)) {
            report("bad_action", r, a.start, PlaceId{}, what(a) + " names a place or object not in this world.");
            break;
          }
          if (a.place != pos) report_not_there(r, a, pos);
          uses_.push_back(idx);
          break;
        case ActionType::surveil:
        case ActionType::meet:
        case ActionType::guide:
        case ActionType::visit:
          if (!place_ok(a.place)) {
            report("bad_action", r, a.start, PlaceId{}, what(a) + " names a place that is not in this world.");
            break;
          }
          if (a.place != pos) report_not_there(r, a, pos);
          break;
        case ActionType::complete: break;  // a marker: only its place in the robot's time order matters
      }
    }
    stays_.push_back({pos.v, r.v, stay_from, kForever, entered});
    final_place_[r.v] = pos;
  }

  void report_not_there(RobotId r, const Action& a, PlaceId pos) {
    const PlaceId where = a.type == ActionType::goto_place ? a.from : a.place;
    report("not_there", r, a.start, where,
           "robot " + rname(r) + " starts " + what(a) + " in " + pname(where) + " but is in " + pname(pos) + ".");
  }

  void check_move(RobotId r, const Action& a, PlaceId pos) {
    if (a.from != pos) {
      report_not_there(r, a, pos);
      return;
    }
    const auto d = w_.distance(a.from, a.place);  // leaves out blocked connections and places
    if (!d) {
      if (connected_at_all(a.from, a.place))
        report("blocked", r, a.start, a.place,
               "robot " + rname(r) + " moves from " + pname(a.from) + " to " + pname(a.place) + " at " +
                   seconds(a.start) + " through a blocked connection or place.");
      else
        report("connectivity", r, a.start, a.place,
               "robot " + rname(r) + " moves from " + pname(a.from) + " to " + pname(a.place) +
                   ", which are not connected.");
      return;
    }
    if (!w_.can_go_through(r, a.place)) {
      report("can_go_through", r, a.start, a.place,
             "robot " + rname(r) + " may not go through " + pname(a.place) + " but enters it at " + seconds(a.start) +
                 ".");
      return;
    }
    const Millis need = travel_ms(*d, w_.robot(r).speed);
    if (a.duration < need)
      report("too_fast", r, a.start, a.place,
             "robot " + rname(r) + " moves from " + pname(a.from) + " to " + pname(a.place) + " in " +
                 seconds(a.duration) + " but needs " + seconds(need) + " at its speed.");
  }

  // ---- sweep 2: no two robots in one place at once
  void sweep_places() {
    std::vector<std::uint32_t> order(stays_.size());
    for (std::uint32_t i = 0; i < order.size(); ++i) order[i] = i;
    // by place, then start; at equal starts the robot already there comes first, so the one entering is blamed
    std::sort(order.begin(), order.end(), [&](std::uint32_t x, std::uint32_t y) {
      const Stay &a = stays_[x], &b = stays_[y];
      return std::tie(a.place, a.from, a.entered, a.robot) < std::tie(b.place, b.from, b.entered, b.robot);
    });
    // the two latest-ending stays of distinct robots seen so far on this place
    struct Holder {
      Millis to;
      std::uint32_t robot;
      Millis from;
    };
    std::uint32_t place = RobotId::kNone;
    Holder first{}, second{};
    bool have_first = false, have_second = false;
    for (auto i : order) {
      const Stay& s = stays_[i];
      if (s.from >= s.to) continue;  // empty stay
      if (s.place != place) {
        place = s.place;
        have_first = have_second = false;
      }
      const Holder* other = nullptr;
      if (have_first && first.robot != s.robot && first.to > s.from)
        other = &first;
      else if (have_second && second.robot != s.robot && second.to > s.from)
        other = &second;
      if (other) {
        const std::string& p = w_.place(PlaceId{s.place}).name;
        report("occupancy", RobotId{s.robot}, s.from, PlaceId{s.place},
               "robot " + rname(RobotId{s.robot}) + (s.entered ? " enters " : " is in ") + p + " at " +
                   seconds(s.from) + " while robot " + rname(RobotId{other->robot}) + " occupies it (from " +
                   seconds(other->from) + " to " + seconds(other->to) + ").");
      }
      // keep the latest end (first) and the latest end of any other robot (second)
      const Holder h{s.to, s.robot, s.from};
      if (!have_first) {
        first = h;
        have_first = true;
      } else if (h.robot == first.robot) {
        if (h.to > first.to) first = h;
      } else if (h.to > first.to) {
        second = first;
        have_second = true;
        first = h;
      } else if (!have_second || h.to > second.to) {
        second = h;
        have_second = true;
      }
    }
  }

  // ---- sweep 3: objects and chargers, one robot at a time
  void sweep_objects() {
    std::vector<std::vector<std::uint32_t>> by_object(w_.object_count());
    for (auto idx : uses_) by_object[all_[idx]->object.v].push_back(idx);
    final_object_place_.assign(w_.object_count(), std::nullopt);
    final_object_holder_.assign(w_.object_count(), std::nullopt);
    for (std::uint32_t o = 0; o < w_.object_count(); ++o) {
      auto& list = by_object[o];
      std::sort(list.begin(), list.end(), [&](std::uint32_t x, std::uint32_t y) {
        return std::tie(all_[x]->start, x) < std::tie(all_[y]->start, y);
      });
      walk_object(ObjectId{o}, list);
    }
  }

  void walk_object(ObjectId o, const std::vector<std::uint32_t>& list) {
    std::optional<PlaceId> at = w_.object_place(o);
    std::optional<RobotId> holder = w_.object_holder(o);
    bool moved = false;  // once dropped somewhere, it is used from there, not from its `used_from` places
    // a drop-off in progress: the robot holds the object until it ends (plain fields: GCC warns on optional here)
    bool pending = false;
    Millis pending_end = 0;
    PlaceId pending_place;
    Millis charge_end = 0;
    RobotId charger_user;
    const auto& from = w_.use_places(o);
    auto usable_from = [&](PlaceId p) {
      if (moved) return at && *at == p;
      return std::find(from.begin(), from.end(), p) != from.end();
    };
    for (auto idx : list) {
      const Action& a = *all_[idx];
      const RobotId r = a.robot;
      const Millis t = a.start;
      if (pending && t >= pending_end) {
        at = pending_place;
        holder.reset();
        moved = true;
        pending = false;
      }
      const bool charging_other = charge_end > t && charger_user != r;
      switch (a.type) {
        case ActionType::pick_up:
          if (!w_.can_use(r, o)) {
            report("can_use", r, t, a.place, "robot " + rname(r) + " may not use " + oname(o) + " but picks it up.");
          } else if (holder && *holder != r) {
            report("object_in_use", r, t, a.place,
                   "robot " + rname(r) + " picks up " + oname(o) + " at " + seconds(t) + " while robot " +
                       rname(*holder) + " holds it.");
          } else if (charging_other) {
            report("object_in_use", r, t, a.place,
                   "robot " + rname(r) + " picks up " + oname(o) + " while robot " + rname(charger_user) +
                       " uses it until " + seconds(charge_end) + ".");
          } else if (holder) {
            report("object_not_there", r, t, a.place,
                   "robot " + rname(r) + " picks up " + oname(o) + ", which it already holds.");
          } else if (!usable_from(a.place)) {
            report("object_not_there", r, t, a.place,
                   "robot " + rname(r) + " picks up " + oname(o) + " in " + pname(a.place) + " at " + seconds(t) +
                       " but it is " + (at ? "in " + pname(*at) + " and used from elsewhere" : "not there") + ".");
          }
          holder = r;
          at.reset();
          break;
        case ActionType::drop_off:
          if (!holder || *holder != r || pending) {
            report("not_holding", r, t, a.place,
                   "robot " + rname(r) + " drops off " + oname(o) + " at " + seconds(t) + " but does not hold it.");
            break;
          }
          pending = true;
          pending_end = a.end();
          pending_place = a.place;
          break;
        case ActionType::charge:
          if (!w_.can_use(r, o)) {
            report("can_use", r, t, a.place, "robot " + rname(r) + " may not use " + oname(o) + " but charges at it.");
          } else if (!usable_from(a.place)) {
            report("object_not_there", r, t, a.place,
                   oname(o) + " cannot be used from " + pname(a.place) + ", where robot " + rname(r) + " charges.");
          } else if (holder && *holder != r) {
            report("object_in_use", r, t, a.place,
                   "robot " + rname(r) + " charges at " + oname(o) + " while robot " + rname(*holder) + " holds it.");
          } else if (charging_other) {
            report("object_in_use", r, t, a.place,
                   "robot " + rname(r) + " charges at " + oname(o) + " at " + seconds(t) + " while robot " +
                       rname(charger_user) + " uses it until " + seconds(charge_end) + ".");
          }
          if (a.end() > charge_end) {
            charge_end = a.end();
            charger_user = r;
          }
          break;
        default: break;
      }
    }
    if (pending) {
      at = pending_place;
      holder.reset();
    }
    final_object_place_[o.v] = at;
    final_object_holder_[o.v] = holder;
  }

  // ---- goals, against the final state
  [[nodiscard]] bool at_target(PlaceId actual, PlaceId target) const {
    return actual.valid() && (actual == target || w_.stem_of(actual) == target);
  }

  void check_goals() {
    std::unordered_set<std::string> failed;
    for (const auto& f : plan_.failures) failed.insert(f.mission);
    by_mission_.assign(missions_.size(), {});
    for (std::uint32_t i = 0; i < plan_.actions.size(); ++i) {
      const auto m = plan_.actions[i].mission;
      if (m >= 0 && static_cast<std::size_t>(m) < missions_.size())
        by_mission_[m].push_back(i);
      else if (!is_move(plan_.actions[i].type) && plan_.actions[i].type != ActionType::complete)
        untagged_.push_back(i);
    }
    auto by_start = [&](std::uint32_t x, std::uint32_t y) {
      return std::tie(plan_.actions[x].start, x) < std::tie(plan_.actions[y].start, y);
    };
    for (auto& b : by_mission_) std::sort(b.begin(), b.end(), by_start);
    std::sort(untagged_.begin(), untagged_.end(), by_start);
    for (std::size_t i = 0; i < missions_.size(); ++i)
      if (!failed.count(missions_[i].id)) check_goal(i);
  }

  void unreached(std::size_t i, RobotId r, PlaceId p, const std::string& why) {
    const auto& m = missions_[i];
    report("goal_not_reached", r, makespan_, p,
           std::string(to_string(m.type)) + " mission '" + m.id + "' is not reached: " + why + ".");
  }

  /// The robot responsible for mission i: named, else the one acting for it, else the assigned one.
  RobotId responsible(std::size_t i) const {
    const auto& m = missions_[i];
    if (!m.robot.empty()) {
      auto r = w_.find_robot(m.robot);
      return r ? *r : RobotId{};
    }
    for (auto idx : by_mission_[i]) {
      const auto r = plan_.actions[idx].robot;
      if (r.valid() && r.v < w_.robot_count()) return r;
    }
    if (i < plan_.assignment.size() && plan_.assignment[i] >= 0 &&
        static_cast<std::size_t>(plan_.assignment[i]) < w_.robot_count())
      return RobotId{static_cast<std::uint32_t>(plan_.assignment[i])};
    return RobotId{};
  }

  /// Actions that can count for mission i: those tagged with it, else (if none has the type) untagged ones.
  const std::vector<std::uint32_t>& candidates(std::size_t i, ActionType type) const {
    const auto& b = by_mission_[i];
    bool any = std::any_of(b.begin(), b.end(), [&](std::uint32_t x) { return plan_.actions[x].type == type; });
    return any ? b : untagged_;
  }

  std::optional<PlaceId> place_named(std::size_t i, const std::string& field, const std::string& name) {
    auto p = w_.find_place(name);
    if (!p) unreached(i, responsible(i), PlaceId{}, "'" + field + "' names unknown place '" + name + "'");
    return p;
  }

  void check_goal(std::size_t i) {
    const auto& m = missions_[i];
    const RobotId named = m.robot.empty() ? RobotId{} : w_.find_robot(m.robot).value_or(RobotId{});
    if (!m.robot.empty() && !named.valid()) {
      unreached(i, RobotId{}, PlaceId{}, "it names unknown robot '" + m.robot + "'");
      return;
    }
    auto by_named = [&](const Action& a) { return !named.valid() || a.robot == named; };
    auto valid_robot = [&](RobotId r) { return r.valid() && r.v < w_.robot_count(); };
    switch (m.type) {
      case MissionType::delivery: {
        auto o = w_.find_object(m.object);
        auto target = place_named(i, "target", m.target);
        if (!target) return;
        if (!o) return unreached(i, responsible(i), *target, "it names unknown object '" + m.object + "'");
        const auto& fp = final_object_place_[o->v];
        if (final_object_holder_[o->v])
          return unreached(i, *final_object_holder_[o->v], *target,
                           oname(*o) + " is still held by robot " + rname(*final_object_holder_[o->v]) + " at the end");
        if (!fp || !at_target(*fp, *target))
          return unreached(
              i, responsible(i), *target,
              oname(*o) + " ends in " + (fp ? pname(*fp) : std::string("no place")) + ", not in " + pname(*target));
        return;
      }
      case MissionType::go_to: {
        auto target = place_named(i, "place", m.place);
        if (!target) return;
        const RobotId r = responsible(i);
        if (!valid_robot(r)) return unreached(i, r, *target, "no robot is sent there");
        if (!at_target(final_place_[r.v], *target))
          return unreached(i, r, *target,
                           "robot " + rname(r) + " ends in " + pname(final_place_[r.v]) + ", not in " + pname(*target));
        return;
      }
      case MissionType::surveillance:
      case MissionType::charging: {
        const bool surveil = m.type == MissionType::surveillance;
        const ActionType type = surveil ? ActionType::surveil : ActionType::charge;
        std::optional<PlaceId> target;
        if (surveil && !(target = place_named(i, "place", m.place))) return;
        for (auto idx : candidates(i, type)) {
          const Action& a = plan_.actions[idx];
          if (a.type == type && by_named(a) && a.duration >= m.duration_ms && place_ok(a.place) &&
              (!target || at_target(a.place, *target)))
            return;
        }
        return unreached(i, responsible(i), target.value_or(PlaceId{}),
                         std::string("no ") + (surveil ? "surveil" : "charge") + " action" +
                             (target ? " at " + pname(*target) : std::string()) + " lasts " + seconds(m.duration_ms) +
                             (named.valid() ? " by robot " + rname(named) : std::string()));
      }
      case MissionType::patrol: {
        std::vector<PlaceId> want;
        for (const auto& name : m.places) {
          auto p = place_named(i, "places", name);
          if (!p) return;
          want.push_back(*p);
        }
        const RobotId r = responsible(i);
        if (!valid_robot(r)) return unreached(i, r, want.empty() ? PlaceId{} : want.front(), "no robot patrols");
        std::size_t k = 0;
        const std::size_t total = want.size() * static_cast<std::size_t>(std::max(m.rounds, 0));
        for (auto idx : candidates(i, ActionType::visit)) {
          if (k == total) break;
          const Action& a = plan_.actions[idx];
          if (a.type == ActionType::visit && a.robot == r && place_ok(a.place) &&
              at_target(a.place, want[k % want.size()]))
            ++k;
        }
        if (k < total)
          return unreached(i, r, want[k % want.size()],
                           "robot " + rname(r) + " visits " + std::to_string(k) + " of the " + std::to_string(total) +
                               " places in order; next missing is " + pname(want[k % want.size()]));
        return;
      }
      case MissionType::guidance: {
        auto from = place_named(i, "from", m.from);
        if (!from) return;
        auto to = place_named(i, "to", m.to);
        if (!to) return;
        // earliest end of a meet at `from`, per robot; then a guide at `to` that starts after it
        std::unordered_map<std::uint32_t, Millis> met;
        const auto& meets = candidates(i, ActionType::meet);
        const auto& guides = candidates(i, ActionType::guide);
        for (auto idx : meets) {
          const Action& a = plan_.actions[idx];
          if (a.type == ActionType::meet && by_named(a) && place_ok(a.place) && at_target(a.place, *from)) {
            auto [it, fresh] = met.emplace(a.robot.v, a.end());
            if (!fresh) it->second = std::min(it->second, a.end());
          }
        }
        for (auto idx : guides) {
          const Action& a = plan_.actions[idx];
          if (a.type != ActionType::guide || !place_ok(a.place) || !at_target(a.place, *to)) continue;
          auto it = met.find(a.robot.v);
          if (it != met.end() && it->second <= a.start) return;
        }
        return unreached(i, responsible(i), met.empty() ? *from : *to,
                         met.empty() ? "no robot meets the person at " + pname(*from)
                                     : "the robot that met the person does not guide them to " + pname(*to));
      }
    }
  }

  const World& w_;
  const std::vector<MissionSpec>& missions_;
  const Plan& plan_;
  std::vector<const Action*> all_;  // fixed, then plan.actions
  Millis makespan_ = 0;
  std::vector<Stay> stays_;
  std::vector<std::uint32_t> uses_;  // indices into all_ of pick_up / drop_off / charge
  std::vector<PlaceId> final_place_;
  std::vector<std::optional<PlaceId>> final_object_place_;
  std::vector<std::optional<RobotId>> final_object_holder_;
  std::vector<std::vector<std::uint32_t>> by_mission_;  // indices into plan.actions
  std::vector<std::uint32_t> untagged_;
  std::unordered_set<std::uint64_t> raw_connections_;
  std::optional<Candidate> best_;
  std::size_t seq_ = 0;
};

}  // namespace

ValidationResult validate(const World& world, const std::vector<MissionSpec>& missions, const Plan& plan,
                          const std::vector<Action>& fixed) {
  return Checker(world, missions, plan, fixed).run();
}

}  // namespace fleetd::core
