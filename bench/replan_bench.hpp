// fleet-bench replan: the seed paper's Table 6 setting (re-planning on a blocked path or a breakdown during
// the three-robot delivery of Case 2 instance 1), fleetd's policy beside the flat baseline and the paper.
#pragma once

namespace fleetd::bench {

/// Each robot in turn blocked (its next connection) and broken down at `at` x the makespan; `repeat` runs
/// per measurement, medians reported. Prints a table, or JSON rows with `as_json`. Returns the exit code.
int replan_table6(int repeat, double at, bool as_json);

}  // namespace fleetd::bench
