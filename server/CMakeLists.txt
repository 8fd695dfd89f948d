# server: fleetd_server (config, logging, worker pool, dispatcher, fleet service, routes, daemon wiring) and
# the fleetd executable. Its link interface carries everything the integration tests need (api, json,
# storage, core), so tests/server links fleetd_server alone.
add_library(fleetd_server
  src/config.cpp
  src/logging.cpp
  src/worker_pool.cpp
  src/dispatcher.cpp
  src/report_checks.cpp
  src/tokens.cpp
  src/fleet.cpp
  src/routes.cpp
  src/daemon.cpp
)
target_include_directories(fleetd_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_server
  PUBLIC fleetd_api fleetd_json fleetd_storage fleetd_core nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads
  PRIVATE CLI11::CLI11 fleetd_warnings)

add_executable(fleetd main.cpp)
target_link_libraries(fleetd PRIVATE fleetd_server fleetd_warnings)
if(TARGET mimalloc)
  target_link_libraries(fleetd PRIVATE mimalloc)  # as a needed library it replaces malloc for the whole process
endif()
install(TARGETS fleetd RUNTIME DESTINATION bin)
