// The planner's tuning constants, in one place with what each one means: the size rules that choose an
// exact or a cheaper method, the fixed search budgets, and the thresholds of parallel work. They are what
// one changes to trade plan quality for planning time, so they are read together here rather than next to
// the code that uses them. Internal to core.
//
// Not here: the per-call budgets a caller may set (one robot's expansions, a group's expansions, the
// large-map weight and budgets, the deadline) are options, in SearchLimits (fine.hpp) and PlanOptions
// (planner.hpp). Implementation sentinels (kInf, the start-hold tags) stay in their files.
#pragma once

#include <cstddef>

namespace fleetd::core::planning::tuning {

// ---- Allocation (pipeline.cpp)
/// Exact leaf distances for allocation (a Dijkstra per source and robot class) while sources x places x
/// classes is at most this; above it straight-line estimates, with connected components for reachability.
inline constexpr std::size_t kAllocationExactDistances = 400'000;
/// The exhaustive allocation (every assignment and order) runs when tasks! x robots^tasks is at most this.
inline constexpr double kAllocationExhaustiveCombos = 60'000;
/// Allocations kept by the exhaustive search, best first: the others are the improvement phase's alternatives.
/// Sixteen, not eight: the best plans' allocations often rank past the eighth by time alone (robots that
/// meet less take longer alone; seed 1078 of the smallest quality class: eight assignments are faster alone
/// than one that plans with no wait, 94.9 s, where the eight kept gave 119.3 s).
inline constexpr std::size_t kBest = 16;
/// Task timings the local search after the greedy allocation may make: its deterministic budget.
inline constexpr std::size_t kMoveBudget = 3'000'000;

// ---- Coarse planning (pipeline.cpp)
/// Worlds with more places than this get the ALT landmark bound for the coarse A* (on grids the straight
/// line opens the whole rectangle between start and goal).
inline constexpr std::size_t kLandmarkPlaces = 3000;
/// Landmarks of that bound: the corners and edge midpoints of the map (build_landmarks lists that many).
inline constexpr std::size_t kLandmarks = 8;
/// Robots x places from which the coarse routes (and the landmark searches) are worth a thread hand-off.
inline constexpr std::size_t kParallelCoarse = 1'000'000;
/// Chunks the robots without an exclusive object are split into for parallel coarse routes.
inline constexpr std::size_t kChunks = 4;

// ---- Fine planning: the group search (group_search.cpp)
/// Groups up to this many robots get conflict-based search as the fallback and up to
/// kRoundsPerRobot x robots + kRoundsExtra prioritised rounds; larger ones the local repair and rounds with
/// drops instead.
inline constexpr std::size_t kCbsMaxRobots = 16;
/// CBS stops after this many constraint-tree nodes.
inline constexpr std::size_t kCbsMaxNodes = 4000;
/// Priority repair on groups up to kCbsMaxRobots: prioritised rounds per robot of the group, plus kRoundsExtra.
inline constexpr std::size_t kRoundsPerRobot = 2;
inline constexpr std::size_t kRoundsExtra = 2;
/// Prioritised rounds of a larger group (the local repair mends within a round, a new round costs a whole one).
inline constexpr std::size_t kLargeGroupRounds = 2;
/// Prioritised rounds of an improvement candidate (SearchLimits::quick): one that is hard to plan is dropped.
inline constexpr std::size_t kQuickRounds = 2;
/// One local repair, all its searches together: past it the round fails (it costs a round at most).
inline constexpr std::size_t kRepairExpansions = 60'000;
/// The expansions of each single search inside a local repair.
inline constexpr std::size_t kRepairSearchExpansions = 20'000;
/// A repair attempt with more blockers than this is skipped.
inline constexpr std::size_t kRepairMaxBlockers = 16;
/// A blocker that finds no route again is itself repaired, this many levels deep.
inline constexpr int kRepairDepth = 1;
/// The near blockers (first level): robots with intervals within this many moves of the failing robot's
/// start, beginning before its t0 + kRepairNearHorizon x its quickest move out.
inline constexpr int kRepairNearRadius = 2;
inline constexpr int kRepairNearHorizon = 4;
/// The wide blockers (second level): as the near ones with this radius and horizon, and also every robot
/// parked for ever on its coarse route.
inline constexpr int kRepairWideRadius = 3;
inline constexpr int kRepairWideHorizon = 12;

// ---- Fine planning: one robot's search (fine.cpp)
/// A search checks PlanOptions::cancel every this many expansions (a power of two: it is a mask).
inline constexpr std::size_t kCancelCheckEvery = 1024;
static_assert((kCancelCheckEvery & (kCancelCheckEvery - 1)) == 0);

// ---- The pipeline around the fine plans (pipeline.cpp)
/// Leaves x robots of the fine searches of one merge round from which the groups are planned on the pool
/// (handing sub-millisecond searches to other threads costs more than it saves on a loaded machine).
inline constexpr std::size_t kParallelEffort = 4096;

// ---- The anytime improvement (solve_anytime, pipeline.cpp)
/// Robots x leaves up to which the improvement phase runs.
inline constexpr std::size_t kImproveSize = 40'000;
/// Shuffled priority orders tried per ring of extra room.
inline constexpr int kSeedsPerRing = 3;
/// The first allocation's candidates together (and each large-neighbourhood start), at most this x the first
/// plan's fine expansions ...
inline constexpr std::size_t kImproveEffort = 40;
/// ... counted as at least this many, so a cheap first plan still leaves the candidates some room.
inline constexpr std::size_t kImproveEffortFloor = 2'000;
/// The other allocations' candidates, each allocation's together at most this x the same (their CBS
/// candidates are what spends it; 40 or 10 give the same p90, max and count over 1.25 x the bound on 2,287
/// instances of the smallest quality class, 2.5 does not: seed 253 at 1.302 x its bound, not 1.170 x).
inline constexpr std::size_t kAlternativeEffort = 10;
/// The large-neighbourhood search on the kept plan's candidate (SearchLimits::neighbourhood_rounds): rounds
/// per group, and the most robots planned again in one round besides the one that finishes last.
inline constexpr std::size_t kNeighbourhoodRounds = 96;
inline constexpr std::size_t kNeighbourhoodMaxOthers = 3;
/// The candidates that get them: the best (by makespan, then total) of each allocation tried, the kept
/// plan's first. Every allocation's, since where the rounds end is not where they start (seed 1938 of the
/// smallest quality class: the rounds on the three best candidates end at 84.6 s, on another's at 73.0 s).
inline constexpr std::size_t kNeighbourhoodCandidates = kBest;
/// A plan within 1 / kNearBound of the true lower bound is at the bound: the improvement stops there.
inline constexpr int kNearBound = 1000;

// ---- The problem's lower bound (bounds.cpp)
/// Exact shortest routes per robot class while robots x places is at most this ...
inline constexpr std::size_t kBoundExactRobotsPlaces = 1'000'000;
/// ... and sources x places x classes at most this; else the scaled straight line and landmarks.
inline constexpr std::size_t kBoundExactSources = 2'000'000;
/// The max-flow bound (c) runs on up to this many task x robot pairs.
inline constexpr std::size_t kBoundFlowPairs = 20'000;
/// The exact fleet bound (every assignment and order) runs when tasks! x robots^tasks is at most this.
inline constexpr double kBoundExhaustiveCombos = 60'000;

}  // namespace fleetd::core::planning::tuning
