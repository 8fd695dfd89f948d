// Plain HTTP request/response values and the JSON error shape of the REST API
// (`{"error":{"code","message","field"}}`). No Beast here: handlers and tests see only these types.
#pragma once

#include <fleetd/core/error.hpp>

#include <nlohmann/json_fwd.hpp>

#include <exception>
#include <functional>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace fleetd::api {

enum class Method { get, head, post, put, patch, del, options, other };
[[nodiscard]] std::string_view to_string(Method m);
[[nodiscard]] Method method_from_string(std::string_view s);

struct Request {
  Method method = Method::get;
  std::string target;                        // as received: path and query
  std::string path;                          // path as received, no query (the router decodes parameters)
  std::map<std::string, std::string> query;  // decoded query parameters
  std::string content_type;                  // media type only, lower case, parameters stripped
  std::string origin;                        // the Origin header (browsers send it), empty if none
  std::string authorization;                 // the Authorization header, empty if none
  std::string body;
  std::map<std::string, std::string> params;  // path parameters, filled in by the router
  /// Runs a function on the server's I/O threads after the work already queued there (the other requests
  /// read in the same turn), for handlers that coalesce work across requests; empty outside a server.
  std::function<void(std::function<void()>)> later;
  [[nodiscard]] const std::string& param(const std::string& name) const;
  [[nodiscard]] std::optional<std::string> query_value(const std::string& name) const;
};

struct Response {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

[[nodiscard]] Response json_response(int status, const nlohmann::json& body);
[[nodiscard]] Response text_response(int status, std::string body,
                                     std::string content_type = "text/plain; charset=utf-8");
[[nodiscard]] Response error_response(int status, std::string_view code, std::string_view message,
                                      std::string_view field = {});

/// Thrown by handlers for an expected 4xx/5xx outcome; the router turns it into the JSON error body.
class ApiError : public std::runtime_error {
 public:
  ApiError(int status, std::string code, const std::string& message, std::string field = {})
      : std::runtime_error(message), status_(status), code_(std::move(code)), field_(std::move(field)) {}
  [[nodiscard]] int status() const { return status_; }
  [[nodiscard]] const std::string& code() const { return code_; }
  [[nodiscard]] const std::string& field() const { return field_; }
  [[nodiscard]] Response response() const { return error_response(status_, code_, what(), field_); }

 private:
  int status_;
  std::string code_;
  std::string field_;
};

/// The HTTP status of a domain error kind: bad_input 400, not_found 404, conflict 409, unavailable 503,
/// internal 500.
[[nodiscard]] int status_for(core::ErrorKind kind);

/// The response for an exception a handler let out: an ApiError's own; a core::DomainError's kind mapped by
/// status_for() (an internal one's text is not shown); 400 `bad_field` for a JSON type
/// error (a field read with the wrong type); 500 `internal` for anything else (its text is not shown).
[[nodiscard]] Response response_for(const std::exception_ptr& error);

/// Parses the request body as JSON or throws ApiError 400 `bad_json` with the byte offset.
[[nodiscard]] nlohmann::json parse_json_body(const Request& req);

/// Splits "a=1&b=x%20y" into decoded pairs; "+" is a space. Malformed escapes are kept verbatim.
[[nodiscard]] std::map<std::string, std::string> parse_query(std::string_view query);
[[nodiscard]] std::string percent_decode(std::string_view s);

/// The status line's reason phrase for the codes fleetd uses.
[[nodiscard]] std::string_view reason_phrase(int status);

}  // namespace fleetd::api
