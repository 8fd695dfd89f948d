# fleet-bench: planner (and later server) benchmarks that print a table, or JSON with --json.
add_executable(fleet-bench fleet_bench.cpp replan_bench.cpp)
target_link_libraries(fleet-bench PRIVATE fleetd_core nlohmann_json::nlohmann_json CLI11::CLI11 Threads::Threads
  fleetd_warnings)
target_compile_definitions(fleet-bench PRIVATE FLEETD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
