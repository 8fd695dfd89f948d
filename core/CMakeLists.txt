# core: the library. Pure C++20, standard library only: no sockets, no SQLite, no threads of its own.
add_library(fleetd_core
  src/world.cpp
  src/world_element.cpp
  src/mission.cpp
  src/plan.cpp
  src/planning/bounds.cpp
  src/planning/fine.cpp
  src/planning/group_search.cpp
  src/planning/pipeline.cpp
  src/paper_cases.cpp
  src/validator.cpp
  src/pddl.cpp
  src/generators.cpp
  src/replan.cpp
  src/clock.cpp
)
target_include_directories(fleetd_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_core PRIVATE fleetd_warnings)
