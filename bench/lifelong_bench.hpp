// fleet-bench lifelong: continuous operation on a simulated clock, in one process (no sockets, no sleeps).
// Deliveries arrive as a seeded Poisson stream; robots execute what the server's Dispatcher releases; new
// missions are planned into the running plan (core::ReplanPolicy::add_missions, arrivals: incremental) or
// the fleet is drained and everything is planned again (arrivals: drain), side by side.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace fleetd::bench {

struct LifelongOptions {
  std::vector<std::string> worlds = {"paper", "grid20",
                                     "grid50"};     // paper: 6x6/8 robots; grid20: 20x20/50; grid50: 50x50/500
  std::vector<int> loads = {25, 50, 75, 100, 125};  // % of the capacity bound
  double minutes = 0;  // simulated time per run; 0: the world's default (60, 30, 10 minutes)
  double noise = 0;    // moves take up to this fraction longer (uniform), as fleetsim's --noise
  std::uint64_t seed = 1;
  /// incremental: the commitment horizon (core::ArrivalOptions::horizon_ms; fleetd's
  /// planning.arrival_horizon_ms, whose default this is); 0: the whole remaining plan is committed
  std::int64_t horizon_ms = 10'000;
  std::string policies = "both";  // both | incremental | drain
  bool as_json = false;
  bool parts = false;  // print where an incremental arrival's planning time goes (always in the JSON)
};

/// Prints a table (or JSON) of every world x load x policy. Returns the exit code (1 if a merged plan failed
/// the validator).
int lifelong(const LifelongOptions& options);

}  // namespace fleetd::bench
