#include <fleetd/json/plan_json.hpp>

#include "reader.hpp"

namespace fleetd::json {

using detail::index;
using detail::Object;
using nlohmann::json;
using nlohmann::ordered_json;

namespace {

ordered_json action_ordered(const core::World& w, const std::vector<core::MissionSpec>& missions,
                            const core::Action& a) {
  ordered_json j;
  j["robot"] = a.robot.v < w.robot_count() ? ordered_json(w.robot(a.robot).name) : ordered_json(nullptr);
  j["type"] = std::string(core::to_string(a.type));
  if (a.from.valid() && a.from.v < w.place_count()) j["from"] = w.place(a.from).name;
  if (a.place.valid() && a.place.v < w.place_count()) j["place"] = w.place(a.place).name;
  if (a.object.valid() && a.object.v < w.object_count()) j["object"] = w.object(a.object).name;
  j["start_s"] = detail::ms_to_seconds(a.start);
  j["duration_s"] = detail::ms_to_seconds(a.duration);
  if (a.mission >= 0) {
    const auto m = static_cast<std::size_t>(a.mission);
    // the id is what operators know; an index beyond the missions (a caller's bug) stays visible as a number
    j["mission"] = m < missions.size() ? ordered_json(missions[m].id) : ordered_json(a.mission);
  }
  return j;
}

ordered_json plan_ordered(const core::World& w, const std::vector<core::MissionSpec>& missions,
                          const core::Plan& plan) {
  ordered_json j;
  j["status"] = std::string(core::to_string(plan.status));
  ordered_json actions = ordered_json::array(), coarse = ordered_json::array();
  for (const auto& a : plan.actions) actions.push_back(action_ordered(w, missions, a));
  for (const auto& a : plan.coarse) coarse.push_back(action_ordered(w, missions, a));
  j["actions"] = std::move(actions);
  j["coarse"] = std::move(coarse);
  ordered_json groups = ordered_json::array();
  for (const auto& g : plan.groups) {
    ordered_json names = ordered_json::array();
    for (auto r : g) names.push_back(r.v < w.robot_count() ? w.robot(r).name : std::to_string(r.v));
    groups.push_back(std::move(names));
  }
  j["groups"] = std::move(groups);
  ordered_json assignment = ordered_json::array();
  for (std::size_t m = 0; m < plan.assignment.size(); ++m) {
    const auto r = plan.assignment[m];
    ordered_json e;
    e["mission"] = m < missions.size() ? missions[m].id : std::to_string(m);
    e["robot"] = r >= 0 && static_cast<std::size_t>(r) < w.robot_count()
                     ? ordered_json(w.robot(core::RobotId{static_cast<std::uint32_t>(r)}).name)
                     : ordered_json(nullptr);
    assignment.push_back(std::move(e));
  }
  j["assignment"] = std::move(assignment);
  ordered_json failures = ordered_json::array();
  for (const auto& f : plan.failures) failures.push_back({{"mission", f.mission}, {"reason", f.reason}});
  j["failures"] = std::move(failures);
  const auto& s = plan.stats;
  ordered_json stats;
  stats["places_coarse"] = s.places_coarse;
  stats["places_fine"] = s.places_fine;
  stats["makespan_s"] = detail::ms_to_seconds(s.makespan);
  stats["total_duration_s"] = detail::ms_to_seconds(s.total_duration);
  // lower_bound_s keeps its old meaning (the solo time of fleetd's assignment); the problem's own bound is
  // true_lower_bound_s (docs/planner.md, "Bounds")
  stats["lower_bound_s"] = detail::ms_to_seconds(s.assignment_solo);
  stats["assignment_solo_s"] = detail::ms_to_seconds(s.assignment_solo);
  stats["true_lower_bound_s"] = detail::ms_to_seconds(s.true_lower_bound);
  stats["true_lower_bound_exact"] = s.true_lower_bound_exact;
  stats["fleet_bound_s"] = detail::ms_to_seconds(s.fleet_bound);
  stats["times_ms"] = {{"goals", s.times.goals_ms},   {"allocation", s.times.allocation_ms},
                       {"coarse", s.times.coarse_ms}, {"grouping", s.times.grouping_ms},
                       {"fine", s.times.fine_ms},     {"merge", s.times.merge_ms},
                       {"total", s.times.total_ms}};
  stats["fine_expansions"] = s.fine_expansions;
  stats["merge_rounds"] = s.merge_rounds;
  j["stats"] = std::move(stats);
  return j;
}

// ---- reading back

struct Names {
  const core::World& w;
  const std::vector<core::MissionSpec>& missions;

  core::RobotId robot(const std::string& name, const std::string& field) const {
    auto r = w.find_robot(name);
    if (!r) detail::fail(field, "unknown_reference", "unknown robot '" + name + "'");
    return *r;
  }
  core::PlaceId place(const std::string& name, const std::string& field) const {
    auto p = w.find_place(name);
    if (!p) detail::fail(field, "unknown_reference", "unknown place '" + name + "'");
    return *p;
  }
  core::ObjectId object(const std::string& name, const std::string& field) const {
    auto o = w.find_object(name);
    if (!o) detail::fail(field, "unknown_reference", "unknown object '" + name + "'");
    return *o;
  }
  std::int32_t mission(const json& v, const std::string& field) const {
    if (v.is_number_integer()) {
      const auto m = v.get<std::int64_t>();
      if (m < 0 || static_cast<std::size_t>(m) >= missions.size())
        detail::fail(field, code::bad_value, "mission index out of range");
      return static_cast<std::int32_t>(m);
    }
    const auto id = detail::as_string(v, field);
    for (std::size_t i = 0; i < missions.size(); ++i)
      if (missions[i].id == id) return static_cast<std::int32_t>(i);
    detail::fail(field, "unknown_reference", "unknown mission '" + id + "'");
  }
};

core::ActionType action_type(const std::string& s, const std::string& field) {
  using core::ActionType;
  for (auto t : {ActionType::goto_place, ActionType::pick_up, ActionType::drop_off, ActionType::charge,
                 ActionType::surveil, ActionType::meet, ActionType::guide, ActionType::visit, ActionType::move,
                 ActionType::move_same, ActionType::take, ActionType::give, ActionType::complete})
    if (core::to_string(t) == s) return t;
  detail::fail(field, code::bad_value, "unknown action type '" + s + "'");
}

std::vector<core::Action> read_actions(const Names& n, const json& list, const std::string& path) {
  std::vector<core::Action> out;
  for (std::size_t i = 0; i < list.size(); ++i) {
    Object o(list[i], index(path, i), {"robot", "type", "from", "place", "object", "start_s", "duration_s", "mission"},
             "an action");
    core::Action a;
    a.robot = n.robot(o.string("robot"), o.path("robot"));
    a.type = action_type(o.string("type"), o.path("type"));
    if (o.has("from")) a.from = n.place(o.string("from"), o.path("from"));
    if (o.has("place")) a.place = n.place(o.string("place"), o.path("place"));
    if (o.has("object")) a.object = n.object(o.string("object"), o.path("object"));
    a.start = detail::seconds_to_ms(o.number("start_s"), o.path("start_s"));
    a.duration = detail::seconds_to_ms(o.number("duration_s"), o.path("duration_s"));
    if (const json* m = o.find("mission")) a.mission = n.mission(*m, o.path("mission"));
    out.push_back(a);
  }
  return out;
}

std::size_t count(const Object& o, std::string_view key) {
  const json& v = o.require(key);
  if (!v.is_number_unsigned()) detail::fail(o.path(key), code::wrong_type, "expected a non-negative integer");
  return v.get<std::size_t>();
}

}  // namespace

json action_to_json_value(const core::World& world, const std::vector<core::MissionSpec>& missions,
                          const core::Action& action) {
  return json::parse(action_ordered(world, missions, action).dump());
}

json plan_to_json_value(const core::World& world, const std::vector<core::MissionSpec>& missions,
                        const core::Plan& plan) {
  return json::parse(plan_ordered(world, missions, plan).dump());
}

std::string plan_to_json(const core::World& world, const std::vector<core::MissionSpec>& missions,
                         const core::Plan& plan) {
  return plan_ordered(world, missions, plan).dump(2) + "\n";
}

core::Plan plan_from_json(const core::World& world, const std::vector<core::MissionSpec>& missions,
                          std::string_view text) {
  const json j = detail::parse(text);
  Object o(j, "", {"status", "actions", "coarse", "groups", "assignment", "failures", "stats"}, "a plan");
  const Names names{world, missions};
  core::Plan p;
  const auto status = o.string("status");
  if (status == "complete")
    p.status = core::PlanStatus::complete;
  else if (status == "partial")
    p.status = core::PlanStatus::partial;
  else if (status == "failed")
    p.status = core::PlanStatus::failed;
  else
    detail::fail(o.path("status"), code::bad_value, "unknown plan status '" + status + "'");
  p.actions = read_actions(names, o.array("actions"), "actions");
  if (const json* c = o.array_or_null("coarse")) p.coarse = read_actions(names, *c, "coarse");
  if (const json* g = o.array_or_null("groups")) {
    for (std::size_t i = 0; i < g->size(); ++i) {
      const auto path = index("groups", i);
      if (!(*g)[i].is_array()) detail::fail(path, code::wrong_type, "expected an array of robot names");
      std::vector<core::RobotId> group;
      for (std::size_t k = 0; k < (*g)[i].size(); ++k)
        group.push_back(names.robot(detail::as_string((*g)[i][k], index(path, k)), index(path, k)));
      p.groups.push_back(std::move(group));
    }
  }
  if (const json* a = o.array_or_null("assignment")) {
    p.assignment.assign(a->size(), -1);
    for (std::size_t i = 0; i < a->size(); ++i) {
      Object e((*a)[i], index("assignment", i), {"mission", "robot"}, "an assignment");
      const auto m = names.mission(e.require("mission"), e.path("mission"));
      if (static_cast<std::size_t>(m) >= p.assignment.size())
        detail::fail(e.path("mission"), code::bad_value, "assignment lists missions out of order");
      const json& r = e.require("robot");
      p.assignment[static_cast<std::size_t>(m)] =
          r.is_null()
              ? -1
              : static_cast<std::int32_t>(names.robot(detail::as_string(r, e.path("robot")), e.path("robot")).v);
    }
  }
  if (const json* f = o.array_or_null("failures")) {
    for (std::size_t i = 0; i < f->size(); ++i) {
      Object e((*f)[i], index("failures", i), {"mission", "reason"}, "a failure");
      p.failures.push_back({e.string("mission"), e.string("reason")});
    }
  }
  if (const json* s = o.find("stats")) {
    Object so(*s, "stats",
              {"places_coarse", "places_fine", "makespan_s", "total_duration_s", "lower_bound_s", "assignment_solo_s",
               "true_lower_bound_s", "true_lower_bound_exact", "fleet_bound_s", "times_ms", "fine_expansions",
               "merge_rounds"},
              "plan statistics");
    auto& st = p.stats;
    st.places_coarse = count(so, "places_coarse");
    st.places_fine = count(so, "places_fine");
    st.makespan = detail::seconds_to_ms(so.number("makespan_s"), so.path("makespan_s"));
    st.total_duration = detail::seconds_to_ms(so.number("total_duration_s"), so.path("total_duration_s"));
    st.assignment_solo = detail::seconds_to_ms(so.number("lower_bound_s"), so.path("lower_bound_s"));
    if (so.has("assignment_solo_s"))
      st.assignment_solo = detail::seconds_to_ms(so.number("assignment_solo_s"), so.path("assignment_solo_s"));
    if (so.has("true_lower_bound_s"))
      st.true_lower_bound = detail::seconds_to_ms(so.number("true_lower_bound_s"), so.path("true_lower_bound_s"));
    st.true_lower_bound_exact = so.boolean_or("true_lower_bound_exact", false);
    if (so.has("fleet_bound_s"))
      st.fleet_bound = detail::seconds_to_ms(so.number("fleet_bound_s"), so.path("fleet_bound_s"));
    st.fine_expansions = so.has("fine_expansions") ? count(so, "fine_expansions") : 0;
    st.merge_rounds = so.has("merge_rounds") ? count(so, "merge_rounds") : 0;
    if (const json* t = so.find("times_ms")) {
      Object to(*t, "stats.times_ms", {"goals", "allocation", "coarse", "grouping", "fine", "merge", "total"},
                "stage times");
      st.times.goals_ms = to.number_or("goals", 0);
      st.times.allocation_ms = to.number_or("allocation", 0);
      st.times.coarse_ms = to.number_or("coarse", 0);
      st.times.grouping_ms = to.number_or("grouping", 0);
      st.times.fine_ms = to.number_or("fine", 0);
      st.times.merge_ms = to.number_or("merge", 0);
      st.times.total_ms = to.number_or("total", 0);
    }
  }
  return p;
}

}  // namespace fleetd::json
