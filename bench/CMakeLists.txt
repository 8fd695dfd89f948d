# fleet-bench: planner and server benchmarks that print a table, or JSON with --json.
add_executable(fleet-bench fleet_bench.cpp replan_bench.cpp lifelong_bench.cpp)
target_link_libraries(fleet-bench PRIVATE fleetd_core fleetd_dispatch nlohmann_json::nlohmann_json CLI11::CLI11
  Threads::Threads fleetd_warnings)
target_compile_definitions(fleet-bench PRIVATE FLEETD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# the planning benches measure the code fleetd runs, so with the allocator fleetd runs it with
if(TARGET mimalloc)
  target_link_libraries(fleet-bench PRIVATE mimalloc)
  target_compile_definitions(fleet-bench PRIVATE FLEETD_MIMALLOC=1)
endif()

# http / robots (server_bench.cpp) run the real fleetd as a child process and load it from another process;
# they need the HTTP layer's small client, Beast for the load and the ceiling server, and SQLite to count rows.
if(TARGET fleetd_api)
  target_sources(fleet-bench PRIVATE server_bench.cpp stall_bench.cpp)
  target_link_libraries(fleet-bench PRIVATE fleetd_api Boost::headers OpenSSL::SSL SQLite::SQLite3)
  target_compile_definitions(fleet-bench PRIVATE FLEETD_SERVER_BENCH=1 BOOST_ASIO_NO_DEPRECATED
                                                 BOOST_BEAST_USE_STD_STRING_VIEW)
  if(TARGET fleetd)
    target_compile_definitions(fleet-bench PRIVATE FLEETD_BINARY="$<TARGET_FILE:fleetd>")
  endif()
  if(TARGET fleetctl)
    target_compile_definitions(fleet-bench PRIVATE FLEETCTL_BINARY="$<TARGET_FILE:fleetctl>")
  endif()
endif()
