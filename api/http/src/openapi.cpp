#include <fleetd/api/openapi.hpp>

#include <algorithm>
#include <cctype>
#include <map>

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
  auto components = json::parse(openapi_components_text());
  components.erase("$comment");
  auto ref = [](const std::string& name) { return json{{"$ref", "#/components/schemas/" + name}}; };
  json doc = {{"openapi", "3.1.0"},
              {"info",
               {{"title", title},
                {"version", version},
                {"description",
                 "fleetd's REST API (docs/rest-api.md) and its WebSocket routes (docs/robot-protocol.md; the robot "
                 "messages' JSON Schemas are docs/schemas/robot.*.schema.json). Generated from fleetd's route table; "
                 "the bodies' schemas are api/openapi/components.json."},
                {"license", {{"name", "Proprietary"}, {"identifier", "LicenseRef-fleetd"}}}}},
              {"servers",
               json::array({{{"url", "http://127.0.0.1:8080"}, {"description", "fleetd's default listen address"}}})},
              {"security", json::array({{{"bearer", json::array()}}})},
              {"tags", json::array()},
              {"paths", json::object()},
              {"components", components}};
  std::vector<std::string> tags;
  for (const auto& r : router.routes()) {
    json op = {{"summary", r.summary}, {"operationId", operation_id(r)}, {"responses", json::object()}};
    if (!r.tag.empty()) {
      op["tags"] = json::array({r.tag});
      if (std::find(tags.begin(), tags.end(), r.tag) == tags.end()) tags.push_back(r.tag);
    }
    const bool open_route = !Router::needed_role(r.method, r.pattern).has_value();
    if (open_route) op["security"] = json::array();
    json params = json::array();
    for (const auto& p : path_params(r.pattern))
      params.push_back({{"name", p}, {"in", "path"}, {"required", true}, {"schema", {{"type", "string"}}}});
    for (const auto& q : r.query)
      params.push_back({{"name", q.name},
                        {"in", "query"},
                        {"required", false},
                        {"description", q.description},
                        {"schema", {{"type", q.type}}}});
    if (!params.empty()) op["parameters"] = params;
    if (r.json_body) {
      json schema = r.request_schema.empty() ? json{{"type", "object"}} : ref(r.request_schema);
      json media = {{"schema", schema}};
      op["requestBody"] = {{"required", !r.body_optional}, {"content", {{"application/json", media}}}};
      // PATCH takes a JSON merge patch under either media type
      if (r.method == Method::patch) op["requestBody"]["content"]["application/merge-patch+json"] = media;
    }
    if (r.websocket) {
      op["x-websocket"] = true;
      op["description"] = "A WebSocket upgrade (101). A plain GET gets 426 with `Upgrade: websocket`.";
    }
    auto statuses = r.statuses;
    auto add_status = [&statuses](int s) {
      if (std::find(statuses.begin(), statuses.end(), s) == statuses.end()) statuses.push_back(s);
    };
    // errors every route can give: bad request, unknown path, this path with another method, a bug, and
    // fleetd shutting down; with authentication on, 401 and 403
    for (int s : {400, 404, 405, 500, 503}) add_status(s);
    if (!open_route) {
      add_status(401);
      add_status(403);
    }
    if (r.json_body || r.method != Method::get) {
      add_status(413);
      add_status(415);
    }
    if (r.websocket) add_status(426);
    std::sort(statuses.begin(), statuses.end());
    for (int s : statuses) {
      json resp = {{"description", std::string(reason_phrase(s))}};
      if (s == 405)
        resp["headers"] = {
            {"Allow", {{"description", "the methods this path takes"}, {"schema", {{"type", "string"}}}}}};
      if (s == 426) resp["headers"] = {{"Upgrade", {{"description", "websocket"}, {"schema", {{"type", "string"}}}}}};
      if (s >= 400) {
        resp["content"] = {{"application/json", {{"schema", ref("Error")}}}};
      } else if (s == 101) {
        resp["description"] = "Switching Protocols: the WebSocket session";
        // what the session carries, where the components describe it (JSON text frames)
        if (!r.response_schema.empty()) resp["content"] = {{"application/json", {{"schema", ref(r.response_schema)}}}};
      } else if (s != 204) {
        json schema = r.produces != "application/json" ? json{{"type", "string"}}
                      : r.response_schema.empty()      ? json{{"type", "object"}}
                                                       : ref(r.response_schema);
        resp["content"] = {{r.produces, {{"schema", schema}}}};
        for (const auto& q : r.query)
          if (q.name == "format") resp["content"]["text/plain"] = {{"schema", {{"type", "string"}}}};
      }
      if (s < 400 && s != 101)
        resp["headers"]["X-Request-Id"] = {{"description", "this request's id, also in fleetd's log lines about it"},
                                           {"schema", {{"type", "string"}}}};
      op["responses"][std::to_string(s)] = resp;
    }
    doc["paths"][r.pattern][lower(to_string(r.method))] = op;
  }
  static const std::map<std::string, std::string> tag_text = {
      {"operations", "Health, metrics and this document"},
      {"world", "The world: places, connections, robots, objects (docs/world-format.md)"},
      {"missions", "Missions (docs/mission-format.md)"},
      {"plans", "Fleet plans and re-planning (docs/planner.md, docs/replanning.md)"},
      {"robots", "Robots' live state, pausing robots and the fleet"},
      {"websocket", "The robot session (docs/robot-protocol.md) and the operators' event stream"},
      {"tokens", "Bearer tokens (docs/security.md)"}};
  for (const auto& t : tags) {
    auto it = tag_text.find(t);
    doc["tags"].push_back({{"name", t}, {"description", it == tag_text.end() ? t : it->second}});
  }
  return doc;
}

}  // namespace fleetd::api
