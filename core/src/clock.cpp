#include <fleetd/core/clock.hpp>
#include <fleetd/core/error.hpp>

namespace fleetd::core {

namespace {

class SystemClock final : public Clock {
 public:
  [[nodiscard]] SteadyTime steady_now() const override { return std::chrono::steady_clock::now(); }
  [[nodiscard]] std::int64_t system_ms() const override {
    return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
        .count();
  }
};

}  // namespace

std::string_view to_string(ErrorKind k) {
  switch (k) {
    case ErrorKind::bad_input: return "bad_input";
    case ErrorKind::not_found: return "not_found";
    case ErrorKind::conflict: return "conflict";
    case ErrorKind::unavailable: return "unavailable";
    case ErrorKind::internal: return "internal";
  }
  return "internal";
}

Clock& system_clock() {
  static SystemClock clock;
  return clock;
}

}  // namespace fleetd::core
