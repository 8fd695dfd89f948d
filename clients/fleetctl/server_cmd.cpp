// fleetctl against a running fleetd (--server URL or $FLEETD_URL): world export/import, missions, plans,
// robots, block/unblock, re-plan, the event stream. Blocking clients from fleetd_api; every call is bounded.
#include "commands.hpp"

#include <common/server_url.hpp>
#include <fleetd/api/http_client.hpp>
#include <fleetd/json/error.hpp>
#include <fleetd/json/world_json.hpp>

#include <boost/system/system_error.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <cstdlib>
#include <map>
#include <set>
#include <sstream>
#include <thread>

namespace fleetctl {

namespace {

using nlohmann::json;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

/// Ends a command with an exit code after printing `message` to stderr.
struct Failed : std::runtime_error {
  int code;
  Failed(int c, const std::string& m) : std::runtime_error(m), code(c) {}
};

std::string lower_first(std::string s) {
  if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

std::string reason_of(const std::exception& e) {
  if (const auto* se = dynamic_cast<const boost::system::system_error*>(&e)) return lower_first(se->code().message());
  std::string w = e.what();
  // fleetd_api's messages: "http read: end of stream", "websocket handshake: ..."
  return lower_first(w);
}

std::string url_encode(const std::string& s) {
  std::string out;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~') {
      out += static_cast<char>(c);
    } else {
      char b[4];
      std::snprintf(b, sizeof b, "%%%02X", c);
      out += b;
    }
  }
  return out;
}

/// One keep-alive connection to fleetd, opened on first use.
class Server {
 public:
  explicit Server(const std::string& flag, std::string token = {}, const std::string& cacert = {},
                  bool insecure = false)
      : token_(std::move(token)) {
    if (token_.empty())
      if (const char* t = std::getenv("FLEETD_TOKEN")) token_ = t;
    try {
      url_ = fleetd::clients::parse_server_url(fleetd::clients::server_from_env(flag));
    } catch (const std::invalid_argument& e) {
      throw Failed(input_error, std::string("--server: ") + e.what());
    }
    // https:// (docs/security.md): the server's certificate is checked unless --tls-insecure
    tls_.enabled = url_.tls;
    tls_.ca_file = fleetd::clients::from_env(cacert, "FLEETD_CACERT");
    tls_.insecure = insecure;
    if (insecure && url_.tls) std::cerr << "fleetctl: --tls-insecure: fleetd's certificate is not checked\n";
  }
  [[nodiscard]] const fleetd::clients::ServerUrl& url() const { return url_; }
  [[nodiscard]] const fleetd::api::ClientTls& tls() const { return tls_; }
  /// Headers for a WebSocket upgrade: the token, if any.
  [[nodiscard]] std::map<std::string, std::string> ws_headers() const {
    if (token_.empty()) return {};
    return {{"Authorization", "Bearer " + token_}};
  }

  /// Any answer; throws Failed(unreachable) when fleetd cannot be reached or drops the connection.
  fleetd::api::ClientResponse call(const std::string& method, const std::string& target, const std::string& body = {},
                                   const std::string& content_type = "application/json") {
    if (!http_) {
      try {
        http_ = std::make_unique<fleetd::api::HttpClient>(url_.host, url_.port, 15s, tls_);
        if (!token_.empty()) http_->set_header("Authorization", "Bearer " + token_);
      } catch (const std::exception& e) {
        throw Failed(unreachable, "cannot reach fleetd at " + url_.text + ": " + reason_of(e));
      }
    }
    try {
      return http_->request(method, target, body,
                            body.empty() && method != "PUT" && method != "POST" ? "" : content_type);
    } catch (const std::exception& e) {
      http_.reset();
      throw Failed(unreachable, "lost the connection to fleetd at " + url_.text + " (" + method + " " + target +
                                    "): " + reason_of(e));
    }
  }
  /// A 2xx answer, else Failed with the server's error (exit 2 for 4xx, 1 for 5xx).
  fleetd::api::ClientResponse ok(const std::string& method, const std::string& target, const std::string& body = {}) {
    auto r = call(method, target, body);
    if (r.status / 100 != 2)
      throw Failed(r.status / 100 == 4 ? input_error : internal_error, describe_error(method, target, r));
    return r;
  }
  json get_json(const std::string& target) { return parse(ok("GET", target), target); }
  json send_json(const std::string& method, const std::string& target, const std::string& body = {}) {
    auto r = ok(method, target, body);
    if (r.body.empty()) return json::object();
    return parse(r, target);
  }

  static std::string describe_error(const std::string& method, const std::string& target,
                                    const fleetd::api::ClientResponse& r) {
    std::ostringstream out;
    out << "fleetd answered " << r.status << " to " << method << " " << target;
    try {
      auto e = json::parse(r.body).at("error");
      out << ": " << e.value("code", "?") << ": " << e.value("message", "");
      if (e.contains("field") && e["field"].is_string() && !e["field"].get<std::string>().empty())
        out << "\n  field: " << e["field"].get<std::string>();
    } catch (const std::exception&) {
      if (!r.body.empty()) out << ": " << r.body.substr(0, 300);
    }
    return out.str();
  }

 private:
  static json parse(const fleetd::api::ClientResponse& r, const std::string& target) {
    try {
      return json::parse(r.body);
    } catch (const json::parse_error&) {
      throw Failed(internal_error, "fleetd's answer to " + target + " is not JSON");
    }
  }
  fleetd::clients::ServerUrl url_;
  fleetd::api::ClientTls tls_;
  std::string token_;
  std::unique_ptr<fleetd::api::HttpClient> http_;
};

/// Runs a command body; maps Failed and JSON errors to exit codes and messages.
template <class F>
int guarded(F&& body) {
  try {
    return body();
  } catch (const Failed& f) {
    std::cerr << "error: " << f.what() << "\n";
    return f.code;
  } catch (const fleetd::json::JsonError& e) {
    return report_input_error(e);
  }
}

std::string str(const json& j, const char* key, const std::string& def = "") {
  auto it = j.find(key);
  if (it == j.end() || it->is_null()) return def;
  return it->is_string() ? it->get<std::string>() : it->dump();
}

std::string seconds(double ms) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3f", ms / 1000.0);
  return b;
}

std::string pad(const std::string& s, std::size_t w) {
  return s.size() >= w ? s + " " : s + std::string(w - s.size(), ' ');
}

std::string clock_text(std::int64_t at_ms) {
  std::time_t t = static_cast<std::time_t>(at_ms / 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[40];
  std::strftime(b, sizeof b, "%H:%M:%S", &tm);
  char out[48];
  std::snprintf(out, sizeof out, "%s.%03d", b, static_cast<int>(at_ms % 1000));
  return out;
}

/// Every mission matching `query` (all pages).
std::vector<json> all_missions(Server& s, const std::string& query) {
  std::vector<json> out;
  std::int64_t offset = 0;
  for (;;) {
    auto j = s.get_json("/api/v1/missions?limit=1000&offset=" + std::to_string(offset) + query);
    const auto& ms = j.at("missions");
    for (const auto& m : ms) out.push_back(m);
    offset += static_cast<std::int64_t>(ms.size());
    if (ms.empty() || offset >= j.value("total", std::int64_t{0})) break;
  }
  return out;
}

bool terminal(const std::string& st) { return st == "completed" || st == "failed" || st == "cancelled"; }

std::string args_text(const json& a) {
  std::string out;
  if (a.contains("args")) {
    const auto& g = a["args"];
    if (g.contains("from") && g.contains("to"))
      out = str(g, "from") + " -> " + str(g, "to");
    else if (g.contains("place"))
      out = str(g, "place");
    if (g.contains("object")) out += " [" + str(g, "object") + "]";
  } else {
    if (a.contains("from") && a.contains("place"))
      out = str(a, "from") + " -> " + str(a, "place");
    else if (a.contains("place"))
      out = str(a, "place");
    if (a.contains("object")) out += " [" + str(a, "object") + "]";
  }
  return out;
}

// ---------------------------------------------------------------- commands
int world_export(Server& s, const std::string& out) {
  auto r = s.ok("GET", "/api/v1/world");
  auto spec = fleetd::json::world_from_json(r.body);  // the file format, one element per line
  auto text = fleetd::json::world_to_json(spec);
  if (out.empty()) {
    std::cout << text;
    return ok;
  }
  std::ofstream f(out, std::ios::binary | std::ios::trunc);
  if (!(f << text)) throw Failed(input_error, "cannot write " + out);
  std::cerr << "wrote " << out << " (world '" << spec.name << "', " << spec.places.size() << " places, "
            << spec.robots.size() << " robots)\n";
  return ok;
}

int world_import(Server& s, const std::string& file) {
  auto text = fleetd::json::read_text_file(file);
  auto spec = fleetd::json::world_from_json(text);  // refuse a bad file here, with its path and rule
  auto j = s.send_json("PUT", "/api/v1/world", text);
  std::cout << "imported world '" << str(j, "name", spec.name) << "': " << spec.places.size() << " places, "
            << spec.connections.size() << " connections, " << spec.robots.size() << " robots, " << spec.objects.size()
            << " objects\n";
  return ok;
}

struct MissionFlags {
  std::string file, type, id, robot, object, target, from, to, place, places;
  std::optional<int> priority, rounds;
  std::optional<double> duration_s;
  bool watch = false;  // then follow what was submitted until it is done (mission watch)
  double watch_timeout_s = 0;
};

int mission_watch(Server& s, const std::vector<std::string>& ids, double interval_s, double timeout_s);

int mission_submit(Server& s, const MissionFlags& f) {
  std::string body;
  if (!f.file.empty()) {
    if (!f.type.empty()) throw Failed(input_error, "give a mission FILE or --type with its fields, not both");
    body = fleetd::json::read_text_file(f.file);
  } else {
    if (f.type.empty()) throw Failed(input_error, "give a mission FILE, or --type and its fields (see --help)");
    json m = {{"type", f.type}};
    auto put = [&](const char* k, const std::string& v) {
      if (!v.empty()) m[k] = v;
    };
    put("id", f.id);
    put("robot", f.robot);
    put("object", f.object);
    put("target", f.target);
    put("from", f.from);
    put("to", f.to);
    put("place", f.place);
    if (!f.places.empty()) {
      json ps = json::array();
      std::stringstream ss(f.places);
      for (std::string p; std::getline(ss, p, ',');)
        if (!p.empty()) ps.push_back(p);
      m["places"] = ps;
    }
    if (f.priority) m["priority"] = *f.priority;
    if (f.rounds) m["rounds"] = *f.rounds;
    if (f.duration_s) m["duration_s"] = *f.duration_s;
    body = m.dump();
  }
  auto j = s.send_json("POST", "/api/v1/missions", body);
  std::vector<std::string> ids;
  for (const auto& m : j.value("missions", json::array())) {
    std::cout << str(m, "id") << " " << str(m, "status") << " (" << str(m, "type") << ")\n";
    ids.push_back(str(m, "id"));
  }
  if (!f.watch || ids.empty()) return ok;
  std::cout.flush();
  return mission_watch(s, ids, 0.5, f.watch_timeout_s);
}

void mission_table(const std::vector<json>& ms) {
  std::cout << pad("ID", 22) << pad("TYPE", 13) << pad("ROBOT", 10) << pad("PRIO", 5) << pad("STATUS", 11)
            << "REASON\n";
  for (const auto& m : ms)
    // the robot its plan gave it; before that, the one it asks for
    std::cout << pad(str(m, "id"), 22) << pad(str(m, "type"), 13)
              << pad(str(m, "assigned_robot", str(m, "robot", "-")), 10) << pad(str(m, "priority", "0"), 5)
              << pad(str(m, "status"), 11) << str(m, "reason") << "\n";
}

int mission_list(Server& s, const std::string& status, const std::string& robot, const std::string& type,
                 bool as_json) {
  std::string q;
  if (!status.empty()) q += "&status=" + url_encode(status);
  if (!robot.empty()) q += "&robot=" + url_encode(robot);
  if (!type.empty()) q += "&type=" + url_encode(type);
  auto ms = all_missions(s, q);
  if (as_json) {
    std::cout << json(ms).dump(2) << "\n";
    return ok;
  }
  mission_table(ms);
  std::cout << ms.size() << " mission(s)\n";
  return ok;
}

int mission_show(Server& s, const std::string& id) {
  std::cout << s.get_json("/api/v1/missions/" + url_encode(id)).dump(2) << "\n";
  return ok;
}

int mission_cancel(Server& s, const std::string& id) {
  auto j = s.send_json("POST", "/api/v1/missions/" + url_encode(id) + "/cancel");
  std::cout << str(j, "id", id) << " " << str(j, "status") << "\n";
  return ok;
}

/// Watches the missions `ids` (none given: those not yet done when the watch starts, and those submitted
/// after it), printing each status change, until all of them are done. Names each mission that did not
/// complete, with its reason. Exit: 0 all completed, 3 some failed or were cancelled, 6 on --timeout.
int mission_watch(Server& s, const std::vector<std::string>& ids, double interval_s, double timeout_s) {
  std::map<std::string, std::string> seen;
  std::set<std::string> watched(ids.begin(), ids.end());
  std::set<std::string> ignored;  // done before an id-less watch started
  bool first = true;
  const auto end = Clock::now() + std::chrono::milliseconds(static_cast<std::int64_t>(timeout_s * 1000));
  for (;;) {
    std::vector<json> ms;
    if (!ids.empty()) {
      for (const auto& id : ids) ms.push_back(s.get_json("/api/v1/missions/" + url_encode(id)));
    } else {
      for (auto& m : all_missions(s, "")) {
        const auto id = str(m, "id");
        if (first && terminal(str(m, "status"))) ignored.insert(id);
        if (!ignored.count(id)) ms.push_back(std::move(m));
      }
    }
    if (first && ids.empty() && ms.empty()) {
      std::cout << "no mission is open\n";
      return ok;
    }
    first = false;
    std::size_t done = 0, completed = 0;
    std::vector<std::string> not_completed;
    for (const auto& m : ms) {
      auto id = str(m, "id"), st = str(m, "status");
      if (seen[id] != st) {
        std::cout << clock_text(std::chrono::duration_cast<std::chrono::milliseconds>(
                                    std::chrono::system_clock::now().time_since_epoch())
                                    .count())
                  << "  " << pad(id, 22) << (seen[id].empty() ? "" : seen[id] + " -> ") << st
                  << (str(m, "assigned_robot").empty() ? "" : "  robot " + str(m, "assigned_robot"))
                  << (str(m, "reason").empty() ? "" : "  (" + str(m, "reason") + ")") << std::endl;
        seen[id] = st;
      }
      if (terminal(st)) ++done;
      if (st == "completed") ++completed;
      if (terminal(st) && st != "completed")
        not_completed.push_back(id + " " + st + (str(m, "reason").empty() ? "" : ": " + str(m, "reason")));
    }
    if (!ms.empty() && done == ms.size()) {
      std::cout << completed << " of " << ms.size() << " mission(s) completed\n";
      for (const auto& n : not_completed) std::cout << "  not completed: " << n << "\n";
      return completed == ms.size() ? ok : cannot_plan;
    }
    if (timeout_s > 0 && Clock::now() >= end)
      throw Failed(timed_out, "timeout: " + std::to_string(ms.size() - done) + " mission(s) not done");
    std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<std::int64_t>(interval_s * 1000)));
  }
}

/// Waits (at most wait_s) while fleetd has no plan yet but missions queued or being planned: `plan show`
/// right after a submission shows the plan that submission starts, not a 404 of the batch window.
void wait_for_first_plan(Server& s, double wait_s) {
  const auto end = Clock::now() + std::chrono::milliseconds(static_cast<std::int64_t>(wait_s * 1000));
  while (Clock::now() < end) {
    auto h = s.get_json("/healthz");
    if (!h.value("plan", json()).is_null()) return;
    if (h.value("queued", 0) == 0 && !h.value("planning", false)) return;  // nothing coming: the 404 stands
    std::this_thread::sleep_for(100ms);
  }
}

int plan_show(Server& s, const std::string& id, bool pddl, bool as_json, double wait_s) {
  const std::string target = "/api/v1/plans/" + (id.empty() ? std::string("current") : url_encode(id));
  if (id.empty() && wait_s > 0) wait_for_first_plan(s, wait_s);
  if (pddl) {
    std::cout << s.ok("GET", target + "?format=pddl").body;
    return ok;
  }
  auto p = s.get_json(target);
  if (as_json) {
    std::cout << p.dump(2) << "\n";
    return ok;
  }
  const auto& st = p.value("stats", json::object());
  std::cout << "plan " << str(p, "id") << " (" << str(p, "status")
            << (str(p, "execution").empty() ? "" : ", " + str(p, "execution")) << "): " << str(p, "action_count")
            << " actions, makespan " << seconds(st.value("makespan_ms", 0.0)) << " s, "
            << (st.contains("true_lower_bound_ms")
                    ? "true lower bound " + seconds(st.value("true_lower_bound_ms", 0.0)) +
                          " s, solo time of the assignment "
                    : std::string("solo time of the assignment "))
            << seconds(st.value("assignment_solo_ms", st.value("lower_bound_ms", 0.0))) << " s, planned in "
            << seconds(st.value("times_ms", json::object()).value("total", 0.0) * 1000.0) << " ms";
  if (!p.value("superseded_by", json()).is_null()) std::cout << ", superseded by plan " << str(p, "superseded_by");
  std::cout << "\n";
  for (const auto& m : p.value("missions", json::array()))
    std::cout << "  mission " << pad(str(m, "id"), 22) << "robot " << str(m, "robot", "-") << "\n";
  for (const auto& f : p.value("failures", json::array()))
    std::cout << "  failed  " << pad(str(f, "mission"), 22)
              << (str(f, "cause").empty() ? "" : "[" + str(f, "cause") + "] ") << str(f, "reason") << "\n";
  if (p.contains("groups") && !p["groups"].empty()) std::cout << "  groups: " << p["groups"].dump() << "\n";
  // API 1.2: [{robot, actions}]; a fleetd before it answers an object keyed by robot name
  std::vector<std::pair<std::string, json>> per_robot;
  const json robots = p.value("robots", json::array());
  if (robots.is_array())
    for (const auto& r : robots) per_robot.emplace_back(str(r, "robot"), r.value("actions", json::array()));
  else if (robots.is_object())
    for (const auto& [robot, actions] : robots.items()) per_robot.emplace_back(robot, actions);
  for (const auto& [robot, actions] : per_robot) {
    std::cout << "\n" << robot << "\n";
    std::cout << "  " << pad("START_S", 10) << pad("DUR_S", 8) << pad("STATE", 10) << pad("ACTION", 12) << "ARGS\n";
    for (const auto& a : actions) {
      std::cout << "  " << pad(seconds(a.value("planned_start_ms", a.value("start_ms", 0.0))), 10)
                << pad(seconds(a.value("duration_ms", 0.0)), 8) << pad(str(a, "state"), 10)
                << pad(str(a, "action", str(a, "type")), 12) << args_text(a);
      if (!str(a, "mission").empty()) std::cout << "  (" << str(a, "mission") << ")";
      std::cout << "\n";
    }
  }
  return ok;
}

int robots(Server& s, const std::string& id, bool as_json) {
  if (!id.empty()) {
    std::cout << s.get_json("/api/v1/robots/" + url_encode(id)).dump(2) << "\n";
    return ok;
  }
  auto j = s.get_json("/api/v1/robots");
  if (as_json) {
    std::cout << j.dump(2) << "\n";
    return ok;
  }
  std::cout << pad("ROBOT", 12) << pad("PLACE", 16) << pad("STATUS", 16) << pad("CONNECTED", 10) << "CURRENT ACTION\n";
  for (const auto& r : j.value("robots", json::array())) {
    std::string cur = "-";
    if (r.contains("current_action") && r["current_action"].is_object()) {
      const auto& a = r["current_action"];
      cur = str(a, "id") + " " + str(a, "action") + " " + args_text(a) + " (" + str(a, "state") + ")";
    }
    std::cout << pad(str(r, "name"), 12) << pad(str(r, "place"), 16) << pad(str(r, "status"), 16)
              << pad(r.value("connected", false) ? "yes" : "no", 10) << cur << "\n";
  }
  if (j.value("paused", false)) std::cout << "the fleet is paused (emergency stop)\n";
  return ok;
}

int block(Server& s, bool on, const std::vector<std::string>& what) {
  std::string target;
  if (what.size() == 3 && what[0] == "connection") {
    target = "/api/v1/world/connections/" + url_encode(what[1]) + "/" + url_encode(what[2]);
  } else if (what.size() == 2 && what[0] == "place") {
    target = "/api/v1/world/places/" + url_encode(what[1]);
  } else {
    throw Failed(input_error, std::string(on ? "block" : "unblock") + ": give `connection A B` or `place P`");
  }
  auto j = s.send_json("POST", target + (on ? "/block" : "/unblock"));
  std::string name = what[0] == "connection" ? what[1] + "-" + what[2] : what[1];
  std::cout << what[0] << " " << name << " " << (j.value("blocked", on) ? "blocked" : "unblocked") << "\n";
  return ok;
}

int replan(Server& s) {
  // the route is found in fleetd's own OpenAPI document, so this works whatever path the server gives it
  auto doc = s.get_json("/openapi.json");
  std::string path;
  const json paths = doc.value("paths", json::object());
  for (const auto& [p, ops] : paths.items())
    if (ops.contains("post") && p.find('{') == std::string::npos &&
        (p.size() >= 6 && (p.compare(p.size() - 6, 6, "replan") == 0 || p.compare(p.size() - 7, 7, "re-plan") == 0)))
      path = p;
  if (path.empty())
    throw Failed(input_error, "fleetd at " + s.url().text +
                                  " has no fleet re-plan route (its /openapi.json lists no POST .../replan); "
                                  "a re-plan happens there only on a failure, a block/unblock or a cancellation");
  auto j = s.send_json("POST", path);
  std::cout << "re-plan requested (POST " << path << ")";
  if (!j.empty()) std::cout << ": " << j.dump();
  std::cout << "\n";
  return ok;
}

/// A replan event, readably: what, why, the robots and missions it touched, the changes and the time.
std::string replan_text(const json& d) {
  std::ostringstream out;
  auto names = [](const json& a) {
    std::string t;
    for (const auto& x : a) t += (t.empty() ? "" : ",") + (x.is_string() ? x.get<std::string>() : x.dump());
    return t;
  };
  out << "plan " << str(d, "previous_plan", "?") << " -> " << str(d, "plan", "?") << "  " << str(d, "scope") << " "
      << str(d, "mode");
  if (!str(d, "trouble").empty()) out << " (" << str(d, "trouble") << ")";
  if (!str(d, "status").empty()) out << " " << str(d, "status");
  out << ": " << str(d, "reason");
  if (d.contains("replanned_robots") && !d["replanned_robots"].empty())
    out << "\n    re-planned robots: " << names(d["replanned_robots"]);
  if (d.contains("failed_missions") && !d["failed_missions"].empty())
    out << "\n    failed missions: " << names(d["failed_missions"]);
  if (d.contains("changes"))
    for (const auto& c : d["changes"]) {
      out << "\n    change: " << str(c, "kind");
      for (const char* k : {"robot", "object", "place", "from", "to"})
        if (!str(c, k).empty()) out << " " << k << "=" << str(c, k);
    }
  if (d.contains("makespan_ms")) out << "\n    makespan " << seconds(d.value("makespan_ms", 0.0)) << " s";
  if (d.contains("times") && d["times"].is_object() && d["times"].contains("total"))
    out << ", planned in " << seconds(d["times"].value("total", 0.0) * 1000.0) << " ms";
  return out.str();
}

std::string event_line(const json& e) {
  std::ostringstream out;
  out << clock_text(e.value("at_ms", std::int64_t{0})) << "  " << pad(str(e, "kind"), 17);
  const auto& d = e.value("data", json::object());
  if (str(e, "kind") == "replan" && d.is_object()) {
    out << replan_text(d);
  } else if (d.is_object()) {
    bool first = true;
    for (const auto& [k, v] : d.items()) {
      if (k == "args") {
        out << (first ? "" : " ") << "args=" << args_text(d);
      } else {
        out << (first ? "" : " ") << k << "=" << (v.is_string() ? v.get<std::string>() : v.dump());
      }
      first = false;
    }
  } else {
    out << d.dump();
  }
  return out.str();
}

int token_list(Server& s) {
  for (const auto& t : s.get_json("/api/v1/tokens").value("tokens", json::array()))
    std::cout << t.value("name", "") << "\t" << t.value("role", "")
              << (t.contains("robot") ? "\t" + t.value("robot", "") : "") << "\n";
  return ok;
}

int token_create(Server& s, const std::string& name, const std::string& role, const std::string& robot) {
  json b = {{"name", name}, {"role", role}};
  if (!robot.empty()) b["robot"] = robot;
  auto j = s.send_json("POST", "/api/v1/tokens", b.dump());
  // the token itself, alone on stdout (shown once: fleetd keeps only its hash)
  std::cout << j.value("token", "") << "\n";
  std::cerr << "token '" << name << "' (" << role << ") issued; fleetd keeps only its hash\n";
  return ok;
}

int token_revoke(Server& s, const std::string& name) {
  (void)s.send_json("DELETE", "/api/v1/tokens/" + url_encode(name));
  std::cout << "token '" << name << "' revoked\n";
  return ok;
}

int events(Server& s, const std::string& kinds, int count, double timeout_s, bool raw, bool positions) {
  const auto& u = s.url();
  std::string target = "/ws/events" + (kinds.empty() ? std::string{} : "?kinds=" + url_encode(kinds));
  std::unique_ptr<fleetd::api::WsClient> ws;
  try {
    ws = std::make_unique<fleetd::api::WsClient>(u.host, u.port, target, 10s, s.ws_headers(), s.tls());
  } catch (const boost::system::system_error& e) {
    throw Failed(unreachable, "cannot reach fleetd at " + u.text + ": " + lower_first(e.code().message()));
  } catch (const std::exception& e) {
    std::string w = e.what();
    // "websocket handshake: 400 {json error}"
    auto sp = w.find("handshake: ");
    if (sp != std::string::npos && w.size() > sp + 11 && std::isdigit(static_cast<unsigned char>(w[sp + 11]))) {
      fleetd::api::ClientResponse r;
      r.status = std::atoi(w.c_str() + sp + 11);
      auto brace = w.find('{');
      if (brace != std::string::npos) r.body = w.substr(brace);
      throw Failed(r.status / 100 == 4 ? input_error : internal_error, Server::describe_error("GET", target, r));
    }
    throw Failed(unreachable, "cannot reach fleetd at " + u.text + ": " + reason_of(e));
  }
  const auto end = Clock::now() + std::chrono::milliseconds(static_cast<std::int64_t>(timeout_s * 1000));
  int printed = 0;
  for (;;) {
    auto left = timeout_s > 0 ? std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()) : 1000ms;
    if (timeout_s > 0 && left <= 0ms) break;
    auto m = ws->receive(std::min<std::chrono::milliseconds>(left, 1000ms));
    if (!m) {
      if (ws->closed()) {
        std::cerr << "fleetd closed the event stream (" << ws->close_code() << ")\n";
        return ok;
      }
      continue;
    }
    if (raw) {
      std::cout << *m << std::endl;
    } else {
      json j;
      try {
        j = json::parse(*m);
      } catch (const json::parse_error&) {
        std::cout << *m << std::endl;
        continue;
      }
      auto type = str(j, "type");
      if (type == "snapshot") {
        std::cout << "snapshot: world " << str(j, "world") << ", " << j.value("robots", json::array()).size()
                  << " robots, " << j.value("missions", json::array()).size() << " open missions, plan "
                  << (j.value("plan", json()).is_object() ? str(j["plan"], "id") : std::string("none"))
                  << (j.value("paused", false) ? ", paused" : "") << std::endl;
        continue;
      }
      if (type == "error") {
        std::cerr << "fleetd: " << str(j, "code") << ": " << str(j, "message") << "\n";
        continue;
      }
      // positions come with every heartbeat: shown only when asked for (--positions, or --kinds naming them)
      if (str(j, "kind") == "robot_position" && !positions && kinds.find("robot_position") == std::string::npos)
        continue;
      std::cout << event_line(j) << std::endl;
    }
    if (count > 0 && ++printed >= count) break;
  }
  ws->close();
  return ok;
}

}  // namespace

void add_server_commands(CLI::App& app, const std::shared_ptr<Result>& result) {
  auto server = std::make_shared<std::string>();
  auto token = std::make_shared<std::string>();
  auto cacert = std::make_shared<std::string>();
  auto insecure = std::make_shared<bool>(false);
  app.add_option("--server", *server,
                 "fleetd's address for the server commands (default $FLEETD_URL, else http://127.0.0.1:8080; "
                 "https://HOST:PORT for TLS)");
  app.add_option("--token", *token, "bearer token for fleetd (default $FLEETD_TOKEN; docs/security.md)");
  app.add_option(
      "--cacert", *cacert,
      "https: trust this CA or self-signed certificate (PEM; default $FLEETD_CACERT, else the system's CAs)");
  app.add_flag("--tls-insecure", *insecure,
               "https: do not check fleetd's certificate (experiments with a self-signed one only)");
  auto run = [server, token, cacert, insecure, result](auto body) {
    return [server, token, cacert, insecure, result, body] {
      result->code = guarded([&] {
        Server s(*server, *token, *cacert, *insecure);
        return body(s);
      });
    };
  };
  auto sub_or_new = [&app](const char* name, const char* help) {
    try {
      return app.get_subcommand(name);
    } catch (const CLI::OptionNotFound&) {
      auto* c = app.add_subcommand(name, help);
      c->require_subcommand(1);
      return c;
    }
  };

  // ---- world
  auto* world = sub_or_new("world", "Worlds: files and fleetd's");
  {
    auto out = std::make_shared<std::string>();
    auto* c = world->add_subcommand("export", "Write fleetd's world (GET /api/v1/world) in the world file format");
    c->add_option("--out", *out, "write to FILE instead of stdout");
    c->callback(run([out](Server& s) { return world_export(s, *out); }));
  }
  {
    auto file = std::make_shared<std::string>();
    auto* c = world->add_subcommand("import",
                                    "Replace fleetd's world with a world file (PUT /api/v1/world); checked here first");
    c->add_option("file", *file, "world JSON file")->required();
    c->callback(run([file](Server& s) { return world_import(s, *file); }));
  }

  // ---- missions
  auto* mission = app.add_subcommand("mission", "Missions on fleetd: submit, list, show, cancel, watch");
  mission->require_subcommand(1);
  {
    auto f = std::make_shared<MissionFlags>();
    auto* c = mission->add_subcommand(
        "submit",
        "Submit missions from a FILE (docs/mission-format.md: one, a list or {missions: [...]}) or one from flags");
    c->add_option("file", f->file, "mission JSON file");
    c->add_option("--type", f->type, "delivery | guidance | surveillance | patrol | charging | goto");
    c->add_option("--id", f->id, "mission id (default: fleetd gives one)");
    c->add_option("--robot", f->robot, "the robot that must do it");
    c->add_option("--priority", f->priority, "higher is planned first (default 0)");
    c->add_option("--object", f->object, "delivery: the object");
    c->add_option("--target", f->target, "delivery: where it goes");
    c->add_option("--from", f->from, "guidance: where the person is met");
    c->add_option("--to", f->to, "guidance: where the person is led");
    c->add_option("--place", f->place, "surveillance, goto: the place");
    c->add_option("--places", f->places, "patrol: comma-separated places");
    c->add_option("--rounds", f->rounds, "patrol: rounds (default 1)");
    c->add_option("--duration", f->duration_s, "surveillance, charging: seconds");
    c->add_flag("--watch", f->watch,
                "then follow the submitted missions until they are done, as mission watch does (its exit codes)");
    c->add_option("--timeout", f->watch_timeout_s, "with --watch: give up after this many seconds (0: never; exit 6)")
        ->check(CLI::NonNegativeNumber);
    c->callback(run([f](Server& s) { return mission_submit(s, *f); }));
  }
  {
    auto status = std::make_shared<std::string>(), robot = std::make_shared<std::string>(),
         type = std::make_shared<std::string>();
    auto as_json = std::make_shared<bool>(false);
    auto* c = mission->add_subcommand("list", "List missions (oldest first) as a table");
    c->add_option("--status", *status, "queued | planning | planned | executing | completed | failed | cancelled");
    c->add_option("--robot", *robot, "only the missions naming this robot");
    c->add_option("--type", *type, "only missions of this type");
    c->add_flag("--json", *as_json, "print the missions as JSON");
    c->callback(run([=](Server& s) { return mission_list(s, *status, *robot, *type, *as_json); }));
  }
  {
    auto id = std::make_shared<std::string>();
    auto* c = mission->add_subcommand("show", "One mission as JSON, with its status and reason");
    c->add_option("id", *id, "mission id")->required();
    c->callback(run([id](Server& s) { return mission_show(s, *id); }));
  }
  {
    auto id = std::make_shared<std::string>();
    auto* c = mission->add_subcommand("cancel", "Cancel a mission (fleetd re-plans if it was planned)");
    c->add_option("id", *id, "mission id")->required();
    c->callback(run([id](Server& s) { return mission_cancel(s, *id); }));
  }
  {
    auto interval = std::make_shared<double>(0.5), timeout = std::make_shared<double>(0);
    auto ids = std::make_shared<std::vector<std::string>>();
    auto* c = mission->add_subcommand(
        "watch",
        "Print the status changes of the missions given (default: those not done yet, and new ones) until "
        "they are done: exit 0 if all completed, 3 if some failed or were cancelled (named), 6 on --timeout");
    c->add_option("ids", *ids, "mission ids (e.g. what mission submit printed)");
    c->add_option("--interval", *interval, "seconds between polls")
        ->capture_default_str()
        ->check(CLI::Range(0.05, 60.0));
    c->add_option("--timeout", *timeout, "give up after this many seconds (0: never)")->check(CLI::NonNegativeNumber);
    c->callback(run([=](Server& s) { return mission_watch(s, *ids, *interval, *timeout); }));
  }

  // ---- plans
  auto* plan = sub_or_new("plan", "Plans");
  {
    auto id = std::make_shared<std::string>();
    auto pddl = std::make_shared<bool>(false), as_json = std::make_shared<bool>(false);
    auto wait = std::make_shared<double>(30);
    auto* c =
        plan->add_subcommand("show", "fleetd's current plan (or plan ID): a table per robot, or the PDDL plan text");
    c->add_option("--wait", *wait,
                  "without a plan yet but with missions queued or planning, wait this many seconds for it")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("id", *id, "plan id (default: the current plan)");
    c->add_flag("--pddl", *pddl, "print the plan text (GET ...?format=pddl)");
    c->add_flag("--json", *as_json, "print the plan as fleetd's JSON");
    c->callback(run([=](Server& s) { return plan_show(s, *id, *pddl, *as_json, *wait); }));
  }

  // ---- robots, blocks, re-plan, events
  {
    auto id = std::make_shared<std::string>();
    auto as_json = std::make_shared<bool>(false);
    auto* c = app.add_subcommand("robots",
                                 "Robots on fleetd: status, place, connection, current action (or one robot as JSON)");
    c->add_option("id", *id, "robot name");
    c->add_flag("--json", *as_json, "print as JSON");
    c->callback(run([=](Server& s) { return robots(s, *id, *as_json); }));
  }
  for (bool on : {true, false}) {
    auto what = std::make_shared<std::vector<std::string>>();
    auto* c = app.add_subcommand(
        on ? "block" : "unblock",
        on ? "Block a connection or place on fleetd (`block connection A B`, `block place P`); fleetd re-plans"
           : "Unblock a connection or place (`unblock connection A B`, `unblock place P`)");
    c->add_option("what", *what, "connection A B | place P")->required()->expected(2, 3);
    c->callback(run([on, what](Server& s) { return block(s, on, *what); }));
  }
  {
    auto* tok = app.add_subcommand("token", "Tokens on fleetd (admin): list, create, revoke");
    tok->require_subcommand(1);
    tok->add_subcommand("list", "Names, roles and robots of the tokens")->callback(run([](Server& s) {
      return token_list(s);
    }));
    auto name = std::make_shared<std::string>(), role = std::make_shared<std::string>(),
         robot = std::make_shared<std::string>();
    auto* c = tok->add_subcommand("create", "Issue a token; it is printed once on stdout");
    c->add_option("name", *name, "a unique name")->required();
    c->add_option("role", *role, "viewer | operator | admin | robot")->required();
    c->add_option("--robot", *robot, "robot tokens: the robot id it is bound to");
    c->callback(run([=](Server& s) { return token_create(s, *name, *role, *robot); }));
    auto gone = std::make_shared<std::string>();
    auto* r = tok->add_subcommand("revoke", "Revoke a token: its next request is refused");
    r->add_option("name", *gone, "the token's name")->required();
    r->callback(run([=](Server& s) { return token_revoke(s, *gone); }));
  }
  {
    auto* c =
        app.add_subcommand("replan", "Ask fleetd for a fleet re-plan (the POST .../replan route of its /openapi.json)");
    c->callback(run([](Server& s) { return replan(s); }));
  }
  {
    auto kinds = std::make_shared<std::string>();
    auto count = std::make_shared<int>(0);
    auto timeout = std::make_shared<double>(0);
    auto raw = std::make_shared<bool>(false);
    auto* c = app.add_subcommand("events",
                                 "Follow fleetd's event stream (/ws/events): the snapshot, then one line per event");
    c->add_option("--kinds", *kinds, "comma-separated event kinds (default: all), e.g. mission_status,replan");
    c->add_option("--count", *count, "stop after this many events (0: never)")->check(CLI::NonNegativeNumber);
    c->add_option("--timeout", *timeout, "stop after this many seconds (0: never)")->check(CLI::NonNegativeNumber);
    auto positions = std::make_shared<bool>(false);
    c->add_flag("--raw", *raw, "print the messages as JSON lines");
    c->add_flag("--positions", *positions, "also print robot_position events (left out by default: one per heartbeat)");
    c->callback(run([=](Server& s) { return events(s, *kinds, *count, *timeout, *raw, *positions); }));
  }
}

}  // namespace fleetctl
