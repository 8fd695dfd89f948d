# Tests mirror the source tree: tests/<module>/<name>_test.cpp becomes one executable per file,
# linked against that module's target. Adding a test is adding a file.
include(GoogleTest)

function(fleetd_test_folder folder)
  file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cpp)
  foreach(src ${tests})
    get_filename_component(name ${src} NAME_WE)
    set(target ${folder}_${name})
    add_executable(${target} ${src})
    target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR})
    target_link_libraries(${target} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main GTest::gmock fleetd_warnings)
    target_compile_definitions(${target} PRIVATE
      FLEETD_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      FLEETD_BINARY_DIR="${PROJECT_BINARY_DIR}")
    # A test that starts a thread (its own, a worker pool, a daemon) is labelled `threads`: the
    # ThreadSanitizer stage of scripts/test.sh runs every test with that label.
    file(READ ${src} text)
    # (one label per test: gtest_discover_tests takes no list values)
    set(label ${folder})
    if(text MATCHES "std::thread|std::async|std::jthread|WorkerPool|TestDaemon|ScriptedRobot|Fleet\\(|make_unique<Fleet>")
      set(label ${folder}-threads)
    endif()
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 LABELS ${label})
  endforeach()
endfunction()

fleetd_test_folder(core fleetd_core)
if(TARGET fleetd_json)
  fleetd_test_folder(api fleetd_json fleetd_core)
endif()
if(TARGET fleetd_storage)
  fleetd_test_folder(storage fleetd_storage fleetd_core)
endif()
if(TARGET fleetd_server)
  fleetd_test_folder(server fleetd_server)
endif()
