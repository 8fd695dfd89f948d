// The only way core and server read time. A Clock gives the steady time (for durations, timeouts and
// deadlines) and the system time (for timestamps people read). The real one reads the machine's clocks;
// tests hand in a FakeClock and move it by hand, so nothing they assert depends on how fast time passes.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <vector>

namespace fleetd::core {

class Clock {
 public:
  using SteadyTime = std::chrono::steady_clock::time_point;
  virtual ~Clock() = default;
  [[nodiscard]] virtual SteadyTime steady_now() const = 0;
  /// Unix epoch milliseconds.
  [[nodiscard]] virtual std::int64_t system_ms() const = 0;
  /// Whether waiting on real time makes this clock move (false for a fake clock: only advance() does).
  [[nodiscard]] virtual bool real() const { return true; }
};

/// The machine's clocks. One instance serves the whole process.
[[nodiscard]] Clock& system_clock();

/// A clock that moves only when told. Thread-safe; advance() calls the listeners (a loop waiting for a timer
/// wakes and looks again).
class FakeClock final : public Clock {
 public:
  explicit FakeClock(std::int64_t system_ms = 1'700'000'000'000) : system_ms_(system_ms) {}
  [[nodiscard]] SteadyTime steady_now() const override {
    return SteadyTime{} + std::chrono::milliseconds(steady_ms_.load());
  }
  [[nodiscard]] std::int64_t system_ms() const override { return system_ms_.load() + steady_ms_.load(); }
  [[nodiscard]] bool real() const override { return false; }
  void advance(std::chrono::milliseconds d) {
    steady_ms_ += d.count();
    std::vector<std::function<void()>> listeners;
    {
      std::lock_guard lk(mu_);
      listeners = listeners_;
    }
    for (auto& f : listeners) f();
  }
  /// Called after every advance(), on the advancing thread.
  void on_advance(std::function<void()> f) {
    std::lock_guard lk(mu_);
    listeners_.push_back(std::move(f));
  }

 private:
  std::atomic<std::int64_t> steady_ms_{1'000'000};
  std::atomic<std::int64_t> system_ms_;
  std::mutex mu_;
  std::vector<std::function<void()>> listeners_;
};

}  // namespace fleetd::core
