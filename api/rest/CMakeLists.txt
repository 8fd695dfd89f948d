# api/rest: fleetd_rest, the REST API over the kernel (the route table, the views as JSON, HTTP statuses).
# It links the kernel (fleetd_kernel, server/) and is linked by the daemon's wiring (fleetd_server), so the
# kernel itself has no HTTP in it.
add_library(fleetd_rest STATIC src/routes.cpp src/token_routes.cpp src/mission_views.cpp)
target_include_directories(fleetd_rest PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_rest PUBLIC fleetd_kernel fleetd_api fleetd_json PRIVATE fleetd_warnings)
