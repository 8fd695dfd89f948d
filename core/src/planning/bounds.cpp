// The problem's own lower bound (PlanStats::true_lower_bound): robots alone, over shortest routes, with the
// best assignment they could have. See bounds.hpp for the parts and docs/planner.md for what each one means.
#include "bounds.hpp"
#include "tuning.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <optional>
#include <queue>
#include <unordered_map>
#include <utility>

namespace fleetd::core::planning {

namespace {

constexpr Millis kInf = std::numeric_limits<Millis>::max() / 4;

/// Travel times for the bound. Small problems: exact shortest routes in integer ms per robot class (the
/// places it may enter, its speed), each connection rounded as the validator rounds it. Large ones: the
/// straight line, scaled by the smallest ratio of a connection's length to its straight line and by the
/// smallest ms per metre any connection takes at the robot's speed (so never above the true time).
class TravelBound {
 public:
  TravelBound(const World& w, const std::vector<RobotId>& robots, std::size_t sources)
      : w_(w), class_of_(w.robot_count(), 0) {
    for (const auto& c : w.connections()) {
      auto a = w.find_place(c.from), b = w.find_place(c.to);
      if (!a || !b) continue;
      const auto& pa = w.place(*a).position;
      const auto& pb = w.place(*b).position;
      const double line = std::hypot(pa.x - pb.x, pa.y - pb.y);
      if (line > 0) line_scale_ = std::min(line_scale_, c.distance / line);
    }
    exact_ = robots.size() * w.place_count() <= tuning::kBoundExactRobotsPlaces;
    if (exact_) {
      for (auto r : robots) {
        std::vector<char> row(w.place_count());
        for (std::uint32_t p = 0; p < w.place_count(); ++p) row[p] = w.can_go_through(r, PlaceId{p}) ? 1 : 0;
        const double speed = w.robot(r).speed;
        std::size_t c = 0;
        while (c < rows_.size() && !(rows_[c] == row && speeds_[c] == speed)) ++c;
        if (c == rows_.size()) {
          rows_.push_back(std::move(row));
          speeds_.push_back(speed);
        }
        class_of_[r.v] = static_cast<std::uint32_t>(c);
      }
      exact_ = sources * w.place_count() * rows_.size() <= tuning::kBoundExactSources;
      cache_.resize(rows_.size());
    }
    if (!exact_) build_landmarks();
  }

  [[nodiscard]] bool exact() const { return exact_; }

  /// A lower bound of the time robot r needs from a to b (exact on small problems; kInf: unreachable).
  Millis ms(RobotId r, PlaceId a, PlaceId b) {
    if (a == b) return 0;
    if (exact_) {
      const auto c = class_of_[r.v];
      auto it = cache_[c].find(a.v);
      if (it == cache_[c].end()) it = cache_[c].emplace(a.v, dijkstra(c, a)).first;
      return it->second[b.v];
    }
    return line_ms(w_.robot(r).speed, a, b);
  }

  /// The straight-line part of ms() for a speed (large problems).
  Millis line_ms(double speed, PlaceId a, PlaceId b) { return metres_ms(speed, line_metres(a, b)); }
  /// The scaled straight line alone (a weaker bound than line_metres(), and cheaper).
  [[nodiscard]] double plain_metres(PlaceId a, PlaceId b) const {
    const auto& pa = w_.place(a).position;
    const auto& pb = w_.place(b).position;
    return std::hypot(pa.x - pb.x, pa.y - pb.y) * line_scale_;
  }
  /// Metres no route from a to b is shorter than: the scaled straight line, or the landmark (ALT) bound
  /// |d(L, a) - d(L, b)| on the whole graph, which holds for every robot (its graph is a part of it).
  [[nodiscard]] double line_metres(PlaceId a, PlaceId b) const {
    const auto& pa = w_.place(a).position;
    const auto& pb = w_.place(b).position;
    double m = std::hypot(pa.x - pb.x, pa.y - pb.y) * line_scale_;
    for (const auto& d : landmark_) {
      if (!std::isfinite(d[a.v]) || !std::isfinite(d[b.v])) continue;
      m = std::max(m, std::abs(d[a.v] - d[b.v]) * (1 - 1e-9));
    }
    return m;
  }
  /// Milliseconds no route of at least m metres takes less than, at this speed.
  Millis metres_ms(double speed, double m) {
    if (!std::isfinite(m)) return kInf;
    const double v = std::floor(m * ms_per_metre(speed) * (1 - 1e-9));
    return v > 0 ? static_cast<Millis>(v) : 0;
  }

 private:
  double ms_per_metre(double speed) {
    for (const auto& [s, rho] : rho_)
      if (s == speed) return rho;
    double rho = 1000.0 / speed;
    for (const auto& c : w_.connections())
      if (c.distance > 0) rho = std::min(rho, static_cast<double>(travel_ms(c.distance, speed)) / c.distance);
    rho_.emplace_back(speed, rho);
    return rho;
  }

  /// Eight landmarks at the corners and edge midpoints of the map, one Dijkstra (metres) each.
  void build_landmarks() {
    const auto& leaves = w_.leaves();
    if (leaves.empty()) return;
    double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
    for (auto l : leaves) {
      const auto& q = w_.place(l).position;
      x0 = std::min(x0, q.x), y0 = std::min(y0, q.y), x1 = std::max(x1, q.x), y1 = std::max(y1, q.y);
    }
    const double xm = (x0 + x1) / 2, ym = (y0 + y1) / 2;
    const double targets[8][2] = {{x0, y0}, {x1, y1}, {x1, y0}, {x0, y1}, {xm, y0}, {xm, y1}, {x0, ym}, {x1, ym}};
    std::vector<std::uint32_t> picked;
    for (const auto& t : targets) {
      std::uint32_t best = leaves.front().v;
      double bd = INFINITY;
      for (auto l : leaves) {
        const auto& q = w_.place(l).position;
        const double d = (q.x - t[0]) * (q.x - t[0]) + (q.y - t[1]) * (q.y - t[1]);
        if (d < bd) bd = d, best = l.v;
      }
      if (std::find(picked.begin(), picked.end(), best) == picked.end()) picked.push_back(best);
    }
    for (auto src : picked) {
      std::vector<double> d(w_.place_count(), INFINITY);
      using QE = std::pair<double, std::uint32_t>;
      std::priority_queue<QE, std::vector<QE>, std::greater<>> pq;
      d[src] = 0;
      pq.push({0, src});
      while (!pq.empty()) {
        auto [du, u] = pq.top();
        pq.pop();
        if (du != d[u]) continue;
        for (const auto& nb : w_.neighbours(PlaceId{u}))
          if (du + nb.distance < d[nb.place.v]) {
            d[nb.place.v] = du + nb.distance;
            pq.push({d[nb.place.v], nb.place.v});
          }
      }
      landmark_.push_back(std::move(d));
    }
  }

  std::vector<Millis> dijkstra(std::uint32_t c, PlaceId s) const {
    std::vector<Millis> d(w_.place_count(), kInf);
    using QE = std::pair<Millis, std::uint32_t>;
    std::priority_queue<QE, std::vector<QE>, std::greater<>> pq;
    d[s.v] = 0;
    pq.push({0, s.v});
    while (!pq.empty()) {
      auto [du, u] = pq.top();
      pq.pop();
      if (du != d[u]) continue;
      for (const auto& nb : w_.neighbours(PlaceId{u})) {
        if (!rows_[c][nb.place.v]) continue;
        const Millis nd = du + travel_ms(nb.distance, speeds_[c]);
        if (nd < d[nb.place.v]) {
          d[nb.place.v] = nd;
          pq.push({nd, nb.place.v});
        }
      }
    }
    return d;
  }

  const World& w_;
  std::vector<std::uint32_t> class_of_;
  std::vector<std::vector<char>> rows_;
  std::vector<double> speeds_;
  std::vector<std::unordered_map<std::uint32_t, std::vector<Millis>>> cache_;
  std::vector<std::pair<double, double>> rho_;
  std::vector<std::vector<double>> landmark_;  // large problems: metres from each landmark
  double line_scale_ = 1.0;
  bool exact_ = false;
};

using States = std::vector<std::pair<PlaceId, Millis>>;  // where a robot may stand, and from when

class Bounder {
 public:
  Bounder(const World& w, const std::vector<BoundTask>& tasks, bool from_rest)
      : w_(w), tasks_(tasks), robots_(robots_of(w, tasks)), travel_(w, robots_, sources(tasks, robots_.size())) {
    if (from_rest && travel_.exact()) find_occupants();
  }

  ProblemBound run(double exact_limit) {
    ProblemBound b;
    const std::size_t T = tasks_.size();
    if (T == 0) return b;
    const auto& robots = robots_;
    if (!travel_.exact()) {
      line_bounds(b);
    } else {
      // (a) each task by its fastest robot alone, from where that robot stands
      solo_.assign(T, {});
      for (std::size_t t = 0; t < T; ++t) {
        Millis best = kInf;
        for (auto r : tasks_[t].capable) {
          const Millis s = finish(chain(r, {{w_.robot_place(r), 0}}, t, false));
          solo_[t].push_back(s);
          best = std::min(best, s);
        }
        if (best < kInf) b.lone = std::max(b.lone, best);
      }
      // (b) work: the task's own legs and actions, and the shortest approach to it from anywhere a robot can
      // come from (a robot's start, or the last spot of another task)
      work_.assign(T, 0);
      const bool approach = static_cast<double>(T) * static_cast<double>(T) * static_cast<double>(robots.size()) <= 2e6;
      for (std::size_t t = 0; t < T; ++t) {
        Millis own = kInf, near = approach ? kInf : 0;
        const auto& first = tasks_[t].task->steps.front().spots;
        for (auto r : tasks_[t].capable) {
          own = std::min(own, finish(chain(r, {}, t, true)));
          if (!approach) continue;
          auto from = [&](PlaceId q) {
            for (const auto& sp : first)
              if (allowed(r, sp)) near = std::min(near, travel_.ms(r, q, sp.place));
          };
          from(w_.robot_place(r));
          for (std::size_t u = 0; u < T; ++u)
            if (u != t && !tasks_[u].go_to)
              for (const auto& sp : tasks_[u].task->steps.back().spots) from(sp.place);
        }
        if (own >= kInf) own = 0;
        if (near >= kInf) near = 0;
        work_[t] = own + near;
      }
    }
    Millis sum = 0;
    for (auto x : work_) sum += x;
    b.work = robots.empty() ? 0 : (sum + static_cast<Millis>(robots.size()) - 1) / static_cast<Millis>(robots.size());
    // (c) the work on robots of capacity M, each task only where its robot finishes it alone by M
    if (travel_.exact() && T >= 2 && T * robots.size() <= tuning::kBoundFlowPairs)
      b.flow = flow_bound(work_, robots, std::max(b.lone, b.work));
    // (d) deliveries to one place take turns
    find_turn_sites();
    for (const auto& site : sites_) {
      std::vector<std::pair<Millis, Millis>> drops;
      for (auto t : site.tasks)
        if (auto d = earliest_drop(t)) drops.push_back(*d);
      if (drops.size() >= 2) b.turns = std::max(b.turns, in_turns(drops, site.gap));
    }
    b.value = std::max({b.lone, b.work, b.flow, b.turns});
    // exact: every assignment and order (robots alone, drop-offs at one place in turns), on tiny problems
    double combos = 1;
    for (std::size_t i = 1; i <= T; ++i) combos *= static_cast<double>(i) * static_cast<double>(robots.size());
    if (travel_.exact() && combos <= exact_limit) {
      // the plain fleet bound first (robots alone, nobody in their way), then with the robots standing in
      // places at the start and the turns
      entry_on_ = false;
      auto [fleet, e] = exhaustive(robots);
      entry_on_ = true;
      if (!occupant_.empty()) e = exhaustive(robots).second;
      if (e < kInf) {
        b.fleet = fleet;
        b.value = std::max(b.value, e);
        b.exact = true;
      }
    }
    return b;
  }

 private:
  /// The robots that can do any of the tasks, sorted.
  static std::vector<RobotId> robots_of(const World& w, const std::vector<BoundTask>& tasks) {
    std::vector<char> mark(w.robot_count(), 0);
    for (const auto& t : tasks)
      for (auto r : t.capable) mark[r.v] = 1;
    std::vector<RobotId> out;
    for (std::uint32_t r = 0; r < w.robot_count(); ++r)
      if (mark[r]) out.push_back(RobotId{r});
    return out;
  }
  static std::size_t sources(const std::vector<BoundTask>& tasks, std::size_t robots) {
    std::size_t n = robots;
    for (const auto& t : tasks)
      for (const auto& st : t.task->steps) n += st.spots.size();
    return n;
  }

  /// Large problems: (a) and (b) on the straight line, without building a robot's chain per pair. Per task,
  /// from each spot of its first step, the straight-line metres through its remaining steps (any spot, any
  /// robot: a relaxation); then per robot only the approach from its start.
  void line_bounds(ProblemBound& b) {
    const std::size_t T = tasks_.size();
    work_.assign(T, 0);
    lone_task_.assign(T, kInf);
    for (std::size_t t = 0; t < T; ++t) {
      const auto& steps = tasks_[t].task->steps;
      std::vector<double> rest(steps.back().spots.size(), 0.0);
      for (std::size_t i = steps.size() - 1; i > 0; --i) {
        std::vector<double> prev(steps[i - 1].spots.size(), INFINITY);
        for (std::size_t a = 0; a < prev.size(); ++a)
          for (std::size_t c = 0; c < rest.size(); ++c)
            prev[a] =
                std::min(prev[a], travel_.line_metres(steps[i - 1].spots[a].place, steps[i].spots[c].place) + rest[c]);
        rest = std::move(prev);
      }
      const auto& first = steps.front().spots;
      Millis best = kInf, own = kInf;
      // per robot first the plain straight line (cheap), then, nearest first, the landmark bound, until the
      // plain bound of the next robot is no better than the best tight one (tight >= plain for each robot)
      cands_.clear();
      for (auto r : tasks_[t].capable) {
        const auto& rs = w_.robot(r);
        Millis act = 0;
        for (const auto& st : steps) act += action_ms(r, st);
        double m = INFINITY, o = INFINITY;
        for (std::size_t a = 0; a < first.size(); ++a) {
          m = std::min(m, travel_.plain_metres(w_.robot_place(r), first[a].place) + rest[a]);
          o = std::min(o, rest[a]);
        }
        cands_.push_back({travel_.metres_ms(rs.speed, m) + act, r.v});
        own = std::min(own, travel_.metres_ms(rs.speed, o) + act);
      }
      std::make_heap(cands_.begin(), cands_.end(), std::greater<>{});
      while (!cands_.empty() && cands_.front().first < best) {
        std::pop_heap(cands_.begin(), cands_.end(), std::greater<>{});
        const RobotId r{cands_.back().second};
        cands_.pop_back();
        Millis act = 0;
        for (const auto& st : steps) act += action_ms(r, st);
        double m = INFINITY;
        for (std::size_t a = 0; a < first.size(); ++a)
          m = std::min(m, travel_.line_metres(w_.robot_place(r), first[a].place) + rest[a]);
        best = std::min(best, travel_.metres_ms(w_.robot(r).speed, m) + act);
      }
      if (best < kInf) b.lone = std::max(b.lone, best);
      lone_task_[t] = best;
      work_[t] = own < kInf ? own : 0;
    }
  }

  bool allowed(RobotId r, const Spot& sp) const {
    return w_.can_go_through(r, sp.place) && (!sp.object.valid() || w_.can_use(r, sp.object));
  }

  Millis action_ms(RobotId r, const Step& st) const {
    const auto& times = w_.robot(r).times;
    switch (st.action) {
      case StepAction::pick_up: return times.pick_up;
      case StepAction::drop_off: return times.drop_off;
      case StepAction::meet: return times.meet;
      default: return st.duration;
    }
  }

  static Millis finish(const States& s) {
    Millis m = kInf;
    for (const auto& [p, t] : s) m = std::min(m, t);
    return m;
  }

  /// Robot r, standing in any of `from`, does task t alone: where it can end and when. With `own_only`
  /// the approach to the first step is free (the task's own work).
  States chain(RobotId r, const States& from, std::size_t t, bool own_only) {
    States cur = from;
    const auto& steps = tasks_[t].task->steps;
    for (std::size_t i = 0; i < steps.size(); ++i) {
      States next;
      const Millis act = action_ms(r, steps[i]);
      for (const auto& sp : steps[i].spots) {
        if (!allowed(r, sp)) continue;
        Millis best = kInf;
        if (i == 0 && own_only) {
          best = 0;
        } else {
          for (const auto& [p, at] : cur) {
            const Millis d = travel_.ms(r, p, sp.place);
            if (d < kInf) best = std::min(best, at + d);
          }
          // another robot stands there at the start: not before it has made room
          if (best < kInf && !own_only) best = std::max(best, earliest_arrival(r, sp.place));
        }
        if (best < kInf) next.emplace_back(sp.place, best + act);
      }
      cur = std::move(next);
      if (cur.empty()) return cur;
    }
    return cur;
  }

  // Dinic over source -> task (work) -> robot (capacity M) -> sink.
  struct Edge {
    std::size_t to;
    Millis cap;
  };
  struct Flow {
    std::vector<Edge> edges;
    std::vector<std::vector<std::size_t>> out;
    std::vector<int> level;
    std::vector<std::size_t> it;
    explicit Flow(std::size_t n) : out(n), level(n), it(n) {}
    void add(std::size_t a, std::size_t b, Millis c) {
      out[a].push_back(edges.size());
      edges.push_back({b, c});
      out[b].push_back(edges.size());
      edges.push_back({a, 0});
    }
    Millis push(std::size_t u, std::size_t sink, Millis f) {
      if (u == sink) return f;
      for (auto& i = it[u]; i < out[u].size(); ++i) {
        auto& e = edges[out[u][i]];
        if (e.cap <= 0 || level[e.to] != level[u] + 1) continue;
        const Millis got = push(e.to, sink, std::min(f, e.cap));
        if (got > 0) {
          e.cap -= got;
          edges[out[u][i] ^ 1].cap += got;
          return got;
        }
      }
      return 0;
    }
    Millis max_flow(std::size_t s, std::size_t sink) {
      Millis total = 0;
      for (;;) {
        std::fill(level.begin(), level.end(), -1);
        std::queue<std::size_t> q;
        level[s] = 0;
        q.push(s);
        while (!q.empty()) {
          auto u = q.front();
          q.pop();
          for (auto i : out[u])
            if (edges[i].cap > 0 && level[edges[i].to] < 0) {
              level[edges[i].to] = level[u] + 1;
              q.push(edges[i].to);
            }
        }
        if (level[sink] < 0) return total;
        std::fill(it.begin(), it.end(), 0);
        while (Millis f = push(s, sink, kInf)) total += f;
      }
    }
  };

  Millis flow_bound(const std::vector<Millis>& work, const std::vector<RobotId>& robots, Millis lo) {
    const std::size_t T = tasks_.size(), R = robots.size();
    Millis need = 0, hi = 0;
    for (std::size_t t = 0; t < T; ++t) {
      need += work[t];
      for (auto s : solo_[t])
        if (s < kInf) hi = std::max(hi, s);
    }
    hi = std::max({hi, need, lo});
    auto feasible = [&](Millis M) {
      Flow f(T + R + 2);
      const std::size_t src = T + R, sink = T + R + 1;
      for (std::size_t t = 0; t < T; ++t) {
        f.add(src, t, work[t]);
        for (std::size_t k = 0; k < tasks_[t].capable.size(); ++k) {
          if (solo_[t][k] > M) continue;
          auto r = static_cast<std::size_t>(std::lower_bound(robots.begin(), robots.end(), tasks_[t].capable[k]) -
                                            robots.begin());
          f.add(t, T + r, kInf);
        }
      }
      for (std::size_t r = 0; r < R; ++r) f.add(T + r, sink, M);
      return f.max_flow(src, sink) >= need;
    };
    if (feasible(lo)) return lo;
    if (!feasible(hi)) return lo;  // cannot happen: at hi every capable pair is open and one robot fits all
    while (hi - lo > 1) {
      const Millis mid = lo + (hi - lo) / 2;
      (feasible(mid) ? hi : lo) = mid;
    }
    return hi;
  }

  /// Every assignment and order, robots alone: the best makespan (the exact fleet bound), and the best once
  /// the drop-offs at each turn site take turns (each one's earliest start as its robot's chain has it).
  std::pair<Millis, Millis> exhaustive(const std::vector<RobotId>& robots) {
    const std::size_t T = tasks_.size(), R = robots.size();
    std::vector<States> st(R);
    std::vector<char> ended(R, 0);
    for (std::size_t r = 0; r < R; ++r) st[r] = {{w_.robot_place(robots[r]), 0}};
    std::vector<char> used(T, 0);
    std::vector<std::pair<Millis, Millis>> drop(T, {0, 0});  // per task: its drop-off's start and duration
    std::vector<std::pair<Millis, Millis>> site_drops;
    Millis best = kInf, best_alone = kInf;
    std::size_t left = T;
    auto recurse = [&](auto&& self) -> void {
      Millis make = 0;
      for (const auto& s : st) make = std::max(make, finish(s));
      // (pruning by the turns value hides no better value alone: below here every makespan alone is at
      // least make >= best, and best is at least the makespan alone of the leaf that set it)
      if (make >= best) return;
      if (left == 0) {
        best_alone = std::min(best_alone, make);
        Millis turns = make;
        for (const auto& site : sites_) {
          site_drops.clear();
          for (auto t : site.tasks) site_drops.push_back(drop[t]);
          turns = std::max(turns, in_turns(site_drops, site.gap));
        }
        best = std::min(best, turns);
        return;
      }
      for (std::size_t t = 0; t < T; ++t) {
        if (used[t]) continue;
        for (auto rid : tasks_[t].capable) {
          auto r = static_cast<std::size_t>(std::lower_bound(robots.begin(), robots.end(), rid) - robots.begin());
          if (ended[r]) continue;
          auto next = chain(rid, st[r], t, false);
          if (next.empty()) continue;
          if (site_of_[t] >= 0) {
            const Millis act = action_ms(rid, tasks_[t].task->steps.back());
            drop[t] = {finish(next) - act, act};
          }
          std::swap(st[r], next);
          used[t] = 1;
          ended[r] = tasks_[t].go_to ? 1 : 0;
          --left;
          self(self);
          ++left;
          ended[r] = 0;
          used[t] = 0;
          std::swap(st[r], next);
        }
      }
    };
    recurse(recurse);
    return {best_alone, best};
  }

  /// Where robots stand at the start (every robot of the world: one that is not planned stands for ever,
  /// which only makes the bound below weaker than the truth).
  void find_occupants() {
    occupant_.assign(w_.place_count(), -1);
    for (std::uint32_t r = 0; r < w_.robot_count(); ++r)
      if (auto p = w_.robot_place(RobotId{r}); p.valid() && p.v < w_.place_count())
        occupant_[p.v] = static_cast<std::int32_t>(r);
  }

  /// The moves into place p (each as a Neighbour naming where it comes from); built on first use.
  const std::vector<Neighbour>& into(PlaceId p) {
    if (into_.empty()) {
      into_.assign(w_.place_count(), {});
      for (std::uint32_t u = 0; u < w_.place_count(); ++u)
        for (const auto& nb : w_.neighbours(PlaceId{u}))
          into_[nb.place.v].push_back({PlaceId{u}, nb.distance, nb.connection});
    }
    return into_[p.v];
  }

  /// The quickest of these moves at this speed, leaving out the one to or from `skip` (kInf: none).
  static Millis quickest(const std::vector<Neighbour>& moves, double speed, PlaceId skip) {
    Millis m = kInf;
    for (const auto& nb : moves)
      if (nb.place != skip) m = std::min(m, travel_ms(nb.distance, speed));
    return m;
  }

  /// The earliest time robot k can arrive in place p when another robot q stands there at the start (0 if
  /// nobody else does). q's stay there ends with its move out, and k's stay begins with its move in, so k
  /// arrives no sooner than q's quickest move out and then k's quickest move in. In a dead end (p is
  /// entered and left only through n) q's way out is through n, which it has to leave too, to anywhere but
  /// p, before k can be in n: q's move to n, its quickest move on from n, k's quickest move into n (not
  /// from p), and k's move from n to p.
  Millis entry(RobotId k, PlaceId p) {
    if (!entry_on_ || occupant_.empty() || occupant_[p.v] < 0 || static_cast<std::uint32_t>(occupant_[p.v]) == k.v)
      return 0;
    const auto key = (static_cast<std::uint64_t>(p.v) << 32) | k.v;
    if (auto it = entry_.find(key); it != entry_.end()) return it->second;
    const double vq = w_.robot(RobotId{static_cast<std::uint32_t>(occupant_[p.v])}).speed;
    const double vk = w_.robot(k).speed;
    const auto& out = w_.neighbours(p);
    const auto& in = into(p);
    Millis e = 0;
    const Millis q_out = quickest(out, vq, PlaceId{}), k_in = quickest(in, vk, PlaceId{});
    if (q_out < kInf && k_in < kInf) e = q_out + k_in;
    const bool dead_end = out.size() == 1 && !in.empty() && std::all_of(in.begin(), in.end(), [&](const auto& x) {
                            return x.place == out.front().place;
                          });
    if (dead_end) {
      const PlaceId n = out.front().place;
      const Millis q_on = quickest(w_.neighbours(n), vq, p), k_into_n = quickest(into(n), vk, p);
      if (q_on < kInf && k_into_n < kInf) e = std::max(e, travel_ms(out.front().distance, vq) + q_on + k_into_n + k_in);
    }
    entry_.emplace(key, e);
    return e;
  }
  /// The earliest robot k can be in place p at all, from its start at t = 0: a Dijkstra over its places in
  /// which a place another robot stands in is entered no sooner than entry() (waiting is allowed anywhere,
  /// so arrival times only grow along a route and the labels stay exact). Every arrival of k in p, at any
  /// point of its work, is at least this.
  Millis earliest_arrival(RobotId k, PlaceId p) {
    if (!entry_on_ || occupant_.empty()) return 0;
    if (arrival_.empty()) {
      arrival_.resize(w_.robot_count());
      delayed_.assign(w_.robot_count(), -1);
    }
    auto& d = arrival_[k.v];
    if (delayed_[k.v] < 0) {
      // nobody in its way early enough (its quickest way to every place another robot stands in arrives
      // after that one can have made room): the routes alone already are the bound
      const PlaceId s = w_.robot_place(k);
      delayed_[k.v] = 0;
      for (std::uint32_t q = 0; q < w_.robot_count() && s.valid() && !delayed_[k.v]; ++q) {
        const PlaceId at = w_.robot_place(RobotId{q});
        if (q != k.v && at.valid() && at.v < w_.place_count() && travel_.ms(k, s, at) < entry(k, at)) delayed_[k.v] = 1;
      }
      if (!delayed_[k.v]) return 0;
      d.assign(w_.place_count(), kInf);
      using QE = std::pair<Millis, std::uint32_t>;
      std::priority_queue<QE, std::vector<QE>, std::greater<>> pq;
      if (s.v < w_.place_count()) {
        d[s.v] = 0;
        pq.push({0, s.v});
      }
      const double speed = w_.robot(k).speed;
      while (!pq.empty()) {
        auto [du, u] = pq.top();
        pq.pop();
        if (du != d[u]) continue;
        for (const auto& nb : w_.neighbours(PlaceId{u})) {
          if (!w_.can_go_through(k, nb.place)) continue;
          const Millis nd = std::max(du + travel_ms(nb.distance, speed), entry(k, nb.place));
          if (nd < d[nb.place.v]) {
            d[nb.place.v] = nd;
            pq.push({nd, nb.place.v});
          }
        }
      }
    }
    if (!delayed_[k.v]) return 0;
    const Millis a = d[p.v];
    return a < kInf ? a : 0;  // unreachable: left to the travel bound
  }

  /// Places where two or more deliveries end (a drop-off as the task's last step, at one spot).
  void find_turn_sites() {
    site_of_.assign(tasks_.size(), -1);
    sites_.clear();
    std::unordered_map<std::uint32_t, std::size_t> at;
    for (std::size_t t = 0; t < tasks_.size(); ++t) {
      const auto& last = tasks_[t].task->steps.back();
      if (last.action != StepAction::drop_off || last.spots.size() != 1) continue;
      auto [it, fresh] = at.emplace(last.spots.front().place.v, sites_.size());
      if (fresh) sites_.push_back({last.spots.front().place, 0, {}});
      sites_[it->second].tasks.push_back(t);
    }
    std::erase_if(sites_, [](const TurnSite& s) { return s.tasks.size() < 2; });
    if (sites_.empty()) return;
    double fastest = 0;
    for (auto r : robots_) fastest = std::max(fastest, w_.robot(r).speed);
    for (std::size_t i = 0; i < sites_.size(); ++i) {
      auto& site = sites_[i];
      for (auto t : site.tasks) site_of_[t] = static_cast<std::int32_t>(i);
      // the quickest move out of the site and the quickest move in, at the fastest robot's speed
      const Millis out = quickest(w_.neighbours(site.place), fastest, PlaceId{});
      const Millis in = quickest(into(site.place), fastest, PlaceId{});
      site.gap = out < kInf && in < kInf ? out + in : 0;
    }
  }

  /// Task t's drop-off (at a turn site): its earliest start by any capable robot alone, and the shortest
  /// drop-off time among them.
  std::optional<std::pair<Millis, Millis>> earliest_drop(std::size_t t) const {
    const auto& last = tasks_[t].task->steps.back();
    // large problems have the fastest robot's time alone only: less the longest drop-off of any of them
    Millis longest = 0;
    if (!travel_.exact())
      for (auto r : tasks_[t].capable) longest = std::max(longest, action_ms(r, last));
    Millis start = kInf, dur = kInf;
    for (std::size_t k = 0; k < tasks_[t].capable.size(); ++k) {
      const Millis act = action_ms(tasks_[t].capable[k], last);
      const Millis alone = travel_.exact() ? solo_[t][k] : lone_task_[t];
      if (alone >= kInf) continue;
      start = std::min(start, std::max<Millis>(0, alone - (travel_.exact() ? act : longest)));
      dur = std::min(dur, act);
    }
    if (start >= kInf) return std::nullopt;
    return std::pair{start, dur};
  }

  /// Drop-offs at one place, each (earliest start, duration), one after another with `gap` between: the
  /// earliest end of the last. In order of earliest start, which is the best order (one machine, release
  /// dates, the same set-up before every job but the first).
  static Millis in_turns(std::vector<std::pair<Millis, Millis>>& drops, Millis gap) {
    std::sort(drops.begin(), drops.end());
    Millis end = 0;
    for (std::size_t i = 0; i < drops.size(); ++i)
      end = (i == 0 ? drops[i].first : std::max(drops[i].first, end + gap)) + drops[i].second;
    return end;
  }

  const World& w_;
  const std::vector<BoundTask>& tasks_;
  std::vector<RobotId> robots_;
  TravelBound travel_;
  std::vector<std::vector<Millis>> solo_;                // per task, per capable robot: its time alone (small problems)
  std::vector<Millis> work_;                             // per task: (b)'s minimal work
  std::vector<std::pair<Millis, std::uint32_t>> cands_;  // line_bounds(): (plain bound, robot)
  std::vector<Millis> lone_task_;                        // line_bounds(): per task, its fastest robot alone
  struct TurnSite {
    PlaceId place;
    Millis gap = 0;  // the quickest move out of it and the quickest move in, at the fastest robot's speed
    std::vector<std::size_t> tasks;
  };
  std::vector<TurnSite> sites_;
  std::vector<std::int32_t> site_of_;                // per task: its turn site, or -1
  std::vector<std::int32_t> occupant_;               // per place: the robot there at the start
  std::vector<std::vector<Neighbour>> into_;         // into(): per place, the moves into it (place = where from)
  std::unordered_map<std::uint64_t, Millis> entry_;  // entry(), by (place, robot)
  bool entry_on_ = true;                      // off: entry() and earliest_arrival() are 0 (the plain fleet bound)
  std::vector<std::vector<Millis>> arrival_;  // earliest_arrival(), by robot
  std::vector<signed char> delayed_;          // per robot: -1 not yet known, 0 nobody in its way, 1 arrival_ set
};

}  // namespace

ProblemBound problem_bound(const World& w, const std::vector<BoundTask>& tasks, bool from_rest, double exact_limit) {
  return Bounder(w, tasks, from_rest).run(exact_limit);
}

}  // namespace fleetd::core::planning
