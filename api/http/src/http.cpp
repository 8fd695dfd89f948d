#include <fleetd/api/http.hpp>

#include <fleetd/json/error.hpp>
#include <fleetd/json/limits.hpp>

#include <nlohmann/json.hpp>

namespace fleetd::api {

int status_for(core::ErrorKind kind) {
  switch (kind) {
    case core::ErrorKind::bad_input: return 400;
    case core::ErrorKind::not_found: return 404;
    case core::ErrorKind::conflict: return 409;
    case core::ErrorKind::unavailable: return 503;
    case core::ErrorKind::internal: return 500;
  }
  return 500;
}

Response response_for(const std::exception_ptr& error) {
  try {
    std::rethrow_exception(error);
  } catch (const ApiError& e) {
    return e.response();
  } catch (const core::DomainError& e) {
    if (e.kind() == core::ErrorKind::internal) return error_response(500, "internal", "internal error");
    return error_response(status_for(e.kind()), e.code(), e.what(), e.field());
  } catch (const nlohmann::json::exception& e) {
    // a handler read a field with the wrong type: the client's fault, and the text names the type
    return error_response(400, "bad_field", e.what());
  } catch (...) {
    return error_response(500, "internal", "internal error");
  }
}

std::string_view to_string(Method m) {
  switch (m) {
    case Method::get: return "GET";
    case Method::head: return "HEAD";
    case Method::post: return "POST";
    case Method::put: return "PUT";
    case Method::patch: return "PATCH";
    case Method::del: return "DELETE";
    case Method::options: return "OPTIONS";
    case Method::other: return "OTHER";
  }
  return "OTHER";
}

Method method_from_string(std::string_view s) {
  for (auto m : {Method::get, Method::head, Method::post, Method::put, Method::patch, Method::del, Method::options})
    if (to_string(m) == s) return m;
  return Method::other;
}

const std::string& Request::param(const std::string& name) const {
  static const std::string empty;
  auto it = params.find(name);
  return it == params.end() ? empty : it->second;
}

std::optional<std::string> Request::query_value(const std::string& name) const {
  auto it = query.find(name);
  if (it == query.end()) return std::nullopt;
  return it->second;
}

Response json_response(int status, const nlohmann::json& body) {
  Response r;
  r.status = status;
  r.body = body.dump();
  return r;
}

Response text_response(int status, std::string body, std::string content_type) {
  Response r;
  r.status = status;
  r.content_type = std::move(content_type);
  r.body = std::move(body);
  return r;
}

Response error_response(int status, std::string_view code, std::string_view message, std::string_view field) {
  nlohmann::json e = {{"code", code}, {"message", message}};
  if (!field.empty()) e["field"] = field;
  // dump with replacement so that a message echoing bad input never throws on invalid UTF-8
  Response r;
  r.status = status;
  r.body = nlohmann::json{{"error", e}}.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  return r;
}

nlohmann::json parse_json_body(const Request& req) {
  if (req.body.empty()) throw ApiError(400, "bad_json", "the request body is empty; a JSON document is expected");
  try {
    return fleetd::json::parse_document(req.body);
  } catch (const fleetd::json::JsonError& e) {
    if (e.code == fleetd::json::code::malformed_json)
      throw ApiError(400, "bad_json", "the body is not valid JSON: " + std::string(e.what()));
    throw ApiError(400, e.code, e.what(), e.field);
  }
}

namespace {
int hex(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}
}  // namespace

std::string percent_decode(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && hex(s[i + 1]) >= 0 && hex(s[i + 2]) >= 0) {
      out.push_back(static_cast<char>(hex(s[i + 1]) * 16 + hex(s[i + 2])));
      i += 2;
    } else {
      out.push_back(s[i]);
    }
  }
  return out;
}

std::map<std::string, std::string> parse_query(std::string_view query) {
  std::map<std::string, std::string> out;
  while (!query.empty()) {
    auto amp = query.find('&');
    auto part = query.substr(0, amp);
    query = amp == std::string_view::npos ? std::string_view{} : query.substr(amp + 1);
    if (part.empty()) continue;
    auto eq = part.find('=');
    std::string key(part.substr(0, eq));
    std::string value(eq == std::string_view::npos ? std::string_view{} : part.substr(eq + 1));
    for (auto* s : {&key, &value})
      for (auto& c : *s)
        if (c == '+') c = ' ';
    out[percent_decode(key)] = percent_decode(value);
  }
  return out;
}

std::string_view reason_phrase(int status) {
  switch (status) {
    case 101: return "Switching Protocols";
    case 200: return "OK";
    case 201: return "Created";
    case 202: return "Accepted";
    case 204: return "No Content";
    case 400: return "Bad Request";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    case 409: return "Conflict";
    case 413: return "Payload Too Large";
    case 415: return "Unsupported Media Type";
    case 422: return "Unprocessable Entity";
    case 426: return "Upgrade Required";
    case 500: return "Internal Server Error";
    case 503: return "Service Unavailable";
    default: return "Unknown";
  }
}

}  // namespace fleetd::api
