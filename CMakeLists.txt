cmake_minimum_required(VERSION 3.25)
project(fleetd VERSION 0.1.0 LANGUAGES CXX)

# One library target per layer; dependencies point one way (core <- storage, api <- server <- clients).
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

option(FLEETD_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(FLEETD_TSAN "Build with ThreadSanitizer" OFF)
option(FLEETD_WERROR "Treat warnings as errors" OFF)

add_library(fleetd_warnings INTERFACE)
target_compile_options(fleetd_warnings INTERFACE -Wall -Wextra -Wpedantic)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 reports false maybe-uninitialized positives inside nlohmann-json and Beast at -O2
  target_compile_options(fleetd_warnings INTERFACE -Wno-maybe-uninitialized)
endif()
if(FLEETD_WERROR)
  target_compile_options(fleetd_warnings INTERFACE -Werror)
endif()
if(FLEETD_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(FLEETD_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

find_package(Threads REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Boost 1.81 REQUIRED)
find_package(OpenSSL REQUIRED)  # libssl-dev: HMAC-SHA256 of tokens, TLS
find_package(CLI11 CONFIG REQUIRED)
find_package(GTest REQUIRED)
# fleetd allocates many small short-lived objects per request (JSON values, strings, handlers); mimalloc
# serves them faster than glibc's malloc (docs/benchmarks.md). Not under the sanitizers, which bring their own.
option(FLEETD_MIMALLOC "Link fleetd with mimalloc" ON)
if(FLEETD_MIMALLOC AND NOT FLEETD_SANITIZE AND NOT FLEETD_TSAN)
  find_package(mimalloc 2 CONFIG)
  if(NOT mimalloc_FOUND)
    message(STATUS "mimalloc not found (libmimalloc-dev): fleetd uses the system malloc")
  endif()
endif()

include(CTest)

add_subdirectory(core)
add_subdirectory(storage)
add_subdirectory(api)
add_subdirectory(server)
add_subdirectory(clients)
add_subdirectory(bench)

if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
