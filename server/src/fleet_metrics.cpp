#include "fleet_metrics.hpp"

namespace fleetd::server {

FleetMetrics::FleetMetrics(api::Metrics& m) : m_(m) {
  using K = api::Metrics::Kind;
  m.describe("fleetd_planning_seconds", K::histogram, "Planning time by stage",
             {0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30});
  m.describe("fleetd_actions_total", K::counter, "Actions released, completed, failed");
  m.describe("fleetd_missions_total", K::counter, "Mission status changes");
  m.describe("fleetd_planning_rounds_total", K::counter, "Planning rounds by outcome");
  m.describe("fleetd_robot_messages_total", K::counter, "Messages received from robots");
  m.describe(
      "fleetd_robot_message_seconds", K::histogram,
      "Handling time of a robot message on the kernel, from its arrival to its unit of work committed",
      {25e-6, 50e-6, 100e-6, 250e-6, 500e-6, 1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 7.5e-3, 10e-3, 25e-3, 50e-3, 0.1, 0.25, 1});
  m.describe("fleetd_replans_total", K::counter,
             "Re-plans by scope (group, fleet: the policy; drain: the whole fleet after the plan drained)");
  m.gauge_fn("fleetd_planning_queue_depth", "Missions queued for the next planning round",
             [this] { return queue_depth.load(); });
  m.gauge_fn("fleetd_robots_connected", "Robots with an open session", [this] { return robots_connected.load(); });
  m.gauge_fn("fleetd_operators_connected", "Operator event streams", [this] { return operators_connected.load(); });
  m.describe("fleetd_build_info", K::gauge, "Always 1; the labels say which fleetd this is");
  m.set("fleetd_build_info",
        {{"version", FLEETD_VERSION}, {"build_type", FLEETD_BUILD_TYPE}, {"compiler", __VERSION__}}, 1);
  m.describe("fleetd_missions", K::gauge,
             "Missions by status now (queued, planning, planned, executing, completed, failed, cancelled)");
  m.describe("fleetd_robots", K::gauge, "Robots of the world by status now (idle, busy, paused, lost, out_of_service)");
  robot_messages_ = m.series("fleetd_robot_messages_total", K::counter, {});
  robot_message_seconds_ = m.series("fleetd_robot_message_seconds", K::histogram, {});
}

void FleetMetrics::mission_status(std::string_view status, double n) {
  m_.add("fleetd_missions_total", {{"status", std::string(status)}}, n);
}
void FleetMetrics::action(std::string_view event) { m_.add("fleetd_actions_total", {{"event", std::string(event)}}); }
void FleetMetrics::replan(std::string_view scope) { m_.add("fleetd_replans_total", {{"scope", std::string(scope)}}); }
void FleetMetrics::round(std::string_view outcome) {
  m_.add("fleetd_planning_rounds_total", {{"outcome", std::string(outcome)}});
}
void FleetMetrics::planning_seconds(std::string_view stage, double seconds) {
  m_.observe("fleetd_planning_seconds", {{"stage", std::string(stage)}}, seconds);
}
void FleetMetrics::robot_message(double seconds) {
  robot_messages_.add();
  robot_message_seconds_.observe(seconds);
}

namespace {
void set_changed(api::Metrics& m, const std::string& family,
                 const std::map<std::string, std::int64_t, std::less<>>& counts,
                 std::map<std::string, std::int64_t, std::less<>>& shown) {
  for (auto& [status, n] : shown)  // a status no longer counted reads 0 (the series stays)
    if (!counts.count(status) && n != 0) {
      n = 0;
      m.set(family, {{"status", status}}, 0);
    }
  for (const auto& [status, n] : counts) {
    auto [it, fresh] = shown.try_emplace(status, n);
    if (!fresh && it->second == n) continue;
    it->second = n;
    m.set(family, {{"status", status}}, static_cast<double>(n));
  }
}
}  // namespace

void FleetMetrics::missions_by_status(const std::map<std::string, std::int64_t, std::less<>>& counts) {
  set_changed(m_, "fleetd_missions", counts, missions_set_);
}
void FleetMetrics::robots_by_status(const std::map<std::string, std::int64_t, std::less<>>& counts) {
  set_changed(m_, "fleetd_robots", counts, robots_set_);
}

}  // namespace fleetd::server
