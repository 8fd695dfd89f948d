// A robot frame: parsed, or a ProtocolError; a failure report is then checked against a small plan and map
// (report_checks.hpp). Nothing else may escape.
#include <fleetd/api/robot_protocol.hpp>
#include <fleetd/json/world_json.hpp>
#include <fleetd/server/report_checks.hpp>

#include <cstdint>
#include <string_view>

namespace {

struct Fixture {
  fleetd::core::World world{fleetd::json::world_from_json(R"({"name": "f", "places": [
    {"name": "A", "type": "area"}, {"name": "a1", "type": "corridor", "inside": "A"},
    {"name": "a2", "type": "corridor", "inside": "A"}, {"name": "a3", "type": "corridor", "inside": "A"}],
    "connections": [{"from": "a1", "to": "a2", "distance": 1}, {"from": "a2", "to": "a3", "distance": 1}],
    "robots": [{"name": "robot1", "place": "a1"}, {"name": "robot2", "place": "a3"}]})")};
  std::vector<fleetd::core::Action> actions;
  std::vector<fleetd::server::ActionState> states;
  Fixture() {
    fleetd::core::Action a;
    a.robot = *world.find_robot("robot1");
    a.from = *world.find_place("a1");
    a.place = *world.find_place("a2");
    a.duration = 1000;
    actions = {a};
    states = {fleetd::server::ActionState::started};
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const Fixture fx;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    auto m = fleetd::api::robot::parse(text);
    (void)fleetd::api::robot::type_name(m);
    if (auto* f = std::get_if<fleetd::api::robot::ActionFailed>(&m))
      (void)fleetd::server::check_failure_report(fx.world, fx.actions, fx.states, 0, fx.world.spec(), *f);
    (void)fleetd::api::robot::error("bad_field", std::string(text.substr(0, 64)), "x");  // echoing input never throws
  } catch (const fleetd::api::robot::ProtocolError&) {}
  return 0;
}
