// The robot each mission was given: what GET /api/v1/missions shows as `assigned_robot`. The store keeps a
// plan's assignment (PlanRecord::missions / assignment); this reads each plan once, newest first from the
// first plan it sees in this run of fleetd, so a mission planned before a restart (in an older plan) shows
// null until a plan of this run names it.
#pragma once

#include <fleetd/storage/store.hpp>

#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>

namespace fleetd::server {

class MissionAssignments {
 public:
  explicit MissionAssignments(storage::Store& store) : store_(store) {}
  /// The robot the newest plan with `mission` gave it; none when it failed there or no plan had it.
  [[nodiscard]] std::optional<std::string> robot_of(const std::string& mission);

 private:
  void refresh();  // reads the plans newer than seen_ (with mu_ held)
  storage::Store& store_;
  std::mutex mu_;
  std::int64_t seen_ = 0;
  std::unordered_map<std::string, std::string> robot_;
};

}  // namespace fleetd::server
