#include <fleetd/server/config.hpp>

#include <fleetd/json/error.hpp>
#include <fleetd/json/limits.hpp>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace fleetd::server {

namespace {

using nlohmann::json;

/// One table drives the JSON keys, the environment variables and the flags, so they cannot disagree.
struct Field {
  const char* key;
  const char* env;
  const char* flag;
  const char* help;
  std::function<void(Config&, const std::string&)> set;  // from text (env, flags)
  std::function<void(Config&, const json&)> set_json;
  bool is_flag = false;  // a command-line flag without a value (sets "true")
};

template <class T>
T parse_int(const std::string& key, const std::string& text) {
  T v{};
  auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc{} || p != text.data() + text.size())
    throw ConfigError(key, "expected an integer, got '" + text + "'");
  return v;
}

template <class T>
Field int_field(const char* key, const char* env, const char* flag, const char* help, T Config::*member) {
  return {key,
          env,
          flag,
          help,
          [=](Config& c, const std::string& t) { c.*member = parse_int<T>(key, t); },
          [=](Config& c, const json& j) {
            if (!j.is_number_integer()) throw ConfigError(key, "expected an integer");
            if constexpr (std::is_unsigned_v<T>) {
              if (j.get<std::int64_t>() < 0) throw ConfigError(key, "must not be negative");
            }
            auto v = j.get<std::int64_t>();
            if (static_cast<std::int64_t>(static_cast<T>(v)) != v) throw ConfigError(key, "out of range");
            c.*member = static_cast<T>(v);
          }};
}

Field bool_flag(const char* key, const char* env, const char* flag, const char* help, bool Config::*member) {
  return {key,
          env,
          flag,
          help,
          [=](Config& c, const std::string& t) {
            if (t == "1" || t == "true") {
              c.*member = true;
            } else if (t == "0" || t == "false" || t.empty()) {
              c.*member = false;
            } else {
              throw ConfigError(key, "expected true or false, got '" + t + "'");
            }
          },
          [=](Config& c, const json& j) {
            if (!j.is_boolean()) throw ConfigError(key, "expected true or false");
            c.*member = j.get<bool>();
          },
          true};
}

Field string_field(const char* key, const char* env, const char* flag, const char* help, std::string Config::*member) {
  return {key,
          env,
          flag,
          help,
          [=](Config& c, const std::string& t) { c.*member = t; },
          [=](Config& c, const json& j) {
            if (!j.is_string()) throw ConfigError(key, "expected a string");
            c.*member = j.get<std::string>();
          }};
}

/// "ADDR", "ADDR:PORT" or "[V6]:PORT": a port given with the address sets `port` too (a later --port wins).
void set_listen(Config& c, const std::string& text) {
  std::string host = text;
  std::optional<std::string> port;
  if (!text.empty() && text.front() == '[') {
    const auto close = text.find(']');
    if (close == std::string::npos) throw ConfigError("listen_address", "'" + text + "' has '[' without ']'");
    host = text.substr(1, close - 1);
    const auto rest = text.substr(close + 1);
    if (!rest.empty()) {
      if (rest.front() != ':') throw ConfigError("listen_address", "expected [ADDRESS]:PORT, got '" + text + "'");
      port = rest.substr(1);
    }
  } else if (std::count(text.begin(), text.end(), ':') == 1) {  // IPv4 with a port (IPv6 has two or more)
    host = text.substr(0, text.find(':'));
    port = text.substr(text.find(':') + 1);
  }
  if (port) c.port = parse_int<std::uint16_t>("listen_address", *port);
  c.listen_address = host;
}

/// "https://a.example, http://localhost:3000": origins as browsers send them (scheme://host[:port], no path).
std::vector<std::string> split_origins(const std::string& key, const std::string& text) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i <= text.size()) {
    auto j = text.find(',', i);
    if (j == std::string::npos) j = text.size();
    auto o = text.substr(i, j - i);
    while (!o.empty() && o.front() == ' ') o.erase(0, 1);
    while (!o.empty() && o.back() == ' ') o.pop_back();
    if (!o.empty()) out.push_back(o);
    i = j + 1;
  }
  for (const auto& o : out) {
    const auto scheme = o.find("://");
    if ((o.rfind("http://", 0) != 0 && o.rfind("https://", 0) != 0) || o.find('/', scheme + 3) != std::string::npos ||
        o.size() == scheme + 3)
      throw ConfigError(key, "'" + o + "' is not an origin (scheme://host[:port], e.g. https://ops.example:8443)");
  }
  return out;
}

const std::vector<Field>& fields() {
  static const std::vector<Field> f = {
      {"listen_address", "FLEETD_LISTEN_ADDRESS", "--listen", "address to listen on (ADDR, ADDR:PORT or [V6]:PORT)",
       set_listen,
       [](Config& c, const json& j) {
         if (!j.is_string()) throw ConfigError("listen_address", "expected a string");
         set_listen(c, j.get<std::string>());
       }},
      int_field("port", "FLEETD_PORT", "--port", "TCP port (0: ephemeral)", &Config::port),
      int_field("io_threads", "FLEETD_IO_THREADS", "--io-threads", "network I/O threads", &Config::io_threads),
      int_field(
          "handler_threads", "FLEETD_HANDLER_THREADS", "--handler-threads",
          "threads that run REST handlers, so the I/O threads never wait for the kernel (0: the I/O threads run them)",
          &Config::handler_threads),
      int_field("body_limit", "FLEETD_BODY_LIMIT", "--body-limit", "largest request body in bytes (413 above)",
                &Config::body_limit),
      int_field("read_timeout_ms", "FLEETD_READ_TIMEOUT_MS", "--read-timeout-ms", "time for a request to arrive",
                &Config::read_timeout_ms),
      int_field("ws_message_limit", "FLEETD_WS_MESSAGE_LIMIT", "--ws-message-limit",
                "largest WebSocket message in bytes", &Config::ws_message_limit),
      int_field("ws_queue_limit", "FLEETD_WS_QUEUE_LIMIT", "--ws-queue-limit", "frames queued per WebSocket client",
                &Config::ws_queue_limit),
      {"allowed_origins", "FLEETD_ALLOWED_ORIGINS", "--allowed-origins",
       "browser origins allowed to use the API, comma-separated (CORS, WebSocket Origin)",
       [](Config& c, const std::string& t) { c.allowed_origins = split_origins("allowed_origins", t); },
       [](Config& c, const json& j) {
         if (j.is_string()) {
           c.allowed_origins = split_origins("allowed_origins", j.get<std::string>());
           return;
         }
         if (!j.is_array()) throw ConfigError("allowed_origins", "expected an array of origins");
         std::string all;
         for (const auto& o : j) {
           if (!o.is_string()) throw ConfigError("allowed_origins", "expected an array of strings");
           all += o.get<std::string>() + ",";
         }
         c.allowed_origins = split_origins("allowed_origins", all);
       }},
      string_field("tokens_file", "FLEETD_TOKENS_FILE", "--tokens-file",
                   "token hashes and the HMAC secret (default: the database path + .tokens.json)",
                   &Config::tokens_file),
      string_field("auth_secret", "FLEETD_AUTH_SECRET", "--auth-secret",
                   "HMAC secret for token hashes (default: generated into the tokens file)", &Config::auth_secret),
      string_field("tls_cert_file", "FLEETD_TLS_CERT_FILE", "--tls-cert",
                   "TLS certificate chain (PEM): the port speaks HTTPS and WSS only (with tls_key_file)",
                   &Config::tls_cert_file),
      string_field("tls_key_file", "FLEETD_TLS_KEY_FILE", "--tls-key", "the TLS certificate's private key (PEM)",
                   &Config::tls_key_file),
      bool_flag("insecure_no_auth", "FLEETD_INSECURE_NO_AUTH", "--insecure-no-auth",
                "serve everyone without tokens (local experiments only)", &Config::insecure_no_auth),
      string_field("db_path", "FLEETD_DB_PATH", "--db", "SQLite database file", &Config::db_path),
      string_field("durability", "FLEETD_DURABILITY", "--durability",
                   "process_crash | power_loss (what a committed 201 survives)", &Config::durability),
      string_field("world_file", "FLEETD_WORLD_FILE", "--world", "world file imported when the database has none",
                   &Config::world_file),
      int_field("worker_threads", "FLEETD_WORKER_THREADS", "--workers", "planning worker threads",
                &Config::worker_threads),
      int_field(
          "planner_nice", "FLEETD_PLANNER_NICE", "--planner-nice",
          "how much nicer than the rest the planning threads (SCHED_BATCH) run, 0..19: a smaller share of busy cores",
          &Config::planner_nice),
      string_field("planner", "FLEETD_PLANNER", "--planner", "hierarchical | flat", &Config::planner),
      int_field("planning_deadline_ms", "FLEETD_PLANNING_DEADLINE_MS", "--planning-deadline-ms",
                "wall-clock budget of one planning round", &Config::planning_deadline_ms),
      int_field("batch_window_ms", "FLEETD_BATCH_WINDOW_MS", "--batch-window-ms",
                "missions arriving within this window are planned together", &Config::batch_window_ms),
      string_field("arrivals", "FLEETD_ARRIVALS", "--arrivals",
                   "incremental | drain: missions arriving during execution are planned into the running plan, or the "
                   "fleet is drained",
                   &Config::arrivals),
      int_field("arrival_horizon_ms", "FLEETD_ARRIVAL_HORIZON_MS", "--arrival-horizon-ms",
                "arrivals: incremental: a robot takes new work only when its committed work ends within this (0: "
                "the whole remaining plan is committed)",
                &Config::arrival_horizon_ms),
      int_field("seed", "FLEETD_SEED", "--seed", "planner seed", &Config::seed),
      int_field("heartbeat_timeout_ms", "FLEETD_HEARTBEAT_TIMEOUT_MS", "--heartbeat-timeout-ms",
                "a silent robot is lost after this", &Config::heartbeat_timeout_ms),
      string_field("log_level", "FLEETD_LOG_LEVEL", "--log-level", "trace|debug|info|warn|error|critical|off",
                   &Config::log_level),
      string_field("log_format", "FLEETD_LOG_FORMAT", "--log-format", "text | json", &Config::log_format),
  };
  return f;
}

}  // namespace

namespace {
/// The file's keys, applied; returns the document.
json apply_document(Config& config, const std::string& text) {
  json j;
  try {
    j = fleetd::json::parse_document(text);
  } catch (const fleetd::json::JsonError& e) {
    throw ConfigError(e.field.empty() ? "(file)" : e.field, std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw ConfigError("(file)", "the configuration is a JSON object");
  for (const auto& [k, v] : j.items()) {
    if (!k.empty() && k[0] == '$') continue;  // "$comment", "$schema"
    const std::string& key = k;               // clang 14 (the fuzz build) cannot capture a structured binding
    auto it = std::find_if(fields().begin(), fields().end(), [&](const Field& f) { return key == f.key; });
    if (it == fields().end()) throw ConfigError(k, "unknown configuration key");
    it->set_json(config, v);
  }
  return j;
}
}  // namespace

void apply_json(Config& config, const std::string& text) { (void)apply_document(config, text); }

void apply_file(Config& config, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError("config", "cannot read '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  const auto j = apply_document(config, ss.str());
  // the file's own paths are relative to the file's folder (fleetd --config finds the world, the database and
  // the TLS material beside its configuration from any working directory); from the environment or flags, to
  // the cwd
  const auto base = std::filesystem::path(path).parent_path();
  for (auto [key, member] : {std::pair{"world_file", &Config::world_file},
                             {"db_path", &Config::db_path},
                             {"tokens_file", &Config::tokens_file},
                             {"tls_cert_file", &Config::tls_cert_file},
                             {"tls_key_file", &Config::tls_key_file}}) {
    auto& value = config.*member;
    if (j.contains(key) && !value.empty() && value != ":memory:" && std::filesystem::path(value).is_relative())
      value = (base / value).lexically_normal().string();
  }
}

void apply_env(Config& config, const std::function<const char*(const char*)>& getenv) {
  for (const auto& f : fields())
    if (const char* v = getenv(f.env)) {
      try {
        f.set(config, v);
      } catch (const ConfigError& e) {
        throw ConfigError(f.env, e.what());
      }
    }
}

void validate(const Config& c) {
  if (c.listen_address.empty()) throw ConfigError("listen_address", "must not be empty");
  {
    unsigned char buf[sizeof(in6_addr)];
    if (inet_pton(AF_INET, c.listen_address.c_str(), buf) != 1 &&
        inet_pton(AF_INET6, c.listen_address.c_str(), buf) != 1)
      throw ConfigError(
          "listen_address",
          "'" + c.listen_address + "' is not an IPv4 or IPv6 address (a port goes after a colon: 127.0.0.1:8080)");
  }
  if (c.io_threads < 1 || c.io_threads > 256) throw ConfigError("io_threads", "must be 1..256");
  if (c.handler_threads > 256) throw ConfigError("handler_threads", "must be 0..256");
  if (c.worker_threads < 1 || c.worker_threads > 256) throw ConfigError("worker_threads", "must be 1..256");
  if (c.planner_nice < 0 || c.planner_nice > 19) throw ConfigError("planner_nice", "must be 0..19");
  if (c.body_limit < 1024) throw ConfigError("body_limit", "must be at least 1024 bytes");
  if (c.ws_message_limit < 1024) throw ConfigError("ws_message_limit", "must be at least 1024 bytes");
  if (c.ws_queue_limit < 1) throw ConfigError("ws_queue_limit", "must be at least 1");
  if (c.read_timeout_ms < 100) throw ConfigError("read_timeout_ms", "must be at least 100");
  if (c.heartbeat_timeout_ms < 100) throw ConfigError("heartbeat_timeout_ms", "must be at least 100");
  if (c.planning_deadline_ms < 1) throw ConfigError("planning_deadline_ms", "must be positive");
  if (c.batch_window_ms < 0) throw ConfigError("batch_window_ms", "must not be negative");
  if (c.arrival_horizon_ms < 0) throw ConfigError("arrival_horizon_ms", "must not be negative");
  if (c.db_path.empty()) throw ConfigError("db_path", "must not be empty");
  if (c.tls_cert_file.empty() != c.tls_key_file.empty())
    throw ConfigError(c.tls_cert_file.empty() ? "tls_cert_file" : "tls_key_file",
                      "TLS needs both tls_cert_file and tls_key_file");
  if (!c.auth_secret.empty() && c.auth_secret.size() < 16)
    throw ConfigError("auth_secret", "must have at least 16 bytes");
  if (c.durability != "process_crash" && c.durability != "power_loss")
    throw ConfigError("durability", "must be process_crash or power_loss, got '" + c.durability + "'");
  if (c.planner != "hierarchical" && c.planner != "flat") throw ConfigError("planner", "must be hierarchical or flat");
  if (c.arrivals != "incremental" && c.arrivals != "drain")
    throw ConfigError("arrivals", "must be incremental or drain, got '" + c.arrivals + "'");
  if (c.log_format != "text" && c.log_format != "json") throw ConfigError("log_format", "must be text or json");
  static const char* levels[] = {"trace", "debug", "info", "warn", "error", "critical", "off"};
  if (std::none_of(std::begin(levels), std::end(levels), [&](const char* l) { return c.log_level == l; }))
    throw ConfigError("log_level", "must be one of trace, debug, info, warn, error, critical, off");
}

CommandLine parse_command_line(int argc, char** argv, const std::function<const char*(const char*)>& getenv) {
  CLI::App app{"fleetd: fleet management server for multi-robot systems"};
  std::string config_file;
  app.add_option("-c,--config", config_file, "JSON configuration file");
  std::vector<std::pair<const Field*, std::string>> flags;
  flags.reserve(fields().size());
  for (const auto& f : fields()) {
    flags.emplace_back(&f, std::string{});
    if (f.is_flag) {
      app.add_flag_callback(
          f.flag, [&v = flags.back().second] { v = "true"; }, std::string(f.help) + " [env " + f.env + "]");
    } else {
      app.add_option(f.flag, flags.back().second, std::string(f.help) + " [env " + f.env + "]");
    }
  }
  CommandLine out;
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help prints and exits 0; every usage error (an unknown flag, a missing value) exits 2, as main's
    // configuration errors do (CLI11's own codes, e.g. 109 for an unknown flag, say nothing to a script)
    out.exit_code = app.exit(e) == 0 ? 0 : 2;
    return out;
  }
  if (!config_file.empty()) apply_file(out.config, config_file);
  apply_env(out.config, getenv);
  for (const auto& [f, value] : flags)
    if (app.count(f->flag) > 0) {
      try {
        f->set(out.config, value);
      } catch (const ConfigError& e) {
        throw ConfigError(f->flag, e.what());
      }
    }
  validate(out.config);
  return out;
}

std::vector<std::pair<std::string, std::string>> env_variables() {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& f : fields()) out.emplace_back(f.env, f.key);
  return out;
}

}  // namespace fleetd::server
