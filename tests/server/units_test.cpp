// Unit tests of the server's parts that need no daemon: configuration precedence and checks, the router's
// matching and error mapping, the worker pool's executor, and the metrics text.
#include <fleetd/api/http.hpp>
#include <fleetd/api/http_client.hpp>
#include <fleetd/api/http_server.hpp>
#include <fleetd/api/metrics.hpp>
#include <fleetd/api/router.hpp>
#include <fleetd/rest/mission_views.hpp>
#include <fleetd/server/config.hpp>
#include <fleetd/server/fleet.hpp>
#include <fleetd/server/worker_pool.hpp>
#include <fleetd/storage/sqlite_store.hpp>

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include "server/harness.hpp"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

namespace fleetd::server {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

TEST(Config, FileThenEnvironmentThenFlags) {
  std::map<std::string, std::string> env = {{"FLEETD_PORT", "9000"}, {"FLEETD_LOG_FORMAT", "json"}};
  auto getenv = [&](const char* n) -> const char* {
    auto it = env.find(n);
    return it == env.end() ? nullptr : it->second.c_str();
  };
  Config c;
  apply_json(c, R"({"port": 8000, "db_path": "/tmp/x.db", "worker_threads": 4, "$comment": "ignored"})");
  EXPECT_EQ(c.port, 8000);
  EXPECT_EQ(c.worker_threads, 4u);
  apply_env(c, getenv);
  EXPECT_EQ(c.port, 9000);
  EXPECT_EQ(c.log_format, "json");
  EXPECT_EQ(c.db_path, "/tmp/x.db");

  const char* argv[] = {"fleetd", "--port", "9100", "--workers", "3", "--log-level", "debug"};
  auto cl = parse_command_line(7, const_cast<char**>(argv), getenv);
  ASSERT_FALSE(cl.exit_code);
  EXPECT_EQ(cl.config.port, 9100);  // flags beat the environment
  EXPECT_EQ(cl.config.worker_threads, 3u);
  EXPECT_EQ(cl.config.log_level, "debug");
  EXPECT_EQ(cl.config.log_format, "json");
}

TEST(Config, RejectsTyposBadTypesAndRanges) {
  Config c;
  EXPECT_THROW(apply_json(c, R"({"prot": 1})"), ConfigError);
  EXPECT_THROW(apply_json(c, R"({"port": "eighty"})"), ConfigError);
  EXPECT_THROW(apply_json(c, R"({"port": 70000})"), ConfigError);
  EXPECT_THROW(apply_json(c, "{oops"), ConfigError);
  try {
    apply_env(
        c, [](const char* n) -> const char* { return std::string(n) == "FLEETD_WORKER_THREADS" ? "many" : nullptr; });
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), "FLEETD_WORKER_THREADS");
  }
  Config bad;
  bad.log_format = "xml";
  EXPECT_THROW(validate(bad), ConfigError);
  bad = Config{};
  bad.worker_threads = 0;
  EXPECT_THROW(validate(bad), ConfigError);
  bad = Config{};
  bad.planner_nice = 20;
  EXPECT_THROW(validate(bad), ConfigError);
  bad.planner_nice = -1;  // raising priority would need privileges fleetd should not have
  EXPECT_THROW(validate(bad), ConfigError);
  bad = Config{};
  bad.arrival_horizon_ms = -1;
  EXPECT_THROW(validate(bad), ConfigError);
  Config horizon;
  apply_json(horizon, R"({"arrival_horizon_ms": 0})");
  EXPECT_EQ(horizon.arrival_horizon_ms, 0);
  EXPECT_EQ(Config{}.arrival_horizon_ms, 10'000);
  EXPECT_NO_THROW(validate(Config{}));
  // the example configuration shipped with fleetd is valid
  Config example;
  EXPECT_NO_THROW(apply_file(example, std::string(FLEETD_SOURCE_DIR) + "/config/fleetd.example.json"));
  EXPECT_NO_THROW(validate(example));
  // its world file is found from any working directory: relative paths are beside the file
  EXPECT_EQ(example.world_file, std::string(FLEETD_SOURCE_DIR) + "/config/worlds/paper-6x6.json");
  EXPECT_TRUE(std::filesystem::exists(example.world_file)) << example.world_file;
  EXPECT_EQ(example.db_path, std::string(FLEETD_SOURCE_DIR) + "/config/fleetd.db");
}

TEST(Config, RelativePathsInAFileAreResolvedFromItsFolder) {
  fleetd::test::TempDir dir;
  std::filesystem::create_directories(dir.file("etc/sub"));
  {
    std::ofstream f(dir.file("etc/fleetd.json"));
    f << R"({"world_file": "sub/world.json", "db_path": "../var/fleet.db", "tokens_file": "/abs/tokens.json"})";
  }
  Config c;
  apply_file(c, dir.file("etc/fleetd.json"));
  EXPECT_EQ(c.world_file, dir.file("etc/sub/world.json"));
  EXPECT_EQ(c.db_path, dir.file("var/fleet.db"));
  EXPECT_EQ(c.tokens_file, "/abs/tokens.json");  // absolute paths stay
  // a key the file does not set keeps its value (a flag's or the default, relative to the working directory)
  Config d;
  d.world_file = "mine.json";
  {
    std::ofstream f(dir.file("etc/other.json"));
    f << R"({"port": 9000})";
  }
  apply_file(d, dir.file("etc/other.json"));
  EXPECT_EQ(d.world_file, "mine.json");
}

api::Request request(api::Method m, const std::string& path, std::string body = {},
                     std::string ct = "application/json") {
  api::Request r;
  r.method = m;
  r.path = path;
  r.target = path;
  r.body = std::move(body);
  r.content_type = std::move(ct);
  return r;
}

TEST(Router, MatchesMostSpecificAndMapsErrors) {
  api::Router router;
  std::string internal;
  router.on_internal_error([&](const api::Request&, std::string_view what) { internal = what; });
  api::RouteInfo info;
  info.pattern = "/plans/{id}";
  router.add(info, [](const api::Request& r) { return api::text_response(200, "id " + r.param("id")); });
  info.pattern = "/plans/current";
  router.add(info, [](const api::Request&) { return api::text_response(200, "current"); });
  info.pattern = "/boom";
  router.add(info, [](const api::Request&) -> api::Response { throw std::runtime_error("secret detail"); });
  info.method = api::Method::post;
  info.json_body = true;
  info.pattern = "/things";
  router.add(info, [](const api::Request& r) {
    auto j = api::parse_json_body(r);
    if (!j.contains("name")) throw api::ApiError(400, "missing_field", "name is required", "name");
    return api::json_response(201, j);
  });

  auto r = request(api::Method::get, "/plans/current");
  EXPECT_EQ(router.dispatch(r).response.body, "current");
  r = request(api::Method::get, "/plans/7");
  auto res = router.dispatch(r);
  EXPECT_EQ(res.response.body, "id 7");
  EXPECT_EQ(res.route, "/plans/{id}");

  r = request(api::Method::get, "/nothing");
  res = router.dispatch(r);
  EXPECT_EQ(res.response.status, 404);
  EXPECT_EQ(res.route, "unmatched");

  r = request(api::Method::del, "/things");
  res = router.dispatch(r);
  EXPECT_EQ(res.response.status, 405);
  ASSERT_EQ(res.response.headers.size(), 1u);
  EXPECT_EQ(res.response.headers[0].second, "POST");

  r = request(api::Method::post, "/things", R"({"name":"x"})", "text/plain");
  EXPECT_EQ(router.dispatch(r).response.status, 415);
  r = request(api::Method::post, "/things", R"({"nam":"x"})");
  res = router.dispatch(r);
  EXPECT_EQ(res.response.status, 400);
  EXPECT_EQ(json::parse(res.response.body)["error"]["field"], "name");
  r = request(api::Method::post, "/things", R"({"name":)");
  EXPECT_EQ(json::parse(router.dispatch(r).response.body)["error"]["code"], "bad_json");

  r = request(api::Method::get, "/boom");
  res = router.dispatch(r);
  EXPECT_EQ(res.response.status, 500);
  EXPECT_EQ(res.response.body.find("secret"), std::string::npos) << "a 500 never leaks the exception";
  EXPECT_EQ(internal, "secret detail") << "but it is logged";
}

// An asynchronous route answers later, from another thread; the router maps what it throws before answering,
// ignores a second answer, and its blocking dispatch waits for the answer.
TEST(Router, AsynchronousRoutesAnswerOnceFromAnyThread) {
  api::Router router;
  std::vector<std::thread> threads;
  api::RouteInfo info;
  info.method = api::Method::post;
  info.json_body = true;
  info.pattern = "/later/{n}";
  router.add_async(info, [&threads](const api::Request& r, api::Respond respond) {
    if (r.param("n") == "0") throw api::ApiError(400, "bad_value", "n must be positive", "n");
    auto n = r.param("n");
    threads.emplace_back([respond, n] {
      respond(api::text_response(201, "later " + n));
      respond(api::text_response(500, "a second answer"));  // ignored
    });
  });
  std::mutex mu;
  std::condition_variable cv;
  std::optional<api::Router::Result> got;
  auto r = request(api::Method::post, "/later/5", "{}");
  router.dispatch_async(r, [&](api::Router::Result res) {
    std::lock_guard lk(mu);
    if (!got) got = std::move(res);
    cv.notify_all();
  });
  {
    std::unique_lock lk(mu);
    ASSERT_TRUE(cv.wait_for(lk, 10s, [&] { return got.has_value(); }));
  }
  EXPECT_EQ(got->response.status, 201);
  EXPECT_EQ(got->response.body, "later 5");
  EXPECT_EQ(got->route, "/later/{n}");

  auto r2 = request(api::Method::post, "/later/7", "{}");
  auto res = router.dispatch(r2);  // waits for the other thread's answer
  EXPECT_EQ(res.response.body, "later 7");
  auto r3 = request(api::Method::post, "/later/0", "{}");
  res = router.dispatch(r3);
  EXPECT_EQ(res.response.status, 400);
  EXPECT_EQ(json::parse(res.response.body)["error"]["field"], "n");
  auto r4 = request(api::Method::post, "/later/1", "{}", "text/plain");
  EXPECT_EQ(router.dispatch(r4).response.status, 415) << "the checks before the handler apply as for any route";
  for (auto& t : threads) t.join();
}

// A handler that waits (for fleetd's kernel loop, here for a promise) holds a handler thread, not the I/O
// thread: another connection's request on the server's one I/O thread is answered meanwhile.
TEST(HttpServer, AWaitingHandlerHoldsUpNoOtherConnection) {
  api::Router router;
  std::promise<void> entered, release;
  auto released = release.get_future().share();
  api::RouteInfo slow_route, fast_route;
  slow_route.pattern = "/slow";
  fast_route.pattern = "/fast";
  router.add(slow_route, [&](const api::Request&) {
    entered.set_value();
    released.wait();
    return api::text_response(200, "slow");
  });
  router.add(fast_route, [](const api::Request&) { return api::text_response(200, "fast"); });
  api::ServerOptions opt;
  opt.threads = 1;
  opt.handler_threads = 2;
  api::HttpServer server(opt, router);
  server.start();
  const auto port = server.port();
  auto slow =
      std::async(std::launch::async, [port] { return api::HttpClient("127.0.0.1", port, 60s).get("/slow").body; });
  entered.get_future().wait();  // the slow handler runs and waits
  auto fast =
      std::async(std::launch::async, [port] { return api::HttpClient("127.0.0.1", port, 60s).get("/fast").body; });
  const bool answered = fast.wait_for(60s) == std::future_status::ready;
  release.set_value();
  EXPECT_TRUE(answered) << "the I/O thread waited for the slow handler";
  EXPECT_EQ(slow.get(), "slow");
  if (answered) {
    EXPECT_EQ(fast.get(), "fast");
  }
  server.stop();
}

// This process holds both ends of its connections to its own server. The TCP sockets whose local or peer
// port is `port`, other than the listener, with their TCP_NODELAY option: {is the server's end, no_delay}.
std::vector<std::pair<bool, bool>> connections_on(std::uint16_t port) {
  std::vector<std::pair<bool, bool>> found;
  for (const auto& entry : std::filesystem::directory_iterator("/proc/self/fd")) {
    std::error_code ec;
    const auto target = std::filesystem::read_symlink(entry.path(), ec).string();
    if (ec || target.rfind("socket:", 0) != 0) continue;
    const int fd = std::stoi(entry.path().filename().string());
    sockaddr_in local{}, peer{};
    socklen_t ll = sizeof local, pl = sizeof peer;
    if (::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &ll) != 0 || local.sin_family != AF_INET) continue;
    if (::getpeername(fd, reinterpret_cast<sockaddr*>(&peer), &pl) != 0) continue;  // the listener
    const bool server_end = ntohs(local.sin_port) == port;
    if (!server_end && ntohs(peer.sin_port) != port) continue;
    int on = 0;
    socklen_t len = sizeof on;
    if (::getsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &on, &len) != 0) continue;
    found.emplace_back(server_end, on != 0);
  }
  return found;
}

// A robot's reply right behind a frame of actions must not wait for the ACK of that frame (Nagle's
// algorithm), which the robot may delay by 40 ms: the server's end of every connection it accepts, and the
// WebSocket client's end, send small frames at once.
TEST(HttpServer, ConnectionsSendSmallFramesWithoutWaitingForAnAck) {
  api::Router router;
  api::RouteInfo route;
  route.pattern = "/ping";
  router.add(route, [](const api::Request&) { return api::text_response(200, "pong"); });
  api::RouteInfo ws_route;
  ws_route.pattern = "/ws/x";
  router.add_websocket(
      ws_route, [](const api::Request&) { return std::optional<api::Response>{}; },
      [](const api::Request&, const std::shared_ptr<api::WsConnection>& conn) {
        conn->send("hello");
        return api::WsHandlers{};
      });
  api::ServerOptions opt;
  opt.threads = 1;
  opt.handler_threads = 0;
  api::HttpServer server(opt, router);
  server.start();
  api::HttpClient http("127.0.0.1", server.port(), 60s);
  ASSERT_EQ(http.get("/ping").body, "pong");  // the connection stays open (keep-alive)
  api::WsClient ws("127.0.0.1", server.port(), "/ws/x", 60s);
  ASSERT_EQ(ws.receive(60s).value_or(""), "hello");
  const auto found = connections_on(server.port());
  const auto servers = std::count_if(found.begin(), found.end(), [](auto c) { return c.first; });
  EXPECT_EQ(servers, 2) << "the server's ends of the HTTP and the WebSocket connection";
  for (const auto& [server_end, no_delay] : found) {
    if (server_end) {
      EXPECT_TRUE(no_delay) << "a connection the server accepted waits for ACKs (Nagle)";
    }
  }
  const auto ws_clients = std::count_if(found.begin(), found.end(), [](auto c) { return !c.first && c.second; });
  EXPECT_GE(ws_clients, 1) << "the WebSocket client's end waits for ACKs (Nagle)";
  ws.close();
  server.stop();
}

TEST(Http, QueryAndPercentDecoding) {
  auto q = api::parse_query("kinds=a%2Cb&x=1+2&empty=&bad=%zz");
  EXPECT_EQ(q["kinds"], "a,b");
  EXPECT_EQ(q["x"], "1 2");
  EXPECT_EQ(q["empty"], "");
  EXPECT_EQ(q["bad"], "%zz");
}

TEST(WorkerPool, RunsEveryJobInParallelAndNestsWithoutDeadlock) {
  WorkerPool pool(2);
  PoolExecutor exec(pool);
  std::atomic<int> sum{0};
  std::set<std::thread::id> threads;
  std::mutex mu;
  std::vector<std::function<void()>> jobs;
  for (int i = 1; i <= 100; ++i)
    jobs.push_back([&, i] {
      sum += i;
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      std::lock_guard lk(mu);
      threads.insert(std::this_thread::get_id());
    });
  exec.run_all(jobs);
  EXPECT_EQ(sum, 5050);
  EXPECT_GE(threads.size(), 2u) << "the pool helped";

  // a job that fans out again (a planning round running its groups' fine plans), on a pool of one
  WorkerPool one(1);
  PoolExecutor e1(one);
  std::atomic<int> inner{0};
  std::vector<std::function<void()>> outer = {[&] {
    std::vector<std::function<void()>> sub(8, [&] { ++inner; });
    e1.run_all(sub);
  }};
  std::promise<void> done;
  one.submit([&] {
    e1.run_all(outer);
    done.set_value();
  });
  ASSERT_EQ(done.get_future().wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_EQ(inner, 8);

  std::vector<std::function<void()>> failing = {[] {}, [] { throw std::runtime_error("job failed"); }, [] {}};
  EXPECT_THROW(exec.run_all(failing), std::runtime_error);
}

TEST(WorkerPool, PlanningThreadsAreNamedAndYieldToLatencyBoundThreads) {
  struct Seen {
    std::string name;
    int nice = -100;
    int policy = -1;
  };
  auto seen_on = [](WorkerPool& pool) {
    std::promise<Seen> p;
    pool.submit([&] {
      Seen s;
      char buf[16] = {};
      pthread_getname_np(pthread_self(), buf, sizeof buf);
      s.name = buf;
      errno = 0;
      s.nice = getpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)));
      sched_param param{};
      pthread_getschedparam(pthread_self(), &s.policy, &param);
      p.set_value(s);
    });
    return p.get_future().get();
  };
  const int base = getpriority(PRIO_PROCESS, 0);  // this process's own nice (a test may run under nice)
  WorkerPool low(1, {5, true});
  const auto l = seen_on(low);
  EXPECT_EQ(l.name, "fleetd-plan-0");
  EXPECT_EQ(l.nice, std::min(19, base + 5)) << "5 below the process's own priority";
  EXPECT_EQ(l.policy, SCHED_BATCH);
  WorkerPool plain(1, {}, "x-worker");
  const auto p = seen_on(plain);
  EXPECT_EQ(p.name, "x-worker-0");
  EXPECT_EQ(p.nice, base) << "nice 0 leaves the thread as the process is";
  EXPECT_EQ(p.policy, SCHED_OTHER);
  WorkerPool batch_only(1, {0, true});
  const auto b = seen_on(batch_only);
  EXPECT_EQ(b.nice, base);
  EXPECT_EQ(b.policy, SCHED_BATCH);
}

TEST(Metrics, RendersPrometheusText) {
  api::Metrics m;
  m.describe("req_total", api::Metrics::Kind::counter, "Requests");
  m.add("req_total", {{"route", "/a\"b"}});
  m.add("req_total", {{"route", "/a\"b"}}, 2);
  m.observe("lat_seconds", {{"route", "/x"}}, 0.003);
  m.gauge_fn("depth", "Queue depth", [] { return 7.0; });
  auto text = m.render();
  EXPECT_NE(text.find("# TYPE req_total counter"), std::string::npos);
  EXPECT_NE(text.find("req_total{route=\"/a\\\"b\"} 3"), std::string::npos) << text;
  EXPECT_NE(text.find("lat_seconds_bucket{route=\"/x\",le=\"0.0025\"} 0"), std::string::npos) << text;
  EXPECT_NE(text.find("lat_seconds_bucket{route=\"/x\",le=\"0.005\"} 1"), std::string::npos) << text;
  EXPECT_NE(text.find("lat_seconds_count{route=\"/x\"} 1"), std::string::npos);
  EXPECT_NE(text.find("depth 7"), std::string::npos);
  EXPECT_EQ(m.value("req_total", {{"route", "/a\"b"}}), 3);
}

// The 201's mission text is written by hand for speed; it must be exactly what the json value dumps to, for
// every mission type, with strings that need escaping, a reason, negative priority and fractional durations.
TEST(MissionText, IsWhatTheJsonValueDumpsTo) {
  std::vector<core::MissionSpec> specs(6);
  specs[0].type = core::MissionType::delivery;
  specs[0].object = "box \"1\"";
  specs[0].target = "corridor\\201";
  specs[0].robot = "robot1";
  specs[1].type = core::MissionType::guidance;
  specs[1].from = "corridor101";
  specs[1].to = "café 机器人 🤖";
  specs[1].priority = -3;
  specs[2].type = core::MissionType::surveillance;
  specs[2].place = "corridor102";
  specs[2].duration_ms = 90'001;
  specs[3].type = core::MissionType::patrol;
  specs[3].places = {"a", "tab\tnew\nline\x01", "b"};
  specs[3].rounds = 3;
  specs[4].type = core::MissionType::charging;
  specs[4].duration_ms = 1;
  specs[5].type = core::MissionType::go_to;
  specs[5].place = "corridor202";
  for (std::size_t i = 0; i < specs.size(); ++i) {
    storage::MissionRecord r;
    r.spec = specs[i];
    r.spec.id = "m-" + std::to_string(i) + (i == 3 ? "\u00e9" : "");
    r.status = i == 2 ? "failed" : "queued";
    if (i == 2) r.reason = "no robot can reach \"corridor102\"";
    r.created_at_ms = 1'700'000'000'000 + static_cast<std::int64_t>(i);
    r.updated_at_ms = r.created_at_ms + 5;
    SCOPED_TRACE(r.spec.id);
    EXPECT_EQ(rest::mission_text(r), rest::mission_json(r, std::nullopt).dump());
  }
}

// A series found once is the same series the name-and-labels calls update, and stays valid as others appear.
TEST(Metrics, SeriesRefsUpdateTheNamedSeries) {
  api::Metrics m;
  auto hits = m.series("hits_total", api::Metrics::Kind::counter, {{"route", "/a"}});
  auto lat = m.series("lat_seconds", api::Metrics::Kind::histogram, {{"route", "/a"}});
  hits.add();
  m.add("hits_total", {{"route", "/a"}}, 2);
  for (int i = 0; i < 50; ++i) m.add("hits_total", {{"route", "/r" + std::to_string(i)}});  // more nodes
  hits.add(4);
  lat.observe(0.003);
  m.observe("lat_seconds", {{"route", "/a"}}, 20.0);
  EXPECT_EQ(m.value("hits_total", {{"route", "/a"}}), 7);
  EXPECT_EQ(m.count("lat_seconds", {{"route", "/a"}}), 2u);
  auto text = m.render();
  EXPECT_NE(text.find("lat_seconds_bucket{route=\"/a\",le=\"0.005\"} 1"), std::string::npos) << text;
  EXPECT_NE(text.find("lat_seconds_bucket{route=\"/a\",le=\"+Inf\"} 2"), std::string::npos) << text;
  api::Metrics::SeriesRef none;  // not bound to anything: does nothing
  none.add();
  none.observe(1);
}

}  // namespace
}  // namespace fleetd::server
