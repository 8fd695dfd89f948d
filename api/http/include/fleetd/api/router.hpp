// The route table of the REST API: method + path pattern ("/api/v1/missions/{id}") -> handler, with the
// documentation the OpenAPI document is generated from (so the two cannot drift apart). Dispatch gives
// 404 for an unknown path, 405 with Allow for a known path and a wrong method, 415 for a body that is not
// JSON, and turns exceptions into JSON errors (500 never carries the exception's text).
#pragma once

#include <fleetd/api/auth.hpp>
#include <fleetd/api/http.hpp>
#include <fleetd/api/websocket.hpp>

#include <exception>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace fleetd::api {

struct QueryParam {
  std::string name;
  std::string description;
  std::string type = "string";  // OpenAPI schema type
};

struct RouteInfo {
  Method method = Method::get;
  std::string pattern;  // "/api/v1/missions/{id}"
  std::string summary;
  std::string tag;
  bool json_body = false;             // expects a JSON request body
  std::vector<int> statuses = {200};  // documented responses (errors common to all routes are added)
  std::vector<QueryParam> query;
  bool websocket = false;  // an upgrade route (GET only)
  std::string produces = "application/json";
  // component schemas (api/openapi/components.json) of the bodies, by name: "" is a bare object
  std::string request_schema;
  std::string response_schema;
  bool body_optional = false;  // the JSON body may be left out (block's {"expires_in_s"})
};

using Handler = std::function<Response(const Request&)>;
/// Answers a request once, from any thread (see AsyncHandler).
using Respond = std::function<void(Response)>;
/// A handler that answers later: it must call `respond` exactly once (later calls are ignored), from any
/// thread. An exception it throws before answering becomes the error response, as for a Handler. Used where
/// the answer waits for something shared, such as the group commit of mission submissions.
using AsyncHandler = std::function<void(const Request&, Respond respond)>;
/// WebSocket route: `check` may refuse the upgrade with a response (e.g. 404 unknown robot); `open` is
/// called once the handshake is done and returns the session callbacks.
using WsCheck = std::function<std::optional<Response>(const Request&)>;
using WsOpen = std::function<WsHandlers(const Request&, std::shared_ptr<WsConnection>)>;

class Router {
 public:
  Router& add(RouteInfo info, Handler handler);
  Router& add_async(RouteInfo info, AsyncHandler handler);
  Router& add_websocket(RouteInfo info, WsCheck check, WsOpen open);

  struct Result {
    Response response;
    std::string route;  // the matched pattern, "unmatched" otherwise (a bounded label for metrics)
  };
  /// Fills req.params and runs the handler. Never throws. For an asynchronous route it waits for the answer,
  /// which must then come from another thread.
  [[nodiscard]] Result dispatch(Request& req) const;
  /// Runs a job on another thread (a server's handler pool).
  using Offload = std::function<void(std::function<void()>)>;
  /// The same, without waiting: `done` gets the result exactly once, on this thread for a synchronous route,
  /// on the answering thread for an asynchronous one. `req` must stay alive until then. With `offload`, a
  /// matched route's handler runs through it (a synchronous handler may block on shared state: the calling
  /// I/O thread does not wait for it); what the router refuses by itself (404, 405, 401...) is answered here.
  void dispatch_async(Request& req, std::function<void(Result)> done, const Offload& offload = {}) const;

  struct WsMatch {
    const WsCheck* check = nullptr;
    const WsOpen* open = nullptr;
    std::string route;
  };
  /// The WebSocket route for req.path (filling req.params), if any.
  [[nodiscard]] std::optional<WsMatch> match_websocket(Request& req) const;

  [[nodiscard]] std::vector<RouteInfo> routes() const;

  /// The browser origins ("https://ops.example:8443") whose pages may use the API: they get CORS headers and
  /// preflight answers, and their mutations and WebSocket upgrades are admitted. A request with another
  /// Origin is refused 403 origin_not_allowed when it changes something or upgrades; one without Origin (not
  /// a browser) is not affected. Set before serving.
  void set_allowed_origins(std::vector<std::string> origins) { origins_ = std::move(origins); }

  /// Turns authentication on: every route but /healthz needs a bearer token from `tokens` whose role covers
  /// the route's (needed_role). Null (the default) serves everyone. Set before serving; `tokens` outlives it.
  void set_tokens(const TokenStore* tokens) { tokens_ = tokens; }
  /// The role a request needs, by route pattern and method (docs/security.md): none for /healthz; robot for
  /// /ws/robots/{robot_id} (and only that robot's token); admin for the world's edits (not block/unblock) and
  /// tokens; viewer for other reads and the event stream; operator for the other mutations.
  [[nodiscard]] static std::optional<Role> needed_role(Method method, std::string_view pattern);
  [[nodiscard]] bool origin_allowed(std::string_view origin) const;
  /// The refusal of a WebSocket upgrade on `route` (Origin not allowed), if any.
  [[nodiscard]] std::optional<Response> admit_upgrade(const Request& req, const std::string& route) const;

  /// Called with the exception text of a 500 (the response itself says only "internal error").
  void on_internal_error(std::function<void(const Request&, std::string_view)> f) { internal_error_ = std::move(f); }

  /// Matches `path` against `pattern`; returns the captured parameters.
  [[nodiscard]] static std::optional<std::map<std::string, std::string>> match(std::string_view pattern,
                                                                               std::string_view path);

 private:
  struct Entry {
    RouteInfo info;
    Handler handler;
    WsCheck check;
    WsOpen open;
    AsyncHandler async;
    std::vector<std::string> segments;  // of the pattern, split once when the route is added
    std::size_t literals = 0;           // segments that are not {parameters}
  };
  Router& add_entry(Entry e);
  /// Runs a resolved entry's handler; `done` as dispatch_async's.
  void run(Request& req, const Entry& entry, std::function<void(Result)> done) const;
  /// The entry for req (params filled in), or none with the error result in `refused`.
  const Entry* resolve(Request& req, Result& refused) const;
  [[nodiscard]] Response error_for(const Request& req, const std::exception_ptr& e) const;
  /// 401 without a valid token, 403 when its role does not cover the route's; none when admitted.
  [[nodiscard]] std::optional<Response> authorize(const Request& req, Method method, const std::string& pattern) const;
  /// CORS headers for an allowed Origin (none otherwise).
  void decorate(const Request& req, Response& r) const;
  std::vector<Entry> entries_;
  std::function<void(const Request&, std::string_view)> internal_error_;
  std::vector<std::string> origins_;
  const TokenStore* tokens_ = nullptr;
};

}  // namespace fleetd::api
