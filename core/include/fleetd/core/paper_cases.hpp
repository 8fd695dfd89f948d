// The seed paper's delivery experiments (Table 4): a case places 2-4 robots and 3 objects on corridor IDs
// (SSLL: area SS, leaf LL) of the 6 x 6 world and delivers each object to a target corridor.
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/world.hpp>

#include <string>
#include <vector>

namespace fleetd::core {

struct PaperCase {
  int case_no = 0;
  int instance = 0;
  std::vector<int> robots;   // corridor IDs, robot1..robotN
  std::vector<int> objects;  // corridor IDs of object1..3 (water, drink, coffee in Case 2 instance 1)
  std::vector<int> targets;  // corridor IDs, one per object
};

/// "corridor3405" for 3405. Throws std::invalid_argument for an ID outside the 6 x 6 world.
[[nodiscard]] std::string paper_corridor(int id);
/// The paper world (places, connections, chargers) with the case's robots and objects.
[[nodiscard]] WorldSpec paper_case_world(const PaperCase& c);
/// One delivery mission per object: `deliver-<object>`.
[[nodiscard]] std::vector<MissionSpec> paper_case_missions(const PaperCase& c);

}  // namespace fleetd::core
