#include <fleetd/core/plan.hpp>

#include <algorithm>
#include <vector>

namespace fleetd::core {

std::string_view to_string(ActionType t) {
  switch (t) {
    case ActionType::goto_place: return "goto_place";
    case ActionType::pick_up: return "pick_up";
    case ActionType::drop_off: return "drop_off";
    case ActionType::charge: return "charge";
    case ActionType::surveil: return "surveil";
    case ActionType::meet: return "meet";
    case ActionType::guide: return "guide";
    case ActionType::visit: return "visit";
    case ActionType::move: return "move";
    case ActionType::move_same: return "move_same";
    case ActionType::take: return "take";
    case ActionType::give: return "give";
    case ActionType::complete: return "complete";
  }
  return "goto_place";
}

bool is_move(ActionType t) {
  return t == ActionType::goto_place || t == ActionType::move || t == ActionType::move_same;
}

std::string_view to_string(PlanStatus s) {
  switch (s) {
    case PlanStatus::complete: return "complete";
    case PlanStatus::partial: return "partial";
    case PlanStatus::failed: return "failed";
  }
  return "failed";
}

bool by_start_then_robot(const Action& a, const Action& b) {
  if (a.start != b.start) return a.start < b.start;
  return a.robot < b.robot;
}

void summarise_merged(Plan& p, const PlanStats& base) {
  p.stats = base;
  p.stats.makespan = 0;
  p.stats.total_duration = 0;
  std::vector<Millis> finish;  // by robot id (0 for a robot with no action)
  for (const auto& a : p.actions) {
    p.stats.makespan = std::max(p.stats.makespan, a.end());
    if (a.robot.v >= finish.size()) finish.resize(a.robot.v + 1, 0);
    finish[a.robot.v] = std::max(finish[a.robot.v], a.end());
  }
  for (auto t : finish) p.stats.total_duration += t;
  std::size_t planned_missions = 0;
  for (auto a : p.assignment) planned_missions += a >= 0 ? 1 : 0;
  p.status = p.failures.empty()     ? PlanStatus::complete
             : planned_missions > 0 ? PlanStatus::partial
                                    : PlanStatus::failed;
}

}  // namespace fleetd::core
