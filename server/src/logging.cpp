#include <fleetd/server/config.hpp>
#include <fleetd/server/logging.hpp>

#include <nlohmann/json.hpp>
#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

namespace fleetd::server {

std::string json_quote(const std::string& s) {
  return nlohmann::json(s).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

namespace {
thread_local LogFields current_fields;

/// %F: the fields of the open LogScopes, each as `,"name":"value"` (nothing when no scope is open).
class JsonFields final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg&, const std::tm&, spdlog::memory_buf_t& dest) override {
    const auto& f = current_fields;
    auto put = [&dest](std::string_view name, const std::string& value) {
      if (value.empty()) return;
      dest.push_back(',');
      dest.push_back('"');
      dest.append(name.data(), name.data() + name.size());
      dest.push_back('"');
      dest.push_back(':');
      auto q = json_quote(value);
      dest.append(q.data(), q.data() + q.size());
    };
    put("robot", f.robot);
    put("mission", f.mission);
    put("plan", f.plan);
    put("request_id", f.request_id);
  }
  [[nodiscard]] std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<JsonFields>(); }
};

/// %j: the message as a JSON string, so that quotes or newlines in a message keep each line valid JSON.
class JsonMessage final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
    auto q = json_quote(std::string(msg.payload.data(), msg.payload.size()));
    dest.append(q.data(), q.data() + q.size());
  }
  [[nodiscard]] std::unique_ptr<custom_flag_formatter> clone() const override {
    return std::make_unique<JsonMessage>();
  }
};
}  // namespace

void setup_logging(const std::string& level, const std::string& format) {
  auto lvl = spdlog::level::from_str(level);
  if (lvl == spdlog::level::off && level != "off") throw ConfigError("log_level", "unknown level '" + level + "'");
  auto logger = spdlog::get("fleetd");
  if (!logger) {
    logger = std::make_shared<spdlog::logger>("fleetd", std::make_shared<spdlog::sinks::stderr_sink_mt>());
    spdlog::register_logger(logger);
  }
  std::unique_ptr<spdlog::pattern_formatter> formatter;
  if (format == "json") {
    formatter = std::make_unique<spdlog::pattern_formatter>(spdlog::pattern_time_type::utc);
    formatter->add_flag<JsonMessage>('j');
    formatter->add_flag<JsonFields>('F').set_pattern(
        R"({"ts":"%Y-%m-%dT%H:%M:%S.%eZ","level":"%l","logger":"%n","thread":%t,"msg":%j%F})");
  } else if (format == "text") {
    formatter = std::make_unique<spdlog::pattern_formatter>();
    formatter->set_pattern("%Y-%m-%d %H:%M:%S.%e %^%-5l%$ [%t] %v");
  } else {
    throw ConfigError("log_format", "must be text or json");
  }
  logger->set_formatter(std::move(formatter));
  logger->set_level(lvl);
  logger->flush_on(spdlog::level::warn);
  spdlog::set_default_logger(logger);
}

LogScope::LogScope(LogFields f) : saved_(current_fields) {
  if (!f.robot.empty()) current_fields.robot = std::move(f.robot);
  if (!f.mission.empty()) current_fields.mission = std::move(f.mission);
  if (!f.plan.empty()) current_fields.plan = std::move(f.plan);
  if (!f.request_id.empty()) current_fields.request_id = std::move(f.request_id);
}

LogScope::~LogScope() { current_fields = std::move(saved_); }

const LogFields& log_fields() { return current_fields; }

}  // namespace fleetd::server
