// fleetsim's run settings: from flags, or a scenario file (docs/fleetsim.md) that flags override.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace fleetsim {

/// A failure to inject. The target is a robot (its next move / its action at that point), a connection
/// (any move over it, either way) or a place (any move into it); the point is a percentage of the robot's
/// planned span (robots only) or seconds of sim time.
struct Failure {
  enum class Kind { block, breakdown };
  enum class Target { robot, connection, place };
  Kind kind = Kind::block;
  Target target = Target::robot;
  std::string robot;     // Target::robot
  std::string from, to;  // Target::connection
  std::string place;     // Target::place
  bool percent = false;  // at is a percentage (0..100) of the robot's planned span, else sim seconds
  double at = 0;
  std::string source;  // how it was given ("--block robot1@30%", "scenario failures[2]"), for messages
};

struct Options {
  std::string server;  // http://host:port or https://host:port (wss for the robots)
  std::string token;   // bearer token for the REST reads (world, missions, plans): a viewer's
  std::map<std::string, std::string> robot_tokens;  // robot -> its robot token, sent on /ws/robots/{id}
  std::string cacert;               // https: trust this CA / self-signed certificate (PEM); empty: the system's
  bool tls_insecure = false;        // https: do not check fleetd's certificate
  std::string world_file;           // empty: GET /api/v1/world
  std::vector<std::string> robots;  // empty: every robot of the world
  double speedup = 1.0;
  std::map<std::string, double> delays;  // robot -> sim seconds before its first action starts
  double noise = 0.0;                    // speed noise: a move's speed is scaled by U(1-noise, 1+noise)
  std::uint64_t seed = 1;
  std::vector<Failure> failures;
  bool until_complete = false;
  double timeout_s = 0;       // 0: no bound
  int threads = 1;            // threads running the one io_context
  bool quiet = false;         // no timeline lines (the summary and violations still print)
  std::string timeline_file;  // also write the timeline as JSON lines here
};

/// A bad flag value or scenario file: the message says what and where.
struct OptionError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// "robot1@30%", "corridor1803-corridor1805@12.0", "corridor1803@12"; which names are robots, places or
/// connections is decided later against the world (resolve_failures). Throws OptionError.
Failure parse_failure_flag(Failure::Kind kind, const std::string& text);
/// "robot1=2.5" -> {robot1, 2.5}. Throws OptionError.
std::pair<std::string, double> parse_delay_flag(const std::string& text);

/// Reads a scenario file into `out` (only the keys it has). Throws OptionError naming the JSON path.
void load_scenario(const std::string& path, Options& out);

struct WorldNames {
  std::vector<std::string> robots, places;
  std::vector<std::pair<std::string, std::string>> connections;
};
/// Decides each failure's target kind against the world and checks every name (robots, delays, failures);
/// throws OptionError on an unknown name or a percentage on a place or connection.
void resolve_failures(Options& opt, const WorldNames& world);

}  // namespace fleetsim
