# server: fleetd_server (config, logging, worker pool, dispatcher, the kernel's components behind Fleet, the
# routes, the daemon's wiring) and
# the fleetd executable. Its link interface carries everything the integration tests need (api, json,
# storage, core), so tests/server links fleetd_server alone.
# the dispatcher is pure logic over core's plans: fleet-bench lifelong drives it without the server
add_library(fleetd_dispatch STATIC src/dispatcher.cpp)
target_include_directories(fleetd_dispatch PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_dispatch PUBLIC fleetd_core PRIVATE fleetd_warnings)

add_library(fleetd_server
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
  src/routes.cpp
  src/daemon.cpp
)
target_include_directories(fleetd_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_server
  PUBLIC fleetd_dispatch fleetd_api fleetd_json fleetd_storage fleetd_core nlohmann_json::nlohmann_json spdlog::spdlog
         Threads::Threads
  PRIVATE CLI11::CLI11 fleetd_warnings)

# fleetd_build_info's labels (only this file sees them, so a new version recompiles one file)
set_source_files_properties(src/fleet_metrics.cpp PROPERTIES COMPILE_DEFINITIONS
  "FLEETD_VERSION=\"${PROJECT_VERSION}\";FLEETD_BUILD_TYPE=\"${CMAKE_BUILD_TYPE}\"")

add_executable(fleetd main.cpp)
target_link_libraries(fleetd PRIVATE fleetd_server fleetd_warnings)
if(TARGET mimalloc)
  target_link_libraries(fleetd PRIVATE mimalloc)  # as a needed library it replaces malloc for the whole process
endif()
install(TARGETS fleetd RUNTIME DESTINATION bin)
