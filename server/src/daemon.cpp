#include <fleetd/server/daemon.hpp>

#include <fleetd/rest/routes.hpp>

#include <fleetd/api/http_server.hpp>
#include <fleetd/api/metrics.hpp>
#include <fleetd/api/router.hpp>
#include <fleetd/server/fleet.hpp>
#include <fleetd/server/tokens.hpp>
#include <fleetd/server/worker_pool.hpp>
#include <fleetd/storage/store.hpp>

#include <spdlog/spdlog.h>

#include <map>
#include <memory>
#include <mutex>
#include <string_view>
#include <tuple>

namespace fleetd::server {

struct Daemon::Impl {
  Config cfg;
  api::Metrics metrics;
  std::unique_ptr<storage::Store> store;
  std::unique_ptr<WorkerPool> pool;
  std::unique_ptr<Fleet> fleet;
  std::unique_ptr<TokenRegistry> tokens;
  api::Router router;
  std::unique_ptr<api::HttpServer> http;
  bool running = false;
};

Daemon::Daemon(Config config) : impl_(std::make_unique<Impl>()) { impl_->cfg = std::move(config); }

Daemon::~Daemon() { stop(); }

void Daemon::start() {
  auto& im = *impl_;
  if (im.running) return;
  validate(im.cfg);
  storage::StoreConfig store_config;
  store_config.path = im.cfg.db_path;
  store_config.power_loss = im.cfg.durability == "power_loss";
  im.store = storage::open_store(store_config);
  im.pool = std::make_unique<WorkerPool>(im.cfg.worker_threads,
                                         ThreadPriority{static_cast<int>(im.cfg.planner_nice), /*batch=*/true});
  im.fleet = std::make_unique<Fleet>(im.cfg, *im.store, *im.pool, im.metrics);
  im.fleet->start();

  im.metrics.describe("fleetd_http_requests_total", api::Metrics::Kind::counter,
                      "HTTP requests by route, method and status");
  im.metrics.describe("fleetd_http_request_duration_seconds", api::Metrics::Kind::histogram,
                      "HTTP handling time by route");
  rest::add_routes(im.router, *im.fleet, im.metrics);
  im.router.set_allowed_origins(im.cfg.allowed_origins);
  im.metrics.describe("fleetd_auth_refusals_total", api::Metrics::Kind::counter,
                      "Requests and upgrades refused for want of a valid token (401) or of a role (403)");
  if (im.cfg.insecure_no_auth) {
    spdlog::warn(
        "AUTHENTICATION IS OFF (--insecure-no-auth): anyone who reaches {} may submit, cancel, pause, "
        "replace the world and connect as any robot. For local experiments only.",
        im.cfg.listen_address);
  } else {
    const auto file = im.cfg.tokens_file.empty() ? im.cfg.db_path + ".tokens.json" : im.cfg.tokens_file;
    im.tokens = std::make_unique<TokenRegistry>(file, im.cfg.auth_secret);
    if (auto admin = im.tokens->bootstrap(); !admin.empty())
      spdlog::warn(
          "no tokens yet: issued token 'admin' (role admin) into {} (mode 0600); use it to issue the others "
          "(fleetctl token create, docs/security.md) and keep it safe",
          admin);
    im.router.set_tokens(&im.tokens->store());
    rest::add_token_routes(im.router, *im.tokens);
    spdlog::info("authentication on: {} token(s) from {}", im.tokens->store().records().size(), file);
  }
  im.router.on_internal_error([](const api::Request& req, std::string_view what) {
    spdlog::error("500 on {} {}: {}", api::to_string(req.method), req.path, what);
  });

  api::ServerOptions opt;
  opt.address = im.cfg.listen_address;
  opt.port = im.cfg.port;
  opt.threads = im.cfg.io_threads;
  opt.handler_threads = im.cfg.handler_threads;
  opt.body_limit = im.cfg.body_limit;
  opt.read_timeout = std::chrono::milliseconds(im.cfg.read_timeout_ms);
  opt.ws_message_limit = im.cfg.ws_message_limit;
  opt.ws_queue_limit = im.cfg.ws_queue_limit;
  opt.tls_cert_file = im.cfg.tls_cert_file;
  opt.tls_key_file = im.cfg.tls_key_file;
  opt.on_error = [](const std::string& what) { spdlog::error("{}", what); };
  // The request counters' series, found once per (route, method, status): rendering their labels for every
  // request cost about a twentieth of a mission submission.
  struct RequestSeries {
    std::mutex mu;
    std::map<std::tuple<std::string, api::Method, int>, std::pair<api::Metrics::SeriesRef, api::Metrics::SeriesRef>,
             std::less<>>
        refs;
  };
  auto series = std::make_shared<RequestSeries>();
  auto* metrics = &im.metrics;
  im.http = std::make_unique<api::HttpServer>(
      opt, im.router, [metrics, series](const api::Request& req, const std::string& route, int status, double seconds) {
        std::pair<api::Metrics::SeriesRef, api::Metrics::SeriesRef> refs;
        {
          std::lock_guard lk(series->mu);
          auto it = series->refs.find(std::forward_as_tuple(route, req.method, status));
          if (it == series->refs.end()) {
            auto count = metrics->series("fleetd_http_requests_total", api::Metrics::Kind::counter,
                                         {{"route", route},
                                          {"method", std::string(api::to_string(req.method))},
                                          {"status", std::to_string(status)}});
            auto latency = metrics->series("fleetd_http_request_duration_seconds", api::Metrics::Kind::histogram,
                                           {{"route", route}});
            it = series->refs.emplace(std::make_tuple(route, req.method, status), std::make_pair(count, latency)).first;
          }
          refs = it->second;
        }
        refs.first.add();
        refs.second.observe(seconds);
        if (status == 401 || status == 403)
          metrics->add("fleetd_auth_refusals_total", {{"status", std::to_string(status)}});
        spdlog::debug("{} {} -> {} ({:.2f} ms)", api::to_string(req.method), req.target, status, seconds * 1000);
      });
  im.http->start();
  im.running = true;
  spdlog::info("fleetd listening on {}:{} (db {}, {} planning workers)", im.cfg.listen_address, im.http->port(),
               im.cfg.db_path, im.cfg.worker_threads);
  if (!im.cfg.tls_cert_file.empty()) {
    spdlog::info("TLS on: HTTPS and WSS only, certificate {}", im.cfg.tls_cert_file);
  } else if (im.cfg.listen_address != "127.0.0.1" && im.cfg.listen_address != "::1") {
    spdlog::warn(
        "TLS is off on {}: tokens and data cross the network in clear text (tls_cert_file, "
        "docs/security.md)",
        im.cfg.listen_address);
  }
}

void Daemon::stop() {
  auto& im = *impl_;
  if (!im.running) return;
  im.running = false;
  spdlog::info("fleetd stopping");
  im.fleet->stop();  // no new rounds; robots and operators get close frames
  im.http->stop();   // stop accepting, finish the close handshakes, join the I/O threads
  im.pool->stop();   // runs what is queued, joins
  im.http.reset();
  im.fleet.reset();
  im.pool.reset();
  im.store.reset();  // every write was committed; closing checkpoints the WAL
  im.tokens.reset();
  spdlog::info("fleetd stopped");
  spdlog::default_logger()->flush();
}

std::uint16_t Daemon::port() const { return impl_->http ? impl_->http->port() : 0; }
Fleet& Daemon::fleet() { return *impl_->fleet; }
const api::Router& Daemon::router() const { return impl_->router; }
api::Metrics& Daemon::metrics() { return impl_->metrics; }

}  // namespace fleetd::server
