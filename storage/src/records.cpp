#include <fleetd/storage/records.hpp>

#include <algorithm>
#include <unordered_map>

namespace fleetd::storage {

bool is_mission_status(std::string_view s) {
  return std::find(kMissionStatuses.begin(), kMissionStatuses.end(), s) != kMissionStatuses.end();
}
bool is_action_state(std::string_view s) {
  return std::find(kActionStates.begin(), kActionStates.end(), s) != kActionStates.end();
}

std::optional<core::ActionType> action_type_from_string(std::string_view s) {
  using core::ActionType;
  for (auto t : {ActionType::goto_place, ActionType::pick_up, ActionType::drop_off, ActionType::charge,
                 ActionType::surveil, ActionType::meet, ActionType::guide, ActionType::visit, ActionType::move,
                 ActionType::move_same, ActionType::take, ActionType::give, ActionType::complete})
    if (core::to_string(t) == s) return t;
  return std::nullopt;
}

std::optional<core::PlanStatus> plan_status_from_string(std::string_view s) {
  for (auto st : {core::PlanStatus::complete, core::PlanStatus::partial, core::PlanStatus::failed})
    if (core::to_string(st) == s) return st;
  return std::nullopt;
}

namespace {

ActionRecord action_to_record(const core::World& w, const core::Action& a, std::int64_t seq,
                              const std::vector<core::MissionSpec>& missions) {
  ActionRecord r;
  r.seq = seq;
  r.robot = a.robot.valid() ? w.robot(a.robot).name : "";
  r.type = a.type;
  r.from_place = a.from.valid() ? w.place(a.from).name : "";
  r.place = a.place.valid() ? w.place(a.place).name : "";
  r.object = a.object.valid() ? w.object(a.object).name : "";
  r.start_ms = a.start;
  r.duration_ms = a.duration;
  if (a.mission >= 0) {
    const auto m = static_cast<std::size_t>(a.mission);
    if (m >= missions.size())
      throw RecordError("action " + std::to_string(seq) + " refers to mission #" + std::to_string(a.mission) +
                        " of a request with " + std::to_string(missions.size()));
    r.mission = missions[m].id;
  }
  return r;
}

// Name -> index lookups against the world, throwing RecordError with the element that does not resolve.
struct Resolver {
  const core::World& w;
  std::unordered_map<std::string, std::int32_t> mission_index;

  core::RobotId robot(const std::string& name) const {
    if (auto r = w.find_robot(name)) return *r;
    throw RecordError("stored plan names robot '" + name + "', which the world does not have");
  }
  core::PlaceId place(const std::string& name) const {
    if (name.empty()) return {};
    if (auto p = w.find_place(name)) return *p;
    throw RecordError("stored plan names place '" + name + "', which the world does not have");
  }
  core::ObjectId object(const std::string& name) const {
    if (name.empty()) return {};
    if (auto o = w.find_object(name)) return *o;
    throw RecordError("stored plan names object '" + name + "', which the world does not have");
  }
  std::int32_t mission(const std::string& id) const {
    if (id.empty()) return -1;
    auto it = mission_index.find(id);
    if (it == mission_index.end()) throw RecordError("stored plan names mission '" + id + "', not in the request");
    return it->second;
  }
  core::Action action(const ActionRecord& r) const {
    core::Action a;
    a.robot = robot(r.robot);
    a.type = r.type;
    a.from = place(r.from_place);
    a.place = place(r.place);
    a.object = object(r.object);
    a.start = r.start_ms;
    a.duration = r.duration_ms;
    a.mission = mission(r.mission);
    return a;
  }
};

}  // namespace

PlanRecord to_record(const core::World& world, const core::Plan& plan, const std::vector<core::MissionSpec>& missions) {
  PlanRecord r;
  r.status = plan.status;
  for (std::size_t i = 0; i < plan.actions.size(); ++i)
    r.actions.push_back(action_to_record(world, plan.actions[i], static_cast<std::int64_t>(i), missions));
  for (std::size_t i = 0; i < plan.coarse.size(); ++i)
    r.coarse.push_back(action_to_record(world, plan.coarse[i], static_cast<std::int64_t>(i), missions));
  for (const auto& g : plan.groups) {
    auto& names = r.groups.emplace_back();
    for (auto robot : g) names.push_back(world.robot(robot).name);
  }
  for (const auto& m : missions) r.missions.push_back(m.id);
  r.assignment.assign(missions.size(), "");
  for (std::size_t m = 0; m < plan.assignment.size() && m < missions.size(); ++m)
    if (plan.assignment[m] >= 0)
      r.assignment[m] = world.robot(core::RobotId{static_cast<std::uint32_t>(plan.assignment[m])}).name;
  r.failures = plan.failures;
  r.stats = plan.stats;
  return r;
}

core::Plan to_plan(const core::World& world, const PlanRecord& record, const std::vector<core::MissionSpec>& missions) {
  Resolver res{world, {}};
  for (std::size_t i = 0; i < missions.size(); ++i)
    res.mission_index.emplace(missions[i].id, static_cast<std::int32_t>(i));
  core::Plan plan;
  plan.status = record.status;
  for (const auto& a : record.actions) plan.actions.push_back(res.action(a));
  for (const auto& a : record.coarse) plan.coarse.push_back(res.action(a));
  for (const auto& g : record.groups) {
    auto& ids = plan.groups.emplace_back();
    for (const auto& name : g) ids.push_back(res.robot(name));
  }
  plan.assignment.assign(missions.size(), -1);
  for (std::size_t i = 0; i < record.missions.size() && i < record.assignment.size(); ++i) {
    if (record.assignment[i].empty()) continue;
    const auto m = res.mission(record.missions[i]);
    plan.assignment[static_cast<std::size_t>(m)] = static_cast<std::int32_t>(res.robot(record.assignment[i]).v);
  }
  plan.failures = record.failures;
  plan.stats = record.stats;
  return plan;
}

}  // namespace fleetd::storage
