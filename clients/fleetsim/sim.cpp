#include "sim.hpp"

#include "occupancy.hpp"

#include <common/server_url.hpp>
#include <fleetd/json/error.hpp>
#include <fleetd/json/world_json.hpp>

#include <boost/asio/as_tuple.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/ssl/host_name_verification.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <deque>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <set>
#include <sstream>
#include <thread>

namespace fleetsim {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;
using net::awaitable;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

constexpr auto tuple_awaitable = net::as_tuple(net::use_awaitable);
constexpr std::size_t kOutboxLimit = 1024;      // messages waiting for the socket, per robot
constexpr std::size_t kQueueLimit = 100'000;    // released actions waiting to run, per robot
constexpr std::size_t kMessageLimit = 4 << 20;  // largest message fleetd may send
constexpr std::size_t kFinalKept = 4096;        // finished actions' reports kept for a resend, per robot
constexpr auto kHttpTimeout = 5s;
constexpr auto kConnectTimeout = 5s;

using Strand = net::strand<net::io_context::executor_type>;

std::string lower_first(std::string s) {
  if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

std::string fmt3(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3f", s);
  return b;
}

/// A transport failure talking to fleetd (refused, reset, timed out): exit code 5, not a bug.
struct Unreachable : std::runtime_error {
  using std::runtime_error::runtime_error;
};
/// fleetd answered, but not 2xx.
struct HttpError : std::runtime_error {
  int status;
  HttpError(int s, const std::string& m) : std::runtime_error(m), status(s) {}
};

/// How fleetsim reaches fleetd: TLS (a context when the URL is https://) and the bearer tokens.
struct Access {
  net::ssl::context* tls = nullptr;
  std::string token;                          // REST reads (a viewer's token is enough)
  std::map<std::string, std::string> robots;  // robot -> its robot token (/ws/robots/{id})
};

/// The client's TLS context: fleetd's certificate checked against the CA file (or the system's CAs) and
/// the host name, unless insecure.
std::optional<net::ssl::context> tls_context(const fleetd::clients::ServerUrl& url, const Options& opt) {
  if (!url.tls) return std::nullopt;
  std::optional<net::ssl::context> ctx(std::in_place, net::ssl::context::tls_client);
  ctx->set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 | net::ssl::context::no_sslv3 |
                   net::ssl::context::no_tlsv1 | net::ssl::context::no_tlsv1_1);
  if (opt.tls_insecure) {
    ctx->set_verify_mode(net::ssl::verify_none);
    return ctx;
  }
  beast::error_code ec;
  if (opt.cacert.empty()) {
    ctx->set_default_verify_paths(ec);
  } else {
    ctx->load_verify_file(opt.cacert, ec);
  }
  if (ec) throw std::invalid_argument("--cacert '" + opt.cacert + "': " + ec.message());
  ctx->set_verify_mode(net::ssl::verify_peer);
  ctx->set_verify_callback(net::ssl::host_name_verification(url.host));
  return ctx;
}

void set_sni(TlsStream& s, const std::string& host) {
  beast::error_code ec;
  (void)net::ip::make_address(host, ec);
  if (ec) SSL_set_tlsext_host_name(s.native_handle(), host.c_str());
}

/// GET `target` on its own connection, bounded by kHttpTimeout. Throws Unreachable or HttpError.
template <class Stream>
awaitable<std::string> http_get_on(Stream& stream, const fleetd::clients::ServerUrl& url, const Access& access,
                                   std::string target) {
  auto ex = co_await net::this_coro::executor;
  tcp::resolver resolver(ex);
  auto& layer = beast::get_lowest_layer(stream);
  auto [rec, results] = co_await resolver.async_resolve(url.host, std::to_string(url.port), tuple_awaitable);
  if (rec) throw Unreachable("cannot reach fleetd at " + url.text + ": " + lower_first(rec.message()));
  layer.expires_after(kHttpTimeout);
  auto [cec, ep] = co_await layer.async_connect(results, tuple_awaitable);
  (void)ep;
  if (cec) throw Unreachable("cannot reach fleetd at " + url.text + ": " + lower_first(cec.message()));
  if constexpr (std::is_same_v<Stream, TlsStream>) {
    set_sni(stream, url.host);
    auto [hec] = co_await stream.async_handshake(net::ssl::stream_base::client, tuple_awaitable);
    if (hec) throw Unreachable("cannot reach fleetd at " + url.text + ": tls handshake: " + lower_first(hec.message()));
  }
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, url.host + ":" + std::to_string(url.port));
  req.set(http::field::user_agent, "fleetsim");
  req.set(http::field::accept, "application/json");
  if (!access.token.empty()) req.set(http::field::authorization, "Bearer " + access.token);
  auto [wec, wn] = co_await http::async_write(stream, req, tuple_awaitable);
  (void)wn;
  if (wec) throw Unreachable("lost fleetd at " + url.text + " (GET " + target + "): " + lower_first(wec.message()));
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(64 << 20);
  auto [ren, rn] = co_await http::async_read(stream, buffer, parser, tuple_awaitable);
  (void)rn;
  if (ren) throw Unreachable("lost fleetd at " + url.text + " (GET " + target + "): " + lower_first(ren.message()));
  beast::error_code ignored;
  layer.socket().shutdown(tcp::socket::shutdown_both, ignored);
  auto res = parser.release();
  if (res.result_int() / 100 != 2) {
    std::string msg = "GET " + target + ": HTTP " + std::to_string(res.result_int());
    try {
      auto e = json::parse(res.body()).at("error");
      msg += " " + e.value("code", "") + ": " + e.value("message", "");
    } catch (const std::exception&) {
      msg += " " + res.body().substr(0, 200);
    }
    throw HttpError(static_cast<int>(res.result_int()), msg);
  }
  co_return res.body();
}

awaitable<std::string> http_get(const fleetd::clients::ServerUrl& url, const Access& access, std::string target) {
  auto ex = co_await net::this_coro::executor;
  if (access.tls) {
    TlsStream stream(ex, *access.tls);
    co_return co_await http_get_on(stream, url, access, std::move(target));
  }
  beast::tcp_stream stream(ex);
  co_return co_await http_get_on(stream, url, access, std::move(target));
}

/// A released action as fleetd sends it (docs/robot-protocol.md).
struct ActionMsg {
  std::string id, type, from, to, place, object, mission;
  std::int64_t plan = -1, index = -1;
  std::int64_t planned_start_ms = 0, duration_ms = 0;
  [[nodiscard]] bool move() const { return !from.empty() && !to.empty(); }
  [[nodiscard]] std::string where() const { return move() ? from + " -> " + to : place; }
};

std::optional<ActionMsg> parse_action(const json& j) {
  try {
    ActionMsg a;
    a.id = j.at("id").get<std::string>();
    a.type = j.value("action", std::string{});
    const auto& args = j.value("args", json::object());
    a.from = args.value("from", std::string{});
    a.to = args.value("to", std::string{});
    a.place = args.value("place", std::string{});
    a.object = args.value("object", std::string{});
    a.mission = j.value("mission", std::string{});
    a.planned_start_ms = j.value("planned_start_ms", std::int64_t{0});
    a.duration_ms = std::max<std::int64_t>(0, j.value("duration_ms", std::int64_t{0}));
    auto dot = a.id.find('.');
    if (dot != std::string::npos) {
      try {
        a.plan = std::stoll(a.id.substr(0, dot));
        a.index = std::stoll(a.id.substr(dot + 1));
      } catch (const std::exception&) {
        a.plan = a.index = -1;
      }
    }
    return a;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

class Sim;

// ============================================================================ a simulated robot
class Robot {
 public:
  Robot(Sim& sim, std::string name, std::string place, double delay_s, std::vector<Failure> triggers,
        std::uint64_t seed);

  awaitable<void> run();       // connect, read; reconnects until shutdown
  awaitable<void> executor();  // runs released actions one at a time
  void shutdown();             // on the strand: stop, close the session with a close frame
  void force_close();          // on the strand: close the socket (the bound after shutdown)

  Strand strand;
  const std::string name;
  int completed = 0, failed = 0;

 private:
  struct Conn {
    Conn(const Strand& s, net::ssl::context* ctx) {
      if (ctx) {
        tls.emplace(s, *ctx);
      } else {
        plain.emplace(s);
      }
    }
    std::optional<websocket::stream<beast::tcp_stream>> plain;  // one of the two
    std::optional<websocket::stream<TlsStream>> tls;
    bool open = true;
    /// Calls f with the WebSocket stream (over TLS or plain TCP); both give the same awaitable types.
    template <class F>
    auto with(F&& f) {
      if (tls) return f(*tls);
      return f(*plain);
    }
    beast::tcp_stream& lowest() { return tls ? beast::get_lowest_layer(*tls) : beast::get_lowest_layer(*plain); }
    const websocket::close_reason& reason() { return tls ? tls->reason() : plain->reason(); }
  };
  struct Trigger {
    Failure f;
    bool fired = false;
    std::int64_t plan = -1;  // percent triggers: the plan they were resolved against
    double at_ms = -1;       // ... and the point on that plan's timeline (-1: the robot has no span there)
  };

  awaitable<std::string> connect(Conn& c, bool& fatal);
  awaitable<void> reader(std::shared_ptr<Conn> c);
  awaitable<void> writer(std::shared_ptr<Conn> c);
  awaitable<void> heartbeat(std::shared_ptr<Conn> c);
  awaitable<void> execute(ActionMsg a);
  awaitable<bool> run_for(std::chrono::microseconds d);  // false: shutting down
  awaitable<void> wait_changed();
  awaitable<void> resolve_percent(const ActionMsg& a);
  void handle(const std::string& text);
  void enqueue(const ActionMsg& a);
  void send(const json& j);
  void send_final(const std::string& action_id, const json& j);
  void changed_now() { changed_.cancel(); }

  Sim& sim_;
  std::string place_;
  double delay_s_;
  bool delay_done_ = false;
  std::vector<Trigger> triggers_;
  std::mt19937_64 rng_;

  std::shared_ptr<Conn> conn_;
  std::deque<std::string> outbox_;
  std::deque<ActionMsg> queue_;
  std::set<std::string> known_;
  // the last reports of finished actions, kept to send again when a welcome still lists one as in flight
  // (fleetd restarted before it stored the report); the newest kFinalKept only
  std::map<std::string, std::string> final_reports_;
  std::deque<std::string> final_order_;
  std::optional<std::string> current_;
  bool paused_ = false, broken_ = false, stopping_ = false, replaced_ = false;
  std::chrono::milliseconds heartbeat_every_{1000};
  net::steady_timer changed_, writer_wake_, action_timer_, heartbeat_timer_, backoff_timer_;
};

// ============================================================================ the simulation
class Sim {
 public:
  explicit Sim(Options o)
      : opt(std::move(o)), url(fleetd::clients::parse_server_url(opt.server)), tls_(tls_context(url, opt)),
        signals_(ioc_, SIGINT, SIGTERM), main_(net::make_strand(ioc_)), timeout_timer_(main_), poll_timer_(main_),
        guard_timer_(main_) {
    access.tls = tls_ ? &*tls_ : nullptr;
    access.token = opt.token;
    access.robots = opt.robot_tokens;
  }

  int run();

  // ---- for robots (any thread)
  [[nodiscard]] double wall_s() const { return std::chrono::duration<double>(Clock::now() - started_).count(); }
  /// Sim time: scaled time since the first action reached any robot (0 before).
  [[nodiscard]] double sim_s() const {
    auto t0 = t0_ns_.load();
    if (t0 == 0) return 0;
    auto now = Clock::now().time_since_epoch().count();
    return static_cast<double>(now - t0) * 1e-9 * opt.speedup;
  }
  void first_action() {
    std::int64_t zero = 0;
    t0_ns_.compare_exchange_strong(zero, Clock::now().time_since_epoch().count());
  }
  /// One timeline line, and its JSON line in --timeline.
  void event(const std::string& robot, const std::string& what, const ActionMsg* a, const std::string& detail = {});
  void note(const std::string& text) {
    std::lock_guard lk(mu);
    std::cerr << "fleetsim: " << text << "\n";
  }
  void violation(const std::string& text) {
    std::lock_guard lk(mu);
    std::cout << "SAFETY VIOLATION at sim " << fmt_s(sim_s()) << " s: " << text << std::endl;
    if (timeline_)
      *timeline_ << dump({{"wall_s", wall_s()}, {"sim_s", sim_s()}, {"event", "safety_violation"}, {"detail", text}})
                 << "\n";
  }
  /// Global blocks (places, connections) active at this sim time for a move from->to.
  [[nodiscard]] std::optional<json> global_block(const std::string& from, const std::string& to, double now_s) const;
  void finish(int code, const std::string& why);
  void robot_done();
  [[nodiscard]] bool finished() const { return finished_.load(); }

  const Options opt;
  const fleetd::clients::ServerUrl url;

 private:
  std::optional<net::ssl::context> tls_;  // https:// and wss://

 public:
  Access access;  // set once, before any robot runs
  std::mutex mu;  // occupancy, output
  Occupancy occupancy;
  net::io_context ioc_{1};

 private:
  static std::string fmt_s(double s) { return fmt3(s); }
  awaitable<void> start();
  awaitable<void> poll_missions();
  /// The robots of the world fleetsim does not simulate: their moves, from fleetd's event stream, keep the
  /// occupancy check true beside real robots (instead of taking them as parked).
  awaitable<void> follow_others(std::set<std::string> others);
  awaitable<std::string> follow_once(const std::set<std::string>& others);

  net::signal_set signals_;
  Strand main_;
  net::steady_timer timeout_timer_, poll_timer_, guard_timer_;
  std::vector<std::shared_ptr<Robot>> robots_;
  std::vector<Failure> global_blocks_;
  Clock::time_point started_ = Clock::now();
  std::atomic<std::int64_t> t0_ns_{0};
  std::atomic<bool> finished_{false};
  std::atomic<int> exit_code_{ok};
  std::atomic<int> live_robots_{0};
  std::optional<std::ofstream> timeline_;
  std::string last_progress_;
  websocket::stream<beast::tcp_stream>* follow_ws_ = nullptr;  // the event stream while it is open (main_)
};

// ---------------------------------------------------------------------------- Robot
Robot::Robot(Sim& sim, std::string n, std::string place, double delay_s, std::vector<Failure> triggers,
             std::uint64_t seed)
    : strand(net::make_strand(sim.ioc_)), name(std::move(n)), sim_(sim), place_(std::move(place)), delay_s_(delay_s),
      rng_(seed ^ std::hash<std::string>{}(name)), changed_(strand), writer_wake_(strand), action_timer_(strand),
      heartbeat_timer_(strand), backoff_timer_(strand) {
  for (auto& f : triggers) triggers_.push_back({std::move(f)});
}

awaitable<std::string> Robot::connect(Conn& c, bool& fatal) {
  const auto& url = sim_.url;
  tcp::resolver resolver(strand);
  auto [rec, results] = co_await resolver.async_resolve(url.host, std::to_string(url.port), tuple_awaitable);
  if (rec) co_return lower_first(rec.message());
  auto& layer = c.lowest();
  layer.expires_after(kConnectTimeout);
  auto [cec, ep] = co_await layer.async_connect(results, tuple_awaitable);
  (void)ep;
  if (cec) co_return lower_first(cec.message());
  // a robot's reports are small frames, often two in a row (started, completed): none waits for an ACK
  beast::error_code nd;
  layer.socket().set_option(tcp::no_delay(true), nd);
  if (c.tls) {  // wss: the TLS handshake within the connect timeout
    set_sni(c.tls->next_layer(), url.host);
    auto [tec] = co_await c.tls->next_layer().async_handshake(net::ssl::stream_base::client, tuple_awaitable);
    if (tec) co_return "tls handshake: " + lower_first(tec.message());
  }
  layer.expires_never();
  websocket::stream_base::timeout t{};
  t.handshake_timeout = 5s;  // also bounds the close handshake
  t.idle_timeout = 10s;      // with pings at half of it: a silent, dead fleetd is noticed
  t.keep_alive_pings = true;
  std::string token;
  if (auto it = sim_.access.robots.find(name); it != sim_.access.robots.end()) token = it->second;
  c.with([&](auto& ws) {
    ws.set_option(t);
    ws.read_message_max(kMessageLimit);
    ws.set_option(websocket::stream_base::decorator([token](websocket::request_type& r) {
      r.set(http::field::user_agent, "fleetsim");
      if (!token.empty()) r.set(http::field::authorization, "Bearer " + token);
    }));
  });
  websocket::response_type res;
  // named: the operation starts at the co_await, after the lambda has returned
  const std::string host = url.host + ":" + std::to_string(url.port), target = "/ws/robots/" + name;
  auto [hec] = co_await c.with([&](auto& ws) { return ws.async_handshake(res, host, target, tuple_awaitable); });
  if (hec) {
    if (hec == websocket::error::upgrade_declined) {
      // 404: fleetd's world has no such robot, 401/403: no or the wrong token; retrying will not help
      fatal = res.result_int() / 100 == 4;
      std::string body = res.body();
      try {
        auto e = json::parse(body).at("error");
        body = e.value("code", "") + ": " + e.value("message", "");
      } catch (const std::exception&) {}
      co_return "handshake refused with HTTP " + std::to_string(res.result_int()) + " " + body;
    }
    co_return "handshake: " + lower_first(hec.message());
  }
  // hello goes before anything queued while disconnected
  auto hello = dump({{"type", "hello"}, {"robot", name}, {"protocol", 1}, {"place", place_}});
  auto [wec, wn] = co_await c.with([&](auto& ws) { return ws.async_write(net::buffer(hello), tuple_awaitable); });
  (void)wn;
  if (wec) co_return "hello: " + lower_first(wec.message());
  co_return std::string{};
}

awaitable<void> Robot::run() {
  auto backoff = 100ms;
  int attempts = 0;
  while (!stopping_) {
    auto c = std::make_shared<Conn>(strand, sim_.access.tls);
    bool fatal = false;
    auto err = co_await connect(*c, fatal);
    if (stopping_) break;
    if (!err.empty()) {
      if (fatal) {
        sim_.finish(input_error, name + ": fleetd refused the robot session: " + err);
        break;
      }
      if (attempts++ % 10 == 0) sim_.note(name + ": cannot connect to " + sim_.url.text + ": " + err + " (retrying)");
      backoff_timer_.expires_after(backoff);
      co_await backoff_timer_.async_wait(tuple_awaitable);
      backoff = std::min<std::chrono::milliseconds>(backoff * 2, 2s);
      continue;
    }
    attempts = 0;
    backoff = 100ms;
    conn_ = c;
    net::co_spawn(strand, writer(c), net::detached);
    net::co_spawn(strand, heartbeat(c), net::detached);
    co_await reader(c);
    c->open = false;
    if (conn_ == c) conn_.reset();
    beast::error_code ignored;
    c->lowest().socket().close(ignored);
    writer_wake_.cancel();
    heartbeat_timer_.cancel();
    if (stopping_) break;
    if (replaced_) {
      sim_.note(name + ": another session took this robot over; fleetsim stops simulating it");
      break;
    }
    sim_.note(name + ": connection to fleetd lost; reconnecting");
    backoff_timer_.expires_after(backoff);
    co_await backoff_timer_.async_wait(tuple_awaitable);
  }
  sim_.robot_done();
}

awaitable<void> Robot::reader(std::shared_ptr<Conn> c) {
  beast::flat_buffer buffer;
  while (c->open) {
    auto [ec, n] = co_await c->with([&](auto& ws) { return ws.async_read(buffer, tuple_awaitable); });
    (void)n;
    if (ec) {
      if (!stopping_ && ec != websocket::error::closed && ec != net::error::operation_aborted)
        sim_.note(name + ": read: " + lower_first(ec.message()));
      if (ec == websocket::error::closed && !stopping_) {
        const std::string why(c->reason().reason.c_str());
        sim_.note(name + ": fleetd closed the session (" + std::to_string(c->reason().code) + " " + why + ")");
        // another client took over this robot: reconnecting would only take it back and forth
        if (c->reason().code == websocket::close_code::policy_error && why.find("replaced") != std::string::npos)
          replaced_ = true;
      }
      co_return;
    }
    auto text = beast::buffers_to_string(buffer.data());
    buffer.consume(buffer.size());
    handle(text);
  }
}

awaitable<void> Robot::writer(std::shared_ptr<Conn> c) {
  while (c->open) {
    if (outbox_.empty()) {
      if (stopping_) break;
      writer_wake_.expires_at(Clock::time_point::max());
      co_await writer_wake_.async_wait(tuple_awaitable);
      continue;
    }
    auto msg = std::move(outbox_.front());
    outbox_.pop_front();
    auto [ec, n] = co_await c->with([&](auto& ws) { return ws.async_write(net::buffer(msg), tuple_awaitable); });
    (void)n;
    if (ec) {
      // kept for the next session unless it is a heartbeat (stale by then)
      if (msg.find("\"heartbeat\"") == std::string::npos) outbox_.push_front(std::move(msg));
      c->open = false;
      beast::error_code ignored;
      c->lowest().socket().close(ignored);
      co_return;
    }
  }
  if (c->open && stopping_) {
    auto [ec] =
        co_await c->with([&](auto& ws) { return ws.async_close(websocket::close_code::normal, tuple_awaitable); });
    (void)ec;  // the reader sees the end
  }
}

awaitable<void> Robot::heartbeat(std::shared_ptr<Conn> c) {
  while (c->open && !stopping_) {
    heartbeat_timer_.expires_after(heartbeat_every_);
    co_await heartbeat_timer_.async_wait(tuple_awaitable);
    if (!c->open || stopping_) break;
    if (conn_ == c) send({{"type", "heartbeat"}, {"place", place_}});
  }
}

void Robot::send(const json& j) {
  if (outbox_.size() >= kOutboxLimit) {
    // fleetd is not reading: drop the session (the queue is kept bounded), reconnect later
    sim_.note(name + ": " + std::to_string(kOutboxLimit) + " messages unsent; dropping the session");
    if (conn_) {
      conn_->open = false;
      beast::error_code ignored;
      conn_->lowest().socket().close(ignored);
    }
    return;
  }
  outbox_.push_back(dump(j));
  writer_wake_.cancel();
}

void Robot::send_final(const std::string& action_id, const json& j) {
  auto text = dump(j);
  if (final_reports_.emplace(action_id, text).second) final_order_.push_back(action_id);
  while (final_order_.size() > kFinalKept) {
    final_reports_.erase(final_order_.front());
    final_order_.pop_front();
  }
  send(j);
}

void Robot::handle(const std::string& text) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error&) {
    sim_.note(name + ": fleetd sent a message that is not JSON: " + text.substr(0, 120));
    return;
  }
  auto type = j.value("type", std::string{});
  if (type == "welcome") {
    auto hb = j.value("heartbeat_timeout_ms", std::int64_t{3000});
    heartbeat_every_ = std::chrono::milliseconds(std::clamp<std::int64_t>(hb / 3, 50, 5000));
    heartbeat_timer_.cancel();  // the next one on the new interval
    paused_ = j.value("paused", false);
    auto place = j.value("place", std::string{});
    if (!place.empty() && place != place_) sim_.note(name + ": fleetd has it in " + place + ", it is in " + place_);
    for (const auto& a : j.value("actions", json::array())) {
      auto m = parse_action(a);
      if (!m) continue;
      if (auto done = final_reports_.find(m->id); done != final_reports_.end()) {
        // finished here, but fleetd still has it in flight: its report was lost (fleetd restarted). If
        // fleetd has it as released, the start was lost too: a completion before it would be out of order
        sim_.note(name + ": fleetd still has " + m->id + " in flight; reporting its end again");
        if (a.value("state", std::string{}) == "released") send({{"type", "action_started"}, {"action_id", m->id}});
        send(json::parse(done->second));
        continue;
      }
      enqueue(*m);
    }
    changed_now();
  } else if (type == "action") {
    if (auto m = parse_action(j))
      enqueue(*m);
    else
      sim_.note(name + ": unreadable action: " + text.substr(0, 200));
  } else if (type == "cancel") {
    auto id = j.value("action_id", std::string{});
    auto it = std::find_if(queue_.begin(), queue_.end(), [&](const ActionMsg& a) { return a.id == id; });
    if (it != queue_.end()) {
      sim_.event(name, "cancelled", &*it, j.value("reason", std::string{}));
      queue_.erase(it);
    } else if (current_ && *current_ == id) {
      // already under way: it finishes and its end is reported (fleetd counts it)
      sim_.note(name + ": cancel of " + id + " arrived after it started; finishing it");
    }
  } else if (type == "stop") {
    paused_ = true;
    action_timer_.cancel();
    sim_.event(name, "stop", nullptr, j.value("reason", std::string{}));
  } else if (type == "resume") {
    paused_ = false;
    changed_now();
    sim_.event(name, "resume", nullptr);
  } else if (type == "error") {
    sim_.note(name + ": fleetd reports " + j.value("code", std::string{}) + ": " + j.value("message", std::string{}) +
              (j.contains("field") ? " (" + j.value("field", std::string{}) + ")" : std::string{}));
  } else {
    sim_.note(name + ": unknown message type '" + type + "'");
  }
}

void Robot::enqueue(const ActionMsg& a) {
  if (known_.count(a.id)) return;  // a welcome after a reconnect repeats what we have
  if (queue_.size() >= kQueueLimit) {
    sim_.note(name + ": action queue full; ignoring " + a.id);
    return;
  }
  known_.insert(a.id);
  queue_.push_back(a);
  sim_.first_action();
  changed_now();
}

awaitable<void> Robot::wait_changed() {
  changed_.expires_at(Clock::time_point::max());
  co_await changed_.async_wait(tuple_awaitable);
}

awaitable<bool> Robot::run_for(std::chrono::microseconds d) {
  auto remaining = d;
  for (;;) {
    if (stopping_) co_return false;
    if (paused_) {
      co_await wait_changed();
      continue;
    }
    auto deadline = Clock::now() + remaining;
    action_timer_.expires_at(deadline);
    auto [ec] = co_await action_timer_.async_wait(tuple_awaitable);
    if (!ec) co_return !stopping_;
    remaining = std::max(std::chrono::microseconds(0),
                         std::chrono::duration_cast<std::chrono::microseconds>(deadline - Clock::now()));
  }
}

awaitable<void> Robot::executor() {
  while (!stopping_) {
    if (queue_.empty() || paused_ || broken_) {
      co_await wait_changed();
      continue;
    }
    auto a = std::move(queue_.front());
    queue_.pop_front();
    co_await execute(std::move(a));
  }
}

awaitable<void> Robot::resolve_percent(const ActionMsg& a) {
  bool need = false;
  for (const auto& t : triggers_)
    if (!t.fired && t.f.percent && t.plan != a.plan) need = true;
  if (!need || a.plan < 0) co_return;
  double span_start = 0, span_end = -1;
  try {
    auto body = co_await http_get(sim_.url, sim_.access, "/api/v1/plans/" + std::to_string(a.plan));
    auto j = json::parse(body);
    const json* mine = nullptr;  // API 1.2: [{robot, actions}]; before it, an object keyed by robot name
    const auto& robots = j.at("robots");
    if (robots.is_object() && robots.contains(name)) mine = &robots.at(name);
    if (robots.is_array())
      for (const auto& r : robots)
        if (r.value("robot", "") == name) mine = &r.at("actions");
    if (mine) {
      bool first = true;
      for (const auto& x : *mine) {
        double s = x.at(x.contains("planned_start_ms") ? "planned_start_ms" : "start_ms").get<double>(),
               e = s + x.at("duration_ms").get<double>();
        if (first || s < span_start) span_start = s;
        if (first || e > span_end) span_end = e;
        first = false;
      }
    }
  } catch (const std::exception& e) {
    sim_.note(name + ": cannot read plan " + std::to_string(a.plan) + " for a percentage failure: " + e.what());
  }
  for (auto& t : triggers_) {
    if (t.fired || !t.f.percent || t.plan == a.plan) continue;
    t.plan = a.plan;
    t.at_ms = span_end < span_start ? -1 : span_start + t.f.at / 100.0 * (span_end - span_start);
  }
}

awaitable<void> Robot::execute(ActionMsg a) {
  current_ = a.id;
  struct Reset {
    std::optional<std::string>& c;
    ~Reset() { c.reset(); }
  } reset{current_};

  if (!delay_done_) {
    delay_done_ = true;
    if (delay_s_ > 0) {
      sim_.event(name, "delay", &a, "starts " + fmt3(delay_s_) + " s late");
      if (!co_await run_for(std::chrono::microseconds(static_cast<std::int64_t>(delay_s_ * 1e6 / sim_.opt.speedup))))
        co_return;
    }
  }
  co_await resolve_percent(a);
  if (stopping_) co_return;

  // speed noise scales a move's speed; the sim length of this run of it
  double factor = 1.0;
  if (a.move() && sim_.opt.noise > 0)
    factor = std::uniform_real_distribution<double>(1 - sim_.opt.noise, 1 + sim_.opt.noise)(rng_);
  const double sim_len_s = static_cast<double>(a.duration_ms) / 1000.0 / factor;
  const double now_s = sim_.sim_s();

  // ---- blocked?
  if (a.move()) {
    std::optional<json> blocked = sim_.global_block(a.from, a.to, now_s);
    std::string because;
    for (auto& t : triggers_) {
      if (blocked || t.fired || t.f.kind != Failure::Kind::block) continue;
      bool hit = t.f.percent ? (t.plan == a.plan && t.at_ms >= 0 &&
                                static_cast<double>(a.planned_start_ms + a.duration_ms) > t.at_ms)
                             : now_s >= t.f.at;
      if (hit) {
        t.fired = true;
        blocked = json{{"connection", {{"from", a.from}, {"to", a.to}}}};
        because = t.f.source;
      }
    }
    if (blocked) {
      json msg = {{"type", "action_failed"}, {"action_id", a.id}, {"reason", "blocked"}};
      msg.update(*blocked);
      std::string what = blocked->contains("place")
                             ? "place " + (*blocked)["place"].get<std::string>()
                             : "connection " + (*blocked)["connection"]["from"].get<std::string>() + "-" +
                                   (*blocked)["connection"]["to"].get<std::string>();
      msg["message"] = what + " blocked (fleetsim" + (because.empty() ? std::string{} : ": " + because) + ")";
      sim_.event(name, "blocked", &a, what);
      send_final(a.id, msg);
      ++failed;
      co_return;
    }
  }

  // ---- breaks down during it?
  std::optional<double> breaks_at;  // fraction of the action done when it breaks
  std::string break_source;
  for (auto& t : triggers_) {
    if (breaks_at || t.fired || t.f.kind != Failure::Kind::breakdown) continue;
    if (t.f.percent) {
      if (t.plan == a.plan && t.at_ms >= 0 && static_cast<double>(a.planned_start_ms + a.duration_ms) > t.at_ms) {
        double f = a.duration_ms > 0
                       ? (t.at_ms - static_cast<double>(a.planned_start_ms)) / static_cast<double>(a.duration_ms)
                       : 0;
        breaks_at = std::clamp(f, 0.0, 1.0);
      }
    } else if (now_s >= t.f.at) {
      breaks_at = 0.0;
    } else if (now_s + sim_len_s > t.f.at) {
      breaks_at = (t.f.at - now_s) / sim_len_s;
    }
    if (breaks_at) {
      t.fired = true;
      break_source = t.f.source;
    }
  }

  // ---- start
  {
    std::optional<std::string> violation, remark;
    {
      std::lock_guard lk(sim_.mu);
      std::string note;
      if (a.move())
        violation = sim_.occupancy.start_move(name, a.from, a.to, &note);
      else if (!a.place.empty())
        remark = sim_.occupancy.check_at(name, a.place);
      if (!note.empty()) remark = note;
    }
    sim_.event(name, "start", &a);
    if (violation) sim_.violation(*violation);
    if (remark) sim_.note("note: " + *remark);
  }
  send({{"type", "action_started"}, {"action_id", a.id}});
  const double wall_s = sim_len_s / sim_.opt.speedup * (breaks_at ? *breaks_at : 1.0);
  if (!co_await run_for(std::chrono::microseconds(static_cast<std::int64_t>(wall_s * 1e6)))) co_return;

  if (breaks_at) {
    if (a.move()) {
      std::lock_guard lk(sim_.mu);
      sim_.occupancy.abort_move(name, a.from, a.to);  // stopped before arriving: fleetd keeps it where it left
    }
    broken_ = true;
    sim_.event(name, "breakdown", &a, break_source);
    send_final(a.id, {{"type", "action_failed"},
                      {"action_id", a.id},
                      {"reason", "breakdown"},
                      {"message", "simulated breakdown (fleetsim: " + break_source + ")"}});
    ++failed;
    co_return;
  }
  if (a.move()) {
    std::optional<std::string> violation;
    {
      std::lock_guard lk(sim_.mu);
      violation = sim_.occupancy.end_move(name, a.from, a.to);
      place_ = a.to;
    }
    if (violation) sim_.violation(*violation);
  }
  sim_.event(name, "end", &a);
  send_final(a.id, {{"type", "action_completed"}, {"action_id", a.id}});
  ++completed;
}

void Robot::shutdown() {
  stopping_ = true;
  changed_.cancel();
  action_timer_.cancel();
  heartbeat_timer_.cancel();
  backoff_timer_.cancel();
  writer_wake_.cancel();  // the writer sends a close frame
}

void Robot::force_close() {
  if (!conn_) return;
  conn_->open = false;
  beast::error_code ignored;
  conn_->lowest().socket().close(ignored);
}

// ---------------------------------------------------------------------------- Sim
void Sim::event(const std::string& robot, const std::string& what, const ActionMsg* a, const std::string& detail) {
  auto w = wall_s(), s = sim_s();
  std::lock_guard lk(mu);
  if (!opt.quiet) {
    char head[96];
    std::snprintf(head, sizeof head, "%9.3f %9.3f  %-10s %-10s %-9s ", w, s, robot.c_str(), what.c_str(),
                  a ? a->id.c_str() : "-");
    std::cout << head;
    if (a) {
      std::cout << a->type << " " << a->where();
      if (!a->object.empty()) std::cout << " [" << a->object << "]";
      if (what == "start") std::cout << " (planned " << fmt_s(static_cast<double>(a->duration_ms) / 1000.0) << " s)";
    }
    if (!detail.empty()) std::cout << (a ? "  " : "") << detail;
    std::cout << "\n";
  }
  if (timeline_) {
    json j = {{"wall_s", w}, {"sim_s", s}, {"robot", robot}, {"event", what}};
    if (a) {
      j["action"] = a->id;
      j["type"] = a->type;
      if (a->move()) {
        j["from"] = a->from;
        j["to"] = a->to;
      } else if (!a->place.empty()) {
        j["place"] = a->place;
      }
    }
    if (!detail.empty()) j["detail"] = detail;
    *timeline_ << dump(j) << "\n";
  }
}

std::optional<json> Sim::global_block(const std::string& from, const std::string& to, double now_s) const {
  for (const auto& f : global_blocks_) {
    if (now_s < f.at) continue;
    if (f.target == Failure::Target::connection && ((f.from == from && f.to == to) || (f.from == to && f.to == from)))
      return json{{"connection", {{"from", from}, {"to", to}}}};
    if (f.target == Failure::Target::place && f.place == to) return json{{"place", to}};
  }
  return std::nullopt;
}

void Sim::finish(int code, const std::string& why) {
  if (finished_.exchange(true)) return;
  exit_code_ = code;
  note(why);
  net::post(main_, [this] {
    boost::system::error_code ignored;
    signals_.cancel(ignored);
    timeout_timer_.cancel();
    poll_timer_.cancel();
    if (follow_ws_) {
      boost::system::error_code ec;
      beast::get_lowest_layer(*follow_ws_).socket().close(ec);
    }
    for (auto& r : robots_) net::post(r->strand, [r] { r->shutdown(); });
    if (live_robots_ == 0) return;
    // bounded: close frames get 2 s, then sockets are closed
    guard_timer_.expires_after(2s);
    guard_timer_.async_wait([this](boost::system::error_code ec) {
      if (ec) return;
      for (auto& r : robots_) net::post(r->strand, [r] { r->force_close(); });
      guard_timer_.expires_after(3s);
      guard_timer_.async_wait([this](boost::system::error_code ec2) {
        if (!ec2) ioc_.stop();
      });
    });
  });
}

void Sim::robot_done() {
  if (--live_robots_ == 0 && finished_) net::post(main_, [this] { guard_timer_.cancel(); });
}

awaitable<void> Sim::start() {
  // ---- the world
  fleetd::core::WorldSpec spec;
  try {
    if (!opt.world_file.empty()) {
      spec = fleetd::json::load_world_file(opt.world_file).spec();
    } else {
      auto body = co_await http_get(url, access, "/api/v1/world");
      spec = fleetd::json::world_from_json(body);
    }
  } catch (const Unreachable& e) {
    finish(unreachable, e.what());
    co_return;
  } catch (const HttpError& e) {
    finish(e.status / 100 == 4 ? input_error : internal_error, std::string("fleetd: ") + e.what());
    co_return;
  } catch (const fleetd::json::JsonError& e) {
    finish(input_error, std::string("world: ") + e.what());
    co_return;
  } catch (const std::exception& e) {
    finish(input_error, std::string("world: ") + e.what());
    co_return;
  }
  WorldNames names;
  for (const auto& r : spec.robots) names.robots.push_back(r.name);
  for (const auto& p : spec.places) names.places.push_back(p.name);
  for (const auto& c : spec.connections) names.connections.emplace_back(c.from, c.to);
  Options o = opt;
  try {
    resolve_failures(o, names);
  } catch (const OptionError& e) {
    finish(input_error, e.what());
    co_return;
  }
  for (const auto& f : o.failures)
    if (f.target != Failure::Target::robot) global_blocks_.push_back(f);
  {
    std::lock_guard lk(mu);
    for (const auto& r : spec.robots) occupancy.place(r.name, r.place);
  }
  for (const auto& r : spec.robots) {
    if (!o.robots.empty() && std::find(o.robots.begin(), o.robots.end(), r.name) == o.robots.end()) continue;
    std::vector<Failure> mine;
    for (const auto& f : o.failures)
      if (f.target == Failure::Target::robot && f.robot == r.name) mine.push_back(f);
    auto d = o.delays.count(r.name) ? o.delays.at(r.name) : 0.0;
    robots_.push_back(std::make_shared<Robot>(*this, r.name, r.place, d, std::move(mine), o.seed));
  }
  if (robots_.empty()) {
    finish(input_error, "the world has no robots to simulate");
    co_return;
  }
  {
    std::lock_guard lk(mu);
    std::cerr << "fleetsim: world '" << spec.name << "', " << robots_.size() << " robot(s) against " << url.text
              << ", speedup " << opt.speedup << (opt.noise > 0 ? ", noise " + fmt_s(opt.noise) : std::string{}) << "\n";
    if (!opt.quiet) std::cout << "   wall_s     sim_s  robot      event      action    what\n" << std::flush;
  }
  live_robots_ = static_cast<int>(robots_.size());
  for (auto& r : robots_) {
    auto report = [this, name = r->name](const std::exception_ptr& e) {
      if (!e) return;
      try {
        std::rethrow_exception(e);
      } catch (const std::exception& x) {
        finish(internal_error, name + ": internal error: " + x.what());
      }
    };
    net::co_spawn(r->strand, r->run(), report);
    net::co_spawn(r->strand, r->executor(), report);
  }
  std::set<std::string> others;
  for (const auto& r : spec.robots)
    if (std::none_of(robots_.begin(), robots_.end(), [&](const auto& x) { return x->name == r.name; }))
      others.insert(r.name);
  if (!others.empty()) {
    {
      std::lock_guard lk(mu);
      for (const auto& r : others) occupancy.follow(r);
    }
    note("following " + std::to_string(others.size()) + " robot(s) fleetsim does not simulate through fleetd's events");
    net::co_spawn(main_, follow_others(std::move(others)), net::detached);
  }
  if (opt.until_complete) net::co_spawn(main_, poll_missions(), net::detached);
}

awaitable<void> Sim::follow_others(std::set<std::string> others) {
  auto backoff = 100ms;
  while (!finished_) {
    auto err = co_await follow_once(others);
    if (finished_) break;
    note("event stream: " + (err.empty() ? std::string("closed") : err) +
         " (reconnecting; moves of followed robots meanwhile are missed)");
    net::steady_timer timer(main_);
    timer.expires_after(backoff);
    co_await timer.async_wait(tuple_awaitable);
    backoff = std::min<std::chrono::milliseconds>(backoff * 2, 2s);
  }
}

awaitable<std::string> Sim::follow_once(const std::set<std::string>& others) {
  websocket::stream<beast::tcp_stream> ws(main_);
  follow_ws_ = &ws;
  struct Forget {
    websocket::stream<beast::tcp_stream>*& p;
    ~Forget() { p = nullptr; }
  } forget{follow_ws_};
  if (finished_) co_return std::string{};
  tcp::resolver resolver(main_);
  auto [rec, results] = co_await resolver.async_resolve(url.host, std::to_string(url.port), tuple_awaitable);
  if (rec) co_return lower_first(rec.message());
  auto& layer = beast::get_lowest_layer(ws);
  layer.expires_after(kConnectTimeout);
  auto [cec, ep] = co_await layer.async_connect(results, tuple_awaitable);
  (void)ep;
  if (cec) co_return lower_first(cec.message());
  layer.expires_never();
  websocket::stream_base::timeout t{};
  t.handshake_timeout = 5s;
  t.idle_timeout = 10s;
  t.keep_alive_pings = true;
  ws.set_option(t);
  ws.read_message_max(kMessageLimit);
  ws.set_option(websocket::stream_base::decorator(
      [](websocket::request_type& r) { r.set(http::field::user_agent, "fleetsim"); }));
  auto [hec] =
      co_await ws.async_handshake(url.host + ":" + std::to_string(url.port),
                                  "/ws/events?kinds=action_started,action_completed,action_failed", tuple_awaitable);
  if (hec) co_return "handshake: " + lower_first(hec.message());
  beast::flat_buffer buffer;
  while (!finished_) {
    auto [ec, n] = co_await ws.async_read(buffer, tuple_awaitable);
    (void)n;
    if (ec) co_return lower_first(ec.message());
    json j;
    try {
      j = json::parse(beast::buffers_to_string(buffer.data()));
    } catch (const std::exception&) {
      j = json::object();
    }
    buffer.consume(buffer.size());
    if (j.value("type", std::string{}) != "event" || !j.contains("data") || !j["data"].is_object()) continue;
    const auto& d = j["data"];
    const auto robot = d.value("robot", std::string{});
    if (!others.count(robot) || !d.contains("args") || !d["args"].is_object()) continue;
    const auto& args = d["args"];
    if (!args.contains("from") || !args.contains("to") || !args["from"].is_string() || !args["to"].is_string())
      continue;
    const auto from = args["from"].get<std::string>(), to = args["to"].get<std::string>();
    const auto kind = j.value("kind", std::string{});
    std::optional<std::string> violation;
    {
      std::lock_guard lk(mu);
      if (kind == "action_started")
        violation = occupancy.start_move(robot, from, to);
      else if (kind == "action_completed")
        violation = occupancy.end_move(robot, from, to);
      else if (kind == "action_failed")
        occupancy.abort_move(robot, from, to);
    }
    if (violation) this->violation(*violation);
  }
  co_return std::string{};
}

awaitable<void> Sim::poll_missions() {
  int misses = 0;
  while (!finished_) {
    poll_timer_.expires_after(250ms);
    co_await poll_timer_.async_wait(tuple_awaitable);
    if (finished_) break;
    std::map<std::string, int> counts;
    std::vector<std::string> unfinished_why;
    std::int64_t total = 0;
    try {
      std::int64_t offset = 0;
      for (;;) {
        auto j =
            json::parse(co_await http_get(url, access, "/api/v1/missions?limit=1000&offset=" + std::to_string(offset)));
        total = j.at("total").get<std::int64_t>();
        const auto& ms = j.at("missions");
        for (const auto& m : ms) {
          auto st = m.value("status", std::string{});
          ++counts[st];
          if (st == "failed" || st == "cancelled")
            unfinished_why.push_back(
                m.value("id", std::string{}) + " " + st +
                (m.contains("reason") && m["reason"].is_string() ? ": " + m["reason"].get<std::string>() : ""));
        }
        offset += static_cast<std::int64_t>(ms.size());
        if (ms.empty() || offset >= total) break;
      }
      misses = 0;
    } catch (const Unreachable& e) {
      if (++misses >= 40) finish(unreachable, std::string(e.what()) + " (for 10 s)");
      continue;
    } catch (const std::exception& e) {
      if (++misses >= 40) finish(internal_error, std::string("cannot follow the missions: ") + e.what());
      continue;
    }
    if (total == 0) continue;
    std::string progress = "missions: " + std::to_string(total);
    for (const auto& [st, n] : counts) progress += ", " + std::to_string(n) + " " + st;
    if (progress != last_progress_) {
      last_progress_ = progress;
      note(progress);
    }
    int terminal = counts["completed"] + counts["failed"] + counts["cancelled"];
    if (terminal < total) continue;
    if (counts["completed"] == total) {
      finish(ok, "all " + std::to_string(total) + " missions completed");
    } else {
      std::string list;
      for (const auto& w : unfinished_why) list += "\n  " + w;
      finish(missions_failed,
             "every mission ended, " + std::to_string(total - counts["completed"]) + " not completed:" + list);
    }
  }
}

int Sim::run() {
  if (!opt.timeline_file.empty()) {
    timeline_.emplace(opt.timeline_file, std::ios::binary | std::ios::trunc);
    if (!*timeline_) {
      std::cerr << "fleetsim: cannot write " << opt.timeline_file << "\n";
      return input_error;
    }
  }
  signals_.async_wait([this](boost::system::error_code ec, int sig) {
    if (ec) return;
    finish(opt.until_complete ? timed_out : ok, sig == SIGINT ? "interrupted (SIGINT)" : "terminated (SIGTERM)");
  });
  if (opt.timeout_s > 0) {
    timeout_timer_.expires_after(std::chrono::milliseconds(static_cast<std::int64_t>(opt.timeout_s * 1000)));
    timeout_timer_.async_wait([this](boost::system::error_code ec) {
      if (ec) return;
      finish(opt.until_complete ? timed_out : ok,
             "timeout after " + fmt_s(opt.timeout_s) + " s" +
                 (opt.until_complete ? " before every mission was completed" : ""));
    });
  }
  net::co_spawn(main_, start(), [this](const std::exception_ptr& e) {
    if (!e) return;
    try {
      std::rethrow_exception(e);
    } catch (const std::exception& x) {
      finish(internal_error, std::string("internal error: ") + x.what());
    }
  });
  std::vector<std::thread> extra;
  for (int i = 1; i < opt.threads; ++i) extra.emplace_back([this] { ioc_.run(); });
  ioc_.run();
  for (auto& t : extra) t.join();
  const bool forced = live_robots_ > 0;

  // ---- summary
  int code = exit_code_;
  std::size_t violations = 0;
  {
    std::lock_guard lk(mu);
    violations = occupancy.violations().size();
    std::cerr << "fleetsim: summary after " << fmt_s(wall_s()) << " s wall, " << fmt_s(sim_s()) << " s sim:\n";
    for (const auto& r : robots_)
      std::cerr << "  " << r->name << ": " << r->completed << " action(s) completed, " << r->failed << " failed\n";
    if (violations == 0)
      std::cerr << "  safety: no two robots were in one place\n";
    else
      std::cerr << "  safety: " << violations << " SAFETY VIOLATION(s) (see above)\n";
  }
  if (violations > 0 && code != input_error && code != unreachable && code != internal_error) code = safety_violation;
  if (timeline_) timeline_->flush();
  std::cout.flush();
  if (forced) {
    // sessions that did not close in time: leave without unwinding their suspended coroutines
    std::cerr.flush();
    std::_Exit(code);
  }
  return code;
}

}  // namespace

int run(Options options) {
  try {
    Sim sim(std::move(options));
    return sim.run();
  } catch (const std::invalid_argument& e) {
    std::cerr << "fleetsim: " << e.what() << "\n";
    return input_error;
  }
}

}  // namespace fleetsim
