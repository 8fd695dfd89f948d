// fleet-bench lifelong (lifelong_bench.hpp). The simulation:
//   - time is simulated (ms); planning takes no simulated time, its wall-clock time is measured apart;
//   - a robot starts an action as soon as the Dispatcher releases it and ends it after its planned
//     duration (moves: up to --noise longer); the Dispatcher's dependency graph keeps robots apart;
//   - deliveries of a box that has no delivery open, to a random leaf, arrive as a Poisson stream at a load
//     (% of the capacity bound: robots / mean of pick-up + loaded travel + drop-off, no empty travel);
//   - incremental: an arrival is planned into the running plan (ReplanPolicy::add_missions), and the
//     merged plan replaces it the way fleetd's ReplanCoordinator does (running actions carried);
//     drain: an arrival cancels what has not started; when the running actions have ended, every unfinished
//     mission is planned again with the new ones in one round (fleetd before continuous operation);
//   - with no plan open, queued missions are planned in a round (both policies).
#include "lifelong_bench.hpp"

#include <fleetd/core/generators.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/core/validator.hpp>
#include <fleetd/server/dispatcher.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <queue>
#include <random>
#include <set>

namespace fleetd::bench {

using namespace fleetd::core;
using server::ActionState;
using server::Dispatcher;

namespace {

struct Scenario {
  std::string name;
  WorldSpec spec;
  double minutes;
};

/// The paper's 6x6 world with `robots` robots and `boxes` boxes on distinct random leaves.
WorldSpec paper_with(int robots, int boxes, std::uint64_t seed) {
  WorldSpec s = paper_world();
  World w(s);
  std::vector<std::string> leaves;
  for (auto l : w.leaves()) leaves.push_back(w.place(l).name);
  std::mt19937_64 rng(seed);
  std::shuffle(leaves.begin(), leaves.end(), rng);
  const auto robot = s.robots.front();
  s.robots.clear();
  std::vector<ObjectSpec> kept;
  for (auto& o : s.objects)
    if (o.cls != "box") kept.push_back(o);
  s.objects = kept;
  std::size_t next = 0;
  for (int i = 0; i < robots; ++i) {
    auto r = robot;
    r.name = "robot" + std::to_string(i + 1);
    r.place = leaves[next++];
    s.robots.push_back(r);
  }
  for (int i = 0; i < boxes; ++i) {
    ObjectSpec o;
    o.name = "box" + std::to_string(i + 1);
    o.cls = "box";
    o.place = leaves[next++];
    s.objects.push_back(o);
  }
  s.name = "paper-6x6-" + std::to_string(robots);
  return s;
}

std::optional<Scenario> scenario(const std::string& name, std::uint64_t seed) {
  if (name == "paper") return Scenario{"paper 6x6, 8 robots", paper_with(8, 16, seed), 60};
  GridParams p;
  p.chargers = 0;
  p.seed = seed;
  if (name == "grid20") {
    p.stems_x = p.stems_y = 20;
    p.robots = 50;
    p.objects = 100;
    return Scenario{"grid 20x20, 50 robots", grid_world(p), 30};
  }
  if (name == "grid50") {
    p.stems_x = p.stems_y = 50;
    p.robots = 500;
    p.objects = 1000;
    return Scenario{"grid 50x50, 500 robots", grid_world(p), 10};
  }
  return std::nullopt;
}

/// Shortest distances (metres) from one place over the world's connections.
std::vector<double> distances_from(const World& w, PlaceId from) {
  std::vector<double> d(w.place_count(), INFINITY);
  using Item = std::pair<double, std::uint32_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> q;
  d[from.v] = 0;
  q.push({0, from.v});
  while (!q.empty()) {
    auto [dist, p] = q.top();
    q.pop();
    if (dist > d[p]) continue;
    for (const auto& nb : w.neighbours(PlaceId{p}))
      if (dist + nb.distance < d[nb.place.v]) {
        d[nb.place.v] = dist + nb.distance;
        q.push({d[nb.place.v], nb.place.v});
      }
  }
  return d;
}

double pct(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size()))) - (p > 0 ? 1 : 0);
  return v[std::min(k, v.size() - 1)];
}

struct Result {
  std::string policy;
  std::size_t submitted = 0, completed = 0, failed = 0, invalid = 0, drains = 0, fallbacks = 0, widened = 0;
  double throughput_h = 0, bound_h = 0;
  double lat_p50 = 0, lat_p95 = 0, lat_max = 0, lone_p95 = 0, lone_p50 = 0;
  double busy = 0;
  std::size_t moves = 0, reversed = 0, extra_pickups = 0, extra_dropoffs = 0;
  double plan_p50 = 0, plan_p99 = 0, plan_max = 0;
  // where an incremental arrival's planning time goes (ReplanOutcome::times), p50 and p99 of each part:
  // reading the plan in execution and the state at now (other), the frame and the candidates (state), the
  // planner's coarse and fine parts, and the merge with the validator's pass over the merged plan
  std::vector<std::pair<std::string, std::pair<double, double>>> parts;
};

class Sim {
 public:
  Sim(const WorldSpec& start, bool incremental, double load, double mean_service_ms, double minutes, double noise,
      std::uint64_t seed, Millis commitment_ms)
      : names_(std::make_shared<const World>(start)), live_(start), incremental_(incremental),
        horizon_(static_cast<Millis>(minutes * 60'000)), noise_(noise), commitment_ms_(commitment_ms), rng_(seed),
        rate_per_ms_(load / 100.0 * static_cast<double>(start.robots.size()) / mean_service_ms),
        policy_(make_hierarchical_planner()), planner_(make_hierarchical_planner()) {
    inflight_.assign(start.robots.size(), std::nullopt);
    inflight_end_.assign(start.robots.size(), 0);
    last_move_.assign(start.robots.size(), {});
    for (auto l : names_->leaves()) leaves_.push_back(l);
  }

  Result run() {
    Millis next_arrival = draw_gap();
    while (true) {
      Millis next_done = events_.empty() ? kNever : events_.top().first;
      const Millis t = std::min(next_arrival, next_done);
      if (t > horizon_) break;
      now_ = t;
      if (next_arrival <= next_done) {
        arrive();
        next_arrival = now_ + draw_gap();
      } else {
        auto [when, robot] = events_.top();
        events_.pop();
        if (inflight_[robot] && inflight_end_[robot] == when) complete(robot);
      }
      pump();
    }
    return summarise();
  }

 private:
  static constexpr Millis kNever = std::numeric_limits<Millis>::max();
  struct Info {
    MissionSpec spec;
    Millis submitted = 0;
    Millis lone = 0;  // a robot alone on the map, the nearest one: its service time
    std::optional<Millis> done;
    bool failed = false;
    int pickups = 0, drops = 0;
  };

  Millis draw_gap() {
    std::exponential_distribution<double> gap(rate_per_ms_);
    return std::max<Millis>(1, static_cast<Millis>(gap(rng_)));
  }

  // ---- missions
  void arrive() {
    std::vector<std::uint32_t> free;
    for (std::uint32_t o = 0; o < live_.objects.size(); ++o)
      if (live_.objects[o].cls == "box" && !busy_objects_.count(live_.objects[o].name) &&
          !live_.objects[o].place.empty())
        free.push_back(o);
    if (free.empty()) return;  // every box has a delivery open: this arrival is lost to the generator
    const auto& obj = live_.objects[free[std::uniform_int_distribution<std::size_t>(0, free.size() - 1)(rng_)]];
    const auto at = *names_->find_place(obj.place);
    PlaceId target;
    do target = leaves_[std::uniform_int_distribution<std::size_t>(0, leaves_.size() - 1)(rng_)];
    while (target == at);
    Info info;
    info.spec.id = "m" + std::to_string(++ids_);
    info.spec.type = MissionType::delivery;
    info.spec.object = obj.name;
    info.spec.target = names_->place(target).name;
    info.submitted = now_;
    // the lone service time: the nearest robot drives to the box, carries it, puts it down
    const auto d = distances_from(*names_, at);
    double best = INFINITY;
    for (std::uint32_t r = 0; r < live_.robots.size(); ++r) {
      const auto& rs = live_.robots[r];
      best = std::min(best, d[names_->find_place(rs.place)->v] / rs.speed * 1000.0);
    }
    const auto& rs = live_.robots.front();
    info.lone = static_cast<Millis>(best + d[target.v] / rs.speed * 1000.0) + rs.times.pick_up + rs.times.drop_off;
    busy_objects_.insert(obj.name);
    missions_[info.spec.id] = info;
    queue_.push_back(info.spec.id);
    fresh_.insert(info.spec.id);
    ++submitted_;
    if (!open_) return round();
    if (incremental_) return into_plan();
    if (!draining_) drain();
  }

  void finish_mission(const std::string& id, bool failed) {
    auto& m = missions_[id];
    if (m.done || m.failed) return;
    if (failed) {
      m.failed = true;
    } else {
      m.done = now_;
    }
    busy_objects_.erase(m.spec.object);
  }

  std::vector<MissionSpec> take_queue() {
    std::vector<MissionSpec> out;
    for (const auto& id : queue_) out.push_back(missions_[id].spec);
    queue_.clear();
    return out;
  }

  void timed(double ms, const std::vector<MissionSpec>& planned) {
    for (const auto& m : planned)
      if (fresh_.erase(m.id)) plan_ms_.push_back(ms);
  }

  // ---- planning
  void round() {
    if (queue_.empty()) return;
    auto missions = take_queue();
    auto world = std::make_shared<const World>(*names_, live_);
    PlanRequest req;
    req.world = world.get();
    req.missions = missions;
    req.options = first_plan_only();
    InlineExecutor ex;
    const auto t0 = std::chrono::steady_clock::now();
    auto plan = planner_->solve(req, ex);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    timed(ms, missions);
    if (!validate(*world, missions, plan).ok()) {
      ++invalid_;
      for (const auto& m : missions) finish_mission(m.id, true);
      return;
    }
    for (const auto& f : plan.failures) finish_mission(f.mission, true);
    for (std::size_t i = 0; i < missions.size(); ++i)  // already where it should be
      if (plan.assignment[i] < 0 && !missions_[missions[i].id].failed) finish_mission(missions[i].id, false);
    install(world, std::move(plan), missions, 0, {});
  }

  void into_plan() {
    auto arrivals = take_queue();
    ReplanInput in;
    in.world = plan_world_.get();
    in.plan = &plan_;
    in.missions = &plan_missions_;
    in.state.now = now_ - origin_;
    const auto n = names_->robot_count();
    for (std::uint32_t r = 0; r < n; ++r) {
      RobotProgress p;
      p.robot = names_->robot(RobotId{r}).name;
      const auto& list = d_.of_robot(RobotId{r});
      while (p.completed < list.size() && d_.state(list[p.completed]) == ActionState::completed) ++p.completed;
      if (p.completed < list.size()) {
        const auto st = d_.state(list[p.completed]);
        if (st == ActionState::released || st == ActionState::started) {
          p.in_progress = true;
          p.started = started_at_[list[p.completed]] - origin_;
        }
      }
      in.state.robots.push_back(p);
    }
    InlineExecutor ex;
    const auto t0 = std::chrono::steady_clock::now();
    ArrivalOptions aopt;
    aopt.horizon_ms = commitment_ms_;
    for (const auto& m : arrivals) aopt.waited_ms.push_back(now_ - missions_[m.id].submitted);
    auto out = policy_.add_missions(in, arrivals, aopt, ex);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    timed(ms, arrivals);
    if (out.escalated) ++widened_;
    const auto& tm = out.times;
    parts_["other"].push_back(tm.total_ms - tm.state_ms - tm.planner_ms - tm.merge_ms);
    parts_["state"].push_back(tm.state_ms);
    parts_["coarse"].push_back(tm.coarse_ms);
    parts_["fine"].push_back(tm.fine_ms);
    parts_["merge+check"].push_back(tm.merge_ms);
    if (out.status != ReplanStatus::replanned) {
      if (out.status == ReplanStatus::failed) ++invalid_;
      ++fallbacks_;
      for (const auto& m : arrivals) queue_.push_back(m.id);
      return drain();
    }
    // the merged plan, as ReplanCoordinator::apply makes it: running actions first, on a timeline from the
    // earliest of them
    Millis base = 0;
    for (const auto& a : out.running) base = std::min(base, a.start);
    std::vector<Action> actions;
    std::vector<std::pair<std::uint32_t, Millis>> carried;  // robot, when it started
    for (auto a : out.running) {
      carried.push_back({a.robot.v, started_at_[*inflight_[a.robot.v]]});
      a.start -= base;
      actions.push_back(a);
    }
    for (auto a : out.plan.actions) {
      a.start -= base;
      actions.push_back(a);
    }
    auto start_spec = out.world;
    for (auto it = out.running.rbegin(); it != out.running.rend(); ++it) undo_effect(start_spec, *plan_world_, *it);
    for (const auto& f : out.plan.failures) finish_mission(f.mission, true);
    std::set<std::string> deferred(out.deferred.begin(), out.deferred.end());
    deferred.insert(out.waiting.begin(), out.waiting.end());
    const auto first_new = out.missions.size() - (arrivals.size() - deferred.size());
    for (std::size_t i = first_new; i < out.missions.size(); ++i)
      if (out.plan.assignment[i] < 0 && !missions_[out.missions[i].id].failed)
        finish_mission(out.missions[i].id, false);
    for (const auto& id : out.deferred) queue_.push_back(id);
    for (const auto& id : out.waiting) queue_.push_back(id);
    Plan next = out.plan;
    next.actions = actions;
    install(std::make_shared<const World>(*plan_world_, start_spec), std::move(next), out.missions, now_ + base,
            carried);
  }

  void drain() {
    draining_ = true;
    ++drains_;
    (void)d_.cancel_unstarted();  // robots start what they are given at once: nothing released is unstarted
    if (d_.finished()) close();
  }

  /// Makes `plan` the plan in execution; the first `carried.size()` actions are running since then.
  void install(std::shared_ptr<const World> world, Plan plan, std::vector<MissionSpec> missions, Millis origin,
               const std::vector<std::pair<std::uint32_t, Millis>>& carried) {
    plan_world_ = std::move(world);
    plan_ = std::move(plan);
    plan_missions_ = std::move(missions);
    origin_ = origin;
    std::vector<ActionState> states(plan_.actions.size(), ActionState::pending);
    started_at_.assign(plan_.actions.size(), -1);
    std::fill(inflight_.begin(), inflight_.end(), std::nullopt);
    for (std::size_t k = 0; k < carried.size(); ++k) {
      states[k] = ActionState::started;
      started_at_[k] = carried[k].second;
      inflight_[carried[k].first] = k;
    }
    d_.load(plan_.actions, states, names_->robot_count());
    for (std::uint32_t r = 0; r < names_->robot_count(); ++r) d_.set_ready(RobotId{r}, true);
    open_ = !d_.finished();
    if (!open_) close();
  }

  void close() {
    open_ = false;
    if (draining_) {
      std::vector<std::string> again;
      for (const auto& m : plan_missions_)
        if (!missions_[m.id].done && !missions_[m.id].failed) again.push_back(m.id);
      for (const auto& id : queue_)
        if (std::find(again.begin(), again.end(), id) == again.end()) again.push_back(id);
      queue_ = again;
      draining_ = false;
    } else {
      for (const auto& m : plan_missions_)  // the plan ended without it: it could not be done
        if (!missions_[m.id].done && !missions_[m.id].failed && !std::count(queue_.begin(), queue_.end(), m.id))
          finish_mission(m.id, true);
    }
    round();
  }

  // ---- execution
  void pump() {
    if (!open_) return;
    for (auto i : d_.release()) {
      const auto& a = d_.actions()[i];
      (void)d_.started(a.robot, i);
      Millis dur = a.duration;
      if (a.type == ActionType::goto_place && noise_ > 0)
        dur = static_cast<Millis>(
            std::llround(static_cast<double>(dur) * (1 + std::uniform_real_distribution<double>(0, noise_)(rng_))));
      started_at_[i] = now_;
      inflight_[a.robot.v] = i;
      inflight_end_[a.robot.v] = now_ + dur;
      events_.push({now_ + dur, a.robot.v});
    }
  }

  void complete(std::uint32_t r) {
    const auto i = *inflight_[r];
    inflight_[r].reset();
    const auto a = d_.actions()[i];
    (void)d_.completed(a.robot, i);
    busy_ms_ += static_cast<double>(now_ - started_at_[i]);
    apply_effect(live_, *plan_world_, a);
    const std::string* mission = a.mission >= 0 && static_cast<std::size_t>(a.mission) < plan_missions_.size()
                                     ? &plan_missions_[a.mission].id
                                     : nullptr;
    // a move undone: straight back along the previous move, with nothing done in between (leaving a
    // dead-end leaf after a pick-up there is not one)
    if (a.type == ActionType::goto_place) {
      ++moves_;
      if (last_move_[r].first == a.place && last_move_[r].second == a.from) ++reversed_;
      last_move_[r] = {a.from, a.place};
    } else if (a.type != ActionType::complete) {
      last_move_[r] = {};
    }
    if (a.type == ActionType::pick_up && mission) ++missions_[*mission].pickups;
    if (a.type == ActionType::drop_off && mission) ++missions_[*mission].drops;
    bool done = false;
    if (a.type == ActionType::complete && mission) {
      finish_mission(*mission, false);
      done = true;
    }
    if (d_.finished()) return close();
    if (done && incremental_ && !queue_.empty()) into_plan();  // a box a waiting mission needs may be free now
  }

  Result summarise() const {
    Result out;
    out.policy = incremental_ ? "incremental" : "drain";
    std::vector<double> lat, lone;
    for (const auto& [id, m] : missions_) {
      out.extra_pickups += static_cast<std::size_t>(std::max(0, m.pickups - 1));
      out.extra_dropoffs += static_cast<std::size_t>(std::max(0, m.drops - 1));
      if (m.failed) ++out.failed;
      if (!m.done) continue;
      ++out.completed;
      lat.push_back(static_cast<double>(*m.done - m.submitted) / 1000.0);
      lone.push_back(static_cast<double>(m.lone) / 1000.0);
    }
    out.submitted = submitted_;
    const double hours = static_cast<double>(horizon_) / 3.6e6;
    out.throughput_h = static_cast<double>(out.completed) / hours;
    out.lat_p50 = pct(lat, 50);
    out.lat_p95 = pct(lat, 95);
    out.lat_max = pct(lat, 100);
    out.lone_p50 = pct(lone, 50);
    out.lone_p95 = pct(lone, 95);
    out.busy = busy_ms_ / (static_cast<double>(names_->robot_count()) * static_cast<double>(horizon_));
    out.moves = moves_;
    out.reversed = reversed_;
    out.plan_p50 = pct(plan_ms_, 50);
    out.plan_p99 = pct(plan_ms_, 99);
    out.plan_max = pct(plan_ms_, 100);
    out.invalid = invalid_;
    out.drains = drains_;
    out.fallbacks = fallbacks_;
    out.widened = widened_;
    for (const char* k : {"other", "state", "coarse", "fine", "merge+check"})
      if (auto it = parts_.find(k); it != parts_.end())
        out.parts.push_back({k, {pct(it->second, 50), pct(it->second, 99)}});
    return out;
  }

  std::shared_ptr<const World> names_;
  WorldSpec live_;
  std::vector<PlaceId> leaves_;
  bool incremental_;
  Millis horizon_;
  double noise_;
  Millis commitment_ms_;  // ArrivalOptions::horizon_ms
  std::mt19937_64 rng_;
  double rate_per_ms_;
  ReplanPolicy policy_;
  std::unique_ptr<Planner> planner_;

  Millis now_ = 0;
  bool open_ = false, draining_ = false;
  std::shared_ptr<const World> plan_world_;
  Plan plan_;
  std::vector<MissionSpec> plan_missions_;
  Millis origin_ = 0;
  Dispatcher d_;
  std::vector<Millis> started_at_;
  std::vector<std::optional<std::size_t>> inflight_;
  std::vector<Millis> inflight_end_;
  std::vector<std::pair<PlaceId, PlaceId>> last_move_;
  std::priority_queue<std::pair<Millis, std::uint32_t>, std::vector<std::pair<Millis, std::uint32_t>>, std::greater<>>
      events_;

  std::map<std::string, Info> missions_;
  std::vector<std::string> queue_;
  std::set<std::string> busy_objects_, fresh_;
  std::size_t ids_ = 0, submitted_ = 0, moves_ = 0, reversed_ = 0, invalid_ = 0, drains_ = 0, fallbacks_ = 0,
              widened_ = 0;
  double busy_ms_ = 0;
  std::vector<double> plan_ms_;
  std::map<std::string, std::vector<double>> parts_;
};

/// Mean of pick-up + loaded travel + drop-off over random deliveries of the world's boxes (ms).
double mean_service_ms(const WorldSpec& spec, std::uint64_t seed) {
  World w(spec);
  std::mt19937_64 rng(seed ^ 0x5eedULL);
  std::vector<PlaceId> from;
  for (const auto& o : spec.objects)
    if (o.cls == "box" && !o.place.empty()) from.push_back(*w.find_place(o.place));
  const auto& leaves = w.leaves();
  double sum = 0;
  std::size_t n = 0;
  const auto& rs = spec.robots.front();
  for (std::size_t k = 0; k < std::min<std::size_t>(from.size(), 64); ++k) {
    const auto d = distances_from(w, from[k]);
    for (int j = 0; j < 32; ++j) {
      const auto t = leaves[std::uniform_int_distribution<std::size_t>(0, leaves.size() - 1)(rng)];
      if (t == from[k] || !std::isfinite(d[t.v])) continue;
      sum += d[t.v] / rs.speed * 1000.0 + static_cast<double>(rs.times.pick_up + rs.times.drop_off);
      ++n;
    }
  }
  return n ? sum / static_cast<double>(n) : 1.0;
}

}  // namespace

int lifelong(const LifelongOptions& opt) {
  nlohmann::json rows = nlohmann::json::array();
  bool bad = false;
  if (!opt.as_json)
    std::printf("%-24s %5s %-11s %5s %5s %6s %7s %22s %9s %5s %9s %9s %19s %4s %4s\n", "world", "load", "policy",
                "subm", "done", "per h", "x bound", "latency p50/p95/max s", "p95/lone", "busy", "reversed",
                "extra p/d", "plan ms p50/p99/max", "inv", "drn");
  for (const auto& name : opt.worlds) {
    auto sc = scenario(name, opt.seed);
    if (!sc) {
      std::fprintf(stderr, "fleet-bench lifelong: unknown world '%s' (paper, grid20, grid50)\n", name.c_str());
      return 2;
    }
    const double minutes = opt.minutes > 0 ? opt.minutes : sc->minutes;
    const double service = mean_service_ms(sc->spec, opt.seed);
    const double bound_h = static_cast<double>(sc->spec.robots.size()) * 3.6e6 / service;
    for (int load : opt.loads) {
      Result r[2];
      for (int k = 0; k < 2; ++k) {
        if ((k == 0 && opt.policies == "drain") || (k == 1 && opt.policies == "incremental")) continue;
        Sim sim(sc->spec, k == 0, load, service, minutes, opt.noise, opt.seed * 1000 + static_cast<std::uint64_t>(load),
                opt.horizon_ms);
        r[k] = sim.run();
        r[k].bound_h = bound_h;
        bad = bad || r[k].invalid > 0;
      }
      for (const auto& x : r) {
        if (x.policy.empty()) continue;
        const double ratio = x.throughput_h / bound_h;
        if (opt.as_json) {
          rows.push_back({{"world", sc->name},
                          {"load_pct", load},
                          {"policy", x.policy},
                          {"minutes", minutes},
                          {"submitted", x.submitted},
                          {"completed", x.completed},
                          {"failed", x.failed},
                          {"per_hour", x.throughput_h},
                          {"bound_per_hour", bound_h},
                          {"ratio_to_bound", ratio},
                          {"throughput_vs_drain", r[1].throughput_h > 0 ? x.throughput_h / r[1].throughput_h : 0.0},
                          {"latency_s", {{"p50", x.lat_p50}, {"p95", x.lat_p95}, {"max", x.lat_max}}},
                          {"lone_service_s", {{"p50", x.lone_p50}, {"p95", x.lone_p95}}},
                          {"latency_p95_over_lone_p95", x.lone_p95 > 0 ? x.lat_p95 / x.lone_p95 : 0.0},
                          {"busy_share", x.busy},
                          {"moves", x.moves},
                          {"reversed_moves", x.reversed},
                          {"extra_pickups", x.extra_pickups},
                          {"extra_dropoffs", x.extra_dropoffs},
                          {"planning_ms_per_arrival", {{"p50", x.plan_p50}, {"p99", x.plan_p99}, {"max", x.plan_max}}},
                          {"invalid_plans", x.invalid},
                          {"drains", x.drains},
                          {"fallbacks_to_drain", x.fallbacks},
                          {"arrivals_widened_to_every_robot", x.widened}});
          auto& parts = rows.back()["planning_parts_ms"] = nlohmann::json::object();
          for (const auto& [k, v] : x.parts) parts[k] = {{"p50", v.first}, {"p99", v.second}};
        } else {
          char lat[64], plan[64], rev[32], extra[32];
          std::snprintf(lat, sizeof lat, "%.0f/%.0f/%.0f", x.lat_p50, x.lat_p95, x.lat_max);
          std::snprintf(plan, sizeof plan, "%.2f/%.2f/%.1f", x.plan_p50, x.plan_p99, x.plan_max);
          std::snprintf(rev, sizeof rev, "%zu/%zu", x.reversed, x.moves);
          std::snprintf(extra, sizeof extra, "%zu/%zu", x.extra_pickups, x.extra_dropoffs);
          std::printf("%-24s %4d%% %-11s %5zu %5zu %6.1f %7.2f %22s %9.2f %4.0f%% %9s %9s %19s %4zu %4zu\n",
                      sc->name.c_str(), load, x.policy.c_str(), x.submitted, x.completed, x.throughput_h, ratio, lat,
                      x.lone_p95 > 0 ? x.lat_p95 / x.lone_p95 : 0.0, 100 * x.busy, rev, extra, plan, x.invalid,
                      x.drains);
          if (opt.parts && !x.parts.empty()) {
            std::printf("%-24s %17s planning parts p50/p99 ms:", "", "");
            for (const auto& [k, v] : x.parts) std::printf("  %s %.2f/%.2f", k.c_str(), v.first, v.second);
            std::printf("  (widened to every robot: %zu, fell back to a drain: %zu)\n", x.widened, x.fallbacks);
          }
        }
      }
      std::fflush(stdout);
    }
  }
  if (opt.as_json) std::printf("%s\n", rows.dump(2).c_str());
  return bad ? 1 : 0;
}

}  // namespace fleetd::bench
