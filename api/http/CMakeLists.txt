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
  src/views.cpp
  src/http_server.cpp
  src/http_client.cpp
)
target_include_directories(fleetd_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_api
  PUBLIC fleetd_core fleetd_json nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE Boost::headers OpenSSL::SSL OpenSSL::Crypto fleetd_warnings)
target_compile_definitions(fleetd_api PRIVATE BOOST_ASIO_NO_DEPRECATED BOOST_BEAST_USE_STD_STRING_VIEW)

# The OpenAPI document's component schemas (api/openapi/components.json), compiled in as a string
# (openapi_components() in openapi.cpp); editing the JSON file re-runs this step.
set(FLEETD_OPENAPI_COMPONENTS ${PROJECT_SOURCE_DIR}/api/openapi/components.json)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${FLEETD_OPENAPI_COMPONENTS})
file(READ ${FLEETD_OPENAPI_COMPONENTS} FLEETD_OPENAPI_COMPONENTS_TEXT)
configure_file(src/openapi_components.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/openapi_components.cpp @ONLY)
target_sources(fleetd_api PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/openapi_components.cpp)
