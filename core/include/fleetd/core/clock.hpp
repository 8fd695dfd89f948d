// Time as the planner reads it: an injectable clock, so that tests can drive deadlines without sleeping and
// the server can hand in its own. Two readings: a steady one for budgets and durations, and the wall
// clock in milliseconds since the epoch for timestamps.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>

namespace fleetd::core {

class Clock {
 public:
  virtual ~Clock() = default;
  [[nodiscard]] virtual std::chrono::steady_clock::time_point steady_now() const = 0;
  [[nodiscard]] virtual std::int64_t system_now_ms() const = 0;
};

/// The machine's clocks.
class RealClock final : public Clock {
 public:
  [[nodiscard]] std::chrono::steady_clock::time_point steady_now() const override {
    return std::chrono::steady_clock::now();
  }
  [[nodiscard]] std::int64_t system_now_ms() const override {
    return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
        .count();
  }
};

/// One RealClock for everyone (it has no state).
[[nodiscard]] inline const Clock& real_clock() {
  static const RealClock clock;
  return clock;
}

/// A clock that moves only when told to (tests). Safe to read from several threads while one advances it.
class FakeClock final : public Clock {
 public:
  explicit FakeClock(std::int64_t system_ms = 1'700'000'000'000) : system_ms_(system_ms) {}
  [[nodiscard]] std::chrono::steady_clock::time_point steady_now() const override {
    return std::chrono::steady_clock::time_point(std::chrono::nanoseconds(steady_ns_.load()));
  }
  [[nodiscard]] std::int64_t system_now_ms() const override { return system_ms_.load(); }
  void advance(std::chrono::milliseconds d) {
    steady_ns_ += std::chrono::duration_cast<std::chrono::nanoseconds>(d).count();
    system_ms_ += d.count();
  }

 private:
  std::atomic<std::int64_t> steady_ns_{0};
  std::atomic<std::int64_t> system_ms_;
};

}  // namespace fleetd::core
