// One element of a WorldSpec -- a place, connection, robot or object -- as a value, with the lookups and
// edits the world's REST resources make of them. A connection is named "from/to" and found either way round.
#pragma once

#include <fleetd/core/world.hpp>

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <variant>

namespace fleetd::core {

/// The kinds of element, in WorldElement's order.
enum class ElementKind { place, connection, robot, object };
using WorldElement = std::variant<PlaceSpec, ConnectionSpec, RobotSpec, ObjectSpec>;

/// "places", "connections", "robots", "objects": the WorldSpec array (and REST collection) of the kind.
[[nodiscard]] std::string_view plural(ElementKind kind);
[[nodiscard]] std::optional<ElementKind> element_kind_from_plural(std::string_view name);

[[nodiscard]] inline ElementKind kind_of(const WorldElement& e) { return static_cast<ElementKind>(e.index()); }
/// The element's name; "from/to" for a connection.
[[nodiscard]] std::string name_of(const WorldElement& e);

/// Where the element `name` of `kind` is in its array, or nullopt.
[[nodiscard]] std::optional<std::size_t> find_element(const WorldSpec& spec, ElementKind kind, std::string_view name);
[[nodiscard]] WorldElement element_at(const WorldSpec& spec, ElementKind kind, std::size_t i);
/// Appends `e` to its array.
void add_element(WorldSpec& spec, WorldElement e);
/// Puts `e` at index i of its array.
void set_element(WorldSpec& spec, std::size_t i, WorldElement e);
void erase_element(WorldSpec& spec, ElementKind kind, std::size_t i);
/// A spec with the name of `spec` and only the elements of `kind`.
[[nodiscard]] WorldSpec elements_of(const WorldSpec& spec, ElementKind kind);

}  // namespace fleetd::core
