# storage: SQLite schema, migrations, and the Store interface that loads and saves core types.
# Public headers name no SQLite type beyond the opaque sqlite3 handles; nlohmann_json is used only inside
# src/ for the JSON columns, so users of fleetd_storage do not inherit it.
add_library(fleetd_storage
  src/sqlite.cpp
  src/schema.cpp
  src/codec.cpp
  src/records.cpp
  src/sqlite_store.cpp
)
target_include_directories(fleetd_storage PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(fleetd_storage
  PUBLIC fleetd_core
  PRIVATE SQLite::SQLite3 nlohmann_json::nlohmann_json Threads::Threads fleetd_warnings)
