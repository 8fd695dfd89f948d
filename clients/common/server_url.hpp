// The address of a running fleetd as the clients take it: `http://HOST:PORT` or `https://HOST:PORT` (TLS:
// REST over https, WebSockets over wss; `ws://` and `wss://` are the same two), scheme and port optional
// (default http, port 8080), from a flag or the FLEETD_URL environment variable. Header-only, no Beast.
#pragma once

#include <charconv>
#include <cstdint>
#include <cstdlib>
#include <optional>
#include <stdexcept>
#include <string>

namespace fleetd::clients {

inline constexpr const char* kDefaultServer = "http://127.0.0.1:8080";

struct ServerUrl {
  std::string text;  // as given, for messages
  std::string host;
  std::uint16_t port = 8080;
  bool tls = false;  // https:// or wss://
};

/// Parses "http://127.0.0.1:8080", "https://fleet.example:8443", "127.0.0.1:8080" or "localhost"; throws
/// std::invalid_argument.
inline ServerUrl parse_server_url(const std::string& text) {
  ServerUrl u;
  u.text = text;
  std::string rest = text;
  if (rest.rfind("http://", 0) == 0) {
    rest = rest.substr(7);
  } else if (rest.rfind("ws://", 0) == 0) {
    rest = rest.substr(5);
  } else if (rest.rfind("https://", 0) == 0) {
    rest = rest.substr(8);
    u.tls = true;
  } else if (rest.rfind("wss://", 0) == 0) {
    rest = rest.substr(6);
    u.tls = true;
  } else if (rest.find("://") != std::string::npos) {
    throw std::invalid_argument("'" + text + "': only http:// and https:// (ws://, wss://) are supported");
  }
  while (!rest.empty() && rest.back() == '/') rest.pop_back();
  if (rest.find('/') != std::string::npos)
    throw std::invalid_argument("'" + text + "': give the server root, without a path");
  auto colon = rest.rfind(':');
  if (colon != std::string::npos) {
    auto p = rest.substr(colon + 1);
    unsigned v = 0;
    auto [end, ec] = std::from_chars(p.data(), p.data() + p.size(), v);
    if (p.empty() || ec != std::errc{} || end != p.data() + p.size() || v == 0 || v > 65535)
      throw std::invalid_argument("'" + text + "': the port must be 1..65535");
    u.port = static_cast<std::uint16_t>(v);
    rest = rest.substr(0, colon);
  }
  if (rest.empty()) throw std::invalid_argument("'" + text + "': no host");
  u.host = rest;
  return u;
}

/// The flag if given, else $FLEETD_<NAME> from the environment, else empty (tokens, CA files).
inline std::string from_env(const std::string& flag, const char* name) {
  if (!flag.empty()) return flag;
  if (const char* e = std::getenv(name); e && *e) return e;
  return {};
}

/// The flag if given, else $FLEETD_URL, else the default.
inline std::string server_from_env(const std::string& flag) {
  if (!flag.empty()) return flag;
  if (const char* e = std::getenv("FLEETD_URL"); e && *e) return e;
  return kDefaultServer;
}

}  // namespace fleetd::clients
