// The token routes (/api/v1/tokens): list, issue and revoke API tokens over a TokenRegistry.
#include <fleetd/rest/routes.hpp>

#include "request_id.hpp"

#include <fleetd/api/router.hpp>
#include <fleetd/json/error.hpp>
#include <fleetd/json/limits.hpp>
#include <fleetd/server/tokens.hpp>

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace fleetd::rest {

using nlohmann::json;
using server::TokenRegistry;

void add_token_routes(api::Router& router, TokenRegistry& tokens) {
  using api::ApiError;
  using api::Method;
  using api::Request;
  auto info = [](Method m, std::string pattern, std::string summary, std::vector<int> statuses, bool body,
                 std::string request_schema = "", std::string response_schema = "") {
    api::RouteInfo r;
    r.request_schema = std::move(request_schema);
    r.response_schema = std::move(response_schema);
    r.method = m;
    r.pattern = std::move(pattern);
    r.summary = std::move(summary);
    r.tag = "tokens";
    r.statuses = std::move(statuses);
    r.json_body = body;
    return r;
  };
  auto add = [&router](api::RouteInfo r, api::Handler h) { router.add(std::move(r), with_request_id(std::move(h))); };
  add(info(Method::get, "/api/v1/tokens", "The tokens: name, role, robot (never a token or its hash)", {200}, false, "",
           "TokenList"),
      [&tokens](const Request&) {
        json out = json::array();
        for (const auto& r : tokens.store().records()) {
          json t = {{"name", r.name}, {"role", api::to_string(r.role)}};
          if (!r.robot.empty()) t["robot"] = r.robot;
          out.push_back(t);
        }
        return api::json_response(200, {{"tokens", out}});
      });
  add(info(Method::post, "/api/v1/tokens",
           "Issue a token {name, role: viewer|operator|admin|robot, robot}; the answer shows it once", {201, 409}, true,
           "TokenRequest", "TokenIssued"),
      [&tokens](const Request& req) {
        auto b = api::parse_json_body(req);
        if (!b.is_object()) throw ApiError(400, "wrong_type", "the body is a JSON object {name, role, robot}");
        for (const auto& [k, v] : b.items())
          if (k != "name" && k != "role" && k != "robot")
            throw ApiError(400, "unknown_field", "unknown field '" + k + "' (known: name, role, robot)", k);
        auto str = [&](const char* k) -> std::string {
          if (!b.contains(k)) return {};
          if (!b[k].is_string()) throw ApiError(400, "wrong_type", std::string("'") + k + "' must be a string", k);
          return b[k].get<std::string>();
        };
        const auto name = str("name"), role_text = str("role"), robot = str("robot");
        if (name.empty()) throw ApiError(400, "missing_field", "'name' is required", "name");
        if (auto why = fleetd::json::name_problem(name); !why.empty())
          throw ApiError(400, "bad_name", "'name' " + why, "name");
        const auto role = api::role_from_string(role_text);
        if (!role) throw ApiError(400, "bad_value", "'role' is viewer, operator, admin or robot", "role");
        if ((*role == api::Role::robot) != !robot.empty())
          throw ApiError(400, "bad_value", "a robot token names its 'robot', and only a robot token does", "robot");
        for (const auto& r : tokens.store().records())
          if (r.name == name)
            throw ApiError(409, "duplicate_id", "a token named '" + name + "' exists (revoke it first to rotate)",
                           "name");
        auto token = tokens.issue(name, *role, robot);
        json out = {{"name", name}, {"role", api::to_string(*role)}, {"token", token}};
        if (!robot.empty()) out["robot"] = robot;
        return api::json_response(201, out);
      });
  add(info(Method::del, "/api/v1/tokens/{name}", "Revoke a token (at once: its next request is 401)", {204, 409},
           false),
      [&tokens](const Request& req) {
        const auto& name = req.param("name");
        std::size_t admins = 0;
        bool is_admin = false, known = false;
        for (const auto& r : tokens.store().records()) {
          admins += r.role == api::Role::admin;
          if (r.name == name) {
            known = true;
            is_admin = r.role == api::Role::admin;
          }
        }
        if (!known) throw ApiError(404, "not_found", "no token named '" + name + "'");
        if (is_admin && admins == 1)
          throw ApiError(409, "last_admin", "'" + name + "' is the last admin token; issue another admin token first");
        tokens.revoke(name);
        return api::text_response(204, "", "application/json");
      });
}

}  // namespace fleetd::rest
