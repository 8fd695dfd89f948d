// A group's fine problem (plan_group, fine.hpp): a cascade of strategies over plan_robot (fine.cpp), each
// a named step of GroupSearch. Prioritised planning with priority repair first, the local repair inside
// its rounds on large groups, conflict-based search (CBS, Sharon et al. 2015) for small groups, and rounds
// in which a robot may give up its missions last. GroupSearch::search() lists them in order.
#include "fine.hpp"
#include "tuning.hpp"

#include <algorithm>
#include <limits>
#include <memory>
#include <queue>
#include <random>
#include <type_traits>

namespace fleetd::core::planning {

namespace {

constexpr Millis kInf = std::numeric_limits<Millis>::max() / 2;
constexpr std::int32_t kStartHold = -1000;  // who-tags of start holds: kStartHold - job index

struct Conflict {
  bool found = false;
  bool on_object = false;
  std::uint32_t index = 0;      // place (local) or object
  std::int32_t a = -1, b = -1;  // job indices
  Interval ia, ib;
  Millis when = kInf;
};

/// The earliest overlap of two different robots' intervals on one place or one exclusive object. `paths`:
/// RobotPaths, or pointers to them (a CBS node's).
template <class Paths>
Conflict first_conflict(const Paths& paths, std::size_t places, std::size_t objects) {
  const auto path = [&](std::size_t r) -> const RobotPath& {
    if constexpr (std::is_same_v<typename Paths::value_type, RobotPath>) {
      return paths[r];
    } else {
      return *paths[r];
    }
  };
  Conflict best;
  auto scan = [&](std::vector<std::vector<Interval>>& lists, bool obj) {
    for (std::uint32_t i = 0; i < lists.size(); ++i) {
      auto& v = lists[i];
      if (v.size() < 2) continue;
      std::sort(v.begin(), v.end(), [](const Interval& x, const Interval& y) {
        return x.from != y.from ? x.from < y.from : x.who < y.who;
      });
      Interval reach = v[0];
      for (std::size_t k = 1; k < v.size(); ++k) {
        if (v[k].from < reach.to && v[k].who != reach.who) {
          Millis when = v[k].from;
          if (when < best.when) best = {true, obj, i, reach.who, v[k].who, reach, v[k], when};
          break;
        }
        if (v[k].to > reach.to) reach = v[k];
      }
    }
  };
  std::vector<std::vector<Interval>> pl(places), ob(objects);
  for (std::size_t r = 0; r < paths.size(); ++r) {
    for (auto [p, iv] : path(r).occupancy) pl[p].push_back({iv.from, iv.to, static_cast<std::int32_t>(r)});
    for (auto [o, iv] : path(r).uses) ob[o].push_back({iv.from, iv.to, static_cast<std::int32_t>(r)});
  }
  scan(pl, false);
  scan(ob, true);
  return best;
}

Millis cost_of(const std::vector<RobotPath>& paths) {
  Millis c = 0;
  for (const auto& p : paths) c += p.finish;
  return c;
}

Millis span_of(const std::vector<RobotPath>& paths) {
  Millis c = 0;
  for (const auto& p : paths) c = std::max(c, p.finish);
  return c;
}

struct Constraint {
  std::int32_t robot;
  bool on_object;
  std::uint32_t index;
  Interval iv;
};

/// A node of the constraint tree. It keeps only what it adds to its parent (one constraint, one robot's
/// path); the rest is its ancestors'. On a corridor where two robots must pass, CBS goes thousands of nodes
/// deep, one constraint a level: copying every constraint and path into every node made that quadratic in
/// memory (2 robots on 4 x 3 stems of one leaf each took 4.4 s, most of it page faults).
struct CtNode {
  std::int64_t parent = -1;  // the root has none, and no constraint
  Constraint constraint{};
  std::vector<std::shared_ptr<const RobotPath>> paths;  // shared with the parent but for the robot planned again
  Millis cost = 0;
  Millis span = 0;  // the latest finish
};

/// Robot `robot`'s constraints at a new child of tree[parent] that adds `added`, in the order they were
/// added from the root.
Reservations constraints_for(std::int32_t robot, const std::vector<CtNode>& tree, std::int64_t parent,
                             const Constraint& added, std::size_t places, std::size_t objects) {
  std::vector<const Constraint*> chain{&added};
  for (auto n = parent; n > 0; n = tree[static_cast<std::size_t>(n)].parent)
    chain.push_back(&tree[static_cast<std::size_t>(n)].constraint);
  Reservations r;
  r.reset(places, objects);
  for (auto it = chain.rbegin(); it != chain.rend(); ++it)
    if (const auto& c = **it; c.robot == robot) insert_sorted(c.on_object ? r.object[c.index] : r.place[c.index], c.iv);
  return r;
}

/// One group's search. Every strategy adds its expansions to out_ and leaves its result there; the state
/// of the prioritised rounds (order_, the current round's reservations, paths and positions, the repair's
/// journal) is shared by the strategies that run rounds, so the priority order one strategy repaired is
/// where the next one starts.
class GroupSearch {
 public:
  GroupSearch(const World& w, const FineGraph& g, const std::vector<Job>& jobs, const std::vector<Millis>& estimate,
              const Reservations& fixed, const SearchLimits& limits);
  GroupResult run() && {
    search();
    if (out_.ok && limits_.neighbourhood_rounds > 0) improve_by_neighbourhoods();
    return std::move(out_);
  }

 private:
  // The cascade, and its strategies in the order it tries them.
  void search();
  bool prioritised(bool hold_starts);
  bool prioritised_with_drops(bool hold_starts);
  std::optional<std::vector<RobotPath>> each_alone();
  bool conflict_based_search(std::vector<RobotPath> alone);
  void stopped_by_deadline();

  // After a plan (improvement candidates): large-neighbourhood rounds.
  void improve_by_neighbourhoods();
  [[nodiscard]] std::vector<std::size_t> in_the_way(std::size_t r, const RobotPath& alone) const;

  // Before the first round: where routes and goals are, the priority order, the quickest moves out.
  void count_routes_and_goals();
  [[nodiscard]] std::uint32_t crossed(std::size_t i) const;
  void order_by_priority(const std::vector<Millis>& estimate);
  void find_quickest_moves_out();

  // The steps of a prioritised round.
  void reserve_fixed_only();
  [[nodiscard]] bool stop() const;
  void hold(std::size_t i, bool hold_starts);
  void unhold(std::size_t i);
  std::optional<RobotPath> plan_one(std::size_t i, bool hold_starts, bool drop, const SearchLimits& lim);
  std::size_t round(bool hold_starts, bool drop);
  void succeed();

  // The local repair inside a round (large groups).
  [[nodiscard]] std::vector<std::size_t> blockers(std::size_t i, int level) const;
  void take_back(std::size_t j, bool hold_starts);
  void roll_back(std::size_t mark);
  bool repair(std::size_t i, std::int32_t pos, bool hold_starts, bool drop, int depth);
  bool place(std::size_t j, std::int32_t at, bool hold_starts, bool drop, int depth);
  bool plan_blockers(const std::vector<std::size_t>& bs, const std::vector<std::int32_t>& at, bool hold_starts,
                     bool drop, int depth);

  const World& w_;
  const FineGraph& g_;
  const std::vector<Job>& jobs_;
  const Reservations& fixed_;
  const SearchLimits& limits_;
  const std::size_t m_;
  // above exact_heuristic_leaves: the large-map search (SearchLimits), parking advice with goals
  const bool large_map_;
  // above kCbsMaxRobots: rounds with drops instead of CBS
  const bool large_group_;
  SearchLimits round_limits_;   // a prioritised round's searches (tighter on large sub-maps)
  SearchLimits repair_limits_;  // each search of a local repair
  // Where the robots' routes alone go: parking there for ever would block a robot planned later, and a
  // robot standing on other robots' routes is planned early so that it leaves before they come.
  std::vector<std::uint32_t> transit_;
  // large sub-maps: per place, how many stage spots (of any robot) it is, for the parking fallback
  std::vector<std::uint32_t> goals_;
  std::vector<std::size_t> order_;  // the priority order, repaired by the rounds
  // per robot: its quickest move out of its start (kForever: none), for the start holds
  std::vector<Millis> quickest_;

  // The current round.
  Reservations res_;
  std::vector<RobotPath> paths_;
  std::vector<std::int32_t> position_;  // in the current round, -1 while not planned
  // Every change a repair makes to a planned robot, so that a failed attempt puts back exactly what was.
  struct Saved {
    std::size_t j;
    RobotPath path;
    char dropped;
    std::int32_t pos;
  };
  std::vector<Saved> journal_;
  std::size_t repair_stop_ = 0;  // out_.expansions past which a repair gives up (it costs a round at most)

  GroupResult out_;
};

GroupSearch::GroupSearch(const World& w, const FineGraph& g, const std::vector<Job>& jobs,
                         const std::vector<Millis>& estimate, const Reservations& fixed, const SearchLimits& limits)
    : w_(w), g_(g), jobs_(jobs), fixed_(fixed), limits_(limits), m_(jobs.size()),
      large_map_(g.size() > limits.exact_heuristic_leaves), large_group_(jobs.size() > tuning::kCbsMaxRobots),
      round_limits_(limits), repair_limits_(limits), position_(jobs.size(), -1) {
  count_routes_and_goals();
  order_by_priority(estimate);
  if (large_map_) round_limits_.max_expansions = std::min(limits.max_expansions, limits.large_map_expansions);
  repair_limits_.max_expansions = std::min<std::size_t>(limits.max_expansions, tuning::kRepairSearchExpansions);
  find_quickest_moves_out();
}

// The strategies in the order they are tried: each one runs only when those before it found no plan, and
// past the deadline (or a cancel) none runs any more and the reason says so. Giving up missions comes last.
void GroupSearch::search() {
  // An improvement candidate's CBS first (small groups): if it finds nothing within its node budget, the
  // candidate's quick rounds below still run.
  if (limits_.cbs_first && !large_group_) {
    auto alone = each_alone();
    if (!alone) return;
    if (conflict_based_search(std::move(*alone))) return;
    if (limits_.expired()) return stopped_by_deadline();
  }
  // Prioritised planning with priority repair: plain rounds first (robots pass each other).
  if (prioritised(false)) return;
  if (limits_.expired()) return stopped_by_deadline();
  // An improvement candidate: two prioritised rounds at most, no CBS, no drops (a candidate that is hard
  // to plan is dropped, the kept plan stays).
  if (limits_.quick) {
    out_.reason = "an improvement candidate: prioritised planning found no plan";
    return;
  }
  // Large groups get no CBS (it is used up to kCbsMaxRobots): the rounds with drops come next, so that
  // one hard robot does not fail the group.
  if (large_group_) {
    if (prioritised_with_drops(false) || prioritised_with_drops(true)) return;
    if (limits_.expired()) return stopped_by_deadline();
  }
  // Each robot alone: who cannot reach its goals at all fails the group with a precise reason.
  auto alone = each_alone();
  if (!alone) return;
  if (large_group_) {
    out_.reason = "no conflict-free plan found by prioritised planning for a group of " + std::to_string(m_) +
                  " robots (conflict-based search is used up to " + std::to_string(tuning::kCbsMaxRobots) + ")";
    return;
  }
  // CBS from the robots' paths alone: it finds the plans where one robot has to step aside for another.
  if (conflict_based_search(std::move(*alone))) return;
  if (limits_.expired()) return stopped_by_deadline();
  // Then rounds with every unplanned robot's start held for ever (more robust, but it trades passing for
  // detours, so it comes after plain rounds), and last the rounds with drops.
  if (prioritised(true) || prioritised_with_drops(false) || prioritised_with_drops(true)) return;
  if (limits_.expired()) return stopped_by_deadline();
  out_.reason = "no conflict-free plan for robots";
  for (const auto& j : jobs_) out_.reason += " " + w_.robot(j.robot).name;
  out_.reason += " within the search limits";
}

// Rounds with priority repair: the robot that failed moves to the front, a bounded number of times.
bool GroupSearch::prioritised(bool hold_starts) {
  const std::size_t attempts = limits_.quick                 ? tuning::kQuickRounds
                               : m_ <= tuning::kCbsMaxRobots ? tuning::kRoundsPerRobot * m_ + tuning::kRoundsExtra
                                                             : tuning::kLargeGroupRounds;
  std::vector<char> failed_first(m_, 0);
  for (std::size_t attempt = 0; attempt < attempts; ++attempt) {
    auto k = round(hold_starts, false);
    if (k == m_) {
      succeed();
      return true;
    }
    if (stop()) return false;
    // first in line and still failing: alone against the fixed reservations there is no route
    if (k == 0 && failed_first[order_[0]]++) break;
    std::rotate(order_.begin(), order_.begin() + static_cast<std::ptrdiff_t>(k),
                order_.begin() + static_cast<std::ptrdiff_t>(k) + 1);
  }
  return false;
}

// One round in which a robot that finds no route gives up its missions and is planned idle. With starts
// held, a robot whose goals are out of reach can always stay where it is: this round is the one that
// (nearly) never fails.
bool GroupSearch::prioritised_with_drops(bool hold_starts) {
  if (limits_.expired() || !limits_.allow_drops) return false;
  if (round(hold_starts, true) != m_) return false;
  succeed();
  std::size_t n_dropped = 0;
  for (auto d : out_.dropped) n_dropped += d;
  out_.reason = std::to_string(n_dropped) + " of " + std::to_string(m_) +
                " robots found no conflict-free route among the others' plans";
  return true;
}

// Each robot's path alone against the fixed reservations (the root of CBS); none when one of them has no
// route at all, and then out_.reason names it.
std::optional<std::vector<RobotPath>> GroupSearch::each_alone() {
  std::vector<RobotPath> alone(m_);
  for (std::size_t i = 0; i < m_; ++i) {
    auto p = plan_robot(w_, g_, jobs_[i], fixed_, nullptr, limits_, out_.expansions);
    if (!p) {
      out_.reason = "robot " + w_.robot(jobs_[i].robot).name + " has no route to its goals in the sub-map";
      return std::nullopt;
    }
    alone[i] = std::move(*p);
  }
  return alone;
}

// CBS over the group, SIPP as the low level, best-first by total finish time (the improvement's CBS
// candidates: by the latest finish, then the total).
bool GroupSearch::conflict_based_search(std::vector<RobotPath> alone) {
  const auto P = g_.size(), O = w_.object_count();
  // the CBS candidates of the improvement phase (which is judged by the makespan) order the tree by the
  // latest finish first; the first plan's CBS by the total finish time alone, as before
  const bool by_span = limits_.cbs_first;
  std::vector<CtNode> tree;
  auto cmp = [&](std::size_t a, std::size_t b) {
    if (by_span && tree[a].span != tree[b].span) return tree[a].span > tree[b].span;
    if (tree[a].cost != tree[b].cost) return tree[a].cost > tree[b].cost;
    return a > b;
  };
  std::priority_queue<std::size_t, std::vector<std::size_t>, decltype(cmp)> open(cmp);
  CtNode root;
  root.cost = cost_of(alone);
  root.span = span_of(alone);
  for (auto& p : alone) root.paths.push_back(std::make_shared<const RobotPath>(std::move(p)));
  tree.push_back(std::move(root));
  open.push(0);
  while (!open.empty() && tree.size() < tuning::kCbsMaxNodes && !stop()) {
    auto id = open.top();
    open.pop();
    auto conflict = first_conflict(tree[id].paths, P, O);
    if (!conflict.found) {
      out_.ok = true;
      out_.paths.clear();
      for (const auto& p : tree[id].paths) out_.paths.push_back(*p);
      return true;
    }
    for (int side = 0; side < 2; ++side) {
      auto robot = side == 0 ? conflict.a : conflict.b;
      auto other = side == 0 ? conflict.ib : conflict.ia;
      CtNode child;
      child.parent = static_cast<std::int64_t>(id);
      child.constraint = {robot, conflict.on_object, conflict.index, {other.from, other.to, -1}};
      auto extra = constraints_for(robot, tree, child.parent, child.constraint, P, O);
      auto p = plan_robot(w_, g_, jobs_[static_cast<std::size_t>(robot)], fixed_, &extra, limits_, out_.expansions);
      if (!p) continue;
      const auto ri = static_cast<std::size_t>(robot);
      child.paths = tree[id].paths;
      child.cost = tree[id].cost - child.paths[ri]->finish + p->finish;  // cost_of: the sum of the finishes
      child.paths[ri] = std::make_shared<const RobotPath>(std::move(*p));
      for (const auto& q : child.paths) child.span = std::max(child.span, q->finish);
      tree.push_back(std::move(child));
      open.push(tree.size() - 1);
    }
  }
  return false;
}

void GroupSearch::stopped_by_deadline() {
  out_.cause = FailureCause::deadline;
  out_.reason =
      limits_.cancelled()
          ? "planning was cancelled before a conflict-free plan was found for " + std::to_string(m_) + " robots"
          : "the planning deadline passed before a conflict-free plan was found for " + std::to_string(m_) + " robots";
}

// MAPF-LNS (Li et al. 2021) with the makespan as the objective. A round takes the robot that finishes last
// (every other round: one that ends later than it would alone), and up to kNeighbourhoodMaxOthers robots in
// its way (every third round: any others); they give up their paths and are planned again one by one, in a
// shuffled order (the target first half the time), against everyone else's paths. The round is kept when the group ends sooner, or as soon
// with less total time; else every path is put back. Each path is planned against the reservations of all
// the others, so the plan stays conflict-free whatever happens. A prioritised round or a CBS node keeps the
// first route its order gives, in which a robot may wait early for one that a later route would follow; this
// is what moves the wait. Deterministic: the rounds, the seed and the group's expansion budget bound it.
void GroupSearch::improve_by_neighbourhoods() {
  if (m_ < 2) return;
  out_.dropped.resize(m_, 0);
  if (std::any_of(out_.dropped.begin(), out_.dropped.end(), [](char d) { return d != 0; })) return;
  paths_ = out_.paths;
  reserve_fixed_only();
  for (std::size_t i = 0; i < m_; ++i) reserve(res_, paths_[i], static_cast<std::int32_t>(i));
  // each robot's route alone (against the fixed reservations only), planned when first needed
  std::vector<std::optional<RobotPath>> alone(m_);
  std::vector<char> alone_tried(m_, 0);
  auto alone_of = [&](std::size_t i) -> const RobotPath* {
    if (!alone_tried[i]) {
      alone_tried[i] = 1;
      alone[i] = plan_robot(w_, g_, jobs_[i], fixed_, nullptr, limits_, out_.expansions);
    }
    return alone[i] ? &*alone[i] : nullptr;
  };
  Millis span = span_of(paths_), cost = cost_of(paths_);
  std::mt19937_64 rng(limits_.neighbourhood_seed);
  std::vector<RobotPath> old;
  std::vector<char> planned;
  for (std::size_t round = 0; round < limits_.neighbourhood_rounds && !stop(); ++round) {
    std::size_t r = 0;
    for (std::size_t i = 1; i < m_; ++i)
      if (paths_[i].finish > paths_[r].finish) r = i;
    const RobotPath* a = alone_of(r);
    // the last robot ends as it would alone: the group cannot end sooner
    if (!a || paths_[r].finish <= a->finish) break;
    if (round % 2 == 1) {
      std::vector<std::size_t> late;
      for (std::size_t i = 0; i < m_; ++i)
        if (const RobotPath* ai = alone_of(i); ai && paths_[i].finish > ai->finish) late.push_back(i);
      if (!late.empty()) r = late[rng() % late.size()];
      a = alone_of(r);
    }
    std::vector<std::size_t> hood{r};
    // mostly the robots in its way; every third round any others (a robot parked on a way it does not
    // take now may be what keeps it from a shorter one)
    auto way = in_the_way(r, *a);
    if (round % 3 == 2) {
      way.clear();
      for (std::size_t i = 0; i < m_; ++i)
        if (i != r) way.push_back(i);
    }
    std::shuffle(way.begin(), way.end(), rng);
    const std::size_t others = std::min(way.size(), (round / 2) % (tuning::kNeighbourhoodMaxOthers + 1));
    hood.insert(hood.end(), way.begin(), way.begin() + static_cast<std::ptrdiff_t>(others));
    std::shuffle(hood.begin(), hood.end(), rng);
    if (rng() & 1) std::iter_swap(hood.begin(), std::find(hood.begin(), hood.end(), r));
    // take the neighbourhood back (each holds its start until it could first leave), then plan it again
    old.clear();
    planned.assign(hood.size(), 0);
    for (auto j : hood) {
      old.push_back(paths_[j]);
      unreserve(res_, paths_[j], static_cast<std::int32_t>(j));
      hold(j, false);
    }
    bool ok = true;
    for (std::size_t k = 0; k < hood.size() && ok; ++k) {
      const auto j = hood[k];
      unhold(j);
      // the last one is planned against everyone's whole plan: no parking advice (it would only park it
      // further away); the others with it, as in a round, then without
      auto p = k + 1 < hood.size() ? plan_one(j, false, false, round_limits_)
                                   : plan_robot(w_, g_, jobs_[j], res_, nullptr, round_limits_, out_.expansions);
      if (!p) {
        ok = false;
        break;
      }
      reserve(res_, *p, static_cast<std::int32_t>(j));
      paths_[j] = std::move(*p);
      planned[k] = 1;
    }
    const Millis new_span = ok ? span_of(paths_) : kInf, new_cost = ok ? cost_of(paths_) : kInf;
    if (ok && (new_span < span || (new_span == span && new_cost < cost))) {
      span = new_span;
      cost = new_cost;
      continue;
    }
    for (std::size_t k = 0; k < hood.size(); ++k) {
      const auto j = hood[k];
      if (planned[k])
        unreserve(res_, paths_[j], static_cast<std::int32_t>(j));
      else
        unhold(j);
      paths_[j] = std::move(old[k]);
      reserve(res_, paths_[j], static_cast<std::int32_t>(j));
    }
  }
  out_.paths = std::move(paths_);
}

// The robots whose planned intervals overlap robot r's route alone (on a place, in time), by index.
std::vector<std::size_t> GroupSearch::in_the_way(std::size_t r, const RobotPath& alone) const {
  std::vector<char> hit(m_, 0);
  for (const auto& [place, iv] : alone.occupancy)
    for (const auto& other : res_.place[place])
      if (other.who >= 0 && static_cast<std::size_t>(other.who) < m_ && other.from < iv.to && other.to > iv.from)
        hit[static_cast<std::size_t>(other.who)] = 1;
  std::vector<std::size_t> out;
  for (std::size_t i = 0; i < m_; ++i)
    if (hit[i] && i != r) out.push_back(i);
  return out;
}

void GroupSearch::count_routes_and_goals() {
  for (const auto& j : jobs_)
    for (auto pl : j.route) {
      if (transit_.empty()) transit_.assign(g_.size(), 0);
      if (g_.local[pl.v] >= 0) ++transit_[static_cast<std::uint32_t>(g_.local[pl.v])];
    }
  if (large_map_) {
    goals_.assign(g_.size(), 0);
    for (const auto& j : jobs_)
      for (const auto& st : j.stages)
        for (const auto& sp : st.spots)
          if (g_.local[sp.place.v] >= 0) ++goals_[static_cast<std::uint32_t>(g_.local[sp.place.v])];
  }
}

// How many other robots' routes cross robot i's start.
std::uint32_t GroupSearch::crossed(std::size_t i) const {
  if (transit_.empty()) return 0;
  auto l = g_.local[jobs_[i].start.v];
  if (l < 0) return 0;
  std::uint32_t own = 0;
  for (auto pl : jobs_[i].route) own += pl == jobs_[i].start ? 1 : 0;
  return transit_[static_cast<std::uint32_t>(l)] - std::min(own, transit_[static_cast<std::uint32_t>(l)]);
}

// Prioritised planning: robots with the longest work first, idle robots last; a robot that fails moves to
// the front and the round starts again (priority repair), a bounded number of times.
void GroupSearch::order_by_priority(const std::vector<Millis>& estimate) {
  order_.resize(m_);
  for (std::size_t i = 0; i < m_; ++i) order_[i] = i;
  std::vector<std::uint32_t> cross(m_);
  for (std::size_t i = 0; i < m_; ++i) cross[i] = crossed(i);
  std::stable_sort(order_.begin(), order_.end(), [&](std::size_t a, std::size_t b) {
    bool ia = jobs_[a].stages.empty(), ib = jobs_[b].stages.empty();
    if (ia != ib) return !ia;
    // (on large sub-maps the local repair takes care of robots standing in the way, and planning the
    // longest work first keeps the makespan near the lower bound: 1.09 -> 1.01 at 50x50 / 1,000 robots)
    if (!large_map_ && (cross[a] > 0) != (cross[b] > 0)) return cross[a] > 0;
    if (estimate.size() == m_) return estimate[a] > estimate[b];
    return false;
  });
  if (limits_.order_seed != 0) {
    // a neighbourhood of the improvement phase: another order among the robots with work (idle ones stay
    // last); Fisher-Yates with mt19937_64, which is the same on every platform
    std::size_t busy = 0;
    while (busy < m_ && !jobs_[order_[busy]].stages.empty()) ++busy;
    std::mt19937_64 rng(limits_.order_seed);
    for (std::size_t i = busy; i > 1; --i) std::swap(order_[i - 1], order_[rng() % i]);
  }
}

// Start holds: every robot not yet planned holds its start at least until its quickest move out can end
// (no valid plan has it gone sooner); with hold_starts, for ever.
void GroupSearch::find_quickest_moves_out() {
  quickest_.assign(m_, kForever);
  for (std::size_t i = 0; i < m_; ++i) {
    auto l = g_.local[jobs_[i].start.v];
    if (l < 0) continue;
    const auto u = static_cast<std::uint32_t>(l);
    for (auto e = g_.edge_begin[u]; e < g_.edge_begin[u + 1]; ++e)
      quickest_[i] =
          std::min(quickest_[i], travel_ms(g_.edge_distance[e], w_.robot(jobs_[i].robot).speed) + limits_.epsilon);
  }
}

// The round's reservations are the fixed ones alone; tags >= 0 name the group's robots from here on (the
// fixed ones may carry world robot ids).
void GroupSearch::reserve_fixed_only() {
  res_ = fixed_;
  for (auto& v : res_.place)
    for (auto& iv : v) iv.who = -1;
  for (auto& v : res_.object)
    for (auto& iv : v) iv.who = -1;
}

// The group's search budget (deterministic), then the deadline and cancellation (the last guard).
bool GroupSearch::stop() const { return out_.expansions > limits_.group_expansions || limits_.expired(); }

void GroupSearch::hold(std::size_t i, bool hold_starts) {
  auto l = g_.local[jobs_[i].start.v];
  if (l < 0) return;
  Millis until = hold_starts || quickest_[i] >= kForever ? kForever : jobs_[i].t0 + quickest_[i];
  insert_sorted(res_.place[static_cast<std::uint32_t>(l)],
                {jobs_[i].t0, until, kStartHold - static_cast<std::int32_t>(i)});
}

void GroupSearch::unhold(std::size_t i) {
  auto l = g_.local[jobs_[i].start.v];
  if (l < 0) return;
  auto& v = res_.place[static_cast<std::uint32_t>(l)];
  v.erase(std::remove_if(v.begin(), v.end(),
                         [&](const Interval& iv) { return iv.who == kStartHold - static_cast<std::int32_t>(i); }),
          v.end());
}

// One robot against the round's reservations: with parking advice first, then without; with drop, idle as
// the last resort.
std::optional<RobotPath> GroupSearch::plan_one(std::size_t i, bool hold_starts, bool drop, const SearchLimits& lim) {
  std::optional<RobotPath> p;
  out_.dropped[i] = 0;
  bool advised = false;
  if (!hold_starts && !transit_.empty()) {
    ParkingAdvice advice;
    advice.transit = &transit_;
    for (auto pl : jobs_[i].route)
      if (g_.local[pl.v] >= 0) advice.own.push_back(static_cast<std::uint32_t>(g_.local[pl.v]));
    std::sort(advice.own.begin(), advice.own.end());
    if (large_map_) {
      advice.goals = &goals_;
      for (const auto& st : jobs_[i].stages)
        for (const auto& sp : st.spots)
          if (g_.local[sp.place.v] >= 0) advice.own_goals.push_back(static_cast<std::uint32_t>(g_.local[sp.place.v]));
      std::sort(advice.own_goals.begin(), advice.own_goals.end());
    }
    p = plan_robot(w_, g_, jobs_[i], res_, nullptr, lim, out_.expansions, &advice);
    advised = true;
  }
  // on large sub-maps the advised search already falls back to parking against the advice: no second one
  if (!p && !(advised && large_map_)) p = plan_robot(w_, g_, jobs_[i], res_, nullptr, lim, out_.expansions);
  if (!p && drop && !jobs_[i].stages.empty()) {
    Job idle = jobs_[i];
    idle.stages.clear();
    p = plan_robot(w_, g_, idle, res_, nullptr, lim, out_.expansions);
    if (p) out_.dropped[i] = 1;
  }
  return p;
}

// One prioritised round in order_. With hold_starts every robot not yet planned keeps where it stands for
// ever, so earlier robots route around later ones instead of through them (more robust, but it trades
// passing for detours, so it comes after plain rounds). With drop, a robot that finds no route gives up its
// missions and is planned as an idle robot (it still has to get out of the way), so that one hard robot
// does not fail a large group. Returns the position that failed, or m_ on success (then paths_ is the plan).
std::size_t GroupSearch::round(bool hold_starts, bool drop) {
  reserve_fixed_only();
  for (std::size_t i = 0; i < m_; ++i) hold(i, hold_starts);
  paths_.assign(m_, {});
  out_.dropped.assign(m_, 0);
  std::fill(position_.begin(), position_.end(), -1);
  for (std::size_t k = 0; k < m_; ++k) {
    auto i = order_[k];
    if (limits_.expired()) return k;
    unhold(i);
    if (auto p = plan_one(i, hold_starts, drop, round_limits_)) {
      reserve(res_, *p, static_cast<std::int32_t>(i));
      paths_[i] = std::move(*p);
      position_[i] = static_cast<std::int32_t>(k);
      continue;
    }
    journal_.clear();
    repair_stop_ = out_.expansions + tuning::kRepairExpansions;
    bool ok = repair(i, static_cast<std::int32_t>(k), hold_starts, drop, tuning::kRepairDepth);
    if (!ok) return k;
  }
  return m_;
}

void GroupSearch::succeed() {
  out_.ok = true;
  out_.paths = std::move(paths_);
}

// Local repair (made for large groups, where restarting a round costs a whole round; small groups use it
// too, where a robot boxed in by others that stand still fails every round otherwise): the robots already planned
// whose reservations box the failing robot in near its start early on, or who park for ever on its route,
// give up their paths; the failing robot is planned, then they are planned again after it, in their order.
// All of it against the same reservations, so the paths stay conflict-free whatever happens; if any of
// them finds no route, everything is put back as it was.

// The planned robots that block robot i at `level`: 0 near its start, 1 wider and parked on its route; in
// their order in the round.
std::vector<std::size_t> GroupSearch::blockers(std::size_t i, int level) const {
  std::vector<std::size_t> out_b;
  auto l = g_.local[jobs_[i].start.v];
  if (l < 0) return out_b;
  const int radius = level == 0 ? tuning::kRepairNearRadius : tuning::kRepairWideRadius;
  const Millis horizon =
      jobs_[i].t0 + (quickest_[i] >= kForever
                         ? 0
                         : quickest_[i] * (level == 0 ? tuning::kRepairNearHorizon : tuning::kRepairWideHorizon));
  std::vector<std::uint32_t> near{static_cast<std::uint32_t>(l)};
  for (int r = 0, begin = 0; r < radius; ++r) {
    const int end_r = static_cast<int>(near.size());
    for (int a = begin; a < end_r; ++a) {
      auto u = near[static_cast<std::size_t>(a)];
      for (auto e = g_.edge_begin[u]; e < g_.edge_begin[u + 1]; ++e)
        if (std::find(near.begin(), near.end(), g_.edge_to[e]) == near.end()) near.push_back(g_.edge_to[e]);
    }
    begin = end_r;
  }
  auto add = [&](const Interval& iv) {
    if (iv.who < 0 || static_cast<std::size_t>(iv.who) >= m_ || position_[static_cast<std::size_t>(iv.who)] < 0) return;
    out_b.push_back(static_cast<std::size_t>(iv.who));
  };
  for (auto q : near)
    for (const auto& iv : res_.place[q])
      if (iv.from < horizon && iv.to > jobs_[i].t0) add(iv);
  if (level == 1)
    for (auto pl : jobs_[i].route)
      if (auto q = g_.local[pl.v]; q >= 0)
        for (const auto& iv : res_.place[static_cast<std::uint32_t>(q)])
          if (iv.to >= kForever) add(iv);
  std::sort(out_b.begin(), out_b.end(), [&](std::size_t a, std::size_t b) { return position_[a] < position_[b]; });
  out_b.erase(std::unique(out_b.begin(), out_b.end()), out_b.end());
  return out_b;
}

// A robot planned, or not (position < 0, then it holds its start unless it is the one being planned).
void GroupSearch::take_back(std::size_t j, bool hold_starts) {
  journal_.push_back({j, paths_[j], out_.dropped[j], position_[j]});
  unreserve(res_, paths_[j], static_cast<std::int32_t>(j));
  position_[j] = -1;
  hold(j, hold_starts);
}

void GroupSearch::roll_back(std::size_t mark) {
  while (journal_.size() > mark) {
    auto& s = journal_.back();
    if (position_[s.j] >= 0)
      unreserve(res_, paths_[s.j], static_cast<std::int32_t>(s.j));
    else
      unhold(s.j);
    paths_[s.j] = std::move(s.path);
    out_.dropped[s.j] = s.dropped;
    position_[s.j] = s.pos;
    reserve(res_, paths_[s.j], static_cast<std::int32_t>(s.j));
    journal_.pop_back();
  }
}

// Plans robot i (not planned, its start hold already lifted) at position `pos`, taking back and planning
// again the robots that block it, recursively up to `depth`. On success i is planned; on failure every
// robot is as before.
bool GroupSearch::repair(std::size_t i, std::int32_t pos, bool hold_starts, bool drop, int depth) {
  // attempt 2 * level + blockers_first: near blockers, then also those parked on its route; the failing
  // robot planned first, or the blockers first around its start held for ever and it after them
  for (int attempt = 0; attempt < 4; ++attempt) {
    const int level = attempt / 2;
    const bool blockers_first = attempt % 2 == 1;
    if (stop() || out_.expansions > repair_stop_) return false;
    auto bs = blockers(i, level);
    if (bs.empty() || bs.size() > tuning::kRepairMaxBlockers) continue;
    const auto mark = journal_.size();
    std::vector<std::int32_t> at;
    for (auto j : bs) {
      at.push_back(position_[j]);
      take_back(j, hold_starts);
    }
    bool ok = false;
    if (blockers_first) {
      hold(i, true);
      ok = plan_blockers(bs, at, hold_starts, drop, depth);
      unhold(i);
      ok = ok && place(i, pos, hold_starts, drop, depth);
    } else {
      ok = place(i, pos, hold_starts, drop, depth) && plan_blockers(bs, at, hold_starts, drop, depth);
    }
    if (ok) return true;
    // first the journal (a nested repair may have taken i back and planned it again: that is in it),
    // then i itself, planned in this attempt or not
    roll_back(mark);
    if (position_[i] >= 0) {
      unreserve(res_, paths_[i], static_cast<std::int32_t>(i));
      position_[i] = -1;
    }
    out_.dropped[i] = 0;
  }
  return false;
}

// Plans robot j at position `at` directly, or by a repair one level deeper than `depth` allows.
bool GroupSearch::place(std::size_t j, std::int32_t at, bool hold_starts, bool drop, int depth) {
  if (out_.expansions > repair_stop_) return false;
  if (auto p = plan_one(j, hold_starts, drop, repair_limits_)) {
    reserve(res_, *p, static_cast<std::int32_t>(j));
    paths_[j] = std::move(*p);
    position_[j] = at;
    return true;
  }
  return depth > 0 && repair(j, at, hold_starts, drop, depth - 1);
}

// The blockers taken back, planned again in their order; the first that fails stops it (and holds its
// start again: roll_back expects an unplanned robot to hold its start).
bool GroupSearch::plan_blockers(const std::vector<std::size_t>& bs, const std::vector<std::int32_t>& at,
                                bool hold_starts, bool drop, int depth) {
  for (std::size_t b = 0; b < bs.size(); ++b) {
    unhold(bs[b]);
    if (!place(bs[b], at[b], hold_starts, drop, depth)) {
      hold(bs[b], hold_starts);
      return false;
    }
  }
  return true;
}

}  // namespace

GroupResult plan_group(const World& w, const FineGraph& g, const std::vector<Job>& jobs,
                       const std::vector<Millis>& estimate, const Reservations& fixed, const SearchLimits& limits) {
  if (jobs.empty()) {
    GroupResult out;
    out.ok = true;
    return out;
  }
  return GroupSearch(w, g, jobs, estimate, fixed, limits).run();
}

}  // namespace fleetd::core::planning
