// The world in SQLite: exact round trips, atomic replacement, and the targeted updates the server makes.
#include <fleetd/storage/sqlite_store.hpp>

#include "storage/test_support.hpp"

#if __has_include(<fleetd/core/generators.hpp>)
#include <fleetd/core/generators.hpp>
#define FLEETD_HAVE_GENERATORS 1
#endif

#include <gtest/gtest.h>

namespace fleetd::storage {
namespace {

using testing::small_world;

class WorldStoreTest : public ::testing::TestWithParam<testing::Backend> {
 protected:
  testing::TempDbPath path;
  std::unique_ptr<Store> store = GetParam().open(path.str(), {});
};

TEST_P(WorldStoreTest, EmptyDatabaseHasNoWorld) { EXPECT_EQ(store->load_world(), std::nullopt); }

TEST_P(WorldStoreTest, SmallWorldIsValidAndRoundTripsExactly) {
  const auto w = small_world();
  ASSERT_NO_THROW(core::World{w});  // the fixture is a world fleetd would accept
  store->save_world(w);
  auto loaded = store->load_world();
  ASSERT_TRUE(loaded);
  EXPECT_EQ(*loaded, w);
  // Spot checks that equality alone would not explain when it fails.
  EXPECT_EQ(loaded->places[0].name, "corridor101");
  EXPECT_EQ(loaded->robots[0].speed, 1.0 / 3.0);
  EXPECT_EQ(loaded->connections[1].distance, 0.1 + 0.2);
  EXPECT_TRUE(loaded->connections[1].blocked);
  EXPECT_TRUE(loaded->robots[0].can_go_through.empty());
  EXPECT_EQ(loaded->objects[2].used_by, "robot2");
  EXPECT_EQ(loaded->objects[2].place, "");
}

TEST_P(WorldStoreTest, EmptyWorldRoundTrips) {
  core::WorldSpec w;
  w.name = "";
  store->save_world(w);
  EXPECT_EQ(store->load_world(), w);
}

TEST_P(WorldStoreTest, SaveReplacesThePreviousWorld) {
  store->save_world(small_world());
  core::WorldSpec other;
  other.name = "other";
  other.places = {{"a", "room", {1, 2}, "", "", false},
                  {"a1", "corridor", {1, 3}, "a", "", false},
                  {"a2", "corridor", {1, 4}, "a", "", false}};
  other.connections = {{"a1", "a2", 1.0, false}};
  store->save_world(other);
  EXPECT_EQ(store->load_world(), other);
}

// Each corruption violates one of the schema's constraints; the import must fail and change nothing.
TEST_P(WorldStoreTest, FailedImportLeavesThePreviousWorld) {
  const auto before = small_world();
  store->save_world(before);

  std::vector<std::pair<std::string, core::WorldSpec>> bad;
  auto add = [&](std::string what, auto mutate) {
    auto w = small_world();
    w.name = "corrupt";
    mutate(w);
    bad.emplace_back(std::move(what), std::move(w));
  };
  add("connection to an unknown place", [](core::WorldSpec& w) {
    w.connections.push_back({"corridor101", "nowhere", 1.0, false});
  });
  add("zero distance", [](core::WorldSpec& w) { w.connections[0].distance = 0; });
  add("negative distance", [](core::WorldSpec& w) { w.connections[2].distance = -3; });
  add("duplicate place", [](core::WorldSpec& w) { w.places.push_back(w.places[0]); });
  add("leaf inside an unknown stem", [](core::WorldSpec& w) { w.places[0].inside = "nowhere"; });
  add("robot in an unknown place", [](core::WorldSpec& w) { w.robots[1].place = "nowhere"; });
  add("non-positive speed", [](core::WorldSpec& w) { w.robots[0].speed = 0; });
  add("negative action time", [](core::WorldSpec& w) { w.robots[0].times.pick_up = -1; });
  add("object held by an unknown robot", [](core::WorldSpec& w) { w.objects[2].used_by = "ghost"; });
  add("object nowhere", [](core::WorldSpec& w) { w.objects[0].place = ""; });
  add("object both placed and held", [](core::WorldSpec& w) { w.objects[0].used_by = "robot1"; });

  for (const auto& [what, w] : bad) {
    SCOPED_TRACE(what);
    try {
      store->save_world(w);
      ADD_FAILURE() << "save_world accepted a world with " << what;
    } catch (const Error& e) {
      EXPECT_TRUE(e.is_constraint()) << e.what();
      EXPECT_NE(std::string(e.what()).find("save_world"), std::string::npos) << e.what();
    }
    EXPECT_EQ(store->load_world(), before);
  }
}

TEST_P(WorldStoreTest, ErrorNamesTheOffendingElement) {
  auto w = small_world();
  w.connections.push_back({"corridor101", "nowhere", 1.0, false});
  try {
    store->save_world(w);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("connection corridor101-nowhere"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("FOREIGN KEY"), std::string::npos) << e.what();
  }
}

TEST_P(WorldStoreTest, TargetedUpdates) {
  store->save_world(small_world());
  auto expected = small_world();

  EXPECT_TRUE(store->set_robot_state("robot1", "corridor102", core::RobotStatus::busy));
  expected.robots[0].place = "corridor102";
  expected.robots[0].status = core::RobotStatus::busy;

  // Either direction names the same connection.
  EXPECT_TRUE(store->set_connection_blocked("corridor201", "corridor102", false));
  expected.connections[1].blocked = false;
  EXPECT_TRUE(store->set_connection_blocked("corridor101", "corridor102", true));
  expected.connections[0].blocked = true;

  EXPECT_TRUE(store->set_place_blocked("corridor202", false));
  expected.places[5].blocked = false;
  EXPECT_TRUE(store->set_place_blocked("elevator1", true));
  expected.places[6].blocked = true;

  EXPECT_TRUE(store->set_object_location("box1", "", "robot1"));  // picked up
  expected.objects[0].place = "";
  expected.objects[0].used_by = "robot1";
  EXPECT_TRUE(store->set_object_location("box2", "corridor201", ""));  // dropped off
  expected.objects[2].place = "corridor201";
  expected.objects[2].used_by = "";

  EXPECT_EQ(store->load_world(), expected);
}

TEST_P(WorldStoreTest, TargetedUpdatesOfUnknownElementsReturnFalse) {
  store->save_world(small_world());
  EXPECT_FALSE(store->set_robot_state("ghost", "corridor101", core::RobotStatus::idle));
  EXPECT_FALSE(store->set_connection_blocked("corridor101", "corridor202", true));  // not connected
  EXPECT_FALSE(store->set_place_blocked("nowhere", true));
  EXPECT_FALSE(store->set_object_location("ghost", "corridor101", ""));
  EXPECT_EQ(store->load_world(), small_world());
}

TEST_P(WorldStoreTest, TargetedUpdatesThatBreakConstraintsThrowAndChangeNothing) {
  store->save_world(small_world());
  EXPECT_THROW(store->set_robot_state("robot1", "nowhere", core::RobotStatus::idle), Error);
  EXPECT_THROW(store->set_object_location("box1", "", "ghost"), Error);
  EXPECT_THROW(store->set_object_location("box1", "corridor101", "robot1"), Error);
  EXPECT_THROW(store->set_object_location("box1", "", ""), Error);
  EXPECT_EQ(store->load_world(), small_world());
}

#ifdef FLEETD_HAVE_GENERATORS
TEST_P(WorldStoreTest, PaperWorldRoundTrips) {
  const auto w = core::paper_world();
  ASSERT_GT(w.places.size(), 36u);
  store->save_world(w);
  EXPECT_EQ(store->load_world(), w);
}

TEST_P(WorldStoreTest, GridWorldRoundTrips) {
  core::GridParams p;
  p.stems_x = 5;
  p.stems_y = 4;
  p.robots = 4;
  p.objects = 5;
  p.chargers = 2;
  p.speed_min = 0.5;
  p.speed_max = 1.7;
  p.seed = 42;
  p.dead_end_ratio = 0.3;
  p.narrow_ratio = 0.2;
  p.restricted_robots = 1;
  const auto w = core::grid_world(p);
  store->save_world(w);
  EXPECT_EQ(store->load_world(), w);
}
#endif

INSTANTIATE_TEST_SUITE_P(Backends, WorldStoreTest, ::testing::ValuesIn(testing::backends()), testing::backend_name);

}  // namespace
}  // namespace fleetd::storage
