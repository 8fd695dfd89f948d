// fleet-bench http / robots: fleetd measured as a black box. The real fleetd binary runs as a child process
// on 127.0.0.1 with a temporary database; the load comes from another child (fleet-bench re-executed with a
// hidden subcommand), so neither the load nor the ceiling shares a process with the server it measures.
//   http    mission submissions per second and latency, side by side with a minimal Beast server answering
//           the bytes fleetd answered (the ceiling), then a check that every 201 is in the SQLite file
//   robots  N robot WebSockets sending heartbeats and action reports; reply latency, throughput, fleetd's RSS
#pragma once

#include <functional>
#include <optional>

namespace CLI {
class App;
}

namespace fleetd::bench {

/// Adds `http`, `robots` and their hidden helpers (`_http-load`, `_http-serve`, `_robots-load`) to `app`.
/// After parsing, the returned function runs the one that was chosen and gives its exit code, or nullopt
/// when none of them was.
std::function<std::optional<int>()> add_server_benches(CLI::App& app);

}  // namespace fleetd::bench
