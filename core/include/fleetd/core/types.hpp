// Basic value types shared by every core module: typed indices and integer time.
#pragma once

#include <compare>
#include <cstdint>
#include <functional>
#include <limits>

namespace fleetd::core {

/// Time inside the program is integer milliseconds (DESIGN.md); text shows seconds with three decimals.
using Millis = std::int64_t;
/// "Until the end of the plan": a parked robot keeps its place for ever.
inline constexpr Millis kForever = std::numeric_limits<Millis>::max() / 4;

/// A typed index into one of the World's vectors. Hot paths use these, never names.
template <class Tag>
struct Id {
  static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  std::uint32_t v = kNone;

  constexpr Id() = default;
  constexpr explicit Id(std::uint32_t value) : v(value) {}
  [[nodiscard]] constexpr bool valid() const { return v != kNone; }
  constexpr explicit operator bool() const { return valid(); }
  constexpr auto operator<=>(const Id&) const = default;
};

using PlaceId = Id<struct PlaceTag>;
using RobotId = Id<struct RobotTag>;
using ObjectId = Id<struct ObjectTag>;

/// Milliseconds to move `distance` metres at `speed` metres per second, rounded to the nearest ms.
[[nodiscard]] Millis travel_ms(double distance, double speed);

}  // namespace fleetd::core

template <class Tag>
struct std::hash<fleetd::core::Id<Tag>> {
  std::size_t operator()(fleetd::core::Id<Tag> id) const noexcept { return std::hash<std::uint32_t>{}(id.v); }
};
