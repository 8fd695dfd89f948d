// fleetctl world generate / world check.
#include "commands.hpp"

#include <fleetd/core/generators.hpp>
#include <fleetd/json/world_json.hpp>

#include <fstream>
#include <iostream>

namespace fleetctl {

namespace {

struct GenerateOptions {
  std::string kind;
  std::string out;
  fleetd::core::GridParams grid;
};

int write_output(const std::string& text, const std::string& out) {
  if (out.empty()) {
    std::cout << text;
    return ok;
  }
  std::ofstream f(out, std::ios::binary | std::ios::trunc);
  f << text;
  f.close();
  if (!f) {
    std::cerr << "error: cannot write '" << out << "'\n";
    return input_error;
  }
  return ok;
}

int generate(const GenerateOptions& o) {
  using namespace fleetd::core;
  WorldSpec spec;
  if (o.kind == "paper") {
    spec = paper_world();
  } else if (o.kind == "intersection") {
    spec = intersection_world();
  } else if (o.kind == "charging") {
    spec = charging_world();
  } else {
    try {
      spec = grid_world(o.grid);
    } catch (const std::invalid_argument& e) {
      std::cerr << "error: " << e.what() << "\n";
      return input_error;
    }
  }
  (void)fleetd::json::checked_world(spec);  // a generator bug must not leave a file that does not load
  return write_output(fleetd::json::world_to_json(spec), o.out);
}

int check(const std::string& file) {
  try {
    const auto world = fleetd::json::load_world_file(file);
    const auto c = fleetd::core::counts(world);
    std::cout << "world " << world.name() << ": valid\n"
              << "places      " << c.places << "\n"
              << "stems       " << c.stems << "\n"
              << "leaves      " << c.leaves << "\n"
              << "connections " << c.connections << "\n"
              << "robots      " << c.robots << "\n"
              << "objects     " << c.objects << "\n";
    return ok;
  } catch (const fleetd::json::JsonError& e) {
    return report_input_error(e);
  }
}

}  // namespace

void add_world_commands(CLI::App& app, const std::shared_ptr<Result>& result) {
  auto* world = app.add_subcommand("world", "Generate or check world files (docs/world-format.md)");
  world->require_subcommand(1);

  auto opts = std::make_shared<GenerateOptions>();
  auto* gen = world->add_subcommand(
      "generate",
      "Write a world as JSON: the paper's 6x6 world with Case 2 instance 1 (paper), its intersection or charging "
      "scenario, or a seeded grid (grid)");
  gen->add_option("kind", opts->kind, "paper | intersection | charging | grid")
      ->required()
      ->check(CLI::IsMember({"paper", "intersection", "charging", "grid"}));
  auto& g = opts->grid;
  gen->add_option("--stems-x", g.stems_x, "grid: stems per row")->capture_default_str()->check(CLI::Range(1, 1000));
  gen->add_option("--stems-y", g.stems_y, "grid: rows of stems")->capture_default_str()->check(CLI::Range(1, 1000));
  gen->add_option("--leaves", g.leaves_per_stem, "grid: leaves per stem (hub, arms E S W N, extra dead ends)")
      ->capture_default_str()
      ->check(CLI::Range(1, 99));
  gen->add_option("--robots", g.robots, "grid: robots, on distinct random leaves")->capture_default_str();
  gen->add_option("--objects", g.objects, "grid: boxes, on distinct random leaves")->capture_default_str();
  gen->add_option("--chargers", g.chargers, "grid: chargers, each used from one leaf")->capture_default_str();
  gen->add_option("--seed", g.seed, "grid: random seed (same seed, same world)")->capture_default_str();
  gen->add_option("--dead-end-ratio", g.dead_end_ratio, "grid: share of optional stem links left out (0..1)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  gen->add_option("--narrow-ratio", g.narrow_ratio, "grid: share of stems that are single-line corridors (0..1)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  gen->add_option("--speed-min", g.speed_min, "grid: slowest robot speed, m/s")->capture_default_str();
  gen->add_option("--speed-max", g.speed_max, "grid: fastest robot speed, m/s")->capture_default_str();
  gen->add_option("--restricted", g.restricted_robots, "grid: robots that may not enter narrow corridors")
      ->capture_default_str();
  gen->add_option("--name", g.name, "grid: world name (default grid-<x>x<y>-l<leaves>-s<seed>)");
  gen->add_option("--out", opts->out, "write to FILE instead of stdout");
  gen->callback([opts, result] { result->code = generate(*opts); });

  auto file = std::make_shared<std::string>();
  auto* chk = world->add_subcommand(
      "check", "Load and validate a world file; print its counts (exit 0) or the error's path and rule (exit 2)");
  chk->add_option("file", *file, "world JSON file")->required();
  chk->callback([file, result] { result->code = check(*file); });
}

}  // namespace fleetctl
