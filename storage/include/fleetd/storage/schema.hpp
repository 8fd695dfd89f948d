// The SQLite schema as an ordered list of migrations, applied at open and tracked in PRAGMA user_version.
// Migration N (1-based) takes a database from version N-1 to N, in one transaction together with the
// user_version bump, so a crash mid-migration leaves the previous version intact. Released migrations are
// never edited: a change of schema is a new migration appended to the list (docs/storage.md).
#pragma once

#include <fleetd/storage/sqlite.hpp>

#include <span>
#include <string_view>

namespace fleetd::storage {

/// One step of the schema: its SQL, then (if set) what SQL alone cannot say, in the same transaction.
struct Migration {
  std::string_view sql;
  void (*then)(Database& db) = nullptr;
};

/// The migrations in order; element i takes the schema from version i to i + 1.
[[nodiscard]] std::span<const Migration> migrations();
[[nodiscard]] int latest_schema_version();
[[nodiscard]] int schema_version(Database& db);

/// Brings `db` up to `target` (default: the latest), one transaction per migration; returns how many ran.
/// Safe against another connection migrating at the same time (each step re-reads the version under the
/// write lock). Throws Error if the database is newer than this build knows, or a migration fails.
int migrate(Database& db, int target = latest_schema_version());

}  // namespace fleetd::storage
