// fleet-bench http / robots (see server_bench.hpp). Three roles, each its own process:
//   orchestrator (`http`, `robots`): starts fleetd and the helpers, checks durability, prints the table
//   load (`_http-load`, `_robots-load`): one io_context, C++20 coroutines, one strand per connection
//   ceiling (`_http-serve`): a minimal Beast server that answers every request with the bytes fleetd answered
//   durable floor (`_http-durable`): the ceiling, storing each body in SQLite by a group commit before it answers
// Every loop is bounded by a count and a deadline; every socket op has a timeout; only 127.0.0.1 is used.
#include "server_bench.hpp"

#include <fleetd/api/http_client.hpp>

#include <boost/asio/as_tuple.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <sqlite3.h>

#include <fcntl.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace fleetd::bench {
namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace fs = std::filesystem;
using tcp = net::ip::tcp;
using net::awaitable;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

constexpr auto tuple_awaitable = net::as_tuple(net::use_awaitable);
constexpr auto kIoTimeout = 10s;  // any one socket operation of the load

#ifdef FLEETD_BINARY
constexpr const char* kDefaultFleetd = FLEETD_BINARY;
#else
constexpr const char* kDefaultFleetd = "fleetd";
#endif
#ifdef FLEETCTL_BINARY
constexpr const char* kDefaultFleetctl = FLEETCTL_BINARY;
#else
constexpr const char* kDefaultFleetctl = "fleetctl";
#endif

// ------------------------------------------------------------------------------------------ small helpers

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

/// p50/p90/p99/max of latencies in milliseconds (nearest rank).
json latency_summary(std::vector<double> v) {
  if (v.empty()) return {{"count", 0}, {"p50_ms", 0}, {"p90_ms", 0}, {"p99_ms", 0}, {"max_ms", 0}};
  std::sort(v.begin(), v.end());
  auto at = [&](double q) {
    return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
  };
  return {{"count", v.size()}, {"p50_ms", at(0.50)}, {"p90_ms", at(0.90)}, {"p99_ms", at(0.99)}, {"max_ms", v.back()}};
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string self_exe() { return fs::read_symlink("/proc/self/exe").string(); }

std::string loadavg() {
  auto s = read_text("/proc/loadavg");
  auto sp = s.find(' ', s.find(' ', s.find(' ') + 1) + 1);
  return s.substr(0, sp);
}

/// A field of /proc/PID/status in KiB (VmHWM: peak resident set, VmRSS: now), -1 if unreadable.
long proc_status_kib(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind(field + ":", 0) == 0) return std::strtol(line.c_str() + field.size() + 1, nullptr, 10);
  return -1;
}

/// CPU seconds (user + system) a process has used so far, from /proc/PID/stat; -1 if unreadable.
double proc_cpu_s(pid_t pid) {
  auto s = read_text("/proc/" + std::to_string(pid) + "/stat");
  auto rp = s.rfind(')');
  if (rp == std::string::npos) return -1;
  std::istringstream in(s.substr(rp + 2));
  std::string f;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && in >> f; ++i) {  // fields 14 and 15: utime, stime in clock ticks
    if (i == 14) utime = std::stod(f);
    if (i == 15) stime = std::stod(f);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

double self_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  auto s = [](timeval t) { return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_usec) / 1e6; };
  return s(u.ru_utime) + s(u.ru_stime);
}

/// Pins every thread of `pid` (0: this process; new threads inherit) to `cpu`; false if it could not.
bool pin_to_cpu(pid_t pid, int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  if (pid == 0) return sched_setaffinity(0, sizeof set, &set) == 0;
  bool ok = true;
  std::error_code ec;
  for (const auto& t : fs::directory_iterator("/proc/" + std::to_string(pid) + "/task", ec))
    ok = sched_setaffinity(static_cast<pid_t>(std::stol(t.path().filename().string())), sizeof set, &set) == 0 && ok;
  return ok && !ec;
}

/// 1,000 robots need 1,000 sockets in the load and in fleetd: raise the soft limit to the hard one (inherited).
void raise_fd_limit() {
  rlimit r{};
  if (getrlimit(RLIMIT_NOFILE, &r) == 0 && r.rlim_cur < r.rlim_max) {
    r.rlim_cur = r.rlim_max;
    setrlimit(RLIMIT_NOFILE, &r);
  }
}

/// A temporary directory, removed with everything in it unless kept (--keep, to read fleetd's log).
class TempDir {
 public:
  explicit TempDir(bool keep) : keep_(keep) {
    std::string tmpl = (fs::temp_directory_path() / "fleet-bench-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    if (keep_)
      std::fprintf(stderr, "fleet-bench: kept %s\n", path_.c_str());
    else
      fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }

 private:
  fs::path path_;
  bool keep_;
};

/// A child process: stderr (and stdout unless piped) go to `log`. Killed and reaped on destruction.
class Child {
 public:
  Child(const std::vector<std::string>& argv, const fs::path& log, bool pipe_stdout) {
    int fds[2] = {-1, -1};
    if (pipe_stdout && pipe2(fds, O_CLOEXEC) != 0) throw std::runtime_error("pipe failed");
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (pipe_stdout)
      posix_spawn_file_actions_adddup2(&fa, fds[1], 1);
    else
      posix_spawn_file_actions_adddup2(&fa, 2, 1);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    int rc = posix_spawn(&pid_, args[0], &fa, nullptr, args.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    if (pipe_stdout) {
      close(fds[1]);
      out_ = fds[0];
    }
    if (rc != 0) {
      pid_ = -1;
      throw std::runtime_error("cannot start " + argv[0] + ": " + std::strerror(rc));
    }
  }
  ~Child() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (out_ >= 0) close(out_);
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  [[nodiscard]] pid_t pid() const { return pid_; }
  void signal(int sig) const {
    if (pid_ > 0) kill(pid_, sig);
  }
  /// The exit status (WEXITSTATUS, or 128 + signal) once it has ended within `timeout`, else nullopt.
  std::optional<int> wait_for(std::chrono::milliseconds timeout) {
    auto deadline = Clock::now() + timeout;
    while (pid_ > 0) {
      int st = 0;
      pid_t r = waitpid(pid_, &st, WNOHANG);
      if (r == pid_) {
        pid_ = -1;
        return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      }
      if (Clock::now() >= deadline) return std::nullopt;
      std::this_thread::sleep_for(10ms);
    }
    return std::nullopt;
  }
  /// SIGTERM, then SIGKILL after `grace`. Returns the exit status (137 when it had to be killed).
  int stop(std::chrono::milliseconds grace) {
    signal(SIGTERM);
    if (auto rc = wait_for(grace)) return *rc;
    signal(SIGKILL);
    return wait_for(5s).value_or(137);
  }
  /// Reads stdout up to a newline (or EOF) within `timeout`.
  std::string read_line(std::chrono::milliseconds timeout) { return read_until(timeout, true); }
  /// Reads stdout to EOF within `timeout`.
  std::string read_all(std::chrono::milliseconds timeout) { return read_until(timeout, false); }

 private:
  std::string read_until(std::chrono::milliseconds timeout, bool line) {
    std::string out;
    auto deadline = Clock::now() + timeout;
    char buf[4096];
    while (out_ >= 0 && !(line && out.find('\n') != std::string::npos)) {
      auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      if (left <= 0) break;
      pollfd p{out_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left)) <= 0) continue;
      auto n = read(out_, buf, line ? 1 : sizeof buf);  // a byte at a time for a line: never read past it
      if (n <= 0) break;
      out.append(buf, static_cast<std::size_t>(n));
    }
    return out;
  }
  pid_t pid_ = -1;
  int out_ = -1;
};

// ------------------------------------------------------------------------------------------ fleetd child

std::string tail_of(const fs::path& log, std::size_t n = 1500) {
  auto s = read_text(log);
  return s.size() > n ? s.substr(s.size() - n) : s;
}

struct Fleetd {
  std::unique_ptr<Child> proc;
  std::uint16_t port = 0;
  fs::path log;
};

/// `http --auth --tls`, `robots --auth --tls`: fleetd with authentication on (else --insecure-no-auth) and/or
/// TLS (a certificate made with the openssl command); the bench's own clients then send the bootstrap admin
/// token and speak TLS, and the load helpers get the token(s) and --tls (they do not check the certificate:
/// it is the bench's own, and the check is once per connection).
struct Security {
  bool auth = false, tls = false;
  std::string admin;
  api::ClientTls client;
};
Security g_sec;

std::unique_ptr<api::HttpClient> bench_client(std::uint16_t port, std::chrono::milliseconds timeout) {
  auto c = std::make_unique<api::HttpClient>("127.0.0.1", port, timeout, g_sec.client);
  if (!g_sec.admin.empty()) c->set_header("Authorization", "Bearer " + g_sec.admin);
  return c;
}

/// The load helpers' TLS context (--tls): TLS 1.2+, no certificate check (see Security).
std::optional<net::ssl::context> load_tls(bool tls) {
  if (!tls) return std::nullopt;
  std::optional<net::ssl::context> ctx(std::in_place, net::ssl::context::tls_client);
  ctx->set_verify_mode(net::ssl::verify_none);
  return ctx;
}
using TlsStream = beast::ssl_stream<beast::tcp_stream>;

/// Starts fleetd on 127.0.0.1, port 0; reads the port from its "fleetd listening on ADDR:PORT" log line and
/// waits for GET /healthz to answer 200.
Fleetd start_fleetd(const std::string& binary, const fs::path& db, const std::string& world, const fs::path& log,
                    unsigned io_threads) {
  if (!fs::exists(binary)) throw std::runtime_error("no fleetd at " + binary + " (build it, or pass --fleetd)");
  std::vector<std::string> argv{binary,
                                "--listen",
                                "127.0.0.1",
                                "--port",
                                "0",
                                "--db",
                                db.string(),
                                "--io-threads",
                                std::to_string(io_threads),
                                "--log-level",
                                "info"};
  if (!g_sec.auth) argv.emplace_back("--insecure-no-auth");
  if (g_sec.tls) {
    const auto cert = (db.parent_path() / "cert.pem").string(), key = (db.parent_path() / "key.pem").string();
    const auto cmd =
        "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 1 -subj /CN=localhost "
        "-addext subjectAltName=IP:127.0.0.1,DNS:localhost -keyout " +
        key + " -out " + cert + " 2>/dev/null";
    if (std::system(cmd.c_str()) != 0)
      throw std::runtime_error("openssl req failed (is the openssl package installed?)");
    argv.insert(argv.end(), {"--tls-cert", cert, "--tls-key", key});
    g_sec.client = {true, cert, false};
  }
  if (!world.empty()) argv.insert(argv.end(), {"--world", world});
  Fleetd f;
  f.log = log;
  std::size_t skip = fs::exists(log) ? fs::file_size(log) : 0;  // a restart appends to the same log
  f.proc = std::make_unique<Child>(argv, log, false);
  const std::string mark = "fleetd listening on ";
  auto deadline = Clock::now() + 60s;
  while (!f.port) {
    if (auto rc = f.proc->wait_for(20ms))
      throw std::runtime_error("fleetd exited with " + std::to_string(*rc) + ":\n" + tail_of(log));
    if (Clock::now() > deadline) throw std::runtime_error("fleetd did not report its port in 60 s:\n" + tail_of(log));
    auto text = read_text(log).substr(skip);
    if (auto at = text.find(mark); at != std::string::npos) {
      auto end = text.find_first_of(" \n", at + mark.size());
      auto addr = text.substr(at + mark.size(), end - at - mark.size());
      f.port = static_cast<std::uint16_t>(std::stoi(addr.substr(addr.rfind(':') + 1)));
    }
  }
  if (g_sec.auth) {  // written before fleetd listens
    g_sec.admin = read_text(db.string() + ".tokens.json.admin-token");
    while (!g_sec.admin.empty() && std::isspace(static_cast<unsigned char>(g_sec.admin.back()))) g_sec.admin.pop_back();
  }
  for (;;) {
    try {
      if (bench_client(f.port, 2s)->get("/healthz").status == 200) return f;
    } catch (const std::exception&) {}
    if (Clock::now() > deadline) throw std::runtime_error("fleetd /healthz did not answer 200:\n" + tail_of(log));
    std::this_thread::sleep_for(50ms);
  }
}

/// A counter or gauge from /metrics (summed over its labels), -1 if absent.
double metric(std::uint16_t port, const std::string& name) {
  std::istringstream in(bench_client(port, 5s)->get("/metrics").body);
  double sum = -1;
  for (std::string line; std::getline(in, line);)
    if (line.rfind(name, 0) == 0 && line.size() > name.size() && (line[name.size()] == ' ' || line[name.size()] == '{'))
      sum = std::max(sum, 0.0) + std::strtod(line.c_str() + line.rfind(' ') + 1, nullptr);
  return sum;
}

/// A histogram's cumulative buckets from /metrics (upper bound in seconds -> count), summed over its series.
std::map<double, double> histogram_buckets(std::uint16_t port, const std::string& name) {
  std::istringstream in(bench_client(port, 5s)->get("/metrics").body);
  std::map<double, double> out;
  const std::string prefix = name + "_bucket{";
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(prefix, 0) != 0) continue;
    auto le = line.find("le=\"");
    if (le == std::string::npos) continue;
    auto bound = line.substr(le + 4, line.find('"', le + 4) - le - 4);
    double b = bound == "+Inf" ? std::numeric_limits<double>::infinity() : std::strtod(bound.c_str(), nullptr);
    out[b] += std::strtod(line.c_str() + line.rfind(' ') + 1, nullptr);
  }
  return out;
}

/// The bucket bound under which a fraction q of the observations between two scrapes fall (an upper bound
/// on the q-quantile, in ms), or -1 without observations.
double quantile_bound_ms(const std::map<double, double>& before, const std::map<double, double>& after, double q) {
  auto at = [](const std::map<double, double>& m, double b) {
    auto it = m.find(b);
    return it == m.end() ? 0.0 : it->second;
  };
  double total = after.empty() ? 0 : after.rbegin()->second - at(before, after.rbegin()->first);
  if (total <= 0) return -1;
  for (const auto& [b, n] : after)
    if (n - at(before, b) >= q * total) return b * 1000.0;
  return -1;
}

/// Rows of the missions table, opened read-only after fleetd has stopped.
long long stored_missions(const fs::path& db) {
  sqlite3* h = nullptr;
  long long n = -1;
  if (sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(h, "SELECT count(*) FROM missions", -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW)
      n = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
  }
  sqlite3_close(h);
  return n;
}

/// Runs a helper (this executable with a hidden subcommand) and parses the JSON it prints.
json run_helper(const std::vector<std::string>& args, const fs::path& log, std::chrono::milliseconds timeout) {
  std::vector<std::string> argv{self_exe()};
  argv.insert(argv.end(), args.begin(), args.end());
  Child c(argv, log, true);
  auto out = c.read_all(timeout);
  auto rc = c.wait_for(5s);
  if (!rc) rc = c.stop(1s);
  if (*rc != 0 || out.empty())
    throw std::runtime_error(args[0] + " failed (" + std::to_string(*rc) + "):\n" + tail_of(log));
  return json::parse(out);
}

// ------------------------------------------------------------------------------------------ _http-load

struct HttpConnStats {
  std::vector<double> latency_ms;
  std::map<int, long> status;
  long errors = 0;
  std::string first_error;
};

struct HttpLoad {
  tcp::endpoint ep;
  std::vector<std::string> bodies;
  std::atomic<long> next{0};
  long max_requests = 0;
  Clock::time_point deadline;
  std::string token;                 // --token: sent as a bearer token
  net::ssl::context* tls = nullptr;  // --tls
};

template <class Stream>
awaitable<void> http_connection_on(Stream& s, HttpLoad& load, HttpConnStats& st) {
  auto& layer = beast::get_lowest_layer(s);
  layer.expires_after(kIoTimeout);
  if (auto [ec] = co_await layer.async_connect(load.ep, tuple_awaitable); ec) {
    ++st.errors;
    st.first_error = "connect: " + ec.message();
    co_return;
  }
  layer.socket().set_option(tcp::no_delay(true));
  if constexpr (std::is_same_v<Stream, TlsStream>) {
    if (auto [ec] = co_await s.async_handshake(net::ssl::stream_base::client, tuple_awaitable); ec) {
      ++st.errors;
      st.first_error = "tls handshake: " + ec.message();
      co_return;
    }
  }
  beast::flat_buffer buf;
  http::request<http::string_body> req{http::verb::post, "/api/v1/missions", 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::content_type, "application/json");
  if (!load.token.empty()) req.set(http::field::authorization, "Bearer " + load.token);
  req.keep_alive(true);
  for (;;) {
    long n = load.next.fetch_add(1);
    if (n >= load.max_requests || Clock::now() >= load.deadline) break;
    req.body() = load.bodies[static_cast<std::size_t>(n) % load.bodies.size()];
    req.prepare_payload();
    auto t0 = Clock::now();
    layer.expires_after(kIoTimeout);
    auto [wec, wn] = co_await http::async_write(s, req, tuple_awaitable);
    http::response_parser<http::string_body> p;
    p.body_limit(1 << 20);
    beast::error_code rec = wec;
    if (!wec) std::tie(rec, std::ignore) = co_await http::async_read(s, buf, p, tuple_awaitable);
    if (rec) {
      ++st.errors;
      if (st.first_error.empty()) st.first_error = rec.message();
      break;
    }
    st.latency_ms.push_back(ms_since(t0));
    ++st.status[p.get().result_int()];
    if (!p.get().keep_alive()) break;
  }
  beast::error_code ignored;
  layer.socket().shutdown(tcp::socket::shutdown_both, ignored);
}

awaitable<void> http_connection(HttpLoad& load, HttpConnStats& st) {
  auto ex = co_await net::this_coro::executor;
  if (load.tls) {
    TlsStream s(ex, *load.tls);
    co_await http_connection_on(s, load, st);
  } else {
    beast::tcp_stream s(ex);
    co_await http_connection_on(s, load, st);
  }
}

int http_load_main(std::uint16_t port, int connections, double duration_s, long max_requests, unsigned threads,
                   const std::string& bodies_file, const std::string& token, bool tls) {
  HttpLoad load;
  auto ctx = load_tls(tls);
  load.tls = ctx ? &*ctx : nullptr;
  load.token = token;
  load.ep = tcp::endpoint(net::ip::make_address("127.0.0.1"), port);
  std::ifstream in(bodies_file);
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) load.bodies.push_back(line);
  if (load.bodies.empty()) throw std::runtime_error("no request bodies in " + bodies_file);
  load.max_requests = max_requests;
  net::io_context ioc(static_cast<int>(threads));
  std::vector<HttpConnStats> stats(static_cast<std::size_t>(connections));
  auto t0 = Clock::now();
  load.deadline = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(duration_s));
  for (auto& st : stats) net::co_spawn(net::make_strand(ioc), http_connection(load, st), net::detached);
  std::vector<std::thread> ts;
  for (unsigned i = 1; i < threads; ++i) ts.emplace_back([&] { ioc.run(); });
  ioc.run();
  for (auto& t : ts) t.join();
  double elapsed = ms_since(t0) / 1000.0;
  std::vector<double> all;
  std::map<int, long> status;
  long errors = 0;
  std::string first_error;
  for (auto& st : stats) {
    all.insert(all.end(), st.latency_ms.begin(), st.latency_ms.end());
    for (auto [k, v] : st.status) status[k] += v;
    errors += st.errors;
    if (first_error.empty()) first_error = st.first_error;
  }
  json sj = json::object();
  for (auto [k, v] : status) sj[std::to_string(k)] = v;
  json out = {{"load_cpu_s", self_cpu_s()},
              {"connections", connections},
              {"requests", all.size()},
              {"status", sj},
              {"errors", errors},
              {"first_error", first_error},
              {"elapsed_s", elapsed},
              {"requests_per_s", elapsed > 0 ? static_cast<double>(all.size()) / elapsed : 0},
              {"latency", latency_summary(std::move(all))}};
  std::cout << out.dump() << "\n";
  return 0;
}

// ------------------------------------------------------------------------------------------ _http-serve

awaitable<void> ceiling_session(tcp::socket sock, const http::response<http::string_body>& answer) {
  beast::tcp_stream s(std::move(sock));
  beast::flat_buffer buf;
  for (int served = 0; served < 10'000'000; ++served) {
    s.expires_after(30s);
    http::request_parser<http::string_body> p;
    p.body_limit(1 << 20);
    if (auto [ec, n] = co_await http::async_read(s, buf, p, tuple_awaitable); ec) break;
    auto res = answer;  // fleetd builds a response per request too
    res.keep_alive(p.get().keep_alive());
    if (auto [ec, n] = co_await http::async_write(s, res, tuple_awaitable); ec || !res.keep_alive()) break;
  }
  beast::error_code ignored;
  s.socket().shutdown(tcp::socket::shutdown_send, ignored);
}

/// Accepts connections and runs `session(socket)` for each, on its own strand.
template <class Session>
awaitable<void> listener(tcp::acceptor& acc, net::io_context& ioc, Session session) {
  for (;;) {
    auto [ec, sock] = co_await acc.async_accept(net::make_strand(ioc), tuple_awaitable);
    if (ec == net::error::operation_aborted) co_return;
    if (ec) continue;
    auto ex = sock.get_executor();
    net::co_spawn(ex, session(std::move(sock)), net::detached);
  }
}

/// What fleetd answered ({status, headers, body}, saved by the orchestrator), as a response to send again.
http::response<http::string_body> load_answer(const std::string& response_file) {
  auto j = json::parse(read_text(response_file));
  http::response<http::string_body> answer{static_cast<http::status>(j.at("status").get<int>()), 11};
  for (const auto& [k, v] : j.at("headers").items())
    if (k != "content-length" && k != "connection") answer.set(k, v.get<std::string>());
  answer.body() = j.at("body").get<std::string>();
  answer.prepare_payload();
  return answer;
}

/// Runs `ioc` (and threads - 1 more threads) until SIGTERM, SIGINT or `max_s`, after printing the port.
void serve(net::io_context& ioc, tcp::acceptor& acc, unsigned threads, double max_s) {
  net::signal_set sigs(ioc, SIGTERM, SIGINT);
  sigs.async_wait([&](auto, int) { ioc.stop(); });
  net::steady_timer limit(ioc, std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(max_s)));
  limit.async_wait([&](auto) { ioc.stop(); });
  std::cout << acc.local_endpoint().port() << std::endl;
  std::vector<std::thread> ts;
  for (unsigned i = 1; i < threads; ++i) ts.emplace_back([&] { ioc.run(); });
  ioc.run();
  for (auto& t : ts) t.join();
}

/// Serves `response_file` ({status, headers, body}: what fleetd answered) to every request until SIGTERM or
/// `max_s`. Prints its port on the first line of stdout.
int http_serve_main(const std::string& response_file, unsigned threads, double max_s) {
  const auto answer = load_answer(response_file);
  net::io_context ioc(static_cast<int>(threads));
  tcp::acceptor acc(ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0));
  net::co_spawn(ioc,
                listener(acc, ioc, [&answer](tcp::socket sock) { return ceiling_session(std::move(sock), answer); }),
                net::detached);
  serve(ioc, acc, threads, max_s);
  return 0;
}

// ------------------------------------------------------------------------------------------ _http-durable
// The durable floor: the ceiling's answer, but only after the request's body is a row in SQLite, stored by the
// same kind of group commit fleetd uses (a flush posted behind the requests already read, one transaction) in
// the least a durable server could write: one table, a time-ordered text key, the body, fleetd's pragmas. No
// JSON, no validation, no planning bookkeeping. It bounds what any server that commits before answering can
// reach on this machine.

struct DurableFloor {
  net::io_context& ioc;
  sqlite3* db = nullptr;
  sqlite3_stmt* insert = nullptr;
  struct Waiting {
    std::string body;
    net::steady_timer* wake;  // cancelled once the row is committed
  };
  std::vector<Waiting> queue;
  std::mutex mu;
  std::uint64_t next_id = 0;
  long commits = 0, rows = 0;

  void exec(const char* sql) {
    char* err = nullptr;
    if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
      std::string msg = err ? err : "?";
      sqlite3_free(err);
      throw std::runtime_error(std::string("durable floor: ") + sql + ": " + msg);
    }
  }
  DurableFloor(net::io_context& io, const std::string& path) : ioc(io) {
    if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) throw std::runtime_error("durable floor: cannot open " + path);
    exec("PRAGMA page_size=1024");
    exec("PRAGMA journal_mode=WAL");
    exec("PRAGMA synchronous=NORMAL");
    exec("CREATE TABLE IF NOT EXISTS submissions (id TEXT PRIMARY KEY, body TEXT NOT NULL)");
    if (sqlite3_prepare_v2(db, "INSERT INTO submissions (id, body) VALUES (?, ?)", -1, &insert, nullptr) != SQLITE_OK)
      throw std::runtime_error("durable floor: cannot prepare the insert");
  }
  ~DurableFloor() {
    sqlite3_finalize(insert);
    sqlite3_close(db);
  }
  void submit(std::string body, net::steady_timer& wake) {
    bool first = false;
    {
      std::lock_guard lk(mu);
      first = queue.empty();
      queue.push_back({std::move(body), &wake});
    }
    if (first) net::post(ioc, [this] { flush(); });
  }
  void flush() {
    std::vector<Waiting> take;
    {
      std::lock_guard lk(mu);
      take.swap(queue);
    }
    if (take.empty()) return;
    exec("BEGIN IMMEDIATE");
    for (auto& w : take) {
      char id[32];
      std::snprintf(id, sizeof id, "s-%016llx", static_cast<unsigned long long>(next_id++));
      sqlite3_bind_text(insert, 1, id, -1, SQLITE_TRANSIENT);
      sqlite3_bind_text(insert, 2, w.body.data(), static_cast<int>(w.body.size()), SQLITE_STATIC);
      if (sqlite3_step(insert) != SQLITE_DONE) throw std::runtime_error("durable floor: insert failed");
      sqlite3_reset(insert);
    }
    exec("COMMIT");
    ++commits;
    rows += static_cast<long>(take.size());
    for (auto& w : take) net::post(w.wake->get_executor(), [t = w.wake] { t->cancel(); });
  }
};

awaitable<void> floor_session(tcp::socket sock, const http::response<http::string_body>& answer, DurableFloor& floor) {
  beast::tcp_stream s(std::move(sock));
  beast::flat_buffer buf;
  net::steady_timer wake(s.get_executor());
  for (int served = 0; served < 10'000'000; ++served) {
    s.expires_after(30s);
    http::request_parser<http::string_body> p;
    p.body_limit(1 << 20);
    if (auto [ec, n] = co_await http::async_read(s, buf, p, tuple_awaitable); ec) break;
    wake.expires_at(net::steady_timer::time_point::max());
    floor.submit(p.release().body(), wake);
    co_await wake.async_wait(tuple_awaitable);  // cancelled: committed
    auto res = answer;
    res.keep_alive(true);
    if (auto [ec, n] = co_await http::async_write(s, res, tuple_awaitable); ec) break;
  }
  beast::error_code ignored;
  s.socket().shutdown(tcp::socket::shutdown_send, ignored);
}

/// Like _http-serve, storing each body first in `db_path`. One I/O thread (the flush is not shared).
/// Prints its port on the first line of stdout and, when stopped, {"commits", "rows"} on stderr.
int http_durable_main(const std::string& response_file, const std::string& db_path, double max_s) {
  const auto answer = load_answer(response_file);
  net::io_context ioc(1);
  DurableFloor floor(ioc, db_path);
  tcp::acceptor acc(ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0));
  net::co_spawn(ioc,
                listener(acc, ioc, [&](tcp::socket sock) { return floor_session(std::move(sock), answer, floor); }),
                net::detached);
  serve(ioc, acc, 1, max_s);
  std::cerr << json{{"commits", floor.commits}, {"rows", floor.rows}}.dump() << std::endl;
  return 0;
}

// ------------------------------------------------------------------------------------------ http

struct HttpOptions {
  std::string fleetd = kDefaultFleetd;
  std::string world = FLEETD_SOURCE_DIR "/config/worlds/paper-6x6.json";
  int connections = 8;
  double duration_s = 5;
  long max_requests = 1'000'000;
  unsigned io_threads = 1;
  unsigned load_threads = 1;
  bool with_planning = false;
  bool pin = false;
  bool keep = false;
  bool as_json = false;
  bool auth = false, tls = false;  // fleetd with tokens on / with TLS (the ceiling and floor stay plain)
};

/// Goto missions spread over the world's robots and corridors, one JSON per line, without ids (fleetd
/// gives each its own, so the same bodies can be sent again and again).
std::vector<std::string> mission_bodies(const json& world) {
  std::vector<std::string> robots, places;
  for (const auto& r : world.at("robots")) robots.push_back(r.at("name").get<std::string>());
  for (const auto& p : world.at("places"))
    if (p.value("type", "") == "corridor" && p.contains("inside")) places.push_back(p.at("name").get<std::string>());
  if (robots.empty() || places.empty()) throw std::runtime_error("the world has no robots or corridors");
  std::vector<std::string> out;
  for (std::size_t i = 0; i < 64; ++i)
    out.push_back(
        json{{"type", "goto"}, {"robot", robots[i % robots.size()]}, {"place", places[(i * 7) % places.size()]}}
            .dump());
  return out;
}

void print_http_row(const char* name, const json& r) {
  const auto& l = r.at("latency");
  long created = r.at("status").value("201", 0L);
  std::printf("%-14s %5d %9ld %8ld %7ld %10.0f %8.3f %8.3f %8.3f %8.3f\n", name, r.at("connections").get<int>(),
              r.at("requests").get<long>(), created, r.at("errors").get<long>(), r.at("requests_per_s").get<double>(),
              l.at("p50_ms").get<double>(), l.at("p90_ms").get<double>(), l.at("p99_ms").get<double>(),
              l.at("max_ms").get<double>());
}

int http_bench(const HttpOptions& o) {
  raise_fd_limit();
  TempDir tmp(o.keep);
  const auto db = tmp.path() / "fleetd.db";
  const auto log = tmp.path() / "fleetd.log";
  json result = {{"bench", "http"},
                 {"loadavg_before", loadavg()},
                 {"nproc", std::thread::hardware_concurrency()},
                 {"connections", o.connections},
                 {"duration_s", o.duration_s},
                 {"max_requests", o.max_requests},
                 {"fleetd_io_threads", o.io_threads},
                 {"load_threads", o.load_threads},
                 {"planning", o.with_planning},
                 {"auth", o.auth},
                 {"tls", o.tls}};

  g_sec.auth = o.auth;
  g_sec.tls = o.tls;
  auto fd = start_fleetd(o.fleetd, db, o.world, log, o.io_threads);
  if (o.pin && !pin_to_cpu(fd.proc->pid(), 0)) throw std::runtime_error("cannot pin fleetd to CPU 0");
  long warmup_created = 0;
  json answer;
  {
    auto cp = bench_client(fd.port, 10s);
    auto& c = *cp;
    // paused, the submissions are committed but not planned: the bench measures the API and the store
    if (!o.with_planning && c.post("/api/v1/fleet/pause").status / 100 != 2)
      throw std::runtime_error("fleet pause refused");
    auto bodies = mission_bodies(json::parse(read_text(o.world)));
    std::ofstream(tmp.path() / "bodies.jsonl") << [&] {
      std::string s;
      for (const auto& b : bodies) s += b + "\n";
      return s;
    }();
    auto r = c.post("/api/v1/missions", bodies[0]);
    if (r.status != 201) throw std::runtime_error("warm-up submission got " + std::to_string(r.status) + ": " + r.body);
    warmup_created = 1;
    answer = {{"status", r.status}, {"headers", r.headers}, {"body", r.body}};
    std::ofstream(tmp.path() / "answer.json") << answer.dump();
  }
  auto load_args = [&](std::uint16_t port, bool to_fleetd = false) {
    auto a = std::vector<std::string>{"_http-load",
                                      "--port",
                                      std::to_string(port),
                                      "--connections",
                                      std::to_string(o.connections),
                                      "--duration",
                                      std::to_string(o.duration_s),
                                      "--max-requests",
                                      std::to_string(o.max_requests),
                                      "--threads",
                                      std::to_string(o.load_threads),
                                      "--bodies",
                                      (tmp.path() / "bodies.jsonl").string(),
                                      "--cpu",
                                      o.pin ? "1" : "-1"};
    if (to_fleetd && o.auth) a.insert(a.end(), {"--token", g_sec.admin});
    if (to_fleetd && o.tls) a.emplace_back("--tls");
    return a;
  };
  const auto helper_timeout = std::chrono::milliseconds(static_cast<long>(o.duration_s * 1000) + 60'000);
  double cpu0 = proc_cpu_s(fd.proc->pid());
  auto fleetd_run = run_helper(load_args(fd.port, true), tmp.path() / "load.log", helper_timeout);
  result["fleetd_cpu_s"] = proc_cpu_s(fd.proc->pid()) - cpu0;
  result["fleetd_peak_rss_mib"] = static_cast<double>(proc_status_kib(fd.proc->pid(), "VmHWM")) / 1024.0;

  // a reference server in its own process, under the same load; its CPU is measured like fleetd's
  auto reference_run = [&](const std::string& what, const std::vector<std::string>& args, const std::string& log) {
    std::vector<std::string> argv{self_exe()};
    argv.insert(argv.end(), args.begin(), args.end());
    Child server(argv, tmp.path() / log, true);
    auto port_line = server.read_line(10s);
    if (o.pin && !pin_to_cpu(server.pid(), 0)) throw std::runtime_error("cannot pin the " + what + " to CPU 0");
    if (port_line.empty()) throw std::runtime_error("the " + what + " did not start:\n" + tail_of(tmp.path() / log));
    const double cpu_before = proc_cpu_s(server.pid());
    auto run = run_helper(load_args(static_cast<std::uint16_t>(std::stoi(port_line))), tmp.path() / "load.log",
                          helper_timeout);
    run["server_cpu_s"] = proc_cpu_s(server.pid()) - cpu_before;
    server.stop(5s);
    return run;
  };
  const auto answer_file = (tmp.path() / "answer.json").string();
  const auto max_seconds = std::to_string(o.duration_s + 120);
  json ceiling_run = reference_run(
      "ceiling",
      {"_http-serve", "--answer", answer_file, "--threads", std::to_string(o.io_threads), "--max-seconds", max_seconds},
      "ceiling.log");
  json floor_run;  // the floor has one I/O thread: compared only when fleetd and the ceiling have one too
  if (o.io_threads == 1)
    floor_run = reference_run("durable floor",
                              {"_http-durable", "--answer", answer_file, "--db", (tmp.path() / "floor.db").string(),
                               "--max-seconds", max_seconds},
                              "floor.log");

  // durability: every 201 must be a row once fleetd has stopped
  int rc = fd.proc->stop(30s);
  long created = fleetd_run.at("status").value("201", 0L) + warmup_created;
  long long stored = stored_missions(db);
  double f_rps = fleetd_run.at("requests_per_s"), c_rps = ceiling_run.at("requests_per_s");
  result["fleetd"] = fleetd_run;
  result["ceiling"] = ceiling_run;
  result["ratio"] = c_rps > 0 ? f_rps / c_rps : 0;
  if (!floor_run.is_null()) {
    result["durable_floor"] = floor_run;
    result["floor_ratio"] = c_rps > 0 ? floor_run.at("requests_per_s").get<double>() / c_rps : 0;
  }
  result["answer_bytes"] = answer.at("body").get<std::string>().size();
  result["fleetd_exit_code"] = rc;
  result["created_201"] = created;
  result["stored_missions"] = stored;
  result["durable"] = stored >= created;
  result["loadavg_after"] = loadavg();
  if (o.as_json) {
    std::cout << result.dump(1) << "\n";
  } else {
    std::printf(
        "POST /api/v1/missions, keep-alive, %d connections, %.1f s (at most %ld requests), fleet %s; fleetd with "
        "auth %s, TLS %s (the ceiling and floor: plain, no auth)\n",
        o.connections, o.duration_s, o.max_requests, o.with_planning ? "planning" : "paused (no planning)",
        o.auth ? "on" : "off", o.tls ? "on" : "off");
    std::printf("%-14s %5s %9s %8s %7s %10s %8s %8s %8s %8s\n", "server", "conns", "requests", "201", "errors", "req/s",
                "p50_ms", "p90_ms", "p99_ms", "max_ms");
    print_http_row("fleetd", fleetd_run);
    print_http_row("beast ceiling", ceiling_run);
    if (!floor_run.is_null()) print_http_row("durable floor", floor_run);
    std::printf("\nfleetd / ceiling: %.3f (target >= 0.5: %s)\n", result["ratio"].get<double>(),
                result["ratio"].get<double>() >= 0.5 ? "met" : "NOT met");
    if (!floor_run.is_null())
      std::printf(
          "durable floor / ceiling: %.3f (Beast + a one-table SQLite group commit, nothing else: the most a server\n"
          "  that commits before it answers reaches here); fleetd / durable floor: %.3f\n",
          result["floor_ratio"].get<double>(),
          floor_run.at("requests_per_s").get<double>() > 0 ? f_rps / floor_run.at("requests_per_s").get<double>()
                                                           : 0.0);
    auto per_request_us = [](const json& run) {
      return run.at("requests").get<double>() > 0
                 ? 1e6 * run.at("server_cpu_s").get<double>() / run.at("requests").get<double>()
                 : 0.0;
    };
    std::printf("CPU per request: the ceiling %.1f us", per_request_us(ceiling_run));
    if (!floor_run.is_null()) std::printf(", the durable floor %.1f us", per_request_us(floor_run));
    std::printf("\n");
    std::printf("durable: %lld missions stored after SIGTERM (exit %d) for %ld 201s incl. 1 warm-up: %s\n", stored, rc,
                created, stored >= created ? "yes" : "NO");
    std::printf(
        "fleetd used %.2f s of CPU under its load (%.0f us per request); the load process %.2f s (fleetd run) and %.2f "
        "s (ceiling run)\n",
        result["fleetd_cpu_s"].get<double>(),
        fleetd_run.at("requests").get<double>() > 0
            ? 1e6 * result["fleetd_cpu_s"].get<double>() / fleetd_run.at("requests").get<double>()
            : 0.0,
        fleetd_run.at("load_cpu_s").get<double>(), ceiling_run.at("load_cpu_s").get<double>());
    std::printf("fleetd peak RSS %.1f MiB; %u io thread(s); load %u thread(s); loadavg %s -> %s (%u cpus)\n",
                result["fleetd_peak_rss_mib"].get<double>(), o.io_threads, o.load_threads,
                result["loadavg_before"].get<std::string>().c_str(), result["loadavg_after"].get<std::string>().c_str(),
                std::thread::hardware_concurrency());
    for (const auto* k : {"fleetd", "ceiling", "durable_floor"})
      if (result.contains(k))
        if (auto e = result[k].value("first_error", ""); !e.empty()) std::printf("%s first error: %s\n", k, e.c_str());
  }
  return stored >= created && rc == 0 ? 0 : 1;
}

// ------------------------------------------------------------------------------------------ _robots-load

struct RobotLoad {
  std::uint16_t port = 0;
  double rate = 10;
  int report_every = 2;
  bool ping = true;
  std::atomic<int> welcomed{0}, failed{0}, finished{0};
  std::atomic<bool> go{false};
  Clock::time_point start, end;
  std::map<std::string, std::string> tokens;  // --tokens: robot -> its robot token
};

struct Bot {
  std::string name, place;
  net::any_io_executor ex;
  std::optional<websocket::stream<beast::tcp_stream>> plain;  // one of the two (--tls)
  std::optional<websocket::stream<TlsStream>> tls;
  /// Calls f with the WebSocket stream; both give the same awaitable types.
  template <class F>
  auto with(F&& f) {
    if (tls) return f(*tls);
    return f(*plain);
  }
  beast::tcp_stream& lowest() { return tls ? beast::get_lowest_layer(*tls) : beast::get_lowest_layer(*plain); }
  std::deque<std::pair<std::uint64_t, Clock::time_point>> pending;  // reports sent, waiting for their error
  std::vector<double> latency_ms;
  std::vector<double> pong_ms;  // WebSocket ping -> pong: the transport alone
  Clock::time_point ping_sent;
  bool ping_out = false;
  std::vector<std::int64_t> slow_at;  // send time (10 ms windows since the start) of reports over 5 ms
  Clock::time_point start;
  long heartbeats = 0, reports = 0, replies = 0, unmatched = 0, other = 0;
  bool reading = false;
  std::string first_error;
  Bot(net::any_io_executor e, std::string n, std::string p, net::ssl::context* ctx)
      : name(std::move(n)), place(std::move(p)), ex(e) {
    if (ctx) {
      tls.emplace(ex, *ctx);
    } else {
      plain.emplace(ex);
    }
  }
};

/// Reports carry action ids "bench.<seq>", which name no plan: fleetd answers each with an `unknown_action`
/// error quoting the id, so the reply is matched to its report.
awaitable<void> bot_reader(Bot& b) {
  b.reading = true;
  for (;;) {
    beast::flat_buffer buf;
    auto [ec, n] = co_await b.with([&](auto& ws) { return ws.async_read(buf, tuple_awaitable); });
    if (ec) break;
    auto now = Clock::now();
    auto text = beast::buffers_to_string(buf.data());
    auto at = text.find("'bench.");
    if (at == std::string::npos || text.find("\"error\"") == std::string::npos) {
      ++b.other;
      continue;
    }
    auto seq = std::strtoull(text.c_str() + at + 7, nullptr, 10);
    while (!b.pending.empty() && b.pending.front().first < seq) {  // a reply that never came
      b.pending.pop_front();
      ++b.unmatched;
    }
    if (!b.pending.empty() && b.pending.front().first == seq) {
      double ms = std::chrono::duration<double, std::milli>(now - b.pending.front().second).count();
      b.latency_ms.push_back(ms);
      if (ms > 5.0)
        b.slow_at.push_back(
            std::chrono::duration_cast<std::chrono::milliseconds>(b.pending.front().second - b.start).count() / 10);
      b.pending.pop_front();
      ++b.replies;
    }
  }
  b.reading = false;
}

awaitable<void> bot_run(Bot& b, RobotLoad& load, std::uint64_t seed) {
  struct Done {  // counts this robot as finished however the coroutine ends
    RobotLoad& l;
    ~Done() { ++l.finished; }
  } done{load};
  auto ex = co_await net::this_coro::executor;
  auto fail = [&](const char* what, beast::error_code ec) {
    b.first_error = std::string(what) + ": " + ec.message();
    ++load.failed;
  };
  auto& sock = b.lowest();
  sock.expires_after(30s);
  if (auto [ec] =
          co_await sock.async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), load.port), tuple_awaitable);
      ec)
    co_return fail("connect", ec);
  sock.socket().set_option(tcp::no_delay(true));  // a small frame must not wait for the last one's ACK (Nagle)
  if (b.tls)
    if (auto [ec] = co_await b.tls->next_layer().async_handshake(net::ssl::stream_base::client, tuple_awaitable); ec)
      co_return fail("tls handshake", ec);
  std::string token;
  if (auto it = load.tokens.find(b.name); it != load.tokens.end()) token = it->second;
  b.with([&](auto& ws) {
    ws.set_option(websocket::stream_base::decorator([token](websocket::request_type& r) {
      if (!token.empty()) r.set(http::field::authorization, "Bearer " + token);
    }));
  });
  // named: the operation starts at the co_await, after the lambda has returned
  const std::string host = "127.0.0.1:" + std::to_string(load.port), target = "/ws/robots/" + b.name;
  if (auto [ec] = co_await b.with([&](auto& ws) { return ws.async_handshake(host, target, tuple_awaitable); }); ec)
    co_return fail("handshake", ec);
  sock.expires_never();
  b.with([&](auto& ws) {
    ws.set_option(websocket::stream_base::timeout::suggested(beast::role_type::client));
    ws.read_message_max(4 << 20);
    ws.text(true);
    ws.control_callback([&b](websocket::frame_type kind, std::string_view) {
      if (kind != websocket::frame_type::pong || !b.ping_out) return;
      b.pong_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - b.ping_sent).count());
      b.ping_out = false;
    });
  });
  std::string hello = json{{"type", "hello"}, {"robot", b.name}, {"protocol", 1}, {"place", b.place}}.dump();
  if (auto [ec, n] = co_await b.with([&](auto& ws) { return ws.async_write(net::buffer(hello), tuple_awaitable); }); ec)
    co_return fail("hello", ec);
  {
    beast::flat_buffer buf;
    auto [ec, n] = co_await b.with([&](auto& ws) { return ws.async_read(buf, tuple_awaitable); });
    if (ec) co_return fail("welcome", ec);
    if (beast::buffers_to_string(buf.data()).find("\"welcome\"") == std::string::npos) {
      b.first_error = "no welcome: " + beast::buffers_to_string(buf.data()).substr(0, 200);
      ++load.failed;
      co_return;
    }
  }
  ++load.welcomed;
  net::co_spawn(ex, bot_reader(b), net::detached);
  net::steady_timer timer(ex);
  while (!load.go) {  // everyone starts together once every robot has its welcome
    timer.expires_after(10ms);
    co_await timer.async_wait(tuple_awaitable);
  }
  b.start = load.start;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / load.rate));
  std::mt19937_64 rng(seed);
  auto next = load.start + Clock::duration(static_cast<Clock::rep>(rng() % static_cast<std::uint64_t>(period.count())));
  const std::string heartbeat = json{{"type", "heartbeat"}, {"place", b.place}}.dump();
  std::uint64_t seq = 0;
  for (long k = 0; k < 10'000'000 && next < load.end; ++k, next += period) {
    timer.expires_at(next);
    co_await timer.async_wait(tuple_awaitable);
    std::string msg;
    if (k % load.report_every == load.report_every - 1) {
      msg = R"({"type":"action_completed","action_id":"bench.)" + std::to_string(++seq) +
            "\"}";  // no JSON library on the hot path
      b.pending.emplace_back(seq, Clock::now());
      ++b.reports;
    } else {
      msg = heartbeat;
      ++b.heartbeats;
    }
    if (auto [ec, n] = co_await b.with([&](auto& ws) { return ws.async_write(net::buffer(msg), tuple_awaitable); }); ec)
      co_return fail("send", ec);
    // beside each report a ping: fleetd's Beast layer answers it on the same socket and thread, without the
    // fleet's handler, so pong times are the floor that the machine and the transport set
    if (load.ping && !b.ping_out && msg != heartbeat) {
      b.ping_out = true;
      b.ping_sent = Clock::now();
      if (auto [ec] = co_await b.with([&](auto& ws) { return ws.async_ping({}, tuple_awaitable); }); ec)
        co_return fail("ping", ec);
    }
  }
  for (int i = 0; i < 300 && !b.pending.empty() && b.reading; ++i) {  // the last replies, at most 3 s
    timer.expires_after(10ms);
    co_await timer.async_wait(tuple_awaitable);
  }
  b.unmatched += static_cast<long>(b.pending.size());
  b.pending.clear();
  co_await b.with([&](auto& ws) { return ws.async_close(websocket::close_code::normal, tuple_awaitable); });
}

int robots_load_main(std::uint16_t port, const std::string& world_file, int robots, double rate, double duration_s,
                     int report_every, unsigned threads, double connect_s, const std::string& tokens_file, bool tls) {
  auto world = json::parse(read_text(world_file));
  RobotLoad load;
  auto ctx = load_tls(tls);
  if (!tokens_file.empty()) {
    const auto tokens = json::parse(read_text(tokens_file));  // named: items() refers to it
    for (const auto& [robot, t] : tokens.items()) load.tokens[robot] = t.get<std::string>();
  }
  load.port = port;
  load.rate = rate;
  load.report_every = std::max(1, report_every);
  net::io_context ioc(static_cast<int>(threads));
  std::vector<std::unique_ptr<Bot>> bots;
  for (const auto& r : world.at("robots")) {
    if (static_cast<int>(bots.size()) >= robots) break;
    bots.push_back(std::make_unique<Bot>(net::make_strand(ioc), r.at("name").get<std::string>(), r.value("place", ""),
                                         ctx ? &*ctx : nullptr));
  }
  auto t0 = Clock::now();
  for (std::size_t i = 0; i < bots.size(); ++i)
    net::co_spawn(bots[i]->ex, bot_run(*bots[i], load, 1000 + i), net::detached);
  std::vector<std::thread> ts;
  for (unsigned i = 0; i < threads; ++i) ts.emplace_back([&] { ioc.run(); });
  const int n = static_cast<int>(bots.size());
  auto connect_deadline = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(connect_s));
  while (load.welcomed + load.failed < n && Clock::now() < connect_deadline) std::this_thread::sleep_for(10ms);
  double connect_ms = ms_since(t0);
  load.start = Clock::now() + 100ms;
  load.end = load.start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(duration_s));
  load.go = true;
  auto hard_end = load.end + 10s;
  while (load.finished < n && Clock::now() < hard_end) std::this_thread::sleep_for(10ms);
  double elapsed = std::chrono::duration<double>(std::min(Clock::now(), load.end) - load.start).count();
  ioc.stop();  // robots still connecting or draining after the hard end are abandoned
  for (auto& t : ts) t.join();

  std::vector<double> all, pongs;
  std::vector<std::int64_t> slow;
  long hb = 0, rep = 0, replies = 0, unmatched = 0, other = 0;
  std::string first_error;
  for (const auto& b : bots) {
    all.insert(all.end(), b->latency_ms.begin(), b->latency_ms.end());
    slow.insert(slow.end(), b->slow_at.begin(), b->slow_at.end());
    pongs.insert(pongs.end(), b->pong_ms.begin(), b->pong_ms.end());
    hb += b->heartbeats;
    rep += b->reports;
    replies += b->replies;
    unmatched += b->unmatched;
    other += b->other;
    if (first_error.empty()) first_error = b->first_error;
  }
  double sent = static_cast<double>(hb + rep);
  const auto slow_reports = static_cast<long>(slow.size());
  std::sort(slow.begin(), slow.end());
  const auto slow_windows = static_cast<long>(std::unique(slow.begin(), slow.end()) - slow.begin());
  slow.resize(static_cast<std::size_t>(slow_windows));
  json slow_at = json::array();  // when the slow reports were sent: 10 ms windows, ms since the start (at most 1,000)
  for (std::size_t i = 0; i < slow.size() && i < 1000; ++i) slow_at.push_back(slow[i] * 10);
  json out = {{"robots", n},
              {"welcomed", load.welcomed.load()},
              {"failed", load.failed.load()},
              {"connect_ms", connect_ms},
              {"rate_per_robot", rate},
              {"elapsed_s", elapsed},
              {"heartbeats", hb},
              {"reports", rep},
              {"replies", replies},
              {"unanswered", unmatched},
              {"other_messages", other},
              {"sent_per_s", elapsed > 0 ? sent / elapsed : 0},
              {"load_cpu_s", self_cpu_s()},
              {"slow_reports", slow_reports},
              {"slow_windows", slow_windows},
              {"slow_windows_at_ms", std::move(slow_at)},
              {"start_unix_ms", std::chrono::duration_cast<std::chrono::milliseconds>(
                                    (load.start - Clock::now()) + std::chrono::system_clock::now().time_since_epoch())
                                    .count()},
              {"first_error", first_error},
              {"latency", latency_summary(std::move(all))},
              {"pong_latency", latency_summary(std::move(pongs))}};
  std::cout << out.dump() << std::endl;
  // robots abandoned at the hard end still have coroutine frames in `ioc` that refer to them: keep them alive
  if (load.finished < n)
    for (auto& b : bots) static_cast<void>(b.release());
  return 0;
}

// ------------------------------------------------------------------------------------------ robots

struct RobotsOptions {
  std::string fleetd = kDefaultFleetd;
  std::string fleetctl = kDefaultFleetctl;
  int robots = 200;
  double rate = 10;
  double duration_s = 10;
  int report_every = 2;
  unsigned io_threads = 1;
  unsigned load_threads = 2;
  bool pin = false;
  bool keep = false;
  bool as_json = false;
  bool auth = false, tls = false;  // fleetd with tokens on (a robot token each) / with TLS (wss)
};

int robots_bench(const RobotsOptions& o) {
  raise_fd_limit();
  TempDir tmp(o.keep);
  const auto world = tmp.path() / "world.json";
  json result = {{"bench", "robots"},
                 {"loadavg_before", loadavg()},
                 {"nproc", std::thread::hardware_concurrency()},
                 {"robots", o.robots},
                 {"rate_per_robot", o.rate},
                 {"duration_s", o.duration_s},
                 {"report_every", o.report_every},
                 {"fleetd_io_threads", o.io_threads},
                 {"load_threads", o.load_threads},
                 {"auth", o.auth},
                 {"tls", o.tls}};
  g_sec.auth = o.auth;
  g_sec.tls = o.tls;
  {
    if (!fs::exists(o.fleetctl))
      throw std::runtime_error("no fleetctl at " + o.fleetctl + " (build it, or pass --fleetctl)");
    Child gen({o.fleetctl, "world", "generate", "grid", "--stems-x", "30", "--stems-y", "30", "--robots",
               std::to_string(o.robots), "--seed", "7", "--out", world.string()},
              tmp.path() / "fleetctl.log", false);
    auto rc = gen.wait_for(60s);
    if (rc.value_or(-1) != 0)
      throw std::runtime_error("fleetctl world generate failed:\n" + tail_of(tmp.path() / "fleetctl.log"));
  }
  auto fd = start_fleetd(o.fleetd, tmp.path() / "fleetd.db", world.string(), tmp.path() / "fleetd.log", o.io_threads);
  if (o.pin && !pin_to_cpu(fd.proc->pid(), 0)) throw std::runtime_error("cannot pin fleetd to CPU 0");
  std::vector<std::string> secure_args;
  if (o.auth) {  // a robot token for each robot, bound to it
    json tokens = json::object();
    auto c = bench_client(fd.port, 30s);
    const auto w = json::parse(read_text(world));
    for (const auto& r : w.at("robots")) {
      if (static_cast<int>(tokens.size()) >= o.robots) break;
      const auto name = r.at("name").get<std::string>();
      auto res = c->post("/api/v1/tokens", json{{"name", "bench-" + name}, {"role", "robot"}, {"robot", name}}.dump());
      if (res.status != 201) throw std::runtime_error("cannot issue a robot token: " + res.body);
      tokens[name] = json::parse(res.body).at("token");
    }
    std::ofstream(tmp.path() / "robot-tokens.json") << tokens.dump();
    secure_args.insert(secure_args.end(), {"--tokens", (tmp.path() / "robot-tokens.json").string()});
  }
  if (o.tls) secure_args.emplace_back("--tls");
  double rss_idle = static_cast<double>(proc_status_kib(fd.proc->pid(), "VmRSS")) / 1024.0;
  double msgs_before = metric(fd.port, "fleetd_robot_messages_total");
  auto handling_before = histogram_buckets(fd.port, "fleetd_robot_message_seconds");
  auto t0 = Clock::now();
  double cpu0 = proc_cpu_s(fd.proc->pid());
  std::vector<std::string> load_args{"_robots-load",
                                     "--port",
                                     std::to_string(fd.port),
                                     "--world",
                                     world.string(),
                                     "--robots",
                                     std::to_string(o.robots),
                                     "--rate",
                                     std::to_string(o.rate),
                                     "--duration",
                                     std::to_string(o.duration_s),
                                     "--report-every",
                                     std::to_string(o.report_every),
                                     "--threads",
                                     std::to_string(o.load_threads),
                                     "--cpu",
                                     o.pin ? "1" : "-1"};
  load_args.insert(load_args.end(), secure_args.begin(), secure_args.end());
  auto load = run_helper(load_args, tmp.path() / "load.log",
                         std::chrono::milliseconds(static_cast<long>(o.duration_s * 1000) + 120'000));
  double wall_s = ms_since(t0) / 1000.0;
  double cpu_s = proc_cpu_s(fd.proc->pid()) - cpu0;
  double msgs_after = metric(fd.port, "fleetd_robot_messages_total");
  auto handling_after = histogram_buckets(fd.port, "fleetd_robot_message_seconds");
  const double handling_p50 = quantile_bound_ms(handling_before, handling_after, 0.50);
  const double handling_p99 = quantile_bound_ms(handling_before, handling_after, 0.99);
  double hwm = static_cast<double>(proc_status_kib(fd.proc->pid(), "VmHWM")) / 1024.0;
  int rc = fd.proc->stop(30s);
  const auto& l = load.at("latency");
  // fleetd's own counter covers hellos and the tail too; divided by the load's phase it is a close upper figure
  double handled = msgs_after - msgs_before;
  result["load"] = load;
  result["fleetd_messages_counted"] = handled;
  result["fleetd_cpu_s"] = cpu_s;
  result["fleetd_rss_idle_mib"] = rss_idle;
  result["fleetd_peak_rss_mib"] = hwm;
  result["fleetd_exit_code"] = rc;
  result["helper_wall_s"] = wall_s;
  result["fleetd_handling_p50_ms_at_most"] = handling_p50;
  result["fleetd_handling_p99_ms_at_most"] = handling_p99;
  result["loadavg_after"] = loadavg();
  // two readings of "p99 handling under 5 ms": fleetd's own handling time (its histogram), and the round trip
  // the load process sees, which adds both processes' scheduling on a shared machine (the pong floor shows it)
  bool p99_ok = handling_p99 >= 0 && handling_p99 < 5.0, rtt_ok = l.at("p99_ms").get<double>() < 5.0;
  bool rss_ok = hwm < 256.0;
  bool all_up = load.at("welcomed").get<int>() == o.robots;
  result["targets_met"] = p99_ok && rss_ok && all_up;
  result["round_trip_p99_under_5ms"] = rtt_ok;
  if (o.as_json) {
    std::cout << result.dump(1) << "\n";
  } else {
    std::printf(
        "%d robots on /ws/robots/{id}, %.1f msg/s each (1 in %d an action report, the rest heartbeats), %.1f s; "
        "auth %s, TLS %s\n",
        o.robots, o.rate, o.report_every, o.duration_s, o.auth ? "on (a robot token each)" : "off",
        o.tls ? "on (wss)" : "off");
    std::printf("%7s %8s %9s %9s %9s %8s %9s | %8s %8s %8s %8s | %8s %8s\n", "robots", "welcomed", "connect_s", "sent",
                "sent/s", "replies", "unanswrd", "p50_ms", "p90_ms", "p99_ms", "max_ms", "rss_MiB", "idle_MiB");
    std::printf("%7d %8d %9.2f %9ld %9.0f %8ld %9ld | %8.3f %8.3f %8.3f %8.3f | %8.1f %8.1f\n", o.robots,
                load.at("welcomed").get<int>(), load.at("connect_ms").get<double>() / 1000.0,
                load.at("heartbeats").get<long>() + load.at("reports").get<long>(), load.at("sent_per_s").get<double>(),
                load.at("replies").get<long>(), load.at("unanswered").get<long>(), l.at("p50_ms").get<double>(),
                l.at("p90_ms").get<double>(), l.at("p99_ms").get<double>(), l.at("max_ms").get<double>(), hwm,
                rss_idle);
    const auto& pl = load.at("pong_latency");
    std::printf("%7s %8s %9s %9s %9s %8ld %9s | %8.3f %8.3f %8.3f %8.3f |   (ping -> pong, the transport floor)\n", "",
                "", "", "", "", pl.at("count").get<long>(), "", pl.at("p50_ms").get<double>(),
                pl.at("p90_ms").get<double>(), pl.at("p99_ms").get<double>(), pl.at("max_ms").get<double>());
    std::printf(
        "\nfleetd counted %.0f robot messages (fleetd_robot_messages_total) and used %.2f s of CPU (%.1f us each)\n",
        handled, cpu_s, handled > 0 ? 1e6 * cpu_s / handled : 0.0);
    std::printf(
        "fleetd's own handling time per message (fleetd_robot_message_seconds, bucket bounds): p50 <= %.3f ms, p99 <= "
        "%.3f ms\n",
        handling_p50, handling_p99);
    std::printf("the load process used %.2f s of CPU over %.1f s\n", load.at("load_cpu_s").get<double>(),
                load.at("elapsed_s").get<double>());
    std::printf("reports slower than 5 ms: %ld, in %ld distinct 10 ms windows of send time (few windows: stalls)\n",
                load.at("slow_reports").get<long>(), load.at("slow_windows").get<long>());
    std::printf(
        "targets (1,000 robots x 10 msg/s: p99 handling < 5 ms, fleetd < 256 MiB): fleetd's handling p99 %s, "
        "round-trip p99 %s, RSS %s, all connected %s\n",
        p99_ok ? "met" : "NOT met", rtt_ok ? "met" : "NOT met", rss_ok ? "met" : "NOT met", all_up ? "yes" : "NO");
    std::printf("fleetd %u io thread(s), exit %d; load %u thread(s); loadavg %s -> %s (%u cpus)\n", o.io_threads, rc,
                o.load_threads, result["loadavg_before"].get<std::string>().c_str(),
                result["loadavg_after"].get<std::string>().c_str(), std::thread::hardware_concurrency());
    if (auto e = load.value("first_error", ""); !e.empty()) std::printf("first error: %s\n", e.c_str());
  }
  return all_up && rc == 0 ? 0 : 1;
}

// ------------------------------------------------------------------------------------------ live
// REST reads and robot messages while fleet re-plans run: the kernel must answer them meanwhile. A grid world
// with many robots executes a plan of deliveries; an operator's fleet re-plan (POST /plans/replan, the same
// policy a breakdown triggers) is requested again as soon as the last one has replaced the plan, so re-plans
// run back to back for the whole measurement. Meanwhile one client reads GET /api/v1/robots/{id} in a loop
// and `_robots-load` sends heartbeats and reports from some of the robots.

struct LiveOptions {
  std::string fleetd = kDefaultFleetd;
  std::string fleetctl = kDefaultFleetctl;
  int side = 50;
  int robots = 1000;
  int ws_robots = 1000;  // all of them: a robot that never connects is lost after the heartbeat timeout
  double rate = 1;
  double duration_s = 10;
  int load_threads = 1;
  bool keep = false;
  bool as_json = false;
};

/// One delivery per box to a leaf chosen by a fixed seed, in the missions batch format.
json live_missions(const json& world) {
  std::vector<std::string> leaves, boxes;
  for (const auto& p : world.at("places"))
    if (p.contains("inside")) leaves.push_back(p.at("name").get<std::string>());
  for (const auto& o : world.at("objects"))
    if (o.value("class", "") == "box") boxes.push_back(o.at("name").get<std::string>());
  std::mt19937_64 rng(11);
  json missions = json::array();
  for (const auto& b : boxes)
    missions.push_back({{"type", "delivery"}, {"object", b}, {"target", leaves[rng() % leaves.size()]}});
  return {{"missions", missions}};
}

/// The plan in execution, from /healthz (a kernel call: reading the plan list would take the store's lock and
/// add its own stalls to what is measured).
std::int64_t current_plan_id(api::HttpClient& c) {
  auto r = c.get("/healthz");
  if (r.status != 200) return 0;
  auto j = json::parse(r.body);
  return j.value("plan", json(nullptr)).is_number() ? j.at("plan").get<std::int64_t>() : 0;
}

int live_bench(const LiveOptions& o) {
  raise_fd_limit();
  TempDir tmp(o.keep);
  const auto world_file = tmp.path() / "world.json";
  {
    Child gen({o.fleetctl, "world", "generate", "grid", "--stems-x", std::to_string(o.side), "--stems-y",
               std::to_string(o.side), "--robots", std::to_string(o.robots), "--objects", std::to_string(o.robots),
               "--seed", "7", "--out", world_file.string()},
              tmp.path() / "fleetctl.log", false);
    if (gen.wait_for(120s).value_or(-1) != 0)
      throw std::runtime_error("fleetctl world generate failed:\n" + tail_of(tmp.path() / "fleetctl.log"));
  }
  const auto world = json::parse(read_text(world_file));
  // 1,000 robots take a while to connect and say nothing until all have: none is lost meanwhile
  ::setenv("FLEETD_HEARTBEAT_TIMEOUT_MS", "120000", 1);
  auto fd = start_fleetd(o.fleetd, tmp.path() / "fleetd.db", world_file.string(), tmp.path() / "fleetd.log", 1);
  api::HttpClient control("127.0.0.1", fd.port, 120s);
  auto submitted = control.post("/api/v1/missions", live_missions(world).dump());
  if (submitted.status != 201)
    throw std::runtime_error("mission submission answered " + std::to_string(submitted.status));
  // the first plan: wait for it to execute (open) before re-planning
  const auto plan_deadline = Clock::now() + 120s;
  std::int64_t first = 0;
  while (Clock::now() < plan_deadline) {
    auto h = json::parse(control.get("/healthz").body);
    if (h.value("plan_open", false)) {
      first = h.at("plan").get<std::int64_t>();
      break;
    }
    std::this_thread::sleep_for(50ms);
  }
  if (!first) throw std::runtime_error("no plan executing after 120 s:\n" + tail_of(fd.log));

  std::atomic<bool> stop{false};
  std::vector<double> get_ms;
  std::thread reader([&] {
    api::HttpClient c("127.0.0.1", fd.port, 60s);
    const std::string target = "/api/v1/robots/" + world.at("robots")[0].at("name").get<std::string>();
    while (!stop) {
      auto t0 = Clock::now();
      auto r = c.get(target);
      get_ms.push_back(ms_since(t0));
      if (r.status != 200) break;
      std::this_thread::sleep_for(2ms);
    }
  });
  std::vector<double> replan_s;
  std::thread replanner([&] {
    api::HttpClient c("127.0.0.1", fd.port, 120s);
    auto last = current_plan_id(c);
    while (!stop) {
      auto t0 = Clock::now();
      if (c.post("/api/v1/plans/replan").status != 202) break;
      // done when the plan has been replaced (or the request was dropped: give it 60 s)
      while (!stop && current_plan_id(c) == last && ms_since(t0) < 60'000) std::this_thread::sleep_for(20ms);
      auto now_id = current_plan_id(c);
      if (now_id != last) replan_s.push_back(ms_since(t0) / 1000.0);
      last = now_id;
    }
  });
  auto handling_before = histogram_buckets(fd.port, "fleetd_robot_message_seconds");
  json load;
  try {
    load = run_helper(
        {"_robots-load", "--port", std::to_string(fd.port), "--world", world_file.string(), "--robots",
         std::to_string(o.ws_robots), "--rate", std::to_string(o.rate), "--duration", std::to_string(o.duration_s),
         "--report-every", "2", "--threads", std::to_string(o.load_threads)},
        tmp.path() / "load.log", std::chrono::milliseconds(static_cast<long>(o.duration_s * 1000) + 120'000));
  } catch (...) {
    stop = true;
    reader.join();
    replanner.join();
    throw;
  }
  auto handling_after = histogram_buckets(fd.port, "fleetd_robot_message_seconds");
  stop = true;
  reader.join();
  replanner.join();
  const int rc = fd.proc->stop(60s);
  json result = {{"bench", "live"},
                 {"side", o.side},
                 {"robots", o.robots},
                 {"ws_robots", o.ws_robots},
                 {"rate_per_robot", o.rate},
                 {"duration_s", o.duration_s},
                 {"replans", replan_s.size()},
                 {"replan_s", latency_summary([&] {
                    std::vector<double> ms;
                    for (double s : replan_s) ms.push_back(s * 1000);
                    return ms;
                  }())},
                 {"rest_get", latency_summary(get_ms)},
                 {"robot_round_trip", load.at("latency")},
                 {"robot_ping_pong", load.at("pong_latency")},
                 {"robot_reports_over_5ms", load.at("slow_reports")},
                 {"robot_slow_windows_at_ms", load.at("slow_windows_at_ms")},
                 {"load_start_unix_ms", load.at("start_unix_ms")},
                 {"fleetd_handling_p99_ms_at_most", quantile_bound_ms(handling_before, handling_after, 0.99)},
                 {"fleetd_exit_code", rc},
                 {"loadavg", loadavg()}};
  const double get_p99 = result["rest_get"].at("p99_ms").get<double>();
  const double ws_p99 = load.at("latency").at("p99_ms").get<double>();
  result["target_p99_5ms_met"] = get_p99 <= 5.0 && ws_p99 <= 5.0 && !replan_s.empty();
  if (o.as_json) {
    std::cout << result.dump(1) << "\n";
  } else {
    std::printf("%dx%d stems, %d robots executing %d deliveries; fleet re-plans back to back for %.1f s\n", o.side,
                o.side, o.robots, o.robots, o.duration_s);
    std::printf("%-22s %8s %8s %8s %8s %8s\n", "", "count", "p50_ms", "p90_ms", "p99_ms", "max_ms");
    auto row = [](const char* name, const json& l) {
      std::printf("%-22s %8ld %8.3f %8.3f %8.3f %8.3f\n", name, l.at("count").get<long>(), l.at("p50_ms").get<double>(),
                  l.at("p90_ms").get<double>(), l.at("p99_ms").get<double>(), l.at("max_ms").get<double>());
    };
    row("fleet re-plan", result["replan_s"]);
    row("GET /robots/{id}", result["rest_get"]);
    row("robot msg round trip", load.at("latency"));
    row("robot ping/pong", load.at("pong_latency"));  // the transport and the machine alone, no fleetd handler
    std::printf("robot reports answered in over 5 ms: %ld of %ld\n", load.at("slow_reports").get<long>(),
                load.at("replies").get<long>());
    std::printf("fleetd's own handling p99 <= %.3f ms; target (p99 <= 5 ms while re-plans run): %s; loadavg %s\n",
                result["fleetd_handling_p99_ms_at_most"].get<double>(),
                result["target_p99_5ms_met"].get<bool>() ? "met" : "NOT met",
                result["loadavg"].get<std::string>().c_str());
  }
  return rc == 0 && !replan_s.empty() ? 0 : 1;
}

}  // namespace

std::function<std::optional<int>()> add_server_benches(CLI::App& app) {
  auto lo = std::make_shared<LiveOptions>();
  auto* lv = app.add_subcommand("live", "REST reads and robot messages while fleet re-plans of a large fleet run");
  lv->add_option("--fleetd", lo->fleetd, "the fleetd binary")->capture_default_str();
  lv->add_option("--fleetctl", lo->fleetctl, "the fleetctl binary (generates the world)")->capture_default_str();
  lv->add_option("--side", lo->side, "grid stems per side")->capture_default_str()->check(CLI::Range(2, 100));
  lv->add_option("-n,--robots", lo->robots, "robots (and as many deliveries)")
      ->capture_default_str()
      ->check(CLI::Range(1, 4000));
  lv->add_option("--ws-robots", lo->ws_robots, "robots that send messages")
      ->capture_default_str()
      ->check(CLI::Range(1, 4000));
  lv->add_option("--rate", lo->rate, "messages per second per sending robot")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 1000.0));
  lv->add_option("--load-threads", lo->load_threads,
                 "threads of the robots' load process (one reads every robot's frames: a re-plan's burst of "
                 "new actions delays the answers it times)")
      ->capture_default_str()
      ->check(CLI::Range(1, 16));
  lv->add_option("-d,--duration", lo->duration_s, "seconds of load")
      ->capture_default_str()
      ->check(CLI::Range(0.5, 600.0));
  lv->add_flag("--keep", lo->keep, "keep the temporary directory (fleetd's log and database)");
  lv->add_flag("--json", lo->as_json, "print JSON instead of a table");

  auto ho = std::make_shared<HttpOptions>();
  auto* h =
      app.add_subcommand("http", "fleetd's mission submissions vs a minimal Beast server answering the same bytes");
  h->add_option("--fleetd", ho->fleetd, "the fleetd binary")->capture_default_str();
  h->add_option("--world", ho->world, "world file imported by fleetd")->capture_default_str();
  h->add_option("-c,--connections", ho->connections, "keep-alive connections")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  h->add_option("-d,--duration", ho->duration_s, "seconds of load per server")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 600.0));
  h->add_option("--max-requests", ho->max_requests, "requests per server at most")
      ->capture_default_str()
      ->check(CLI::Range(1L, 100'000'000L));
  h->add_option("--io-threads", ho->io_threads, "fleetd's (and the ceiling's) I/O threads")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  h->add_option("--load-threads", ho->load_threads, "threads of the load process")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  h->add_flag("--with-planning", ho->with_planning,
              "leave the fleet running, so fleetd plans the missions as they come");
  h->add_flag("--pin", ho->pin, "fleetd and the ceiling on CPU 0, the load on CPU 1");
  h->add_flag("--keep", ho->keep, "keep the temporary directory (fleetd's log and database)");
  h->add_flag("--json", ho->as_json, "print JSON instead of a table");
  h->add_flag("--auth", ho->auth, "fleetd with authentication on (the load sends a token)");
  h->add_flag("--tls", ho->tls, "fleetd with TLS (a certificate made with the openssl command; the load speaks https)");

  auto ro = std::make_shared<RobotsOptions>();
  auto* r = app.add_subcommand("robots", "N robot WebSockets with heartbeats and reports: reply latency, fleetd RSS");
  r->add_option("--fleetd", ro->fleetd, "the fleetd binary")->capture_default_str();
  r->add_option("--fleetctl", ro->fleetctl, "the fleetctl binary (generates the world)")->capture_default_str();
  r->add_option("-n,--robots", ro->robots, "robot connections")->capture_default_str()->check(CLI::Range(1, 4000));
  r->add_option("--rate", ro->rate, "messages per second per robot")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 1000.0));
  r->add_option("-d,--duration", ro->duration_s, "seconds of load")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 600.0));
  r->add_option("--report-every", ro->report_every,
                "every k-th message is an action report (timed), the rest heartbeats")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  r->add_option("--io-threads", ro->io_threads, "fleetd's I/O threads")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  r->add_option("--load-threads", ro->load_threads, "threads of the load process's io_context")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  r->add_flag("--pin", ro->pin, "fleetd on CPU 0, the load on CPU 1");
  r->add_flag("--keep", ro->keep, "keep the temporary directory (fleetd's log and database)");
  r->add_flag("--json", ro->as_json, "print JSON instead of a table");
  r->add_flag("--auth", ro->auth, "fleetd with authentication on (each robot connects with its own robot token)");
  r->add_flag("--tls", ro->tls, "fleetd with TLS (the robots speak wss)");

  // hidden helpers (group "" hides them from --help): the load and the ceiling, each in its own process
  struct Hidden {
    std::uint16_t port = 0;
    int connections = 8, robots = 200, report_every = 2;
    double duration_s = 5, rate = 10, max_s = 600, connect_s = 60;
    long max_requests = 1'000'000;
    unsigned threads = 1;
    int cpu = -1;
    std::string bodies, answer, world, db, token, tokens;
    bool tls = false;
  };
  auto hd = std::make_shared<Hidden>();
  auto* hl = app.add_subcommand("_http-load", "")->group("");
  hl->add_option("--port", hd->port)->required();
  hl->add_option("--connections", hd->connections);
  hl->add_option("--duration", hd->duration_s);
  hl->add_option("--max-requests", hd->max_requests);
  hl->add_option("--threads", hd->threads);
  hl->add_option("--bodies", hd->bodies)->required();
  hl->add_option("--cpu", hd->cpu);
  hl->add_option("--token", hd->token);
  hl->add_flag("--tls", hd->tls);
  auto* hs = app.add_subcommand("_http-serve", "")->group("");
  hs->add_option("--answer", hd->answer)->required();
  hs->add_option("--threads", hd->threads);
  hs->add_option("--max-seconds", hd->max_s);
  auto* hf = app.add_subcommand("_http-durable", "")->group("");
  hf->add_option("--answer", hd->answer)->required();
  hf->add_option("--db", hd->db)->required();
  hf->add_option("--max-seconds", hd->max_s);
  auto* rl = app.add_subcommand("_robots-load", "")->group("");
  rl->add_option("--port", hd->port)->required();
  rl->add_option("--world", hd->world)->required();
  rl->add_option("--robots", hd->robots);
  rl->add_option("--rate", hd->rate);
  rl->add_option("--duration", hd->duration_s);
  rl->add_option("--report-every", hd->report_every);
  rl->add_option("--threads", hd->threads);
  rl->add_option("--connect-seconds", hd->connect_s);
  rl->add_option("--cpu", hd->cpu);
  rl->add_option("--tokens", hd->tokens);
  rl->add_flag("--tls", hd->tls);

  return [=]() -> std::optional<int> {
    if ((hl->parsed() || rl->parsed()) && hd->cpu >= 0 && !pin_to_cpu(0, hd->cpu))
      throw std::runtime_error("cannot pin the load to CPU " + std::to_string(hd->cpu));
    if (lv->parsed()) return live_bench(*lo);
    if (h->parsed()) return http_bench(*ho);
    if (r->parsed()) return robots_bench(*ro);
    if (hl->parsed())
      return http_load_main(hd->port, hd->connections, hd->duration_s, hd->max_requests, std::max(1u, hd->threads),
                            hd->bodies, hd->token, hd->tls);
    if (hs->parsed()) return http_serve_main(hd->answer, std::max(1u, hd->threads), hd->max_s);
    if (hf->parsed()) return http_durable_main(hd->answer, hd->db, hd->max_s);
    if (rl->parsed())
      return robots_load_main(hd->port, hd->world, hd->robots, hd->rate, hd->duration_s, hd->report_every,
                              std::max(1u, hd->threads), hd->connect_s, hd->tokens, hd->tls);
    return std::nullopt;
  };
}

}  // namespace fleetd::bench
