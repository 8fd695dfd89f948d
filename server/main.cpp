// fleetd: the fleet management daemon. `fleetd --config FILE` plus flags and FLEETD_* environment overrides
// (docs/configuration.md). Exit codes: 0 clean stop, 1 start-up failure, 2 configuration/usage error.
#include <fleetd/server/config.hpp>
#include <fleetd/server/daemon.hpp>
#include <fleetd/server/logging.hpp>

#include <spdlog/spdlog.h>

#include <csignal>
#include <cstdlib>
#include <iostream>

#ifdef FLEETD_MIMALLOC
#include <mimalloc.h>
#endif

int main(int argc, char** argv) {
#ifdef FLEETD_MIMALLOC
  // Keep freed memory committed for 10 s instead of mimalloc's 0.1 s: a plan of a large site (a world of
  // 15,000 places is a few MB per copy) allocates the same large blocks at every arrival, and on virtual
  // machines each page given back and touched again is a costly fault (p99 of planning an arrival on a
  // 500-robot site 86-115 ms with the default, 34-39 ms with this: docs/benchmarks.md). The memory is held
  // for a while after a peak, never more than the peak.
  mi_option_set(mi_option_decommit_delay, 10'000);
#endif
  using namespace fleetd::server;
  CommandLine cl;
  try {
    cl = parse_command_line(argc, argv, [](const char* name) { return std::getenv(name); });
    if (cl.exit_code) return *cl.exit_code;
    setup_logging(cl.config.log_level, cl.config.log_format);
  } catch (const ConfigError& e) {
    std::cerr << "fleetd: configuration error: " << e.what() << "\n";
    return 2;
  }

  // block the stop signals in every thread; this one waits for them
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  std::signal(SIGPIPE, SIG_IGN);

  Daemon daemon(cl.config);
  try {
    daemon.start();
  } catch (const std::exception& e) {
    spdlog::critical("fleetd could not start: {}", e.what());
    return 1;
  }
  int sig = 0;
  sigwait(&stop_signals, &sig);
  spdlog::info("received {}", sig == SIGINT ? "SIGINT" : "SIGTERM");
  daemon.stop();
  return 0;
}
