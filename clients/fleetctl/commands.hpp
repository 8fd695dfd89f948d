// fleetctl's subcommands. Each `add_*` registers a CLI11 subcommand whose callback stores the exit code;
// codes are grouped by meaning (Fast Downward's habit) and are part of the interface scripts rely on.
#pragma once

#include <CLI/CLI.hpp>

#include <memory>

namespace fleetctl {

enum Exit : int {
  ok = 0,
  internal_error = 1,  // a bug: an exception nobody expected
  input_error = 2,     // bad flags, unreadable or invalid world/mission/plan files
  cannot_plan = 3,     // the planner returned a partial or failed plan
  invalid_plan = 4,    // the validator rejected the plan
  unreachable = 5,     // fleetd could not be reached (refused, reset, timed out)
  timed_out = 6,       // a watch or wait gave up (--timeout)
};
// Server commands: a 4xx answer exits input_error (2), a 5xx internal_error (1); `mission watch` exits
// cannot_plan (3) when some mission failed or was cancelled.

/// Where a subcommand leaves its exit code (CLI11 callbacks return nothing).
struct Result {
  int code = ok;
};

void add_world_commands(CLI::App& app, const std::shared_ptr<Result>& result);
/// plan, validate, pddl; compiled only when core has the planners (see clients/CMakeLists.txt).
void add_plan_commands(CLI::App& app, const std::shared_ptr<Result>& result);

/// world export/import, mission, plan show, robots, block/unblock, replan, events: against a running fleetd.
void add_server_commands(CLI::App& app, const std::shared_ptr<Result>& result);

/// Prints a fleetd::json::JsonError (or any exception) to stderr in the "what, where, rule" form.
int report_input_error(const std::exception& e);

}  // namespace fleetctl
