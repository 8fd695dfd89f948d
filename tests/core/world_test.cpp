// core::World on the paper's 6 x 6 world (every query), and one test per rule the constructor rejects.
#include <fleetd/core/generators.hpp>
#include <fleetd/core/world.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <atomic>
#include <set>
#include <thread>
#include <vector>

namespace fleetd::core {
namespace {

class PaperWorld : public ::testing::Test {
 protected:
  World w{paper_world()};
  PlaceId place(const std::string& name) const {
    auto p = w.find_place(name);
    EXPECT_TRUE(p.has_value()) << name;
    return p.value_or(PlaceId{});
  }
  std::set<std::string> names(const std::vector<PlaceId>& ps) const {
    std::set<std::string> out;
    for (auto p : ps) out.insert(w.place(p).name);
    return out;
  }
  std::set<std::string> neighbour_names(const std::string& name) const {
    std::set<std::string> out;
    for (const auto& nb : w.neighbours(place(name))) out.insert(w.place(nb.place).name);
    return out;
  }
};

TEST_F(PaperWorld, Counts) {
  const auto c = counts(w);
  EXPECT_EQ(c.places, 216u);
  EXPECT_EQ(c.stems, 36u);
  EXPECT_EQ(c.leaves, 180u);
  // 4 arm-centre links per area, 6 rows x 5 east-west links, 5 x 6 north-south links
  EXPECT_EQ(c.connections, 36u * 4 + 30 + 30);
  EXPECT_EQ(c.robots, 3u);
  EXPECT_EQ(c.objects, 5u);
  EXPECT_EQ(w.name(), "paper-6x6");
}

TEST_F(PaperWorld, StemOfAndLeavesIn) {
  EXPECT_EQ(w.stem_of(place("corridor3405")), place("area34"));
  EXPECT_EQ(w.stem_of(place("corridor403")), place("area4"));
  EXPECT_EQ(w.stem_of(place("area7")), place("area7"));
  EXPECT_TRUE(w.is_stem(place("area36")));
  EXPECT_FALSE(w.is_stem(place("corridor3601")));
  EXPECT_EQ(names(w.leaves_in(place("area12"))),
            (std::set<std::string>{"corridor1201", "corridor1202", "corridor1203", "corridor1204", "corridor1205"}));
  for (auto s : w.stems()) EXPECT_EQ(w.leaves_in(s).size(), 5u) << w.place(s).name;
  for (auto l : w.leaves()) EXPECT_FALSE(w.is_stem(l));
}

TEST_F(PaperWorld, StemNeighboursCornerEdgeInner) {
  auto stem_names = [&](const std::string& s) {
    std::set<std::string> out;
    for (const auto& nb : w.stem_neighbours(place(s))) out.insert(w.place(nb.place).name);
    return out;
  };
  EXPECT_EQ(stem_names("area1"), (std::set<std::string>{"area2", "area7"}));
  EXPECT_EQ(stem_names("area6"), (std::set<std::string>{"area5", "area12"}));
  EXPECT_EQ(stem_names("area36"), (std::set<std::string>{"area35", "area30"}));
  EXPECT_EQ(stem_names("area3"), (std::set<std::string>{"area2", "area4", "area9"}));
  EXPECT_EQ(stem_names("area13"), (std::set<std::string>{"area7", "area19", "area14"}));
  EXPECT_EQ(stem_names("area8"), (std::set<std::string>{"area2", "area7", "area9", "area14"}));
  for (const auto& nb : w.stem_neighbours(place("area8"))) EXPECT_NEAR(nb.distance, kPaperSpacing, 1e-9);
  std::size_t corner = 0, edge = 0, inner = 0;
  for (auto s : w.stems()) {
    const auto k = w.stem_neighbours(s).size();
    corner += k == 2;
    edge += k == 3;
    inner += k == 4;
  }
  EXPECT_EQ(corner, 4u);
  EXPECT_EQ(edge, 16u);
  EXPECT_EQ(inner, 16u);
}

TEST_F(PaperWorld, LeafNeighbours) {
  EXPECT_EQ(neighbour_names("corridor803"),
            (std::set<std::string>{"corridor801", "corridor802", "corridor804", "corridor805"}));
  EXPECT_EQ(neighbour_names("corridor201"), (std::set<std::string>{"corridor203", "corridor305"}));
  EXPECT_EQ(neighbour_names("corridor904"), (std::set<std::string>{"corridor903", "corridor1502"}));
  EXPECT_EQ(neighbour_names("corridor1502"), (std::set<std::string>{"corridor1503", "corridor904"}));
  EXPECT_EQ(w.distance(place("corridor201"), place("corridor305")), 3.34);
  EXPECT_EQ(w.distance(place("corridor305"), place("corridor201")), 3.34);
  EXPECT_FALSE(w.distance(place("corridor201"), place("corridor303")).has_value());
  EXPECT_FALSE(w.distance(place("corridor101"), place("corridor102")).has_value());  // arms meet only at 03
  for (const auto& c : w.connections()) EXPECT_EQ(c.distance, kPaperArm);
  EXPECT_EQ(travel_ms(kPaperArm, 1.0), 3340);  // Listing 8's goto_place
}

TEST_F(PaperWorld, NeighbourEntriesPointAtTheirConnection) {
  std::size_t directed = 0;
  for (std::uint32_t i = 0; i < w.place_count(); ++i) {
    const PlaceId p{i};
    const auto& nbs = w.neighbours(p);
    EXPECT_TRUE(std::is_sorted(nbs.begin(), nbs.end(),
                               [](const Neighbour& a, const Neighbour& b) { return a.place < b.place; }));
    for (const auto& nb : nbs) {
      ASSERT_LT(nb.connection, w.connections().size());
      const auto& c = w.connections()[nb.connection];
      const auto ends = std::minmax(c.from, c.to);
      EXPECT_EQ(ends, std::minmax(w.place(p).name, w.place(nb.place).name));
      EXPECT_EQ(nb.distance, c.distance);
      EXPECT_EQ(w.distance(nb.place, p), nb.distance);  // symmetric
      ++directed;
    }
    if (w.is_stem(p)) {
      EXPECT_TRUE(nbs.empty());  // stems connect through their leaves only
    }
  }
  EXPECT_EQ(directed, 2 * w.connections().size());
  EXPECT_EQ(w.place(place("corridor3405")).name, "corridor3405");
  EXPECT_EQ(w.robot(*w.find_robot("robot2")).place, "corridor203");
  EXPECT_EQ(w.object(*w.find_object("drink")).cls, "box");
  EXPECT_EQ(w.spec(), paper_world());
}

TEST_F(PaperWorld, DeadEndsAreTheBorderArms) {
  std::set<std::string> dead;
  for (auto l : w.leaves())
    if (w.neighbours(l).size() == 1) dead.insert(w.place(l).name);
  EXPECT_EQ(dead.size(), 24u);              // 6 arms on each of the 4 sides
  EXPECT_TRUE(dead.count("corridor105"));   // west arm of the top-left area
  EXPECT_TRUE(dead.count("corridor102"));   // its north arm
  EXPECT_TRUE(dead.count("corridor601"));   // east arm of the top-right area
  EXPECT_TRUE(dead.count("corridor3604"));  // south arm of the bottom-right area
  EXPECT_FALSE(dead.count("corridor501"));  // east arm of area5 leads on to corridor605
  EXPECT_EQ(neighbour_names("corridor105"), (std::set<std::string>{"corridor103"}));
}

TEST_F(PaperWorld, Submap) {
  const auto sub = w.submap({place("area9"), place("area2"), place("area9")});
  EXPECT_EQ(sub.size(), 10u);
  EXPECT_TRUE(std::is_sorted(sub.begin(), sub.end()));
  EXPECT_EQ(names(sub),
            (std::set<std::string>{"corridor201", "corridor202", "corridor203", "corridor204", "corridor205",
                                   "corridor901", "corridor902", "corridor903", "corridor904", "corridor905"}));
  EXPECT_TRUE(w.submap({}).empty());
}

TEST_F(PaperWorld, RobotsObjectsAndAbilities) {
  const auto r1 = *w.find_robot("robot1");
  EXPECT_EQ(w.robot_place(r1), place("corridor3003"));
  EXPECT_EQ(w.robot_place(*w.find_robot("robot2")), place("corridor203"));
  EXPECT_EQ(w.robot_place(*w.find_robot("robot3")), place("corridor802"));
  EXPECT_TRUE(w.robot_available(r1));
  for (auto p : w.leaves()) EXPECT_TRUE(w.can_go_through(r1, p));  // empty can_go_through = everywhere
  const auto water = *w.find_object("water");
  EXPECT_EQ(w.object_place(water), place("corridor2001"));
  EXPECT_FALSE(w.object_holder(water).has_value());
  EXPECT_EQ(w.use_places(water), std::vector<PlaceId>{place("corridor2001")});
  EXPECT_EQ(w.object_place(*w.find_object("drink")), place("corridor3302"));
  EXPECT_EQ(w.object_place(*w.find_object("coffee")), place("corridor604"));
  const auto c1 = *w.find_object("charger1");
  EXPECT_EQ(w.object_place(c1), place("area3"));
  EXPECT_EQ(w.use_places(c1), (std::vector<PlaceId>{place("corridor305"), place("corridor304")}));
  EXPECT_EQ(w.use_places(*w.find_object("charger2")), std::vector<PlaceId>{place("corridor605")});
  EXPECT_EQ(w.objects_of_class("charger").size(), 2u);
  EXPECT_EQ(w.objects_of_class("box").size(), 3u);
  EXPECT_TRUE(w.objects_of_class("elevator").empty());
  EXPECT_TRUE(w.can_use(r1, water));
  EXPECT_TRUE(w.can_use(r1, c1));
  EXPECT_TRUE(w.can_use_class(r1, "charger"));
  EXPECT_FALSE(w.can_use_class(r1, "elevator"));
  EXPECT_FALSE(w.find_place("corridor3706").has_value());
  EXPECT_FALSE(w.find_robot("robot4").has_value());
  EXPECT_FALSE(w.find_object("tea").has_value());
}

WorldSpec with_robot_abilities(std::vector<std::string> go, std::vector<std::string> use) {
  auto s = paper_world();
  s.robots[0].can_go_through = std::move(go);
  s.robots[0].can_use = std::move(use);
  return s;
}

TEST(WorldAbilities, CanGoThroughByStemName) {
  World w(with_robot_abilities({"area30", "area24"}, {"box"}));
  const auto r = *w.find_robot("robot1");
  EXPECT_TRUE(w.can_go_through(r, *w.find_place("corridor3001")));
  EXPECT_TRUE(w.can_go_through(r, *w.find_place("corridor2404")));
  EXPECT_FALSE(w.can_go_through(r, *w.find_place("corridor2901")));
  EXPECT_FALSE(w.can_use(r, *w.find_object("charger1")));
  EXPECT_TRUE(w.can_use(r, *w.find_object("water")));
}

TEST(WorldAbilities, CanGoThroughByPlaceNameAndType) {
  World by_name(with_robot_abilities({"corridor3003", "corridor3002"}, {}));
  const auto r = *by_name.find_robot("robot1");
  EXPECT_TRUE(by_name.can_go_through(r, *by_name.find_place("corridor3002")));
  EXPECT_FALSE(by_name.can_go_through(r, *by_name.find_place("corridor3001")));
  auto s = with_robot_abilities({"corridor"}, {});
  s.places[s.places.size() - 1].type = "lab";  // corridor3605 becomes a lab
  World by_type(s);
  EXPECT_TRUE(by_type.can_go_through(r, *by_type.find_place("corridor3604")));
  EXPECT_FALSE(by_type.can_go_through(r, *by_type.find_place("corridor3605")));
}

TEST(WorldAbilities, RequiresClassAndCanUseByName) {
  auto s = paper_world();
  for (auto& p : s.places)
    if (p.name == "corridor1503") p.requires_class = "elevator";
  s.robots[1].can_use.push_back("elevator");
  s.robots[2].can_use = {"water"};  // by object name
  World w(s);
  const auto r1 = *w.find_robot("robot1"), r2 = *w.find_robot("robot2"), r3 = *w.find_robot("robot3");
  const auto lift = *w.find_place("corridor1503");
  EXPECT_FALSE(w.can_go_through(r1, lift));
  EXPECT_TRUE(w.can_go_through(r2, lift));
  EXPECT_TRUE(w.can_use(r3, *w.find_object("water")));
  EXPECT_FALSE(w.can_use(r3, *w.find_object("drink")));
}

TEST(WorldAbilities, BlockedConnectionsAndPlacesLeaveTheGraph) {
  auto s = paper_world();
  for (auto& c : s.connections)
    if (c.from == "corridor201" && c.to == "corridor203") c.blocked = true;
  for (auto& p : s.places)
    if (p.name == "corridor804") p.blocked = true;
  World w(s);
  const auto p201 = *w.find_place("corridor201"), p803 = *w.find_place("corridor803");
  EXPECT_EQ(w.neighbours(p201).size(), 1u);  // only corridor305 remains
  EXPECT_FALSE(w.distance(p201, *w.find_place("corridor203")).has_value());
  EXPECT_EQ(w.neighbours(p803).size(), 3u);
  EXPECT_TRUE(w.neighbours(*w.find_place("corridor804")).empty());
  EXPECT_EQ(w.connections().size(), 204u);  // still listed, just not traversable
}

TEST(WorldAbilities, RobotStatusAndHeldObject) {
  auto s = paper_world();
  s.robots[2].status = RobotStatus::out_of_service;
  s.objects.back().place.clear();
  s.objects.back().used_by = "robot2";  // coffee is being carried
  World w(s);
  EXPECT_FALSE(w.robot_available(*w.find_robot("robot3")));
  const auto coffee = *w.find_object("coffee");
  EXPECT_EQ(w.object_holder(coffee), w.find_robot("robot2"));
  EXPECT_FALSE(w.object_place(coffee).has_value());
  EXPECT_EQ(to_string(RobotStatus::out_of_service), "out_of_service");
  EXPECT_EQ(robot_status_from_string("lost"), RobotStatus::lost);
  EXPECT_FALSE(robot_status_from_string("asleep").has_value());
}

TEST(WorldStemRule, APlaceInsideNothingIsAStemEvenWithoutLeaves) {
  auto s = paper_world();
  s.places.push_back({"dock", "dock", {70, 0}, "", "", false});
  World w(s);
  const auto dock = *w.find_place("dock");
  EXPECT_TRUE(w.is_stem(dock));
  EXPECT_EQ(w.stem_of(dock), dock);
  EXPECT_TRUE(w.leaves_in(dock).empty());
  EXPECT_EQ(w.stems().size(), 37u);
  EXPECT_EQ(w.leaves().size(), 180u);
}

// ---- one test per rule the constructor rejects, on a small two-stem world
//   A: a1 - a2     B: b1      a2 - b1;  robot r1 at a1; box at a2
WorldSpec small() {
  WorldSpec s;
  s.name = "small";
  s.places = {{"A", "area", {0, 0}, "", "", false},
              {"B", "area", {10, 0}, "", "", false},
              {"a1", "corridor", {0, 0}, "A", "", false},
              {"a2", "corridor", {3, 0}, "A", "", false},
              {"b1", "corridor", {10, 0}, "B", "", false}};
  s.connections = {{"a1", "a2", 3, false}, {"a2", "b1", 7, false}};
  RobotSpec r;
  r.name = "r1";
  r.place = "a1";
  r.can_use = {"box"};
  s.robots = {r};
  s.objects = {{"box", "box", "a2", "", {}}};
  return s;
}

void expect_rejected(const WorldSpec& s, const std::string& rule, const std::string& element) {
  try {
    World w(s);
    ADD_FAILURE() << "accepted a world that breaks " << rule;
  } catch (const WorldError& e) {
    EXPECT_EQ(e.rule(), rule) << e.what();
    EXPECT_EQ(e.element(), element) << e.what();
    EXPECT_NE(std::string(e.what()).find(rule), std::string::npos);
  }
}

TEST(WorldRules, SmallWorldIsValid) { EXPECT_NO_THROW(World{small()}); }

TEST(WorldRules, DuplicateId) {
  auto s = small();
  s.places.push_back({"a1", "corridor", {1, 1}, "A", "", false});
  expect_rejected(s, "duplicate_id", "place a1");
  auto t = small();
  t.robots[0].name = "b1";  // robots share the places' namespace
  expect_rejected(t, "duplicate_id", "robot b1");
}

TEST(WorldRules, MissingId) {
  auto s = small();
  s.places[3].name = "";
  expect_rejected(s, "missing_id", "place #3");
}

TEST(WorldRules, InsideItself) {
  auto s = small();
  s.places[4].inside = "b1";
  expect_rejected(s, "inside_itself", "place b1");
}

TEST(WorldRules, UnknownReferencePlace) {
  auto s = small();
  s.places[4].inside = "C";
  expect_rejected(s, "unknown_reference", "place b1");
}

TEST(WorldRules, UnknownReferenceConnection) {
  auto s = small();
  s.connections.push_back({"b1", "b9", 1, false});
  expect_rejected(s, "unknown_reference", "connection b1-b9");
}

TEST(WorldRules, UnknownReferenceRobot) {
  auto s = small();
  s.robots[0].place = "z9";
  expect_rejected(s, "unknown_reference", "robot r1");
  auto t = small();
  t.robots[0].can_go_through = {"swamp"};
  expect_rejected(t, "unknown_reference", "robot r1");
}

TEST(WorldRules, UnknownReferenceObject) {
  auto s = small();
  s.objects[0].place = "z9";
  expect_rejected(s, "unknown_reference", "object box");
  auto t = small();
  t.objects[0].place = "";
  t.objects[0].used_by = "r9";
  expect_rejected(t, "unknown_reference", "object box");
  auto u = small();
  u.objects[0].used_from = {"a1", "z9"};
  expect_rejected(u, "unknown_reference", "object box");
}

TEST(WorldRules, NestedTooDeep) {
  auto s = small();
  s.places.push_back({"a3", "corridor", {1, 1}, "a1", "", false});
  expect_rejected(s, "nested_too_deep", "place a3");
}

TEST(WorldRules, SelfConnection) {
  auto s = small();
  s.connections.push_back({"b1", "b1", 1, false});
  expect_rejected(s, "self_connection", "connection b1-b1");
}

TEST(WorldRules, BadDistanceZeroNegativeNanInfinite) {
  for (double d : {0.0, -3.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    auto s = small();
    s.connections[1].distance = d;
    expect_rejected(s, "bad_distance", "connection a2-b1");
  }
}

TEST(WorldRules, ConnectionToStem) {
  auto s = small();
  s.connections.push_back({"a1", "B", 4, false});
  expect_rejected(s, "connection_to_stem", "connection a1-B");
}

TEST(WorldRules, DuplicateConnectionEitherWay) {
  auto s = small();
  s.connections.push_back({"a2", "a1", 3, false});
  expect_rejected(s, "duplicate_connection", "connection a2-a1");
  auto t = small();
  t.connections.push_back({"a1", "a2", 5, false});
  expect_rejected(t, "duplicate_connection", "connection a1-a2");
}

TEST(WorldRules, BadSpeed) {
  for (double v : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN()}) {
    auto s = small();
    s.robots[0].speed = v;
    expect_rejected(s, "bad_speed", "robot r1");
  }
}

TEST(WorldRules, BadDuration) {
  auto s = small();
  s.robots[0].times.drop_off = -1;
  expect_rejected(s, "bad_duration", "robot r1");
}

TEST(WorldRules, RobotInStem) {
  auto s = small();
  s.robots[0].place = "A";
  expect_rejected(s, "robot_in_stem", "robot r1");
}

TEST(WorldRules, CannotGoThrough) {
  auto s = small();
  s.robots[0].can_go_through = {"B"};
  expect_rejected(s, "cannot_go_through", "robot r1");
  auto t = small();
  t.places[2].requires_class = "elevator";  // a1 needs an elevator the robot cannot use
  expect_rejected(t, "cannot_go_through", "robot r1");
}

TEST(WorldRules, PlaceOccupied) {
  auto s = small();
  auto r2 = s.robots[0];
  r2.name = "r2";
  s.robots.push_back(r2);
  expect_rejected(s, "place_occupied", "robot r2");
}

TEST(WorldRules, ObjectLocationBothOrNeither) {
  auto s = small();
  s.objects[0].used_by = "r1";
  expect_rejected(s, "object_location", "object box");
  auto t = small();
  t.objects[0].place = "";
  expect_rejected(t, "object_location", "object box");
}

TEST(WorldRules, UsedFromStem) {
  auto s = small();
  s.objects[0].used_from = {"A"};
  expect_rejected(s, "used_from_stem", "object box");
}

TEST(WorldRules, ObjectInStem) {
  auto s = small();
  s.objects[0].place = "B";
  expect_rejected(s, "object_in_stem", "object box");
  auto ok = small();
  ok.objects[0].place = "B";
  ok.objects[0].used_from = {"b1"};  // a charger-like object: in a stem, used from a leaf
  EXPECT_NO_THROW(World{ok});
}

TEST(WorldRules, BadPosition) {
  auto s = small();
  s.places[1].position.y = std::numeric_limits<double>::infinity();
  expect_rejected(s, "bad_position", "place B");
  auto t = small();
  t.places[3].position.x = std::nan("");
  expect_rejected(t, "bad_position", "place a2");
}

TEST_F(PaperWorld, ASiteMemoIsMadeOnceAndSharedByEveryStateOfTheSite) {
  int made = 0;
  auto make = [&made] {
    ++made;
    return std::make_shared<const int>(42);
  };
  const auto a = w.site_memo<int>("test.answer", make);
  EXPECT_EQ(*a, 42);
  // the same world, and the same site in another state (a robot moved), answer from the memo
  auto moved = w.spec();
  moved.robots[0].place = "corridor3405";
  const World later(w, moved);
  EXPECT_EQ(later.site_memo<int>("test.answer", make).get(), a.get());
  EXPECT_EQ(w.site_memo<int>("test.answer", make).get(), a.get());
  EXPECT_EQ(made, 1);
  // another key is another value
  EXPECT_EQ(*w.site_memo<int>("test.other", [] { return std::make_shared<const int>(7); }), 7);
  // another site (a connection blocked: the paths change) and a world built on its own start afresh
  auto blocked = w.spec();
  blocked.connections[0].blocked = true;
  const World other(w, blocked);
  EXPECT_EQ(*other.site_memo<int>("test.answer", make), 42);
  EXPECT_EQ(made, 2);
  const World fresh(w.spec());
  (void)fresh.site_memo<int>("test.answer", make);
  EXPECT_EQ(made, 3);
}

TEST_F(PaperWorld, ThreadsAskingASiteMemoAtOnceAllGetTheOneValueKept) {
  std::atomic<int> made{0};
  std::vector<const int*> got(4, nullptr);
  std::vector<std::thread> threads;
  const World later(w, w.spec());
  for (std::size_t i = 0; i < got.size(); ++i)
    threads.emplace_back([&, i] {
      const World& mine = i % 2 ? later : w;
      auto v = mine.site_memo<int>("test.shared", [&made, i] {
        ++made;
        return std::make_shared<const int>(static_cast<int>(i));
      });
      got[i] = v.get();
    });
  for (auto& t : threads) t.join();
  EXPECT_GE(made.load(), 1);
  for (const auto* p : got) EXPECT_EQ(p, got.front());
  EXPECT_EQ(w.site_memo<int>("test.shared", [] { return std::make_shared<const int>(-1); }).get(), got.front());
}

}  // namespace
}  // namespace fleetd::core
