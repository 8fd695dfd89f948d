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
  for (const char* t :
       {"world_meta", "places", "connections", "robots", "objects", "missions", "plans", "plan_actions", "events"})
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

TEST(Schema, VersionTwoKeepsItsEventsAndMissionOrder) {
  testing::TempDbPath path;
  {
    Database db(path.str());
    EXPECT_EQ(migrate(db, 2), 2);
    // events and missions written by a version-2 fleetd: m-b was stored first but carries a later time
    db.exec("INSERT INTO events (at, kind, payload) VALUES (1, 'a', '{}'), (2, 'b', '{\"x\":1}'), (3, 'c', '[]')");
    db.exec("DELETE FROM events WHERE seq = 2");
    db.exec(
        "INSERT INTO missions (id, type, spec, robot, priority, status, reason, created_at, updated_at) VALUES"
        " ('m-b', 'goto', '{\"id\":\"m-b\",\"type\":\"goto\",\"place\":\"corridor101\"}', 'robot1', 0, 'queued',"
        " '', 20, 20),"
        " ('m-a', 'goto', '{\"id\":\"m-a\",\"type\":\"goto\",\"place\":\"corridor101\"}', NULL, 0, 'queued', '',"
        " 10, 10)");
  }
  auto store = open_sqlite_store(path.str());
  auto ev = store->events_since(0, 10);
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].seq, 1);
  EXPECT_EQ(ev[0].kind, "a");
  EXPECT_EQ(ev[1].seq, 3);
  EXPECT_EQ(ev[1].payload, "[]");
  EXPECT_EQ(store->append_event("d", "{}"), 4);  // seqs go on after the largest
  auto page = store->list_missions({}, 10, 0);
  ASSERT_EQ(page.missions.size(), 2u);
  EXPECT_EQ(page.missions[0].spec.id, "m-b");  // submission order
  MissionFilter by_robot;
  by_robot.robot = "robot1";
  EXPECT_EQ(store->list_missions(by_robot, 10, 0).total, 1);
  store.reset();
  Database db(path.str());
  EXPECT_EQ(schema_version(db), latest_schema_version());
  // the missions indexes are the slim ones, and events no longer use sqlite_sequence
  auto st = db.prepare(
      "SELECT COUNT(*) FROM sqlite_master WHERE name IN ('missions_status', 'missions_robot', 'missions_type')");
  ASSERT_TRUE(st.step());
  EXPECT_EQ(st.int64(0), 3);
  auto created = db.prepare("SELECT COUNT(*) FROM sqlite_master WHERE name = 'missions_created'");
  ASSERT_TRUE(created.step());
  EXPECT_EQ(created.int64(0), 0);
  auto seqs = db.prepare("SELECT COUNT(*) FROM sqlite_sequence WHERE name = 'events'");
  ASSERT_TRUE(seqs.step());
  EXPECT_EQ(seqs.int64(0), 0);
}

// Schema 4 moves a plan's JSON parts to plan_bodies (the plans row is rewritten when a plan is superseded or
// activated, and should be small) and adds `staged`: a version-3 plan keeps every part and is not staged.
TEST(Schema, VersionThreeKeepsItsPlansWhole) {
  testing::TempDbPath path;
  {
    Database db(path.str());
    EXPECT_EQ(migrate(db, 3), 3);
    db.exec(
        "INSERT INTO plans (id, created_at, status, stats, robot_groups, missions, assignment, failures, coarse, pddl)"
        " VALUES (1, 5, 'partial', '{}', '[[\"robot1\"]]', '[\"d1\"]', '[\"robot1\"]',"
        " '[{\"mission\":\"d2\",\"reason\":\"no way\"}]',"
        " '[{\"seq\":0,\"robot\":\"robot1\",\"type\":\"take\",\"place\":\"corridor1\",\"start_ms\":0,"
        "\"duration_ms\":0}]', '(define (problem p))'),"
        " (2, 6, 'complete', '{}', '[]', '[]', '[]', '[]', '[]', NULL)");
    db.exec("UPDATE plans SET superseded_by = 2 WHERE id = 1");
    db.exec(
        "INSERT INTO plan_actions (plan_id, seq, robot, type, from_place, place, start_ms, duration_ms, mission)"
        " VALUES (1, 0, 'robot1', 'goto_place', 'corridor101', 'corridor102', 0, 10, 'd1')");
  }
  auto store = open_sqlite_store(path.str());
  EXPECT_EQ(store->current_plan()->id, 2);
  auto p = store->get_plan(1);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->created_at_ms, 5);
  EXPECT_EQ(p->superseded_by, 2);
  EXPECT_EQ(p->groups, (std::vector<std::vector<std::string>>{{"robot1"}}));
  EXPECT_EQ(p->missions, (std::vector<std::string>{"d1"}));
  EXPECT_EQ(p->assignment, (std::vector<std::string>{"robot1"}));
  ASSERT_EQ(p->failures.size(), 1u);
  EXPECT_EQ(p->failures[0].reason, "no way");
  ASSERT_EQ(p->coarse.size(), 1u);
  EXPECT_EQ(p->coarse[0].place, "corridor1");
  EXPECT_EQ(p->pddl, "(define (problem p))");
  ASSERT_EQ(p->actions.size(), 1u);
  EXPECT_EQ(p->actions[0].state, "cancelled") << "pending in a superseded plan";
  EXPECT_EQ(store->discard_staged_plans(), 0);
  EXPECT_EQ(store->list_plans(10, 0).total, 2);
  store.reset();
  Database db(path.str());
  auto cols = db.prepare("SELECT COUNT(*) FROM pragma_table_info('plans') WHERE name IN ('coarse', 'missions')");
  ASSERT_TRUE(cols.step());
  EXPECT_EQ(cols.int64(0), 0) << "the large parts left the plans row";
  EXPECT_TRUE(has_table(db, "plan_bodies"));
}

// SQLite builds an ephemeral table for a CHECK's IN list on every write of that column: schema 3 spells the
// lists as comparisons, and the checks still refuse what they refused.
TEST(Schema, HotWritesBuildNoEphemeralTables) {
  Database db(":memory:");
  migrate(db, 2);
  migrate(db);
  auto ephemeral = [&](const std::string& sql) {
    auto st = db.prepare("EXPLAIN " + sql);
    int n = 0;
    while (st.step()) n += st.text(1) == "OpenEphemeral";
    return n;
  };
  EXPECT_EQ(ephemeral("INSERT INTO missions (id, type, spec, status, created_at, updated_at)"
                      " VALUES ('m', 'goto', '{}', 'queued', 1, 1)"),
            0);
  EXPECT_EQ(ephemeral("UPDATE missions SET status = 'planning' WHERE id = 'm'"), 0);
  EXPECT_EQ(ephemeral("UPDATE plan_actions SET state = 'started' WHERE plan_id = 1 AND seq = 0"), 0);
  EXPECT_EQ(ephemeral("UPDATE robots SET status = 'busy' WHERE name = 'r'"), 0);
  EXPECT_EQ(ephemeral("UPDATE plans SET status = 'partial' WHERE id = 1"), 0);
  db.exec(
      "INSERT INTO missions (id, type, spec, status, created_at, updated_at) VALUES ('m', 'goto', '{}', 'queued', 1, "
      "1)");
  EXPECT_THROW(db.exec("UPDATE missions SET status = 'lost' WHERE id = 'm'"), Error);
  EXPECT_THROW(db.exec("INSERT INTO missions (id, type, spec, status, created_at, updated_at)"
                       " VALUES ('n', 'teleport', '{}', 'queued', 1, 1)"),
               Error);
  db.exec("UPDATE missions SET status = 'cancelled' WHERE id = 'm'");  // the last of a list that spans lines
  auto st = db.prepare("SELECT sql FROM sqlite_schema WHERE name = 'missions'");
  ASSERT_TRUE(st.step());
  EXPECT_NE(st.text(0).find("status = 'cancelled'"), std::string::npos) << st.text(0);
  auto ok = db.prepare("PRAGMA integrity_check");
  ASSERT_TRUE(ok.step());
  EXPECT_EQ(ok.text(0), "ok");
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
