#include <fleetd/core/world.hpp>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <set>
#include <unordered_set>

namespace fleetd::core {

Millis travel_ms(double distance, double speed) { return static_cast<Millis>(std::llround(distance / speed * 1000.0)); }

std::string_view to_string(RobotStatus s) {
  switch (s) {
    case RobotStatus::idle: return "idle";
    case RobotStatus::busy: return "busy";
    case RobotStatus::paused: return "paused";
    case RobotStatus::out_of_service: return "out_of_service";
    case RobotStatus::lost: return "lost";
  }
  return "idle";
}

std::optional<RobotStatus> robot_status_from_string(std::string_view s) {
  for (auto st :
       {RobotStatus::idle, RobotStatus::busy, RobotStatus::paused, RobotStatus::out_of_service, RobotStatus::lost})
    if (to_string(st) == s) return st;
  return std::nullopt;
}

namespace {

[[noreturn]] void fail(const std::string& element, const std::string& rule, const std::string& message) {
  throw WorldError(element, rule, element + ": " + message + " [" + rule + "]");
}

bool finite_positive(double v) { return std::isfinite(v) && v > 0; }

}  // namespace

/// site_memo()'s values. Bounded only by what the planners put in (a few tables per site).
struct World::SiteMemo {
  std::mutex mutex;
  std::unordered_map<std::string, std::shared_ptr<const void>> values;
};

std::shared_ptr<const void> World::memo_find(const std::string& key) const {
  auto& m = *topo_->memo_;
  const std::lock_guard lock(m.mutex);
  auto it = m.values.find(key);
  return it == m.values.end() ? nullptr : it->second;
}

std::shared_ptr<const void> World::memo_put(const std::string& key, const std::shared_ptr<const void>& value) const {
  auto& m = *topo_->memo_;
  const std::lock_guard lock(m.mutex);
  return m.values.try_emplace(key, value).first->second;
}

World::World(WorldSpec spec) : spec_(std::move(spec)) {
  auto t = std::make_shared<Topology>();
  t->memo_ = std::make_shared<SiteMemo>();
  build_topology(*t);
  topo_ = std::move(t);
  place_state();
}

namespace {
/// Do two specs describe the same site, robots and objects, whatever their state?
bool same_site(const WorldSpec& a, const WorldSpec& b) {
  if (a.places != b.places || a.connections != b.connections || a.robots.size() != b.robots.size() ||
      a.objects.size() != b.objects.size())
    return false;
  for (std::size_t r = 0; r < a.robots.size(); ++r) {
    const auto& x = a.robots[r];
    const auto& y = b.robots[r];
    if (x.name != y.name || x.speed != y.speed || x.can_go_through != y.can_go_through || x.can_use != y.can_use ||
        !(x.times == y.times))
      return false;
  }
  for (std::size_t o = 0; o < a.objects.size(); ++o)
    if (a.objects[o].name != b.objects[o].name || a.objects[o].cls != b.objects[o].cls) return false;
  return true;
}
}  // namespace

World::World(const World& base, WorldSpec spec) : spec_(std::move(spec)) {
  if (same_site(base.spec_, spec_)) {
    topo_ = base.topo_;
  } else {
    auto t = std::make_shared<Topology>();
    t->memo_ = std::make_shared<SiteMemo>();
    build_topology(*t);
    topo_ = std::move(t);
  }
  place_state();
}

void World::build_topology(Topology& T) {
  auto& place_index_ = T.place_index_;
  auto& robot_index_ = T.robot_index_;
  auto& object_index_ = T.object_index_;
  auto& stem_of_ = T.stem_of_;
  auto& stems_ = T.stems_;
  auto& leaves_ = T.leaves_;
  auto& leaves_in_ = T.leaves_in_;
  auto& adjacency_ = T.adjacency_;
  auto& stem_adjacency_ = T.stem_adjacency_;
  auto& can_enter_ = T.can_enter_;
  auto& open_to_all_ = T.open_to_all_;
  auto& object_class_ = T.object_class_;
  auto& can_use_class_ = T.can_use_class_;
  auto& can_use_named_ = T.can_use_named_;
  // ---- ids: one namespace for places, robots and objects (PDDL objects share one, too)
  std::unordered_set<std::string> names;
  auto claim = [&](const std::string& kind, const std::string& name) {
    if (name.empty()) fail(kind + " #" + std::to_string(names.size()), "missing_id", "has no name");
    if (!names.insert(name).second) fail(kind + " " + name, "duplicate_id", "the id '" + name + "' is used twice");
  };
  for (std::uint32_t i = 0; i < spec_.places.size(); ++i) {
    claim("place", spec_.places[i].name);
    place_index_.emplace(spec_.places[i].name, i);
  }
  for (std::uint32_t i = 0; i < spec_.robots.size(); ++i) {
    claim("robot", spec_.robots[i].name);
    robot_index_.emplace(spec_.robots[i].name, i);
  }
  for (std::uint32_t i = 0; i < spec_.objects.size(); ++i) {
    claim("object", spec_.objects[i].name);
    object_index_.emplace(spec_.objects[i].name, i);
  }

  // ---- hierarchy: isInsideOf points from a leaf to a stem; stems are inside nothing
  const auto n = spec_.places.size();
  stem_of_.assign(n, PlaceId{});
  leaves_in_.assign(n, {});
  for (std::uint32_t i = 0; i < n; ++i) {
    const auto& p = spec_.places[i];
    const std::string el = "place " + p.name;
    if (!std::isfinite(p.position.x) || !std::isfinite(p.position.y))
      fail(el, "bad_position", "position is not finite");
    if (p.inside.empty()) {
      stem_of_[i] = PlaceId{i};
      continue;
    }
    if (p.inside == p.name) fail(el, "inside_itself", "is inside itself");
    auto it = place_index_.find(p.inside);
    if (it == place_index_.end()) fail(el, "unknown_reference", "is inside unknown place '" + p.inside + "'");
    if (!spec_.places[it->second].inside.empty())
      fail(el, "nested_too_deep",
           "is inside '" + p.inside + "', which is itself inside '" + spec_.places[it->second].inside +
               "' (places have two levels: leaf inside stem)");
    stem_of_[i] = PlaceId{it->second};
  }
  for (std::uint32_t i = 0; i < n; ++i) {
    if (stem_of_[i].v == i) {
      stems_.push_back(PlaceId{i});
    } else {
      leaves_.push_back(PlaceId{i});
      leaves_in_[stem_of_[i].v].push_back(PlaceId{i});
    }
  }

  // ---- connections between leaves
  adjacency_.assign(n, {});
  std::set<std::pair<std::uint32_t, std::uint32_t>> seen;
  for (std::uint32_t c = 0; c < spec_.connections.size(); ++c) {
    const auto& cs = spec_.connections[c];
    const std::string el = "connection " + cs.from + "-" + cs.to;
    auto a = place_index_.find(cs.from), b = place_index_.find(cs.to);
    if (a == place_index_.end()) fail(el, "unknown_reference", "unknown place '" + cs.from + "'");
    if (b == place_index_.end()) fail(el, "unknown_reference", "unknown place '" + cs.to + "'");
    if (a->second == b->second) fail(el, "self_connection", "connects a place to itself");
    if (!finite_positive(cs.distance))
      fail(el, "bad_distance", "distance must be a positive number of metres, got " + std::to_string(cs.distance));
    if (stem_of_[a->second].v == a->second || stem_of_[b->second].v == b->second)
      fail(el, "connection_to_stem", "connections join leaf places; stems are connected through their leaves");
    auto key = std::minmax(a->second, b->second);
    if (!seen.insert(key).second) fail(el, "duplicate_connection", "the two places are already connected");
    const auto& pa = spec_.places[a->second];
    const auto& pb = spec_.places[b->second];
    if (cs.blocked || pa.blocked || pb.blocked) continue;
    adjacency_[a->second].push_back({PlaceId{b->second}, cs.distance, c});
    adjacency_[b->second].push_back({PlaceId{a->second}, cs.distance, c});
  }
  for (auto& adj : adjacency_)
    std::sort(adj.begin(), adj.end(), [](const Neighbour& x, const Neighbour& y) { return x.place < y.place; });

  // ---- the stem graph: stems connected where their leaves are; distance between stem centres
  std::vector<Position> centre(n);
  for (auto s : stems_) {
    const auto& ls = leaves_in_[s.v];
    if (ls.empty()) {
      centre[s.v] = spec_.places[s.v].position;
      continue;
    }
    Position c{};
    for (auto l : ls) {
      c.x += spec_.places[l.v].position.x;
      c.y += spec_.places[l.v].position.y;
    }
    c.x /= static_cast<double>(ls.size());
    c.y /= static_cast<double>(ls.size());
    centre[s.v] = c;
  }
  stem_adjacency_.assign(n, {});
  for (auto s : stems_) {
    std::vector<Neighbour> out;
    for (auto l : leaves_in_[s.v])
      for (const auto& nb : adjacency_[l.v]) {
        auto t = stem_of_[nb.place.v];
        if (t == s) continue;
        double d = std::hypot(centre[s.v].x - centre[t.v].x, centre[s.v].y - centre[t.v].y);
        if (!(d > 0)) d = nb.distance;
        auto it = std::find_if(out.begin(), out.end(), [&](const Neighbour& x) { return x.place == t; });
        if (it == out.end()) out.push_back({t, d, nb.connection});
      }
    std::sort(out.begin(), out.end(), [](const Neighbour& x, const Neighbour& y) { return x.place < y.place; });
    stem_adjacency_[s.v] = std::move(out);
  }

  // ---- robots: abilities
  std::unordered_set<std::string> place_types;
  for (const auto& p : spec_.places) place_types.insert(p.type);
  can_enter_.assign(spec_.robots.size(), std::vector<char>(n, 0));
  for (std::uint32_t r = 0; r < spec_.robots.size(); ++r) {
    const auto& rs = spec_.robots[r];
    const std::string el = "robot " + rs.name;
    if (!finite_positive(rs.speed)) fail(el, "bad_speed", "speed must be a positive number of metres per second");
    for (Millis t : {rs.times.pick_up, rs.times.drop_off, rs.times.take, rs.times.give, rs.times.meet})
      if (t < 0) fail(el, "bad_duration", "action times must not be negative");
    for (const auto& g : rs.can_go_through)
      if (!place_index_.count(g) && !place_types.count(g))
        fail(el, "unknown_reference", "can_go_through names '" + g + "', which is neither a place nor a place type");
    auto allowed = [&](std::uint32_t p) {
      if (rs.can_go_through.empty()) return true;
      const auto& ps = spec_.places[p];
      const auto& st = spec_.places[stem_of_[p].v];
      for (const auto& g : rs.can_go_through)
        if (g == ps.name || g == ps.type || g == st.name || g == st.type) return true;
      return false;
    };
    for (std::uint32_t p = 0; p < n; ++p) {
      bool ok = allowed(p);
      const auto& req = spec_.places[p].requires_class;
      if (ok && !req.empty()) ok = std::find(rs.can_use.begin(), rs.can_use.end(), req) != rs.can_use.end();
      can_enter_[r][p] = ok ? 1 : 0;
    }
  }

  open_to_all_.assign(n, 1);
  for (const auto& row : can_enter_)
    for (std::uint32_t p = 0; p < n; ++p) open_to_all_[p] = open_to_all_[p] && row[p];

  // ---- canUse, indexed
  std::unordered_map<std::string, std::uint32_t> classes;
  object_class_.resize(spec_.objects.size());
  for (std::uint32_t o = 0; o < spec_.objects.size(); ++o)
    object_class_[o] = classes.emplace(spec_.objects[o].cls, static_cast<std::uint32_t>(classes.size())).first->second;
  can_use_class_.assign(spec_.robots.size(), std::vector<char>(classes.size(), 0));
  can_use_named_.assign(spec_.robots.size(), {});
  for (std::uint32_t r = 0; r < spec_.robots.size(); ++r)
    for (const auto& u : spec_.robots[r].can_use) {
      if (auto c = classes.find(u); c != classes.end()) can_use_class_[r][c->second] = 1;
      if (auto o = object_index_.find(u); o != object_index_.end()) can_use_named_[r].push_back(o->second);
    }
  for (auto& v : can_use_named_) {
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
  }
  (void)robot_index_;
  (void)object_index_;
}

void World::place_state() {
  const auto& T = *topo_;
  const auto& place_index_ = T.place_index_;
  const auto& robot_index_ = T.robot_index_;
  const auto& stem_of_ = T.stem_of_;
  const auto& leaves_in_ = T.leaves_in_;
  const auto& can_enter_ = T.can_enter_;
  // ---- robots: where they start
  robot_place_.assign(spec_.robots.size(), PlaceId{});
  std::unordered_map<std::uint32_t, std::string> occupied;
  for (std::uint32_t r = 0; r < spec_.robots.size(); ++r) {
    const auto& rs = spec_.robots[r];
    const std::string el = "robot " + rs.name;
    auto it = place_index_.find(rs.place);
    if (it == place_index_.end()) fail(el, "unknown_reference", "starts in unknown place '" + rs.place + "'");
    if (stem_of_[it->second].v == it->second && !leaves_in_[it->second].empty())
      fail(el, "robot_in_stem", "starts in stem place '" + rs.place + "'; robots stand in leaf places");
    if (!can_enter_[r][it->second])
      fail(el, "cannot_go_through", "starts in '" + rs.place + "', a place it cannot go through");
    if (auto [o, fresh] = occupied.emplace(it->second, rs.name); !fresh)
      fail(el, "place_occupied", "starts in '" + rs.place + "', which robot " + o->second + " occupies");
    robot_place_[r] = PlaceId{it->second};
  }

  // ---- objects: inside a place, or used by a robot; used from leaf places
  use_places_.assign(spec_.objects.size(), {});
  for (std::uint32_t o = 0; o < spec_.objects.size(); ++o) {
    const auto& os = spec_.objects[o];
    const std::string el = "object " + os.name;
    if (os.place.empty() == os.used_by.empty())
      fail(el, "object_location", "must be either inside a place or used by a robot, not both or neither");
    if (!os.place.empty() && !place_index_.count(os.place))
      fail(el, "unknown_reference", "is inside unknown place '" + os.place + "'");
    if (!os.used_by.empty() && !robot_index_.count(os.used_by))
      fail(el, "unknown_reference", "is used by unknown robot '" + os.used_by + "'");
    for (const auto& u : os.used_from) {
      auto it = place_index_.find(u);
      if (it == place_index_.end()) fail(el, "unknown_reference", "is used from unknown place '" + u + "'");
      if (stem_of_[it->second].v == it->second)
        fail(el, "used_from_stem", "is used from stem place '" + u + "'; objects are used from leaf places");
      use_places_[o].push_back(PlaceId{it->second});
    }
    if (use_places_[o].empty() && !os.place.empty()) {
      auto p = place_index_.at(os.place);
      if (stem_of_[p].v == p && !leaves_in_[p].empty())
        fail(el, "object_in_stem", "is inside stem place '" + os.place + "' and names no used_from leaves");
      use_places_[o].push_back(PlaceId{p});
    }
  }
}

std::optional<PlaceId> World::find_place(std::string_view name) const {
  auto it = topo_->place_index_.find(std::string(name));
  if (it == topo_->place_index_.end()) return std::nullopt;
  return PlaceId{it->second};
}
std::optional<RobotId> World::find_robot(std::string_view name) const {
  auto it = topo_->robot_index_.find(std::string(name));
  if (it == topo_->robot_index_.end()) return std::nullopt;
  return RobotId{it->second};
}
std::optional<ObjectId> World::find_object(std::string_view name) const {
  auto it = topo_->object_index_.find(std::string(name));
  if (it == topo_->object_index_.end()) return std::nullopt;
  return ObjectId{it->second};
}

std::optional<double> World::distance(PlaceId a, PlaceId b) const {
  for (const auto& nb : topo_->adjacency_[a.v])
    if (nb.place == b) return nb.distance;
  return std::nullopt;
}

std::vector<PlaceId> World::submap(const std::vector<PlaceId>& stems) const {
  std::vector<PlaceId> out;
  for (auto s : stems)
    for (auto l : topo_->leaves_in_[s.v]) out.push_back(l);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

bool World::can_use(RobotId r, ObjectId o) const {
  if (topo_->can_use_class_[r.v][topo_->object_class_[o.v]]) return true;
  const auto& named = topo_->can_use_named_[r.v];
  return std::binary_search(named.begin(), named.end(), o.v);
}

bool World::can_use_class(RobotId r, std::string_view cls) const {
  const auto& cu = spec_.robots[r.v].can_use;
  return std::find(cu.begin(), cu.end(), cls) != cu.end();
}

bool World::robot_available(RobotId r) const {
  auto s = spec_.robots[r.v].status;
  return s == RobotStatus::idle || s == RobotStatus::busy;
}

std::optional<PlaceId> World::object_place(ObjectId o) const {
  const auto& os = spec_.objects[o.v];
  if (os.place.empty()) return std::nullopt;
  return find_place(os.place);
}

std::optional<RobotId> World::object_holder(ObjectId o) const {
  const auto& os = spec_.objects[o.v];
  if (os.used_by.empty()) return std::nullopt;
  return find_robot(os.used_by);
}

std::vector<ObjectId> World::objects_of_class(std::string_view cls) const {
  std::vector<ObjectId> out;
  for (std::uint32_t o = 0; o < spec_.objects.size(); ++o)
    if (spec_.objects[o].cls == cls) out.push_back(ObjectId{o});
  return out;
}

WorldCounts counts(const World& w) {
  return {w.place_count(),        w.stems().size(), w.leaves().size(),
          w.connections().size(), w.robot_count(),  w.object_count()};
}

}  // namespace fleetd::core
