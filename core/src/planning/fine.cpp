#include "fine.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>
#include <random>
#include <unordered_map>

namespace fleetd::core::planning {

namespace {
constexpr Millis kInf = std::numeric_limits<Millis>::max() / 2;
constexpr std::size_t kCbsMaxRobots = 16;
constexpr std::int32_t kStartHold = -1000;         // who-tags of start holds: kStartHold - job index
constexpr std::size_t kRepairExpansions = 60'000;  // one local repair, all its searches together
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
    if ((local_expansions & 1023) == 0 && limits.cancelled()) break;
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

namespace {

struct Conflict {
  bool found = false;
  bool on_object = false;
  std::uint32_t index = 0;      // place (local) or object
  std::int32_t a = -1, b = -1;  // job indices
  Interval ia, ib;
  Millis when = kInf;
};

/// The earliest overlap of two different robots' intervals on one place or one exclusive object.
Conflict first_conflict(const std::vector<RobotPath>& paths, std::size_t places, std::size_t objects) {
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
    for (auto [p, iv] : paths[r].occupancy) pl[p].push_back({iv.from, iv.to, static_cast<std::int32_t>(r)});
    for (auto [o, iv] : paths[r].uses) ob[o].push_back({iv.from, iv.to, static_cast<std::int32_t>(r)});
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

struct Constraint {
  std::int32_t robot;
  bool on_object;
  std::uint32_t index;
  Interval iv;
};

struct CtNode {
  std::vector<Constraint> constraints;
  std::vector<RobotPath> paths;
  Millis cost = 0;
};

Reservations constraints_for(std::int32_t robot, const std::vector<Constraint>& cs, std::size_t places,
                             std::size_t objects) {
  Reservations r;
  r.reset(places, objects);
  for (const auto& c : cs)
    if (c.robot == robot) insert_sorted(c.on_object ? r.object[c.index] : r.place[c.index], c.iv);
  return r;
}

}  // namespace

GroupResult plan_group(const World& w, const FineGraph& g, const std::vector<Job>& jobs,
                       const std::vector<Millis>& estimate, const Reservations& fixed, const SearchLimits& limits) {
  GroupResult out;
  const auto m = jobs.size();
  if (m == 0) {
    out.ok = true;
    return out;
  }
  // The group's search budget (deterministic), then the deadline and cancellation (the last guard).
  auto stop = [&] { return out.expansions > limits.group_expansions || limits.expired(); };
  // Prioritised planning: robots with the longest work first, idle robots last; a robot that fails moves
  // to the front and the round starts again (priority repair), a bounded number of times.
  std::vector<std::size_t> order(m);
  for (std::size_t i = 0; i < m; ++i) order[i] = i;
  // Where the robots' routes alone go: parking there for ever would block a robot planned later, and a
  // robot standing on other robots' routes is planned early so that it leaves before they come.
  std::vector<std::uint32_t> transit;
  for (const auto& j : jobs)
    for (auto pl : j.route) {
      if (transit.empty()) transit.assign(g.size(), 0);
      if (g.local[pl.v] >= 0) ++transit[static_cast<std::uint32_t>(g.local[pl.v])];
    }
  auto crossed = [&](std::size_t i) -> std::uint32_t {
    if (transit.empty()) return 0;
    auto l = g.local[jobs[i].start.v];
    if (l < 0) return 0;
    std::uint32_t own = 0;
    for (auto pl : jobs[i].route) own += pl == jobs[i].start ? 1 : 0;
    return transit[static_cast<std::uint32_t>(l)] - std::min(own, transit[static_cast<std::uint32_t>(l)]);
  };
  // large sub-maps: per place, how many stage spots (of any robot) it is, for the parking fallback
  std::vector<std::uint32_t> goals;
  if (g.size() > limits.exact_heuristic_leaves) {
    goals.assign(g.size(), 0);
    for (const auto& j : jobs)
      for (const auto& st : j.stages)
        for (const auto& sp : st.spots)
          if (g.local[sp.place.v] >= 0) ++goals[static_cast<std::uint32_t>(g.local[sp.place.v])];
  }
  std::vector<std::uint32_t> cross(m);
  for (std::size_t i = 0; i < m; ++i) cross[i] = crossed(i);
  const bool large = g.size() > limits.exact_heuristic_leaves;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    bool ia = jobs[a].stages.empty(), ib = jobs[b].stages.empty();
    if (ia != ib) return !ia;
    // (on large sub-maps the local repair takes care of robots standing in the way, and planning the
    // longest work first keeps the makespan near the lower bound: 1.09 -> 1.01 at 50x50 / 1,000 robots)
    if (!large && (cross[a] > 0) != (cross[b] > 0)) return cross[a] > 0;
    if (estimate.size() == m) return estimate[a] > estimate[b];
    return false;
  });
  if (limits.order_seed != 0) {
    // a neighbourhood of the improvement phase: another order among the robots with work (idle ones stay
    // last); Fisher-Yates with mt19937_64, which is the same on every platform
    std::size_t busy = 0;
    while (busy < m && !jobs[order[busy]].stages.empty()) ++busy;
    std::mt19937_64 rng(limits.order_seed);
    for (std::size_t i = busy; i > 1; --i) std::swap(order[i - 1], order[rng() % i]);
  }
  SearchLimits round_limits = limits;
  if (large) round_limits.max_expansions = std::min(limits.max_expansions, limits.large_map_expansions);
  // Start holds: every robot not yet planned holds its start at least until its quickest move out can end
  // (no valid plan has it gone sooner); with hold_starts, for ever.
  std::vector<Millis> quickest(m, kForever);
  for (std::size_t i = 0; i < m; ++i) {
    auto l = g.local[jobs[i].start.v];
    if (l < 0) continue;
    const auto u = static_cast<std::uint32_t>(l);
    for (auto e = g.edge_begin[u]; e < g.edge_begin[u + 1]; ++e)
      quickest[i] = std::min(quickest[i], travel_ms(g.edge_distance[e], w.robot(jobs[i].robot).speed) + limits.epsilon);
  }
  auto hold = [&](Reservations& res, std::size_t i, bool hold_starts) {
    auto l = g.local[jobs[i].start.v];
    if (l < 0) return;
    Millis until = hold_starts || quickest[i] >= kForever ? kForever : jobs[i].t0 + quickest[i];
    insert_sorted(res.place[static_cast<std::uint32_t>(l)],
                  {jobs[i].t0, until, kStartHold - static_cast<std::int32_t>(i)});
  };
  auto unhold = [&](Reservations& res, std::size_t i) {
    auto l = g.local[jobs[i].start.v];
    if (l < 0) return;
    auto& v = res.place[static_cast<std::uint32_t>(l)];
    v.erase(std::remove_if(v.begin(), v.end(),
                           [&](const Interval& iv) { return iv.who == kStartHold - static_cast<std::int32_t>(i); }),
            v.end());
  };
  // One robot against `res`: with parking advice first, then without; with drop, idle as the last resort.
  auto plan_one = [&](std::size_t i, const Reservations& res, bool hold_starts, bool drop,
                      const SearchLimits& lim) -> std::optional<RobotPath> {
    std::optional<RobotPath> p;
    out.dropped[i] = 0;
    bool advised = false;
    if (!hold_starts && !transit.empty()) {
      ParkingAdvice advice;
      advice.transit = &transit;
      for (auto pl : jobs[i].route)
        if (g.local[pl.v] >= 0) advice.own.push_back(static_cast<std::uint32_t>(g.local[pl.v]));
      std::sort(advice.own.begin(), advice.own.end());
      if (large) {
        advice.goals = &goals;
        for (const auto& st : jobs[i].stages)
          for (const auto& sp : st.spots)
            if (g.local[sp.place.v] >= 0) advice.own_goals.push_back(static_cast<std::uint32_t>(g.local[sp.place.v]));
        std::sort(advice.own_goals.begin(), advice.own_goals.end());
      }
      p = plan_robot(w, g, jobs[i], res, nullptr, lim, out.expansions, &advice);
      advised = true;
    }
    // on large sub-maps the advised search already falls back to parking against the advice: no second one
    if (!p && !(advised && large)) p = plan_robot(w, g, jobs[i], res, nullptr, lim, out.expansions);
    if (!p && drop && !jobs[i].stages.empty()) {
      Job idle = jobs[i];
      idle.stages.clear();
      p = plan_robot(w, g, idle, res, nullptr, lim, out.expansions);
      if (p) out.dropped[i] = 1;
    }
    return p;
  };
  // Local repair (large groups, where restarting a round costs a whole round): the robots already planned
  // whose reservations box the failing robot in near its start early on, or who park for ever on its route,
  // give up their paths; the failing robot is planned, then they are planned again after it, in their order.
  // All of it against the same reservations, so the paths stay conflict-free whatever happens; if any of
  // them finds no route, everything is put back as it was.
  const bool local_repair = m > kCbsMaxRobots;
  std::vector<std::int32_t> position(m, -1);  // in the current round, -1 while not planned
  auto blockers = [&](std::size_t i, const Reservations& res, int level) {
    std::vector<std::size_t> out_b;
    auto l = g.local[jobs[i].start.v];
    if (l < 0) return out_b;
    const int radius = level == 0 ? 2 : 3;
    const Millis horizon = jobs[i].t0 + (quickest[i] >= kForever ? 0 : quickest[i] * (level == 0 ? 4 : 12));
    std::vector<std::uint32_t> near{static_cast<std::uint32_t>(l)};
    for (int r = 0, begin = 0; r < radius; ++r) {
      const int end_r = static_cast<int>(near.size());
      for (int a = begin; a < end_r; ++a) {
        auto u = near[static_cast<std::size_t>(a)];
        for (auto e = g.edge_begin[u]; e < g.edge_begin[u + 1]; ++e)
          if (std::find(near.begin(), near.end(), g.edge_to[e]) == near.end()) near.push_back(g.edge_to[e]);
      }
      begin = end_r;
    }
    auto add = [&](const Interval& iv) {
      if (iv.who < 0 || static_cast<std::size_t>(iv.who) >= m || position[static_cast<std::size_t>(iv.who)] < 0) return;
      out_b.push_back(static_cast<std::size_t>(iv.who));
    };
    for (auto q : near)
      for (const auto& iv : res.place[q])
        if (iv.from < horizon && iv.to > jobs[i].t0) add(iv);
    if (level == 1)
      for (auto pl : jobs[i].route)
        if (auto q = g.local[pl.v]; q >= 0)
          for (const auto& iv : res.place[static_cast<std::uint32_t>(q)])
            if (iv.to >= kForever) add(iv);
    std::sort(out_b.begin(), out_b.end(), [&](std::size_t a, std::size_t b) { return position[a] < position[b]; });
    out_b.erase(std::unique(out_b.begin(), out_b.end()), out_b.end());
    return out_b;
  };
  // Every change a repair makes to a planned robot, so that a failed attempt puts back exactly what was.
  struct Saved {
    std::size_t j;
    RobotPath path;
    char dropped;
    std::int32_t pos;
  };
  std::vector<Saved> journal;
  std::size_t repair_stop = 0;  // out.expansions past which a repair gives up (it costs a round at most)
  // A robot planned, or not (position < 0, then it holds its start unless it is the one being planned).
  auto take_back = [&](Reservations& res, std::vector<RobotPath>& paths, std::size_t j, bool hold_starts) {
    journal.push_back({j, paths[j], out.dropped[j], position[j]});
    unreserve(res, paths[j], static_cast<std::int32_t>(j));
    position[j] = -1;
    hold(res, j, hold_starts);
  };
  auto roll_back = [&](Reservations& res, std::vector<RobotPath>& paths, std::size_t mark) {
    while (journal.size() > mark) {
      auto& s = journal.back();
      if (position[s.j] >= 0)
        unreserve(res, paths[s.j], static_cast<std::int32_t>(s.j));
      else
        unhold(res, s.j);
      paths[s.j] = std::move(s.path);
      out.dropped[s.j] = s.dropped;
      position[s.j] = s.pos;
      reserve(res, paths[s.j], static_cast<std::int32_t>(s.j));
      journal.pop_back();
    }
  };
  // Plans robot i (not planned, its start hold already lifted) at position `pos`, taking back and planning
  // again the robots that block it, recursively up to `depth`. On success i is planned; on failure every
  // robot is as before.
  auto repair = [&](auto&& self, std::size_t i, std::int32_t pos, Reservations& res, std::vector<RobotPath>& paths,
                    bool hold_starts, bool drop, int depth) -> bool {
    auto lim = limits;
    lim.max_expansions = std::min<std::size_t>(lim.max_expansions, 20'000);
    auto place = [&](std::size_t j, std::int32_t at) -> bool {  // plan j directly, or by repair
      if (out.expansions > repair_stop) return false;
      if (auto p = plan_one(j, res, hold_starts, drop, lim)) {
        reserve(res, *p, static_cast<std::int32_t>(j));
        paths[j] = std::move(*p);
        position[j] = at;
        return true;
      }
      return depth > 0 && self(self, j, at, res, paths, hold_starts, drop, depth - 1);
    };
    // attempt 2 * level + blockers_first: near blockers, then also those parked on its route; the failing
    // robot planned first, or the blockers first around its start held for ever and it after them
    for (int attempt = 0; attempt < 4; ++attempt) {
      const int level = attempt / 2;
      const bool blockers_first = attempt % 2 == 1;
      if (stop() || out.expansions > repair_stop) return false;
      auto bs = blockers(i, res, level);
      if (bs.empty() || bs.size() > 16) continue;
      const auto mark = journal.size();
      std::vector<std::int32_t> at;
      for (auto j : bs) {
        at.push_back(position[j]);
        take_back(res, paths, j, hold_starts);
      }
      bool ok = true;
      auto plan_blockers = [&] {
        for (std::size_t b = 0; b < bs.size() && ok; ++b) {
          unhold(res, bs[b]);
          if (!place(bs[b], at[b])) {
            hold(res, bs[b], hold_starts);  // roll_back expects an unplanned robot to hold its start
            ok = false;
          }
        }
      };
      if (blockers_first) {
        hold(res, i, true);
        plan_blockers();
        unhold(res, i);
        if (ok) ok = place(i, pos);
      } else {
        ok = place(i, pos);
        if (ok) plan_blockers();
      }
      if (ok) return true;
      // first the journal (a nested repair may have taken i back and planned it again: that is in it),
      // then i itself, planned in this attempt or not
      roll_back(res, paths, mark);
      if (position[i] >= 0) {
        unreserve(res, paths[i], static_cast<std::int32_t>(i));
        position[i] = -1;
      }
      out.dropped[i] = 0;
    }
    return false;
  };
  // One prioritised round in `order`. With hold_starts every robot not yet planned keeps where it stands
  // for ever, so earlier robots route around later ones instead of through them (more robust, but it
  // trades passing for detours, so it comes after plain rounds). With drop, a robot that finds no route
  // gives up its missions and is planned as an idle robot (it still has to get out of the way), so that
  // one hard robot does not fail a large group. Returns the position that failed, or m on success.
  auto round = [&](bool hold_starts, bool drop, std::vector<RobotPath>& paths) -> std::size_t {
    Reservations res = fixed;
    // tags >= 0 name the group's robots from here on (the fixed ones may carry world robot ids)
    for (auto& v : res.place)
      for (auto& iv : v) iv.who = -1;
    for (auto& v : res.object)
      for (auto& iv : v) iv.who = -1;
    for (std::size_t i = 0; i < m; ++i) hold(res, i, hold_starts);
    paths.assign(m, {});
    out.dropped.assign(m, 0);
    std::fill(position.begin(), position.end(), -1);
    for (std::size_t k = 0; k < m; ++k) {
      auto i = order[k];
      if (limits.expired()) return k;
      unhold(res, i);
      if (auto p = plan_one(i, res, hold_starts, drop, round_limits)) {
        reserve(res, *p, static_cast<std::int32_t>(i));
        paths[i] = std::move(*p);
        position[i] = static_cast<std::int32_t>(k);
        continue;
      }
      journal.clear();
      repair_stop = out.expansions + kRepairExpansions;
      bool ok = local_repair && repair(repair, i, static_cast<std::int32_t>(k), res, paths, hold_starts, drop, 1);
      if (!ok) return k;
    }
    return m;
  };
  // Rounds with priority repair: the robot that failed moves to the front, a bounded number of times.
  auto prioritised = [&](bool hold_starts) -> bool {
    const std::size_t attempts = limits.quick ? 2 : m <= kCbsMaxRobots ? 2 * m + 2 : 2;
    std::vector<char> failed_first(m, 0);
    std::vector<RobotPath> paths;
    for (std::size_t attempt = 0; attempt < attempts; ++attempt) {
      auto k = round(hold_starts, false, paths);
      if (k == m) {
        out.ok = true;
        out.paths = std::move(paths);
        return true;
      }
      if (stop()) return false;
      // first in line and still failing: alone against the fixed reservations there is no route
      if (k == 0 && failed_first[order[0]]++) break;
      std::rotate(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(k),
                  order.begin() + static_cast<std::ptrdiff_t>(k) + 1);
    }
    return false;
  };
  // With starts held, a robot whose goals are out of reach can always stay where it is: this round is the
  // one that (nearly) never fails.
  auto with_drops = [&](bool hold_starts) -> bool {
    if (limits.expired() || !limits.allow_drops) return false;
    std::vector<RobotPath> paths;
    if (round(hold_starts, true, paths) != m) return false;
    out.ok = true;
    out.paths = std::move(paths);
    std::size_t n_dropped = 0;
    for (auto d : out.dropped) n_dropped += d;
    out.reason = std::to_string(n_dropped) + " of " + std::to_string(m) +
                 " robots found no conflict-free route among the others' plans";
    return true;
  };
  auto deadline_reason = [&] {
    out.cause = FailureCause::deadline;
    out.reason =
        limits.cancelled()
            ? "planning was cancelled before a conflict-free plan was found for " + std::to_string(m) + " robots"
            : "the planning deadline passed before a conflict-free plan was found for " + std::to_string(m) + " robots";
    return out;
  };
  if (prioritised(false)) return out;
  if (limits.expired()) return deadline_reason();
  if (limits.quick) {
    out.reason = "an improvement candidate: prioritised planning found no plan";
    return out;
  }
  if (m > kCbsMaxRobots) {
    if (with_drops(false) || with_drops(true)) return out;
    if (limits.expired()) return deadline_reason();
  }

  // Each robot alone: who cannot reach its goals at all fails the group with a precise reason.
  std::vector<RobotPath> alone(m);
  for (std::size_t i = 0; i < m; ++i) {
    auto p = plan_robot(w, g, jobs[i], fixed, nullptr, limits, out.expansions);
    if (!p) {
      out.reason = "robot " + w.robot(jobs[i].robot).name + " has no route to its goals in the sub-map";
      return out;
    }
    alone[i] = std::move(*p);
  }
  if (m > kCbsMaxRobots) {
    out.reason = "no conflict-free plan found by prioritised planning for a group of " + std::to_string(m) +
                 " robots (conflict-based search is used up to " + std::to_string(kCbsMaxRobots) + ")";
    return out;
  }

  // CBS over the group, SIPP as the low level, best-first by total finish time.
  const auto P = g.size(), O = w.object_count();
  std::vector<CtNode> tree;
  auto cmp = [&](std::size_t a, std::size_t b) {
    if (tree[a].cost != tree[b].cost) return tree[a].cost > tree[b].cost;
    return a > b;
  };
  std::priority_queue<std::size_t, std::vector<std::size_t>, decltype(cmp)> open(cmp);
  tree.push_back({{}, alone, cost_of(alone)});
  open.push(0);
  const std::size_t max_nodes = 4000;
  while (!open.empty() && tree.size() < max_nodes && !stop()) {
    auto id = open.top();
    open.pop();
    auto conflict = first_conflict(tree[id].paths, P, O);
    if (!conflict.found) {
      out.ok = true;
      out.paths = tree[id].paths;
      return out;
    }
    for (int side = 0; side < 2; ++side) {
      auto robot = side == 0 ? conflict.a : conflict.b;
      auto other = side == 0 ? conflict.ib : conflict.ia;
      CtNode child;
      child.constraints = tree[id].constraints;
      child.constraints.push_back({robot, conflict.on_object, conflict.index, {other.from, other.to, -1}});
      auto extra = constraints_for(robot, child.constraints, P, O);
      auto p = plan_robot(w, g, jobs[static_cast<std::size_t>(robot)], fixed, &extra, limits, out.expansions);
      if (!p) continue;
      child.paths = tree[id].paths;
      child.paths[static_cast<std::size_t>(robot)] = std::move(*p);
      child.cost = cost_of(child.paths);
      tree.push_back(std::move(child));
      open.push(tree.size() - 1);
    }
  }
  if (limits.expired()) return deadline_reason();
  if (prioritised(true) || with_drops(false) || with_drops(true)) return out;
  if (limits.expired()) return deadline_reason();
  out.reason = "no conflict-free plan for robots";
  for (const auto& j : jobs) out.reason += " " + w.robot(j.robot).name;
  out.reason += " within the search limits";
  return out;
}

}  // namespace fleetd::core::planning
