#include <fleetd/api/openapi.hpp>

#include <algorithm>
#include <cctype>

namespace fleetd::api {

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

/// "/api/v1/missions/{id}/cancel" + POST -> "post_missions_id_cancel"
std::string operation_id(const RouteInfo& r) {
  std::string id = lower(to_string(r.method));
  std::string_view p = r.pattern;
  if (p.rfind("/api/v1", 0) == 0) p.remove_prefix(7);
  for (char c : p) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      id.push_back(c);
    } else if (c == '/' || c == '.') {
      if (id.back() != '_') id.push_back('_');
    }
  }
  while (!id.empty() && id.back() == '_') id.pop_back();
  return id;
}

std::vector<std::string> path_params(const std::string& pattern) {
  std::vector<std::string> out;
  for (std::size_t i = pattern.find('{'); i != std::string::npos; i = pattern.find('{', i + 1)) {
    auto j = pattern.find('}', i);
    out.push_back(pattern.substr(i + 1, j - i - 1));
  }
  return out;
}

}  // namespace

nlohmann::json openapi_document(const Router& router, const std::string& title, const std::string& version) {
  using nlohmann::json;
  json error_schema = {
      {"type", "object"},
      {"required", {"error"}},
      {"properties",
       {{"error",
         {{"type", "object"},
          {"required", {"code", "message"}},
          {"properties",
           {{"code", {{"type", "string"}}}, {"message", {{"type", "string"}}}, {"field", {{"type", "string"}}}}}}}}}};
  json doc = {{"openapi", "3.0.3"},
              {"info", {{"title", title}, {"version", version}}},
              {"paths", json::object()},
              {"components", {{"schemas", {{"Error", error_schema}}}}}};
  for (const auto& r : router.routes()) {
    json op = {{"summary", r.summary}, {"operationId", operation_id(r)}, {"responses", json::object()}};
    if (!r.tag.empty()) op["tags"] = json::array({r.tag});
    json params = json::array();
    for (const auto& p : path_params(r.pattern))
      params.push_back({{"name", p}, {"in", "path"}, {"required", true}, {"schema", {{"type", "string"}}}});
    for (const auto& q : r.query)
      params.push_back({{"name", q.name}, {"in", "query"}, {"required", false}, {"description", q.description},
                        {"schema", {{"type", q.type}}}});
    if (!params.empty()) op["parameters"] = params;
    if (r.json_body)
      op["requestBody"] = {{"required", true},
                           {"content", {{"application/json", {{"schema", {{"type", "object"}}}}}}}};
    if (r.websocket) op["x-websocket"] = true;
    auto statuses = r.statuses;
    // errors every route can give
    for (int s : {400, 404, 500})
      if (std::find(statuses.begin(), statuses.end(), s) == statuses.end()) statuses.push_back(s);
    if (r.json_body)
      for (int s : {413, 415})
        if (std::find(statuses.begin(), statuses.end(), s) == statuses.end()) statuses.push_back(s);
    std::sort(statuses.begin(), statuses.end());
    for (int s : statuses) {
      json resp = {{"description", std::string(reason_phrase(s))}};
      if (s >= 400) {
        resp["content"] = {{"application/json", {{"schema", {{"$ref", "#/components/schemas/Error"}}}}}};
      } else if (s != 204 && s != 101) {
        json schema = r.produces == "application/json" ? json{{"type", "object"}} : json{{"type", "string"}};
        resp["content"] = {{r.produces, {{"schema", schema}}}};
      }
      op["responses"][std::to_string(s)] = resp;
    }
    doc["paths"][r.pattern][lower(to_string(r.method))] = op;
  }
  return doc;
}

}  // namespace fleetd::api
