// spdlog set-up: text lines for people, or JSON lines ({"ts","level","logger","msg"}) for log collectors.
#pragma once

#include <string>

namespace fleetd::server {

/// Installs the default logger "fleetd" on stderr. Throws ConfigError on an unknown level or format.
void setup_logging(const std::string& level, const std::string& format);

/// A JSON string literal (quotes included) safe to splice into a JSON log line.
[[nodiscard]] std::string json_quote(const std::string& s);

}  // namespace fleetd::server
