// fleetsim: simulated robot agents for fleetd (docs/fleetsim.md).
#include "options.hpp"
#include "sim.hpp"

#include <common/server_url.hpp>
#include <fleetd/json/limits.hpp>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <fstream>
#include <iostream>
#include <iterator>

namespace {

constexpr const char* kDescription =
    "fleetsim: simulated robots for fleetd. Each robot connects to fleetd's robot WebSocket\n"
    "(/ws/robots/{id}, protocol 1: hello, heartbeat with its place, action_started / action_completed /\n"
    "action_failed), runs every released action in scaled time, and reports it. The executed timeline is\n"
    "printed one line per action start/end (wall and sim seconds) and checked on its own: a robot occupies the\n"
    "target of a move from the moment it starts and releases the source when the move ends; two robots in\n"
    "one place prints SAFETY VIOLATION and makes the exit code 4.";

constexpr const char* kFooter =
    "Times: sim seconds are plan seconds; sim time 0 is when the first action reaches any robot. With\n"
    "--speedup 20 an action of 3.34 s takes 167 ms of wall time.\n"
    "Failures (--block/--break, repeatable):\n"
    "  --block robot1@30%                the move robot1 makes at 30% of its planned span fails: blocked, with\n"
    "                                    that move's connection\n"
    "  --block robot1@12.0               robot1's first move at sim time >= 12.0 s fails: blocked\n"
    "  --block corridor1803-corridor1805@12.0   from sim 12.0 s on, every move over that connection (either way)\n"
    "                                    fails: blocked, with the connection\n"
    "  --block corridor1803@12.0         from sim 12.0 s on, every move into that place fails: blocked, with it\n"
    "  --break robot2@40%                robot2 breaks down at 40% of its planned span (mid-action), reports\n"
    "                                    action_failed{reason: breakdown} and does nothing more\n"
    "  --break robot2@20.5               robot2 breaks down at sim 20.5 s (during the action it is running then)\n"
    "  Percentages are of the robot's planned span in the plan it is executing (GET /api/v1/plans/{id}); if\n"
    "  that plan is replaced first, the point is taken in the new plan.\n"
    "Scenario file (--scenario, JSON; flags given as well win):\n"
    "  {\"speedup\": 20, \"noise\": 0.1, \"seed\": 7, \"robots\": [\"robot1\", \"robot2\"], \"delays\": {\"robot1\": "
    "2.5},\n"
    "   \"timeout_s\": 60, \"until_complete\": true,\n"
    "   \"failures\": [{\"kind\": \"block\", \"robot\": \"robot1\", \"at_percent\": 30},\n"
    "                {\"kind\": \"block\", \"connection\": [\"corridor1803\", \"corridor1805\"], \"at_s\": 12.0},\n"
    "                {\"kind\": \"block\", \"place\": \"corridor1803\", \"at_s\": 12.0},\n"
    "                {\"kind\": \"break\", \"robot\": \"robot2\", \"at_percent\": 40}]}\n"
    "Exit codes: 0 ok (every mission completed with --until-complete; else stopped by --timeout or a signal),\n"
    "1 internal error, 2 bad flags/scenario/world or a robot fleetd does not know, 3 every mission ended but\n"
    "not all completed, 4 SAFETY VIOLATION, 5 cannot reach fleetd, 6 --timeout (or a signal) before every\n"
    "mission ended with --until-complete. Full description: docs/fleetsim.md.";

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{kDescription, "fleetsim"};
  app.footer(kFooter);
  fleetsim::Options opt;
  std::string server, scenario, robots_csv;
  std::vector<std::string> delays, blocks, breaks, robot_tokens;
  std::string token, robot_tokens_file, cacert;
  std::optional<double> speedup, noise, timeout;
  std::optional<std::uint64_t> seed;
  bool until_complete = false;
  app.add_option("--server", server, "fleetd's address (default $FLEETD_URL, else http://127.0.0.1:8080)");
  app.add_option("--token", token,
                 "bearer token for fleetd's REST reads, a viewer's is enough (default $FLEETD_TOKEN)");
  app.add_option("--robot-token", robot_tokens, "ROBOT=TOKEN: the robot token robot ROBOT connects with (repeatable)");
  app.add_option("--robot-tokens", robot_tokens_file,
                 "JSON file {\"robot1\": \"TOKEN\", ...}: each robot's token (--robot-token wins)");
  app.add_option("--cacert", cacert, "https: trust this CA or self-signed certificate (PEM; default $FLEETD_CACERT)");
  app.add_flag("--tls-insecure", opt.tls_insecure, "https: do not check fleetd's certificate (experiments only)");
  app.add_option("--world", opt.world_file, "world file to simulate (default: GET /api/v1/world from fleetd)");
  app.add_option("--robots", robots_csv, "comma-separated robots to simulate (default: every robot of the world)");
  app.add_option("--speedup", speedup, "sim seconds per wall second (default 1)")->check(CLI::PositiveNumber);
  app.add_option("--delay", delays, "ROBOT=SECONDS: hold the robot's first action this many sim seconds (repeatable)");
  app.add_option("--noise", noise, "speed noise: each move's speed is scaled by U(1-n, 1+n), n in [0, 0.9]")
      ->check(CLI::Range(0.0, 0.9));
  app.add_option("--seed", seed, "seed of the speed noise (default 1)");
  app.add_option("--block", blocks, "inject a blocked path: ROBOT@P%, ROBOT@S, FROM-TO@S or PLACE@S (repeatable)");
  app.add_option("--break", breaks, "inject a breakdown: ROBOT@P% or ROBOT@S (repeatable)");
  app.add_option("--scenario", scenario, "JSON scenario file (see below and docs/fleetsim.md)");
  app.add_flag("--until-complete", until_complete,
               "exit 0 once every mission fleetd has is completed (polls GET /api/v1/missions)");
  app.add_option("--timeout", timeout, "bound the run to this many wall seconds (0: none)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--threads", opt.threads, "threads running the one io_context (default 1)")->check(CLI::Range(1, 64));
  app.add_option("--timeline", opt.timeline_file, "also write the timeline as JSON lines to this file");
  app.add_flag("-q,--quiet", opt.quiet, "do not print the timeline (summary, progress and violations still print)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return fleetsim::input_error;
  }
  try {
    if (!scenario.empty()) fleetsim::load_scenario(scenario, opt);
    opt.server = fleetd::clients::server_from_env(server);
    if (fleetd::clients::parse_server_url(opt.server).tls && opt.tls_insecure)
      std::cerr << "fleetsim: --tls-insecure: fleetd's certificate is not checked\n";
    opt.token = fleetd::clients::from_env(token, "FLEETD_TOKEN");
    opt.cacert = fleetd::clients::from_env(cacert, "FLEETD_CACERT");
    if (!robot_tokens_file.empty()) {
      std::ifstream in(robot_tokens_file);
      if (!in) throw std::runtime_error("--robot-tokens: cannot read '" + robot_tokens_file + "'");
      std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      auto j = fleetd::json::parse_document(text);  // depth-limited, no duplicate keys; throws with the place
      if (!j.is_object())
        throw std::runtime_error("--robot-tokens: '" + robot_tokens_file + "' is not a JSON object of robot: token");
      for (const auto& [robot, t] : j.items()) {
        if (!t.is_string()) throw std::runtime_error("--robot-tokens: the token of '" + robot + "' is not a string");
        opt.robot_tokens[robot] = t.get<std::string>();
      }
    }
    for (const auto& rt : robot_tokens) {
      const auto eq = rt.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == rt.size())
        throw std::runtime_error("--robot-token: expected ROBOT=TOKEN, got '" + rt.substr(0, rt.find('=')) + "=...'");
      opt.robot_tokens[rt.substr(0, eq)] = rt.substr(eq + 1);
    }
    if (speedup) opt.speedup = *speedup;
    if (noise) opt.noise = *noise;
    if (seed) opt.seed = *seed;
    if (timeout) opt.timeout_s = *timeout;
    if (until_complete) opt.until_complete = true;
    if (!robots_csv.empty()) {
      opt.robots.clear();
      std::size_t i = 0;
      while (i <= robots_csv.size()) {
        auto j = robots_csv.find(',', i);
        if (j == std::string::npos) j = robots_csv.size();
        if (j > i) opt.robots.push_back(robots_csv.substr(i, j - i));
        i = j + 1;
      }
    }
    for (const auto& d : delays) {
      auto [robot, s] = fleetsim::parse_delay_flag(d);
      opt.delays[robot] = s;
    }
    for (const auto& b : blocks)
      opt.failures.push_back(fleetsim::parse_failure_flag(fleetsim::Failure::Kind::block, b));
    for (const auto& b : breaks)
      opt.failures.push_back(fleetsim::parse_failure_flag(fleetsim::Failure::Kind::breakdown, b));
  } catch (const std::exception& e) {
    std::cerr << "fleetsim: " << e.what() << "\n";
    return fleetsim::input_error;
  }
  try {
    return fleetsim::run(std::move(opt));
  } catch (const std::exception& e) {
    std::cerr << "fleetsim: internal error: " << e.what() << "\n";
    return fleetsim::internal_error;
  }
}
