// Fine planning over leaf places: safe-interval path planning (SIPP, Phillips & Likhachev 2011) for one
// robot through a sequence of stages, with the occupancy semantics of DESIGN.md (plan_robot, fine.cpp);
// prioritised planning over a group with priority repair, and conflict-based search (CBS, Sharon et al.
// 2015) with SIPP as its low level as the complete-in-practice fallback (plan_group, group_search.cpp).
// The fixed budgets and size rules are in tuning.hpp. Internal to core.
#pragma once

#include <fleetd/core/clock.hpp>
#include <fleetd/core/mission.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/world.hpp>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace fleetd::core::planning {

/// A half-open time interval [from, to) in ms; `who` is the robot (or -1 for fixed reservations).
struct Interval {
  Millis from = 0;
  Millis to = 0;
  std::int32_t who = -1;
};

/// The leaves of a sub-map with local indices and a compact adjacency, built once per fine problem.
struct FineGraph {
  std::vector<PlaceId> places;            // local -> world
  std::vector<std::int32_t> local;        // world -> local (-1 outside the sub-map)
  std::vector<std::uint32_t> edge_begin;  // CSR offsets, size n+1
  std::vector<std::uint32_t> edge_to;     // local target
  std::vector<double> edge_distance;      // metres
  double straight_line_scale = 1.0;       // min over edges of distance / straight line (<= 1)
  FineGraph(const World& w, const std::vector<PlaceId>& leaves);
  [[nodiscard]] std::size_t size() const { return places.size(); }
};

/// One stage of a robot's job: reach one of `spots`, then do `action` there for `duration`.
struct Stage {
  std::vector<Spot> spots;
  ActionType action = ActionType::visit;
  Millis duration = 0;
  std::int32_t mission = -1;
  bool exclusive_object = false;   // the object (a charger) is used by one robot at a time
  bool completes_mission = false;  // emit the mission-complete marker after it
  bool park_here = false;          // a goto: when it is the last stage, the robot parks at one of the spots
};

/// What one robot must do in a fine problem.
struct Job {
  RobotId robot;
  PlaceId start;
  Millis t0 = 0;
  std::vector<Stage> stages;   // the robot parks afterwards wherever it can stay for ever
  std::vector<PlaceId> route;  // its best route alone (from the coarse level), to keep others from parking on it
};

/// Places that other robots of the group must cross: a robot should not park on them for ever.
struct ParkingAdvice {
  const std::vector<std::uint32_t>* transit = nullptr;  // per local place: how many routes cross it
  std::vector<std::uint32_t> own;                       // this robot's route (local places), sorted
  const std::vector<std::uint32_t>* goals = nullptr;    // per local place: how many stage spots it is
  std::vector<std::uint32_t> own_goals;                 // this robot's stage spots, sorted
  [[nodiscard]] std::uint32_t own_count(std::uint32_t p) const {
    auto [a, b] = std::equal_range(own.begin(), own.end(), p);
    return static_cast<std::uint32_t>(b - a);
  }
  /// Is p a place where another robot still has a stage to do?
  [[nodiscard]] bool blocks_goal(std::uint32_t p) const {
    if (!goals) return false;
    auto [a, b] = std::equal_range(own_goals.begin(), own_goals.end(), p);
    return (*goals)[p] > static_cast<std::uint32_t>(b - a);
  }
};

/// Occupancy of places (by local index) and exclusive use of objects, as sorted interval lists.
struct Reservations {
  std::vector<std::vector<Interval>> place;   // by local place
  std::vector<std::vector<Interval>> object;  // by world object index
  void reset(std::size_t places, std::size_t objects) {
    place.assign(places, {});
    object.assign(objects, {});
  }
};
void insert_sorted(std::vector<Interval>& v, Interval i);

/// A robot's planned route: its actions and the intervals it occupies.
struct RobotPath {
  std::vector<Action> actions;
  std::vector<std::pair<std::uint32_t, Interval>> occupancy;  // (local place, interval incl. epsilon)
  std::vector<std::pair<std::uint32_t, Interval>> uses;       // (object index, interval)
  Millis finish = 0;                                          // end of its last action
  Millis alone = 0;  // its best time alone in this sub-map (the heuristic at the start)
};

struct SearchLimits {
  Millis epsilon = 1;
  std::size_t max_expansions = 200'000;
  /// Sub-maps up to this many leaves get the exact heuristic (a backward Dijkstra per stage); larger ones
  /// a straight-line bound computed on demand, which keeps 1,000-robot plans from paying O(leaves) each.
  std::size_t exact_heuristic_leaves = 3000;
  /// On those large sub-maps the search is weighted A* (f = g + w h): a robot held up by others pushes on
  /// toward its goal instead of flooding its corridor with every equally late alternative. Exact-heuristic
  /// (small) sub-maps keep w = 1, so the paper's cases stay optimal per robot.
  double large_map_weight = 2.0;
  /// Large sub-maps: once a robot could stay for ever somewhere that other robots' routes cross, it looks
  /// this many more expansions for a place nobody crosses, then parks at the first place it found. (Small
  /// sub-maps search on until none is left, then plan again without the advice.)
  std::size_t large_map_park_budget = 256;
  /// Large sub-maps: a search bound tighter than max_expansions (a robot boxed in by the others' plans is
  /// only found out by exhausting its space-time, which costs 100k+ expansions where a route takes < 10k);
  /// a robot that hits it goes to the local repair like one that has no route.
  std::size_t large_map_expansions = 30'000;
  /// An improvement candidate: two prioritised rounds at most, no CBS, no drops (a candidate that is hard
  /// to plan is dropped, the kept plan stays).
  bool quick = false;
  /// An improvement candidate: on groups of up to tuning::kCbsMaxRobots, conflict-based search (its tree
  /// ordered by the latest finish, then the total) before any prioritised round (which keeps the first plan
  /// its order gives, where a robot may wait long for one planned before it).
  bool cbs_first = false;
  /// Non-zero: the priority order (longest work first) is shuffled with this seed (improvement phase).
  std::uint64_t order_seed = 0;
  /// An improvement candidate: after the group has a plan, this many large-neighbourhood rounds (MAPF-LNS
  /// style: the robot that finishes last and those in its way are planned again, in another order, against
  /// the others' paths; a round is kept when the group ends sooner, or as soon with less total time).
  std::size_t neighbourhood_rounds = 0;
  std::uint64_t neighbourhood_seed = 1;  // picks the neighbourhoods and their orders
  /// May a robot give up its missions so that the rest of the group plans (the last resort)?
  bool allow_drops = true;
  /// Per group: past this many expansions, prioritised rounds and CBS stop (PlanOptions::group_expansions).
  std::size_t group_expansions = 4'000'000;
  /// Wall-clock end of the whole solve (PlanOptions::deadline_ms), on `clock`; past it, groups stop and fail.
  /// A last guard: the budgets above bound the search first.
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  const Clock* clock = &system_clock();
  const std::atomic<bool>* cancel = nullptr;  // PlanOptions::cancel
  [[nodiscard]] bool cancelled() const { return cancel && cancel->load(std::memory_order_relaxed); }
  [[nodiscard]] bool expired() const {
    return cancelled() || (deadline != std::chrono::steady_clock::time_point::max() && clock->steady_now() > deadline);
  }
};

/// SIPP for one robot. `base` are the reservations of everyone else; `extra` (may be null) are CBS
/// constraints that apply to this robot only. Returns nothing when no route exists within the limits.
[[nodiscard]] std::optional<RobotPath> plan_robot(const World& w, const FineGraph& g, const Job& job,
                                                  const Reservations& base, const Reservations* extra,
                                                  const SearchLimits& limits, std::size_t& expansions,
                                                  const ParkingAdvice* parking = nullptr);

/// A group's fine problem and its solution.
struct GroupResult {
  bool ok = false;
  std::vector<RobotPath> paths;  // same order as jobs
  std::vector<char> dropped;     // per job: it gave up its missions (planned idle) to let the group plan
  std::string reason;
  FailureCause cause = FailureCause::no_route;  // when !ok: deadline if the deadline (or a cancel) stopped it
  std::size_t expansions = 0;
};

/// Plans every job of a group conflict-free against `fixed`: prioritised planning with priority repair,
/// then CBS (the order of strategies: GroupSearch::search in group_search.cpp). Deterministic for given inputs.
/// `estimate` (one per job, may be empty) orders the robots: the longest work is planned first.
[[nodiscard]] GroupResult plan_group(const World& w, const FineGraph& g, const std::vector<Job>& jobs,
                                     const std::vector<Millis>& estimate, const Reservations& fixed,
                                     const SearchLimits& limits);

/// Adds a path's occupancy and object use to reservations (local place indices of `g`).
void reserve(Reservations& r, const RobotPath& p, std::int32_t who);
/// Takes back what reserve() added for `who`.
void unreserve(Reservations& r, const RobotPath& p, std::int32_t who);

}  // namespace fleetd::core::planning
