# api: the JSON mapping of core types (fleetd_json, no Beast) and the HTTP/WebSocket layer (fleetd_api).
add_subdirectory(json)
# FLEETD_SKIP_HTTP lets the JSON mapping and its users build while the HTTP layer is mid-change.
option(FLEETD_SKIP_HTTP "Do not build api/http (fleetd_api)" OFF)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/http/CMakeLists.txt AND NOT FLEETD_SKIP_HTTP)
  add_subdirectory(http)
  add_subdirectory(rest)
endif()
