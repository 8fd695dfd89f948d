// What REST reads answer while the kernel runs a long unit of work (KernelLoop::post_heavy): the robots'
// views and the world as they were when that unit began. Published by the kernel thread (before_heavy),
// read by handler threads; a snapshot is never changed once published, so readers share it unlocked.
#pragma once

#include <fleetd/core/world.hpp>

#include <nlohmann/json.hpp>

#include <cstddef>
#include <map>
#include <memory>
#include <mutex>
#include <string>

namespace fleetd::server {

struct ReadSnapshot {
  nlohmann::json robots = nlohmann::json::array();  // GET /robots's "robots": every robot's view, world order
  std::map<std::string, std::size_t, std::less<>> robot_index;  // name -> position in `robots`
  bool paused = false;                                          // the fleet is paused (emergency stop)
  core::WorldSpec world;
};

class ReadSnapshots {
 public:
  void publish(std::shared_ptr<const ReadSnapshot> s) {
    std::lock_guard lk(mu_);
    current_ = std::move(s);
  }
  /// The last one published; never null once the kernel ran a heavy unit (and only then is it asked for).
  [[nodiscard]] std::shared_ptr<const ReadSnapshot> get() const {
    std::lock_guard lk(mu_);
    return current_ ? current_ : std::make_shared<const ReadSnapshot>();
  }

 private:
  mutable std::mutex mu_;
  std::shared_ptr<const ReadSnapshot> current_;
};

}  // namespace fleetd::server
