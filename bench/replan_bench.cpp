// fleet-bench replan: the seed paper's Table 6. During the three-robot delivery (Case 2 instance 1, the one
// drawn in Figures 17-18), each robot in turn has its next connection blocked, or breaks down, at the same
// point of the mission. fleetd's policy (group re-plan for a blocked path, fleet re-plan for a breakdown,
// hierarchical planner) is timed beside re-planning everything with the flat baseline (the paper's
// "previous method"), and both beside the paper's figures (POPF on an i9-9900KF, seconds).
#include "replan_bench.hpp"

#include <fleetd/core/paper_cases.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/core/validator.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

namespace fleetd::bench {

using namespace fleetd::core;
using nlohmann::json;

namespace {

/// One row of the paper's Table 6 (seconds). Its "Case 1" is this instance (groups {1} and {2, 3}); its
/// "Case 2" a case where the three robots form one group.
struct PaperRow {
  const char* replanned;
  double coarse_s;  // < 0: not reported ("-")
  double fine_s, total_s, previous_s;
};
// [case][trouble: 0 blocked, 1 breakdown][robot]
constexpr PaperRow kTable6[2][2][3] = {
    {{{"1", -1, 0.31, 0.31, 38.93}, {"2,3", -1, 0.46, 0.46, 32.21}, {"2,3", -1, 0.54, 0.54, 31.32}},
     {{"2,3", 0.35, 1.84, 2.19, 16.24}, {"1,3", 0.18, 2.20, 2.38, 25.71}, {"1,2", 0.16, 1.45, 1.61, 18.95}}},
    {{{"1,2,3", 0.65, 0.62, 1.27, 8.65}, {"1,2,3", 0.57, 0.65, 1.22, 9.48}, {"1,2,3", 0.61, 0.48, 1.09, 8.41}},
     {{"2,3", 0.34, 0.22, 0.56, 3.71}, {"1,3", 0.25, 0.37, 0.62, 2.80}, {"1,2", 0.47, 0.30, 0.77, 5.12}}},
};

json paper_json(const PaperRow& p) {
  return {{"replanned_robots", p.replanned},
          {"coarse_s", p.coarse_s < 0 ? json(nullptr) : json(p.coarse_s)},
          {"fine_s", p.fine_s},
          {"total_s", p.total_s},
          {"previous_total_s", p.previous_s}};
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

struct Measured {
  ReplanOutcome first;  // the outcome of the first run (they are all the same: the policy is deterministic)
  double coarse_ms = 0, fine_ms = 0, planner_ms = 0, total_ms = 0;
  bool valid = false;
};

Measured measure(const ReplanInput& in, bool flat, int repeat) {
  ReplanOptions opt;
  opt.always_fleet = flat;
  ReplanPolicy policy(flat ? make_flat_planner() : make_hierarchical_planner(), opt);
  InlineExecutor ex;
  std::vector<double> coarse, fine, planner, total;
  Measured m;
  for (int i = 0; i < repeat; ++i) {
    auto out = policy.replan(in, ex);
    coarse.push_back(out.times.coarse_ms);
    fine.push_back(out.times.fine_ms);
    planner.push_back(out.times.planner_ms);
    total.push_back(out.times.total_ms);
    if (i == 0) m.first = std::move(out);
  }
  m.coarse_ms = median(coarse);
  m.fine_ms = median(fine);
  m.planner_ms = median(planner);
  m.total_ms = median(total);
  // the merged plan passes the validator on the policy's own world and on the running actions
  const auto& o = m.first;
  m.valid = o.status == ReplanStatus::replanned && o.check.ok() && validate(World(o.world), o.missions, o.plan).ok();
  return m;
}

std::string joined(const std::vector<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ",") + n.substr(n.find_first_of("0123456789"));
  return s;
}

}  // namespace

int replan_table6(int repeat, double at, bool as_json) {
  const PaperCase c{2, 1, {3003, 203, 802}, {2001, 3302, 604}, {2101, 2403, 1202}};
  const World world(paper_case_world(c));
  const auto missions = paper_case_missions(c);
  InlineExecutor ex;
  PlanRequest req;
  req.world = &world;
  req.missions = missions;
  const Plan plan = make_hierarchical_planner()->solve(req, ex);
  if (plan.status != PlanStatus::complete) {
    std::fprintf(stderr, "fleet-bench replan: the delivery could not be planned\n");
    return 1;
  }
  const Millis now = static_cast<Millis>(static_cast<double>(plan.stats.makespan) * at);
  std::string groups;
  for (const auto& g : plan.groups) {
    std::vector<std::string> n;
    for (auto r : g) n.push_back(world.robot(r).name);
    groups += "{" + joined(n) + "}";
  }

  json rows = json::array();
  if (!as_json) {
    std::printf(
        "Case 2 instance 1, groups %s, trouble at %.0f %% of the %.3f s makespan (t = %.3f s); "
        "medians of %d runs\n",
        groups.c_str(), at * 100, static_cast<double>(plan.stats.makespan) / 1000.0, static_cast<double>(now) / 1000.0,
        repeat);
    std::printf("%-5s %-9s | %-5s %-8s %8s %8s %8s %5s | %-8s %8s %5s | %-6s %6s %6s %6s %7s\n", "robot", "trouble",
                "scope", "replan", "coarse", "fine", "total", "valid", "flat", "f_total", "valid", "paper", "coarse",
                "fine", "total", "previous");
    std::printf("%-5s %-9s | %-5s %-8s %8s %8s %8s %5s | %-8s %8s %5s | %-6s %6s %6s %6s %7s\n", "", "", "", "robots",
                "ms", "ms", "ms", "", "robots", "ms", "", "robots", "s", "s", "s", "s");
  }
  double worst_group = 0, worst_fleet = 0;
  bool all_valid = true;
  for (int trouble = 0; trouble < 2; ++trouble) {
    for (std::uint32_t r = 0; r < world.robot_count(); ++r) {
      ReplanInput in;
      in.world = &world;
      in.plan = &plan;
      in.missions = &missions;
      in.state = nominal_state(world, plan, now);
      FailureReport rep;
      rep.robot = world.robot(RobotId{r}).name;
      if (trouble == 0) {
        // its next connection: the first move that has not started
        std::optional<Action> next;
        for (const auto& a : plan.actions)
          if (a.robot.v == r && a.type == ActionType::goto_place && a.start >= now) {
            next = a;
            break;
          }
        if (!next) continue;
        rep.kind = ReportKind::blocked_connection;
        rep.from = world.place(next->from).name;
        rep.to = world.place(next->place).name;
      } else {
        rep.kind = ReportKind::breakdown;
      }
      in.reports = {rep};
      auto ours = measure(in, false, repeat);
      auto flat = measure(in, true, repeat);
      const auto& o = ours.first;
      const bool group = o.scope == ReplanScope::group;
      (group ? worst_group : worst_fleet) = std::max(group ? worst_group : worst_fleet, ours.total_ms);
      all_valid = all_valid && ours.valid && flat.valid;
      const auto& paper = kTable6[0][trouble][r];
      json row = {{"robot", rep.robot},
                  {"trouble", trouble == 0 ? "blocked" : "breakdown"},
                  {"blocked", trouble == 0 ? rep.from + "-" + rep.to : std::string()},
                  {"scope", std::string(to_string(o.scope))},
                  {"escalated", o.escalated},
                  {"replanned_robots", o.replanned_robots},
                  {"coarse_ms", ours.coarse_ms},
                  {"fine_ms", ours.fine_ms},
                  {"planner_ms", ours.planner_ms},
                  {"total_ms", ours.total_ms},
                  {"valid", ours.valid},
                  {"failed_missions", o.plan.failures.size()},
                  {"makespan_s", static_cast<double>(o.plan.stats.makespan) / 1000.0},
                  {"flat_replanned_robots", flat.first.replanned_robots},
                  {"flat_total_ms", flat.total_ms},
                  {"flat_valid", flat.valid},
                  {"flat_makespan_s", static_cast<double>(flat.first.plan.stats.makespan) / 1000.0},
                  {"paper", paper_json(paper)},
                  {"paper_case2", paper_json(kTable6[1][trouble][r])}};
      rows.push_back(row);
      if (!as_json) {
        char pc[16];
        if (paper.coarse_s < 0)
          std::snprintf(pc, sizeof pc, "-");
        else
          std::snprintf(pc, sizeof pc, "%.2f", paper.coarse_s);
        std::printf("%-5s %-9s | %-5s %-8s %8.3f %8.3f %8.3f %5s | %-8s %8.3f %5s | %-6s %6s %6.2f %6.2f %7.2f\n",
                    rep.robot.substr(5).c_str(), trouble == 0 ? "blocked" : "breakdown",
                    std::string(to_string(o.scope)).c_str(), joined(o.replanned_robots).c_str(), ours.coarse_ms,
                    ours.fine_ms, ours.total_ms, ours.valid ? "yes" : "NO", joined(flat.first.replanned_robots).c_str(),
                    flat.total_ms, flat.valid ? "yes" : "NO", paper.replanned, pc, paper.fine_s, paper.total_s,
                    paper.previous_s);
      }
    }
  }
  if (as_json) {
    std::cout << rows.dump(1) << "\n";
  } else {
    std::printf(
        "\ntotal = the whole policy call (state, planner, merge, validation); coarse/fine = the planner's "
        "stages.\npaper: Table 6 \"Case 1\" (this instance, groups {1}{2,3}); previous = the paper's flat "
        "method. The JSON also has Table 6 \"Case 2\".\n");
    std::printf("targets: group re-plan <= 1 ms: worst %.3f ms (%s); fleet re-plan <= 5 ms: worst %.3f ms (%s)\n",
                worst_group, worst_group <= 1.0 ? "met" : "MISSED", worst_fleet, worst_fleet <= 5.0 ? "met" : "MISSED");
  }
  return all_valid ? 0 : 1;
}

}  // namespace fleetd::bench
