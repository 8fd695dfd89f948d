// fleet-bench stall (stall_bench.cpp): the worst inputs of issue 12 against a live fleetd, the longest
// I/O-thread stall a probe client sees, and whether a heartbeating robot was declared lost meanwhile.
#pragma once

#include <functional>
#include <optional>

namespace CLI {
class App;
}

namespace fleetd::bench {

/// Adds `stall` to `app`; after parsing, the returned function runs it when chosen (its exit code), else nullopt.
std::function<std::optional<int>()> add_stall_bench(CLI::App& app);

}  // namespace fleetd::bench
