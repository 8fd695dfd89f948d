// fleet-bench stall: the worst inputs of issue 12 against a live fleetd, and the longest time its I/O thread
// was held. fleetd (one I/O thread, authentication on, optionally TLS, the fleet paused unless
// --with-planning) runs as a child process. Two probe clients send requests back to back on their own
// keep-alive connections and record every round trip: `io` a GET that the router answers 404 on the I/O
// thread itself, `kernel` GET /healthz, which waits for the kernel loop. A robot heartbeats every 100 ms
// with fleetd's heartbeat timeout at 1 s. Then each hostile input is sent (each --repeat times, one
// connection each). A request that held the I/O thread shows as a long io round trip while it was handled;
// a hold of 1 s would make fleetd declare the robot lost ("robot robot1 lost" in its log). The table gives,
// per input, the answers and the longest round trips while it was in flight; then the io probe's longest
// round trip over the run beside its median and the machine's own noise (the longest in a quiet 2 s).
#include "stall_bench.hpp"

#include <fleetd/api/http_client.hpp>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

extern char** environ;

namespace fleetd::bench {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

#ifdef FLEETD_BINARY
constexpr const char* kFleetd = FLEETD_BINARY;
#else
constexpr const char* kFleetd = "build/server/fleetd";
#endif

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

double ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

struct Proc {
  pid_t pid = -1;
  Proc(const std::vector<std::string>& argv, const fs::path& log) {
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&fa, 2, 1);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    int rc = posix_spawn(&pid, args[0], &fa, nullptr, args.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    if (rc != 0) throw std::runtime_error("cannot start " + argv[0]);
  }
  /// Exit status once ended within `t` (128 + signal), else -1.
  int wait(std::chrono::milliseconds t) {
    auto end = Clock::now() + t;
    while (pid > 0 && Clock::now() < end) {
      int st = 0;
      if (waitpid(pid, &st, WNOHANG) == pid) {
        pid = -1;
        return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      }
      std::this_thread::sleep_for(10ms);
    }
    return -1;
  }
  [[nodiscard]] bool alive() const { return pid > 0 && kill(pid, 0) == 0 && waitpid(pid, nullptr, WNOHANG) == 0; }
  ~Proc() {
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
  }
};

struct Options {
  std::string fleetd = kFleetd;
  int repeat = 5;
  bool tls = false;
  bool with_planning = false;  // leave the fleet running: accepted missions are planned meanwhile
  bool keep = false;
  bool as_json = false;
};

/// One hostile input: how to send it (on a fresh connection) and what it is.
struct Input {
  std::string name;
  std::function<std::string()> send;  // returns what came back ("413 payload_too_large", "closed")
};

std::string code_of(const api::ClientResponse& r) {
  auto j = json::parse(r.body, nullptr, false);
  std::string code = j.is_object() && j.contains("error") ? j["error"].value("code", "") : "";
  return std::to_string(r.status) + (code.empty() ? "" : " " + code);
}

int run(const Options& o) {
  std::string tmpl = (fs::temp_directory_path() / "fleet-bench-stall-XXXXXX").string();
  if (!mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
  const fs::path dir = tmpl;
  struct Cleanup {
    fs::path d;
    bool keep;
    ~Cleanup() {
      std::error_code ec;
      if (keep)
        std::fprintf(stderr, "fleet-bench: kept %s\n", d.c_str());
      else
        fs::remove_all(d, ec);
    }
  } cleanup{dir, o.keep};

  api::ClientTls tls;
  std::vector<std::string> argv{o.fleetd,
                                "--listen",
                                "127.0.0.1",
                                "--port",
                                "0",
                                "--db",
                                (dir / "f.db").string(),
                                "--world",
                                FLEETD_SOURCE_DIR "/config/worlds/paper-6x6.json",
                                "--tokens-file",
                                (dir / "tokens.json").string(),
                                "--heartbeat-timeout-ms",
                                "1000",
                                "--io-threads",
                                "1",
                                "--log-level",
                                "info"};
  if (o.tls) {
    const auto cert = (dir / "cert.pem").string(), key = (dir / "key.pem").string();
    const auto cmd =
        "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 1 -subj /CN=localhost "
        "-addext subjectAltName=IP:127.0.0.1,DNS:localhost -keyout " +
        key + " -out " + cert + " 2>/dev/null";
    if (std::system(cmd.c_str()) != 0)
      throw std::runtime_error("openssl req failed (is the openssl package installed?)");
    argv.insert(argv.end(), {"--tls-cert", cert, "--tls-key", key});
    tls.enabled = true;
    tls.ca_file = cert;
  }
  const auto log = dir / "fleetd.log";
  Proc fleetd(argv, log);
  std::uint16_t port = 0;
  const std::string mark = "fleetd listening on ";
  for (auto end = Clock::now() + 60s; !port;) {
    if (Clock::now() > end || fleetd.wait(20ms) >= 0)
      throw std::runtime_error("fleetd did not start:\n" + read_text(log));
    auto text = read_text(log);
    if (auto at = text.find(mark); at != std::string::npos) {
      auto addr = text.substr(at + mark.size(), text.find_first_of(" \n", at + mark.size()) - at - mark.size());
      port = static_cast<std::uint16_t>(std::stoi(addr.substr(addr.rfind(':') + 1)));
    }
  }
  std::string admin = read_text(dir / "tokens.json.admin-token");
  while (!admin.empty() && (admin.back() == '\n' || admin.back() == '\r')) admin.pop_back();
  auto client = [&] {
    auto c = std::make_unique<api::HttpClient>("127.0.0.1", port, 30s, tls);
    c->set_header("Authorization", "Bearer " + admin);
    return c;
  };
  auto robot_token = [&](const std::string& robot) {
    auto r = client()->post("/api/v1/tokens", json{{"name", robot}, {"role", "robot"}, {"robot", robot}}.dump());
    if (r.status != 201) throw std::runtime_error("cannot issue a robot token: " + r.body);
    return json::parse(r.body)["token"].get<std::string>();
  };
  const auto robot1 = robot_token("robot1"), robot2 = robot_token("robot2");
  // paused, accepted missions are stored but not planned: the planner's threads would compete with the
  // I/O thread for this machine's cores, and planning has its own benchmarks
  if (!o.with_planning && client()->post("/api/v1/fleet/pause").status / 100 != 2)
    throw std::runtime_error("fleet pause refused");

  // ---- the robot: hello, then a heartbeat every 100 ms
  std::atomic<bool> stop{false};
  api::WsClient robot("127.0.0.1", port, "/ws/robots/robot1", 10s, {{"Authorization", "Bearer " + robot1}}, tls);
  robot.send(json{{"type", "hello"}, {"robot", "robot1"}, {"protocol", 1}}.dump());
  std::thread beat([&] {
    while (!stop) {
      robot.send(R"({"type":"heartbeat"})");
      while (robot.receive(0ms)) {}
      std::this_thread::sleep_for(100ms);
    }
  });

  // ---- two probes, back to back, every round trip with its end time: a GET the router answers 404 on the
  // I/O thread itself (the I/O thread alone), and GET /healthz, which asks the kernel loop (loop.call: the
  // I/O thread waits for the kernel's unit of work in progress)
  std::mutex mu;
  std::vector<std::pair<Clock::time_point, double>> rtts, kernel_rtts;  // (end, round trip ms)
  auto probe_loop = [&](const char* target, std::vector<std::pair<Clock::time_point, double>>& out) {
    auto c = std::make_unique<api::HttpClient>("127.0.0.1", port, 30s, tls);
    c->set_header("Authorization", "Bearer " + admin);
    while (!stop) {
      auto t0 = Clock::now();
      try {
        (void)c->get(target);
      } catch (const std::exception&) {
        c = std::make_unique<api::HttpClient>("127.0.0.1", port, 30s, tls);
        c->set_header("Authorization", "Bearer " + admin);
      }
      auto t1 = Clock::now();
      std::lock_guard lk(mu);
      out.emplace_back(t1, ms(t1 - t0));
    }
  };
  std::thread probe([&] { probe_loop("/api/v1/no-such-route", rtts); });
  std::thread kernel_probe([&] { probe_loop("/healthz", kernel_rtts); });
  const auto quiet_from = Clock::now();
  std::this_thread::sleep_for(2s);  // the probe's quiet baseline: what the machine alone does to a round trip
  const auto quiet_to = Clock::now();

  // ---- the inputs
  auto deep = [](std::size_t n, const std::string& open, const std::string& close, const std::string& inner) {
    std::string s;
    s.reserve(n * (open.size() + close.size()) + inner.size());
    for (std::size_t i = 0; i < n; ++i) s += open;
    s += inner;
    for (std::size_t i = 0; i < n; ++i) s += close;
    return s;
  };
  auto post = [&](std::string method, std::string target, std::string body) {
    return [&client, method, target, body] { return code_of(client()->request(method, target, body)); };
  };
  auto frame = [&](std::string robot, std::string token, std::string text) {
    return [&port, &tls, robot, token, text] {
      try {
        api::WsClient ws("127.0.0.1", port, "/ws/robots/" + robot, 10s, {{"Authorization", "Bearer " + token}}, tls);
        ws.send(text);
        auto m = ws.receive(5s);
        if (!m) return std::string(ws.closed() ? "closed " + std::to_string(ws.close_code()) : "no answer");
        auto j = json::parse(*m, nullptr, false);
        return j.is_object() ? j.value("type", "?") + " " + j.value("code", "") : std::string("?");
      } catch (const std::exception& e) {
        return std::string(e.what()).substr(0, 40);
      }
    };
  };
  json patrol_places = json::array();
  for (int i = 0; i < 100; ++i) patrol_places.push_back(i % 2 ? "corridor101" : "corridor3405");
  json batch = json::array();
  for (int i = 0; i < 1000; ++i)
    batch.push_back({{"id", "g" + std::to_string(i)}, {"type", "goto"}, {"place", "corridor3405"}});
  std::vector<Input> inputs = {
      {"10^5 nested arrays in a place (POST places)",
       post("POST", "/api/v1/world/places",
            R"({"name":"x","type":"corridor","position":)" + deep(100'000, "[", "]", "0") + "}")},
      {"10^5 nested objects (PATCH a place)",
       post("PATCH", "/api/v1/world/places/corridor101", deep(100'000, R"({"a":)", "}", "0"))},
      {"duplicate key, 4.5*10^5 deep (PUT world)",
       post("PUT", "/api/v1/world", R"({"name":"w","name":)" + deep(450'000, "[", "]", "0") + "}")},
      {"duplicate keys in POST missions",
       post("POST", "/api/v1/missions", R"({"id":"d","id":"e","type":"goto","place":"corridor101"})")},
      {"patrol rounds 10^7",
       post("POST", "/api/v1/missions",
            json{{"id", "p7"}, {"type", "patrol"}, {"places", patrol_places}, {"rounds", 10'000'000}}.dump())},
      {"patrol rounds 10^8",
       post("POST", "/api/v1/missions",
            json{{"id", "p8"}, {"type", "patrol"}, {"places", patrol_places}, {"rounds", 100'000'000}}.dump())},
      {"patrol of 100 places x 10 rounds (the largest)",
       post("POST", "/api/v1/missions", json{{"type", "patrol"}, {"places", patrol_places}, {"rounds", 10}}.dump())},
      {"1,000 missions in one POST (the largest)", post("POST", "/api/v1/missions", batch.dump())},
      {"robot speed 1e-300 (PATCH a robot)", post("PATCH", "/api/v1/world/robots/robot3", R"({"speed":1e-300})")},
      {"body over the limit (2 MiB)", post("POST", "/api/v1/missions", std::string(2 << 20, ' '))},
      {"frame 1e999 before hello", frame("robot2", robot2, "1e999")},
      {"frame of 60,000 nested arrays", frame("robot2", robot2, deep(30'000, "[", "]", "0"))},
      {"hello with protocol 4294967297",
       frame("robot2", robot2, R"({"type":"hello","robot":"robot2","protocol":4294967297})")},
  };

  json rows = json::array();
  std::map<std::string, std::vector<std::string>> answers;
  std::vector<std::tuple<Clock::time_point, Clock::time_point, std::string>> windows;  // each send's window
  for (const auto& in : inputs) {
    double worst = 0, worst_kernel = 0;
    std::vector<std::string> seen;
    for (int k = 0; k < o.repeat; ++k) {
      const auto t0 = Clock::now();
      std::string a;
      try {
        a = in.send();
      } catch (const std::exception& e) {
        a = std::string("error: ") + e.what();
      }
      std::this_thread::sleep_for(30ms);  // the probe's round trip in flight at the end completes
      const auto t1 = Clock::now();
      windows.emplace_back(t0, t1, in.name);
      if (std::find(seen.begin(), seen.end(), a) == seen.end()) seen.push_back(a);
      std::lock_guard lk(mu);
      // round trips that ended while this input was in flight (or just after); a probe request that started
      // before it and was held ends inside the window
      for (const auto& [end, rt] : rtts)
        if (end >= t0 && end <= t1) worst = std::max(worst, rt);
      for (const auto& [end, rt] : kernel_rtts)
        if (end >= t0 && end <= t1) worst_kernel = std::max(worst_kernel, rt);
    }
    std::string all;
    for (const auto& s : seen) all += (all.empty() ? "" : " | ") + s;
    rows.push_back(
        {{"input", in.name}, {"answers", all}, {"worst_probe_ms", worst}, {"worst_kernel_probe_ms", worst_kernel}});
  }
  std::this_thread::sleep_for(1500ms);  // more than the heartbeat timeout: a robot held too long is lost by now
  stop = true;
  probe.join();
  kernel_probe.join();
  beat.join();

  std::vector<double> all;
  double longest = 0, quiet_longest = 0;
  Clock::time_point longest_end = quiet_from;
  for (const auto& [end, rt] : rtts) {
    all.push_back(rt);
    if (rt > longest) longest_end = end;
    longest = std::max(longest, rt);
    if (end >= quiet_from && end <= quiet_to) quiet_longest = std::max(quiet_longest, rt);
  }
  // when the longest io round trip ended: in which input's window, or how long after the last one (a stall
  // after the inputs is the planning of what they left accepted, with --with-planning)
  std::string longest_when = "in the quiet 2 s before the inputs";
  if (longest_end > quiet_to) {
    longest_when = "between inputs";
    for (const auto& [t0, t1, name] : windows)
      if (longest_end >= t0 && longest_end <= t1) longest_when = "during: " + name;
    if (!windows.empty() && longest_end > std::get<1>(windows.back()))
      longest_when =
          std::to_string(static_cast<long>(ms(longest_end - std::get<1>(windows.back())))) + " ms after the last input";
  }
  double kernel_longest = 0;
  std::vector<double> kall;
  for (const auto& [end, rt] : kernel_rtts) {
    kall.push_back(rt);
    kernel_longest = std::max(kernel_longest, rt);
  }
  const auto text = read_text(log);
  const bool lost = text.find("robot robot1 lost") != std::string::npos;
  const bool alive = fleetd.alive();
  robot.close();
  kill(fleetd.pid, SIGTERM);
  const int rc = fleetd.wait(30s);
  json result = {{"bench", "stall"},
                 {"tls", o.tls},
                 {"auth", true},
                 {"repeat", o.repeat},
                 {"inputs", rows},
                 {"probe_round_trips", all.size()},
                 {"probe_p50_ms", quantile(all, 0.5)},
                 {"probe_p99_ms", quantile(all, 0.99)},
                 {"longest_stall_ms", longest},
                 {"longest_stall_when", longest_when},
                 {"quiet_longest_ms", quiet_longest},
                 {"kernel_probe_p50_ms", quantile(kall, 0.5)},
                 {"kernel_probe_longest_ms", kernel_longest},
                 {"planning", o.with_planning},
                 {"robot_lost", lost},
                 {"fleetd_alive", alive},
                 {"fleetd_exit_code", rc},
                 {"target_ms", 50},
                 {"target_met", longest <= 50 && !lost && alive}};
  if (o.as_json) {
    std::cout << result.dump(1) << "\n";
  } else {
    std::printf(
        "fleetd, 1 I/O thread, auth on%s, fleet %s; probes back to back: io = a GET the router answers itself "
        "(404), kernel = GET /healthz (through the kernel loop); robot1 heartbeats every 100 ms (timeout 1 s); "
        "each input x%d\n\n",
        o.tls ? ", TLS" : "", o.with_planning ? "running (planning)" : "paused", o.repeat);
    std::printf("%-50s %10s %12s  %s\n", "input", "io_max", "kernel_max", "answers");
    for (const auto& r : rows)
      std::printf("%-50s %7.2f ms %9.2f ms  %s\n", r["input"].get<std::string>().c_str(),
                  r["worst_probe_ms"].get<double>(), r["worst_kernel_probe_ms"].get<double>(),
                  r["answers"].get<std::string>().c_str());
    std::printf(
        "\nio probe: %zu round trips, p50 %.3f ms, p99 %.3f ms, longest %.2f ms (target: no I/O-thread stall over "
        "50 ms) -> %s\n",
        all.size(), quantile(all, 0.5), quantile(all, 0.99), longest, longest <= 50 ? "met" : "NOT met");
    std::printf("the longest io round trip ended %s\n", longest_when.c_str());
    std::printf("kernel probe (/healthz): %zu round trips, p50 %.3f ms, longest %.2f ms\n", kall.size(),
                quantile(kall, 0.5), kernel_longest);
    std::printf("longest probe round trip in the 2 s before any input (the machine's own noise): %.2f ms\n",
                quiet_longest);
    std::printf("robot1 declared lost: %s; fleetd alive after every input: %s; exit code at SIGTERM %d\n",
                lost ? "YES" : "no", alive ? "yes" : "NO", rc);
  }
  return result["target_met"].get<bool>() ? 0 : 1;
}

}  // namespace

std::function<std::optional<int>()> add_stall_bench(CLI::App& app) {
  auto o = std::make_shared<Options>();
  auto* s = app.add_subcommand("stall",
                               "the worst inputs of issue 12 against a live fleetd: the longest I/O-thread stall "
                               "(probe round trips) and whether a heartbeating robot was declared lost");
  s->add_option("--fleetd", o->fleetd, "the fleetd binary");
  s->add_option("--repeat", o->repeat, "times each input is sent")->check(CLI::Range(1, 1000));
  s->add_flag("--tls", o->tls, "run fleetd with TLS (a certificate made with the openssl command)");
  s->add_flag("--with-planning", o->with_planning,
              "leave the fleet running, so accepted missions are planned meanwhile");
  s->add_flag("--keep", o->keep, "keep the temporary folder (fleetd's log)");
  s->add_flag("--json", o->as_json, "print JSON instead of a table");
  return [s, o]() -> std::optional<int> {
    if (!s->parsed()) return std::nullopt;
    return run(*o);
  };
}

}  // namespace fleetd::bench
