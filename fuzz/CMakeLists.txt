# libFuzzer targets (clang only: configure with -DCMAKE_CXX_COMPILER=clang++-14 -DFLEETD_FUZZ=ON). Each reads
# what a client may send: a world document, a mission document, a robot frame, an HTTP request for the
# router. The seed corpora are in fuzz/corpus/<target>/ (the repository's example files and the inputs that
# crashed fleetd in issue 12); scripts/test.sh runs each for a bounded time.
set(api_src ${PROJECT_SOURCE_DIR}/api/http/src)

add_executable(fuzz_world_reader world_reader.cpp)
target_link_libraries(fuzz_world_reader PRIVATE fleetd_json fleetd_core)

add_executable(fuzz_mission_reader mission_reader.cpp)
target_link_libraries(fuzz_mission_reader PRIVATE fleetd_json fleetd_core)

# the api sources without Beast (http_server/http_client), so these targets build in a minute
add_executable(fuzz_robot_frame robot_frame.cpp ${api_src}/robot_protocol.cpp
               ${PROJECT_SOURCE_DIR}/server/src/report_checks.cpp)
target_include_directories(fuzz_robot_frame PRIVATE ${PROJECT_SOURCE_DIR}/api/http/include ${PROJECT_SOURCE_DIR}/server/include)
target_link_libraries(fuzz_robot_frame PRIVATE fleetd_json fleetd_core)

add_executable(fuzz_router router.cpp ${api_src}/router.cpp ${api_src}/http.cpp ${api_src}/auth.cpp)
target_include_directories(fuzz_router PRIVATE ${PROJECT_SOURCE_DIR}/api/http/include)
target_link_libraries(fuzz_router PRIVATE fleetd_json fleetd_core OpenSSL::Crypto)

foreach(t fuzz_world_reader fuzz_mission_reader fuzz_robot_frame fuzz_router)
  target_link_options(${t} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${t} PRIVATE fleetd_warnings)
endforeach()
