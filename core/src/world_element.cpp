#include <fleetd/core/world_element.hpp>

#include <array>
#include <utility>

namespace fleetd::core {

namespace {

constexpr std::array<std::string_view, 4> kPlurals{"places", "connections", "robots", "objects"};

/// Calls f with the array of `kind` in spec (const or not).
template <class Spec, class F>
decltype(auto) with_array(Spec& spec, ElementKind kind, F&& f) {
  switch (kind) {
    case ElementKind::place: return f(spec.places);
    case ElementKind::connection: return f(spec.connections);
    case ElementKind::robot: return f(spec.robots);
    case ElementKind::object: return f(spec.objects);
  }
  return f(spec.places);  // not reached: every kind is named above
}

}  // namespace

std::string_view plural(ElementKind kind) { return kPlurals.at(static_cast<std::size_t>(kind)); }

std::optional<ElementKind> element_kind_from_plural(std::string_view name) {
  for (std::size_t i = 0; i < kPlurals.size(); ++i)
    if (kPlurals[i] == name) return static_cast<ElementKind>(i);
  return std::nullopt;
}

std::string name_of(const WorldElement& e) {
  if (const auto* c = std::get_if<ConnectionSpec>(&e)) return c->from + "/" + c->to;
  return std::visit(
      [](const auto& x) -> std::string {
        if constexpr (requires { x.name; })
          return x.name;
        else
          return {};
      },
      e);
}

std::optional<std::size_t> find_element(const WorldSpec& spec, ElementKind kind, std::string_view name) {
  if (kind == ElementKind::connection) {
    const auto slash = name.find('/');
    if (slash == std::string_view::npos) return std::nullopt;
    const auto from = name.substr(0, slash), to = name.substr(slash + 1);
    for (std::size_t i = 0; i < spec.connections.size(); ++i) {
      const auto& c = spec.connections[i];
      if ((c.from == from && c.to == to) || (c.from == to && c.to == from)) return i;
    }
    return std::nullopt;
  }
  auto by_name = [&](const auto& v) -> std::optional<std::size_t> {
    for (std::size_t i = 0; i < v.size(); ++i)
      if (v[i].name == name) return i;
    return std::nullopt;
  };
  if (kind == ElementKind::place) return by_name(spec.places);
  if (kind == ElementKind::robot) return by_name(spec.robots);
  return by_name(spec.objects);
}

WorldElement element_at(const WorldSpec& spec, ElementKind kind, std::size_t i) {
  return with_array(spec, kind, [&](const auto& v) { return WorldElement(v.at(i)); });
}

void add_element(WorldSpec& spec, WorldElement e) {
  std::visit(
      [&](auto&& x) {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_same_v<T, PlaceSpec>) spec.places.push_back(std::forward<decltype(x)>(x));
        if constexpr (std::is_same_v<T, ConnectionSpec>) spec.connections.push_back(std::forward<decltype(x)>(x));
        if constexpr (std::is_same_v<T, RobotSpec>) spec.robots.push_back(std::forward<decltype(x)>(x));
        if constexpr (std::is_same_v<T, ObjectSpec>) spec.objects.push_back(std::forward<decltype(x)>(x));
      },
      std::move(e));
}

void set_element(WorldSpec& spec, std::size_t i, WorldElement e) {
  std::visit(
      [&](auto&& x) {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_same_v<T, PlaceSpec>) spec.places.at(i) = std::forward<decltype(x)>(x);
        if constexpr (std::is_same_v<T, ConnectionSpec>) spec.connections.at(i) = std::forward<decltype(x)>(x);
        if constexpr (std::is_same_v<T, RobotSpec>) spec.robots.at(i) = std::forward<decltype(x)>(x);
        if constexpr (std::is_same_v<T, ObjectSpec>) spec.objects.at(i) = std::forward<decltype(x)>(x);
      },
      std::move(e));
}

void erase_element(WorldSpec& spec, ElementKind kind, std::size_t i) {
  with_array(spec, kind, [&](auto& v) { v.erase(v.begin() + static_cast<std::ptrdiff_t>(i)); });
}

WorldSpec elements_of(const WorldSpec& spec, ElementKind kind) {
  WorldSpec out;
  out.name = spec.name;
  switch (kind) {
    case ElementKind::place: out.places = spec.places; break;
    case ElementKind::connection: out.connections = spec.connections; break;
    case ElementKind::robot: out.robots = spec.robots; break;
    case ElementKind::object: out.objects = spec.objects; break;
  }
  return out;
}

}  // namespace fleetd::core
