// Stopping fleetd while a long planning round runs (issue 12, item 4): the round is cancelled through
// PlanOptions::cancel, stop() returns without waiting for the planner to finish, and the round's missions
// are stored as queued again, to be planned at the next start.
#include "server/harness.hpp"

#include <fleetd/core/generators.hpp>
#include <fleetd/json/world_json.hpp>
#include <fleetd/storage/store.hpp>

#include <gtest/gtest.h>

#include <fstream>
#include <future>
#include <random>

namespace fleetd::test {
namespace {

// A 20 x 20-stem grid with 50 robots and 40 patrols of 10 places x 100 rounds: its fine search runs for
// minutes on this machine (`fleetctl plan` took 130 s for the same shape; 17M expansions), far past the
// guard below, so only the cancellation can end the round in time.
core::WorldSpec big_world() {
  core::GridParams p;
  p.stems_x = 20;
  p.stems_y = 20;
  p.robots = 50;
  p.objects = 10;
  return core::grid_world(p);
}

json long_patrols(const core::WorldSpec& w) {
  std::mt19937_64 rng(7);
  json ms = json::array();
  for (int i = 0; i < 40; ++i) {
    json places = json::array();
    for (int k = 0; k < 10; ++k) places.push_back(w.places[rng() % w.places.size()].name);
    ms.push_back({{"id", "p" + std::to_string(i)}, {"type", "patrol"}, {"places", places}, {"rounds", 100}});
  }
  return ms;
}

TEST(Shutdown, StopCancelsALongPlanningRoundAndQueuesItsMissionsAgain) {
  TempDir dir;
  const auto spec = big_world();
  {
    std::ofstream out(dir.file("world.json"));
    out << fleetd::json::world_to_json(spec);
  }
  auto cfg = test_config(dir.file("fleet.db"), dir.file("world.json"));
  cfg.planning_deadline_ms = 3'600'000;  // the deadline does not end the round: only the cancellation can
  TestDaemon d(cfg);
  auto c = d.client();
  auto r = c.post("/api/v1/missions", long_patrols(spec).dump());
  ASSERT_EQ(r.status / 100, 2) << r.body;
  auto& metrics = d.daemon->metrics();
  ASSERT_TRUE(wait_until(
      [&] {
        return metrics.value("fleetd_planning_rounds_total", {{"outcome", "started"}}) >= 1;
      },
      30s));
  // the round is on the worker pool now; stop() must cancel it rather than wait for it
  auto stopped = std::async(std::launch::async, [&] { d.daemon->stop(); });
  ASSERT_EQ(stopped.wait_for(60s), std::future_status::ready) << "stop() waited for the planning round";
  EXPECT_EQ(metrics.value("fleetd_planning_rounds_total", {{"outcome", "cancelled"}}), 1)
      << "the round ended for another reason than the cancellation";
  d.daemon.reset();

  // every mission of the round is queued again (not failed, not planned)
  storage::StoreConfig sc;
  sc.path = cfg.db_path;
  auto store = storage::open_store(sc);
  for (int i = 0; i < 40; ++i) {
    auto m = store->get_mission("p" + std::to_string(i));
    ASSERT_TRUE(m) << "p" << i;
    EXPECT_EQ(m->status, "queued") << "p" << i << ": " << m->reason;
  }
}

}  // namespace
}  // namespace fleetd::test
