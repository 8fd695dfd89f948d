// The planning pipeline of the seed paper (Section 3.2.1): goal generation, allocation, coarse planning
// over stem places with every robot, grouping of the robots whose coarse plans meet (move_same), fine
// planning per group over the leaves of its stems in parallel, then merging and validating. The flat
// baseline (the paper's "previous method") skips the coarse level and plans one group over every leaf.
#include "bounds.hpp"
#include "fine.hpp"
#include "tuning.hpp"

#include <fleetd/core/planner.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/core/validator.hpp>

#include <algorithm>
#include <atomic>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <numeric>
#include <queue>
#include <random>
#include <set>
#include <unordered_map>

namespace fleetd::core {

namespace {

using planning::FineGraph;
using planning::GroupResult;
using planning::Interval;
using planning::Job;
using planning::Reservations;
using planning::RobotPath;
using planning::Stage;
namespace tuning = planning::tuning;
constexpr Millis kInf = std::numeric_limits<Millis>::max() / 2;

double ms_since(const Clock& clock, std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(clock.steady_now() - t0).count();
}

struct UnionFind {
  std::vector<std::uint32_t> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  std::uint32_t find(std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

// ------------------------------------------------------------------------------------------------
// Distances for allocation: robots with the same canGoThrough row share a class; per class either exact
// leaf distances from the places that matter (small sites) or straight-line estimates with connected
// components for reachability (large sites).
/// What the oracle needs of the site, which does not change while robots work: computed once per site
/// (World::site_memo) instead of per plan, since continuous operation plans once per arrival.
struct ReachClasses {
  std::vector<std::vector<char>> rows;           // per class: the places its robots may enter
  std::vector<std::uint32_t> class_of;           // by robot id
  std::vector<std::vector<std::uint32_t>> comp;  // per class, per place: its connected component
  double line_scale = 1.0;  // smallest ratio of a connection's length to the straight line between its ends
};

std::shared_ptr<const ReachClasses> reach_classes(const World& w) {
  return w.site_memo<ReachClasses>("planner.reach-classes", [&w] {
    auto rc = std::make_shared<ReachClasses>();
    rc->class_of.assign(w.robot_count(), 0);
    for (std::uint32_t r = 0; r < w.robot_count(); ++r) {
      std::vector<char> row(w.place_count());
      for (std::uint32_t p = 0; p < w.place_count(); ++p) row[p] = w.can_go_through(RobotId{r}, PlaceId{p}) ? 1 : 0;
      auto it = std::find(rc->rows.begin(), rc->rows.end(), row);
      if (it == rc->rows.end()) {
        rc->rows.push_back(std::move(row));
        it = rc->rows.end() - 1;
      }
      rc->class_of[r] = static_cast<std::uint32_t>(it - rc->rows.begin());
    }
    for (std::uint32_t p = 0; p < w.place_count(); ++p)
      for (const auto& nb : w.neighbours(PlaceId{p})) {
        const auto& pa = w.place(PlaceId{p}).position;
        const auto& pb = w.place(nb.place).position;
        double line = std::hypot(pa.x - pb.x, pa.y - pb.y);
        if (line > 0) rc->line_scale = std::min(rc->line_scale, nb.distance / line);
      }
    rc->comp.resize(rc->rows.size());
    for (std::size_t c = 0; c < rc->rows.size(); ++c) {
      UnionFind uf(w.place_count());
      for (auto p : w.leaves())
        if (rc->rows[c][p.v])
          for (const auto& nb : w.neighbours(p))
            if (rc->rows[c][nb.place.v]) uf.unite(p.v, nb.place.v);
      rc->comp[c].resize(w.place_count());
      for (std::uint32_t p = 0; p < w.place_count(); ++p) rc->comp[c][p] = uf.find(p);
    }
    return rc;
  });
}

class DistanceOracle {
 public:
  /// `spots`: the places every distance asked of metres() ends at (the tasks' spots); it starts at one of
  /// them or at a place of one of `robots`. Connections are traversable both ways, so one search from each
  /// spot answers every distance to it, and it stops once it has reached all those places.
  DistanceOracle(const World& w, const std::vector<RobotId>& robots, const std::vector<PlaceId>& spots)
      : w_(w), rc_(reach_classes(w)) {
    std::vector<std::uint32_t> classes;
    for (auto r : robots) classes.push_back(rc_->class_of[r.v]);
    std::sort(classes.begin(), classes.end());
    classes.erase(std::unique(classes.begin(), classes.end()), classes.end());
    std::vector<PlaceId> from = spots;
    for (auto r : robots) from.push_back(w.robot_place(r));
    std::sort(from.begin(), from.end());
    from.erase(std::unique(from.begin(), from.end()), from.end());
    // exact where a table per place a query starts from would fit the budget (searches from the robots'
    // places were made before; the same choice keeps the same plans)
    exact_ = from.size() * w.place_count() * classes.size() <= tuning::kAllocationExactDistances;
    if (!exact_) return;
    std::vector<char> wanted(w.place_count(), 0);
    for (auto p : from) wanted[p.v] = 1;
    dist_.resize(rc_->rows.size());
    for (auto c : classes)
      for (auto s : spots)
        if (!dist_[c].count(s.v)) {
          std::size_t reachable_from_s = 0;
          for (auto p : from) reachable_from_s += reachable_in(c, s, p) ? 1 : 0;
          dist_[c][s.v] = dijkstra(c, s, wanted, reachable_from_s);
        }
  }

  /// Can robot r get from a to b at all? (metres() is finite exactly then.)
  [[nodiscard]] bool reachable(RobotId r, PlaceId a, PlaceId b) const { return reachable_in(rc_->class_of[r.v], a, b); }

  /// A lower bound of metres(r, a, b) for any robot: the straight line, scaled by the smallest ratio of a
  /// connection's length to the straight line between its ends (a path is never shorter than that).
  [[nodiscard]] double metres_at_least(PlaceId a, PlaceId b) const {
    const auto& pa = w_.place(a).position;
    const auto& pb = w_.place(b).position;
    const double dx = pa.x - pb.x, dy = pa.y - pb.y;
    return std::sqrt(dx * dx + dy * dy) * rc_->line_scale * (1 - 1e-9);  // below hypot() by any rounding
  }

  /// Metres from a to the spot b for robot r, or infinity when b cannot be reached. `a` is one of the
  /// places the constructor names (a spot, or where a robot of the request stands).
  [[nodiscard]] double metres(RobotId r, PlaceId a, PlaceId b) const {
    if (!reachable(r, a, b)) return INFINITY;
    if (exact_) {
      const auto c = rc_->class_of[r.v];
      if (auto it = dist_[c].find(b.v); it != dist_[c].end()) return it->second[a.v];
      if (auto it = dist_[c].find(a.v); it != dist_[c].end()) return it->second[b.v];
    }
    const auto& pa = w_.place(a).position;
    const auto& pb = w_.place(b).position;
    return std::hypot(pa.x - pb.x, pa.y - pb.y);
  }

 private:
  [[nodiscard]] bool reachable_in(std::uint32_t c, PlaceId a, PlaceId b) const {
    return rc_->rows[c][a.v] && rc_->rows[c][b.v] && rc_->comp[c][a.v] == rc_->comp[c][b.v];
  }

  /// Distances from s for class c, final for every place it settles; it stops once it has settled the
  /// `count` wanted places that are reachable from s (the others' entries are then bounds from above, or
  /// infinity, and metres() never reads them).
  std::vector<double> dijkstra(std::uint32_t c, PlaceId s, const std::vector<char>& wanted, std::size_t count) const {
    const auto& row = rc_->rows[c];
    std::vector<double> d(w_.place_count(), INFINITY);
    using QE = std::pair<double, std::uint32_t>;
    std::priority_queue<QE, std::vector<QE>, std::greater<>> pq;
    d[s.v] = 0;
    if (count == 0) return d;  // metres() answers infinity for every place before it reads these
    pq.push({0, s.v});
    while (!pq.empty()) {
      auto [du, u] = pq.top();
      pq.pop();
      if (du != d[u]) continue;  // each place is settled once, with its final distance
      if (wanted[u] && reachable_in(c, s, PlaceId{u}) && --count == 0) break;
      for (const auto& nb : w_.neighbours(PlaceId{u})) {
        if (!row[nb.place.v]) continue;
        double nd = du + nb.distance;
        if (nd < d[nb.place.v]) {
          d[nb.place.v] = nd;
          pq.push({nd, nb.place.v});
        }
      }
    }
    return d;
  }

  const World& w_;
  std::shared_ptr<const ReachClasses> rc_;
  std::vector<std::unordered_map<std::uint32_t, std::vector<double>>> dist_;
  bool exact_ = false;
};

/// A task's steps for one robot, with the robot's own action times filled in.
std::vector<Stage> stages_for(const World& w, RobotId r, const Task& t, const std::vector<MissionSpec>& missions,
                              const PlanOptions& opt) {
  std::vector<Stage> out;
  const bool go_to = missions[t.mission].type == MissionType::go_to;
  const auto& times = w.robot(r).times;
  for (std::size_t i = 0; i < t.steps.size(); ++i) {
    const auto& s = t.steps[i];
    Stage st;
    for (const auto& sp : s.spots)
      if (w.can_go_through(r, sp.place) && (!sp.object.valid() || w.can_use(r, sp.object))) st.spots.push_back(sp);
    st.mission = static_cast<std::int32_t>(t.mission);
    st.completes_mission = opt.emit_complete_markers && i + 1 == t.steps.size();
    st.park_here = go_to;
    switch (s.action) {
      case StepAction::pick_up:
        st.action = ActionType::pick_up;
        st.duration = times.pick_up;
        break;
      case StepAction::drop_off:
        st.action = ActionType::drop_off;
        st.duration = times.drop_off;
        break;
      case StepAction::charge:
        st.action = ActionType::charge;
        st.duration = s.duration;
        st.exclusive_object = true;
        break;
      case StepAction::surveil:
        st.action = ActionType::surveil;
        st.duration = s.duration;
        break;
      case StepAction::meet:
        st.action = ActionType::meet;
        st.duration = times.meet;
        break;
      case StepAction::guide:
        st.action = ActionType::guide;
        st.duration = s.duration;
        break;
      case StepAction::visit:
      case StepAction::none:
        st.action = ActionType::visit;
        st.duration = s.duration;
        break;
    }
    out.push_back(std::move(st));
  }
  return out;
}

// ------------------------------------------------------------------------------------------------
// Allocation: which robot does which task, in which order. Objective: smallest makespan, then smallest
// total duration, on single-robot time estimates. Exhaustive for small requests, greedy otherwise.
struct Allocation {
  std::vector<std::vector<std::size_t>> sequence;  // per robot (index into `robots`): task indices in order
  std::vector<MissionFailure> failures;
  /// Exhaustive sizes: the next best allocations by (makespan, total) alone, best first, sequence excluded
  /// (candidates for the improvement phase).
  std::vector<std::vector<std::vector<std::size_t>>> alternatives;
};

class Allocator {
 public:
  /// `ready` (by index into `robots`, or empty): when each robot is free to start.
  Allocator(const World& w, const std::vector<Task>& tasks, const std::vector<RobotId>& robots,
            const std::vector<MissionSpec>& missions, const PlanOptions& opt, std::vector<Millis> ready = {})
      : w_(w), tasks_(tasks), robots_(robots), missions_(missions), opt_(opt), oracle_(w, robots, spots(tasks)),
        ready_(std::move(ready)) {
    ready_.resize(robots_.size(), 0);
    for (const auto& t : tasks_) is_goto_.push_back(missions_[t.mission].type == MissionType::go_to);
  }

  Allocation run(const std::vector<MissionSpec>& missions) {
    Allocation a;
    a.sequence.assign(robots_.size(), {});
    // which robots can take each task at all (capable and able to reach every step)
    capable_.assign(tasks_.size(), {});
    std::vector<std::size_t> open;
    std::vector<std::size_t> mark(w_.robot_count(), 0);
    for (std::size_t t = 0; t < tasks_.size(); ++t) {
      for (auto r : tasks_[t].capable) mark[r.v] = t + 1;
      for (std::size_t r = 0; r < robots_.size(); ++r)
        if (mark[robots_[r].v] == t + 1 && can_reach(r, t)) capable_[t].push_back(r);
      if (capable_[t].empty()) {
        a.failures.push_back({missions[tasks_[t].mission].id, unreachable_reason(t)});
      } else {
        open.push_back(t);
      }
    }
    double combos = 1;
    for (std::size_t i = 1; i <= open.size(); ++i)
      combos *= static_cast<double>(i) * static_cast<double>(robots_.size());
    if (combos <= tuning::kAllocationExhaustiveCombos) exhaustive(open, a);
    if (std::all_of(a.sequence.begin(), a.sequence.end(), [](const auto& s) { return s.empty(); })) {
      greedy(open, missions, a);
      if (local_search_) improve(a);
    }
    std::vector<char> assigned(tasks_.size(), 0);
    for (const auto& s : a.sequence)
      for (auto t : s) assigned[t] = 1;
    for (auto t : open)
      if (!assigned[t])
        a.failures.push_back({missions[tasks_[t].mission].id,
                              "every robot that could do it is already sent to a place by a goto mission"});
    return a;
  }

  /// Greedy allocation only, without the local search after it (what fleetd did before issue 13; benches).
  void set_local_search(bool on) { local_search_ = on; }
  /// Move evaluations the local search made in the last run() (its deterministic budget is kMoveBudget).
  [[nodiscard]] std::size_t moves_evaluated() const { return evaluated_; }

  /// Per task: the robots (indices) that can do it from where they stand (after run()).
  [[nodiscard]] const std::vector<std::vector<std::size_t>>& capable() const { return capable_; }

  /// Can robot r (index) from where it stands do every step of task t? (run_task() is finite exactly then:
  /// every place it can reach is in the component of its start.)
  bool can_reach(std::size_t r, std::size_t t) const {
    auto rid = robots_[r];
    const auto from = w_.robot_place(rid);
    for (const auto& st : tasks_[t].steps)
      if (std::none_of(st.spots.begin(), st.spots.end(), [&](const Spot& sp) {
            // reachable() implies can_go_through (the robot's class row)
            return oracle_.reachable(rid, from, sp.place) && (!sp.object.valid() || w_.can_use(rid, sp.object));
          }))
        return false;
    return true;
  }

  /// A step's own time for a robot (its action, and the completion marker after the last step).
  Millis step_ms(const RobotSpec& rs, const Step& st, bool last) const {
    Millis dur = st.action == StepAction::pick_up    ? rs.times.pick_up
                 : st.action == StepAction::drop_off ? rs.times.drop_off
                 : st.action == StepAction::meet     ? rs.times.meet
                                                     : st.duration;
    return dur + (last && opt_.emit_complete_markers ? 2 : 0);
  }

  /// Time for robot r (index) at `place`, free from `time`, to do task t alone: its end place and time.
  std::pair<PlaceId, Millis> run_task(std::size_t r, PlaceId place, Millis time, std::size_t t) const {
    // the same arithmetic as stages_for(), without building the stages: this runs tasks x robots times
    auto rid = robots_[r];
    const auto& rs = w_.robot(rid);
    const auto& steps = tasks_[t].steps;
    for (std::size_t i = 0; i < steps.size(); ++i) {
      const auto& st = steps[i];
      double best = INFINITY;
      PlaceId where;
      for (const auto& sp : st.spots) {
        if (!w_.can_go_through(rid, sp.place) || (sp.object.valid() && !w_.can_use(rid, sp.object))) continue;
        double m = oracle_.metres(rid, place, sp.place);
        if (m < best) {
          best = m;
          where = sp.place;
        }
      }
      if (!std::isfinite(best)) return {place, kInf};
      time += travel_ms(best, rs.speed) + step_ms(rs, st, i + 1 == steps.size());
      place = where;
    }
    return {place, time};
  }

 private:
  static std::vector<PlaceId> spots(const std::vector<Task>& tasks) {
    std::vector<PlaceId> s;
    for (const auto& t : tasks)
      for (const auto& st : t.steps)
        for (const auto& sp : st.spots) s.push_back(sp.place);
    std::sort(s.begin(), s.end());
    s.erase(std::unique(s.begin(), s.end()), s.end());
    return s;
  }

  std::string unreachable_reason(std::size_t t) const {
    const auto& task = tasks_[t];
    for (const auto& st : task.steps) {
      bool any = false;
      for (auto r : task.capable)
        for (const auto& sp : st.spots)
          if (oracle_.reachable(r, w_.robot_place(r), sp.place)) any = true;
      if (!any)
        return "no available robot can reach " + w_.place(st.spots.front().place).name +
               " (disconnected, blocked, or not allowed to go through)";
    }
    return "no available robot can reach every place of the mission in turn";
  }

  void exhaustive(const std::vector<std::size_t>& open, Allocation& a) {
    struct RobotState {
      PlaceId place;
      Millis time;
    };
    std::vector<RobotState> st(robots_.size());
    for (std::size_t r = 0; r < robots_.size(); ++r) st[r] = {w_.robot_place(robots_[r]), ready_[r]};
    std::vector<char> used(tasks_.size(), 0);
    std::vector<std::vector<std::size_t>> seq(robots_.size());
    // the kBest best distinct allocations, best first (ties: the first found first, as before)
    struct Found {
      Millis make, total;
      std::vector<std::vector<std::size_t>> seq;
    };
    std::vector<Found> best;
    auto worse_than_kth = [&](Millis make, Millis total) {
      if (best.size() < tuning::kBest) return false;
      const auto& k = best.back();
      return make > k.make || (make == k.make && total >= k.total);
    };
    std::size_t left = open.size();
    auto recurse = [&](auto&& self) -> void {
      // robots given nothing count as done (a busy robot's own commitment is not this plan's makespan)
      Millis make = 0, total = 0;
      for (std::size_t r = 0; r < st.size(); ++r) {
        const Millis t = seq[r].empty() ? 0 : st[r].time;
        make = std::max(make, t);
        total += t;
      }
      if (worse_than_kth(make, total)) return;
      if (left == 0) {
        if (std::any_of(best.begin(), best.end(), [&](const Found& f) { return f.seq == seq; })) return;
        auto at = std::find_if(best.begin(), best.end(),
                               [&](const Found& f) { return make < f.make || (make == f.make && total < f.total); });
        best.insert(at, {make, total, seq});
        if (best.size() > tuning::kBest) best.pop_back();
        return;
      }
      for (auto t : open) {
        if (used[t]) continue;
        for (auto r : capable_[t]) {
          if (!seq[r].empty() && is_goto_[seq[r].back()]) continue;  // a goto ends a robot's sequence
          auto saved = st[r];
          auto [p, time] = run_task(r, st[r].place, st[r].time, t);
          if (time >= kInf) continue;
          st[r] = {p, time};
          used[t] = 1;
          --left;
          seq[r].push_back(t);
          self(self);
          seq[r].pop_back();
          ++left;
          used[t] = 0;
          st[r] = saved;
        }
      }
    };
    recurse(recurse);
    if (best.empty()) return;
    a.sequence = best.front().seq;
    for (std::size_t i = 1; i < best.size(); ++i) a.alternatives.push_back(std::move(best[i].seq));
  }

  /// Robot r's time for a sequence of tasks alone, from its start (kInf when a task cannot be done).
  Millis sequence_ms(std::size_t r, const std::vector<std::size_t>& seq) {
    PlaceId place = w_.robot_place(robots_[r]);
    Millis time = ready_[r];
    for (auto t : seq) {
      ++evaluated_;
      std::tie(place, time) = run_task(r, place, time, t);
      if (time >= kInf) return kInf;
    }
    return time;
  }

  /// May task t stand at position k of robot r's sequence `seq` (t not in it)? A goto only last, and the
  /// priorities stay in the order greedy gives them (higher first).
  bool fits(const std::vector<std::size_t>& seq, std::size_t k, std::size_t t) const {
    if (is_goto_[t] && k != seq.size()) return false;
    if (!seq.empty() && is_goto_[seq.back()] && k == seq.size()) return false;
    const auto pr = missions_[tasks_[t].mission].priority;
    if (k > 0 && missions_[tasks_[seq[k - 1]].mission].priority < pr) return false;
    if (k < seq.size() && missions_[tasks_[seq[k]].mission].priority > pr) return false;
    return true;
  }

  /// Local search for the makespan after greedy (a min-max vehicle-routing problem): the robot that sets
  /// the makespan gives one of its tasks to another robot or to another place in its own sequence
  /// (relocate), or trades one with another robot (swap), whichever lowers its time most while the other
  /// stays below it. Until no move helps, or kMoveBudget task timings: deterministic, and the same on any
  /// machine.
  void improve(Allocation& a) {
    const std::size_t R = robots_.size();
    std::vector<Millis> fin(R, 0);
    for (std::size_t r = 0; r < R; ++r) fin[r] = a.sequence[r].empty() ? 0 : sequence_ms(r, a.sequence[r]);
    std::vector<std::vector<char>> can(tasks_.size());
    for (std::size_t t = 0; t < tasks_.size(); ++t) {
      can[t].assign(R, 0);
      for (auto r : capable_[t]) can[t][r] = 1;
    }
    std::vector<std::size_t> scratch_a, scratch_b;
    while (evaluated_ < tuning::kMoveBudget) {
      std::size_t A = 0;
      for (std::size_t r = 1; r < R; ++r)
        if (fin[r] > fin[A]) A = r;
      const Millis worst = fin[A];
      if (worst <= 0) return;
      // best move: smallest max(new A, new B), then smallest sum of the two
      Millis best_max = worst, best_sum = kInf;
      std::vector<std::size_t> best_a, best_b;
      std::size_t best_B = R;
      const auto& seqA = a.sequence[A];
      for (std::size_t i = 0; i < seqA.size() && evaluated_ < tuning::kMoveBudget; ++i) {
        const auto t = seqA[i];
        scratch_a = seqA;
        scratch_a.erase(scratch_a.begin() + static_cast<std::ptrdiff_t>(i));
        const Millis without = scratch_a.empty() ? 0 : sequence_ms(A, scratch_a);
        // relocate within A's own sequence
        for (std::size_t k = 0; k <= scratch_a.size(); ++k) {
          if (k == i || !fits(scratch_a, k, t)) continue;
          auto s2 = scratch_a;
          s2.insert(s2.begin() + static_cast<std::ptrdiff_t>(k), t);
          const Millis na = sequence_ms(A, s2);
          if (na < best_max || (na == best_max && best_max < worst && na < best_sum)) {
            best_max = na, best_sum = na, best_a = std::move(s2), best_b.clear(), best_B = A;
          }
        }
        if (without >= best_max) continue;  // A without t is still no better than the best move
        for (auto B : capable_[t]) {
          if (B == A || evaluated_ >= tuning::kMoveBudget) continue;
          const auto& seqB = a.sequence[B];
          if (fin[B] >= best_max) continue;  // B only gets longer
          for (std::size_t k = 0; k <= seqB.size(); ++k) {
            if (!fits(seqB, k, t)) continue;
            scratch_b = seqB;
            scratch_b.insert(scratch_b.begin() + static_cast<std::ptrdiff_t>(k), t);
            const Millis nb = sequence_ms(B, scratch_b);
            const Millis mx = std::max(without, nb), sm = without + nb;
            if (mx < best_max || (mx == best_max && mx < worst && sm < best_sum)) {
              best_max = mx, best_sum = sm, best_a = scratch_a, best_b = scratch_b, best_B = B;
            }
          }
        }
        // swap t with a task u of another robot, each in the other's place
        for (auto B : capable_[t]) {
          if (B == A || evaluated_ >= tuning::kMoveBudget) continue;
          const auto& seqB = a.sequence[B];
          for (std::size_t j = 0; j < seqB.size(); ++j) {
            const auto u = seqB[j];
            if (!can[u][A] || is_goto_[u] != is_goto_[t]) continue;
            auto sa = seqA;
            sa[i] = u;
            auto sb = seqB;
            sb[j] = t;
            if (missions_[tasks_[u].mission].priority != missions_[tasks_[t].mission].priority) continue;
            const Millis na = sequence_ms(A, sa);
            if (na >= best_max) continue;
            const Millis nb = sequence_ms(B, sb);
            const Millis mx = std::max(na, nb), sm = na + nb;
            if (mx < best_max || (mx == best_max && mx < worst && sm < best_sum)) {
              best_max = mx, best_sum = sm, best_a = std::move(sa), best_b = std::move(sb), best_B = B;
            }
          }
        }
      }
      if (best_B == R || best_max >= worst) return;  // a local optimum
      a.sequence[A] = std::move(best_a);
      fin[A] = a.sequence[A].empty() ? 0 : sequence_ms(A, a.sequence[A]);
      if (best_B != A) {
        a.sequence[best_B] = std::move(best_b);
        fin[best_B] = sequence_ms(best_B, a.sequence[best_B]);
      }
    }
  }

  void greedy(std::vector<std::size_t> open, const std::vector<MissionSpec>& missions, Allocation& a) {
    std::stable_sort(open.begin(), open.end(), [&](std::size_t x, std::size_t y) {
      const auto px = missions[tasks_[x].mission].priority, py = missions[tasks_[y].mission].priority;
      if (px != py) return px > py;
      return is_goto_[x] < is_goto_[y];
    });
    std::vector<PlaceId> place(robots_.size());
    std::vector<Millis> time = ready_;
    for (std::size_t r = 0; r < robots_.size(); ++r) place[r] = w_.robot_place(robots_[r]);
    // Each task goes to the robot that would finish it first (the first in capable order on a tie). The
    // robots are tried in the order of a lower bound of that time, so that with many robots only the few
    // near the task are timed: the choice is the same as timing every one of them.
    using Cand = std::pair<Millis, std::size_t>;  // (lower bound, position in capable_[t])
    std::vector<Cand> cands;
    // the legs between a task's steps, as straight-line lower bounds (the same for every robot)
    auto rest_metres = [&](std::size_t t) {
      double sum = 0;
      const auto& steps = tasks_[t].steps;
      for (std::size_t i = 1; i < steps.size(); ++i) {
        double leg = INFINITY;
        for (const auto& a : steps[i - 1].spots)
          for (const auto& b : steps[i].spots) leg = std::min(leg, oracle_.metres_at_least(a.place, b.place));
        if (std::isfinite(leg)) sum += leg;
      }
      return sum;
    };
    for (auto t : open) {
      std::size_t best_r = capable_[t].front();
      Millis best_end = kInf;
      std::size_t best_pos = 0;
      PlaceId best_place;
      cands.clear();
      static const std::vector<Spot> kNone;
      const auto& steps = tasks_[t].steps;
      const auto& first = steps.empty() ? kNone : steps.front().spots;
      const double rest = rest_metres(t);
      for (std::size_t c = 0; c < capable_[t].size(); ++c) {
        auto r = capable_[t][c];
        if (!a.sequence[r].empty() && is_goto_[a.sequence[r].back()]) continue;  // a goto ends a sequence
        double metres = first.empty() ? 0.0 : INFINITY;
        for (const auto& sp : first) metres = std::min(metres, oracle_.metres_at_least(place[r], sp.place));
        const auto& rs = w_.robot(robots_[r]);
        Millis own = 0;
        for (std::size_t i = 0; i < steps.size(); ++i) own += step_ms(rs, steps[i], i + 1 == steps.size());
        // run_task rounds each leg (llround(x) >= x - 1/2): the sum less half a millisecond a leg bounds it
        const double travel = (metres + rest) / rs.speed * 1000.0 - 0.5 * static_cast<double>(steps.size()) - 1e-3;
        cands.push_back({time[r] + static_cast<Millis>(std::floor(travel)) + own, c});
      }
      std::make_heap(cands.begin(), cands.end(), std::greater<>{});
      while (!cands.empty()) {
        std::pop_heap(cands.begin(), cands.end(), std::greater<>{});
        auto [bound, c] = cands.back();
        cands.pop_back();
        if (bound > best_end) break;
        if (bound == best_end && c > best_pos) continue;
        auto r = capable_[t][c];
        auto [p, end] = run_task(r, place[r], time[r], t);
        if (end < best_end || (end == best_end && end < kInf && c < best_pos)) {
          best_end = end;
          best_r = r;
          best_pos = c;
          best_place = p;
        }
      }
      if (best_end >= kInf) continue;
      a.sequence[best_r].push_back(t);
      place[best_r] = best_place;
      time[best_r] = best_end;
    }
  }

  const World& w_;
  const std::vector<Task>& tasks_;
  const std::vector<RobotId>& robots_;
  const std::vector<MissionSpec>& missions_;
  const PlanOptions& opt_;
  DistanceOracle oracle_;
  std::vector<char> is_goto_;
  std::vector<Millis> ready_;  // by robot index
  std::vector<std::vector<std::size_t>> capable_;
  bool local_search_ = true;
  std::size_t evaluated_ = 0;
};

// ------------------------------------------------------------------------------------------------
// Coarse planning over stem places: each robot's route through stems (A* on the stem graph), timed,
// with exclusive objects (chargers) reserved in robot order so that the choice between waiting for a
// near charger and driving to a free far one is made here already.
struct StemVisit {
  PlaceId stem;
  Millis from, to;  // [enter start, leave end); to = kForever for the last stem
};

struct CoarseRoute {
  std::vector<Action> actions;
  std::vector<StemVisit> visits;
  std::vector<PlaceId> leaves;  // the leaf route alone, start to end
};

class CoarsePlanner {
 public:
  /// `ex` (may be null) runs the landmark searches of a large world in parallel.
  explicit CoarsePlanner(const World& w, Executor* ex = nullptr)
      : w_(w), g_(w.place_count()), parent_(w.place_count()), stamp_(w.place_count(), 0) {
    // the heuristic's tables depend on the site only: made once per site (continuous operation plans once
    // per arrival)
    h_ = w.site_memo<Heuristic>("planner.coarse-heuristic", [&] { return make_heuristic(w, ex); });
  }

  /// The robot's route through stems for its stages. The stem sequence and its timing are read off the
  /// robot's best leaf route alone (A*), so coarse times match what the fine level can achieve.
  CoarseRoute route(RobotId r, const std::vector<Stage>& stages,
                    std::unordered_map<std::uint32_t, std::vector<Interval>>& object_use, Millis t0 = 0) {
    CoarseRoute out;
    const auto& rs = w_.robot(r);
    PlaceId here = w_.robot_place(r);
    PlaceId stem = w_.stem_of(here);
    Millis t = t0, entered = t0;
    for (const auto& st : stages) {
      // choose the spot that completes first: travel + waiting for an exclusive object
      Millis best_done = kInf, best_start = 0;
      std::vector<PlaceId> best_path;
      const Spot* best_spot = nullptr;
      for (const auto& sp : st.spots) {
        auto path = leaf_path(r, here, sp.place);
        if (path.empty()) continue;
        Millis arrive = t;
        for (std::size_t i = 1; i < path.size(); ++i) arrive += leg(r, path[i - 1], path[i]);
        Millis start = arrive;
        if (st.exclusive_object && sp.object.valid()) {
          for (const auto& iv : object_use[sp.object.v])
            if (iv.to > start && iv.from < start + st.duration) start = iv.to;
        }
        Millis done = start + st.duration;
        if (done < best_done) {
          best_done = done;
          best_start = start;
          best_path = std::move(path);
          best_spot = &sp;
        }
      }
      if (!best_spot) continue;  // unreachable: the fine level reports it
      if (out.leaves.empty()) out.leaves.push_back(here);
      out.leaves.insert(out.leaves.end(), best_path.begin() + 1, best_path.end());
      for (std::size_t i = 1; i < best_path.size(); ++i) {
        Millis d = leg(r, best_path[i - 1], best_path[i]);
        auto next = w_.stem_of(best_path[i]);
        if (next != stem) {
          Action a;
          a.robot = r;
          a.type = ActionType::move;
          a.from = stem;
          a.place = next;
          a.start = t;
          a.duration = d;
          out.actions.push_back(a);
          out.visits.push_back({stem, entered, t + d});
          entered = t;
          stem = next;
        }
        t += d;
      }
      here = best_path.back();
      if (st.action == ActionType::pick_up || st.action == ActionType::drop_off || st.action == ActionType::charge) {
        Action a;
        a.robot = r;
        a.type = st.action == ActionType::drop_off ? ActionType::give : ActionType::take;
        a.place = stem;
        a.object = best_spot->object;
        a.start = best_start;
        a.duration = st.action == ActionType::pick_up    ? (rs.times.take > 0 ? rs.times.take : st.duration)
                     : st.action == ActionType::drop_off ? (rs.times.give > 0 ? rs.times.give : st.duration)
                                                         : st.duration;
        a.mission = st.mission;
        out.actions.push_back(a);
        if (st.action == ActionType::charge) {
          Action g = a;
          g.type = ActionType::give;
          g.start = a.end();
          g.duration = 0;
          out.actions.push_back(g);
        }
      }
      if (st.exclusive_object && best_spot->object.valid())
        object_use[best_spot->object.v].push_back({best_start, best_done, static_cast<std::int32_t>(r.v)});
      t = best_done;
    }
    out.visits.push_back({stem, entered, kForever});
    return out;
  }

 private:
  Millis leg(RobotId r, PlaceId a, PlaceId b) const {
    auto d = w_.distance(a, b);
    return d ? travel_ms(*d, w_.robot(r).speed) : 0;
  }

  /// A* over leaves for one robot alone, straight-line heuristic; reuses its buffers across calls.
  std::vector<PlaceId> leaf_path(RobotId r, PlaceId from, PlaceId to) {
    if (from == to) return {from};
    ++generation_;
    const auto& goal = w_.place(to).position;
    const std::size_t landmarks = h_->landmarks;
    const auto& landmark = h_->landmark;
    const double h_scale = h_->h_scale;
    std::array<double, tuning::kLandmarks> to_goal{};
    for (std::size_t l = 0; l < landmarks; ++l) to_goal[l] = landmark[to.v * tuning::kLandmarks + l];
    auto hfun = [&](PlaceId p) {
      if (landmarks == 0) {
        const auto& q = w_.place(p).position;
        return std::hypot(q.x - goal.x, q.y - goal.y) * h_scale;
      }
      // ALT (Goldberg & Harrelson 2005): |d(L, goal) - d(L, p)| <= d(p, goal) on the whole graph, and a
      // robot's own graph is a part of it, so this is admissible and consistent for every robot
      double h = 0;
      const double* at = &landmark[p.v * tuning::kLandmarks];
      for (std::size_t l = 0; l < landmarks; ++l)
        if (std::isfinite(at[l]) && std::isfinite(to_goal[l])) h = std::max(h, std::abs(to_goal[l] - at[l]));
      return h;
    };
    using QE = std::tuple<double, double, std::uint32_t>;
    std::priority_queue<QE, std::vector<QE>, std::greater<>> pq;
    auto touch = [&](std::uint32_t v) {
      if (stamp_[v] != generation_) {
        stamp_[v] = generation_;
        g_[v] = INFINITY;
      }
    };
    touch(from.v);
    g_[from.v] = 0;
    pq.push({hfun(from), 0, from.v});
    bool found = false;
    while (!pq.empty()) {
      auto [f, gu, u] = pq.top();
      pq.pop();
      if (gu != g_[u]) continue;
      if (u == to.v) {
        found = true;
        break;
      }
      for (const auto& nb : w_.neighbours(PlaceId{u})) {
        if (!w_.can_go_through(r, nb.place)) continue;
        touch(nb.place.v);
        double nd = gu + nb.distance;
        if (nd < g_[nb.place.v]) {
          g_[nb.place.v] = nd;
          parent_[nb.place.v] = u;
          pq.push({nd + hfun(nb.place), nd, nb.place.v});
        }
      }
    }
    if (!found) return {};
    std::vector<PlaceId> path{to};
    while (path.back() != from) path.push_back(PlaceId{parent_[path.back().v]});
    std::reverse(path.begin(), path.end());
    return path;
  }

  /// A* heuristic's tables. Large worlds: the straight line is a poor bound on grids (A* opens the whole
  /// rectangle between start and goal), so distances from a few landmarks at the corners and edge midpoints
  /// of the map are computed (one Dijkstra each) for the ALT bound.
  struct Heuristic {
    double h_scale = 1.0;  // straight-line distance is a lower bound only where no connection is shorter
    std::size_t landmarks = 0;
    std::vector<double> landmark;  // [place * kLandmarks + landmark]: metres, infinity when unreachable
  };

  static std::shared_ptr<const Heuristic> make_heuristic(const World& w, Executor* ex) {
    auto h = std::make_shared<Heuristic>();
    for (const auto& c : w.connections()) {
      auto a = w.find_place(c.from), b = w.find_place(c.to);
      if (!a || !b) continue;
      const auto& pa = w.place(*a).position;
      const auto& pb = w.place(*b).position;
      double e = std::hypot(pa.x - pb.x, pa.y - pb.y);
      if (e > 0) h->h_scale = std::min(h->h_scale, c.distance / e);
    }
    if (w.place_count() <= tuning::kLandmarkPlaces) return h;
    const auto& leaves = w.leaves();
    if (leaves.empty()) return h;
    double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
    for (auto l : leaves) {
      const auto& q = w.place(l).position;
      x0 = std::min(x0, q.x), y0 = std::min(y0, q.y), x1 = std::max(x1, q.x), y1 = std::max(y1, q.y);
    }
    const double xm = (x0 + x1) / 2, ym = (y0 + y1) / 2;
    const std::array<std::array<double, 2>, tuning::kLandmarks> targets{
        {{x0, y0}, {x1, y1}, {x1, y0}, {x0, y1}, {xm, y0}, {xm, y1}, {x0, ym}, {x1, ym}}};
    std::vector<PlaceId> picked;
    for (const auto& t : targets) {
      PlaceId best = leaves.front();
      double bd = INFINITY;
      for (auto l : leaves) {
        const auto& q = w.place(l).position;
        double d = (q.x - t[0]) * (q.x - t[0]) + (q.y - t[1]) * (q.y - t[1]);
        if (d < bd) bd = d, best = l;
      }
      if (std::find(picked.begin(), picked.end(), best) == picked.end()) picked.push_back(best);
    }
    h->landmarks = picked.size();
    std::vector<std::vector<double>> dist(h->landmarks);
    std::vector<std::function<void()>> work;
    for (std::size_t l = 0; l < h->landmarks; ++l)
      work.emplace_back([&w, &dist, &picked, l] {
        using QE = std::pair<double, std::uint32_t>;
        auto& d = dist[l];
        d.assign(w.place_count(), INFINITY);
        std::priority_queue<QE, std::vector<QE>, std::greater<>> pq;
        d[picked[l].v] = 0;
        pq.push({0, picked[l].v});
        while (!pq.empty()) {
          auto [du, u] = pq.top();
          pq.pop();
          if (du != d[u]) continue;
          for (const auto& nb : w.neighbours(PlaceId{u}))
            if (du + nb.distance < d[nb.place.v]) {
              d[nb.place.v] = du + nb.distance;
              pq.push({d[nb.place.v], nb.place.v});
            }
        }
      });
    if (ex)
      ex->run_all(work);
    else
      for (auto& job : work) job();
    h->landmark.assign(w.place_count() * tuning::kLandmarks, INFINITY);
    for (std::size_t l = 0; l < h->landmarks; ++l)
      for (std::size_t p = 0; p < w.place_count(); ++p) h->landmark[p * tuning::kLandmarks + l] = dist[l][p];
    return h;
  }

  const World& w_;
  std::shared_ptr<const Heuristic> h_;
  std::vector<double> g_;
  std::vector<std::uint32_t> parent_;
  std::vector<std::uint32_t> stamp_;
  std::uint32_t generation_ = 0;
};

// ------------------------------------------------------------------------------------------------
// Occupancy of robots outside the plan (fixed actions of kept groups, parked robots) in world places.
struct WorldReservations {
  std::vector<std::pair<std::uint32_t, Interval>> place;  // (world place, interval)
  std::vector<std::pair<std::uint32_t, Interval>> object;
};

/// `until`: the robot leaves its last place then (it is planned from there); kForever: it parks there.
void occupancy_of(const World& w, RobotId r, const std::vector<Action>& acts, Millis eps, WorldReservations& out,
                  Millis until = kForever) {
  PlaceId where = w.robot_place(r);
  for (const auto& a : acts)
    if (is_move(a.type)) {
      where = a.from;
      break;
    }
  Millis entered = 0;
  for (const auto& a : acts) {
    if (a.type == ActionType::goto_place) {
      out.place.push_back({where.v, {entered, a.end() + eps, static_cast<std::int32_t>(r.v)}});
      where = a.place;
      entered = a.start;
    } else if (a.type == ActionType::charge && a.object.valid()) {
      out.object.push_back({a.object.v, {a.start, a.end() + eps, static_cast<std::int32_t>(r.v)}});
    }
  }
  if (until > entered) out.place.push_back({where.v, {entered, until, static_cast<std::int32_t>(r.v)}});
}

Reservations localise(const World& w, const FineGraph& g, const WorldReservations& wr) {
  Reservations r;
  r.reset(g.size(), w.object_count());
  for (const auto& [p, iv] : wr.place)
    if (g.local[p] >= 0) planning::insert_sorted(r.place[static_cast<std::uint32_t>(g.local[p])], iv);
  for (const auto& [o, iv] : wr.object) planning::insert_sorted(r.object[o], iv);
  return r;
}

// ------------------------------------------------------------------------------------------------
struct GroupWork {
  std::vector<std::size_t> members;  // indices into the planned robots
  std::vector<PlaceId> stems;
  GroupResult result;
  bool failed_recorded = false;
};

/// One candidate of the improvement phase: an allocation to use instead of the allocator's, a seed that
/// shuffles the fine planner's priority order, and rings of neighbouring stems every group gets at once.
struct PipelineVariant {
  const std::vector<std::vector<std::size_t>>* allocation = nullptr;
  std::uint64_t order_seed = 0;
  int widen = 0;
  bool quick = false;        // only cheap searches (SearchLimits::quick): improvement candidates
  bool cbs_first = false;    // small groups: CBS before the prioritised rounds (SearchLimits::cbs_first)
  bool hierarchical = true;  // false: one group of every robot over every leaf (the flat planner's way)
  bool one_group = false;    // hierarchical: every group merged into one over their stems (and `widen` rings)
  /// Large-neighbourhood rounds after each group's plan (SearchLimits::neighbourhood_rounds), with this seed;
  /// 0: none.
  std::uint64_t neighbourhood_seed = 0;
};

class Pipeline {
 public:
  using Variant = PipelineVariant;

  Pipeline(const PlanRequest& req, Executor& ex, bool hierarchical, PipelineVariant variant = PipelineVariant{})
      : req_(req), w_(*req.world), ex_(ex), hierarchical_(hierarchical), variant_(variant),
        clock_(req.options.clock ? *req.options.clock : system_clock()) {
    limits_.epsilon = req.options.epsilon;
    limits_.max_expansions = req.options.max_expansions;
    limits_.group_expansions = req.options.group_expansions;
    limits_.clock = &clock_;
    limits_.cancel = req.options.cancel;
    limits_.order_seed = variant.order_seed;
    limits_.quick = variant.quick;
    limits_.cbs_first = variant.cbs_first;
    if (variant.neighbourhood_seed != 0) {
      limits_.neighbourhood_rounds = tuning::kNeighbourhoodRounds;
      limits_.neighbourhood_seed = variant.neighbourhood_seed;
    }
    if (req.options.deadline_ms > 0)
      limits_.deadline = clock_.steady_now() + std::chrono::milliseconds(req.options.deadline_ms);
  }

  Plan run() {
    const auto t_start = clock_.steady_now();
    Plan plan;
    plan.assignment.assign(req_.missions.size(), -1);

    // 1. goal generation
    auto t0 = clock_.steady_now();
    auto dec = decompose(w_, req_.missions);
    plan.failures = dec.failures;
    choose_robots();
    std::vector<char> being_planned(w_.robot_count(), 0);
    for (auto r : robots_) being_planned[r.v] = 1;
    for (auto& t : dec.tasks) {  // only robots being planned may take tasks
      std::vector<RobotId> keep;
      for (auto r : t.capable)
        if (being_planned[r.v]) keep.push_back(r);
      t.capable = std::move(keep);
    }
    std::vector<Task> tasks;
    for (auto& t : dec.tasks) {
      if (already_done(t)) {
        // the object already lies at its target: nothing to do, no robot sent (assignment stays -1)
        ++done_;
        continue;
      }
      if (t.capable.empty()) {
        plan.failures.push_back({req_.missions[t.mission].id, "no robot being planned can do it"});
      } else {
        tasks.push_back(std::move(t));
      }
    }
    plan.stats.times.goals_ms = ms_since(clock_, t0);

    // 2. allocation
    t0 = clock_.steady_now();
    // goto tasks last, so that a robot sent somewhere stays there
    std::stable_sort(tasks.begin(), tasks.end(), [&](const Task& a, const Task& b) {
      return (req_.missions[a.mission].type == MissionType::go_to) <
             (req_.missions[b.mission].type == MissionType::go_to);
    });
    std::vector<Millis> ready(robots_.size(), 0);
    for (std::size_t r = 0; r < robots_.size(); ++r) ready[r] = ready_at(robots_[r]);
    if (!first_) {
      Allocator alloc(w_, tasks, robots_, req_.missions, req_.options, ready);
      alloc.set_local_search(req_.options.allocation_local_search);
      allocation_ = alloc.run(req_.missions);
      capable_ = alloc.capable();
    }
    // a candidate of the improvement: the same request, so the first plan's allocation (and its distance
    // tables, local search and exhaustive search are not made again)
    auto allocation = first_ ? first_->allocation_ : allocation_;
    const auto& capable = first_ ? first_->capable_ : capable_;
    if (variant_.allocation) allocation.sequence = *variant_.allocation;
    alternatives_ = std::move(allocation.alternatives);
    plan.failures.insert(plan.failures.end(), allocation.failures.begin(), allocation.failures.end());
    jobs_.resize(robots_.size());
    for (std::size_t r = 0; r < robots_.size(); ++r) {
      jobs_[r].robot = robots_[r];
      jobs_[r].start = w_.robot_place(robots_[r]);
      jobs_[r].t0 = ready[r];
      for (auto t : allocation.sequence[r]) {
        auto st = stages_for(w_, robots_[r], tasks[t], req_.missions, req_.options);
        jobs_[r].stages.insert(jobs_[r].stages.end(), st.begin(), st.end());
        plan.assignment[tasks[t].mission] = static_cast<std::int32_t>(robots_[r].v);
        missions_of_[r].push_back(tasks[t].mission);
      }
    }
    plan.stats.times.allocation_ms = ms_since(clock_, t0);

    // the problem's own lower bound, over the tasks some robot can do (not fleetd's assignment); a
    // candidate's is the first plan's
    if (req_.options.true_bound) {
      if (!first_) {
        std::vector<planning::BoundTask> bt;
        for (std::size_t t = 0; t < tasks.size(); ++t) {
          if (capable[t].empty()) continue;
          planning::BoundTask b;
          b.task = &tasks[t];
          for (auto r : capable[t]) b.capable.push_back(robots_[r]);
          b.go_to = req_.missions[tasks[t].mission].type == MissionType::go_to;
          bt.push_back(std::move(b));
        }
        bound_ = planning::problem_bound(w_, bt, req_.fixed.empty() && req_.ready_at.empty());
      }
      const auto& bound = first_ ? first_->bound_ : bound_;
      plan.stats.true_lower_bound = bound.value;
      plan.stats.true_lower_bound_exact = bound.exact;
      plan.stats.fleet_bound = bound.fleet;
    }

    // fixed reservations: robots outside the plan
    build_fixed();

    // 3-4. coarse plan and grouping
    std::vector<GroupWork> groups;
    if (hierarchical_) {
      t0 = clock_.steady_now();
      auto routes = coarse(plan);
      plan.stats.times.coarse_ms = ms_since(clock_, t0);
      t0 = clock_.steady_now();
      groups = group(routes);
      if (variant_.one_group && groups.size() > 1) {
        for (std::size_t i = 1; i < groups.size(); ++i) {
          groups[0].members.insert(groups[0].members.end(), groups[i].members.begin(), groups[i].members.end());
          groups[0].stems.insert(groups[0].stems.end(), groups[i].stems.begin(), groups[i].stems.end());
        }
        groups.resize(1);
        std::sort(groups[0].members.begin(), groups[0].members.end());
        std::sort(groups[0].stems.begin(), groups[0].stems.end());
        groups[0].stems.erase(std::unique(groups[0].stems.begin(), groups[0].stems.end()), groups[0].stems.end());
      }
      plan.stats.times.grouping_ms = ms_since(clock_, t0);
      plan.stats.places_coarse = w_.stems().size();
    } else {
      GroupWork all;
      for (std::size_t r = 0; r < robots_.size(); ++r) all.members.push_back(r);
      all.stems = w_.stems();
      groups.push_back(std::move(all));
    }

    // 5-6. fine plans per group in parallel, merged until no two groups conflict
    t0 = clock_.steady_now();
    fine(groups, plan);
    plan.stats.times.fine_ms = ms_since(clock_, t0);

    // assemble
    t0 = clock_.steady_now();
    std::set<std::uint32_t> leaves_used;
    for (auto& gw : groups) {
      std::vector<RobotId> ids;
      for (auto m : gw.members) ids.push_back(robots_[m]);
      std::sort(ids.begin(), ids.end());
      plan.groups.push_back(ids);
      for (auto l : w_.submap(gw.stems)) leaves_used.insert(l.v);
      if (!gw.result.ok) continue;
      for (std::size_t k = 0; k < gw.members.size(); ++k) {
        const auto& p = gw.result.paths[k];
        if (k < gw.result.dropped.size() && gw.result.dropped[k])
          for (auto mi : missions_of_[gw.members[k]]) {
            plan.failures.push_back({req_.missions[mi].id,
                                     "robot " + w_.robot(robots_[gw.members[k]]).name +
                                         " found no conflict-free route among the other robots' plans; its missions "
                                         "were given up (" +
                                         gw.result.reason + ")" + blocked_by(gw, k),
                                     "", FailureCause::no_route});
            plan.assignment[mi] = -1;
          }
        plan.actions.insert(plan.actions.end(), p.actions.begin(), p.actions.end());
        plan.stats.assignment_solo = std::max(plan.stats.assignment_solo, p.alone);
        if (!p.actions.empty()) {
          plan.stats.makespan = std::max(plan.stats.makespan, p.finish);
          plan.stats.total_duration += p.finish;
        }
      }
      plan.stats.fine_expansions += gw.result.expansions;
    }
    std::sort(plan.groups.begin(), plan.groups.end());
    plan.stats.places_fine = leaves_used.size();
    std::stable_sort(plan.actions.begin(), plan.actions.end(), by_start_then_robot);
    std::stable_sort(plan.coarse.begin(), plan.coarse.end(), by_start_then_robot);

    // the last gate: the independent validator (with committed work of planned robots, the caller checks
    // the merge: the world here is the one after that work, which the fixed actions start before)
    auto verdict = has_commitments() ? ValidationResult{} : validate(w_, req_.missions, plan, req_.fixed);
    if (!verdict.ok()) {
      const auto& v = *verdict.violation;
      Plan bad;
      bad.status = PlanStatus::failed;
      bad.assignment.assign(req_.missions.size(), -1);
      for (const auto& m : req_.missions)
        bad.failures.push_back({m.id,
                                "internal error: the planned result failed validation (" + v.rule + ": " + v.message +
                                    "); nothing was planned",
                                "", FailureCause::internal});
      bad.stats = plan.stats;
      plan = std::move(bad);
    }
    plan.stats.times.merge_ms = ms_since(clock_, t0);
    std::size_t planned = done_;
    for (auto a : plan.assignment) planned += a >= 0 ? 1 : 0;
    plan.status = plan.failures.empty() ? PlanStatus::complete : planned > 0 ? PlanStatus::partial : PlanStatus::failed;
    if (req_.missions.empty()) plan.status = PlanStatus::complete;
    plan.stats.times.total_ms = ms_since(clock_, t_start);
    plan.stats.search_expansions = search_expansions_.load();
    return plan;
  }

 public:
  /// The exhaustive search's next best allocations (after run()), for the improvement phase.
  [[nodiscard]] const std::vector<std::vector<std::vector<std::size_t>>>& alternatives() const { return alternatives_; }
  /// Plan as a candidate of `first`'s request (which has run): its allocation and bound are taken from there.
  void reuse(const Pipeline& first) { first_ = &first; }

 private:
  /// What blocks a robot that gave up: a stage of its job whose every spot another robot of the group
  /// occupies for ever (parked there at the end of its plan). Empty when no such stage is found.
  std::string blocked_by(const GroupWork& gw, std::size_t k) const {
    const auto& job = jobs_[gw.members[k]];
    for (const auto& st : job.stages) {
      std::string who;
      bool all = !st.spots.empty();
      for (const auto& sp : st.spots) {
        std::string here;
        for (std::size_t o = 0; o < gw.members.size() && here.empty(); ++o) {
          if (o == k || o >= gw.result.paths.size()) continue;
          for (const auto& [place, iv] : gw.result.paths[o].occupancy)
            if (place == sp.place.v && iv.to >= kForever) {
              here = "robot " + w_.robot(robots_[gw.members[o]]).name + " stays for ever on " + w_.place(sp.place).name;
              break;
            }
        }
        if (here.empty()) {
          all = false;
          break;
        }
        if (who.empty()) who = here;
      }
      if (all) return "; blocked: " + who + ", where it has to " + std::string(to_string(st.action));
    }
    return "";
  }

  /// A delivery whose object lies (not carried) at its target already: the validator's own test.
  bool already_done(const Task& t) const {
    const auto& m = req_.missions[t.mission];
    if (m.type != MissionType::delivery || !t.carried.valid() || w_.object_holder(t.carried)) return false;
    const auto at = w_.object_place(t.carried);
    const auto target = w_.find_place(m.target);
    return at && target && at->valid() && (*at == *target || w_.stem_of(*at) == *target);
  }

  void choose_robots() {
    if (!req_.robots.empty()) {
      for (auto r : req_.robots)
        if (r.valid() && r.v < w_.robot_count() && w_.robot_available(r)) robots_.push_back(r);
    } else {
      std::set<std::uint32_t> fixed;
      for (const auto& a : req_.fixed) fixed.insert(a.robot.v);
      for (std::uint32_t r = 0; r < w_.robot_count(); ++r)
        if (w_.robot_available(RobotId{r}) && !fixed.count(r)) robots_.push_back(RobotId{r});
    }
    std::sort(robots_.begin(), robots_.end());
    robots_.erase(std::unique(robots_.begin(), robots_.end()), robots_.end());
    missions_of_.assign(robots_.size(), {});
  }

  [[nodiscard]] Millis ready_at(RobotId r) const {
    return r.v < req_.ready_at.size() ? std::max<Millis>(0, req_.ready_at[r.v]) : 0;
  }

  /// Continuous operation: the world is the one after the committed work, which the fixed actions start
  /// before, so they cannot be checked against it here.
  [[nodiscard]] bool has_commitments() const { return !req_.ready_at.empty() && !req_.fixed.empty(); }

  void build_fixed() {
    // each robot's fixed actions in start order (continuous operation: every kept robot's committed work)
    std::vector<std::uint32_t> order(req_.fixed.size());
    std::iota(order.begin(), order.end(), 0u);
    std::stable_sort(order.begin(), order.end(), [&](std::uint32_t x, std::uint32_t y) {
      const auto& a = req_.fixed[x];
      const auto& b = req_.fixed[y];
      return a.robot.v != b.robot.v ? a.robot.v < b.robot.v : a.start < b.start;
    });
    fixed_.place.reserve(fixed_.place.size() + req_.fixed.size() + w_.robot_count());
    std::vector<Action> acts;
    std::size_t k = 0;
    for (std::uint32_t r = 0; r < w_.robot_count(); ++r) {
      acts.clear();
      for (; k < order.size() && req_.fixed[order[k]].robot.v <= r; ++k)
        if (req_.fixed[order[k]].robot.v == r) acts.push_back(req_.fixed[order[k]]);
      const bool planned = std::binary_search(robots_.begin(), robots_.end(), RobotId{r});
      if (planned && acts.empty()) continue;
      // a planned robot's committed work: it holds its places until it is free, then its new plan takes over
      occupancy_of(w_, RobotId{r}, acts, req_.options.epsilon, fixed_, planned ? ready_at(RobotId{r}) : kForever);
    }
  }

  std::vector<CoarseRoute> coarse(Plan& plan) {
    CoarsePlanner cp(w_, robots_.size() * w_.place_count() >= tuning::kParallelCoarse ? &ex_ : nullptr);
    std::unordered_map<std::uint32_t, std::vector<Interval>> object_use;
    for (const auto& [o, iv] : fixed_.object) object_use[o].push_back(iv);
    std::vector<CoarseRoute> routes(robots_.size());
    estimate_.assign(robots_.size(), 0);
    // Only robots with an exclusive object (a charger) depend on the robots before them (object_use, in
    // robot order). On large requests the others are routed in parallel first, each chunk with its own
    // copy of the planner's buffers; the result is the same as in one loop.
    auto exclusive = [&](std::size_t r) {
      return std::any_of(jobs_[r].stages.begin(), jobs_[r].stages.end(),
                         [](const Stage& st) { return st.exclusive_object; });
    };
    const bool parallel = robots_.size() * w_.place_count() >= tuning::kParallelCoarse;
    if (parallel) {
      std::vector<std::function<void()>> work;
      for (std::size_t c = 0; c < tuning::kChunks; ++c)
        work.emplace_back([&, c] {
          CoarsePlanner mine(cp);
          std::unordered_map<std::uint32_t, std::vector<Interval>> unused;  // never read without a charger
          for (std::size_t r = c; r < robots_.size(); r += tuning::kChunks)
            if (!exclusive(r)) routes[r] = mine.route(robots_[r], jobs_[r].stages, unused, jobs_[r].t0);
        });
      ex_.run_all(work);
    }
    for (std::size_t r = 0; r < robots_.size(); ++r) {
      if (!parallel || exclusive(r)) routes[r] = cp.route(robots_[r], jobs_[r].stages, object_use, jobs_[r].t0);
      jobs_[r].route = routes[r].leaves;
      for (const auto& a : routes[r].actions) estimate_[r] = std::max(estimate_[r], a.end());
    }
    // label moves into a stem another robot is in at the time as move_same
    std::unordered_map<std::uint32_t, std::vector<std::pair<std::size_t, StemVisit>>> by_stem;
    for (std::size_t r = 0; r < routes.size(); ++r)
      for (const auto& v : routes[r].visits) by_stem[v.stem.v].push_back({r, v});
    for (std::size_t r = 0; r < routes.size(); ++r) {
      for (auto& a : routes[r].actions) {
        if (a.type != ActionType::move) continue;
        for (const auto& [other, v] : by_stem[a.place.v])
          if (other != r && v.from <= a.start && a.start < v.to) a.type = ActionType::move_same;
        plan.coarse.push_back(a);
      }
      for (const auto& a : routes[r].actions)
        if (a.type != ActionType::move && a.type != ActionType::move_same) plan.coarse.push_back(a);
    }
    return routes;
  }

  std::vector<GroupWork> group(const std::vector<CoarseRoute>& routes) {
    UnionFind uf(robots_.size());
    std::unordered_map<std::uint32_t, std::vector<std::pair<StemVisit, std::size_t>>> by_stem;
    for (std::size_t r = 0; r < routes.size(); ++r)
      for (const auto& v : routes[r].visits) by_stem[v.stem.v].push_back({v, r});
    for (auto& [stem, vs] : by_stem) {
      std::sort(vs.begin(), vs.end(), [](const auto& a, const auto& b) { return a.first.from < b.first.from; });
      Millis reach = -1;
      std::size_t owner = 0;
      for (const auto& [v, r] : vs) {
        if (v.from < reach) uf.unite(static_cast<std::uint32_t>(owner), static_cast<std::uint32_t>(r));
        if (v.to > reach) {
          reach = v.to;
          owner = r;
        }
      }
    }
    std::map<std::uint32_t, GroupWork> g;
    for (std::size_t r = 0; r < robots_.size(); ++r) {
      auto& gw = g[uf.find(static_cast<std::uint32_t>(r))];
      gw.members.push_back(r);
      for (const auto& v : routes[r].visits) gw.stems.push_back(v.stem);
    }
    std::vector<GroupWork> out;
    for (auto& [root, gw] : g) {
      std::sort(gw.stems.begin(), gw.stems.end());
      gw.stems.erase(std::unique(gw.stems.begin(), gw.stems.end()), gw.stems.end());
      out.push_back(std::move(gw));
    }
    return out;
  }

  /// Stems next to any of `stems`: a ring more room when a group cannot be solved inside its own stems.
  std::vector<PlaceId> widen(const std::vector<PlaceId>& stems) const {
    std::vector<PlaceId> out = stems;
    for (auto s : stems)
      for (const auto& nb : w_.stem_neighbours(s)) out.push_back(nb.place);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

  void solve_group(GroupWork& gw) {
    std::vector<Job> jobs;
    for (auto m : gw.members) jobs.push_back(jobs_[m]);
    if (hierarchical_)
      for (int i = 0; i < variant_.widen && gw.stems.size() < w_.stems().size(); ++i) gw.stems = widen(gw.stems);
    for (int ring = 0;; ++ring) {
      FineGraph g(w_, w_.submap(gw.stems));
      auto fixed = localise(w_, g, fixed_);
      for (const auto& [p, iv] : failed_parked_.place)
        if (g.local[p] >= 0) planning::insert_sorted(fixed.place[static_cast<std::uint32_t>(g.local[p])], iv);
      std::vector<Millis> estimate;
      if (!estimate_.empty())
        for (auto m : gw.members) estimate.push_back(estimate_[m]);
      auto limits = limits_;
      // giving up missions is for the widest map only: first try more room
      limits.allow_drops = !hierarchical_ || ring >= 2 || gw.stems.size() == w_.stems().size();
      gw.result = planning::plan_group(w_, g, jobs, estimate, fixed, limits);
      search_expansions_ += gw.result.expansions;
      if (gw.result.ok) {
        // paths hold local place indices; translate occupancy to world places for the merge check
        for (auto& p : gw.result.paths)
          for (auto& [place, iv] : p.occupancy) place = g.places[place].v;
        return;
      }
      if (!hierarchical_ || ring >= 2 || gw.stems.size() == w_.stems().size()) return;
      gw.stems = ring == 1 ? w_.stems() : widen(gw.stems);
    }
  }

  void fine(std::vector<GroupWork>& groups, Plan& plan) {
    std::vector<char> dirty(groups.size(), 1);
    for (std::size_t round = 0;; ++round) {
      std::vector<std::function<void()>> work;
      std::size_t effort = 0;  // leaves x robots: a rough size of the fine searches to run
      for (std::size_t i = 0; i < groups.size(); ++i)
        if (dirty[i]) {
          work.emplace_back([this, &groups, i] { solve_group(groups[i]); });
          effort += w_.submap(groups[i].stems).size() * groups[i].members.size();
        }
      // Handing sub-millisecond searches to other threads costs more than it saves on a loaded machine.
      if (work.size() > 1 && effort >= tuning::kParallelEffort) {
        ex_.run_all(work);
      } else {
        for (auto& job : work) job();
      }
      plan.stats.merge_rounds = round;

      // groups that could not be planned: their robots stay where they are; their missions fail
      bool new_failures = false;
      for (auto& gw : groups) {
        if (gw.result.ok || gw.failed_recorded) continue;
        gw.failed_recorded = true;
        new_failures = true;
        for (auto m : gw.members) {
          WorldReservations parked;
          occupancy_of(w_, robots_[m], {}, req_.options.epsilon, parked);
          failed_parked_.place.insert(failed_parked_.place.end(), parked.place.begin(), parked.place.end());
          for (auto mi : missions_of_[m]) {
            plan.failures.push_back({req_.missions[mi].id, gw.result.reason, "", gw.result.cause});
            plan.assignment[mi] = -1;
          }
        }
      }

      // merge: groups whose fine plans meet become one group and are planned again
      UnionFind uf(groups.size());
      std::unordered_map<std::uint32_t, std::vector<std::pair<Interval, std::size_t>>> by_place;
      for (std::size_t i = 0; i < groups.size(); ++i) {
        if (!groups[i].result.ok) continue;
        for (const auto& p : groups[i].result.paths)
          for (const auto& [place, iv] : p.occupancy) by_place[place].push_back({iv, i});
      }
      for (const auto& [o, iv] : failed_parked_.place) by_place[o].push_back({iv, groups.size()});
      bool conflict = false;
      std::vector<char> touches_failed(groups.size(), 0);
      for (auto& [place, vs] : by_place) {
        std::sort(vs.begin(), vs.end(), [](const auto& a, const auto& b) { return a.first.from < b.first.from; });
        for (std::size_t a = 0; a < vs.size(); ++a)
          for (std::size_t b = a + 1; b < vs.size() && vs[b].first.from < vs[a].first.to; ++b) {
            if (vs[a].second == vs[b].second) continue;
            conflict = true;
            if (vs[a].second == groups.size())
              touches_failed[vs[b].second] = 1;
            else if (vs[b].second == groups.size())
              touches_failed[vs[a].second] = 1;
            else
              uf.unite(static_cast<std::uint32_t>(vs[a].second), static_cast<std::uint32_t>(vs[b].second));
          }
      }
      // chargers shared across groups
      std::unordered_map<std::uint32_t, std::vector<std::pair<Interval, std::size_t>>> by_object;
      for (std::size_t i = 0; i < groups.size(); ++i)
        if (groups[i].result.ok)
          for (const auto& p : groups[i].result.paths)
            for (const auto& [o, iv] : p.uses) by_object[o].push_back({iv, i});
      for (auto& [o, vs] : by_object)
        for (std::size_t a = 0; a < vs.size(); ++a)
          for (std::size_t b = a + 1; b < vs.size(); ++b)
            if (vs[a].second != vs[b].second && vs[a].first.from < vs[b].first.to &&
                vs[b].first.from < vs[a].first.to) {
              conflict = true;
              uf.unite(static_cast<std::uint32_t>(vs[a].second), static_cast<std::uint32_t>(vs[b].second));
            }
      if (!conflict && !new_failures) return;
      if (!conflict) {
        // a failed group parks its robots: every other group is planned again around them
        std::fill(dirty.begin(), dirty.end(), 0);
        for (std::size_t i = 0; i < groups.size(); ++i) dirty[i] = groups[i].result.ok ? 1 : 0;
        if (round > groups.size() + 4) return;
        continue;
      }
      std::map<std::uint32_t, GroupWork> merged;
      std::map<std::uint32_t, std::size_t> sizes;
      for (std::size_t i = 0; i < groups.size(); ++i) ++sizes[uf.find(static_cast<std::uint32_t>(i))];
      std::vector<GroupWork> next;
      std::vector<char> next_dirty;
      for (std::size_t i = 0; i < groups.size(); ++i) {
        auto root = uf.find(static_cast<std::uint32_t>(i));
        if (sizes[root] == 1) {
          next.push_back(std::move(groups[i]));
          next_dirty.push_back(touches_failed[i] && next.back().result.ok);
          continue;
        }
        auto& m = merged[root];
        m.members.insert(m.members.end(), groups[i].members.begin(), groups[i].members.end());
        m.stems.insert(m.stems.end(), groups[i].stems.begin(), groups[i].stems.end());
      }
      for (auto& [root, m] : merged) {
        std::sort(m.members.begin(), m.members.end());
        std::sort(m.stems.begin(), m.stems.end());
        m.stems.erase(std::unique(m.stems.begin(), m.stems.end()), m.stems.end());
        next.push_back(std::move(m));
        next_dirty.push_back(1);
      }
      groups = std::move(next);
      dirty = std::move(next_dirty);
      if (round > 4 * robots_.size() + 8) return;  // cannot happen: groups only merge
    }
  }

  const PlanRequest& req_;
  const World& w_;
  Executor& ex_;
  bool hierarchical_;
  Variant variant_;
  const Clock& clock_;
  planning::SearchLimits limits_;
  std::vector<RobotId> robots_;
  std::vector<Job> jobs_;
  std::vector<Millis> estimate_;  // per robot: its route time alone (coarse), to order prioritised planning
  std::vector<std::vector<std::size_t>> missions_of_;
  WorldReservations fixed_;
  WorldReservations failed_parked_;
  std::size_t done_ = 0;                           // deliveries already at their target
  std::atomic<std::size_t> search_expansions_{0};  // every fine search, failed ones included
  std::vector<std::vector<std::vector<std::size_t>>> alternatives_;
  const Pipeline* first_ = nullptr;  // reuse(): the allocation and bound below are first_'s
  Allocation allocation_;            // the allocator's, before a variant's allocation replaces the sequence
  std::vector<std::vector<std::size_t>> capable_;  // per task: the robots (indices) that can do it
  planning::ProblemBound bound_;
};

/// Is plan a better than plan b? Fewer missions given up, then a shorter makespan, then a smaller total.
bool better(const Plan& a, const Plan& b) {
  if (a.failures.size() != b.failures.size()) return a.failures.size() < b.failures.size();
  if (a.stats.makespan != b.stats.makespan) return a.stats.makespan < b.stats.makespan;
  return a.stats.total_duration < b.stats.total_duration;
}

Plan solve_anytime(const PlanRequest& req, Executor& ex, bool hierarchical, bool one_by_one = true);

/// For a delivery that could not be planned after the plan: a go_to mission for each robot that stands
/// where the delivery picks up its object or drops it off, or on the fewest-moves way between the two, to
/// the nearest free place it can reach that is none of these (a dead end first: there it stands in no one's
/// way). Empty when no robot stands there.
std::vector<MissionSpec> step_aside_missions(const World& w, const MissionSpec& m) {
  std::vector<MissionSpec> out;
  if (m.type != MissionType::delivery) return out;
  const auto o = w.find_object(m.object);
  const auto target = w.find_place(m.target);
  if (!o || !target) return out;
  std::set<std::uint32_t> needed{target->v};
  for (auto p : w.use_places(*o)) needed.insert(p.v);
  if (auto at = w.object_place(*o)) {
    needed.insert(at->v);
    // and the loaded leg's fewest-moves way (any robot's: the places themselves, not who may pass)
    std::vector<std::int64_t> parent(w.place_count(), -1);
    std::vector<PlaceId> queue{*at};
    parent[at->v] = at->v;
    for (std::size_t k = 0; k < queue.size() && parent[target->v] < 0; ++k)
      for (const auto& n : w.neighbours(queue[k]))
        if (parent[n.place.v] < 0) {
          parent[n.place.v] = queue[k].v;
          queue.push_back(n.place);
        }
    if (parent[target->v] >= 0)
      for (auto v = static_cast<std::int64_t>(target->v); v != static_cast<std::int64_t>(at->v); v = parent[v])
        needed.insert(static_cast<std::uint32_t>(v));
  }
  std::set<std::uint32_t> occupied;
  for (std::uint32_t r = 0; r < w.robot_count(); ++r) occupied.insert(w.robot_place(RobotId{r}).v);
  for (std::uint32_t r = 0; r < w.robot_count(); ++r) {
    const RobotId rid{r};
    const auto start = w.robot_place(rid);
    if (!needed.contains(start.v) || !w.robot_available(rid)) continue;
    // breadth first over places it may go through and no other robot stands on
    std::vector<PlaceId> order{start};
    std::set<std::uint32_t> seen{start.v};
    for (std::size_t k = 0; k < order.size(); ++k)
      for (const auto& n : w.neighbours(order[k]))
        if (!seen.contains(n.place.v) && !occupied.contains(n.place.v) && w.can_go_through(rid, n.place)) {
          seen.insert(n.place.v);
          order.push_back(n.place);
        }
    std::optional<PlaceId> dest;
    for (auto p : order)
      if (!needed.contains(p.v) && w.neighbours(p).size() == 1) {
        dest = p;
        break;
      }
    for (std::size_t k = 1; !dest && k < order.size(); ++k)
      if (!needed.contains(order[k].v)) dest = order[k];
    if (!dest) continue;
    MissionSpec g;
    g.id = m.id + "~aside~" + w.robot(rid).name;
    g.type = MissionType::go_to;
    g.robot = w.robot(rid).name;
    g.place = w.place(*dest).name;
    out.push_back(std::move(g));
    occupied.erase(start.v);
    occupied.insert(dest->v);
  }
  return out;
}

/// Nothing given up that can be done one robot at a time: the missions the search gave up (no conflict-free
/// route among the others' plans) are planned again after the plan ends, one mission per solve, from where
/// the plan leaves robots and objects, while every other robot stands still (or steps aside: in the
/// improvement's one-group candidate, or sent by step_aside_missions when the delivery alone finds no way).
/// Each one that is planned so is appended after the last action, and
/// the whole plan is validated again. A slow plan for those missions, where the other was none; the plan
/// before is kept if nothing more is planned or the merge does not validate. Only for a plan of its own
/// (no fixed actions of others, no committed work) with deliveries and moves only: the effects replayed are
/// those of goto, pick-up and drop-off (apply_effect).
Plan complete_one_by_one(const PlanRequest& req, Executor& ex, bool hierarchical, Plan best,
                         std::chrono::steady_clock::time_point end, const Clock& clock) {
  if (best.failures.empty() || !req.fixed.empty() || !req.ready_at.empty() || best.actions.empty()) return best;
  const auto replayable = [](const Action& a) {
    return a.type == ActionType::goto_place || a.type == ActionType::pick_up || a.type == ActionType::drop_off ||
           a.type == ActionType::complete || a.type == ActionType::visit;  // a visit changes nothing
  };
  if (!std::all_of(best.actions.begin(), best.actions.end(), replayable)) return best;
  std::vector<std::size_t> todo;
  for (const auto& f : best.failures) {
    if (f.cause != FailureCause::no_route) continue;
    for (std::size_t i = 0; i < req.missions.size(); ++i)
      if (req.missions[i].id == f.mission) todo.push_back(i);
  }
  if (todo.empty()) return best;
  WorldSpec spec = req.world->spec();
  for (const auto& a : best.actions) apply_effect(spec, *req.world, a);
  Plan merged = best;
  Millis t = best.stats.makespan;
  bool changed = false;
  for (auto mi : todo) {
    if (clock.steady_now() >= end || (req.options.cancel && req.options.cancel->load())) break;
    std::optional<World> w;
    try {
      w.emplace(*req.world, spec);
    } catch (const std::exception&) {
      break;  // the replayed state is not a world (cannot happen with valid effects): keep what there is
    }
    PlanRequest sub;
    sub.world = &*w;
    sub.missions = {req.missions[mi]};
    sub.robots = req.robots;
    sub.options = req.options;
    if (req.options.deadline_ms > 0)
      sub.options.deadline_ms =
          std::max<Millis>(1, std::chrono::duration_cast<std::chrono::milliseconds>(end - clock.steady_now()).count());
    Plan p = solve_anytime(sub, ex, hierarchical, false);
    if (!p.failures.empty()) {
      // robots standing where the delivery has to pick up or drop off go aside first, in the same solve
      auto aside = step_aside_missions(*w, req.missions[mi]);
      if (aside.empty()) continue;
      sub.missions.insert(sub.missions.end(), aside.begin(), aside.end());
      p = solve_anytime(sub, ex, hierarchical, false);
    }
    if (!p.failures.empty() || p.actions.empty() || !std::all_of(p.actions.begin(), p.actions.end(), replayable))
      continue;
    const Millis shift = t + req.options.epsilon;
    // the mission's actions take its index; a step-aside's moves are pure moves, its visit and marker dropped
    const auto own = [&](Action& a) {
      if (a.mission > 0 && (a.type == ActionType::complete || a.type == ActionType::visit)) return false;
      a.start += shift;
      a.mission = a.mission == 0 ? static_cast<std::int32_t>(mi) : -1;
      return true;
    };
    for (auto a : p.actions) {
      if (!own(a)) continue;
      apply_effect(spec, *w, a);
      merged.actions.push_back(a);
    }
    for (auto a : p.coarse)
      if (own(a)) merged.coarse.push_back(a);
    if (!p.assignment.empty()) merged.assignment[mi] = p.assignment[0];
    std::erase_if(merged.failures, [&](const MissionFailure& f) { return f.mission == req.missions[mi].id; });
    t = shift + p.stats.makespan;
    changed = true;
  }
  if (!changed) return best;
  std::stable_sort(merged.actions.begin(), merged.actions.end(), by_start_then_robot);
  std::stable_sort(merged.coarse.begin(), merged.coarse.end(), by_start_then_robot);
  summarise_merged(merged, best.stats);
  if (!validate(*req.world, req.missions, merged).ok()) return best;
  return merged;
}

/// The first plan (deterministic budgets), then anytime improvement while the deadline allows: other
/// allocations (the exhaustive search's next best), the fine planner's priority order shuffled by seeds
/// drawn from PlanOptions::seed, and groups given more room from the start. Each candidate is a whole
/// validated plan; a better one replaces the kept one, so the first valid plan is never lost. Missions
/// still given up then are tried one at a time after the plan (complete_one_by_one), unless `one_by_one`
/// is off (that is such a solve).
Plan solve_anytime(const PlanRequest& req, Executor& ex, bool hierarchical, bool one_by_one) {
  const Clock& clock = req.options.clock ? *req.options.clock : system_clock();
  const auto t0 = clock.steady_now();
  Pipeline first(req, ex, hierarchical, PipelineVariant{nullptr, 0, 0, false});
  Plan best = first.run();
  best.stats.first_plan_ms = best.stats.times.total_ms;
  const auto& st = best.stats;
  // improvement only where a round is cheap (a deterministic size rule) and the plan is not at the bound
  const bool small = req.world->robot_count() * req.world->leaves().size() <= tuning::kImproveSize;
  const bool at_bound =
      best.failures.empty() && st.makespan <= st.true_lower_bound + st.true_lower_bound / tuning::kNearBound;
  const auto end = req.options.deadline_ms > 0 ? t0 + std::chrono::milliseconds(req.options.deadline_ms)
                                               : std::chrono::steady_clock::time_point::max();
  const auto finish = [&](Plan p) {
    if (!one_by_one || p.failures.empty()) return p;
    p = complete_one_by_one(req, ex, hierarchical, std::move(p), end, clock);
    p.stats.times.total_ms = ms_since(clock, t0);  // the whole solve, the one-at-a-time part included
    return p;
  };
  if (!req.options.improve || !small || at_bound || best.actions.empty()) return finish(std::move(best));
  // the candidates, a program per allocation tried
  std::vector<std::vector<Pipeline::Variant>> programs;
  const auto alternatives = first.alternatives();  // stays alive for the candidates' pointers
  std::mt19937_64 rng(req.options.seed);
  if (!best.failures.empty()) {
    // missions given up (or impossible): more room, which is what can change that: rings of stems around
    // each group, then every robot in one group over every leaf with CBS first (idle robots step aside
    // there, out of dead ends too, where the groups' own stems or a prioritised order left no way)
    programs.emplace_back();
    if (hierarchical)
      for (int widen = 1; widen <= 2; ++widen) programs.back().push_back({nullptr, 0, widen, true});
    programs.back().push_back({nullptr, 0, 0, true, true, false});
  } else {
    // Every allocation gets the same program: the first plan's, then the exhaustive search's next best
    // (alone, an allocation's robots may take longer than the first's, and still meet less): its
    // priority order shuffled, with more room, and last (the dearest) CBS first, then every group as one.
    std::vector<const std::vector<std::vector<std::size_t>>*> allocations{nullptr};
    for (const auto& a : alternatives) allocations.push_back(&a);
    for (const auto* a : allocations) {
      programs.emplace_back();
      auto& c = programs.back();
      for (int widen = 0; widen <= (hierarchical ? 2 : 0); ++widen) {
        if (widen > 0 || a) c.push_back({a, 0, widen, true});
        for (int k = 0; k < tuning::kSeedsPerRing; ++k) c.push_back({a, rng() | 1, widen, true});
      }
      // CBS first where a prioritised round made a robot wait long for one planned before it (groups of
      // up to kCbsMaxRobots; larger groups run their quick rounds again); and when every robot fits in one
      // CBS group, every group as one over their stems, then with a ring more, where a group's own stems
      // left no room to pass (still hierarchical: fewer places than flat)
      c.push_back({a, 0, 0, true, true, true});
      if (hierarchical && req.world->robot_count() <= tuning::kCbsMaxRobots)
        for (int widen = 0; widen <= 1; ++widen) c.push_back({a, 0, widen, true, true, true, true});
    }
  }
  // a deterministic effort cap besides the deadline: the first allocation's program's searches together at
  // most kImproveEffort times the first plan's, each other allocation's kAlternativeEffort times
  const std::size_t first_fine = std::max<std::size_t>(best.stats.fine_expansions, tuning::kImproveEffortFloor);
  const std::size_t effort_cap = tuning::kImproveEffort * first_fine;
  const std::size_t alternative_cap = tuning::kAlternativeEffort * first_fine;
  const std::size_t first_effort = best.stats.search_expansions;
  std::size_t rounds = 0, effort = 0;  // effort: every candidate's searches
  // every complete candidate (the first plan's too), by makespan then total: the best few get the
  // large-neighbourhood rounds below
  struct Tried {
    Millis makespan, total;
    Pipeline::Variant variant;
  };
  std::vector<Tried> tried;
  if (best.failures.empty()) tried.push_back({best.stats.makespan, best.stats.total_duration, {}});
  const auto stopped = [&] { return clock.steady_now() >= end || (req.options.cancel && req.options.cancel->load()); };
  // one candidate: its searches within `cap`, its deadline what is left of the phase's; its plan replaces the
  // kept one if it is better (one that planned nothing is not counted)
  const auto try_candidate = [&](const Pipeline::Variant& v, std::size_t cap) {
    PlanRequest sub = req;
    sub.options.group_expansions = std::min(req.options.group_expansions, cap);
    sub.options.max_expansions = std::min(req.options.max_expansions, cap);
    if (req.options.deadline_ms > 0)
      sub.options.deadline_ms =
          std::max<Millis>(1, std::chrono::duration_cast<std::chrono::milliseconds>(end - clock.steady_now()).count());
    Pipeline candidate(sub, ex, hierarchical && v.hierarchical, v);
    candidate.reuse(first);
    auto p = candidate.run();
    if (p.status == PlanStatus::failed && !req.missions.empty()) return;
    ++rounds;
    effort += p.stats.search_expansions;
    if (p.failures.empty()) tried.push_back({p.stats.makespan, p.stats.total_duration, v});
    if (better(p, best)) {
      p.stats.first_plan_ms = best.stats.first_plan_ms;
      p.stats.times.allocation_ms = best.stats.times.allocation_ms;  // the first plan's, which it reused
      best = std::move(p);
    }
  };
  const auto near_bound = [&] {
    return best.failures.empty() &&
           best.stats.makespan <= best.stats.true_lower_bound + best.stats.true_lower_bound / tuning::kNearBound;
  };
  for (std::size_t pi = 0; pi < programs.size(); ++pi) {
    const auto& program = programs[pi];
    const std::size_t before = effort;
    const std::size_t cap = pi == 0 ? effort_cap : alternative_cap;
    for (const auto& v : program) {
      if (stopped() || near_bound() || effort - before > cap) break;
      try_candidate(v, cap - (effort - before));  // each candidate within what is left of the cap
    }
  }
  // Last, the best candidate of each allocation again with large-neighbourhood rounds after each group's
  // plan (the same plan first, the searches being deterministic; then the robots that end last planned
  // again among the others): the kept plan's first, then the others by makespan, since another allocation
  // or order may be the better start (case 2.4: the second-best allocation's candidate ends at 96.8 s, its
  // rounds at 90.2 s). Each has the whole effort cap (the candidates above may have used theirs up), the
  // phase at most kNeighbourhoodCandidates.
  std::stable_sort(tried.begin(), tried.end(), [](const Tried& a, const Tried& b) {
    return a.makespan != b.makespan ? a.makespan < b.makespan : a.total < b.total;
  });
  // one a different allocation each (the first plan's is the allocator's: a null one)
  std::vector<const std::vector<std::vector<std::size_t>>*> seen;
  std::erase_if(tried, [&](const Tried& t) {
    if (std::find(seen.begin(), seen.end(), t.variant.allocation) != seen.end()) return true;
    seen.push_back(t.variant.allocation);
    return false;
  });
  if (tried.size() > tuning::kNeighbourhoodCandidates) tried.resize(tuning::kNeighbourhoodCandidates);
  const auto starts = std::move(tried);
  for (const auto& t : starts) {
    if (stopped() || near_bound()) break;
    auto v = t.variant;
    v.neighbourhood_seed = rng() | 1;
    try_candidate(v, effort_cap);
  }
  best.stats.improvement_rounds = rounds;
  best.stats.search_expansions = first_effort + effort;
  best.stats.times.total_ms = ms_since(clock, t0);
  return finish(std::move(best));
}

class HierarchicalPlanner final : public Planner {
 public:
  [[nodiscard]] std::string_view name() const override { return "hierarchical"; }
  Plan solve(const PlanRequest& request, Executor& executor) override { return solve_anytime(request, executor, true); }
};

class FlatPlanner final : public Planner {
 public:
  [[nodiscard]] std::string_view name() const override { return "flat"; }
  Plan solve(const PlanRequest& request, Executor& executor) override {
    return solve_anytime(request, executor, false);
  }
};

}  // namespace

std::unique_ptr<Planner> make_hierarchical_planner() { return std::make_unique<HierarchicalPlanner>(); }
std::unique_ptr<Planner> make_flat_planner() { return std::make_unique<FlatPlanner>(); }
std::unique_ptr<Planner> make_planner(std::string_view name) {
  if (name == "hierarchical") return make_hierarchical_planner();
  if (name == "flat") return make_flat_planner();
  return nullptr;
}

}  // namespace fleetd::core
