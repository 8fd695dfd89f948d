// spdlog set-up: text lines for people, or JSON lines ({"ts","level","logger","thread","msg"} and the fields
// of the LogScopes open on the logging thread: robot, mission, plan, request_id) for log collectors.
#pragma once

#include <string>

namespace fleetd::server {

/// Installs the default logger "fleetd" on stderr. Throws ConfigError on an unknown level or format.
void setup_logging(const std::string& level, const std::string& format);

/// A JSON string literal (quotes included) safe to splice into a JSON log line.
[[nodiscard]] std::string json_quote(const std::string& s);

/// What a log line is about. Empty fields are not written.
struct LogFields {
  std::string robot, mission, plan, request_id;
  [[nodiscard]] static LogFields of_robot(std::string r) { return {std::move(r), {}, {}, {}}; }
  [[nodiscard]] static LogFields of_plan(std::string p) { return {{}, {}, std::move(p), {}}; }
  [[nodiscard]] static LogFields of_action(std::string mission, std::string plan) {
    return {{}, std::move(mission), std::move(plan), {}};
  }
  [[nodiscard]] static LogFields of_request(std::string id) { return {{}, {}, {}, std::move(id)}; }
};

/// While it lives, the log lines written on this thread carry its fields (JSON format: "robot", "mission",
/// "plan", "request_id"). Scopes nest: an inner scope's non-empty fields win, the others are kept.
class LogScope {
 public:
  explicit LogScope(LogFields f);
  ~LogScope();
  LogScope(const LogScope&) = delete;
  LogScope& operator=(const LogScope&) = delete;

 private:
  LogFields saved_;
};

/// The fields of the scopes open on this thread.
[[nodiscard]] const LogFields& log_fields();

}  // namespace fleetd::server
