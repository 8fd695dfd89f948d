#include <fleetd/core/mission.hpp>

#include <algorithm>
#include <unordered_map>

namespace fleetd::core {

std::string_view to_string(MissionType t) {
  switch (t) {
    case MissionType::delivery: return "delivery";
    case MissionType::guidance: return "guidance";
    case MissionType::surveillance: return "surveillance";
    case MissionType::patrol: return "patrol";
    case MissionType::charging: return "charging";
    case MissionType::go_to: return "goto";
  }
  return "delivery";
}

std::optional<MissionType> mission_type_from_string(std::string_view s) {
  for (auto t : {MissionType::delivery, MissionType::guidance, MissionType::surveillance, MissionType::patrol,
                 MissionType::charging, MissionType::go_to})
    if (to_string(t) == s) return t;
  return std::nullopt;
}

std::string_view to_string(StepAction a) {
  switch (a) {
    case StepAction::none: return "none";
    case StepAction::pick_up: return "pick_up";
    case StepAction::drop_off: return "drop_off";
    case StepAction::charge: return "charge";
    case StepAction::surveil: return "surveil";
    case StepAction::meet: return "meet";
    case StepAction::guide: return "guide";
    case StepAction::visit: return "visit";
  }
  return "none";
}

std::string_view to_string(FailureCause c) {
  switch (c) {
    case FailureCause::invalid: return "invalid";
    case FailureCause::infeasible: return "infeasible";
    case FailureCause::no_route: return "no_route";
    case FailureCause::deadline: return "deadline";
    case FailureCause::internal: return "internal";
  }
  return "internal";
}

std::optional<FailureCause> failure_cause_from_string(std::string_view s) {
  for (auto c : {FailureCause::invalid, FailureCause::infeasible, FailureCause::no_route, FailureCause::deadline,
                 FailureCause::internal})
    if (to_string(c) == s) return c;
  return std::nullopt;
}

namespace {

struct Failure {
  std::string reason;
  std::string field = {};  // set when the mission itself is wrong (MissionFailure::field)
  bool invalid = false;    // the mission is wrong without a field to name (its id)
};

/// The leaves a mission can target by naming a place: a leaf itself, or every leaf of a stem.
std::vector<Spot> spots_for(const World& w, const std::string& field, const std::string& name) {
  if (name.empty()) throw Failure{"'" + field + "' is required", field};
  auto p = w.find_place(name);
  if (!p) throw Failure{"'" + field + "' names unknown place '" + name + "'", field};
  std::vector<Spot> out;
  if (w.is_stem(*p) && !w.leaves_in(*p).empty()) {
    for (auto l : w.leaves_in(*p)) out.push_back({l, ObjectId{}});
  } else {
    out.push_back({*p, ObjectId{}});
  }
  return out;
}

bool can_reach_spot(const World& w, RobotId r, const Step& s) {
  return std::any_of(s.spots.begin(), s.spots.end(), [&](const Spot& sp) {
    return w.can_go_through(r, sp.place) && (!sp.object.valid() || w.can_use(r, sp.object));
  });
}

std::string describe_incapable(const World& w, const Step& s) {
  const auto& sp = s.spots.front();
  if (sp.object.valid()) {
    const auto& o = w.object(sp.object);
    return "no robot can use object '" + o.name + "' (class " + o.cls + ") from a place it can go through";
  }
  return "no robot can go through '" + w.place(sp.place).name + "'";
}

Task make_task(const World& w, const MissionSpec& m, std::size_t index,
               std::unordered_map<std::string, std::string>& claimed_objects) {
  Task t;
  t.mission = index;
  switch (m.type) {
    case MissionType::delivery: {
      if (m.object.empty()) throw Failure{"'object' is required for a delivery", "object"};
      auto o = w.find_object(m.object);
      if (!o) throw Failure{"'object' names unknown object '" + m.object + "'", "object"};
      if (auto [it, fresh] = claimed_objects.emplace(m.object, m.id); !fresh)
        throw Failure{"object '" + m.object + "' is already delivered by mission '" + it->second + "'"};
      t.carried = *o;
      auto targets = spots_for(w, "target", m.target);
      for (auto& s : targets) s.object = *o;
      if (auto holder = w.object_holder(*o)) {
        // already carried: only the drop-off remains, and only its holder can do it
        if (!m.robot.empty() && m.robot != w.robot(*holder).name)
          throw Failure{"object '" + m.object + "' is carried by robot '" + w.robot(*holder).name + "', not '" +
                        m.robot + "'"};
      } else {
        std::vector<Spot> pick;
        for (auto p : w.use_places(*o)) pick.push_back({p, *o});
        t.steps.push_back({std::move(pick), StepAction::pick_up, 0});
      }
      t.steps.push_back({std::move(targets), StepAction::drop_off, 0});
      break;
    }
    case MissionType::guidance: {
      t.steps.push_back({spots_for(w, "from", m.from), StepAction::meet, 0});
      t.steps.push_back({spots_for(w, "to", m.to), StepAction::guide, 1'000});
      break;
    }
    case MissionType::surveillance: {
      if (m.duration_ms <= 0) throw Failure{"'duration_s' must be positive for surveillance", "duration_s"};
      t.steps.push_back({spots_for(w, "place", m.place), StepAction::surveil, m.duration_ms});
      break;
    }
    case MissionType::patrol: {
      if (m.places.empty()) throw Failure{"'places' must list at least one place for a patrol", "places"};
      if (m.rounds < 1) throw Failure{"'rounds' must be at least 1", "rounds"};
      std::vector<Step> round;
      for (std::size_t i = 0; i < m.places.size(); ++i)
        round.push_back({spots_for(w, "places[" + std::to_string(i) + "]", m.places[i]), StepAction::visit, 0});
      for (int k = 0; k < m.rounds; ++k) t.steps.insert(t.steps.end(), round.begin(), round.end());
      break;
    }
    case MissionType::go_to: {
      t.steps.push_back({spots_for(w, "place", m.place), StepAction::visit, 0});
      break;
    }
    case MissionType::charging: {
      if (m.duration_ms <= 0) throw Failure{"'duration_s' must be positive for charging", "duration_s"};
      std::vector<Spot> spots;
      for (auto o : w.objects_of_class("charger"))
        for (auto p : w.use_places(o)) spots.push_back({p, o});
      if (spots.empty()) throw Failure{"the world has no charger"};
      t.steps.push_back({std::move(spots), StepAction::charge, m.duration_ms});
      break;
    }
  }

  // who can do it: every step reachable under canGoThrough / canUse
  std::vector<RobotId> candidates;
  if (!m.robot.empty()) {
    auto r = w.find_robot(m.robot);
    if (!r) throw Failure{"'robot' names unknown robot '" + m.robot + "'", "robot"};
    if (!w.robot_available(*r))
      throw Failure{"robot '" + m.robot + "' is " + std::string(to_string(w.robot(*r).status))};
    candidates.push_back(*r);
  } else if (t.carried.valid() && w.object_holder(t.carried)) {
    candidates.push_back(*w.object_holder(t.carried));
  } else {
    for (std::uint32_t r = 0; r < w.robot_count(); ++r)
      if (w.robot_available(RobotId{r})) candidates.push_back(RobotId{r});
  }
  for (auto r : candidates)
    if (std::all_of(t.steps.begin(), t.steps.end(), [&](const Step& s) { return can_reach_spot(w, r, s); }))
      t.capable.push_back(r);
  if (t.capable.empty()) {
    if (!m.robot.empty()) {
      for (const auto& s : t.steps)
        if (!can_reach_spot(w, candidates.front(), s))
          throw Failure{"robot '" + m.robot + "' cannot do it: " +
                        (s.spots.front().object.valid()
                             ? "it cannot use object '" + w.object(s.spots.front().object).name + "' there"
                             : "it cannot go through '" + w.place(s.spots.front().place).name + "'")};
    }
    if (candidates.empty()) throw Failure{"no robot is available"};
    for (const auto& s : t.steps) {
      bool any = std::any_of(candidates.begin(), candidates.end(), [&](RobotId r) { return can_reach_spot(w, r, s); });
      if (!any) throw Failure{describe_incapable(w, s)};
    }
    throw Failure{"no single robot can do every step of it"};
  }
  return t;
}

}  // namespace

Decomposition decompose(const World& world, const std::vector<MissionSpec>& missions) {
  Decomposition d;
  std::unordered_map<std::string, std::string> claimed;
  std::unordered_map<std::string, std::size_t> ids;
  for (std::size_t i = 0; i < missions.size(); ++i) {
    const auto& m = missions[i];
    try {
      if (m.id.empty()) throw Failure{"mission #" + std::to_string(i) + " has no id", "", true};
      if (!ids.emplace(m.id, i).second) throw Failure{"the mission id '" + m.id + "' is used twice", "", true};
      d.tasks.push_back(make_task(world, m, i, claimed));
    } catch (const Failure& f) {
      d.failures.push_back(
          {m.id, f.reason, f.field, f.invalid || !f.field.empty() ? FailureCause::invalid : FailureCause::infeasible});
    }
  }
  return d;
}

}  // namespace fleetd::core
