// The router: method, target, headers and body of a request, as the HTTP server hands them over, against
// fleetd's route patterns, with tokens and an Origin allow-list on. Input: "METHOD TARGET\nName: value\n...\n\nbody".
// dispatch() must answer every request with a status and never throw.
#include <fleetd/api/http.hpp>
#include <fleetd/api/router.hpp>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

namespace {

using namespace fleetd::api;

struct Fixture {
  Router router;
  TokenStore tokens{"fuzzing-secret-0123456789"};
  Fixture() {
    tokens.put({"viewer", Role::viewer, "", tokens.hash("v")});
    tokens.put({"operator", Role::operator_, "", tokens.hash("o")});
    tokens.put({"admin", Role::admin, "", tokens.hash("a")});
    tokens.put({"robot1", Role::robot, "robot1", tokens.hash("r")});
    router.set_tokens(&tokens);
    router.set_allowed_origins({"https://ops.example"});
    // the shapes of fleetd's route table (server/src/routes.cpp); handlers read their body as fleetd's do
    auto echo = [](const Request& req) {
      nlohmann::json j = {{"params", req.params}};
      if (!req.body.empty()) j["body"] = parse_json_body(req);
      (void)j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
      return json_response(200, {{"ok", true}});
    };
    const std::pair<Method, const char*> routes[] = {{Method::get, "/healthz"},
                                                     {Method::get, "/metrics"},
                                                     {Method::get, "/api/v1/world"},
                                                     {Method::put, "/api/v1/world"},
                                                     {Method::get, "/api/v1/world/places"},
                                                     {Method::post, "/api/v1/world/places"},
                                                     {Method::get, "/api/v1/world/places/{name}"},
                                                     {Method::patch, "/api/v1/world/places/{name}"},
                                                     {Method::del, "/api/v1/world/places/{name}"},
                                                     {Method::post, "/api/v1/world/places/{name}/block"},
                                                     {Method::get, "/api/v1/world/connections/{from}/{to}"},
                                                     {Method::post, "/api/v1/world/connections/{from}/{to}/block"},
                                                     {Method::post, "/api/v1/missions"},
                                                     {Method::get, "/api/v1/missions"},
                                                     {Method::get, "/api/v1/missions/{id}"},
                                                     {Method::post, "/api/v1/missions/{id}/cancel"},
                                                     {Method::get, "/api/v1/plans/current"},
                                                     {Method::get, "/api/v1/plans/{id}"},
                                                     {Method::post, "/api/v1/fleet/pause"},
                                                     {Method::get, "/api/v1/tokens"},
                                                     {Method::post, "/api/v1/tokens"},
                                                     {Method::del, "/api/v1/tokens/{name}"}};
    for (auto [m, p] : routes) {
      RouteInfo info;
      info.method = m;
      info.pattern = p;
      info.json_body = m != Method::get && m != Method::del;
      router.add(info, echo);
    }
    RouteInfo ws;
    ws.pattern = "/ws/robots/{robot_id}";
    router.add_websocket(
        ws, [](const Request&) { return std::optional<Response>{}; },
        [](const Request&, std::shared_ptr<WsConnection>) { return WsHandlers{}; });
  }
};

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static Fixture fx;
  std::string_view in(reinterpret_cast<const char*>(data), size);
  Request req;
  auto line_end = in.find('\n');
  auto first = in.substr(0, line_end);
  in = line_end == std::string_view::npos ? std::string_view{} : in.substr(line_end + 1);
  auto sp = first.find(' ');
  req.method = method_from_string(first.substr(0, sp));
  req.target = std::string(sp == std::string_view::npos ? std::string_view{} : first.substr(sp + 1));
  auto q = req.target.find('?');
  req.path = req.target.substr(0, q);  // as the server does: raw, the router decodes parameters
  if (q != std::string::npos) req.query = parse_query(std::string_view(req.target).substr(q + 1));
  while (!in.empty()) {
    auto e = in.find('\n');
    auto h = in.substr(0, e);
    in = e == std::string_view::npos ? std::string_view{} : in.substr(e + 1);
    if (h.empty()) break;
    auto colon = h.find(':');
    if (colon == std::string_view::npos) continue;
    auto name = lower(h.substr(0, colon));
    auto value = std::string(h.substr(colon + 1));
    while (!value.empty() && value.front() == ' ') value.erase(0, 1);
    if (name == "content-type") req.content_type = lower(value.substr(0, value.find(';')));
    if (name == "origin") req.origin = value;
    if (name == "authorization") req.authorization = value;
  }
  req.body = std::string(in);
  Request ws = req;
  if (auto m = fx.router.match_websocket(ws)) (void)fx.router.admit_upgrade(ws, m->route);
  auto result = fx.router.dispatch(req);
  if (result.response.status < 100 || result.response.status > 599) std::abort();
  if (result.response.status == 500) std::abort();  // a handler let something through that is not an ApiError
  return 0;
}
