// Mission progress: every change of a mission's status goes through here, so it is stored, announced and
// counted the same way wherever it happens (intake, planning, execution, re-planning).
#pragma once

#include "events.hpp"
#include "fleet_metrics.hpp"

#include <fleetd/storage/store.hpp>

#include <cstdint>
#include <map>
#include <string>
#include <string_view>

namespace fleetd::server {

/// The mission statuses (docs/rest-api.md, "Statuses").
namespace status {
inline constexpr std::string_view queued = "queued", planning = "planning", planned = "planned",
                                  executing = "executing", completed = "completed", failed = "failed",
                                  cancelled = "cancelled";
}  // namespace status

[[nodiscard]] inline bool is_terminal(std::string_view s) {
  return s == status::completed || s == status::failed || s == status::cancelled;
}

class MissionLedger {
 public:
  MissionLedger(storage::Store& store, EventBus& bus, FleetMetrics& metrics)
      : store_(store), bus_(bus), metrics_(metrics) {}

  void set(const std::string& id, std::string_view status, const std::string& reason = {});
  /// The status as last set here, else as stored ("" for an unknown mission).
  [[nodiscard]] std::string status(const std::string& id);
  /// Remembers a status without changing it (a plan resumed at start-up, a mission stored by the intake).
  void remember(const std::string& id, std::string status) { cache_[id] = std::move(status); }
  void forget(const std::string& id) { cache_.erase(id); }

  // ---- missions by status now (the gauges)
  /// Counts the stored missions by status (start-up, once the statuses are what they will be).
  void load_counts();
  /// A mission the intake stored: queued, and counted so.
  void added(const std::string& id);
  /// Corrects a count by hand (a mission cancelled between its commit and added(): its cancel un-counted
  /// a queued status that was never counted).
  void adjust(std::string_view status, std::int64_t n) {
    counts_[std::string(status)] += n;
    ++version_;
  }
  [[nodiscard]] const std::map<std::string, std::int64_t, std::less<>>& counts() const { return counts_; }
  /// Changes whenever a count may have changed.
  [[nodiscard]] std::uint64_t version() const { return version_; }

 private:
  storage::Store& store_;
  EventBus& bus_;
  FleetMetrics& metrics_;
  std::map<std::string, std::string, std::less<>> cache_;
  std::map<std::string, std::int64_t, std::less<>> counts_;
  std::uint64_t version_ = 0;
};

}  // namespace fleetd::server
