# fleetd_api: the HTTP/WebSocket transport (Boost.Beast behind a pimpl), the router with its route table,
# JSON errors, Prometheus metrics, the OpenAPI document and the robot wire protocol. Beast is included only
# by src/http_server.cpp and src/ws_client.cpp, so the rest of the tree compiles without it.
add_library(fleetd_api
  src/http.cpp
  src/auth.cpp
  src/router.cpp
  src/metrics.cpp
  src/openapi.cpp
  src/robot_protocol.cpp
  src/http_server.cpp
  src/http_client.cpp
)
target_include_directories(fleetd_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_api
  PUBLIC fleetd_core fleetd_json nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE Boost::headers OpenSSL::SSL OpenSSL::Crypto fleetd_warnings)
target_compile_definitions(fleetd_api PRIVATE BOOST_ASIO_NO_DEPRECATED BOOST_BEAST_USE_STD_STRING_VIEW)
