// fleetd: the fleet management daemon. `fleetd --config FILE` plus flags and FLEETD_* environment overrides
// (docs/configuration.md). Exit codes: 0 clean stop, 1 start-up failure, 2 configuration/usage error.
#include <fleetd/server/config.hpp>
#include <fleetd/server/daemon.hpp>
#include <fleetd/server/logging.hpp>

#include <spdlog/spdlog.h>

#include <csignal>
#include <cstdlib>
#include <iostream>

int main(int argc, char** argv) {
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
