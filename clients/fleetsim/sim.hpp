// fleetsim's engine: one io_context (run by --threads threads), one strand per simulated robot, each robot a
// set of coroutines on its strand (connect/read, write queue, heartbeat, action executor). Beast is included
// only by sim.cpp.
#pragma once

#include "options.hpp"

namespace fleetsim {

enum Exit : int {
  ok = 0,
  internal_error = 1,
  input_error = 2,       // bad flags, scenario, world, or a name the server does not know
  missions_failed = 3,   // --until-complete: every mission ended, but not all completed
  safety_violation = 4,  // two robots were in one place at one time (wins over every other code but 1, 2, 5)
  unreachable = 5,       // fleetd could not be reached (or was lost for good)
  timed_out = 6,         // --until-complete: --timeout passed (or interrupted) before every mission ended
};

/// Runs the simulation to its end; prints the timeline to stdout, problems to stderr. Returns an Exit code.
int run(Options options);

}  // namespace fleetsim
