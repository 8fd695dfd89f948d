// World generators: the seed paper's 6 x 6 experimental world (paper/WORLD.md, read off the paper's plans),
// its scenarios (intersection, charging, the Case 2 delivery), and seeded grid worlds for tests and benchmarks.
// Pure functions of their arguments: the same parameters and seed give the same WorldSpec on every platform
// (std::mt19937_64 is fully specified; the distributions are written out here, not taken from the library).
#pragma once

#include <fleetd/core/mission.hpp>
#include <fleetd/core/world.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace fleetd::core {

/// Geometry of the paper world. Positions are metres with x growing EAST and y growing SOUTH (rows of the
/// grid go down the page, as in the paper's figures): area1's centre is (0, 0), area6's (50.1, 0),
/// area36's (50.1, 50.1). Arms are kPaperArm from their centre, so neighbouring arms are kPaperArm apart.
inline constexpr double kPaperSpacing = 10.02;  // between area centres
inline constexpr double kPaperArm = 3.34;       // every connection; 3.340 s at 1 m/s (Listing 8)
inline constexpr int kPaperSide = 6;

/// Leaf name of the paper's scheme: corridor + area + two-digit leaf ("corridor3405", "corridor403").
[[nodiscard]] std::string paper_leaf(int area, int leaf);

/// The paper's world with Case 2 instance 1's robots and objects (robot1 corridor3003, robot2 corridor203,
/// robot3 corridor802; water corridor2001, drink corridor3302, coffee corridor604) and both chargers.
[[nodiscard]] WorldSpec paper_world();
/// The paper world with robot1 at corridor504 and robot2 at corridor505, the chargers, no boxes (Fig. 12-13).
[[nodiscard]] WorldSpec intersection_world();
/// The paper world with robot1 at corridor203 and robot2 at corridor904, the chargers only (Fig. 14-15).
[[nodiscard]] WorldSpec charging_world();

/// Parameters of a generated grid world. Each stem is a hub leaf with arms; an arm toward a neighbouring
/// stem connects to that stem's facing arm (or hub, when the stem has no arm on that side).
struct GridParams {
  int stems_x = 6;          // stems per row (>= 1)
  int stems_y = 6;          // rows (>= 1)
  int leaves_per_stem = 5;  // 1..99: hub, then arms E, S, W, N, then extra dead-end arms on the diagonals
  int robots = 2;           // on distinct random leaves (<= leaves)
  int objects = 3;          // boxes on distinct random leaves
  int chargers = 1;         // each used from one leaf (distinct leaves), placed in that leaf's stem
  std::uint64_t seed = 1;
  /// Probability that a link between neighbouring stems that is not needed for connectivity is left out,
  /// which turns both arms into dead ends. The stems always stay connected (a random spanning tree is kept).
  double dead_end_ratio = 0.0;
  /// Fraction of stems that are narrow corridors: one line of leaves west to east (type "narrow"),
  /// so robots cannot pass each other inside them.
  double narrow_ratio = 0.0;
  double distance = kPaperArm;  // metres, every connection
  double speed_min = 1.0;       // robot speeds are drawn uniformly in [speed_min, speed_max], to 0.01 m/s
  double speed_max = 1.0;
  /// The first `restricted_robots` robots may go through "corridor" leaves only (not "narrow" ones).
  int restricted_robots = 0;
  std::string name;  // empty = "grid-<x>x<y>-l<leaves>-s<seed>"
};

/// Throws std::invalid_argument when the parameters are out of range (more robots than leaves, ...).
[[nodiscard]] WorldSpec grid_world(const GridParams& params);
/// Seeded random grid parameters for plan-quality benchmarks (`fleet-bench quality`): a side in
/// [min_side, max_side] each way, 1..max_robots robots, 1..max_boxes boxes (both at most a third of the
/// leaves), 3-5 leaves a stem, up to 30 % dead ends and 20 % narrow stems, speeds 0.5-1.5 m/s, no chargers.
[[nodiscard]] GridParams random_grid_params(std::uint64_t seed, int min_side, int max_side, int max_robots,
                                            int max_boxes);

/// One delivery per box of a grid world (its objects of class "box", in order), each to a leaf drawn with
/// `seed`: the missions of `fleet-bench scale` and of the large-grid planner tests. Ids are "d-<box>".
[[nodiscard]] std::vector<MissionSpec> grid_deliveries(const World& world, std::uint64_t seed);

}  // namespace fleetd::core
