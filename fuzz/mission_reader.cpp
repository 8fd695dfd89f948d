// The mission reader: any bytes are missions or a JsonError; missions written and read back are the same.
#include <fleetd/json/error.hpp>
#include <fleetd/json/mission_json.hpp>

#include <cstdint>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    auto missions = fleetd::json::missions_from_json(text);
    const auto written = fleetd::json::missions_to_json(missions);
    if (fleetd::json::missions_to_json(fleetd::json::missions_from_json(std::string_view(written))) != written)
      std::abort();
  } catch (const fleetd::json::JsonError&) {}
  return 0;
}
