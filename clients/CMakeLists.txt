# clients: fleetctl (the command line; worlds, missions, plans through the JSON wire format, no server internals).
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

# End to end: commands and exit codes. The top level's include(CTest) comes after this folder, so enable
# testing here for add_test to register.
if(NOT DEFINED BUILD_TESTING OR BUILD_TESTING)
  enable_testing()
  add_test(NAME fleetctl_e2e
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/fleetctl/fleetctl_test.sh $<TARGET_FILE:fleetctl> ${PROJECT_SOURCE_DIR}
            $<$<BOOL:${FLEETCTL_PLANNING}>:planning>)
endif()
