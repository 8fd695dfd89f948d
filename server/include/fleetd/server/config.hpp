// fleetd's configuration: defaults, then the JSON config file, then FLEETD_* environment variables, then
// command-line flags (each later source wins). Documented in docs/configuration.md.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace fleetd::server {

struct Config {
  // network
  std::string listen_address = "127.0.0.1";
  std::uint16_t port = 8080;
  std::size_t io_threads = 1;
  /// Threads that run REST handlers, which wait for the kernel loop: the I/O threads never do (0: they do).
  std::size_t handler_threads = 2;
  std::size_t body_limit = 1 << 20;  // bytes
  std::int64_t read_timeout_ms = 30'000;
  std::size_t ws_message_limit = 64 * 1024;  // bytes per WebSocket message
  std::size_t ws_queue_limit = 4096;         // frames queued per client before it is dropped
  // browsers: the origins whose pages may call the API (CORS) and open WebSockets; empty = none
  std::vector<std::string> allowed_origins;
  // TLS (docs/security.md): with both, the one port speaks HTTPS and WSS only. In a config file, relative
  // paths are taken from the file's folder; from the environment or flags, from the working directory.
  std::string tls_cert_file;  // PEM: the server's certificate, then any intermediates
  std::string tls_key_file;   // PEM: its private key
  // who may do what (docs/security.md)
  bool insecure_no_auth = false;  // serve everyone without tokens (loud in the log)
  std::string tokens_file;        // token hashes + secret; empty: db_path + ".tokens.json"
  std::string auth_secret;        // HMAC secret; empty: the tokens file's (generated once)
  // storage and world
  std::string db_path = "fleetd.db";
  /// "process_crash": a 201 survives kill -9 (WAL, synchronous=NORMAL: no fsync per commit);
  /// "power_loss": it also survives losing power (synchronous=FULL: an fsync per commit).
  std::string durability = "process_crash";
  std::string world_file;  // imported when the database has no world yet
  // planning
  std::size_t worker_threads = 2;
  /// How much nicer than the daemon the planning threads run (0..19; Linux: nice is per thread). They are
  /// SCHED_BATCH whatever this is (they do not delay others' wake-ups); a nice value above 0 also gives them
  /// a smaller share of busy cores: for a machine where fleetd's answers matter more than planning time.
  std::int64_t planner_nice = 0;
  std::string planner = "hierarchical";
  std::int64_t planning_deadline_ms = 10'000;
  std::int64_t batch_window_ms = 50;  // missions arriving within this window share a round
  /// Missions that arrive while a plan executes: "incremental" plans them into it (nothing robots were
  /// given is cancelled); "drain" cancels what has not started and re-plans everything with them.
  std::string arrivals = "incremental";
  /// incremental: a robot takes new work only when its committed work ends within this many ms, the
  /// nearest waiting mission first (core::ArrivalOptions::horizon_ms); 0: the whole remaining plan.
  std::int64_t arrival_horizon_ms = 10'000;
  std::uint64_t seed = 1;
  // robots
  std::int64_t heartbeat_timeout_ms = 5'000;  // a robot silent for this long is marked lost
  // logging
  std::string log_level = "info";   // trace, debug, info, warn, error, critical, off
  std::string log_format = "text";  // text | json
};

class ConfigError : public std::runtime_error {
 public:
  ConfigError(std::string key, const std::string& message)
      : std::runtime_error(key + ": " + message), key_(std::move(key)) {}
  [[nodiscard]] const std::string& key() const { return key_; }

 private:
  std::string key_;
};

/// Applies the fields of a JSON config document (unknown keys are an error: a typo must not pass silently).
void apply_json(Config& config, const std::string& text);
void apply_file(Config& config, const std::string& path);
/// Applies FLEETD_LISTEN_ADDRESS, FLEETD_PORT, FLEETD_DB_PATH, ... read through `getenv`.
void apply_env(Config& config, const std::function<const char*(const char*)>& getenv);
/// Checks ranges and enumerations; throws ConfigError naming the key.
void validate(const Config& config);

/// The result of parsing the command line: a config, or an exit (help printed, or a usage error).
struct CommandLine {
  Config config;
  std::optional<int> exit_code;  // set: exit with it (0 after --help)
};
/// `fleetd --config FILE --port N ...`: defaults < file < environment < flags.
[[nodiscard]] CommandLine parse_command_line(int argc, char** argv,
                                             const std::function<const char*(const char*)>& getenv);

/// The environment variable names and the config keys they set, for the docs and --help.
[[nodiscard]] std::vector<std::pair<std::string, std::string>> env_variables();

}  // namespace fleetd::server
