// The semantic map of a site (the paper's TOSM-based database, Section 3.1): places in a two-level
// hierarchy (leaf `isInsideOf` stem, `isStemPlace` derived), `isConnectedTo` with distances, robots with
// `canGoThrough` / `canUse`, objects that are `isInsideOf` a place or `isUsedBy` a robot.
//
// Two layers: `WorldSpec` is the plain, name-based description (what files, JSON and SQLite hold);
// `World` is built from a spec, validated, and indexed by typed ids for the planners. A World is an
// immutable value: a change of state makes a new spec and a new World (cheap at site sizes).
#pragma once

#include <fleetd/core/types.hpp>

#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace fleetd::core {

struct Position {
  double x = 0;
  double y = 0;
  bool operator==(const Position&) const = default;
};

struct PlaceSpec {
  std::string name;  // unique id, e.g. "corridor3405"
  std::string type;  // corridor, room, elevator, crosswalk, door, charging_spot, area, ...
  Position position;
  std::string inside;          // isInsideOf: the stem place this leaf is in; empty for a stem place
  std::string requires_class;  // a robot must `canUse` this object class to enter (elevator, door); empty = none
  bool blocked = false;        // operators or re-planning closed it
  bool operator==(const PlaceSpec&) const = default;
};

struct ConnectionSpec {
  std::string from;
  std::string to;
  double distance = 0;  // metres, > 0; connections are traversable both ways
  bool blocked = false;
  bool operator==(const ConnectionSpec&) const = default;
};

/// Durations of the fixed-time actions a robot performs (the paper's pickup-time, take-time, ...).
struct ActionTimes {
  Millis pick_up = 10'000;
  Millis drop_off = 10'000;
  Millis take = 0;      // coarse level
  Millis give = 0;      // coarse level
  Millis meet = 5'000;  // guidance: greet the person before leading
  bool operator==(const ActionTimes&) const = default;
};

enum class RobotStatus { idle, busy, paused, out_of_service, lost };
[[nodiscard]] std::string_view to_string(RobotStatus s);
[[nodiscard]] std::optional<RobotStatus> robot_status_from_string(std::string_view s);

struct RobotSpec {
  std::string name;
  double speed = 1.0;                       // metres per second, > 0
  std::vector<std::string> can_go_through;  // place names or place types; empty = every place
  std::vector<std::string> can_use;         // object classes (box, charger, elevator, ...) or object names
  ActionTimes times;
  std::string place;  // current place (a leaf place)
  RobotStatus status = RobotStatus::idle;
  bool operator==(const RobotSpec&) const = default;
};

struct ObjectSpec {
  std::string name;
  std::string cls;                     // box, charger, elevator, door, ...
  std::string place;                   // isInsideOf: where it is; empty while a robot holds it
  std::string used_by;                 // isUsedBy: the robot holding it (portable objects)
  std::vector<std::string> used_from;  // leaf places a robot can use it from; empty = its own place
  bool operator==(const ObjectSpec&) const = default;
};

struct WorldSpec {
  std::string name;
  std::vector<PlaceSpec> places;
  std::vector<ConnectionSpec> connections;
  std::vector<RobotSpec> robots;
  std::vector<ObjectSpec> objects;
  bool operator==(const WorldSpec&) const = default;
};

/// A world that breaks a rule. `element` names the offending element ("place corridor101",
/// "connection corridor101-corridor103", "robot robot1"), `rule` is a short stable code.
class WorldError : public std::runtime_error {
 public:
  WorldError(std::string element, std::string rule, const std::string& message)
      : std::runtime_error(message), element_(std::move(element)), rule_(std::move(rule)) {}
  [[nodiscard]] const std::string& element() const { return element_; }
  [[nodiscard]] const std::string& rule() const { return rule_; }

 private:
  std::string element_;
  std::string rule_;
};

struct Neighbour {
  PlaceId place;
  double distance;
  std::uint32_t connection;  // index into connections()
};

/// The indexed, validated semantic map. Safe to share between threads once built (it is immutable).
class World {
 public:
  /// Validates and indexes. Throws WorldError naming the element and the rule it breaks.
  explicit World(WorldSpec spec);
  /// The same world in another state: `spec` differs from `base`'s only in where robots are and their status,
  /// and where objects are or who holds them (what executing a plan changes). The indexes, the connectivity
  /// and the abilities are shared with `base` instead of built again (continuous operation builds a world per
  /// arrival); the state is validated as the other constructor does. Any other difference: built in full.
  World(const World& base, WorldSpec spec);

  [[nodiscard]] const WorldSpec& spec() const { return spec_; }
  [[nodiscard]] const std::string& name() const { return spec_.name; }

  // ---- sizes and element access
  [[nodiscard]] std::size_t place_count() const { return spec_.places.size(); }
  [[nodiscard]] std::size_t robot_count() const { return spec_.robots.size(); }
  [[nodiscard]] std::size_t object_count() const { return spec_.objects.size(); }
  [[nodiscard]] const PlaceSpec& place(PlaceId p) const { return spec_.places[p.v]; }
  [[nodiscard]] const RobotSpec& robot(RobotId r) const { return spec_.robots[r.v]; }
  [[nodiscard]] const ObjectSpec& object(ObjectId o) const { return spec_.objects[o.v]; }
  [[nodiscard]] const std::vector<ConnectionSpec>& connections() const { return spec_.connections; }

  // ---- names at the edges
  [[nodiscard]] std::optional<PlaceId> find_place(std::string_view name) const;
  [[nodiscard]] std::optional<RobotId> find_robot(std::string_view name) const;
  [[nodiscard]] std::optional<ObjectId> find_object(std::string_view name) const;

  // ---- hierarchy (isInsideOf / isStemPlace)
  [[nodiscard]] bool is_stem(PlaceId p) const { return topo_->stem_of_[p.v] == p; }
  /// The stem place a place is inside of; a stem is its own stem.
  [[nodiscard]] PlaceId stem_of(PlaceId p) const { return topo_->stem_of_[p.v]; }
  [[nodiscard]] const std::vector<PlaceId>& stems() const { return topo_->stems_; }
  [[nodiscard]] const std::vector<PlaceId>& leaves() const { return topo_->leaves_; }
  [[nodiscard]] const std::vector<PlaceId>& leaves_in(PlaceId stem) const { return topo_->leaves_in_[stem.v]; }

  // ---- connectivity (isConnectedTo). Blocked connections and places are left out of neighbours().
  [[nodiscard]] const std::vector<Neighbour>& neighbours(PlaceId p) const { return topo_->adjacency_[p.v]; }
  /// The stem graph: stems are connected where any of their leaves are; distance between stem positions.
  [[nodiscard]] const std::vector<Neighbour>& stem_neighbours(PlaceId stem) const {
    return topo_->stem_adjacency_[stem.v];
  }
  [[nodiscard]] std::optional<double> distance(PlaceId a, PlaceId b) const;

  /// The on-demand sub-map for fine planning: the leaves inside the chosen stems (sorted by id).
  [[nodiscard]] std::vector<PlaceId> submap(const std::vector<PlaceId>& stems) const;

  // ---- robots' abilities
  /// canGoThrough: may robot r enter place p (by name or type, and the place's required object class)?
  [[nodiscard]] bool can_go_through(RobotId r, PlaceId p) const {
    return topo_->open_to_all_[p.v] != 0 || topo_->can_enter_[r.v][p.v] != 0;
  }
  /// canUse: may robot r use object o (by class or name)?
  [[nodiscard]] bool can_use(RobotId r, ObjectId o) const;
  /// canUse for a class of objects (places that require an elevator, a door, ...).
  [[nodiscard]] bool can_use_class(RobotId r, std::string_view cls) const;
  [[nodiscard]] PlaceId robot_place(RobotId r) const { return robot_place_[r.v]; }
  [[nodiscard]] bool robot_available(RobotId r) const;

  // ---- objects
  [[nodiscard]] std::optional<PlaceId> object_place(ObjectId o) const;
  [[nodiscard]] std::optional<RobotId> object_holder(ObjectId o) const;
  /// Leaf places from which the object is used (picked up, charged at).
  [[nodiscard]] const std::vector<PlaceId>& use_places(ObjectId o) const { return use_places_[o.v]; }
  [[nodiscard]] std::vector<ObjectId> objects_of_class(std::string_view cls) const;

  // ---- values derived from the site alone
  /// A value computed from the site (places, connections, robots' abilities), never from where robots and
  /// objects are, kept as long as the site: every world of it, in any state (World(base, spec)), shares
  /// it. `make` runs on the first call for `key` (or again if two threads ask at once: one result is kept).
  /// The planners keep their ability classes and landmark tables here instead of building them per plan.
  /// Thread-safe. A key names one type: site_memo<T>(key, ...) must always be asked with the same T.
  template <class T, class Make>
  [[nodiscard]] std::shared_ptr<const T> site_memo(const std::string& key, Make&& make) const {
    if (auto v = memo_find(key)) return std::static_pointer_cast<const T>(v);
    std::shared_ptr<const T> made = make();
    return std::static_pointer_cast<const T>(memo_put(key, made));
  }

 private:
  struct SiteMemo;
  [[nodiscard]] std::shared_ptr<const void> memo_find(const std::string& key) const;
  /// Keeps `value` unless another is kept already; returns the one kept.
  [[nodiscard]] std::shared_ptr<const void> memo_put(const std::string& key,
                                                     const std::shared_ptr<const void>& value) const;

  /// What does not change while robots work: indexes, hierarchy, connectivity, abilities. Shared by the
  /// worlds of one site in different states (World(const World&, WorldSpec)).
  struct Topology {
    std::unordered_map<std::string, std::uint32_t> place_index_, robot_index_, object_index_;
    std::vector<PlaceId> stem_of_;
    std::vector<PlaceId> stems_, leaves_;
    std::vector<std::vector<PlaceId>> leaves_in_;
    std::vector<std::vector<Neighbour>> adjacency_, stem_adjacency_;
    std::vector<std::vector<char>> can_enter_;  // [robot][place]
    std::vector<char> open_to_all_;             // [place]: every robot may enter (one row, stays in cache)
    // canUse without string compares (allocation asks it robots x tasks times): object -> its class index,
    // [robot][class index], and per robot the objects its canUse names, sorted
    std::vector<std::uint32_t> object_class_;
    std::vector<std::vector<char>> can_use_class_;
    std::vector<std::vector<std::uint32_t>> can_use_named_;
    std::shared_ptr<SiteMemo> memo_;  // site_memo(): set when the topology is built, shared with it
  };
  void build_topology(Topology& t);
  /// Robots' places and objects' places, checked against the topology.
  void place_state();

  WorldSpec spec_;
  std::shared_ptr<const Topology> topo_;
  std::vector<PlaceId> robot_place_;
  std::vector<std::vector<PlaceId>> use_places_;
};

/// Counts that `fleetctl world check` prints.
struct WorldCounts {
  std::size_t places, stems, leaves, connections, robots, objects;
};
[[nodiscard]] WorldCounts counts(const World& w);

}  // namespace fleetd::core
