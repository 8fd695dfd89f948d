// The SQLite backend of Store: one connection, guarded by a mutex, schema migrated at open.
#pragma once

#include <fleetd/storage/sqlite.hpp>
#include <fleetd/storage/store.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace fleetd::storage {

struct StoreOptions {
  DatabaseOptions database;  // durability (default: survives power loss) and busy timeout
  /// The clock for created_at/updated_at/at columns, in Unix epoch ms; default: the system clock.
  /// Tests pass a fake one.
  std::function<std::int64_t()> now_ms;
};

/// Opens (creating and migrating as needed) the database at `path`, or ":memory:".
/// The returned store serializes all calls on one connection with a mutex: simple, and correct for any number
/// of threads. SQLite allows one writer at a time anyway; if reads ever contend, a pool of read connections
/// (WAL readers do not block the writer) can be added behind the same interface.
[[nodiscard]] std::unique_ptr<Store> open_sqlite_store(const std::string& path, StoreOptions options = {});

}  // namespace fleetd::storage
