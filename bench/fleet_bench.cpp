// fleet-bench: planner benchmarks, each run side by side with the baseline it is compared to.
//   table5  the paper's 24 delivery cases: hierarchical vs the flat baseline vs the paper's POPF figures
//   scale   grid worlds from 6 x 6 to 50 x 50 stems, 2 to 1,000 robots with as many deliveries
//   quality seeded random grids: makespan / true lower bound, missions given up, planning time, for the
//           allocation before issue 13, today's planner, and an explicitly given assignment
//   replan  the paper's Table 6: re-planning after a blocked path or a breakdown (replan_bench.cpp)
//   lifelong  continuous operation on a simulated clock: incremental arrivals vs drain (lifelong_bench.cpp)
//   http    fleetd's mission submissions vs a minimal Beast server answering the same bytes (server_bench.cpp)
//   robots  N robot WebSockets sending heartbeats and reports: reply latency, fleetd's RSS (server_bench.cpp)
//   stall   issue 12's worst inputs against a live fleetd: the longest I/O-thread stall (stall_bench.cpp)
// A table by default, JSON with --json. Times are medians over --repeat runs (the machine is shared).
#include "lifelong_bench.hpp"
#include "replan_bench.hpp"
#ifdef FLEETD_SERVER_BENCH
#include "server_bench.hpp"
#include "stall_bench.hpp"
#endif

#include <fleetd/core/generators.hpp>
#include <fleetd/core/paper_cases.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/validator.hpp>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <tuple>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <thread>

#ifdef FLEETD_MIMALLOC
#include <mimalloc.h>
#endif

using namespace fleetd::core;
using nlohmann::json;

namespace {

class PoolExecutor final : public Executor {
 public:
  explicit PoolExecutor(unsigned threads) : threads_(std::max(1u, threads)) {}
  void run_all(std::vector<std::function<void()>>& jobs) override {
    if (threads_ == 1 || jobs.size() < 2) {
      for (auto& j : jobs) j();
      return;
    }
    std::atomic<std::size_t> next{0};
    auto worker = [&] {
      for (std::size_t i; (i = next.fetch_add(1)) < jobs.size();) jobs[i]();
    };
    std::vector<std::thread> ts;
    for (unsigned t = 1; t < threads_; ++t) ts.emplace_back(worker);
    worker();
    for (auto& t : ts) t.join();
  }

 private:
  unsigned threads_;
};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  auto n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

struct Measured {
  Plan plan;
  double total_ms = 0, coarse_ms = 0, fine_ms = 0, first_ms = 0;
  bool valid = false;
};

Measured measure(const World& w, const std::vector<MissionSpec>& ms, std::string_view planner, int repeat,
                 Executor& ex) {
  PlanRequest req;
  req.world = &w;
  req.missions = ms;
  std::vector<double> total, coarse, fine, first;
  Measured m;
  for (int i = 0; i < repeat; ++i) {
    auto t0 = std::chrono::steady_clock::now();
    auto p = make_planner(planner)->solve(req, ex);
    total.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    coarse.push_back(p.stats.times.coarse_ms);
    fine.push_back(p.stats.times.fine_ms);
    first.push_back(p.stats.first_plan_ms);
    if (i == 0) m.plan = std::move(p);
  }
  m.total_ms = median(total);
  m.first_ms = median(first);
  m.coarse_ms = median(coarse);
  m.fine_ms = median(fine);
  m.valid = validate(w, ms, m.plan).ok() && m.plan.status == PlanStatus::complete;
  return m;
}

double over_bound(const PlanStats& s) {
  return s.true_lower_bound > 0 ? static_cast<double>(s.makespan) / static_cast<double>(s.true_lower_bound) : 0;
}

json row_of(const Measured& m) {
  return {{"total_ms", m.total_ms},
          {"first_plan_ms", m.first_ms},
          {"improvement_rounds", m.plan.stats.improvement_rounds},
          {"coarse_ms", m.coarse_ms},
          {"fine_ms", m.fine_ms},
          {"places_coarse", m.plan.stats.places_coarse},
          {"places_fine", m.plan.stats.places_fine},
          {"groups", m.plan.groups.size()},
          {"makespan_s", static_cast<double>(m.plan.stats.makespan) / 1000.0},
          {"lower_bound_s", static_cast<double>(m.plan.stats.assignment_solo) / 1000.0},  // its old name
          {"assignment_solo_s", static_cast<double>(m.plan.stats.assignment_solo) / 1000.0},
          {"true_lower_bound_s", static_cast<double>(m.plan.stats.true_lower_bound) / 1000.0},
          {"true_lower_bound_exact", m.plan.stats.true_lower_bound_exact},
          {"makespan_over_true_bound", over_bound(m.plan.stats)},
          {"valid", m.valid}};
}

std::vector<std::pair<PaperCase, json>> load_cases(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read " + path);
  auto j = json::parse(in);
  std::vector<std::pair<PaperCase, json>> out;
  for (const auto& c : j.at("cases")) {
    PaperCase pc;
    pc.case_no = c.at("case");
    pc.instance = c.at("instance");
    pc.robots = c.at("robots").get<std::vector<int>>();
    pc.objects = c.at("objects").get<std::vector<int>>();
    pc.targets = c.at("targets").get<std::vector<int>>();
    out.emplace_back(pc, c.value("paper_table5", json::object()));
  }
  return out;
}

int table5(const std::string& cases_path, int repeat, unsigned threads, bool as_json) {
  PoolExecutor ex(threads);
  json rows = json::array();
  if (!as_json)
    std::printf("%-5s %6s | %8s %8s %8s %8s %6s %6s %4s %9s %9s %9s %6s | %9s %6s %9s | %7s | %8s %8s | %s\n", "case",
                "robots", "h_first", "h_total", "h_coarse", "h_fine", "p_crs", "p_fine", "grp", "makespan", "solo_asg",
                "true_lb", "m/tlb", "f_total", "f_pl", "f_mkspan", "ratio", "paper_h", "paper_f", "valid");
  std::vector<double> ratios, h_totals, h_firsts, quality, truth;
  for (const auto& [c, paper] : load_cases(cases_path)) {
    World w(paper_case_world(c));
    auto ms = paper_case_missions(c);
    auto h = measure(w, ms, "hierarchical", repeat, ex);
    auto f = measure(w, ms, "flat", repeat, ex);
    double ratio = h.total_ms > 0 ? f.total_ms / h.total_ms : 0;
    ratios.push_back(ratio);
    h_totals.push_back(h.total_ms);
    h_firsts.push_back(h.first_ms);
    if (h.plan.stats.assignment_solo > 0)
      quality.push_back(static_cast<double>(h.plan.stats.makespan) / static_cast<double>(h.plan.stats.assignment_solo));
    if (h.plan.stats.true_lower_bound > 0) truth.push_back(over_bound(h.plan.stats));
    json row = {{"case", c.case_no},
                {"instance", c.instance},
                {"robots", c.robots.size()},
                {"hierarchical", row_of(h)},
                {"flat", row_of(f)},
                {"flat_over_hierarchical", ratio},
                {"paper", paper}};
    rows.push_back(row);
    if (!as_json) {
      auto pd = [&](const char* k) { return paper.contains(k) && !paper[k].is_null() ? paper[k].get<double>() : -1.0; };
      std::printf(
          "%d.%-3d %6zu | %8.3f %8.3f %8.3f %8.3f %6zu %6zu %4zu %9.3f %9.3f %9.3f %6.3f | %9.3f %6zu %9.3f | %6.1fx | "
          "%8.2f %8s | %s\n",
          c.case_no, c.instance, c.robots.size(), h.first_ms, h.total_ms, h.coarse_ms, h.fine_ms,
          h.plan.stats.places_coarse, h.plan.stats.places_fine, h.plan.groups.size(),
          static_cast<double>(h.plan.stats.makespan) / 1000.0,
          static_cast<double>(h.plan.stats.assignment_solo) / 1000.0,
          static_cast<double>(h.plan.stats.true_lower_bound) / 1000.0, over_bound(h.plan.stats), f.total_ms,
          f.plan.stats.places_fine, static_cast<double>(f.plan.stats.makespan) / 1000.0, ratio, pd("seconds_total"),
          pd("seconds_previous") < 0 ? ">180" : std::to_string(pd("seconds_previous")).substr(0, 6).c_str(),
          h.valid && f.valid ? "yes" : "NO");
    }
  }
  if (as_json) {
    std::cout << rows.dump(1) << "\n";
  } else {
    std::printf(
        "\nhierarchical total: median %.3f ms, max %.3f ms over %zu cases (median of %d runs each, %u threads)\n",
        median(h_totals), *std::max_element(h_totals.begin(), h_totals.end()), h_totals.size(), repeat, threads);
    std::printf("hierarchical first plan: median %.3f ms, max %.3f ms (h_total adds the anytime improvement)\n",
                median(h_firsts), *std::max_element(h_firsts.begin(), h_firsts.end()));
    std::printf(
        "flat / hierarchical time: median %.2fx; makespan / solo time of the assignment: median %.3f, max %.3f\n",
        median(ratios), median(quality), *std::max_element(quality.begin(), quality.end()));
    std::printf("makespan / true lower bound: median %.3f, max %.3f\n", median(truth),
                *std::max_element(truth.begin(), truth.end()));
  }
  return 0;
}

long peak_rss_kib() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss;
}

int scale(int repeat, unsigned threads, bool as_json, int max_side, int max_robots, int min_robots, unsigned seed) {
  PoolExecutor ex(threads);
  struct Size {
    int side, robots;
  };
  std::vector<Size> sizes{{6, 2}, {6, 10}, {10, 20}, {20, 100}, {30, 300}, {50, 500}, {50, 1000}};
  json rows = json::array();
  if (!as_json)
    std::printf("%-7s %6s %7s | %9s %8s %8s %8s %8s | %9s %9s %6s %9s %6s | %6s %8s | %s\n", "stems", "robots",
                "leaves", "total_ms", "alloc", "coarse", "group", "fine", "makespan", "solo_asg", "ratio", "true_lb",
                "m/tlb", "groups", "rss_MiB", "valid");
  for (auto [side, robots] : sizes) {
    if (side > max_side || robots > max_robots || robots < min_robots) continue;
    GridParams gp;
    gp.stems_x = gp.stems_y = side;
    gp.leaves_per_stem = 5;
    gp.robots = robots;
    gp.objects = robots;
    gp.chargers = 2;
    gp.seed = seed;
    gp.dead_end_ratio = 0.1;
    World w(grid_world(gp));
    auto ms = grid_deliveries(w, seed + 4);  // the missions' targets (seed 7: the figures in docs/benchmarks.md)
    PlanRequest req;
    req.world = &w;
    req.missions = ms;
    std::vector<double> total;
    Plan plan;
    for (int i = 0; i < repeat; ++i) {
      auto t0 = std::chrono::steady_clock::now();
      auto p = make_hierarchical_planner()->solve(req, ex);
      total.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      if (i == 0) plan = std::move(p);
    }
    auto t0 = std::chrono::steady_clock::now();
    bool valid = validate(w, ms, plan).ok();
    double validate_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::size_t failed = plan.failures.size();
    const auto& st = plan.stats;
    double ratio = st.assignment_solo ? static_cast<double>(st.makespan) / static_cast<double>(st.assignment_solo) : 0;
    double rss = static_cast<double>(peak_rss_kib()) / 1024.0;
    json row = {{"stems", side * side},
                {"side", side},
                {"robots", robots},
                {"leaves", w.leaves().size()},
                {"missions", ms.size()},
                {"failed_missions", failed},
                {"total_ms", median(total)},
                {"allocation_ms", st.times.allocation_ms},
                {"coarse_ms", st.times.coarse_ms},
                {"grouping_ms", st.times.grouping_ms},
                {"fine_ms", st.times.fine_ms},
                {"merge_ms", st.times.merge_ms},
                {"validate_ms", validate_ms},
                {"groups", plan.groups.size()},
                {"merge_rounds", st.merge_rounds},
                {"fine_expansions", st.fine_expansions},
                {"makespan_s", static_cast<double>(st.makespan) / 1000.0},
                {"lower_bound_s", static_cast<double>(st.assignment_solo) / 1000.0},
                {"makespan_over_lower_bound", ratio},
                {"assignment_solo_s", static_cast<double>(st.assignment_solo) / 1000.0},
                {"true_lower_bound_s", static_cast<double>(st.true_lower_bound) / 1000.0},
                {"makespan_over_true_bound", over_bound(st)},
                {"peak_rss_mib", rss},
                {"valid", valid},
                {"first_failure", plan.failures.empty() ? "" : plan.failures.front().reason}};
    rows.push_back(row);
    if (!as_json)
      std::printf(
          "%3dx%-3d %6d %7zu | %9.2f %8.2f %8.2f %8.2f %8.2f | %9.1f %9.1f %6.3f %9.1f %6.3f | %6zu %8.1f | %s%s\n",
          side, side, robots, w.leaves().size(), median(total), st.times.allocation_ms, st.times.coarse_ms,
          st.times.grouping_ms, st.times.fine_ms, static_cast<double>(st.makespan) / 1000.0,
          static_cast<double>(st.assignment_solo) / 1000.0, ratio, static_cast<double>(st.true_lower_bound) / 1000.0,
          over_bound(st), plan.groups.size(), rss, valid ? "yes" : "NO",
          failed ? (" (" + std::to_string(failed) + " missions failed)").c_str() : "");
    if (!as_json && failed) std::printf("        first failure: %s\n", plan.failures.front().reason.c_str());
    std::fflush(stdout);
  }
  if (as_json) std::cout << rows.dump(1) << "\n";
  return 0;
}

// ---- fleet-bench quality: how far plans are from the best, on seeded random instances
double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) - 1;
  return v[std::min(i, v.size() - 1)];
}

/// One robot per delivery when there are no more deliveries than robots: pairs by straight-line distance
/// from the robot to the box, shortest first (what "a better assignment, through the robot field" means).
std::vector<MissionSpec> one_robot_each(const World& w, std::vector<MissionSpec> ms) {
  if (ms.size() > w.robot_count()) return {};
  std::vector<std::tuple<double, std::size_t, std::uint32_t>> pairs;
  for (std::size_t m = 0; m < ms.size(); ++m) {
    const auto o = w.find_object(ms[m].object);
    const auto at = o ? w.object_place(*o) : std::nullopt;
    if (!at) return {};
    const auto& q = w.place(*at).position;
    for (std::uint32_t r = 0; r < w.robot_count(); ++r) {
      const auto& p = w.place(w.robot_place(RobotId{r})).position;
      pairs.emplace_back(std::hypot(p.x - q.x, p.y - q.y) / w.robot(RobotId{r}).speed, m, r);
    }
  }
  std::sort(pairs.begin(), pairs.end());
  std::vector<char> robot_used(w.robot_count(), 0), done(ms.size(), 0);
  for (const auto& [d, m, r] : pairs) {
    if (robot_used[r] || done[m]) continue;
    robot_used[r] = done[m] = 1;
    ms[m].robot = w.robot(RobotId{r}).name;
  }
  return ms;
}

int quality(int instances, unsigned threads, bool as_json, int max_side, std::uint64_t seed) {
  PoolExecutor ex(threads);
  struct Class {
    std::string name;
    int min_side, max_side, max_robots, max_boxes, count;
    int fixed_robots = 0;  // large grids: this many robots and boxes, one instance
  };
  std::vector<Class> classes{{"3-4 stems, <=4 robots", 3, 4, 4, 4, instances},
                             {"5-8 stems, <=10 robots", 5, 8, 10, 12, instances},
                             {"9-12 stems, <=30 robots", 9, 12, 30, 30, instances}};
  if (max_side >= 30) classes.push_back({"30x30, 300 robots", 30, 30, 300, 300, 1, 300});
  if (max_side >= 50) classes.push_back({"50x50, 1000 robots", 50, 50, 1000, 1000, 1, 1000});
  const char* variants[] = {"before", "today", "given"};
  json rows = json::array();
  if (!as_json)
    std::printf("%-24s %-7s %4s | %7s %7s %7s %6s | %7s %7s | %7s %7s | %8s %6s | %9s %9s | %s\n", "class", "variant",
                "n", "median", "p90", "max", "exact", "ex_p90", "ex_max", "fb_p90", "fb_max", "given_up", "unsafe",
                "first_ms", "total_ms",
                "(makespan / true lower bound; ex_: instances with the exhaustive search; fb_: those over the "
                "plain fleet bound, robots alone)");
  std::uint64_t inst_seed = seed;
  for (const auto& c : classes) {
    struct Acc {
      std::vector<double> ratio, first, total;
      std::vector<double> exact_ratio;  // over the instances whose bound includes the exhaustive search
      std::vector<double> fleet_ratio;  // those, over the plain brute-force fleet bound (robots alone)
      std::size_t exact = 0, given_up = 0, unsafe = 0, planned = 0;
    };
    Acc acc[3];
    for (int i = 0; i < c.count; ++i) {
      GridParams gp;
      if (c.fixed_robots > 0) {
        gp.stems_x = gp.stems_y = c.min_side;
        gp.leaves_per_stem = 5;
        gp.robots = gp.objects = c.fixed_robots;
        gp.chargers = 0;
        gp.dead_end_ratio = 0.1;
        gp.seed = inst_seed;
      } else {
        gp = random_grid_params(inst_seed, c.min_side, c.max_side, c.max_robots, c.max_boxes);
      }
      ++inst_seed;
      World w(grid_world(gp));
      const auto ms = grid_deliveries(w, gp.seed + 1);
      Millis bound = 0, fleet = 0;
      bool exact = false;
      for (int v : {1, 0, 2}) {  // today first: its plan carries the free problem's true lower bound
        PlanRequest req;
        req.world = &w;
        req.missions = v == 2 ? one_robot_each(w, ms) : ms;
        if (req.missions.empty()) continue;
        if (v == 0) {  // fleetd before issue 13: greedy allocation without local search, no improvement
          req.options.allocation_local_search = false;
          req.options.improve = false;
        }
        const auto t0 = std::chrono::steady_clock::now();
        auto p = make_hierarchical_planner()->solve(req, ex);
        const double ms_total =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        if (v == 1) {
          bound = p.stats.true_lower_bound;
          exact = p.stats.true_lower_bound_exact;
          fleet = p.stats.fleet_bound;
        }
        auto& a = acc[v];
        ++a.planned;
        if (!validate(w, req.missions, p).ok()) ++a.unsafe;
        a.given_up += p.failures.size();
        a.first.push_back(p.stats.first_plan_ms > 0 ? p.stats.first_plan_ms : p.stats.times.total_ms);
        a.total.push_back(ms_total);
        // over the free problem's bound (the given assignment's own bound is higher: it is a restriction)
        if (p.failures.empty() && bound > 0) {
          a.ratio.push_back(static_cast<double>(p.stats.makespan) / static_cast<double>(bound));
          if (exact) a.exact_ratio.push_back(a.ratio.back());
          if (exact && fleet > 0)
            a.fleet_ratio.push_back(static_cast<double>(p.stats.makespan) / static_cast<double>(fleet));
        }
        if (v == 1 && exact) ++a.exact;
      }
    }
    for (int v = 0; v < 3; ++v) {
      const auto& a = acc[v];
      json row = {{"class", c.name},
                  {"variant", variants[v]},
                  {"instances", a.planned},
                  {"complete", a.ratio.size()},
                  {"ratio_median", median(a.ratio)},
                  {"ratio_p90", percentile(a.ratio, 0.9)},
                  {"ratio_max", a.ratio.empty() ? 0.0 : *std::max_element(a.ratio.begin(), a.ratio.end())},
                  {"exact_bounds", acc[1].exact},
                  {"exact_ratio_median", median(a.exact_ratio)},
                  {"exact_ratio_p90", percentile(a.exact_ratio, 0.9)},
                  {"exact_ratio_max",
                   a.exact_ratio.empty() ? 0.0 : *std::max_element(a.exact_ratio.begin(), a.exact_ratio.end())},
                  {"fleet_ratio_p90", percentile(a.fleet_ratio, 0.9)},
                  {"fleet_ratio_max",
                   a.fleet_ratio.empty() ? 0.0 : *std::max_element(a.fleet_ratio.begin(), a.fleet_ratio.end())},
                  {"missions_given_up", a.given_up},
                  {"unsafe_plans", a.unsafe},
                  {"first_plan_ms_median", median(a.first)},
                  {"total_ms_median", median(a.total)}};
      rows.push_back(row);
      if (!as_json)
        std::printf(
            "%-24s %-7s %4zu | %7.3f %7.3f %7.3f %6zu | %7.3f %7.3f | %7.3f %7.3f | %8zu %6zu | %9.2f %9.2f |\n",
            c.name.c_str(), variants[v], a.planned, median(a.ratio), percentile(a.ratio, 0.9),
            a.ratio.empty() ? 0.0 : *std::max_element(a.ratio.begin(), a.ratio.end()), acc[1].exact,
            percentile(a.exact_ratio, 0.9),
            a.exact_ratio.empty() ? 0.0 : *std::max_element(a.exact_ratio.begin(), a.exact_ratio.end()),
            percentile(a.fleet_ratio, 0.9),
            a.fleet_ratio.empty() ? 0.0 : *std::max_element(a.fleet_ratio.begin(), a.fleet_ratio.end()), a.given_up,
            a.unsafe, median(a.first), median(a.total));
    }
    std::fflush(stdout);
  }
  if (as_json) std::cout << rows.dump(1) << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
#ifdef FLEETD_MIMALLOC
  mi_option_set(mi_option_decommit_delay, 10'000);  // as fleetd (server/main.cpp): what fleetd runs is measured
#endif
  CLI::App app{"fleet-bench: fleetd's planner benchmarks, side by side with their baselines"};
  app.require_subcommand(1);
  bool as_json = false;
  int repeat = 15;
  unsigned threads = std::max(1u, std::thread::hardware_concurrency());
  std::string cases = FLEETD_SOURCE_DIR "/config/paper/table4_cases.json";
  auto* t5 = app.add_subcommand("table5", "the paper's 24 delivery cases: hierarchical vs flat vs the paper (Table 5)");
  t5->add_option("--cases", cases, "table4_cases.json");
  int max_side = 50, max_robots = 1000, min_robots = 0;
  auto* sc = app.add_subcommand("scale", "grid worlds 6x6..50x50 stems, 2..1000 robots with as many deliveries");
  sc->add_option("--max-side", max_side, "largest grid side to run");
  sc->add_option("--max-robots", max_robots, "largest robot count to run");
  sc->add_option("--min-robots", min_robots, "smallest robot count to run");
  unsigned scale_seed = 7;
  sc->add_option("--seed", scale_seed, "seed of the grid worlds and their deliveries");
  int q_instances = 30, q_max_side = 50;
  std::uint64_t q_seed = 1;
  auto* qu = app.add_subcommand(
      "quality", "seeded random grids: makespan / true lower bound, before vs today vs a given assignment");
  qu->add_option("--instances", q_instances, "random instances per size class")->check(CLI::Range(1, 10000));
  qu->add_option("--seed", q_seed, "seed of the first instance");
  qu->add_option("--max-side", q_max_side, "30: add 30x30/300; 50: also 50x50/1000");
  qu->add_flag("--json", as_json, "print JSON instead of a table");
  qu->add_option("--threads", threads, "worker threads for the fine plans")->check(CLI::Range(1, 64));
  double replan_at = 0.3;
  auto* rp =
      app.add_subcommand("replan", "the paper's Table 6: each robot blocked / broken down mid-delivery (re-planning)");
  rp->add_option("--at", replan_at, "when the trouble happens, as a fraction of the makespan")
      ->check(CLI::Range(0.0, 1.0));
  rp->add_flag("--json", as_json, "print JSON instead of a table");
  rp->add_option("--repeat", repeat, "runs per measurement (the median is reported)")->check(CLI::Range(1, 1000));
  for (auto* s : {t5, sc}) {
    s->add_flag("--json", as_json, "print JSON instead of a table");
    s->add_option("--repeat", repeat, "runs per measurement (the median is reported)")->check(CLI::Range(1, 1000));
    s->add_option("--threads", threads, "worker threads for the fine plans")->check(CLI::Range(1, 64));
  }
  fleetd::bench::LifelongOptions ll;
  auto* lf = app.add_subcommand(
      "lifelong", "continuous operation on a simulated clock: missions planned into the running plan vs drain");
  lf->add_option("--worlds", ll.worlds, "paper (6x6, 8 robots), grid20 (20x20, 50), grid50 (50x50, 500)");
  lf->add_option("--loads", ll.loads, "loads in % of the capacity bound")->check(CLI::Range(1, 1000));
  lf->add_option("--minutes", ll.minutes, "simulated minutes per run (default: 60, 30, 10 by world)");
  lf->add_option("--noise", ll.noise, "moves take up to this fraction longer")->check(CLI::Range(0.0, 5.0));
  lf->add_option("--horizon-ms", ll.horizon_ms,
                 "incremental: a robot takes new work only when its committed work ends within this (fleetd's "
                 "planning.arrival_horizon_ms); 0: the whole remaining plan is committed")
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{3'600'000}));
  lf->add_option("--seed", ll.seed, "seed of the worlds and the arrivals");
  lf->add_option("--policies", ll.policies, "both | incremental | drain")
      ->check(CLI::IsMember({"both", "incremental", "drain"}));
  lf->add_flag("--json", ll.as_json, "print JSON instead of a table");
  lf->add_flag("--parts", ll.parts, "print where an incremental arrival's planning time goes, under each row");
#ifdef FLEETD_SERVER_BENCH
  auto server_bench = fleetd::bench::add_server_benches(app);
  auto stall_bench = fleetd::bench::add_stall_bench(app);
#endif
  CLI11_PARSE(app, argc, argv);
  try {
#ifdef FLEETD_SERVER_BENCH
    if (auto rc = server_bench()) return *rc;
    if (auto rc = stall_bench()) return *rc;
#endif
    if (t5->parsed()) return table5(cases, repeat, threads, as_json);
    if (rp->parsed()) return fleetd::bench::replan_table6(repeat, replan_at, as_json);
    if (lf->parsed()) return fleetd::bench::lifelong(ll);
    if (qu->parsed()) return quality(q_instances, threads, as_json, q_max_side, q_seed);
    if (sc->parsed())
      return scale(std::max(1, repeat / 5), threads, as_json, max_side, max_robots, min_robots, scale_seed);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fleet-bench: %s\n", e.what());
    return 2;
  }
  return 0;
}
