# fleetd_json: the JSON mapping of core types (worlds, missions, plans). Its own target so that fleetctl and
# offline tools read the wire format without linking Beast (docs/architecture.md).
add_library(fleetd_json
  src/error.cpp
  src/limits.cpp
  src/world_json.cpp
  src/mission_json.cpp
  src/plan_json.cpp
)
target_include_directories(fleetd_json PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(fleetd_json PUBLIC fleetd_core nlohmann_json::nlohmann_json PRIVATE fleetd_warnings)
