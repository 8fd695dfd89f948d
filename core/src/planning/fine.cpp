#include "fine.hpp"
#include "tuning.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>

namespace fleetd::core::planning {

namespace {
constexpr Millis kInf = std::numeric_limits<Millis>::max() / 2;
}  // namespace

FineGraph::FineGraph(const World& w, const std::vector<PlaceId>& leaves) : places(leaves) {
  local.assign(w.place_count(), -1);
  for (std::uint32_t i = 0; i < places.size(); ++i) local[places[i].v] = static_cast<std::int32_t>(i);
  edge_begin.reserve(places.size() + 1);
  for (auto p : places) {
    edge_begin.push_back(static_cast<std::uint32_t>(edge_to.size()));
    for (const auto& nb : w.neighbours(p)) {
      auto l = local[nb.place.v];
      if (l < 0) continue;
      edge_to.push_back(static_cast<std::uint32_t>(l));
      edge_distance.push_back(nb.distance);
    }
  }
  edge_begin.push_back(static_cast<std::uint32_t>(edge_to.size()));
  for (std::uint32_t u = 0; u < places.size(); ++u)
    for (auto e = edge_begin[u]; e < edge_begin[u + 1]; ++e) {
      const auto& a = w.place(places[u]).position;
      const auto& b = w.place(places[edge_to[e]]).position;
      double line = std::hypot(a.x - b.x, a.y - b.y);
      if (line > 0) straight_line_scale = std::min(straight_line_scale, edge_distance[e] / line);
    }
}

void insert_sorted(std::vector<Interval>& v, Interval i) {
  auto it =
      std::upper_bound(v.begin(), v.end(), i, [](const Interval& a, const Interval& b) { return a.from < b.from; });
  v.insert(it, i);
}

void reserve(Reservations& r, const RobotPath& p, std::int32_t who) {
  for (auto [place, iv] : p.occupancy) insert_sorted(r.place[place], {iv.from, iv.to, who});
  for (auto [obj, iv] : p.uses) insert_sorted(r.object[obj], {iv.from, iv.to, who});
}

void unreserve(Reservations& r, const RobotPath& p, std::int32_t who) {
  auto drop = [&](std::vector<Interval>& v, const Interval& iv) {
    auto it = std::find_if(v.begin(), v.end(),
                           [&](const Interval& x) { return x.who == who && x.from == iv.from && x.to == iv.to; });
    if (it != v.end()) v.erase(it);
  };
  for (const auto& [place, iv] : p.occupancy) drop(r.place[place], iv);
  for (const auto& [obj, iv] : p.uses) drop(r.object[obj], iv);
}

namespace {

struct Safe {
  Millis from, to;
};

/// Free intervals of each place for one robot: the complement of the merged busy intervals. The cache is
/// thread-local and stamped, so a search pays only for the places it touches.
class SafeIntervals {
 public:
  SafeIntervals(const Reservations& base, const Reservations* extra, std::size_t n) : base_(base), extra_(extra) {
    if (cache_.size() < n) {
      cache_.resize(n);
      stamp_.resize(n, 0);
    }
    if (++gen_ == 0) {
      std::fill(stamp_.begin(), stamp_.end(), 0);
      gen_ = 1;
    }
  }

  const std::vector<Safe>& at(std::uint32_t q) {
    if (stamp_[q] != gen_) {
      build(q);
      stamp_[q] = gen_;
    }
    return cache_[q];
  }

 private:
  void build(std::uint32_t q) {
    const std::vector<Interval>* busy = &base_.place[q];  // sorted by from
    if (extra_ && q < extra_->place.size() && !extra_->place[q].empty()) {
      busy_.clear();
      busy_.insert(busy_.end(), base_.place[q].begin(), base_.place[q].end());
      busy_.insert(busy_.end(), extra_->place[q].begin(), extra_->place[q].end());
      std::sort(busy_.begin(), busy_.end(), [](const Interval& a, const Interval& b) { return a.from < b.from; });
      busy = &busy_;
    }
    auto& out = cache_[q];
    out.clear();
    Millis t = 0;
    for (const auto& b : *busy) {
      if (b.from > t) out.push_back({t, b.from});
      t = std::max(t, b.to);
    }
    if (t < kForever) out.push_back({t, kForever});
  }

  const Reservations& base_;
  const Reservations* extra_;
  static thread_local std::vector<std::vector<Safe>> cache_;
  static thread_local std::vector<std::uint32_t> stamp_;
  static thread_local std::uint32_t gen_;
  static thread_local std::vector<Interval> busy_;
};
thread_local std::vector<std::vector<Safe>> SafeIntervals::cache_;
thread_local std::vector<std::uint32_t> SafeIntervals::stamp_;
thread_local std::uint32_t SafeIntervals::gen_ = 0;
thread_local std::vector<Interval> SafeIntervals::busy_;

/// Earliest t >= from such that [t, t + len) misses every interval of the object's use lists.
Millis earliest_free(Millis from, Millis len, const std::vector<Interval>& a, const std::vector<Interval>* b) {
  Millis t = from;
  bool moved = true;
  while (moved) {
    moved = false;
    for (const auto* list : {&a, b}) {
      if (!list) continue;
      for (const auto& iv : *list) {
        if (iv.to <= t) continue;
        if (iv.from >= t + len) break;
        t = iv.to;
        moved = true;
      }
    }
  }
  return t;
}

/// The best arrival per search state, open addressing with linear probing; thread-local and stamped, so
/// that a search neither allocates per state nor clears a table it barely used.
class BestTable {
 public:
  void reset() {
    if (keys_.empty()) grow(1u << 12);
    if (++gen_ == 0) {
      std::fill(stamp_.begin(), stamp_.end(), 0);
      gen_ = 1;
    }
    count_ = 0;
  }
  /// The slot of `key`; *fresh tells whether it was not there (then its value is to be set).
  Millis& at(std::uint64_t key, bool* fresh) {
    if (2 * (count_ + 1) > keys_.size()) grow(keys_.size() * 2);
    auto i = slot(key);
    *fresh = stamp_[i] != gen_;
    if (*fresh) {
      stamp_[i] = gen_;
      keys_[i] = key;
      ++count_;
    }
    return values_[i];
  }
  [[nodiscard]] Millis get(std::uint64_t key) {
    auto i = slot(key);
    return stamp_[i] == gen_ ? values_[i] : kInf;
  }

 private:
  std::size_t slot(std::uint64_t key) const {
    auto i = static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> 20) & (keys_.size() - 1);
    while (stamp_[i] == gen_ && keys_[i] != key) i = (i + 1) & (keys_.size() - 1);
    return i;
  }
  void grow(std::size_t size) {
    std::vector<std::uint64_t> keys(size);
    std::vector<Millis> values(size);
    std::vector<std::uint32_t> stamp(size, 0);
    std::swap(keys, keys_);
    std::swap(values, values_);
    std::swap(stamp, stamp_);
    const auto old_gen = gen_;
    gen_ = 1;
    count_ = 0;
    for (std::size_t j = 0; j < keys.size(); ++j)
      if (old_gen != 0 && stamp[j] == old_gen) {
        auto i = slot(keys[j]);
        stamp_[i] = gen_;
        keys_[i] = keys[j];
        values_[i] = values[j];
        ++count_;
      }
  }
  std::vector<std::uint64_t> keys_;
  std::vector<Millis> values_;
  std::vector<std::uint32_t> stamp_;
  std::uint32_t gen_ = 0;
  std::size_t count_ = 0;
};

struct Node {
  std::uint32_t place;
  std::uint32_t interval;
  std::uint32_t stage;
  std::int32_t parent;
  Millis g;            // when the robot may start its next action here
  Millis t;            // move: departure; act: action start; start: t0
  std::uint32_t spot;  // act: index of the spot in the stage
  enum Kind : std::uint8_t { start, move, act } kind;
};

struct OpenEntry {
  Millis f, g;
  std::int32_t node;
  bool operator<(const OpenEntry& o) const {  // max-heap inverted: smallest f, then largest g, then oldest
    if (f != o.f) return f > o.f;
    if (g != o.g) return g < o.g;
    return node > o.node;
  }
};

}  // namespace

std::optional<RobotPath> plan_robot(const World& w, const FineGraph& g, const Job& job, const Reservations& base,
                                    const Reservations* extra, const SearchLimits& limits, std::size_t& expansions,
                                    const ParkingAdvice* parking) {
  const auto n = static_cast<std::uint32_t>(g.size());
  const auto K = static_cast<std::uint32_t>(job.stages.size());
  const Millis eps = limits.epsilon;
  const double speed = w.robot(job.robot).speed;
  if (g.local[job.start.v] < 0) return std::nullopt;
  const auto start = static_cast<std::uint32_t>(g.local[job.start.v]);

  // computed on demand: on large sub-maps a per-call table of every place would cost more than the search
  auto enter = [&](std::uint32_t i) { return w.can_go_through(job.robot, g.places[i]); };
  auto edge_ms = [&](std::size_t e) { return travel_ms(g.edge_distance[e], speed); };

  auto marker = [&](const Stage& s) { return s.completes_mission ? eps + 1 : 0; };

  // Heuristic: the time alone to finish every remaining stage. Exact (backward multi-source Dijkstra per
  // stage) on small sub-maps; on large ones a straight-line bound, computed per place on demand.
  const bool exact = n <= limits.exact_heuristic_leaves;
  std::vector<std::vector<Millis>> h;
  std::vector<std::vector<Millis>> rest;  // straight-line mode: cost from each spot of stage k to the end
  thread_local std::vector<Millis> hcache;
  thread_local std::vector<std::uint32_t> hstamp;
  thread_local std::uint32_t hgen = 0;
  auto line_ms = [&](PlaceId a, PlaceId b) {
    const auto& pa = w.place(a).position;
    const auto& pb = w.place(b).position;
    return static_cast<Millis>(std::hypot(pa.x - pb.x, pa.y - pb.y) * g.straight_line_scale / speed * 1000.0);
  };
  if (exact) {
    h.assign(K + 1, std::vector<Millis>(n, 0));
    using QE = std::pair<Millis, std::uint32_t>;
    for (std::int32_t k = static_cast<std::int32_t>(K) - 1; k >= 0; --k) {
      auto& hk = h[static_cast<std::size_t>(k)];
      std::fill(hk.begin(), hk.end(), kInf);
      std::priority_queue<QE, std::vector<QE>, std::greater<>> pq;
      const auto& st = job.stages[static_cast<std::size_t>(k)];
      for (const auto& sp : st.spots) {
        auto l = g.local[sp.place.v];
        if (l < 0 || !enter(static_cast<std::uint32_t>(l))) continue;
        auto next = h[static_cast<std::size_t>(k) + 1][static_cast<std::uint32_t>(l)];
        if (next >= kInf) continue;
        Millis v = st.duration + marker(st) + eps + next;
        if (v < hk[static_cast<std::uint32_t>(l)]) {
          hk[static_cast<std::uint32_t>(l)] = v;
          pq.push({v, static_cast<std::uint32_t>(l)});
        }
      }
      while (!pq.empty()) {
        auto [d, u] = pq.top();
        pq.pop();
        if (d != hk[u]) continue;
        for (auto e = g.edge_begin[u]; e < g.edge_begin[u + 1]; ++e) {
          auto v = g.edge_to[e];
          if (!enter(v)) continue;  // moving v -> u: the robot must be able to be in v
          Millis nd = d + edge_ms(e) + eps;
          if (nd < hk[v]) {
            hk[v] = nd;
            pq.push({nd, v});
          }
        }
      }
    }
  } else {
    rest.assign(K, {});
    for (std::int32_t k = static_cast<std::int32_t>(K) - 1; k >= 0; --k) {
      const auto& st = job.stages[static_cast<std::size_t>(k)];
      for (const auto& sp : st.spots) {
        Millis next = 0;
        if (static_cast<std::uint32_t>(k) + 1 < K) {
          next = kInf;
          const auto& ns = job.stages[static_cast<std::size_t>(k) + 1];
          for (std::size_t j = 0; j < ns.spots.size(); ++j)
            next = std::min(next, line_ms(sp.place, ns.spots[j].place) + rest[static_cast<std::size_t>(k) + 1][j]);
        }
        rest[static_cast<std::size_t>(k)].push_back(st.duration + marker(st) + eps + next);
      }
    }
    const auto cells = static_cast<std::size_t>(K + 1) * n;
    if (hcache.size() < cells) {
      hcache.resize(cells);
      hstamp.resize(cells, 0);
    }
    if (++hgen == 0) {  // wrapped: forget every stamp
      std::fill(hstamp.begin(), hstamp.end(), 0);
      hgen = 1;
    }
  }
  // Large sub-maps: exact distances inside a corridor (the stems of the robot's coarse route and their
  // neighbours), the straight-line bound outside it. Inside the corridor the value can overestimate when
  // the best way leaves it, which costs optimality only in that rare case, never validity.
  thread_local std::vector<std::uint32_t> corr_stamp, corr_index;
  thread_local std::uint32_t corr_gen = 0;
  std::vector<std::vector<Millis>> hc;  // per stage, per corridor node
  std::vector<std::uint32_t> corridor;  // local places
  if (!exact && !job.route.empty()) {
    if (corr_stamp.size() < n) {
      corr_stamp.resize(n, 0);
      corr_index.resize(n, 0);
    }
    if (++corr_gen == 0) {
      std::fill(corr_stamp.begin(), corr_stamp.end(), 0);
      corr_gen = 1;
    }
    std::vector<PlaceId> stems;
    for (auto pl : job.route) stems.push_back(w.stem_of(pl));
    std::sort(stems.begin(), stems.end());
    stems.erase(std::unique(stems.begin(), stems.end()), stems.end());
    auto ring = stems;
    for (auto st : stems)
      for (const auto& nb : w.stem_neighbours(st)) ring.push_back(nb.place);
    std::sort(ring.begin(), ring.end());
    ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
    for (auto st : ring)
      for (auto leaf : w.leaves_in(st)) {
        auto l = g.local[leaf.v];
        if (l < 0 || !enter(static_cast<std::uint32_t>(l))) continue;
        corr_stamp[static_cast<std::uint32_t>(l)] = corr_gen;
        corr_index[static_cast<std::uint32_t>(l)] = static_cast<std::uint32_t>(corridor.size());
        corridor.push_back(static_cast<std::uint32_t>(l));
      }
    const auto cn = corridor.size();
    hc.assign(K + 1, std::vector<Millis>(cn, 0));
    using QE = std::pair<Millis, std::uint32_t>;
    for (std::int32_t k = static_cast<std::int32_t>(K) - 1; k >= 0; --k) {
      auto& hk = hc[static_cast<std::size_t>(k)];
      std::fill(hk.begin(), hk.end(), kInf);
      std::priority_queue<QE, std::vector<QE>, std::greater<>> pq;
      const auto& st = job.stages[static_cast<std::size_t>(k)];
      for (std::size_t j = 0; j < st.spots.size(); ++j) {
        auto l = g.local[st.spots[j].place.v];
        if (l < 0 || corr_stamp[static_cast<std::uint32_t>(l)] != corr_gen) continue;
        auto ci = corr_index[static_cast<std::uint32_t>(l)];
        Millis next = hc[static_cast<std::size_t>(k) + 1][ci];
        if (static_cast<std::uint32_t>(k) + 1 == K) next = 0;
        if (next >= kInf) continue;
        Millis v = st.duration + marker(st) + eps + next;
        if (v < hk[ci]) {
          hk[ci] = v;
          pq.push({v, ci});
        }
      }
      while (!pq.empty()) {
        auto [d, ci] = pq.top();
        pq.pop();
        if (d != hk[ci]) continue;
        auto u = corridor[ci];
        for (auto e = g.edge_begin[u]; e < g.edge_begin[u + 1]; ++e) {
          auto v = g.edge_to[e];
          if (corr_stamp[v] != corr_gen) continue;
          auto cv = corr_index[v];
          Millis nd = d + edge_ms(e) + eps;
          if (nd < hk[cv]) {
            hk[cv] = nd;
            pq.push({nd, cv});
          }
        }
      }
    }
  }
  auto hval = [&](std::uint32_t k, std::uint32_t p) -> Millis {
    if (exact) return h[k][p];
    if (k == K) return 0;
    if (!hc.empty() && corr_stamp[p] == corr_gen) {
      auto v = hc[k][corr_index[p]];
      if (v < kInf) return v;
    }
    const auto cell = static_cast<std::size_t>(k) * n + p;
    auto& c = hcache[cell];
    if (hstamp[cell] != hgen) {
      hstamp[cell] = hgen;
      Millis best = kInf;
      const auto& st = job.stages[k];
      for (std::size_t j = 0; j < st.spots.size(); ++j)
        best = std::min(best, line_ms(g.places[p], st.spots[j].place) + rest[k][j]);
      c = best;
    }
    return c;
  };
  if (hval(0, start) >= kInf) return std::nullopt;

  // a goto as the last stage: the robot parks where it was sent, not wherever it is free to stay
  const bool park_at_spot = K > 0 && job.stages.back().park_here;
  auto parks_ok = [&](std::uint32_t p) {
    if (park_at_spot) {
      for (const auto& sp : job.stages.back().spots)
        if (sp.place == g.places[p]) return true;
      return false;
    }
    // otherwise, with advice: not on a place another robot's route crosses
    if (parking && parking->transit) return (*parking->transit)[p] <= parking->own_count(p);
    return true;
  };

  SafeIntervals safe(base, extra, n);
  const auto& s0 = safe.at(start);
  std::uint32_t i0 = 0;
  while (i0 < s0.size() && !(s0[i0].from <= job.t0 && job.t0 < s0[i0].to)) ++i0;
  if (i0 == s0.size()) return std::nullopt;  // someone else holds the start place now

  thread_local std::vector<Node> nodes;
  nodes.clear();
  thread_local BestTable best;
  best.reset();
  auto key = [&](std::uint32_t p, std::uint32_t iv, std::uint32_t k) {
    return (static_cast<std::uint64_t>(k) * n + p) << 24 | iv;
  };
  thread_local std::vector<OpenEntry> open;  // a heap (std::push_heap / pop_heap, OpenEntry's order)
  open.clear();
  auto push = [&](Node nd) {
    auto k = key(nd.place, nd.interval, nd.stage);
    bool fresh = false;
    auto& b = best.at(k, &fresh);
    if (!fresh && b <= nd.g) return;
    b = nd.g;
    Millis hv = hval(nd.stage, nd.place);
    if (hv >= kInf) return;
    if (!exact) hv = static_cast<Millis>(std::min(static_cast<double>(hv) * limits.large_map_weight, double(kInf)));
    nodes.push_back(nd);
    open.push_back({nd.g + hv, nd.g, static_cast<std::int32_t>(nodes.size() - 1)});
    std::push_heap(open.begin(), open.end());
  };
  push({start, i0, 0, -1, job.t0, job.t0, 0, Node::start});

  std::int32_t goal = -1;
  std::int32_t fallback = -1;  // large sub-maps: the first place it could stay for ever against the advice
  std::size_t since_fallback = 0;
  std::int32_t last_resort = -1;  // such a place, but another robot's goal
  std::size_t local_expansions = 0;
  while (!open.empty()) {
    std::pop_heap(open.begin(), open.end());
    auto top = open.back();
    open.pop_back();
    const Node cur = nodes[static_cast<std::size_t>(top.node)];
    if (best.get(key(cur.place, cur.interval, cur.stage)) < cur.g) continue;
    if (++local_expansions > limits.max_expansions) break;
    if ((local_expansions & (tuning::kCancelCheckEvery - 1)) == 0 && limits.cancelled()) break;
    const auto& si = safe.at(cur.place);
    const Millis end_here = si[cur.interval].to;
    if (cur.stage == K) {
      if (end_here >= kForever) {
        if (parks_ok(cur.place)) {
          goal = top.node;
          break;
        }
        if (!exact && !park_at_spot) {
          // parking on where another robot still has to act would make its mission impossible: that
          // place only if there is nothing else
          if (parking && parking->blocks_goal(cur.place)) {
            if (last_resort < 0) last_resort = top.node;
          } else if (fallback < 0) {
            fallback = top.node;
          }
        }
      }
      if (fallback >= 0 && ++since_fallback > limits.large_map_park_budget) {
        goal = fallback;
        break;
      }
    } else {
      // do the stage's action here, if this place is one of its spots
      const auto& st = job.stages[cur.stage];
      for (std::uint32_t s = 0; s < st.spots.size(); ++s) {
        if (st.spots[s].place != g.places[cur.place]) continue;
        Millis t = cur.g;
        if (st.exclusive_object && st.spots[s].object.valid()) {
          auto o = st.spots[s].object.v;
          t = earliest_free(cur.g, st.duration + eps, base.object[o],
                            extra && o < extra->object.size() ? &extra->object[o] : nullptr);
        }
        Millis done = t + st.duration + marker(st) + eps;
        if (done > end_here) continue;
        push({cur.place, cur.interval, cur.stage + 1, top.node, done, t, s, Node::act});
      }
    }
    // move to a neighbour
    for (auto e = g.edge_begin[cur.place]; e < g.edge_begin[cur.place + 1]; ++e) {
      auto q = g.edge_to[e];
      if (!enter(q)) continue;
      const Millis d = edge_ms(e);
      const Millis latest = end_here - d - eps;  // must have left this place before its next occupant
      if (cur.g > latest) continue;
      const auto& sq = safe.at(q);
      // safe intervals are sorted and disjoint: skip the ones over before cur.g by bisection
      auto first = std::partition_point(sq.begin(), sq.end(), [&](const Safe& x) { return x.to <= cur.g; });
      for (auto j = static_cast<std::uint32_t>(first - sq.begin()); j < sq.size(); ++j) {
        Millis t = std::max(cur.g, sq[j].from);
        if (t > latest) break;
        if (t + d + eps > sq[j].to) continue;
        push({q, j, cur.stage, top.node, t + d + eps, t, 0, Node::move});
      }
    }
  }
  if (goal < 0) goal = fallback >= 0 ? fallback : last_resort;
  expansions += local_expansions;
  if (goal < 0) return std::nullopt;

  // Reconstruct: actions, the places occupied and when, the objects used.
  std::vector<std::int32_t> chain;
  for (auto i = goal; i >= 0; i = nodes[static_cast<std::size_t>(i)].parent) chain.push_back(i);
  std::reverse(chain.begin(), chain.end());
  RobotPath path;
  path.alone = K == 0 ? 0 : job.t0 + hval(0, start) - eps;  // h counts an epsilon after the last action
  std::uint32_t place = start;
  Millis entered = job.t0;
  for (std::size_t c = 1; c < chain.size(); ++c) {
    const Node& nd = nodes[static_cast<std::size_t>(chain[c])];
    const Node& pr = nodes[static_cast<std::size_t>(chain[c - 1])];
    if (nd.kind == Node::move) {
      const Millis d = nd.g - eps - nd.t;
      Action a;
      a.robot = job.robot;
      a.type = ActionType::goto_place;
      a.from = g.places[pr.place];
      a.place = g.places[nd.place];
      a.start = nd.t;
      a.duration = d;
      path.actions.push_back(a);
      path.occupancy.push_back({place, {entered, nd.t + d + eps, -1}});
      place = nd.place;
      entered = nd.t;
    } else if (nd.kind == Node::act) {
      const auto& st = job.stages[pr.stage];
      const auto& sp = st.spots[nd.spot];
      Action a;
      a.robot = job.robot;
      a.type = st.action;
      a.place = sp.place;
      a.object = sp.object;
      a.start = nd.t;
      a.duration = st.duration;
      a.mission = st.mission;
      path.actions.push_back(a);
      if (st.exclusive_object && sp.object.valid())
        path.uses.push_back({sp.object.v, {nd.t, nd.t + st.duration + eps, -1}});
      if (st.completes_mission) {
        Action m = a;
        m.type = ActionType::complete;
        m.start = nd.t + st.duration + eps;
        m.duration = 1;
        path.actions.push_back(m);
      }
    }
  }
  path.occupancy.push_back({place, {entered, kForever, -1}});
  path.finish = path.actions.empty() ? job.t0 : path.actions.back().end();
  return path;
}

}  // namespace fleetd::core::planning
