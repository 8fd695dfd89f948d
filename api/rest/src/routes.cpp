// The fleetd route table: every REST route with its documentation (the OpenAPI document is generated from
// this table), and the two WebSocket routes.
#include <fleetd/api/metrics.hpp>
#include <fleetd/api/openapi.hpp>
#include <fleetd/api/router.hpp>
#include <fleetd/rest/mission_views.hpp>
#include <fleetd/rest/routes.hpp>
#include <fleetd/core/error.hpp>
#include <fleetd/json/error.hpp>
#include <fleetd/json/mission_json.hpp>
#include <fleetd/json/world_json.hpp>
#include <fleetd/server/fleet.hpp>
#include <fleetd/server/logging.hpp>
#include <fleetd/storage/records.hpp>

#include "request_id.hpp"

#include <nlohmann/json.hpp>

#include <spdlog/spdlog.h>

#include <atomic>
#include <charconv>
#include <functional>
#include <map>
#include <cstdio>
#include <random>

namespace fleetd::rest {

using server::Fleet;
using server::LogFields;
using server::LogScope;

using api::ApiError;
using api::Method;
using api::Request;
using api::Response;
using api::RouteInfo;
using nlohmann::json;

namespace {

/// A world element from a request body (or a merged patch). Thrown as a DomainError: a patch is merged on
/// the kernel, which answers only domain errors in kind.
core::WorldElement element_from_body(core::ElementKind kind, const json& body) {
  try {
    return fleetd::json::element_from_json(kind, body);
  } catch (const fleetd::json::JsonError& e) {
    throw core::DomainError(core::ErrorKind::bad_input, e.code, e.what(), e.field);
  }
}

std::int64_t int_param(const Request& req, const std::string& name, std::int64_t def, std::int64_t lo,
                       std::int64_t hi) {
  auto v = req.query_value(name);
  if (!v) return def;
  std::int64_t out = 0;
  auto [p, ec] = std::from_chars(v->data(), v->data() + v->size(), out);
  if (ec != std::errc{} || p != v->data() + v->size() || out < lo || out > hi)
    throw ApiError(400, "bad_value",
                   "'" + name + "' must be an integer in " + std::to_string(lo) + ".." + std::to_string(hi), name);
  return out;
}

/// A plan's action in the robot protocol's shape (docs/robot-protocol.md: id, action, args, planned_start_ms,
/// duration_ms, mission, state) with its robot and seq. `plan` is 0 for a coarse action, which is never sent
/// and has no id. The keys before API 1.1 (type, from, place, object, start_ms) are kept one version,
/// deprecated (docs/rest-api.md, "Versions").
json action_record_json(const storage::ActionRecord& a, std::int64_t plan) {
  json args = json::object();
  if (!a.from_place.empty()) args["from"] = a.from_place;
  if (!a.place.empty()) args[a.from_place.empty() ? "place" : "to"] = a.place;
  if (!a.object.empty()) args["object"] = a.object;
  json j = {{"id", plan ? json(std::to_string(plan) + "." + std::to_string(a.seq)) : json(nullptr)},
            {"seq", a.seq},
            {"robot", a.robot},
            {"action", core::to_string(a.type)},
            {"args", std::move(args)},
            {"planned_start_ms", a.start_ms},
            {"duration_ms", a.duration_ms},
            {"mission", a.mission.empty() ? json(nullptr) : json(a.mission)},
            {"state", a.state},
            // deprecated since API 1.1
            {"type", core::to_string(a.type)},
            {"start_ms", a.start_ms}};
  if (!a.from_place.empty()) j["from"] = a.from_place;
  if (!a.place.empty()) j["place"] = a.place;
  if (!a.object.empty()) j["object"] = a.object;
  return j;
}

/// Where a plan's execution is, from its actions' states (components.json, PlanExecution): the planning
/// outcome is `status`, this is what became of the plan since.
std::string plan_execution(const storage::PlanRecord& p) {
  if (p.superseded_by) return "superseded";
  bool moved = false, open = false, all_done = true;
  for (const auto& a : p.actions) {
    moved = moved || a.state != "pending";
    open = open || a.state == "pending" || a.state == "released" || a.state == "started";
    all_done = all_done && a.state == "completed";
  }
  if (all_done) return "completed";
  if (!open) return "stopped";
  return moved ? "executing" : "waiting";
}

json stats_json(const core::PlanStats& s) {
  const auto& t = s.times;
  return {{"places_coarse", s.places_coarse},
          {"places_fine", s.places_fine},
          {"makespan_ms", s.makespan},
          {"total_duration_ms", s.total_duration},
          {"lower_bound_ms", s.assignment_solo},
          {"assignment_solo_ms", s.assignment_solo},
          {"true_lower_bound_ms", s.true_lower_bound},
          {"true_lower_bound_exact", s.true_lower_bound_exact},
          {"fleet_bound_ms", s.fleet_bound},
          {"fine_expansions", s.fine_expansions},
          {"merge_rounds", s.merge_rounds},
          {"times_ms",
           {{"goals", t.goals_ms},
            {"allocation", t.allocation_ms},
            {"coarse", t.coarse_ms},
            {"grouping", t.grouping_ms},
            {"fine", t.fine_ms},
            {"merge", t.merge_ms},
            {"total", t.total_ms}}}};
}

/// A plan's `robots` (API 1.2): one `{robot, actions}` per robot with leaf actions, by robot name; each robot's
/// actions in plan order. (1.1 had an object keyed by robot name, the one object-keyed list of the API.)
json plan_robots_json(const storage::PlanRecord& p) {
  std::map<std::string, json> by_robot;
  for (const auto& a : p.actions) {
    auto& actions = by_robot[a.robot];
    if (actions.is_null()) actions = json::array();
    actions.push_back(action_record_json(a, p.id));
  }
  json robots = json::array();
  for (auto& [robot, actions] : by_robot) robots.push_back({{"robot", robot}, {"actions", std::move(actions)}});
  return robots;
}

json plan_json(const storage::PlanRecord& p) {
  json robots = plan_robots_json(p);
  json coarse = json::array();
  for (const auto& a : p.coarse) coarse.push_back(action_record_json(a, 0));
  json missions = json::array();
  for (std::size_t i = 0; i < p.missions.size(); ++i)
    missions.push_back(
        {{"id", p.missions[i]},
         {"robot", i < p.assignment.size() && !p.assignment[i].empty() ? json(p.assignment[i]) : json(nullptr)}});
  json failures = json::array();
  bool timed_out = false;
  for (const auto& f : p.failures) {
    failures.push_back({{"mission", f.mission}, {"reason", f.reason}, {"cause", core::to_string(f.cause)}});
    timed_out = timed_out || f.cause == core::FailureCause::deadline;
  }
  json j = {{"id", p.id},
            {"created_at_ms", p.created_at_ms},
            {"status", core::to_string(p.status)},
            {"execution", plan_execution(p)},
            {"timed_out", timed_out},
            {"groups", p.groups},
            {"missions", missions},
            {"failures", failures},
            {"robots", robots},
            {"coarse", coarse},
            {"stats", stats_json(p.stats)},
            {"action_count", p.actions.size()}};
  j["superseded_by"] = p.superseded_by ? json(*p.superseded_by) : json(nullptr);
  return j;
}

/// `execution` of a summary: superseded without a look at the actions, else that of the whole plan
json plan_summary_json(const storage::PlanSummary& p, const std::function<std::string()>& execution) {
  json j = {{"id", p.id},
            {"created_at_ms", p.created_at_ms},
            {"status", core::to_string(p.status)},
            {"execution", p.superseded_by ? std::string("superseded") : execution()},
            {"action_count", p.action_count},
            {"stats", stats_json(p.stats)}};
  j["superseded_by"] = p.superseded_by ? json(*p.superseded_by) : json(nullptr);
  return j;
}

Response plan_response(Fleet& fleet, const Request& req, const storage::PlanRecord& p) {
  auto format = req.query_value("format").value_or("json");
  if (format == "pddl") return api::text_response(200, fleet.plan_text(p));
  if (format != "json") throw ApiError(400, "bad_value", "'format' is json or pddl", "format");
  return api::json_response(200, plan_json(p));
}

std::int64_t plan_id(const Request& req) {
  const auto& s = req.param("id");
  std::int64_t id = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), id);
  if (ec != std::errc{} || p != s.data() + s.size()) throw ApiError(404, "not_found", "no plan '" + s + "'");
  return id;
}

RouteInfo info(Method m, std::string pattern, std::string summary, std::string tag, std::vector<int> statuses = {200},
               bool body = false, std::vector<api::QueryParam> query = {}) {
  RouteInfo r;
  r.method = m;
  r.pattern = std::move(pattern);
  r.summary = std::move(summary);
  r.tag = std::move(tag);
  r.statuses = std::move(statuses);
  r.json_body = body;
  r.query = std::move(query);
  return r;
}

/// The route with the component schemas (api/openapi/components.json) of its request and response bodies.
RouteInfo bodies(RouteInfo r, std::string request, std::string response) {
  r.request_schema = std::move(request);
  r.response_schema = std::move(response);
  return r;
}

}  // namespace

/// A request's id: in the X-Request-Id header of its answer and in the log lines written while it is handled
/// (LogScope's request_id). Unique within a run of fleetd: a random prefix chosen at start, then a count.
static std::string next_request_id() {
  static const auto prefix = [] {
    std::random_device rd;
    char buf[16];
    std::snprintf(buf, sizeof buf, "%08x", static_cast<unsigned>(rd()));
    return std::string(buf);
  }();
  static std::atomic<std::uint64_t> count{0};
  return prefix + "-" + std::to_string(++count);
}

/// The handler, run in a LogScope of a fresh request id that its answer carries (errors included: the
/// 500s are logged here, inside the scope, as the router would log them).
api::Handler with_request_id(api::Handler h) {
  return [h = std::move(h)](const Request& req) {
    auto id = next_request_id();
    LogScope scope(LogFields::of_request(id));
    Response r;
    try {
      r = h(req);
    } catch (...) {
      r = api::response_for(std::current_exception());
      if (r.status >= 500) {
        std::string what = "unknown exception";
        try {
          throw;
        } catch (const std::exception& e) {
          what = e.what();
        } catch (...) {}
        spdlog::error("500 on {} {}: {}", api::to_string(req.method), req.path, what);
      }
    }
    r.headers.emplace_back("X-Request-Id", id);
    return r;
  };
}

api::AsyncHandler with_request_id(api::AsyncHandler h) {
  return [h = std::move(h)](const Request& req, api::Respond respond) {
    auto id = next_request_id();
    LogScope scope(LogFields::of_request(id));
    h(req, [id, respond = std::move(respond)](Response r) {
      r.headers.emplace_back("X-Request-Id", id);
      respond(std::move(r));
    });
  };
}

void add_routes(api::Router& router, Fleet& fleet, api::Metrics& metrics) {
  auto ok = [](const json& j) { return api::json_response(200, j); };
  auto add = [&router](RouteInfo r, api::Handler h) { router.add(std::move(r), with_request_id(std::move(h))); };
  auto add_async = [&router](RouteInfo r, api::AsyncHandler h) {
    router.add_async(std::move(r), with_request_id(std::move(h)));
  };
  const std::string v1 = "/api/v1";

  // ---- operations
  add(bodies(info(Method::get, "/healthz", "Liveness and a short status", "operations"), "", "Health"),
      [&fleet, ok](const Request&) { return ok(api::to_json(fleet.health())); });
  {
    auto r = info(Method::get, "/metrics", "Prometheus metrics (text exposition format)", "operations");
    r.produces = "text/plain";
    add(r, [&metrics](const Request&) {
      return api::text_response(200, metrics.render(), "text/plain; version=0.0.4; charset=utf-8");
    });
  }
  add(info(Method::get, "/openapi.json", "This API as an OpenAPI 3 document", "operations"),
      [&router, ok](const Request&) { return ok(api::openapi_document(router, "fleetd", "1.2.0")); });

  // ---- world
  add(bodies(info(Method::get, v1 + "/world", "The whole world (docs/world-format.md)", "world"), "", "World"),
      [&fleet, ok](const Request&) { return ok(fleetd::json::world_to_json_value(fleet.world())); });
  add(bodies(info(Method::put, v1 + "/world", "Replace the world (import)", "world", {200, 409}, true), "World",
             "World"),
      [&fleet, ok](const Request& req) {
        core::WorldSpec spec;
        try {
          spec = fleetd::json::world_from_json(req.body);
        } catch (const fleetd::json::JsonError& e) {
          throw ApiError(400, e.code, e.what(), e.field);
        }
        fleet.replace_world(std::move(spec));
        return ok(fleetd::json::world_to_json_value(fleet.world()));
      });
  for (auto element_kind :
       {core::ElementKind::place, core::ElementKind::connection, core::ElementKind::robot, core::ElementKind::object}) {
    const std::string kind(core::plural(element_kind));
    const std::string base = v1 + "/world/" + kind;
    const std::string item = kind == "connections" ? base + "/{from}/{to}" : base + "/{name}";
    const std::string schema = kind == "places"        ? "Place"
                               : kind == "connections" ? "Connection"
                               : kind == "robots"      ? "WorldRobot"
                                                       : "WorldObject";
    const std::string list_schema = kind == "places"        ? "PlaceList"
                                    : kind == "connections" ? "ConnectionList"
                                    : kind == "robots"      ? "WorldRobotList"
                                                            : "WorldObjectList";
    auto name_of = [kind](const Request& req) {
      return kind == "connections" ? req.param("from") + "/" + req.param("to") : req.param("name");
    };
    add(bodies(info(Method::get, base, "List the world's " + kind, "world"), "", list_schema),
        [&fleet, ok, kind, element_kind](const Request&) {
          auto all = fleetd::json::world_to_json_value(fleet.elements(element_kind));
          return ok(json{{kind, all.contains(kind) ? all[kind] : json::array()}});
        });
    add(bodies(info(Method::post, base, "Add one of the world's " + kind, "world", {201, 409}, true), schema, schema),
        [&fleet, element_kind](const Request& req) {
          auto added = fleet.add_element(element_from_body(element_kind, api::parse_json_body(req)));
          return api::json_response(201, fleetd::json::element_to_json_value(added));
        });
    add(bodies(info(Method::get, item, "One of the world's " + kind, "world"), "", schema),
        [&fleet, ok, element_kind, name_of](const Request& req) {
          return ok(fleetd::json::element_to_json_value(fleet.element(element_kind, name_of(req))));
        });
    add(bodies(info(Method::patch, item, "Change one of the world's " + kind + " (JSON merge patch)", "world",
                    {200, 409}, true),
               schema + "Patch", schema),
        [&fleet, ok, element_kind, name_of](const Request& req) {
          auto patch = api::parse_json_body(req);
          if (!patch.is_object())
            throw ApiError(400, "wrong_type", "a patch is a JSON object (RFC 7386 merge patch)", "");
          // merged on the kernel, so that no other edit of the element comes between reading and writing it
          auto edited = fleet.edit_element(element_kind, name_of(req), [&](const core::WorldElement& now) {
            auto merged = fleetd::json::element_to_json_value(now);
            merged.merge_patch(patch);
            return element_from_body(element_kind, merged);
          });
          return ok(fleetd::json::element_to_json_value(edited));
        });
    add(info(Method::del, item, "Remove one of the world's " + kind, "world", {204, 409}),
        [&fleet, element_kind, name_of](const Request& req) {
          fleet.remove_element(element_kind, name_of(req));
          return api::text_response(204, "", "application/json");
        });
    if (kind == "places" || kind == "connections") {
      auto block = bodies(info(Method::post, item + "/block",
                               "Block it (closed for planning; re-plans the groups whose routes use it); optional body "
                               "{\"expires_in_s\": N}: it lifts by itself then",
                               "world", {200}, true),
                          "BlockRequest", schema);
      block.body_optional = true;
      add(block, [&fleet, ok, element_kind, name_of](const Request& req) {
        std::optional<double> expires;
        if (!req.body.empty()) {
          auto b = api::parse_json_body(req);
          if (!b.is_object()) throw ApiError(400, "wrong_type", "the body is a JSON object", "");
          for (const auto& [k, v] : b.items())
            if (k != "expires_in_s") throw ApiError(400, "unknown_field", "unknown field '" + k + "'", k);
          if (b.contains("expires_in_s")) {
            if (!b["expires_in_s"].is_number())
              throw ApiError(400, "wrong_type", "'expires_in_s' must be a number", "expires_in_s");
            expires = b["expires_in_s"].get<double>();
          }
        }
        return ok(fleetd::json::element_to_json_value(fleet.set_blocked(element_kind, name_of(req), true, expires)));
      });
      add(bodies(info(Method::post, item + "/unblock", "Unblock it", "world"), "", schema),
          [&fleet, ok, element_kind, name_of](const Request& req) {
            return ok(fleetd::json::element_to_json_value(fleet.set_blocked(element_kind, name_of(req), false)));
          });
    }
  }

  // ---- missions
  add_async(bodies(info(Method::post, v1 + "/missions", "Submit one mission or a batch (docs/mission-format.md)",
                        "missions", {201, 409}, true),
                   "MissionSubmission", "MissionsCreated"),
            // answered after the group commit that makes it durable (fleet.hpp, submit_async)
            [&fleet](const Request& req, const api::Respond& respond) {
              auto done = [respond](std::vector<storage::MissionRecord> records, const std::exception_ptr& error) {
                if (error) return respond(api::response_for(error));
                api::Response created;
                created.status = 201;
                created.body = "{\"missions\":[";
                for (std::size_t i = 0; i < records.size(); ++i) {
                  if (i) created.body += ',';
                  created.body += mission_text(records[i]);
                }
                created.body += "]}";
                respond(std::move(created));
              };
              core::MissionSubmission submission;
              try {
                submission = fleetd::json::submission_from_json(api::parse_json_body(req));
              } catch (const fleetd::json::JsonError& e) {
                throw ApiError(400, e.code, e.what(), e.field);
              }
              fleet.submit_async(std::move(submission), std::move(done), req.later);
            });
  add(bodies(info(Method::get, v1 + "/missions", "List missions, oldest first", "missions", {200}, false,
                  {{"status", "queued|planning|planned|executing|completed|failed|cancelled"},
                   {"robot", "the robot the mission names"},
                   {"type", "delivery|guidance|surveillance|patrol|charging|goto"},
                   {"limit", "page size, 1..1000 (100)", "integer"},
                   {"offset", "missions to skip (0)", "integer"}}),
             "", "MissionPage"),
      [&fleet, ok](const Request& req) {
        storage::MissionFilter f;
        if (auto s = req.query_value("status")) {
          if (!storage::is_mission_status(*s))
            throw ApiError(400, "bad_value", "unknown status '" + *s + "'", "status");
          f.status = *s;
        }
        if (auto r = req.query_value("robot")) f.robot = *r;
        if (auto t = req.query_value("type")) {
          f.type = core::mission_type_from_string(*t);
          if (!f.type) throw ApiError(400, "bad_value", "unknown mission type '" + *t + "'", "type");
        }
        auto limit = int_param(req, "limit", 100, 1, 1000);
        auto offset = int_param(req, "offset", 0, 0, std::numeric_limits<std::int32_t>::max());
        auto page = fleet.missions(f, limit, offset);
        json out = json::array();
        for (const auto& m : page.missions) out.push_back(mission_json(m, fleet.assigned_robot(m)));
        return ok({{"missions", out}, {"total", page.total}, {"limit", limit}, {"offset", offset}});
      });
  add(bodies(info(Method::get, v1 + "/missions/{id}", "One mission with its status", "missions"), "", "Mission"),
      [&fleet, ok](const Request& req) {
        const auto m = fleet.mission(req.param("id"));
        return ok(mission_json(m, fleet.assigned_robot(m)));
      });
  add(bodies(info(Method::post, v1 + "/missions/{id}/cancel", "Cancel a mission (re-plans the fleet if it was planned)",
                  "missions", {200, 409}),
             "", "Mission"),
      [&fleet, ok](const Request& req) {
        const auto m = fleet.cancel(req.param("id"));
        return ok(mission_json(m, fleet.assigned_robot(m)));
      });

  // ---- plans
  const std::vector<api::QueryParam> fmt = {{"format", "json (default) or pddl (the plan text)"}};
  add(bodies(info(Method::get, v1 + "/plans/current", "The current fleet plan", "plans", {200, 409}, false, fmt), "",
             "Plan"),
      [&fleet](const Request& req) { return plan_response(fleet, req, fleet.plan(std::nullopt)); });
  add(bodies(info(Method::get, v1 + "/plans", "Plan history, newest first", "plans", {200}, false,
                  {{"limit", "page size, 1..1000 (50)", "integer"}, {"offset", "plans to skip (0)", "integer"}}),
             "", "PlanPage"),
      [&fleet, ok](const Request& req) {
        auto limit = int_param(req, "limit", 50, 1, 1000);
        auto offset = int_param(req, "offset", 0, 0, std::numeric_limits<std::int32_t>::max());
        auto page = fleet.plans(limit, offset);
        json out = json::array();
        for (const auto& p : page.plans)
          out.push_back(plan_summary_json(p, [&fleet, &p] { return plan_execution(fleet.plan(p.id)); }));
        return ok({{"plans", out}, {"total", page.total}, {"limit", limit}, {"offset", offset}});
      });
  add(bodies(info(Method::post, v1 + "/plans/replan",
                  "Re-plan the fleet from the current state (docs/replanning.md); 202, coalesced with failures",
                  "plans", {202}),
             "", "ReplanRequested"),
      [&fleet](const Request&) { return api::json_response(202, api::to_json(fleet.request_replan())); });
  add(bodies(info(Method::get, v1 + "/plans/{id}", "One plan: groups, per-robot actions, statistics", "plans",
                  {200, 409}, false, fmt),
             "", "Plan"),
      [&fleet](const Request& req) { return plan_response(fleet, req, fleet.plan(plan_id(req))); });

  // ---- robots (runtime) and the fleet
  add(bodies(info(Method::get, v1 + "/robots", "Robots with status, place, current action, connection", "robots"), "",
             "RobotStateList"),
      [&fleet, ok](const Request&) { return ok(api::to_json(fleet.robots())); });
  add(bodies(info(Method::get, v1 + "/robots/{id}", "One robot", "robots"), "", "RobotState"),
      [&fleet, ok](const Request& req) { return ok(api::to_json(fleet.robot(req.param("id")))); });
  add(bodies(info(Method::post, v1 + "/robots/{id}/pause", "Pause a robot: nothing more is released to it", "robots"),
             "", "RobotState"),
      [&fleet, ok](const Request& req) { return ok(api::to_json(fleet.pause_robot(req.param("id"), true))); });
  add(bodies(info(Method::post, v1 + "/robots/{id}/resume", "Resume a paused robot", "robots"), "", "RobotState"),
      [&fleet, ok](const Request& req) { return ok(api::to_json(fleet.pause_robot(req.param("id"), false))); });
  add(bodies(info(Method::post, v1 + "/fleet/pause", "Emergency stop: robots are told to stop, nothing is released",
                  "robots"),
             "", "FleetPaused"),
      [&fleet, ok](const Request&) {
        return ok(json{{"paused", fleet.pause_fleet(true)}});
      });
  add(bodies(info(Method::post, v1 + "/fleet/resume", "Resume the fleet after an emergency stop", "robots"), "",
             "FleetPaused"),
      [&fleet, ok](const Request&) {
        return ok(json{{"paused", fleet.pause_fleet(false)}});
      });

  // ---- WebSockets
  router.add_websocket(
      info(Method::get, "/ws/robots/{robot_id}", "Robot session (docs/robot-protocol.md)", "websocket", {101, 404}),
      [&fleet](const Request& req) -> std::optional<Response> {
        const auto& name = req.param("robot_id");
        if (!fleet.has_robot(name)) return api::error_response(404, "not_found", "no robot '" + name + "'");
        return std::nullopt;
      },
      [&fleet](const Request& req, const std::shared_ptr<api::WsConnection>& c) {
        return fleet.open_robot(req.param("robot_id"), c);
      });
  router.add_websocket(
      bodies(info(Method::get, "/ws/events", "Operator event stream: a snapshot, then events", "websocket", {101, 400},
                  false, {{"kinds", "comma-separated event kinds (default: all)"}}),
             "", "OperatorMessage"),
      [](const Request& req) -> std::optional<Response> {
        try {
          Fleet::check_kinds(req.query_value("kinds").value_or(""));
        } catch (...) {
          return api::response_for(std::current_exception());
        }
        return std::nullopt;
      },
      [&fleet](const Request& req, std::shared_ptr<api::WsConnection> c) {
        return fleet.open_operator(req.query_value("kinds").value_or(""), std::move(c));
      });
}

}  // namespace fleetd::rest
