// The fleet's metrics: every family registered once, here, with its help text and buckets; the components
// call typed functions instead of naming series. Gauges that /metrics reads on another thread are atomics
// the kernel sets after each unit of work, so a scrape never waits for the kernel.
#pragma once

#include <fleetd/api/metrics.hpp>

#include <atomic>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>

namespace fleetd::server {

class FleetMetrics {
 public:
  explicit FleetMetrics(api::Metrics& m);

  void mission_status(std::string_view status, double n = 1);
  void action(std::string_view event);   // released | completed | failed
  void replan(std::string_view scope);   // group | fleet | drain
  void round(std::string_view outcome);  // started | complete | partial | failed | error | cancelled
  void planning_seconds(std::string_view stage, double seconds);
  void robot_message(double seconds);
  /// The gauges of missions by status and robots by status (kernel thread, after a unit of work that may
  /// have changed them): the series whose value changed are set; a scrape reads only the registry.
  void missions_by_status(const std::map<std::string, std::int64_t, std::less<>>& counts);
  void robots_by_status(const std::map<std::string, std::int64_t, std::less<>>& counts);

  std::atomic<double> queue_depth{0}, robots_connected{0}, operators_connected{0};

  [[nodiscard]] api::Metrics& registry() { return m_; }

 private:
  api::Metrics& m_;
  api::Metrics::SeriesRef robot_messages_, robot_message_seconds_;
  std::map<std::string, std::int64_t, std::less<>> missions_set_, robots_set_;  // what the gauges say now
};

}  // namespace fleetd::server
