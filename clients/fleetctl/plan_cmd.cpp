// fleetctl plan / validate / pddl: offline planning through core's planners, validator and PDDL writer.
#include "commands.hpp"

#include <fleetd/core/pddl.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/validator.hpp>
#include <fleetd/json/mission_json.hpp>
#include <fleetd/json/plan_json.hpp>
#include <fleetd/json/world_json.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>

namespace fleetctl {

namespace {

namespace core = fleetd::core;
namespace fj = fleetd::json;

struct Inputs {
  std::string world;
  std::string missions;
  std::string planner = "hierarchical";
  std::uint64_t seed = 1;
  core::Millis deadline_ms = 10'000;
};

void add_input_options(CLI::App* cmd, Inputs& in, bool with_planner, bool required = true) {
  cmd->add_option("--world", in.world, "world JSON file (docs/world-format.md)")->required(required);
  cmd->add_option("--missions", in.missions, "missions JSON file (docs/mission-format.md)")->required(required);
  if (!with_planner) return;
  cmd->add_option("--planner", in.planner, "hierarchical (the paper's method) or flat (the baseline)")
      ->capture_default_str()
      ->check(CLI::IsMember({"hierarchical", "flat"}));
  cmd->add_option("--seed", in.seed, "planner seed (same inputs and seed, same plan)")->capture_default_str();
  cmd->add_option("--deadline-ms", in.deadline_ms, "wall-clock budget for the whole solve")->capture_default_str();
}

core::Plan solve(const core::World& world, const std::vector<core::MissionSpec>& missions, const Inputs& in) {
  core::PlanRequest request;
  request.world = &world;
  request.missions = missions;
  request.options.seed = in.seed;
  request.options.deadline_ms = in.deadline_ms;
  core::InlineExecutor executor;
  auto planner = core::make_planner(in.planner);
  return planner->solve(request, executor);
}

/// Milliseconds as seconds with three decimals, the plan text's form.
std::string seconds(core::Millis ms) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", static_cast<double>(ms) / 1000.0);
  return buf;
}

/// The plan's length beside the bounds (stderr, so that stdout stays the plan): how far it can be from best.
void print_bounds(const core::Plan& plan) {
  const auto& s = plan.stats;
  std::cerr << "makespan " << seconds(s.makespan) << " s; true lower bound " << seconds(s.true_lower_bound) << " s"
            << (s.true_lower_bound_exact ? " (by exhaustive search; robots alone " + seconds(s.fleet_bound) + " s)"
                                         : "");
  if (s.true_lower_bound > 0) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3f", static_cast<double>(s.makespan) / static_cast<double>(s.true_lower_bound));
    std::cerr << ", makespan / bound " << buf;
  }
  std::cerr << "; solo time of the assignment " << seconds(s.assignment_solo) << " s\n";
}

void print_failures(const core::Plan& plan) {
  for (const auto& f : plan.failures) std::cerr << "mission " << f.mission << ": " << f.reason << "\n";
}

int plan(const Inputs& in, bool as_json) {
  try {
    const auto world = fj::load_world_file(in.world);
    const auto missions = fj::load_missions_file(in.missions);
    const auto p = solve(world, missions, in);
    if (as_json)
      std::cout << fj::plan_to_json(world, missions, p);
    else
      std::cout << core::plan_to_text(world, p.actions);
    print_bounds(p);
    print_failures(p);
    if (p.status != core::PlanStatus::complete)
      std::cerr << "plan " << core::to_string(p.status) << ": " << p.failures.size() << " mission(s) not planned\n";
    return p.status == core::PlanStatus::complete ? ok : cannot_plan;
  } catch (const fj::JsonError& e) {
    return report_input_error(e);
  }
}

int validate(const Inputs& in, const std::string& plan_file) {
  try {
    const auto world = fj::load_world_file(in.world);
    const auto missions = fj::load_missions_file(in.missions);
    const auto text = fj::read_text_file(plan_file);
    core::Plan p;
    // JSON (fleetctl plan --json) keeps the failures; plan text has only actions, so every mission must be reached
    const auto first = text.find_first_not_of(" \t\r\n");
    if (first != std::string::npos && text[first] == '{') {
      p = fj::plan_from_json(world, missions, text);
    } else {
      try {
        p.actions = core::plan_from_text(world, missions, text);
      } catch (const core::PlanParseError& e) {
        std::cerr << "error: " << plan_file << ": " << e.what() << "\n  rule:    plan_syntax\n  line:    " << e.line()
                  << "\n";
        return input_error;
      }
    }
    const auto result = core::validate(world, missions, p);
    if (result.ok()) {
      std::cout << "valid\n";
      return ok;
    }
    const auto& v = *result.violation;
    std::cout << "invalid\n"
              << "  rule:    " << v.rule << "\n"
              << "  robot:   " << v.robot << "\n"
              << "  time:    " << seconds(v.time) << " s\n"
              << "  place:   " << v.place << "\n"
              << "  message: " << v.message << "\n";
    return invalid_plan;
  } catch (const fj::JsonError& e) {
    return report_input_error(e);
  }
}

bool write_file(const std::filesystem::path& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << text;
  f.close();
  if (!f) std::cerr << "error: cannot write '" << path.string() << "'\n";
  return static_cast<bool>(f);
}

int pddl(const Inputs& in, const std::string& out_dir) {
  try {
    const auto world = fj::load_world_file(in.world);
    const auto missions = fj::load_missions_file(in.missions);
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    if (ec) {
      std::cerr << "error: cannot create '" << out_dir << "': " << ec.message() << "\n";
      return input_error;
    }
    // the fine problems follow the groups of a solved coarse plan, so solve first
    const auto p = solve(world, missions, in);
    std::vector<core::PddlProblem> problems;
    problems.push_back(core::coarse_pddl(world, missions));
    for (auto& f : core::fine_pddl(world, missions, p)) problems.push_back(std::move(f));
    problems.push_back(core::flat_pddl(world, missions));
    const std::filesystem::path dir(out_dir);
    const auto put = [&](const std::string& file, const std::string& text) {
      if (!write_file(dir / file, text)) return false;
      std::cout << (dir / file).string() << "\n";
      return true;
    };
    // a problem without a goal is not written (POPF cannot parse an empty goal); plan.txt says why
    std::string notes;
    for (const auto& pr : problems) {
      if (pr.problem.empty()) {
        notes += "; " + pr.name + ": no problem written (" + pr.note + ")\n";
        continue;
      }
      if (!put(pr.name + "-domain.pddl", pr.domain) || !put(pr.name + "-problem.pddl", pr.problem)) return input_error;
    }
    // the plans to check each problem with: the coarse plan in the coarse problem's time model, each group's
    // part of fleetd's plan, and the whole plan (for the flat problem)
    if (!put("coarse-plan.txt", core::plan_to_text(world, core::coarse_pddl_plan(world, missions, p))))
      return input_error;
    for (std::size_t g = 0; g < p.groups.size(); ++g) {
      const std::string name = "fine-group-" + std::to_string(g + 1);
      const bool written = std::any_of(problems.begin(), problems.end(), [&](const core::PddlProblem& pr) {
        return pr.name == name && !pr.problem.empty();
      });
      if (!written) continue;
      std::vector<core::Action> mine;
      for (const auto& a : p.actions)
        if (std::find(p.groups[g].begin(), p.groups[g].end(), a.robot) != p.groups[g].end() ||
            (!a.robot.valid() && a.type == core::ActionType::complete))
          mine.push_back(a);
      if (!put(name + "-plan.txt", core::plan_to_text(world, mine))) return input_error;
    }
    if (!put("plan.txt", notes + core::plan_to_text(world, p.actions))) return input_error;
    print_failures(p);
    return p.status == core::PlanStatus::complete ? ok : cannot_plan;
  } catch (const fj::JsonError& e) {
    return report_input_error(e);
  }
}

}  // namespace

void add_plan_commands(CLI::App& app, const std::shared_ptr<Result>& result) {
  {
    auto in = std::make_shared<Inputs>();
    auto as_json = std::make_shared<bool>(false);
    auto* cmd = app.add_subcommand(
        "plan",
        "Plan the missions on the world; print the plan in the paper's text form (or JSON). Failures go to stderr. "
        "Exit 0 complete, 3 partial or failed, 2 bad input");
    // not required: `plan show` (a server command, server_cmd.cpp) is a subcommand of this one
    add_input_options(cmd, *in, true, false);
    cmd->add_flag("--json", *as_json, "print the plan as JSON (actions, coarse, groups, failures, stats)");
    cmd->callback([cmd, in, as_json, result] {
      if (!cmd->get_subcommands().empty()) return;
      if (in->world.empty()) throw CLI::RequiredError("--world");
      if (in->missions.empty()) throw CLI::RequiredError("--missions");
      result->code = plan(*in, *as_json);
    });
  }
  {
    auto in = std::make_shared<Inputs>();
    auto plan_file = std::make_shared<std::string>();
    auto* cmd = app.add_subcommand(
        "validate",
        "Check a plan (text from `fleetctl plan`, or its --json output) against the world and missions. "
        "Prints `valid` (exit 0) or the first violation: rule, robot, time, place (exit 4)");
    add_input_options(cmd, *in, false);
    cmd->add_option("--plan", *plan_file, "plan file: text lines `S.SSS: (action args) [D.DDD]` or plan JSON")
        ->required();
    cmd->callback([in, plan_file, result] { result->code = validate(*in, *plan_file); });
  }
  {
    auto in = std::make_shared<Inputs>();
    auto out = std::make_shared<std::string>();
    auto* cmd = app.add_subcommand(
        "pddl",
        "Write PDDL2.1 domain/problem files: coarse-*, one fine-group-N-* per group of the solved plan, flat-*, "
        "and plans to check them with: coarse-plan.txt (in the coarse problem's times), fine-group-N-plan.txt, and "
        "the whole plan, plan.txt (a problem without a goal is not written; plan.txt says so)");
    add_input_options(cmd, *in, true);
    cmd->add_option("--out", *out, "directory to write into (created if missing)")->required();
    cmd->callback([in, out, result] { result->code = pddl(*in, *out); });
  }
}

}  // namespace fleetctl
