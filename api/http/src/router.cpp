#include <fleetd/api/router.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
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

}  // namespace

std::optional<std::map<std::string, std::string>> Router::match(std::string_view pattern, std::string_view path) {
  auto ps = segments(pattern);
  auto xs = segments(path);
  if (ps.size() != xs.size()) return std::nullopt;
  std::map<std::string, std::string> params;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (is_param(ps[i])) {
      params.emplace(std::string(ps[i].substr(1, ps[i].size() - 2)), std::string(xs[i]));
    } else if (ps[i] != xs[i]) {
      return std::nullopt;
    }
  }
  return params;
}

Router& Router::add(RouteInfo info, Handler handler) {
  entries_.push_back({std::move(info), std::move(handler), {}, {}});
  return *this;
}

Router& Router::add_websocket(RouteInfo info, WsCheck check, WsOpen open) {
  info.websocket = true;
  info.method = Method::get;
  entries_.push_back({std::move(info), {}, std::move(check), std::move(open)});
  return *this;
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

Router::Result Router::dispatch(Request& req) const {
  // the most specific pattern wins ("/plans/current" over "/plans/{id}"), then the method is checked
  const std::string* best = nullptr;
  std::size_t best_literals = 0;
  for (const auto& e : entries_) {
    if (!match(e.info.pattern, req.path)) continue;
    auto lit = literal_count(e.info.pattern);
    if (!best || lit > best_literals) {
      best = &e.info.pattern;
      best_literals = lit;
    }
  }
  if (!best) return {error_response(404, "not_found", "no route for " + req.path), "unmatched"};

  const Entry* entry = nullptr;
  std::set<std::string> allow;
  for (const auto& e : entries_) {
    if (e.info.pattern != *best) continue;
    allow.insert(std::string(to_string(e.info.method)));
    if (e.info.method == req.method || (req.method == Method::head && e.info.method == Method::get && !e.info.websocket))
      if (!entry || e.info.method == req.method) entry = &e;
  }
  if (!entry || (entry->info.websocket)) {
    if (entry && entry->info.websocket) {
      return {error_response(426, "upgrade_required", "this route takes a WebSocket upgrade"), *best};
    }
    std::string allowed;
    for (const auto& a : allow) allowed += (allowed.empty() ? "" : ", ") + a;
    auto r = error_response(405, "method_not_allowed",
                            std::string(to_string(req.method)) + " is not allowed on " + *best + " (allowed: " + allowed + ")");
    r.headers.emplace_back("Allow", allowed);
    return {std::move(r), *best};
  }
  req.params = *match(entry->info.pattern, req.path);

  if (entry->info.json_body && wants_body(req.method) && !req.body.empty() && req.content_type != "application/json")
    return {error_response(415, "unsupported_media_type",
                           "the body must be application/json, got '" +
                               (req.content_type.empty() ? std::string("none") : req.content_type) + "'",
                           "Content-Type"),
            *best};

  try {
    auto r = entry->handler(req);
    if (req.method == Method::head) r.body.clear();
    return {std::move(r), *best};
  } catch (const ApiError& e) {
    return {e.response(), *best};
  } catch (const nlohmann::json::exception& e) {
    // a handler read a field with the wrong type: the client's fault, and the text names the type
    return {error_response(400, "bad_field", e.what()), *best};
  } catch (const std::exception& e) {
    if (internal_error_) internal_error_(req, e.what());
    return {error_response(500, "internal", "internal error"), *best};
  } catch (...) {
    if (internal_error_) internal_error_(req, "unknown exception");
    return {error_response(500, "internal", "internal error"), *best};
  }
}

}  // namespace fleetd::api
