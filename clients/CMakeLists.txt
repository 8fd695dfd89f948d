# clients: fleetctl (the command line; worlds, missions, plans through the JSON wire format, no server internals)
# and fleetsim (simulated robot agents over the robot WebSocket). Both speak only the wire protocol.
#
# The plan/validate/pddl subcommands need core's planners, validator and PDDL text; while any of those sources is
# missing from fleetd_core, fleetctl builds with the world subcommands only (and says so in --help).
get_target_property(_core_sources fleetd_core SOURCES)
set(FLEETCTL_PLANNING TRUE)
foreach(_pattern "validator[^/]*\\.cpp$" "pddl[^/]*\\.cpp$" "(planner|pipeline)[^/]*\\.cpp$")
  set(_found ${_core_sources})
  list(FILTER _found INCLUDE REGEX "${_pattern}")
  if(NOT _found)
    set(FLEETCTL_PLANNING FALSE)
  endif()
endforeach()

add_executable(fleetctl fleetctl/main.cpp fleetctl/world_cmd.cpp)
if(FLEETCTL_PLANNING)
  target_sources(fleetctl PRIVATE fleetctl/plan_cmd.cpp)
  target_compile_definitions(fleetctl PRIVATE FLEETCTL_PLANNING=1)
else()
  message(STATUS "fleetctl: core has no planner/validator/pddl sources yet; building the world subcommands only")
endif()
target_link_libraries(fleetctl PRIVATE fleetd_json fleetd_core CLI11::CLI11 fleetd_warnings)
target_include_directories(fleetctl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
# The server commands (--server) use fleetd_api's small blocking HTTP/WebSocket clients.
if(TARGET fleetd_api AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/fleetctl/server_cmd.cpp)
  target_sources(fleetctl PRIVATE fleetctl/server_cmd.cpp)
  target_compile_definitions(fleetctl PRIVATE FLEETCTL_SERVER=1)
  target_link_libraries(fleetctl PRIVATE fleetd_api nlohmann_json::nlohmann_json)
else()
  message(STATUS "fleetctl: no fleetd_api (FLEETD_SKIP_HTTP?); building without the server commands")
endif()

# fleetsim: one io_context, a strand and a few coroutines per robot; Beast (and OpenSSL, for wss) only in sim.cpp.
add_executable(fleetsim fleetsim/main.cpp fleetsim/options.cpp fleetsim/occupancy.cpp fleetsim/sim.cpp)
target_include_directories(fleetsim PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fleetsim PRIVATE fleetd_json fleetd_core nlohmann_json::nlohmann_json Boost::headers OpenSSL::SSL CLI11::CLI11
                                       Threads::Threads fleetd_warnings)
target_compile_definitions(fleetsim PRIVATE BOOST_ASIO_NO_DEPRECATED BOOST_BEAST_USE_STD_STRING_VIEW)

# End to end: commands and exit codes. The top level's include(CTest) comes after this folder, so enable
# testing here for add_test to register.
if(NOT DEFINED BUILD_TESTING OR BUILD_TESTING)
  enable_testing()
  add_test(NAME fleetctl_e2e
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/fleetctl/fleetctl_test.sh $<TARGET_FILE:fleetctl> ${PROJECT_SOURCE_DIR}
            $<$<BOOL:${FLEETCTL_PLANNING}>:planning>)
  # fleetsim's tracker, failure flags and scenario file, without a network (tests/clients/)
  add_executable(clients_fleetsim_unit_test ${PROJECT_SOURCE_DIR}/tests/clients/fleetsim_unit_test.cpp
                 fleetsim/options.cpp fleetsim/occupancy.cpp)
  target_include_directories(clients_fleetsim_unit_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(clients_fleetsim_unit_test PRIVATE nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main
                                                           fleetd_warnings)
  add_test(NAME clients_fleetsim_unit COMMAND clients_fleetsim_unit_test)
  # The whole loop on loopback: the real fleetd (when this tree builds it), fleetsim's robots, fleetctl.
  if(TARGET fleetd AND TARGET fleetd_api)
    add_test(NAME fleetsim_e2e
      COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/fleetsim/fleetsim_test.sh $<TARGET_FILE:fleetd> $<TARGET_FILE:fleetsim>
              $<TARGET_FILE:fleetctl> ${PROJECT_SOURCE_DIR})
    set_tests_properties(fleetsim_e2e PROPERTIES TIMEOUT 900 LABELS clients-threads)
    # continuous operation: a stream of missions planned into the running plan (tests/scripts/continuous_test.sh)
    add_test(NAME continuous_e2e
      COMMAND sh ${PROJECT_SOURCE_DIR}/tests/scripts/continuous_test.sh $<TARGET_FILE:fleetd> $<TARGET_FILE:fleetsim>
              $<TARGET_FILE:fleetctl> ${PROJECT_SOURCE_DIR})
    # under TSan too (session 5's "15 of 16" there was the script reading two counts apart, since mended)
    set_tests_properties(continuous_e2e PROPERTIES TIMEOUT 900 LABELS clients-threads)
    # fleetctl (https) and fleetsim (wss) against a fleetd with TLS and tokens (tests/scripts/tls_e2e.sh)
    add_test(NAME tls_e2e
      COMMAND sh ${PROJECT_SOURCE_DIR}/tests/scripts/tls_e2e.sh $<TARGET_FILE:fleetd> $<TARGET_FILE:fleetsim>
              $<TARGET_FILE:fleetctl> ${PROJECT_SOURCE_DIR})
    set_tests_properties(tls_e2e PROPERTIES TIMEOUT 300 LABELS clients-threads)
    # README's first command on this build (tests/scripts/demo_test.sh)
    add_test(NAME demo_e2e COMMAND bash ${PROJECT_SOURCE_DIR}/tests/scripts/demo_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
    set_tests_properties(demo_e2e PROPERTIES TIMEOUT 600 LABELS clients-threads)
    # the marked command examples of README.md and docs/ (tests/scripts/docs_examples_test.sh)
    add_test(NAME docs_examples COMMAND bash ${PROJECT_SOURCE_DIR}/tests/scripts/docs_examples_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
    set_tests_properties(docs_examples PROPERTIES TIMEOUT 900 LABELS clients)
    # The OpenAPI contract: redocly lint, openapi-typescript + tsc --strict, and fleetd's real answers over
    # every route validated against the document (tools/openapi/check.mjs; npm ci by scripts/install-deps.sh)
    find_program(FLEETD_NODE node)
    if(NOT FLEETD_NODE)
      set(FLEETD_NODE node)
    endif()
    add_test(NAME openapi_contract
      COMMAND ${FLEETD_NODE} ${PROJECT_SOURCE_DIR}/tools/openapi/check.mjs $<TARGET_FILE:fleetd> $<TARGET_FILE:fleetsim>
              ${PROJECT_SOURCE_DIR})
    set_tests_properties(openapi_contract PROPERTIES TIMEOUT 600 LABELS clients)
  endif()
endif()
