# server: fleetd_kernel (config, logging, worker pool, dispatcher, the kernel's components behind Fleet: no
# HTTP statuses, no routes), fleetd_server (the daemon's wiring: store, kernel, api/rest's routes, HTTP server) and
# the fleetd executable. fleetd_server's link interface carries everything the integration tests need (rest,
# kernel, api, json, storage, core), so tests/server links fleetd_server alone.
# the dispatcher is pure logic over core's plans: fleet-bench lifelong drives it without the server
add_library(fleetd_dispatch STATIC src/dispatcher.cpp)
target_include_directories(fleetd_dispatch PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_dispatch PUBLIC fleetd_core PRIVATE fleetd_warnings)

add_library(fleetd_kernel
  src/config.cpp
  src/logging.cpp
  src/worker_pool.cpp
  src/kernel_loop.cpp
  src/events.cpp
  src/fleet_metrics.cpp
  src/robot_sessions.cpp
  src/world_service.cpp
  src/mission_ledger.cpp
  src/plan_execution.cpp
  src/planning_service.cpp
  src/replan_coordinator.cpp
  src/mission_intake.cpp
  src/kernel.cpp
  src/robot_reports.cpp
  src/report_checks.cpp
  src/tokens.cpp
  src/mission_assignments.cpp
)
target_include_directories(fleetd_kernel PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_kernel
  PUBLIC fleetd_dispatch fleetd_api fleetd_json fleetd_storage fleetd_core nlohmann_json::nlohmann_json spdlog::spdlog
         Threads::Threads
  PRIVATE CLI11::CLI11 fleetd_warnings)

add_library(fleetd_server src/daemon.cpp)
target_link_libraries(fleetd_server PUBLIC fleetd_rest fleetd_kernel PRIVATE fleetd_warnings)

# fleetd_build_info's labels (only this file sees them, so a new version recompiles one file)
set_source_files_properties(src/fleet_metrics.cpp PROPERTIES COMPILE_DEFINITIONS
  "FLEETD_VERSION=\"${PROJECT_VERSION}\";FLEETD_BUILD_TYPE=\"${CMAKE_BUILD_TYPE}\"")

add_executable(fleetd main.cpp)
target_link_libraries(fleetd PRIVATE fleetd_server fleetd_warnings)
if(TARGET mimalloc)
  target_link_libraries(fleetd PRIVATE mimalloc)  # as a needed library it replaces malloc for the whole process
  target_compile_definitions(fleetd PRIVATE FLEETD_MIMALLOC=1)  # main.cpp sets its options
endif()
install(TARGETS fleetd RUNTIME DESTINATION bin)
