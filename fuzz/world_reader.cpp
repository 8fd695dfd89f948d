// The world reader: any bytes are a world or a JsonError; a world read back from its own text is the same.
#include <fleetd/json/error.hpp>
#include <fleetd/json/world_json.hpp>

#include <cstdint>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    auto spec = fleetd::json::world_from_json(text);
    auto again = fleetd::json::world_from_json(fleetd::json::world_to_json(spec));
    if (fleetd::json::world_to_json(again) != fleetd::json::world_to_json(spec)) std::abort();  // not a round trip
  } catch (const fleetd::json::JsonError&) {}
  return 0;
}
