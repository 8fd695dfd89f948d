// Migrations: a fresh database gets the latest schema, re-opening is a no-op, older databases move forward,
// a failed migration leaves the previous version, and a newer database is refused.
#include <fleetd/storage/schema.hpp>
#include <fleetd/storage/sqlite_store.hpp>

#include "storage/test_support.hpp"

#include <gtest/gtest.h>

namespace fleetd::storage {
namespace {

bool has_table(Database& db, const std::string& name) {
  auto st = db.prepare("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name = ?");
  st.bind(1, name);
  return st.step() && st.int64(0) == 1;
}

TEST(Schema, FreshDatabaseGetsTheLatestVersion) {
  ASSERT_GE(latest_schema_version(), 2);
  EXPECT_EQ(static_cast<std::size_t>(latest_schema_version()), migrations().size());
  Database db(":memory:");
  EXPECT_EQ(schema_version(db), 0);
  EXPECT_EQ(migrate(db), latest_schema_version());
  EXPECT_EQ(schema_version(db), latest_schema_version());
  for (const char* t : {"world_meta", "places", "connections", "robots", "objects", "missions", "plans",
                        "plan_actions", "events"})
    EXPECT_TRUE(has_table(db, t)) << t;
  EXPECT_EQ(migrate(db), 0);  // again: nothing to do
}

TEST(Schema, ReopeningAFileIsANoOp) {
  testing::TempDbPath path;
  {
    auto store = open_sqlite_store(path.str());
    store->append_event("started", "{}");
  }
  Database db(path.str());
  EXPECT_EQ(schema_version(db), latest_schema_version());
  EXPECT_EQ(migrate(db), 0);
  {
    auto store = open_sqlite_store(path.str());
    EXPECT_EQ(store->events_since(0, 10).size(), 1u);
  }
  EXPECT_EQ(schema_version(db), latest_schema_version());
}

TEST(Schema, VersionOneIsMigratedForward) {
  testing::TempDbPath path;
  {
    Database db(path.str());
    EXPECT_EQ(migrate(db, 1), 1);
    EXPECT_EQ(schema_version(db), 1);
    EXPECT_TRUE(has_table(db, "missions"));
    EXPECT_FALSE(has_table(db, "plans"));
    EXPECT_FALSE(has_table(db, "events"));
    // A mission written by a version-1 fleetd.
    db.exec(
        "INSERT INTO missions (id, type, spec, robot, priority, status, reason, created_at, updated_at) VALUES"
        " ('m1', 'goto', '{\"id\":\"m1\",\"type\":\"goto\",\"place\":\"corridor101\"}', NULL, 0, 'queued', '',"
        " 10, 10)");
  }
  auto store = open_sqlite_store(path.str());
  auto m = store->get_mission("m1");
  ASSERT_TRUE(m);
  EXPECT_EQ(m->spec.type, core::MissionType::go_to);
  EXPECT_EQ(m->spec.place, "corridor101");
  EXPECT_EQ(m->spec.rounds, 1);  // fields the row does not have take their defaults
  EXPECT_GT(store->append_event("migrated", "{\"from\":1}"), 0);
  EXPECT_GT(store->save_plan({}), 0);
  store.reset();
  Database db(path.str());
  EXPECT_EQ(schema_version(db), latest_schema_version());
}

TEST(Schema, FailedMigrationKeepsThePreviousVersion) {
  Database db(":memory:");
  migrate(db, 1);
  db.exec("CREATE TABLE events (x INTEGER)");  // a stray table that makes migration 2 fail half-way
  EXPECT_THROW(migrate(db), Error);
  EXPECT_EQ(schema_version(db), 1);
  EXPECT_FALSE(has_table(db, "plans"));  // created before the failing statement, rolled back with it
}

TEST(Schema, NewerDatabaseIsRefused) {
  testing::TempDbPath path;
  {
    Database db(path.str());
    db.exec("PRAGMA user_version = 999");
  }
  try {
    (void)open_sqlite_store(path.str());
    FAIL() << "opened a database from the future";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("999"), std::string::npos) << e.what();
  }
  Database db(path.str());
  EXPECT_EQ(schema_version(db), 999);  // untouched
}

TEST(Schema, UnknownTargetIsRefused) {
  Database db(":memory:");
  EXPECT_THROW(migrate(db, latest_schema_version() + 1), Error);
  EXPECT_THROW(migrate(db, -1), Error);
}

}  // namespace
}  // namespace fleetd::storage
