// The event log, persistence of everything across close/reopen of a file, and use from several threads.
#include <fleetd/storage/sqlite_store.hpp>

#include "storage/test_support.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <future>
#include <set>
#include <thread>

namespace fleetd::storage {
namespace {

TEST(Events, AppendAndReadInOrder) {
  std::int64_t now = 7;
  auto store = open_sqlite_store(":memory:", {{}, [&] { return now++; }});
  const auto a = store->append_event("mission.created", R"({"id":"m1"})");
  const auto b = store->append_event("plan.stored", R"({"plan":1,"nested":{"x":[1,2.5]}})");
  const auto c = store->append_event("robot.moved", R"({"robot":"robot1"})");
  EXPECT_LT(a, b);
  EXPECT_LT(b, c);
  auto all = store->events_since(0, 100);
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0], (EventRecord{a, 7, "mission.created", R"({"id":"m1"})"}));
  EXPECT_EQ(all[1].payload, R"({"plan":1,"nested":{"x":[1,2.5]}})");
  EXPECT_EQ(all[2].at_ms, 9);
  auto after_a = store->events_since(a, 100);
  ASSERT_EQ(after_a.size(), 2u);
  EXPECT_EQ(after_a[0].seq, b);
  auto limited = store->events_since(0, 2);
  ASSERT_EQ(limited.size(), 2u);
  EXPECT_EQ(limited[1].seq, b);
  EXPECT_TRUE(store->events_since(c, 100).empty());
}

TEST(Events, PayloadMustBeJson) {
  auto store = open_sqlite_store(":memory:");
  EXPECT_THROW(store->append_event("bad", "{not json"), Error);
  EXPECT_TRUE(store->events_since(0, 10).empty());
}

TEST(Persistence, EverythingSurvivesCloseAndReopen) {
  testing::TempDbPath path;
  const auto world = testing::small_world();
  MissionRecord m;
  m.spec.id = "d1";
  m.spec.object = "box1";
  m.spec.target = "corridor201";
  m.created_at_ms = m.updated_at_ms = 123;
  PlanRecord plan;
  plan.created_at_ms = 456;
  plan.groups = {{"robot1"}};
  ActionRecord act;
  act.robot = "robot1";
  act.place = "corridor102";
  act.from_place = "corridor101";
  act.duration_ms = 10'020;
  plan.actions = {act};
  std::int64_t plan_id = 0, event_seq = 0;
  {
    auto store = open_sqlite_store(path.str());
    store->save_world(world);
    store->insert_missions({m});
    plan_id = store->save_plan(plan);
    store->update_action_state(plan_id, 0, "completed");
    event_seq = store->append_event("test", "[1]");
    store->set_connection_blocked("corridor101", "corridor102", true);
  }
  auto store = open_sqlite_store(path.str());
  auto expected = world;
  expected.connections[0].blocked = true;
  EXPECT_EQ(store->load_world(), expected);
  EXPECT_EQ(store->get_mission("d1"), m);
  auto p = store->current_plan();
  ASSERT_TRUE(p);
  EXPECT_EQ(p->id, plan_id);
  ASSERT_EQ(p->actions.size(), 1u);
  EXPECT_EQ(p->actions[0].state, "completed");
  EXPECT_EQ(p->groups, plan.groups);
  auto ev = store->events_since(0, 10);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].seq, event_seq);
  // a new event gets a larger seq than any before, across restarts (no event is ever deleted)
  EXPECT_GT(store->append_event("after", "{}"), event_seq);
}

TEST(Persistence, ProcessCrashDurabilityReopensToo) {
  testing::TempDbPath path;
  StoreOptions opts;
  opts.database.durability = Durability::process_crash;
  {
    auto store = open_sqlite_store(path.str(), opts);
    store->save_world(testing::small_world());
  }
  EXPECT_EQ(open_sqlite_store(path.str(), opts)->load_world(), testing::small_world());
}

constexpr int kPerThread = 100;

MissionRecord numbered(int thread, int i) {
  MissionRecord m;
  m.spec.id = "t" + std::to_string(thread) + "-" + std::to_string(i);
  m.spec.type = core::MissionType::go_to;
  m.spec.place = "corridor101";
  return m;
}

// Two threads hammer one store: every batch and event must land exactly once, with unique seqs.
TEST(Concurrency, OneStoreTwoThreads) {
  auto store = open_sqlite_store(":memory:");
  store->save_world(testing::small_world());
  std::vector<std::vector<std::int64_t>> seqs(2);
  auto work = [&](int t) {
    for (int i = 0; i < kPerThread; ++i) {
      store->insert_missions({numbered(t, i)});
      seqs[static_cast<std::size_t>(t)].push_back(store->append_event("tick", "{}"));
      (void)store->list_missions({}, 5, 0);
      (void)store->load_world();
    }
  };
  std::thread a(work, 0), b(work, 1);
  a.join();
  b.join();
  EXPECT_EQ(store->list_missions({}, 1, 0).total, 2 * kPerThread);
  std::set<std::int64_t> unique;
  for (const auto& v : seqs) {
    EXPECT_TRUE(std::is_sorted(v.begin(), v.end()));  // each thread sees its own events in order
    unique.insert(v.begin(), v.end());
  }
  EXPECT_EQ(unique.size(), static_cast<std::size_t>(2 * kPerThread));
  EXPECT_EQ(store->events_since(0, 1000).size(), static_cast<std::size_t>(2 * kPerThread));
}

// Two connections (two stores) on one file from two threads: WAL + busy_timeout + BEGIN IMMEDIATE.
TEST(Concurrency, TwoConnectionsOnOneFile) {
  testing::TempDbPath path;
  StoreOptions opts;
  opts.database.durability = Durability::process_crash;  // keep the test fast; locking is what is tested
  auto s0 = open_sqlite_store(path.str(), opts);
  auto s1 = open_sqlite_store(path.str(), opts);
  Store* stores[2] = {s0.get(), s1.get()};
  auto work = [&](int t) {
    for (int i = 0; i < kPerThread; i += 4)
      stores[t]->insert_missions({numbered(t, i), numbered(t, i + 1), numbered(t, i + 2), numbered(t, i + 3)});
  };
  std::thread a(work, 0), b(work, 1);
  a.join();
  b.join();
  EXPECT_EQ(s0->list_missions({}, 1, 0).total, 2 * kPerThread);
  EXPECT_EQ(s1->list_missions({}, 1, 0).total, 2 * kPerThread);
}

// A unit of work: the calls share one transaction, each stays atomic on its own, and nothing is visible to another
// connection (or durable) until it commits. A batch that writes nothing takes no lock.
TEST(UnitOfWork, CallsShareOneCommitAndEachStaysAtomic) {
  testing::TempDbPath path;
  StoreOptions opts;
  opts.database.durability = Durability::process_crash;
  auto writer = open_sqlite_store(path.str(), opts);
  auto reader = open_sqlite_store(path.str(), opts);
  writer->save_world(testing::small_world());
  {
    Store::UnitOfWork batch(*writer);
    writer->insert_missions({numbered(0, 1)});
    EXPECT_THROW(writer->insert_missions({numbered(0, 2), numbered(0, 1)}), Error);  // a duplicate: none of it
    auto seqs = writer->insert_missions(
        {numbered(0, 3), numbered(0, 4)},
        {{"mission_status", R"({"mission":"t0-3"})"}, {"mission_status", R"({"mission":"t0-4"})"}});
    ASSERT_EQ(seqs.size(), 2u);
    EXPECT_LT(seqs[0], seqs[1]);
    EXPECT_TRUE(writer->update_mission_status("t0-1", "planned", ""));
    EXPECT_EQ(writer->list_missions({}, 10, 0).total, 3) << "the batch sees its own writes";
    EXPECT_EQ(reader->list_missions({}, 10, 0).total, 0) << "another connection sees none before the commit";
    EXPECT_TRUE(reader->events_since(0, 10).empty());
    batch.commit();
  }
  EXPECT_EQ(reader->list_missions({}, 10, 0).total, 3);
  EXPECT_FALSE(reader->get_mission("t0-2"));
  EXPECT_EQ(reader->get_mission("t0-1")->status, "planned");
  EXPECT_EQ(reader->events_since(0, 10).size(), 2u);
  {
    Store::UnitOfWork empty(*writer);  // reads only: no transaction, so the other connection may write meanwhile
    (void)writer->get_mission("t0-1");
    reader->insert_missions({numbered(1, 1)});
    Store::UnitOfWork nested(*writer);  // batches nest
    nested.commit();
    empty.commit();
  }
  EXPECT_EQ(writer->list_missions({}, 10, 0).total, 4);
  // missions and their events are one fact: a refused insert appends no event either
  EXPECT_THROW(writer->insert_missions({numbered(1, 1)}, {{"mission_status", "{}"}}), Error);
  EXPECT_EQ(reader->events_since(0, 10).size(), 2u);
}

// Leaving a unit of work without commit() (an exception, an early return) keeps nothing of it.
TEST(UnitOfWork, LeavingTheScopeWithoutCommitRollsBack) {
  testing::TempDbPath path;
  auto store = open_sqlite_store(path.str());
  store->save_world(testing::small_world());
  try {
    Store::UnitOfWork unit(*store);
    store->insert_missions({numbered(0, 1)});
    throw std::runtime_error("the caller failed after the write");
  } catch (const std::runtime_error&) {}
  {
    Store::UnitOfWork unit(*store);
    store->insert_missions({numbered(0, 2)});
    unit.rollback();
  }
  auto again = open_sqlite_store(path.str());
  EXPECT_FALSE(again->get_mission("t0-1"));
  EXPECT_FALSE(again->get_mission("t0-2"));
  EXPECT_EQ(again->list_missions({}, 10, 0).total, 0);
}

// A nested unit that rolls back dooms the outermost: its commit stores nothing and says so.
TEST(UnitOfWork, ANestedRollbackDoomsTheOutermost) {
  testing::TempDbPath path;
  auto store = open_sqlite_store(path.str());
  store->save_world(testing::small_world());
  {
    Store::UnitOfWork outer(*store);
    store->insert_missions({numbered(0, 1)});
    {
      Store::UnitOfWork inner(*store);
      store->insert_missions({numbered(0, 2)});
    }  // no commit: rolled back
    EXPECT_THROW(outer.commit(), StoreError);
  }
  EXPECT_EQ(store->list_missions({}, 10, 0).total, 0);
  // the store is usable afterwards
  store->insert_missions({numbered(0, 3)});
  EXPECT_TRUE(store->get_mission("t0-3"));
}

// A nested unit that rolls back before the batch touched the store dooms the outermost just the same.
TEST(UnitOfWork, ANestedRollbackBeforeAnyCallDoomsTheOutermostToo) {
  auto store = open_sqlite_store(":memory:");
  store->save_world(testing::small_world());
  {
    Store::UnitOfWork outer(*store);
    { Store::UnitOfWork inner(*store); }  // rolled back, nothing written yet
    store->insert_missions({numbered(0, 1)});
    EXPECT_THROW(outer.commit(), StoreError);
  }
  EXPECT_EQ(store->list_missions({}, 10, 0).total, 0);
}

// A batch takes the connection at its first call: a unit of work that never touches the store does not wait
// for another thread's call (here one held inside the store by its clock), and one that does waits for it.
TEST(UnitOfWork, AUnitThatTouchesNothingDoesNotWaitForAnotherThreadsCall) {
  std::promise<void> inside, release;
  auto released = release.get_future().share();
  std::atomic<bool> hold{false};
  StoreOptions o;
  o.now_ms = [&] {
    if (hold.exchange(false)) {
      inside.set_value();
      released.wait();
    }
    return std::int64_t{7};
  };
  auto store = open_sqlite_store(":memory:", std::move(o));
  hold = true;
  std::thread other([&] { store->append_event("held", "{}"); });  // holds the connection in now_ms
  inside.get_future().wait();
  auto empty_unit = std::async(std::launch::async, [&] {
    Store::UnitOfWork unit(*store);
    unit.commit();
  });
  const bool done = empty_unit.wait_for(std::chrono::seconds(60)) == std::future_status::ready;
  EXPECT_TRUE(done) << "an empty unit of work waited for the connection";
  auto writing_unit = std::async(std::launch::async, [&] {
    Store::UnitOfWork unit(*store);
    store->append_event("after", "{}");
    unit.commit();
  });
  EXPECT_EQ(writing_unit.wait_for(std::chrono::milliseconds(50)), std::future_status::timeout)
      << "a unit that writes waits for the call that holds the connection";
  release.set_value();
  other.join();
  empty_unit.wait();
  writing_unit.get();
  const auto events = store->events_since(0, 10);
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].kind, "held");
  EXPECT_EQ(events[1].kind, "after");
}

// The store checkpoints its WAL on a thread of its own; under commits that never pause, the WAL still stays
// bounded (past ~8,000 frames the committing thread checkpoints, as SQLite itself would).
TEST(Checkpoints, TheWalStaysBoundedUnderCommitsThatNeverPause) {
  testing::TempDbPath path;
  StoreOptions o;
  o.database.durability = Durability::process_crash;  // no fsync per commit: the test writes many
  auto store = open_sqlite_store(path.str(), std::move(o));
  const std::string payload = "{\"pad\":\"" + std::string(600, 'x') + "\"}";
  for (int i = 0; i < 30000; ++i) store->append_event("e", payload);  // ~3 frames each: ~90 MB unbounded
  std::error_code ec;
  const auto wal = std::filesystem::file_size(path.str() + "-wal", ec);
  ASSERT_FALSE(ec) << "a WAL file exists while the store is open";
  EXPECT_LT(wal, 24u << 20) << "the WAL grew to " << wal << " bytes";
  EXPECT_EQ(store->events_since(29990, 100).size(), 10u);
}

// open_store() is the one door the daemon uses; the error for an unknown backend names it.
TEST(OpenStore, OpensSqliteAndRefusesUnknownBackends) {
  testing::TempDbPath path;
  StoreConfig config;
  config.path = path.str();
  auto store = open_store(config);
  store->save_world(testing::small_world());
  EXPECT_TRUE(store->load_world());
  config.backend = "oracle";
  try {
    (void)open_store(config);
    ADD_FAILURE() << "an unknown backend was opened";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("oracle"), std::string::npos) << e.what();
  }
}

// The error type callers catch names no backend, and says what kind of failure it is.
TEST(StoreErrorKind, ConstraintFailuresAreConstraintErrors) {
  auto store = open_sqlite_store(":memory:");
  store->save_world(testing::small_world());
  store->insert_missions({numbered(0, 1)});
  try {
    store->insert_missions({numbered(0, 1)});
    ADD_FAILURE() << "a duplicate id was stored";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.is_constraint()) << e.what();
    EXPECT_EQ(e.kind(), StoreError::Kind::constraint);
  }
}

}  // namespace
}  // namespace fleetd::storage
