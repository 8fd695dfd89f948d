// PDDL text (docs/pddl.md): the paper's plan lines (Section 4, Listings 8–9) both ways, and PDDL2.1
// domain/problem files after the paper's Listings 1–7, rewritten for the subset POPF and OPTIC parse:
// no `forall`/`imply`, no negative preconditions. Occupancy of a leaf is a `(free ?p)` fact (deleted at the
// start of a move into it, added at the end of the move out of it); use of an object is `(not_used ?o)`.
// Stems can hold several robots, so the coarse domain counts them with an `(occupants ?p)` fluent instead.
#include <fleetd/core/pddl.hpp>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <unordered_map>

namespace fleetd::core {
namespace {

// ------------------------------------------------------------------ times

/// Milliseconds as seconds with exactly three decimals: 3340 -> "3.340".
std::string secs(Millis t) {
  std::string sign = t < 0 ? "-" : "";
  const Millis a = t < 0 ? -t : t;
  std::string frac = std::to_string(a % 1000);
  return sign + std::to_string(a / 1000) + "." + std::string(3 - frac.size(), '0') + frac;
}

/// "12.5" / "12.500" / "12" -> 12500 exactly; nullopt for anything else (signs, exponents, >3 decimals).
std::optional<Millis> parse_secs(std::string_view s) {
  if (s.empty()) return std::nullopt;
  const auto dot = s.find('.');
  const auto whole = s.substr(0, dot);
  const auto frac = dot == std::string_view::npos ? std::string_view{} : s.substr(dot + 1);
  if (whole.empty() || whole.size() > 12 || (dot != std::string_view::npos && (frac.empty() || frac.size() > 3)))
    return std::nullopt;
  auto digits = [](std::string_view d) {
    return std::all_of(d.begin(), d.end(), [](char c) { return c >= '0' && c <= '9'; });
  };
  if (!digits(whole) || !digits(frac)) return std::nullopt;
  Millis w = 0;
  std::from_chars(whole.data(), whole.data() + whole.size(), w);
  Millis f = 0;
  if (!frac.empty()) {
    std::from_chars(frac.data(), frac.data() + frac.size(), f);
    for (auto n = frac.size(); n < 3; ++n) f *= 10;
  }
  return w * 1000 + f;
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// ------------------------------------------------------------------ plan lines

const std::string& need_place(const World& w, PlaceId p, const Action& a) {
  if (!p.valid() || p.v >= w.place_count())
    throw std::invalid_argument(std::string(to_string(a.type)) + " at " + secs(a.start) + " has no valid place");
  return w.place(p).name;
}
const std::string& need_robot(const World& w, const Action& a) {
  if (!a.robot.valid() || a.robot.v >= w.robot_count())
    throw std::invalid_argument(std::string(to_string(a.type)) + " at " + secs(a.start) + " has no valid robot");
  return w.robot(a.robot).name;
}
const std::string& need_object(const World& w, const Action& a) {
  if (!a.object.valid() || a.object.v >= w.object_count())
    throw std::invalid_argument(std::string(to_string(a.type)) + " at " + secs(a.start) + " has no valid object");
  return w.object(a.object).name;
}

std::string body(const World& w, const Action& a) {
  const std::string name(to_string(a.type));
  switch (a.type) {
    case ActionType::goto_place:
    case ActionType::move:
    case ActionType::move_same:
      return name + " " + need_robot(w, a) + " " + need_place(w, a.from, a) + " " + need_place(w, a.place, a);
    case ActionType::pick_up:
    case ActionType::drop_off:
    case ActionType::charge:
      return name + " " + need_robot(w, a) + " " + need_place(w, a.place, a) + " " + need_object(w, a);
    case ActionType::take:
    case ActionType::give:
      return name + " " + need_robot(w, a) + " " + need_object(w, a) + " " + need_place(w, a.place, a);
    case ActionType::surveil:
    case ActionType::meet:
    case ActionType::guide:
    case ActionType::visit: return name + " " + need_robot(w, a) + " " + need_place(w, a.place, a);
    case ActionType::complete:
      // a marker that carries an object is the paper's delivery_complete (place, object); any other is ours
      if (a.object.valid()) return "delivery_complete " + need_place(w, a.place, a) + " " + need_object(w, a);
      return "mission_complete " + need_robot(w, a) + " " + need_place(w, a.place, a);
  }
  return name;
}

/// Name lookups for the parser: exact first, then case-insensitive (POPF and OPTIC print lower case).
class Names {
 public:
  explicit Names(const World& w) : w_(w) {
    for (std::uint32_t i = 0; i < w.place_count(); ++i) places_.emplace(lower(w.place(PlaceId{i}).name), i);
    for (std::uint32_t i = 0; i < w.robot_count(); ++i) robots_.emplace(lower(w.robot(RobotId{i}).name), i);
    for (std::uint32_t i = 0; i < w.object_count(); ++i) objects_.emplace(lower(w.object(ObjectId{i}).name), i);
  }
  std::optional<PlaceId> place(std::string_view n) const {
    if (auto p = w_.find_place(n)) return p;
    auto it = places_.find(lower(n));
    return it == places_.end() ? std::nullopt : std::optional<PlaceId>(PlaceId{it->second});
  }
  std::optional<RobotId> robot(std::string_view n) const {
    if (auto r = w_.find_robot(n)) return r;
    auto it = robots_.find(lower(n));
    return it == robots_.end() ? std::nullopt : std::optional<RobotId>(RobotId{it->second});
  }
  std::optional<ObjectId> object(std::string_view n) const {
    if (auto o = w_.find_object(n)) return o;
    auto it = objects_.find(lower(n));
    return it == objects_.end() ? std::nullopt : std::optional<ObjectId>(ObjectId{it->second});
  }

 private:
  const World& w_;
  std::unordered_map<std::string, std::uint32_t> places_, robots_, objects_;
};

enum class Arg { robot, place, object };
struct Shape {
  ActionType type;
  std::vector<Arg> args;
};

/// Action names the parser knows, with their argument shapes. PDDL-only helpers map onto fleetd actions.
std::optional<Shape> shape_of(const std::string& name) {
  using A = Arg;
  if (name == "goto_place" || name.rfind("goto_place_with_", 0) == 0)
    return Shape{ActionType::goto_place, {A::robot, A::place, A::place}};
  if (name == "move") return Shape{ActionType::move, {A::robot, A::place, A::place}};
  if (name == "move_same") return Shape{ActionType::move_same, {A::robot, A::place, A::place}};
  if (name == "pick_up" || name == "pick_up_beside") return Shape{ActionType::pick_up, {A::robot, A::place, A::object}};
  if (name == "drop_off") return Shape{ActionType::drop_off, {A::robot, A::place, A::object}};
  if (name == "charge") return Shape{ActionType::charge, {A::robot, A::place, A::object}};
  if (name == "take") return Shape{ActionType::take, {A::robot, A::object, A::place}};
  if (name == "give") return Shape{ActionType::give, {A::robot, A::object, A::place}};
  if (name == "surveil") return Shape{ActionType::surveil, {A::robot, A::place}};
  if (name == "meet") return Shape{ActionType::meet, {A::robot, A::place}};
  if (name == "guide") return Shape{ActionType::guide, {A::robot, A::place}};
  if (name == "visit") return Shape{ActionType::visit, {A::robot, A::place}};
  if (name == "mission_complete") return Shape{ActionType::complete, {A::robot, A::place}};
  if (name == "delivery_complete") return Shape{ActionType::complete, {A::place, A::object}};
  return std::nullopt;
}

/// Bookkeeping actions of the generated domains (they lift a leaf fact to its stem); a plan line naming one
/// is skipped, since it does nothing a robot does.
bool is_credit_action(const std::string& name) {
  static const std::set<std::string> k = {"delivered_in", "surveilled_in", "visited_in",
                                          "met_in",       "guided_in",     "located_in"};
  return k.count(name) != 0;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

std::vector<std::string> split_ws(std::string_view s) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    std::size_t j = i;
    while (j < s.size() && !std::isspace(static_cast<unsigned char>(s[j]))) ++j;
    if (j > i) out.emplace_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

// ---- mission recovery for parsed actions
bool names_place(const World& w, const std::string& target, PlaceId p) {
  if (target == w.place(p).name) return true;
  return w.stem_of(p) != p && target == w.place(w.stem_of(p)).name;
}

/// The first mission that `fits`, preferring one that names this robot over one that names none.
std::int32_t pick_mission(const World& w, const std::vector<MissionSpec>& ms, RobotId r,
                          const std::function<bool(const MissionSpec&)>& fits) {
  std::int32_t unnamed = -1;
  const std::string robot = r.valid() ? w.robot(r).name : std::string();
  for (std::size_t i = 0; i < ms.size(); ++i) {
    if (!fits(ms[i])) continue;
    if (!ms[i].robot.empty() && ms[i].robot == robot) return static_cast<std::int32_t>(i);
    if (ms[i].robot.empty() && unnamed < 0) unnamed = static_cast<std::int32_t>(i);
  }
  return unnamed;
}

std::int32_t recover_mission(const World& w, const std::vector<MissionSpec>& ms, const Action& a,
                             std::int32_t robot_last) {
  const auto by_object = [&](const MissionSpec& m) {
    return m.type == MissionType::delivery && a.object.valid() && m.object == w.object(a.object).name;
  };
  switch (a.type) {
    case ActionType::goto_place:
    case ActionType::move:
    case ActionType::move_same: return -1;
    case ActionType::pick_up:
    case ActionType::drop_off:
    case ActionType::take:
    case ActionType::give:
      for (std::size_t i = 0; i < ms.size(); ++i)
        if (by_object(ms[i])) return static_cast<std::int32_t>(i);
      return -1;
    case ActionType::charge:
      return pick_mission(w, ms, a.robot, [](const MissionSpec& m) { return m.type == MissionType::charging; });
    case ActionType::surveil:
      return pick_mission(w, ms, a.robot, [&](const MissionSpec& m) {
        return m.type == MissionType::surveillance && names_place(w, m.place, a.place);
      });
    case ActionType::meet:
      return pick_mission(w, ms, a.robot, [&](const MissionSpec& m) {
        return m.type == MissionType::guidance && names_place(w, m.from, a.place);
      });
    case ActionType::guide:
      return pick_mission(w, ms, a.robot, [&](const MissionSpec& m) {
        return m.type == MissionType::guidance && names_place(w, m.to, a.place);
      });
    case ActionType::visit:
      return pick_mission(w, ms, a.robot, [&](const MissionSpec& m) {
        if (m.type == MissionType::go_to) return names_place(w, m.place, a.place);
        if (m.type != MissionType::patrol) return false;
        return std::any_of(m.places.begin(), m.places.end(),
                           [&](const std::string& p) { return names_place(w, p, a.place); });
      });
    case ActionType::complete:
      if (a.object.valid()) {
        for (std::size_t i = 0; i < ms.size(); ++i)
          if (by_object(ms[i])) return static_cast<std::int32_t>(i);
        return -1;
      }
      if (robot_last >= 0) return robot_last;
      return pick_mission(w, ms, a.robot, [&](const MissionSpec& m) {
        return m.type == MissionType::go_to && names_place(w, m.place, a.place);
      });
  }
  return -1;
}

// ------------------------------------------------------------------ PDDL writing

/// PDDL names: letters, digits, '-' and '_', starting with a letter (World names normally already are).
std::string ident(std::string_view s) {
  std::string out;
  for (char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_') ? c : '_';
  if (out.empty() || !std::isalpha(static_cast<unsigned char>(out.front()))) out.insert(0, "x");
  return out;
}

/// Seconds for PDDL numbers; zero durations confuse temporal planners, so action times are at least 1 ms.
std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3f", v);
  return buf;
}
std::string dur(Millis ms) { return secs(std::max<Millis>(ms, 1)); }

/// Object classes that places require (elevator, door, ...), each giving a goto_place_with_<class> action.
/// World names, not PDDL identifiers: callers write them through ident().
std::vector<std::string> required_classes(const World& w, const std::vector<PlaceId>& places) {
  std::set<std::string> s;
  for (auto p : places)
    if (!w.place(p).requires_class.empty()) s.insert(w.place(p).requires_class);
  return {s.begin(), s.end()};
}

/// canGoThrough by place name and type only (what World::can_go_through adds the class requirement to).
bool allowed_by_name(const World& w, RobotId r, PlaceId p) {
  const auto& list = w.robot(r).can_go_through;
  if (list.empty()) return true;
  const auto& ps = w.place(p);
  const auto& st = w.place(w.stem_of(p));
  return std::any_of(list.begin(), list.end(), [&](const std::string& g) {
    return g == ps.name || g == ps.type || g == st.name || g == st.type;
  });
}

bool portable(const World& w, ObjectId o) {
  const auto& cls = w.object(o).cls;
  if (cls == "charger") return false;
  for (std::uint32_t p = 0; p < w.place_count(); ++p)
    if (w.place(PlaceId{p}).requires_class == cls) return false;  // elevators and doors stay where they are
  return true;
}

std::string fine_domain(const std::vector<std::string>& world_classes, bool timed_literals = false) {
  std::vector<std::string> classes;
  for (const auto& c : world_classes) classes.push_back(ident(c));
  std::string d = R"((define (domain fleetd-fine)
  ;; fleetd's fine level (paper Listings 6-7): leaf places, one robot per place, one robot per object.
  ;; (idle ?r) is each robot's one resource: every robot action needs and takes it at start and gives it
  ;; back at end, so no robot runs two actions at once (fleetd's rule, which PDDL2.1 does not imply).
  (:requirements :strips :typing :durative-actions :fluents)" +
                  std::string(timed_literals ? " :timed-initial-literals" : "") + R"()
  (:types robot place item - object
          area - place)
  (:predicates
    (located_at ?r - robot ?p - place)
    (connected ?from ?to - place)
    (can_go_through ?r - robot ?p - place)
    (can_use ?r - robot ?o - item)
    (portable ?o - item)
    (inside_of ?o - item ?p - place)
    (at_home ?o - item)
    (used_from ?o - item ?p - place)
    (is_used_by ?o - item ?r - robot)
    (not_used ?o - item)
    (free ?p - place)
    (idle ?r - robot)
    (part_of ?p - place ?s - area)
    (delivered ?o - item ?p - place)
    (surveilled ?p - place)
    (visited ?p - place)
    (met ?p - place)
    (escorting ?r - robot)
    (guided ?p - place)
    (charged ?r - robot)
    (in_area ?r - robot ?s - area)
)";
  for (const auto& c : classes) d += "    (requires_" + c + " ?p - place)\n    (can_use_" + c + " ?r - robot)\n";
  if (!classes.empty()) d += "    (can_enter ?r - robot ?p - place)\n";
  d += R"(  )
  (:functions
    (distance ?from ?to - place)
    (speed ?r - robot)
    (pickup-time ?r - robot)
    (dropoff-time ?r - robot)
    (charge-time ?r - robot)
    (meet-time ?r - robot)
    (surveil-time ?p - place))

  ;; Listing 6 with occupancy as (free ?p): taken at the start of the move in, given back at the end of the move out
  (:durative-action goto_place
    :parameters (?r - robot ?from ?to - place)
    :duration (= ?duration (/ (distance ?from ?to) (speed ?r)))
    :condition (and
      (at start (idle ?r))
      (at start (located_at ?r ?from))
      (at start (free ?to))
      (over all (connected ?from ?to))
      (over all (can_go_through ?r ?to)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (located_at ?r ?from)))
      (at start (not (free ?to)))
      (at end (located_at ?r ?to))
      (at end (free ?from))))
)";
  for (const auto& c : classes) {
    d += R"(
  ;; the paper's derived GoToPlace-With<Class>: entering a place that needs a )" +
         c + R"( needs can_use on that class
  (:durative-action goto_place_with_)" +
         c + R"(
    :parameters (?r - robot ?from ?to - place)
    :duration (= ?duration (/ (distance ?from ?to) (speed ?r)))
    :condition (and
      (at start (idle ?r))
      (at start (located_at ?r ?from))
      (at start (free ?to))
      (over all (connected ?from ?to))
      (over all (requires_)" +
         c + R"( ?to))
      (over all (can_use_)" +
         c + R"( ?r))
      (over all (can_enter ?r ?to)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (located_at ?r ?from)))
      (at start (not (free ?to)))
      (at end (located_at ?r ?to))
      (at end (free ?from))))
)";
  }
  d += R"(
  ;; Listing 7: is_used_by instead of forall over robots is (not_used ?o)
  (:durative-action pick_up
    :parameters (?r - robot ?p - place ?o - item)
    :duration (= ?duration (pickup-time ?r))
    :condition (and
      (at start (idle ?r))
      (over all (located_at ?r ?p))
      (at start (inside_of ?o ?p))
      (at start (not_used ?o))
      (over all (portable ?o))
      (over all (can_use ?r ?o)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (inside_of ?o ?p)))
      (at start (not (not_used ?o)))
      (at start (is_used_by ?o ?r))))

  ;; an object still at its home place, reached from one of its used_from places
  (:durative-action pick_up_beside
    :parameters (?r - robot ?p - place ?o - item)
    :duration (= ?duration (pickup-time ?r))
    :condition (and
      (at start (idle ?r))
      (over all (located_at ?r ?p))
      (at start (at_home ?o))
      (at start (used_from ?o ?p))
      (at start (not_used ?o))
      (over all (portable ?o))
      (over all (can_use ?r ?o)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (at_home ?o)))
      (at start (not (not_used ?o)))
      (at start (is_used_by ?o ?r))))

  (:durative-action drop_off
    :parameters (?r - robot ?p - place ?o - item)
    :duration (= ?duration (dropoff-time ?r))
    :condition (and
      (at start (idle ?r))
      (over all (located_at ?r ?p))
      (at start (is_used_by ?o ?r)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at end (not (is_used_by ?o ?r)))
      (at end (inside_of ?o ?p))
      (at end (not_used ?o))))

  ;; a charger is used by one robot at a time for the whole charge
  (:durative-action charge
    :parameters (?r - robot ?p - place ?o - item)
    :duration (= ?duration (charge-time ?r))
    :condition (and
      (at start (idle ?r))
      (over all (located_at ?r ?p))
      (at start (used_from ?o ?p))
      (at start (not_used ?o))
      (over all (can_use ?r ?o)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (not_used ?o)))
      (at end (not_used ?o))
      (at end (charged ?r))))

  (:durative-action surveil
    :parameters (?r - robot ?p - place)
    :duration (= ?duration (surveil-time ?p))
    :condition (and (at start (idle ?r)) (over all (located_at ?r ?p)))
    :effect (and (at start (not (idle ?r))) (at end (idle ?r)) (at end (surveilled ?p))))

  (:durative-action meet
    :parameters (?r - robot ?p - place)
    :duration (= ?duration (meet-time ?r))
    :condition (and (at start (idle ?r)) (over all (located_at ?r ?p)))
    :effect (and (at start (not (idle ?r))) (at end (idle ?r)) (at end (met ?p)) (at end (escorting ?r))))

  (:durative-action guide
    :parameters (?r - robot ?p - place)
    :duration (= ?duration 1)
    :condition (and (at start (idle ?r)) (at start (escorting ?r)) (over all (located_at ?r ?p)))
    :effect (and (at start (not (idle ?r))) (at end (idle ?r)) (at end (not (escorting ?r))) (at end (guided ?p))))

  (:durative-action visit
    :parameters (?r - robot ?p - place)
    :duration (= ?duration 0.001)
    :condition (and (at start (idle ?r)) (over all (located_at ?r ?p)))
    :effect (and (at start (not (idle ?r))) (at end (idle ?r)) (at end (visited ?p))))

  ;; Listing 1's goal (delivery_complete ?o ?p) is the predicate (delivered ?o ?p): POPF wants one name for
  ;; one thing. The action is the paper's plan line (delivery_complete <place> <object>) [0.001]; no robot
  ;; does it, so it is not any robot's busy time.
  (:durative-action delivery_complete
    :parameters (?p - place ?o - item)
    :duration (= ?duration 0.001)
    :condition (at start (inside_of ?o ?p))
    :effect (at end (delivered ?o ?p)))

  ;; goals on a stem place (an area): lift the leaf fact to the area it is part of
  (:durative-action delivered_in
    :parameters (?o - item ?p - place ?s - area)
    :duration (= ?duration 0.001)
    :condition (and (at start (delivered ?o ?p)) (over all (part_of ?p ?s)))
    :effect (at end (delivered ?o ?s)))
  (:durative-action surveilled_in
    :parameters (?p - place ?s - area)
    :duration (= ?duration 0.001)
    :condition (and (at start (surveilled ?p)) (over all (part_of ?p ?s)))
    :effect (at end (surveilled ?s)))
  (:durative-action visited_in
    :parameters (?p - place ?s - area)
    :duration (= ?duration 0.001)
    :condition (and (at start (visited ?p)) (over all (part_of ?p ?s)))
    :effect (at end (visited ?s)))
  (:durative-action met_in
    :parameters (?p - place ?s - area)
    :duration (= ?duration 0.001)
    :condition (and (at start (met ?p)) (over all (part_of ?p ?s)))
    :effect (at end (met ?s)))
  (:durative-action guided_in
    :parameters (?p - place ?s - area)
    :duration (= ?duration 0.001)
    :condition (and (at start (guided ?p)) (over all (part_of ?p ?s)))
    :effect (at end (guided ?s)))
  (:durative-action located_in
    :parameters (?r - robot ?p - place ?s - area)
    :duration (= ?duration 0.001)
    :condition (and (over all (located_at ?r ?p)) (over all (part_of ?p ?s)))
    :effect (at end (in_area ?r ?s)))
)
)";
  return d;
}

std::string coarse_domain() {
  return R"((define (domain fleetd-coarse)
  ;; fleetd's coarse level (paper Listings 2-5): stem places, which several robots may share.
  ;; (idle ?r): one action at a time per robot, as at the fine level.
  (:requirements :strips :typing :durative-actions :fluents)
  (:types robot place item - object)
  (:predicates
    (located_at ?r - robot ?p - place)
    (connected ?from ?to - place)
    (can_go_through ?r - robot ?p - place)
    (can_use ?r - robot ?o - item)
    (portable ?o - item)
    (inside_of ?o - item ?p - place)
    (used_from ?o - item ?p - place)
    (is_used_by ?o - item ?r - robot)
    (not_used ?o - item)
    (idle ?r - robot)
    (delivered ?o - item ?p - place)
    (visited ?p - place)
    (charged ?r - robot))
  (:functions
    (distance ?from ?to - place)
    (speed ?r - robot)
    (take-time ?r - robot)
    (give-time ?r - robot)
    (charge-time ?r - robot)
    (occupants ?p - place))

  ;; Listing 2: into a stem no other robot is in (the forall over robots is an occupant count)
  (:durative-action move
    :parameters (?r - robot ?from ?to - place)
    :duration (= ?duration (/ (distance ?from ?to) (speed ?r)))
    :condition (and
      (at start (idle ?r))
      (at start (located_at ?r ?from))
      (at start (= (occupants ?to) 0))
      (over all (connected ?from ?to))
      (over all (can_go_through ?r ?to)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (located_at ?r ?from)))
      (at start (increase (occupants ?to) 1))
      (at end (located_at ?r ?to))
      (at end (decrease (occupants ?from) 1))))

  ;; Listing 3: into a stem another robot is in; this is what puts robots in one group
  (:durative-action move_same
    :parameters (?r - robot ?from ?to - place)
    :duration (= ?duration (/ (distance ?from ?to) (speed ?r)))
    :condition (and
      (at start (idle ?r))
      (at start (located_at ?r ?from))
      (at start (>= (occupants ?to) 1))
      (over all (connected ?from ?to))
      (over all (can_go_through ?r ?to)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (located_at ?r ?from)))
      (at start (increase (occupants ?to) 1))
      (at end (located_at ?r ?to))
      (at end (decrease (occupants ?from) 1))))

  ;; Listing 4
  (:durative-action take
    :parameters (?r - robot ?o - item ?p - place)
    :duration (= ?duration (take-time ?r))
    :condition (and
      (at start (idle ?r))
      (over all (located_at ?r ?p))
      (at start (inside_of ?o ?p))
      (at start (not_used ?o))
      (over all (portable ?o))
      (over all (can_use ?r ?o)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (inside_of ?o ?p)))
      (at start (not (not_used ?o)))
      (at end (is_used_by ?o ?r))))

  ;; Listing 5
  (:durative-action give
    :parameters (?r - robot ?o - item ?p - place)
    :duration (= ?duration (give-time ?r))
    :condition (and
      (at start (idle ?r))
      (over all (located_at ?r ?p))
      (at start (is_used_by ?o ?r)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at end (not (is_used_by ?o ?r)))
      (at end (inside_of ?o ?p))
      (at end (not_used ?o))))

  (:durative-action charge
    :parameters (?r - robot ?p - place ?o - item)
    :duration (= ?duration (charge-time ?r))
    :condition (and
      (at start (idle ?r))
      (over all (located_at ?r ?p))
      (at start (used_from ?o ?p))
      (at start (not_used ?o))
      (over all (can_use ?r ?o)))
    :effect (and
      (at start (not (idle ?r)))
      (at end (idle ?r))
      (at start (not (not_used ?o)))
      (at end (not_used ?o))
      (at end (charged ?r))))

  (:durative-action visit
    :parameters (?r - robot ?p - place)
    :duration (= ?duration 0.001)
    :condition (and (at start (idle ?r)) (over all (located_at ?r ?p)))
    :effect (and (at start (not (idle ?r))) (at end (idle ?r)) (at end (visited ?p))))

  ;; Listing 1 (its goal predicate is (delivered ?o ?p), named apart from the paper's marker action)
  (:durative-action delivery_complete
    :parameters (?p - place ?o - item)
    :duration (= ?duration 0.001)
    :condition (at start (inside_of ?o ?p))
    :effect (at end (delivered ?o ?p)))
)
)";
}

/// A problem file under construction: declared objects, init facts, goals.
struct ProblemText {
  std::vector<std::string> robots, places, areas, items;
  std::vector<std::string> init;
  std::vector<std::string> goals;
  std::vector<std::string> notes;                     // comments: goals left out and why
  std::vector<std::pair<Millis, std::string>> timed;  // timed initial literals: (at t fact)

  std::string render(const std::string& name, const std::string& domain) const {
    std::string s = "(define (problem " + name + ")\n  (:domain " + domain + ")\n";
    for (const auto& n : notes) s += "  ; " + n + "\n";
    s += "  (:objects\n";
    auto decl = [&](const std::vector<std::string>& v, const char* type) {
      if (v.empty()) return;
      s += "   ";
      for (const auto& x : v) s += " " + x;
      s += std::string(" - ") + type + "\n";
    };
    decl(robots, "robot");
    decl(places, "place");
    decl(areas, "area");
    decl(items, "item");
    s += "  )\n  (:init\n";
    for (const auto& f : init) s += "    " + f + "\n";
    for (const auto& [t, f] : timed) s += "    (at " + secs(t) + " " + f + ")\n";
    s += "  )\n  (:goal (and\n";
    for (const auto& g : goals) s += "    " + g + "\n";
    s += "  ))\n)\n";
    return s;
  }
};

/// Which robot a mission needs when it is robot-specific (go_to, charging): named, assigned, first capable.
RobotId mission_robot(const World& w, const MissionSpec& m, std::size_t i, const std::vector<std::int32_t>& assignment,
                      const std::vector<Task>& tasks) {
  if (!m.robot.empty()) return w.find_robot(m.robot).value_or(RobotId{});
  if (i < assignment.size() && assignment[i] >= 0 && static_cast<std::size_t>(assignment[i]) < w.robot_count())
    return RobotId{static_cast<std::uint32_t>(assignment[i])};
  for (const auto& t : tasks)
    if (t.mission == i && !t.capable.empty()) return t.capable.front();
  return RobotId{};
}

/// Fine or flat problem over `places` (leaves) with `robots`, for `mission_ids` (indices into missions).
/// `plan_actions` (a fine problem's plan; empty for flat) times the leaves that robots outside the problem
/// stand in or pass through: each is taken when such a robot's move into it starts and given back when its
/// move out ends, as timed initial literals.
ProblemText leaf_problem(const World& w, const std::vector<MissionSpec>& missions,
                         const std::vector<PlaceId>& leaf_places, const std::vector<RobotId>& robots,
                         const std::vector<std::size_t>& mission_ids, const std::vector<std::int32_t>& assignment,
                         const std::vector<Task>& tasks, const std::vector<std::string>& classes,
                         const std::vector<Action>& plan_actions) {
  ProblemText pt;
  std::vector<PlaceId> places = leaf_places;
  std::vector<char> in_set(w.place_count(), 0), robot_in(w.robot_count(), 0);
  for (auto p : places) in_set[p.v] = 1;
  for (auto r : robots) robot_in[r.v] = 1;
  for (auto r : robots)
    if (!in_set[w.robot_place(r).v]) {  // a robot must stand somewhere the problem knows
      in_set[w.robot_place(r).v] = 1;
      places.push_back(w.robot_place(r));
      pt.notes.push_back("robot " + w.robot(r).name + " starts outside the sub-map; its place is added");
    }
  const auto P = [&](PlaceId p) { return ident(w.place(p).name); };
  const auto R = [&](RobotId r) { return ident(w.robot(r).name); };
  const auto O = [&](ObjectId o) { return ident(w.object(o).name); };
  for (auto r : robots) pt.robots.push_back(R(r));
  for (auto p : places) pt.places.push_back(P(p));

  // items: those in, or used from, the problem's places, or held by its robots
  std::vector<ObjectId> items;
  for (std::uint32_t o = 0; o < w.object_count(); ++o) {
    ObjectId id{o};
    bool in = false;
    if (auto h = w.object_holder(id)) in = robot_in[h->v] != 0;
    if (auto p = w.object_place(id)) in = in || in_set[p->v];
    for (auto u : w.use_places(id)) in = in || in_set[u.v];
    if (in) items.push_back(id);
  }
  for (auto o : items) pt.items.push_back(O(o));
  std::vector<char> item_in(w.object_count(), 0);
  for (auto o : items) item_in[o.v] = 1;

  // robots and where they are; every other leaf in the problem is free unless any robot (in it or not) is there
  std::vector<char> occupied(w.place_count(), 0);
  for (std::uint32_t r = 0; r < w.robot_count(); ++r) occupied[w.robot_place(RobotId{r}).v] = 1;
  for (auto r : robots) {
    const auto& rs = w.robot(r);
    pt.init.push_back("(located_at " + R(r) + " " + P(w.robot_place(r)) + ")");
    pt.init.push_back("(idle " + R(r) + ")");
    pt.init.push_back("(= (speed " + R(r) + ") " + num(rs.speed) + ")");
    pt.init.push_back("(= (pickup-time " + R(r) + ") " + dur(rs.times.pick_up) + ")");
    pt.init.push_back("(= (dropoff-time " + R(r) + ") " + dur(rs.times.drop_off) + ")");
    pt.init.push_back("(= (meet-time " + R(r) + ") " + dur(rs.times.meet) + ")");
    Millis charge = 0;
    for (auto i : mission_ids)
      if (missions[i].type == MissionType::charging && (missions[i].robot.empty() || missions[i].robot == rs.name))
        charge = std::max(charge, missions[i].duration_ms);
    pt.init.push_back("(= (charge-time " + R(r) + ") " + dur(charge) + ")");
    for (const auto& cls : classes)
      if (w.can_use_class(r, cls)) pt.init.push_back("(can_use_" + ident(cls) + " " + R(r) + ")");
  }
  // robots outside the problem, in the order of their moves: where they stand frees at the end of their move
  // out (the place a robot of another group starts in is not taken for ever), and a leaf they enter is taken
  // at the start of the move in; a leaf taken at time 0 is simply not free initially
  {
    std::vector<std::vector<const Action*>> moves(w.robot_count());
    for (const auto& a : plan_actions)
      if (a.type == ActionType::goto_place && a.robot.valid() && a.robot.v < w.robot_count() && !robot_in[a.robot.v] &&
          a.from.valid() && a.from.v < w.place_count() && a.place.valid() && a.place.v < w.place_count())
        moves[a.robot.v].push_back(&a);
    for (auto& ms : moves) {
      std::stable_sort(ms.begin(), ms.end(), [](const Action* x, const Action* y) { return x->start < y->start; });
      for (const auto* a : ms) {
        if (in_set[a->place.v]) {
          if (a->start <= 0)
            occupied[a->place.v] = 1;
          else
            pt.timed.emplace_back(a->start, "(not (free " + P(a->place) + "))");
        }
        if (in_set[a->from.v]) pt.timed.emplace_back(a->end(), "(free " + P(a->from) + ")");
      }
    }
    std::stable_sort(pt.timed.begin(), pt.timed.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  }
  for (auto p : places)
    if (!occupied[p.v]) pt.init.push_back("(free " + P(p) + ")");
  for (auto p : places)
    for (const auto& nb : w.neighbours(p)) {  // both directions come from both ends; blocked ones are left out
      if (!in_set[nb.place.v]) continue;
      pt.init.push_back("(connected " + P(p) + " " + P(nb.place) + ")");
      pt.init.push_back("(= (distance " + P(p) + " " + P(nb.place) + ") " + num(nb.distance) + ")");
    }
  // a place that needs an object class is entered only by goto_place_with_<class>, so it gets can_enter
  for (auto p : places)
    if (!w.place(p).requires_class.empty())
      pt.init.push_back("(requires_" + ident(w.place(p).requires_class) + " " + P(p) + ")");
  for (auto r : robots)
    for (auto p : places) {
      if (w.place(p).requires_class.empty()) {
        if (w.can_go_through(r, p)) pt.init.push_back("(can_go_through " + R(r) + " " + P(p) + ")");
      } else if (allowed_by_name(w, r, p)) {
        pt.init.push_back("(can_enter " + R(r) + " " + P(p) + ")");
      }
    }

  for (auto o : items) {
    for (auto r : robots)
      if (w.can_use(r, o)) pt.init.push_back("(can_use " + R(r) + " " + O(o) + ")");
    if (portable(w, o)) pt.init.push_back("(portable " + O(o) + ")");
    for (auto u : w.use_places(o))
      if (in_set[u.v]) pt.init.push_back("(used_from " + O(o) + " " + P(u) + ")");
    if (auto h = w.object_holder(o)) {
      pt.init.push_back("(is_used_by " + O(o) + " " + R(*h) + ")");
    } else {
      pt.init.push_back("(not_used " + O(o) + ")");
      auto at = *w.object_place(o);
      const auto& up = w.use_places(o);
      if (up.size() == 1 && up.front() == at && in_set[at.v])
        pt.init.push_back("(inside_of " + O(o) + " " + P(at) + ")");
      else
        pt.init.push_back("(at_home " + O(o) + ")");
    }
  }

  // goals; a goal on a stem becomes a goal on the area, which the *_in actions reach from its leaves
  std::set<std::uint32_t> areas;
  std::map<std::uint32_t, Millis> surveil_time;
  auto target = [&](const std::string& mid, const std::string& place_name) -> std::optional<std::string> {
    auto p = w.find_place(place_name);
    if (!p) {
      pt.notes.push_back("mission " + mid + ": unknown place " + place_name + ", goal left out");
      return std::nullopt;
    }
    if (w.is_stem(*p) && !w.leaves_in(*p).empty()) {
      bool any = false;
      for (auto l : w.leaves_in(*p)) any = any || in_set[l.v];
      if (!any) {
        pt.notes.push_back("mission " + mid + ": " + place_name + " is outside this sub-map, goal left out");
        return std::nullopt;
      }
      areas.insert(p->v);
      return P(*p);
    }
    if (!in_set[p->v]) {
      pt.notes.push_back("mission " + mid + ": " + place_name + " is outside this sub-map, goal left out");
      return std::nullopt;
    }
    return P(*p);
  };
  for (auto i : mission_ids) {
    const auto& m = missions[i];
    switch (m.type) {
      case MissionType::delivery: {
        auto o = w.find_object(m.object);
        if (!o || !item_in[o->v]) {
          pt.notes.push_back("mission " + m.id + ": object " + m.object + " is not in this problem, goal left out");
          break;
        }
        if (auto t = target(m.id, m.target)) pt.goals.push_back("(delivered " + O(*o) + " " + *t + ")");
        break;
      }
      case MissionType::go_to: {
        auto r = mission_robot(w, m, i, assignment, tasks);
        if (!r.valid() || !robot_in[r.v]) {
          pt.notes.push_back("mission " + m.id + ": its robot is not in this problem, goal left out");
          break;
        }
        if (auto t = target(m.id, m.place)) {
          auto p = *w.find_place(m.place);
          pt.goals.push_back(w.is_stem(p) && !w.leaves_in(p).empty() ? "(in_area " + R(r) + " " + *t + ")"
                                                                     : "(located_at " + R(r) + " " + *t + ")");
        }
        break;
      }
      case MissionType::surveillance:
        if (auto t = target(m.id, m.place)) {
          pt.goals.push_back("(surveilled " + *t + ")");
          auto p = *w.find_place(m.place);
          std::vector<PlaceId> ls = w.is_stem(p) && !w.leaves_in(p).empty() ? w.leaves_in(p) : std::vector<PlaceId>{p};
          for (auto l : ls)
            if (in_set[l.v]) surveil_time[l.v] = std::max(surveil_time[l.v], m.duration_ms);
        }
        break;
      case MissionType::patrol:
        // order and rounds are the planner's business; PDDL asks that every place is visited
        for (const auto& name : m.places)
          if (auto t = target(m.id, name)) pt.goals.push_back("(visited " + *t + ")");
        break;
      case MissionType::guidance: {
        auto f = target(m.id, m.from);
        auto t = target(m.id, m.to);
        if (f && t) {
          pt.goals.push_back("(met " + *f + ")");
          pt.goals.push_back("(guided " + *t + ")");
        }
        break;
      }
      case MissionType::charging: {
        auto r = mission_robot(w, m, i, assignment, tasks);
        if (!r.valid() || !robot_in[r.v]) {
          pt.notes.push_back("mission " + m.id + ": its robot is not in this problem, goal left out");
          break;
        }
        pt.goals.push_back("(charged " + R(r) + ")");
        break;
      }
    }
  }
  std::sort(pt.goals.begin(), pt.goals.end());
  pt.goals.erase(std::unique(pt.goals.begin(), pt.goals.end()), pt.goals.end());
  for (auto a : areas) {
    pt.areas.push_back(P(PlaceId{a}));
    for (auto l : w.leaves_in(PlaceId{a}))
      if (in_set[l.v]) pt.init.push_back("(part_of " + P(l) + " " + P(PlaceId{a}) + ")");
  }
  for (auto [p, ms] : surveil_time) pt.init.push_back("(= (surveil-time " + P(PlaceId{p}) + ") " + dur(ms) + ")");
  return pt;
}

/// The missions decomposition accepted, by index.
std::vector<std::size_t> live_missions(const Decomposition& d) {
  std::vector<std::size_t> out;
  for (const auto& t : d.tasks) out.push_back(t.mission);
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

// ================================================================== plan text

std::string plan_to_text(const World& world, const std::vector<Action>& actions) {
  std::vector<std::size_t> order(actions.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
    return std::tie(actions[x].start, actions[x].robot.v) < std::tie(actions[y].start, actions[y].robot.v);
  });
  std::string out;
  out.reserve(actions.size() * 56);
  for (auto i : order) {
    const auto& a = actions[i];
    out += secs(a.start) + ": (" + body(world, a) + ") [" + secs(a.duration) + "]\n";
  }
  return out;
}

/// Does the line start like a plan line, `(...` or a start time and ':'? Anything else is a planner's
/// progress text ("Constructing lookup tables", "b (11.000 | 10.000)", "64% of the ground ...").
bool looks_like_plan_line(std::string_view line) {
  if (line.front() == '(') return true;
  std::size_t i = 0;
  while (i < line.size() &&
         (std::isdigit(static_cast<unsigned char>(line[i])) || line[i] == '.' || line[i] == '-' || line[i] == '+'))
    ++i;
  if (i == 0) return false;
  while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
  return i < line.size() && line[i] == ':';
}

std::vector<Action> plan_from_text(const World& world, const std::vector<MissionSpec>& missions,
                                   std::string_view text) {
  const Names names(world);
  std::vector<Action> out;
  std::size_t line_no = 0;
  std::size_t pos = 0;
  std::size_t first_other = 0;  // the first line of other text, for the error when there is no plan line at all
  std::string other;
  while (pos <= text.size()) {
    const auto nl = text.find('\n', pos);
    std::string_view line = text.substr(pos, nl == std::string_view::npos ? std::string_view::npos : nl - pos);
    pos = nl == std::string_view::npos ? text.size() + 1 : nl + 1;
    ++line_no;
    if (auto c = line.find(';'); c != std::string_view::npos) line = line.substr(0, c);
    line = trim(line);
    if (line.empty()) continue;
    if (!looks_like_plan_line(line)) {
      if (first_other == 0) {
        first_other = line_no;
        other = std::string(line.substr(0, 40));
      }
      continue;
    }
    const auto fail = [&](const std::string& m) { throw PlanParseError(line_no, m); };

    const auto colon = line.find(':');
    if (colon == std::string_view::npos) fail("expected 'start: (action args...) [duration]'");
    const auto start_text = trim(line.substr(0, colon));
    auto start = parse_secs(start_text);
    if (!start) fail("bad start time '" + std::string(start_text) + "' (seconds with up to three decimals)");
    auto rest = trim(line.substr(colon + 1));
    if (rest.empty() || rest.front() != '(') fail("missing '(' before the action");
    const auto close = rest.find(')');
    if (close == std::string_view::npos) fail("missing ')' after the action");
    const auto words = split_ws(rest.substr(1, close - 1));
    rest = trim(rest.substr(close + 1));
    if (words.empty()) fail("empty action '()'");
    if (rest.empty() || rest.front() != '[') fail("missing '[duration]' after the action");
    const auto rb = rest.find(']');
    if (rb == std::string_view::npos) fail("missing ']' after the duration");
    const auto dur_text = trim(rest.substr(1, rb - 1));
    auto duration = parse_secs(dur_text);
    if (!duration) fail("bad duration '" + std::string(dur_text) + "' (seconds with up to three decimals)");
    if (!trim(rest.substr(rb + 1)).empty()) fail("unexpected text after ']'");

    const std::string name = lower(words.front());
    if (is_credit_action(name)) continue;
    auto shape = shape_of(name);
    if (!shape) fail("unknown action '" + words.front() + "'");
    if (words.size() - 1 != shape->args.size())
      fail("'" + name + "' takes " + std::to_string(shape->args.size()) + " arguments, got " +
           std::to_string(words.size() - 1));
    Action a;
    a.type = shape->type;
    a.start = *start;
    a.duration = *duration;
    std::vector<PlaceId> ps;
    for (std::size_t k = 0; k < shape->args.size(); ++k) {
      const auto& word = words[k + 1];
      switch (shape->args[k]) {
        case Arg::robot: {
          auto r = names.robot(word);
          if (!r) fail("unknown robot '" + word + "'");
          a.robot = *r;
          break;
        }
        case Arg::place: {
          auto p = names.place(word);
          if (!p) fail("unknown place '" + word + "'");
          ps.push_back(*p);
          break;
        }
        case Arg::object: {
          auto o = names.object(word);
          if (!o) fail("unknown object '" + word + "'");
          a.object = *o;
          break;
        }
      }
    }
    if (ps.size() == 2) {
      a.from = ps[0];
      a.place = ps[1];
    } else if (ps.size() == 1) {
      a.place = ps[0];
    }
    out.push_back(a);
  }
  if (out.empty() && first_other != 0)
    throw PlanParseError(first_other,
                         "no plan line ('start: (action args...) [duration]') in the text; it starts '" + other + "'");

  // missions (and the robot of a delivery_complete line) from what came before, in start order
  std::vector<std::size_t> order(out.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t x, std::size_t y) { return out[x].start < out[y].start; });
  std::vector<std::int32_t> robot_last(world.robot_count(), -1);
  std::unordered_map<std::uint32_t, RobotId> dropped_by;  // object -> robot of its latest drop_off / give
  for (auto i : order) {
    auto& a = out[i];
    if (a.type == ActionType::complete && a.object.valid() && !a.robot.valid()) {
      auto it = dropped_by.find(a.object.v);
      if (it != dropped_by.end()) a.robot = it->second;
    }
    if ((a.type == ActionType::drop_off || a.type == ActionType::give) && a.robot.valid())
      dropped_by[a.object.v] = a.robot;
    a.mission = recover_mission(world, missions, a, a.robot.valid() ? robot_last[a.robot.v] : -1);
    if (a.robot.valid() && a.mission >= 0) robot_last[a.robot.v] = a.mission;
  }
  return out;
}

// ================================================================== PDDL files

PddlProblem coarse_pddl(const World& world, const std::vector<MissionSpec>& missions) {
  const auto d = decompose(world, missions);
  ProblemText pt;
  const auto P = [&](PlaceId p) { return ident(world.place(p).name); };
  const auto R = [&](RobotId r) { return ident(world.robot(r).name); };
  const auto O = [&](ObjectId o) { return ident(world.object(o).name); };
  std::vector<RobotId> robots;
  for (std::uint32_t r = 0; r < world.robot_count(); ++r)
    if (world.robot_available(RobotId{r})) robots.push_back(RobotId{r});
  for (auto r : robots) pt.robots.push_back(R(r));
  for (auto s : world.stems()) pt.places.push_back(P(s));
  for (std::uint32_t o = 0; o < world.object_count(); ++o) pt.items.push_back(O(ObjectId{o}));

  std::map<std::uint32_t, int> occupants;  // every robot counts, available or not: a broken robot still stands there
  for (auto s : world.stems()) occupants[s.v] = 0;
  for (std::uint32_t r = 0; r < world.robot_count(); ++r) ++occupants[world.stem_of(world.robot_place(RobotId{r})).v];
  for (auto [s, n] : occupants) pt.init.push_back("(= (occupants " + P(PlaceId{s}) + ") " + std::to_string(n) + ")");
  for (auto s : world.stems())
    for (const auto& nb : world.stem_neighbours(s)) {
      pt.init.push_back("(connected " + P(s) + " " + P(nb.place) + ")");
      pt.init.push_back("(= (distance " + P(s) + " " + P(nb.place) + ") " + num(nb.distance) + ")");
    }
  for (auto r : robots) {
    const auto& rs = world.robot(r);
    pt.init.push_back("(located_at " + R(r) + " " + P(world.stem_of(world.robot_place(r))) + ")");
    pt.init.push_back("(idle " + R(r) + ")");
    pt.init.push_back("(= (speed " + R(r) + ") " + num(rs.speed) + ")");
    pt.init.push_back("(= (take-time " + R(r) + ") " + dur(rs.times.take) + ")");
    pt.init.push_back("(= (give-time " + R(r) + ") " + dur(rs.times.give) + ")");
    Millis charge = 0;
    for (const auto& m : missions)
      if (m.type == MissionType::charging && (m.robot.empty() || m.robot == rs.name))
        charge = std::max(charge, m.duration_ms);
    pt.init.push_back("(= (charge-time " + R(r) + ") " + dur(charge) + ")");
    for (auto s : world.stems()) {
      const auto& ls = world.leaves_in(s);
      bool pass = ls.empty() ? world.can_go_through(r, s)
                             : std::any_of(ls.begin(), ls.end(), [&](PlaceId l) { return world.can_go_through(r, l); });
      if (pass) pt.init.push_back("(can_go_through " + R(r) + " " + P(s) + ")");
    }
    for (std::uint32_t o = 0; o < world.object_count(); ++o)
      if (world.can_use(r, ObjectId{o})) pt.init.push_back("(can_use " + R(r) + " " + O(ObjectId{o}) + ")");
  }
  for (std::uint32_t o = 0; o < world.object_count(); ++o) {
    ObjectId id{o};
    if (portable(world, id)) pt.init.push_back("(portable " + O(id) + ")");
    std::set<std::uint32_t> use_stems;
    for (auto u : world.use_places(id)) use_stems.insert(world.stem_of(u).v);
    for (auto s : use_stems) pt.init.push_back("(used_from " + O(id) + " " + P(PlaceId{s}) + ")");
    if (auto h = world.object_holder(id)) {
      pt.init.push_back("(is_used_by " + O(id) + " " + R(*h) + ")");
    } else {
      pt.init.push_back("(not_used " + O(id) + ")");
      // at the coarse level an object is in the stem it is picked up from
      auto from = world.use_places(id).empty() ? *world.object_place(id) : world.use_places(id).front();
      pt.init.push_back("(inside_of " + O(id) + " " + P(world.stem_of(from)) + ")");
    }
  }
  std::sort(pt.init.begin(), pt.init.end());
  pt.init.erase(std::unique(pt.init.begin(), pt.init.end()), pt.init.end());

  auto stem_named = [&](const std::string& name) -> std::optional<std::string> {
    auto p = world.find_place(name);
    if (!p) return std::nullopt;
    return P(world.stem_of(*p));
  };
  for (const auto& f : d.failures) pt.notes.push_back("mission " + f.mission + " left out: " + f.reason);
  for (auto i : live_missions(d)) {
    const auto& m = missions[i];
    switch (m.type) {
      case MissionType::delivery:
        if (auto t = stem_named(m.target)) pt.goals.push_back("(delivered " + ident(m.object) + " " + *t + ")");
        break;
      case MissionType::go_to: {
        auto r = mission_robot(world, m, i, {}, d.tasks);
        auto t = stem_named(m.place);
        if (r.valid() && t) pt.goals.push_back("(located_at " + R(r) + " " + *t + ")");
        break;
      }
      case MissionType::surveillance:
        if (auto t = stem_named(m.place)) pt.goals.push_back("(visited " + *t + ")");
        break;
      case MissionType::patrol:
        for (const auto& name : m.places)
          if (auto t = stem_named(name)) pt.goals.push_back("(visited " + *t + ")");
        break;
      case MissionType::guidance:
        for (const auto* name : {&m.from, &m.to})
          if (auto t = stem_named(*name)) pt.goals.push_back("(visited " + *t + ")");
        break;
      case MissionType::charging: {
        auto r = mission_robot(world, m, i, {}, d.tasks);
        if (r.valid()) pt.goals.push_back("(charged " + R(r) + ")");
        break;
      }
    }
  }
  std::sort(pt.goals.begin(), pt.goals.end());
  pt.goals.erase(std::unique(pt.goals.begin(), pt.goals.end()), pt.goals.end());
  if (pt.goals.empty()) return {"coarse", coarse_domain(), "", "no goal: no mission is planned"};
  return {"coarse", coarse_domain(),
          pt.render(ident(world.name().empty() ? "site" : world.name()) + "-coarse", "fleetd-coarse"), ""};
}

std::vector<PddlProblem> fine_pddl(const World& world, const std::vector<MissionSpec>& missions, const Plan& plan) {
  const auto d = decompose(world, missions);
  std::set<std::string> failed;
  for (const auto& f : plan.failures) failed.insert(f.mission);
  for (const auto& f : d.failures) failed.insert(f.mission);
  std::vector<PddlProblem> out;
  const std::string site = ident(world.name().empty() ? "site" : world.name());
  for (std::size_t g = 0; g < plan.groups.size(); ++g) {
    const auto& group = plan.groups[g];
    std::vector<char> member(world.robot_count(), 0);
    for (auto r : group)
      if (r.valid() && r.v < world.robot_count()) member[r.v] = 1;
    // the stems this group's coarse actions pass through, and where its robots start
    std::set<PlaceId> stems;
    for (auto r : group)
      if (member[r.v]) stems.insert(world.stem_of(world.robot_place(r)));
    // and the stems its fine actions use: a group the planner gave more room (rings of neighbouring stems)
    // plans outside its coarse stems, and its problem must have those leaves too
    for (const auto* level : {&plan.coarse, &plan.actions})
      for (const auto& a : *level) {
        if (!a.robot.valid() || a.robot.v >= world.robot_count() || !member[a.robot.v]) continue;
        for (auto p : {a.from, a.place})
          if (p.valid() && p.v < world.place_count()) stems.insert(world.stem_of(p));
      }
    const auto places = world.submap({stems.begin(), stems.end()});
    // the group's missions: assigned to a member, or acted on by one in the coarse plan
    std::set<std::size_t> ids;
    for (std::size_t i = 0; i < missions.size(); ++i)
      if (i < plan.assignment.size() && plan.assignment[i] >= 0 &&
          static_cast<std::size_t>(plan.assignment[i]) < world.robot_count() && member[plan.assignment[i]])
        ids.insert(i);
    for (const auto& a : plan.coarse)
      if (a.mission >= 0 && static_cast<std::size_t>(a.mission) < missions.size() && a.robot.valid() &&
          a.robot.v < world.robot_count() && member[a.robot.v])
        ids.insert(static_cast<std::size_t>(a.mission));
    std::vector<std::size_t> mission_ids;
    for (auto i : ids)
      if (!failed.count(missions[i].id)) mission_ids.push_back(i);
    std::vector<RobotId> robots;
    for (auto r : group)
      if (r.valid() && r.v < world.robot_count()) robots.push_back(r);
    const auto classes = required_classes(world, places);
    const std::string name = "fine-group-" + std::to_string(g + 1);
    const auto pt =
        leaf_problem(world, missions, places, robots, mission_ids, plan.assignment, d.tasks, classes, plan.actions);
    if (pt.goals.empty()) {
      std::string who;
      for (auto r : robots) who += (who.empty() ? "" : ", ") + world.robot(r).name;
      out.push_back(
          {name, fine_domain(classes), "", "no goal: no mission of this group's robots (" + who + ") is planned"});
      continue;
    }
    out.push_back({name, fine_domain(classes, !pt.timed.empty()), pt.render(site + "-" + name, "fleetd-fine"), ""});
  }
  return out;
}

PddlProblem flat_pddl(const World& world, const std::vector<MissionSpec>& missions) {
  const auto d = decompose(world, missions);
  std::vector<RobotId> robots;
  for (std::uint32_t r = 0; r < world.robot_count(); ++r)
    if (world.robot_available(RobotId{r})) robots.push_back(RobotId{r});
  const auto classes = required_classes(world, world.leaves());
  const auto pt = leaf_problem(world, missions, world.leaves(), robots, live_missions(d), {}, d.tasks, classes, {});
  if (pt.goals.empty()) return {"flat", fine_domain(classes), "", "no goal: no mission is planned"};
  return {"flat", fine_domain(classes),
          pt.render(ident(world.name().empty() ? "site" : world.name()) + "-flat", "fleetd-fine"), ""};
}

std::vector<Action> coarse_pddl_plan(const World& world, const std::vector<MissionSpec>& missions, const Plan& plan) {
  constexpr Millis eps = 1;
  // the problem's numbers, read back from the text it prints them with, so durations match VAL's arithmetic
  const auto printed = [](double v) { return std::strtod(num(v).c_str(), nullptr); };
  const auto move_ms = [&](RobotId r, PlaceId from, PlaceId to) -> Millis {
    for (const auto& nb : world.stem_neighbours(from))
      if (nb.place == to)
        return std::max<Millis>(1, std::llround(printed(nb.distance) / printed(world.robot(r).speed) * 1000.0));
    return 1;
  };
  const auto fixed_ms = [](Millis ms) { return std::max<Millis>(ms, 1); };
  const auto charge_ms = [&](RobotId r) {
    Millis charge = 0;
    for (const auto& m : missions)
      if (m.type == MissionType::charging && (m.robot.empty() || m.robot == world.robot(r).name))
        charge = std::max(charge, m.duration_ms);
    return fixed_ms(charge);
  };
  // delivery goals by object: the stem the coarse problem asks for
  std::unordered_map<std::uint32_t, PlaceId> deliver_to;
  for (const auto& m : missions)
    if (m.type == MissionType::delivery)
      if (auto o = world.find_object(m.object))
        if (auto t = world.find_place(m.target)) deliver_to.emplace(o->v, world.stem_of(*t));

  // each robot's items in order
  std::vector<std::vector<Action>> seq(world.robot_count());
  std::vector<std::vector<const Action*>> coarse(world.robot_count()), fine(world.robot_count());
  for (const auto& a : plan.coarse)
    if (a.robot.valid() && a.robot.v < world.robot_count()) coarse[a.robot.v].push_back(&a);
  for (const auto& a : plan.actions)
    if (a.robot.valid() && a.robot.v < world.robot_count() &&
        (a.type == ActionType::surveil || a.type == ActionType::visit || a.type == ActionType::meet ||
         a.type == ActionType::guide) &&
        a.place.valid())
      fine[a.robot.v].push_back(&a);
  const auto by_start = [](const Action* x, const Action* y) { return x->start < y->start; };
  for (std::uint32_t r = 0; r < world.robot_count(); ++r) {
    std::stable_sort(coarse[r].begin(), coarse[r].end(), by_start);
    std::stable_sort(fine[r].begin(), fine[r].end(), by_start);
    const RobotId rid{r};
    PlaceId stem = world.stem_of(world.robot_place(rid));
    std::size_t next_visit = 0;
    auto visits_here = [&] {  // the fine plan's visits in this stem, in order, as coarse visits
      while (next_visit < fine[r].size() && world.stem_of(fine[r][next_visit]->place) == stem) {
        Action v;
        v.robot = rid;
        v.type = ActionType::visit;
        v.place = stem;
        v.mission = fine[r][next_visit]->mission;
        v.duration = 1;
        if (seq[r].empty() || seq[r].back().type != ActionType::visit || seq[r].back().place != stem)
          seq[r].push_back(v);
        ++next_visit;
      }
    };
    visits_here();
    for (std::size_t k = 0; k < coarse[r].size(); ++k) {
      Action a = *coarse[r][k];
      switch (a.type) {
        case ActionType::move:
        case ActionType::move_same:
          a.from = stem;
          a.duration = move_ms(rid, a.from, a.place);
          stem = a.place;
          seq[r].push_back(a);
          visits_here();
          continue;
        case ActionType::take:
          if (a.object.valid() && !portable(world, a.object)) {
            a.type = ActionType::charge;  // the coarse planner's take and zero-length give of a charger
            a.duration = charge_ms(rid);
            if (k + 1 < coarse[r].size() && coarse[r][k + 1]->type == ActionType::give &&
                coarse[r][k + 1]->object == a.object)
              ++k;
          } else {
            a.duration = fixed_ms(world.robot(rid).times.take);
          }
          break;
        case ActionType::give: a.duration = fixed_ms(world.robot(rid).times.give); break;
        default: break;
      }
      a.place = stem;
      seq[r].push_back(a);
    }
  }

  // list scheduling in start order: a robot's items one epsilon apart; happenings that touch the same stem's
  // occupant count or the same object at least one epsilon apart (VAL's mutex rule)
  std::map<std::pair<int, std::uint32_t>, std::set<Millis>> touched;  // (0 stem | 1 object, id) -> times
  const auto clash = [&](int kind, std::uint32_t id, Millis t) {
    auto it = touched.find({kind, id});
    if (it == touched.end()) return false;
    auto lo = it->second.lower_bound(t - eps + 1);
    return lo != it->second.end() && *lo < t + eps;
  };
  struct Touch {
    int kind;
    std::uint32_t id;
    bool at_end;
  };
  const auto touches = [](const Action& a) {
    std::vector<Touch> t;
    switch (a.type) {
      case ActionType::move:
      case ActionType::move_same:
        t.push_back({0, a.place.v, false});
        t.push_back({0, a.from.v, true});
        break;
      case ActionType::take: t.push_back({1, a.object.v, false}); break;
      case ActionType::give: t.push_back({1, a.object.v, true}); break;
      case ActionType::charge:
        t.push_back({1, a.object.v, false});
        t.push_back({1, a.object.v, true});
        break;
      case ActionType::complete: t.push_back({1, a.object.v, false}); break;
      default: break;
    }
    return t;
  };
  const auto earliest = [&](const Action& a, Millis from) {
    Millis t = from;
    for (bool moved = true; moved;) {
      moved = false;
      for (const auto& x : touches(a))
        while (clash(x.kind, x.id, x.at_end ? t + a.duration : t)) {
          ++t;
          moved = true;
        }
    }
    return t;
  };
  const auto place = [&](Action& a, Millis t) {
    a.start = t;
    for (const auto& x : touches(a)) touched[{x.kind, x.id}].insert(x.at_end ? a.end() : a.start);
  };
  std::map<std::uint32_t, int> occupants;  // every robot counts, as in coarse_pddl
  for (std::uint32_t r = 0; r < world.robot_count(); ++r) ++occupants[world.stem_of(world.robot_place(RobotId{r})).v];
  std::map<std::uint32_t, std::vector<std::pair<Millis, int>>> changes;  // stem -> (time, +1 / -1)
  const auto occupants_at = [&](PlaceId s, Millis t) {
    int n = occupants[s.v];
    for (const auto& [when, d] : changes[s.v])
      if (when < t) n += d;
    return n;
  };

  std::vector<Action> out;
  std::vector<std::size_t> next(world.robot_count(), 0);
  std::vector<Millis> ready(world.robot_count(), 0);
  for (;;) {
    std::optional<std::uint32_t> best;
    Millis best_t = 0;
    for (std::uint32_t r = 0; r < world.robot_count(); ++r) {
      if (next[r] >= seq[r].size()) continue;
      const Millis t = earliest(seq[r][next[r]], ready[r]);
      if (!best || t < best_t) {
        best = r;
        best_t = t;
      }
    }
    if (!best) break;
    Action a = seq[*best][next[*best]++];
    if (a.type == ActionType::move || a.type == ActionType::move_same) {
      a.type = occupants_at(a.place, best_t) == 0 ? ActionType::move : ActionType::move_same;
      changes[a.place.v].emplace_back(best_t, +1);
      changes[a.from.v].emplace_back(best_t + a.duration, -1);
    }
    place(a, best_t);
    ready[*best] = a.end() + eps;
    out.push_back(a);
    if (a.type == ActionType::give && a.object.valid()) {
      auto it = deliver_to.find(a.object.v);
      if (it != deliver_to.end() && it->second == a.place) {
        Action m;  // the paper's marker line: place and object, no robot
        m.type = ActionType::complete;
        m.place = a.place;
        m.object = a.object;
        m.mission = a.mission;
        m.duration = 1;
        place(m, earliest(m, a.end() + eps));
        out.push_back(m);
      }
    }
  }
  return out;
}

}  // namespace fleetd::core
