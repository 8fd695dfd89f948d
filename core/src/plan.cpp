#include <fleetd/core/plan.hpp>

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

}  // namespace fleetd::core
