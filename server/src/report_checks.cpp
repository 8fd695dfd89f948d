#include <fleetd/server/report_checks.hpp>

#include <algorithm>

namespace fleetd::server {

std::vector<std::string> remaining_route(const core::World& plan_world, const std::vector<core::Action>& actions,
                                         const std::vector<ActionState>& states, std::size_t index) {
  std::vector<std::string> route;
  if (index >= actions.size()) return route;
  auto add = [&](core::PlaceId p) {
    if (!p.valid() || p.v >= plan_world.place_count()) return;
    const auto& name = plan_world.place(p).name;
    if (std::find(route.begin(), route.end(), name) == route.end()) route.push_back(name);
  };
  const auto& failed = actions[index];
  std::vector<std::size_t> mine;
  for (std::size_t j = 0; j < actions.size(); ++j) {
    if (actions[j].robot != failed.robot) continue;
    if (j == index || (j < states.size() && !is_final(states[j]) && actions[j].start >= failed.start))
      mine.push_back(j);
  }
  std::stable_sort(mine.begin(), mine.end(), [&](auto a, auto b) { return actions[a].start < actions[b].start; });
  for (auto j : mine) {
    add(actions[j].from);
    add(actions[j].place);
  }
  return route;
}

namespace {

bool contains(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

std::string route_text(const std::vector<std::string>& route) {
  std::string out;
  for (std::size_t i = 0; i < route.size() && i < 8; ++i) out += (i ? ", " : "") + route[i];
  if (route.size() > 8) out += ", ...";
  return out.empty() ? "(none)" : out;
}

}  // namespace

std::optional<ReportRefusal> check_failure_report(const core::World& plan_world,
                                                  const std::vector<core::Action>& actions,
                                                  const std::vector<ActionState>& states, std::size_t index,
                                                  const core::WorldSpec& world,
                                                  const api::robot::ActionFailed& report) {
  if (report.reason != api::robot::FailureReason::blocked) return std::nullopt;
  const auto route = remaining_route(plan_world, actions, states, index);
  if (!report.connection_from.empty()) {
    const auto& from = report.connection_from;
    const auto& to = report.connection_to;
    const bool exists = std::any_of(world.connections.begin(), world.connections.end(), [&](const auto& c) {
      return (c.from == from && c.to == to) || (c.from == to && c.to == from);
    });
    if (!exists)
      return ReportRefusal{"unknown_connection", "the world has no connection " + from + " - " + to, "connection"};
    if (!contains(route, from) && !contains(route, to))
      return ReportRefusal{
          "not_on_route",
          "connection " + from + " - " + to + " does not touch this robot's route (" + route_text(route) + ")",
          "connection"};
    return std::nullopt;
  }
  const auto& place = report.place;
  if (std::none_of(world.places.begin(), world.places.end(), [&](const auto& p) { return p.name == place; }))
    return ReportRefusal{"unknown_place", "the world has no place '" + place + "'", "place"};
  if (contains(route, place)) return std::nullopt;
  for (const auto& c : world.connections)
    if ((c.from == place && contains(route, c.to)) || (c.to == place && contains(route, c.from))) return std::nullopt;
  return ReportRefusal{
      "not_on_route", "place " + place + " is neither on this robot's route (" + route_text(route) + ") nor next to it",
      "place"};
}

}  // namespace fleetd::server
