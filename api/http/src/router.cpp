#include <fleetd/api/router.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <future>
#include <set>

namespace fleetd::api {

namespace {

std::vector<std::string_view> segments(std::string_view path) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < path.size()) {
    if (path[i] == '/') {
      ++i;
      continue;
    }
    auto j = path.find('/', i);
    if (j == std::string_view::npos) j = path.size();
    out.push_back(path.substr(i, j - i));
    i = j;
  }
  return out;
}

bool is_param(std::string_view seg) { return seg.size() > 2 && seg.front() == '{' && seg.back() == '}'; }

std::size_t literal_count(std::string_view pattern) {
  auto segs = segments(pattern);
  return static_cast<std::size_t>(std::count_if(segs.begin(), segs.end(), [](auto s) { return !is_param(s); }));
}

bool wants_body(Method m) { return m == Method::post || m == Method::put || m == Method::patch; }
bool mutates(Method m) { return wants_body(m) || m == Method::del; }

Response origin_refused(const Request& req) {
  return error_response(403, "origin_not_allowed",
                        "requests from pages of origin '" + req.origin + "' are not allowed (allowed_origins)",
                        "Origin");
}

}  // namespace

std::optional<std::map<std::string, std::string>> Router::match(std::string_view pattern, std::string_view path) {
  auto ps = segments(pattern);
  auto xs = segments(path);
  if (ps.size() != xs.size()) return std::nullopt;
  std::map<std::string, std::string> params;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (is_param(ps[i])) {
      // matched on the raw segment, decoded after: "corridor101%2Fblock" is one parameter, not two segments
      params.emplace(std::string(ps[i].substr(1, ps[i].size() - 2)), percent_decode(xs[i]));
    } else if (ps[i] != xs[i]) {
      return std::nullopt;
    }
  }
  return params;
}

bool Router::origin_allowed(std::string_view origin) const {
  return std::find(origins_.begin(), origins_.end(), origin) != origins_.end();
}

std::optional<Response> Router::admit_upgrade(const Request& req, const std::string& route) const {
  // a page of any site can open a WebSocket to fleetd (browsers do not apply CORS to upgrades): only the
  // allowed ones may
  if (!req.origin.empty() && !origin_allowed(req.origin)) return origin_refused(req);
  return authorize(req, Method::get, route);
}

std::optional<Role> Router::needed_role(Method method, std::string_view pattern) {
  auto starts = [&](std::string_view p) { return pattern.substr(0, p.size()) == p; };
  auto ends = [&](std::string_view s) {
    return pattern.size() >= s.size() && pattern.substr(pattern.size() - s.size()) == s;
  };
  if (pattern == "/healthz") return std::nullopt;  // liveness probes carry no secrets
  if (starts("/ws/robots/")) return Role::robot;
  if (starts("/api/v1/tokens")) return Role::admin;
  const bool read = method == Method::get || method == Method::head;
  if (starts("/api/v1/world") && !read && !ends("/block") && !ends("/unblock")) return Role::admin;
  return read ? Role::viewer : Role::operator_;
}

std::optional<Response> Router::authorize(const Request& req, Method method, const std::string& pattern) const {
  if (!tokens_) return std::nullopt;
  const auto need = needed_role(method, pattern);
  if (!need) return std::nullopt;
  auto unauthorized = [](const std::string& message) {
    auto r = error_response(401, "unauthorized", message, "Authorization");
    r.headers.emplace_back("WWW-Authenticate", "Bearer");
    return r;
  };
  const auto token = bearer_token(req.authorization);
  if (token.empty())
    return unauthorized(std::string(to_string(req.method)) + " " + pattern +
                        " needs a token (Authorization: Bearer ...)");
  const auto who = tokens_->authenticate(token);
  if (!who) return unauthorized("the token is not valid (unknown or revoked)");
  if (*need == Role::robot) {
    const auto& robot = req.param("robot_id");
    if (who->role != Role::robot)
      return error_response(403, "forbidden",
                            "only a robot's own token opens its session; '" + who->name + "' is not a robot token",
                            "Authorization");
    if (who->robot != robot)
      return error_response(403, "forbidden",
                            "this token is robot '" + who->robot + "''s; it cannot connect as '" + robot + "'",
                            "Authorization");
    return std::nullopt;
  }
  if (!role_covers(who->role, *need))
    return error_response(403, "forbidden",
                          std::string(who->role == Role::viewer ? "a " : "an ") + std::string(to_string(who->role)) +
                              " token may not " + std::string(to_string(req.method)) + " " + pattern + " (needs " +
                              std::string(to_string(*need)) + ")",
                          "Authorization");
  return std::nullopt;
}

void Router::decorate(const Request& req, Response& r) const {
  if (req.origin.empty() || !origin_allowed(req.origin)) return;
  r.headers.emplace_back("Access-Control-Allow-Origin", req.origin);
  r.headers.emplace_back("Vary", "Origin");
}

Router& Router::add_entry(Entry e) {
  for (auto seg : segments(e.info.pattern)) e.segments.emplace_back(seg);
  e.literals = literal_count(e.info.pattern);
  entries_.push_back(std::move(e));
  return *this;
}

Router& Router::add(RouteInfo info, Handler handler) {
  return add_entry({std::move(info), std::move(handler), {}, {}, {}, {}, 0});
}

Router& Router::add_async(RouteInfo info, AsyncHandler handler) {
  return add_entry({std::move(info), {}, {}, {}, std::move(handler), {}, 0});
}

Router& Router::add_websocket(RouteInfo info, WsCheck check, WsOpen open) {
  info.websocket = true;
  info.method = Method::get;
  return add_entry({std::move(info), {}, std::move(check), std::move(open), {}, {}, 0});
}

std::vector<RouteInfo> Router::routes() const {
  std::vector<RouteInfo> out;
  for (const auto& e : entries_) out.push_back(e.info);
  return out;
}

std::optional<Router::WsMatch> Router::match_websocket(Request& req) const {
  for (const auto& e : entries_) {
    if (!e.info.websocket) continue;
    if (auto p = match(e.info.pattern, req.path)) {
      req.params = std::move(*p);
      return WsMatch{&e.check, &e.open, e.info.pattern};
    }
  }
  return std::nullopt;
}

const Router::Entry* Router::resolve(Request& req, Result& refused) const {
  // the most specific pattern wins ("/plans/current" over "/plans/{id}"), then the method is checked
  const auto path = segments(req.path);  // once; the patterns were split when added
  auto matches = [&path](const Entry& e) {
    if (e.segments.size() != path.size()) return false;
    for (std::size_t i = 0; i < path.size(); ++i)
      if (!is_param(e.segments[i]) && e.segments[i] != path[i]) return false;
    return true;
  };
  const std::string* best = nullptr;
  std::size_t best_literals = 0;
  for (const auto& e : entries_) {
    if (!matches(e)) continue;
    if (!best || e.literals > best_literals) {
      best = &e.info.pattern;
      best_literals = e.literals;
    }
  }
  if (!best) {
    refused = {error_response(404, "not_found", "no route for " + req.path), "unmatched"};
    return nullptr;
  }

  if (req.method == Method::options) {
    // a CORS preflight: answered for the allowed origins only
    std::string allowed;
    for (const auto& e : entries_)
      if (e.info.pattern == *best && !e.info.websocket)
        allowed += (allowed.empty() ? "" : ", ") + std::string(to_string(e.info.method));
    if (req.origin.empty() || !origin_allowed(req.origin)) {
      refused = {req.origin.empty()
                     ? error_response(405, "method_not_allowed", "OPTIONS is a CORS preflight; send an Origin")
                     : origin_refused(req),
                 *best};
      return nullptr;
    }
    Response r;
    r.status = 204;
    r.headers = {{"Access-Control-Allow-Methods", allowed},
                 {"Access-Control-Allow-Headers", "Authorization, Content-Type"},
                 {"Access-Control-Max-Age", "600"}};
    refused = {std::move(r), *best};
    return nullptr;
  }
  if (mutates(req.method) && !req.origin.empty() && !origin_allowed(req.origin)) {
    refused = {origin_refused(req), *best};
    return nullptr;
  }

  const Entry* entry = nullptr;
  std::set<std::string> allow;
  for (const auto& e : entries_) {
    if (e.info.pattern != *best) continue;
    allow.insert(std::string(to_string(e.info.method)));
    if (e.info.method == req.method ||
        (req.method == Method::head && e.info.method == Method::get && !e.info.websocket))
      if (!entry || e.info.method == req.method) entry = &e;
  }
  if (!entry || (entry->info.websocket)) {
    if (entry && entry->info.websocket) {
      auto r = error_response(426, "upgrade_required", "this route takes a WebSocket upgrade");
      r.headers.emplace_back("Upgrade", "websocket");  // RFC 9110 15.5.22: a 426 names the protocol to switch to
      r.headers.emplace_back("Connection", "Upgrade");
      refused = {std::move(r), *best};
      return nullptr;
    }
    std::string allowed;
    for (const auto& a : allow) allowed += (allowed.empty() ? "" : ", ") + a;
    auto r = error_response(
        405, "method_not_allowed",
        std::string(to_string(req.method)) + " is not allowed on " + *best + " (allowed: " + allowed + ")");
    r.headers.emplace_back("Allow", allowed);
    refused = {std::move(r), *best};
    return nullptr;
  }
  req.params = *match(entry->info.pattern, req.path);
  if (auto no = authorize(req, entry->info.method, entry->info.pattern)) {
    refused = {std::move(*no), *best};
    return nullptr;
  }

  // no form posts: a mutation's body, or its declared type, is JSON (a cross-site form can send neither)
  // (PATCH is a JSON merge patch, RFC 7396: its own media type is JSON too)
  const bool json_type = req.content_type == "application/json" ||
                         (req.method == Method::patch && req.content_type == "application/merge-patch+json");
  if (mutates(req.method) && (!req.body.empty() || !req.content_type.empty()) && !json_type) {
    refused = {error_response(415, "unsupported_media_type",
                              "the body must be application/json, got '" +
                                  (req.content_type.empty() ? std::string("none") : req.content_type) + "'",
                              "Content-Type"),
               *best};
    return nullptr;
  }
  return entry;
}

Response Router::error_for(const Request& req, const std::exception_ptr& e) const {
  if (internal_error_) {
    try {
      std::rethrow_exception(e);
    } catch (const ApiError&) {
    } catch (const nlohmann::json::exception&) {
    } catch (const core::DomainError& d) {  // the caller's or the state's: not a bug, unless it says so
      if (d.kind() == core::ErrorKind::internal) internal_error_(req, d.what());
    } catch (const std::exception& x) {
      internal_error_(req, x.what());
    } catch (...) {
      internal_error_(req, "unknown exception");
    }
  }
  return response_for(e);
}

Router::Result Router::dispatch(Request& req) const {
  std::promise<Result> answer;
  auto future = answer.get_future();
  dispatch_async(req, [&answer](Result r) { answer.set_value(std::move(r)); });
  return future.get();
}

void Router::dispatch_async(Request& req, std::function<void(Result)> done, const Offload& offload) const {
  Result refused;
  const Entry* entry = resolve(req, refused);
  if (!entry) {
    decorate(req, refused.response);
    return done(std::move(refused));
  }
  if (offload)
    return offload([this, &req, entry, done = std::move(done)]() mutable { run(req, *entry, std::move(done)); });
  run(req, *entry, std::move(done));
}

void Router::run(Request& req, const Entry& entry, std::function<void(Result)> done) const {
  if (!entry.async) {
    Result out;
    try {
      auto r = entry.handler(req);
      if (req.method == Method::head) r.body.clear();
      out = {std::move(r), entry.info.pattern};
    } catch (...) {
      out = {error_for(req, std::current_exception()), entry.info.pattern};
    }
    decorate(req, out.response);
    return done(std::move(out));
  }
  struct Once {
    std::atomic<bool> answered{false};
    std::function<void(Result)> done;
    std::string route;
    bool head = false;
    std::vector<std::pair<std::string, std::string>> cors;
  };
  auto once = std::make_shared<Once>();
  once->done = std::move(done);
  once->route = entry.info.pattern;
  once->head = req.method == Method::head;
  {
    Response probe;
    decorate(req, probe);
    once->cors = std::move(probe.headers);
  }
  auto respond = [once](Response r) {
    if (once->answered.exchange(true)) return;
    if (once->head) r.body.clear();
    for (auto& h : once->cors) r.headers.push_back(h);
    once->done({std::move(r), once->route});
  };
  try {
    entry.async(req, respond);
  } catch (...) {
    respond(error_for(req, std::current_exception()));
  }
}

}  // namespace fleetd::api
