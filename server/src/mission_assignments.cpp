#include "mission_assignments.hpp"

namespace fleetd::server {

std::optional<std::string> MissionAssignments::robot_of(const std::string& mission) {
  std::lock_guard lock(mu_);
  refresh();
  auto it = robot_.find(mission);
  if (it == robot_.end()) return std::nullopt;
  return it->second;
}

void MissionAssignments::refresh() {
  auto newest = store_.list_plans(1, 0);
  if (newest.plans.empty() || newest.plans.front().id <= seen_) return;
  const auto last = newest.plans.front().id;
  for (auto id = seen_ ? seen_ + 1 : last; id <= last; ++id) {
    auto plan = store_.get_plan(id);
    if (!plan) continue;
    for (std::size_t i = 0; i < plan->missions.size(); ++i) {
      const bool given = i < plan->assignment.size() && !plan->assignment[i].empty();
      if (given) {
        robot_[plan->missions[i]] = plan->assignment[i];
      } else {
        robot_.erase(plan->missions[i]);  // this plan could not give it a robot
      }
    }
  }
  seen_ = last;
}

}  // namespace fleetd::server
