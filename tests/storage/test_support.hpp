// Shared fixtures for the storage tests: a temporary database file that cleans up after itself, and a small
// hand-built world that exercises every field of WorldSpec (leaf before its stem, blocked flags, empty and
// non-empty lists, doubles that are not exact in decimal, an object held by a robot).
#pragma once

#include <fleetd/core/world.hpp>
#include <fleetd/storage/sqlite_store.hpp>

#include <gtest/gtest.h>

#include <functional>
#include <memory>
#include <vector>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <string>
#include <system_error>
#include <unistd.h>

namespace fleetd::storage::testing {

/// A unique path under the temp directory; removes the database and its -wal/-shm files when destroyed.
class TempDbPath {
 public:
  TempDbPath() {
    static std::atomic<int> counter{0};
    const auto stamp = std::chrono::steady_clock::now().time_since_epoch().count();
    path_ = (std::filesystem::temp_directory_path() / ("fleetd-storage-" + std::to_string(::getpid()) + "-" +
                                                       std::to_string(stamp) + "-" + std::to_string(counter++) + ".db"))
                .string();
  }
  TempDbPath(const TempDbPath&) = delete;
  TempDbPath& operator=(const TempDbPath&) = delete;
  ~TempDbPath() {
    std::error_code ec;
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) std::filesystem::remove(path_ + suffix, ec);
  }
  [[nodiscard]] const std::string& str() const { return path_; }

 private:
  std::string path_;
};

/// A Store backend the conformance suites run against: every test of MissionStoreTest, MissionListTest,
/// PlanStoreTest and WorldStoreTest runs once per backend listed here. A new backend adds a line.
struct Backend {
  std::string name;
  /// Opens a fresh, empty store; `path` is a temporary file the backend may use; `now_ms` its clock.
  std::function<std::unique_ptr<Store>(const std::string& path, std::function<std::int64_t()> now_ms)> open;
};

inline std::vector<Backend> backends() {
  return {
      {"sqlite_memory",
       [](const std::string&, std::function<std::int64_t()> now_ms) {
         StoreOptions o;
         o.now_ms = std::move(now_ms);
         return open_sqlite_store(":memory:", std::move(o));
       }},
      {"sqlite_file",
       [](const std::string& path, std::function<std::int64_t()> now_ms) {
         StoreOptions o;
         o.database.durability = Durability::process_crash;
         o.now_ms = std::move(now_ms);
         return open_sqlite_store(path, std::move(o));
       }},
  };
}

inline std::string backend_name(const ::testing::TestParamInfo<Backend>& info) { return info.param.name; }

inline core::WorldSpec small_world() {
  using namespace fleetd::core;
  WorldSpec w;
  w.name = "small test site";
  // corridor101 comes before its stem on purpose: the store must not depend on the order of places.
  w.places = {
      {"corridor101", "corridor", {0.1, 0.2}, "corridor1", "", false},
      {"corridor1", "corridor", {0.0, 0.0}, "", "", false},
      {"corridor102", "corridor", {3.34, -0.0}, "corridor1", "", false},
      {"corridor2", "room", {10.02, 1.0 / 3.0}, "", "", false},
      {"corridor201", "corridor", {10.02, 3.34}, "corridor2", "", false},
      {"corridor202", "corridor", {13.36, 3.34}, "corridor2", "", true},
      {"elevator1", "elevator", {1e-300, 123456789.123456789}, "corridor2", "elevator", false},
  };
  w.connections = {
      {"corridor101", "corridor102", 3.34, false},
      {"corridor102", "corridor201", 0.1 + 0.2, true},
      {"corridor201", "corridor202", 1e-3, false},
      {"elevator1", "corridor201", 2.5, false},
  };
  RobotSpec r1;
  r1.name = "robot1";
  r1.speed = 1.0 / 3.0;
  r1.can_use = {"box", "charger", "elevator"};
  r1.times = {12'345, 6'789, 1, 2, 0};
  r1.place = "corridor101";
  RobotSpec r2;
  r2.name = "robot2";
  r2.speed = 1.25;
  r2.can_go_through = {"corridor", "corridor2"};
  r2.place = "corridor201";
  r2.status = RobotStatus::out_of_service;
  w.robots = {r1, r2};
  w.objects = {
      {"box1", "box", "corridor102", "", {}},
      {"charger1", "charger", "corridor202", "", {"corridor201"}},
      {"box2", "box", "", "robot2", {}},
  };
  return w;
}

}  // namespace fleetd::storage::testing
