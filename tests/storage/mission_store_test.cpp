// Missions: all-or-nothing batches, exact spec round trips, filters, pagination and status updates.
#include <fleetd/storage/sqlite_store.hpp>

#include "storage/test_support.hpp"

#include <gtest/gtest.h>

#include <memory>

namespace fleetd::storage {
namespace {

core::MissionSpec delivery(const std::string& id, const std::string& robot = "") {
  core::MissionSpec m;
  m.id = id;
  m.type = core::MissionType::delivery;
  m.robot = robot;
  m.object = "box1";
  m.target = "corridor201";
  return m;
}

MissionRecord record(core::MissionSpec spec, std::int64_t created, std::string status = "queued") {
  MissionRecord r;
  r.spec = std::move(spec);
  r.status = std::move(status);
  r.created_at_ms = created;
  r.updated_at_ms = created;
  return r;
}

class MissionStoreTest : public ::testing::TestWithParam<testing::Backend> {
 protected:
  std::int64_t clock_ms = 1'000'000;
  testing::TempDbPath path;
  std::unique_ptr<Store> store = GetParam().open(path.str(), [this] { return clock_ms; });
};

TEST_P(MissionStoreTest, EveryMissionTypeRoundTripsExactly) {
  core::MissionSpec g;
  g.id = "guide-1";
  g.type = core::MissionType::guidance;
  g.from = "corridor101";
  g.to = "corridor202";
  g.priority = -3;
  core::MissionSpec s;
  s.id = "watch";
  s.type = core::MissionType::surveillance;
  s.place = "corridor102";
  s.duration_ms = 90'001;
  s.robot = "robot2";
  core::MissionSpec p;
  p.id = "patrol \"north\" ü";  // quotes and UTF-8 survive the JSON column
  p.type = core::MissionType::patrol;
  p.places = {"corridor101", "back\\slash", "tab\tnew\nline\x01", "机器人 🤖", "corridor101"};
  p.robot = "r\"2\"";
  p.rounds = 3;
  p.priority = 7;
  core::MissionSpec c;
  c.id = "charge";
  c.type = core::MissionType::charging;
  c.duration_ms = 1;
  core::MissionSpec go;
  go.id = "park";
  go.type = core::MissionType::go_to;
  go.place = "corridor202";

  std::vector<MissionRecord> batch;
  for (auto& m : {delivery("d1", "robot1"), g, s, p, c, go}) batch.push_back(record(m, 500));
  batch[2].status = "planned";
  batch[2].reason = "";
  batch[3].reason = "some text";
  store->insert_missions(batch);
  for (const auto& m : batch) {
    SCOPED_TRACE(m.spec.id);
    auto got = store->get_mission(m.spec.id);
    ASSERT_TRUE(got);
    EXPECT_EQ(*got, m);
  }
  EXPECT_EQ(store->get_mission("nope"), std::nullopt);
}

TEST_P(MissionStoreTest, ZeroTimestampsComeFromTheClock) {
  MissionRecord r;
  r.spec = delivery("d1");
  store->insert_missions({r});
  auto got = store->get_mission("d1");
  ASSERT_TRUE(got);
  EXPECT_EQ(got->created_at_ms, 1'000'000);
  EXPECT_EQ(got->updated_at_ms, 1'000'000);
  EXPECT_EQ(got->status, "queued");
}

TEST_P(MissionStoreTest, BatchWithADuplicateInsertsNothing) {
  store->insert_missions({record(delivery("old"), 1)});
  // Duplicate within the batch: the first two rows are written before the third fails; all must go.
  std::vector<MissionRecord> batch{record(delivery("a"), 2), record(delivery("b"), 2), record(delivery("a"), 2)};
  try {
    store->insert_missions(batch);
    FAIL() << "duplicate id accepted";
  } catch (const Error& e) {
    EXPECT_TRUE(e.is_constraint());
    EXPECT_NE(std::string(e.what()).find("mission 'a'"), std::string::npos) << e.what();
  }
  // Duplicate of a stored mission.
  EXPECT_THROW(store->insert_missions({record(delivery("c"), 3), record(delivery("old"), 3)}), Error);
  // A bad status in the middle.
  EXPECT_THROW(store->insert_missions({record(delivery("d"), 3), record(delivery("e"), 3, "bogus")}), Error);

  auto page = store->list_missions({}, 100, 0);
  EXPECT_EQ(page.total, 1);
  ASSERT_EQ(page.missions.size(), 1u);
  EXPECT_EQ(page.missions[0].spec.id, "old");
  for (const char* id : {"a", "b", "c", "d", "e"}) EXPECT_EQ(store->get_mission(id), std::nullopt) << id;
}

TEST_P(MissionStoreTest, MissionsExistAnswersPerIdInOrder) {
  store->insert_missions({record(delivery("x"), 1), record(delivery("y"), 1)});
  EXPECT_EQ(store->missions_exist({"y", "nope", "x", "x", ""}), (std::vector<bool>{true, false, true, true, false}));
  EXPECT_TRUE(store->missions_exist({}).empty());
}

TEST_P(MissionStoreTest, EmptyBatchIsFine) {
  store->insert_missions({});
  EXPECT_EQ(store->list_missions({}, 10, 0).total, 0);
}

class MissionListTest : public MissionStoreTest {
 protected:
  void SetUp() override {
    // 10 missions stored m0..m9, created at 100..108 and m9 at 50 (a clock that went back): listings go in
    // the order they were stored. Robots alternate; two types; statuses vary.
    std::vector<MissionRecord> batch;
    for (int i = 0; i < 10; ++i) {
      auto spec = delivery("m" + std::to_string(i), i % 2 == 0 ? "robot1" : "robot2");
      if (i % 3 == 0) {
        spec.type = core::MissionType::go_to;
        spec.place = "corridor101";
      }
      batch.push_back(record(spec, i == 9 ? 50 : 100 + i, i < 4 ? "queued" : (i < 7 ? "executing" : "completed")));
    }
    store->insert_missions(batch);
  }
  static std::vector<std::string> ids(const MissionPage& p) {
    std::vector<std::string> out;
    for (const auto& m : p.missions) out.push_back(m.spec.id);
    return out;
  }
};

TEST_P(MissionListTest, SubmissionOrderWithTotals) {
  auto all = store->list_missions({}, 100, 0);
  EXPECT_EQ(all.total, 10);
  EXPECT_EQ(ids(all), (std::vector<std::string>{"m0", "m1", "m2", "m3", "m4", "m5", "m6", "m7", "m8", "m9"}));
}

TEST_P(MissionListTest, Pagination) {
  auto p1 = store->list_missions({}, 4, 0);
  auto p2 = store->list_missions({}, 4, 4);
  auto p3 = store->list_missions({}, 4, 8);
  auto p4 = store->list_missions({}, 4, 12);
  EXPECT_EQ(ids(p1), (std::vector<std::string>{"m0", "m1", "m2", "m3"}));
  EXPECT_EQ(ids(p2), (std::vector<std::string>{"m4", "m5", "m6", "m7"}));
  EXPECT_EQ(ids(p3), (std::vector<std::string>{"m8", "m9"}));
  EXPECT_TRUE(p4.missions.empty());
  for (const auto& p : {p1, p2, p3, p4}) EXPECT_EQ(p.total, 10);
}

TEST_P(MissionListTest, Filters) {
  MissionFilter f;
  f.status = "executing";
  EXPECT_EQ(ids(store->list_missions(f, 100, 0)), (std::vector<std::string>{"m4", "m5", "m6"}));
  f.robot = "robot1";
  EXPECT_EQ(ids(store->list_missions(f, 100, 0)), (std::vector<std::string>{"m4", "m6"}));
  f.type = core::MissionType::go_to;
  auto p = store->list_missions(f, 100, 0);
  EXPECT_EQ(ids(p), (std::vector<std::string>{"m6"}));
  EXPECT_EQ(p.total, 1);

  MissionFilter by_type;
  by_type.type = core::MissionType::go_to;
  auto page = store->list_missions(by_type, 2, 1);
  EXPECT_EQ(page.total, 4);  // m0, m3, m6, m9
  EXPECT_EQ(ids(page), (std::vector<std::string>{"m3", "m6"}));

  MissionFilter none;
  none.robot = "robot9";
  EXPECT_EQ(store->list_missions(none, 100, 0).total, 0);
}

TEST_P(MissionListTest, StatusUpdatesAndQueries) {
  clock_ms = 2'000'000;
  EXPECT_TRUE(store->update_mission_status("m0", "failed", "no robot can reach corridor201"));
  auto m0 = store->get_mission("m0");
  ASSERT_TRUE(m0);
  EXPECT_EQ(m0->status, "failed");
  EXPECT_EQ(m0->reason, "no robot can reach corridor201");
  EXPECT_EQ(m0->created_at_ms, 100);
  EXPECT_EQ(m0->updated_at_ms, 2'000'000);

  EXPECT_FALSE(store->update_mission_status("ghost", "failed", ""));
  EXPECT_THROW(store->update_mission_status("m1", "sleeping", ""), Error);
  EXPECT_EQ(store->get_mission("m1")->status, "queued");

  auto active = store->missions_with_status({"queued", "failed"});
  std::vector<std::string> got;
  for (const auto& m : active) got.push_back(m.spec.id);
  EXPECT_EQ(got, (std::vector<std::string>{"m0", "m1", "m2", "m3"}));
  EXPECT_TRUE(store->missions_with_status({}).empty());
  EXPECT_EQ(store->missions_with_status({"completed"}).size(), 3u);
}

INSTANTIATE_TEST_SUITE_P(Backends, MissionStoreTest, ::testing::ValuesIn(testing::backends()), testing::backend_name);
INSTANTIATE_TEST_SUITE_P(Backends, MissionListTest, ::testing::ValuesIn(testing::backends()), testing::backend_name);

}  // namespace
}  // namespace fleetd::storage
