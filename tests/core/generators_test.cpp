// The generators: the paper's world exactly as paper/WORLD.md reads it, its scenarios, and seeded grids
// (sizes, connectivity, determinism, robots on distinct leaves, parameter checks).
#include <fleetd/core/generators.hpp>
#include <fleetd/core/world.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <queue>
#include <set>
#include <stdexcept>

namespace fleetd::core {
namespace {

const PlaceSpec& place(const WorldSpec& s, const std::string& name) {
  auto it = std::find_if(s.places.begin(), s.places.end(), [&](const PlaceSpec& p) { return p.name == name; });
  if (it == s.places.end()) throw std::runtime_error("no place " + name);
  return *it;
}

std::set<std::pair<std::string, std::string>> edges(const WorldSpec& s) {
  std::set<std::pair<std::string, std::string>> out;
  for (const auto& c : s.connections) out.insert(std::minmax(c.from, c.to));
  return out;
}

/// Every leaf reachable from the first one through neighbours().
bool connected(const World& w) {
  if (w.leaves().empty()) return true;
  std::vector<char> seen(w.place_count(), 0);
  std::queue<PlaceId> q;
  q.push(w.leaves().front());
  seen[w.leaves().front().v] = 1;
  std::size_t reached = 1;
  while (!q.empty()) {
    auto p = q.front();
    q.pop();
    for (const auto& nb : w.neighbours(p))
      if (!seen[nb.place.v]) {
        seen[nb.place.v] = 1;
        ++reached;
        q.push(nb.place);
      }
  }
  return reached == w.leaves().size();
}

TEST(PaperWorldGenerator, NamesAndLeafNumbering) {
  EXPECT_EQ(paper_leaf(34, 5), "corridor3405");
  EXPECT_EQ(paper_leaf(4, 3), "corridor403");
  const auto s = paper_world();
  EXPECT_EQ(s.name, "paper-6x6");
  EXPECT_EQ(s.places.front().name, "area1");
  EXPECT_EQ(s.places[35].name, "area36");
  for (int a = 1; a <= 36; ++a) {
    EXPECT_EQ(place(s, "area" + std::to_string(a)).type, "area");
    EXPECT_TRUE(place(s, "area" + std::to_string(a)).inside.empty());
    for (int l = 1; l <= 5; ++l) {
      const auto& p = place(s, paper_leaf(a, l));
      EXPECT_EQ(p.type, "corridor");
      EXPECT_EQ(p.inside, "area" + std::to_string(a));
    }
  }
}

TEST(PaperWorldGenerator, PositionsXEastYSouth) {
  const auto s = paper_world();
  EXPECT_EQ(place(s, "area1").position, (Position{0, 0}));
  EXPECT_EQ(place(s, "area6").position, (Position{50.1, 0}));
  EXPECT_EQ(place(s, "area7").position, (Position{0, 10.02}));
  EXPECT_EQ(place(s, "area36").position, (Position{50.1, 50.1}));
  EXPECT_EQ(place(s, "area8").position, place(s, "corridor803").position);  // stems sit on their centre leaf
  EXPECT_EQ(place(s, "corridor801").position, (Position{13.36, 10.02}));    // east
  EXPECT_EQ(place(s, "corridor802").position, (Position{10.02, 6.68}));     // north = -y
  EXPECT_EQ(place(s, "corridor804").position, (Position{10.02, 13.36}));    // south = +y
  EXPECT_EQ(place(s, "corridor805").position, (Position{6.68, 10.02}));     // west
}

TEST(PaperWorldGenerator, ConnectionsExactly) {
  const auto s = paper_world();
  const auto e = edges(s);
  EXPECT_EQ(e.size(), s.connections.size());  // no duplicates
  EXPECT_EQ(e.size(), 204u);
  EXPECT_TRUE(e.count(std::minmax<std::string>("corridor201", "corridor305")));
  EXPECT_TRUE(e.count(std::minmax<std::string>("corridor904", "corridor1502")));
  EXPECT_TRUE(e.count(std::minmax<std::string>("corridor3403", "corridor3405")));
  EXPECT_FALSE(e.count(std::minmax<std::string>("corridor601", "corridor705")));  // no wrap across rows
  EXPECT_FALSE(e.count(std::minmax<std::string>("corridor3104", "corridor3702")));
  for (const auto& c : s.connections) {
    EXPECT_EQ(c.distance, 3.34);
    EXPECT_FALSE(c.blocked);
  }
}

TEST(PaperWorldGenerator, Case2Instance1RobotsObjectsChargers) {
  const auto s = paper_world();
  ASSERT_EQ(s.robots.size(), 3u);
  EXPECT_EQ(s.robots[0].name, "robot1");
  EXPECT_EQ(s.robots[0].place, "corridor3003");
  EXPECT_EQ(s.robots[1].place, "corridor203");
  EXPECT_EQ(s.robots[2].place, "corridor802");
  for (const auto& r : s.robots) {
    EXPECT_EQ(r.speed, 1.0);
    EXPECT_EQ(r.can_use, (std::vector<std::string>{"box", "charger"}));
    EXPECT_EQ(r.times.pick_up, 10'000);
    EXPECT_EQ(r.times.drop_off, 10'000);
    EXPECT_TRUE(r.can_go_through.empty());
  }
  const World w(s);
  EXPECT_EQ(w.object(*w.find_object("water")).cls, "box");
  EXPECT_EQ(w.object(*w.find_object("water")).place, "corridor2001");
  EXPECT_EQ(w.object(*w.find_object("drink")).place, "corridor3302");
  EXPECT_EQ(w.object(*w.find_object("coffee")).place, "corridor604");
  const auto& c1 = w.object(*w.find_object("charger1"));
  EXPECT_EQ(c1.cls, "charger");
  EXPECT_EQ(c1.place, "area3");
  EXPECT_EQ(c1.used_from, (std::vector<std::string>{"corridor305", "corridor304"}));
  const auto& c2 = w.object(*w.find_object("charger2"));
  EXPECT_EQ(c2.place, "area6");
  EXPECT_EQ(c2.used_from, std::vector<std::string>{"corridor605"});
}

TEST(ScenarioGenerators, IntersectionAndCharging) {
  const World i(intersection_world());
  ASSERT_EQ(i.robot_count(), 2u);
  EXPECT_EQ(i.place(i.robot_place(*i.find_robot("robot1"))).name, "corridor504");
  EXPECT_EQ(i.place(i.robot_place(*i.find_robot("robot2"))).name, "corridor505");
  EXPECT_TRUE(i.objects_of_class("box").empty());
  EXPECT_EQ(i.place_count(), 216u);
  const World c(charging_world());
  ASSERT_EQ(c.robot_count(), 2u);
  EXPECT_EQ(c.place(c.robot_place(*c.find_robot("robot1"))).name, "corridor203");
  EXPECT_EQ(c.place(c.robot_place(*c.find_robot("robot2"))).name, "corridor904");
  EXPECT_EQ(c.object_count(), 2u);
  EXPECT_EQ(c.objects_of_class("charger").size(), 2u);
  EXPECT_EQ(paper_world().places, c.spec().places);
  EXPECT_EQ(paper_world().connections, i.spec().connections);
}

TEST(GridGenerator, SixBySixFiveIsThePaperTopology) {
  GridParams p;
  p.stems_x = p.stems_y = 6;
  p.leaves_per_stem = 5;
  const auto g = grid_world(p);
  const auto paper = paper_world();
  EXPECT_EQ(g.places, paper.places);  // same names, types, positions, stems
  EXPECT_EQ(edges(g), edges(paper));
}

struct SizeCase {
  int x, y, leaves;
};

TEST(GridGenerator, SizesAndConnectivity) {
  for (auto [x, y, leaves] : {SizeCase{1, 1, 1}, SizeCase{3, 4, 5}, SizeCase{2, 7, 1}, SizeCase{5, 5, 2},
                              SizeCase{4, 3, 3}, SizeCase{3, 3, 9}, SizeCase{2, 2, 14}}) {
    GridParams p;
    p.stems_x = x;
    p.stems_y = y;
    p.leaves_per_stem = leaves;
    p.robots = std::min(3, x * y * leaves);
    p.objects = 1;
    p.chargers = 1;
    const auto s = grid_world(p);
    const World w(s);
    const auto stems = static_cast<std::size_t>(x * y);
    SCOPED_TRACE(s.name);
    EXPECT_EQ(w.stems().size(), stems);
    EXPECT_EQ(w.leaves().size(), stems * static_cast<std::size_t>(leaves));
    // a tree of leaves inside each stem, plus every link between neighbouring stems
    EXPECT_EQ(w.connections().size(),
              stems * static_cast<std::size_t>(leaves - 1) + static_cast<std::size_t>((x - 1) * y + x * (y - 1)));
    EXPECT_EQ(w.robot_count(), static_cast<std::size_t>(p.robots));
    EXPECT_EQ(w.objects_of_class("box").size(), 1u);
    EXPECT_EQ(w.objects_of_class("charger").size(), 1u);
    EXPECT_TRUE(connected(w));
    for (auto st : w.stems()) EXPECT_EQ(w.leaves_in(st).size(), static_cast<std::size_t>(leaves));
  }
}

TEST(GridGenerator, DeadEndsKeepTheGridConnected) {
  GridParams p;
  p.stems_x = 10;
  p.stems_y = 8;
  p.dead_end_ratio = 1.0;  // only the spanning tree is left
  p.seed = 7;
  const World tree(grid_world(p));
  EXPECT_TRUE(connected(tree));
  EXPECT_EQ(tree.connections().size(), 80u * 4 + (80 - 1));
  p.dead_end_ratio = 0.5;
  const World half(grid_world(p));
  EXPECT_TRUE(connected(half));
  EXPECT_GT(half.connections().size(), tree.connections().size());
  EXPECT_LT(half.connections().size(), 80u * 4 + 9 * 8 + 10 * 7);
}

TEST(GridGenerator, NarrowCorridorsAreLines) {
  GridParams p;
  p.stems_x = p.stems_y = 8;
  p.narrow_ratio = 0.4;
  p.seed = 3;
  p.robots = 20;
  p.restricted_robots = 5;
  const World w(grid_world(p));
  EXPECT_TRUE(connected(w));
  std::size_t narrow_stems = 0;
  for (auto s : w.stems()) {
    const auto& ls = w.leaves_in(s);
    const bool narrow = w.place(ls.front()).type == "narrow";
    if (!narrow) continue;
    ++narrow_stems;
    // a line: inside the stem, the ends have one neighbour and the others two
    std::vector<int> inner_degree;
    for (auto l : ls) {
      int d = 0;
      for (const auto& nb : w.neighbours(l)) d += w.stem_of(nb.place) == s;
      inner_degree.push_back(d);
    }
    EXPECT_EQ(std::count(inner_degree.begin(), inner_degree.end(), 1), 2);
    EXPECT_EQ(std::count(inner_degree.begin(), inner_degree.end(), 2), 3);
  }
  EXPECT_GT(narrow_stems, 5u);
  EXPECT_LT(narrow_stems, 50u);
  for (std::uint32_t r = 0; r < 5; ++r) {
    const RobotId id{r};
    EXPECT_EQ(w.robot(id).can_go_through, std::vector<std::string>{"corridor"});
    EXPECT_EQ(w.place(w.robot_place(id)).type, "corridor");
    for (auto l : w.leaves()) EXPECT_EQ(w.can_go_through(id, l), w.place(l).type == "corridor") << w.place(l).name;
  }
  EXPECT_TRUE(w.robot(RobotId{5}).can_go_through.empty());
}

TEST(GridGenerator, DeterministicForASeed) {
  GridParams p;
  p.stems_x = 12;
  p.stems_y = 9;
  p.robots = 40;
  p.objects = 10;
  p.chargers = 3;
  p.dead_end_ratio = 0.3;
  p.narrow_ratio = 0.2;
  p.speed_min = 0.5;
  p.speed_max = 1.5;
  p.seed = 42;
  const auto a = grid_world(p), b = grid_world(p);
  EXPECT_EQ(a, b);
  p.seed = 43;
  const auto c = grid_world(p);
  EXPECT_NE(a.robots, c.robots);
  EXPECT_EQ(a.name, "grid-12x9-l5-s42");
  // a pinned draw: mt19937_64 and our own distributions are the same on every platform, so a change here
  // means the generator changed and every benchmark world with it
  EXPECT_EQ(a.robots.front().place, "corridor7502");
  EXPECT_EQ(a.robots.front().speed, 0.96);
  EXPECT_EQ(a.robots.back().place, "corridor2901");
  EXPECT_EQ(a.objects.front().place, "corridor3504");
  EXPECT_EQ(a.connections.size(), 601u);
}

TEST(GridGenerator, RobotsObjectsChargersOnDistinctLeaves) {
  GridParams p;
  p.stems_x = p.stems_y = 5;
  p.robots = 60;
  p.objects = 30;
  p.chargers = 4;
  p.speed_min = 0.5;
  p.speed_max = 2.0;
  const World w(grid_world(p));
  std::set<std::string> robot_places, box_places, charger_leaves;
  for (const auto& r : w.spec().robots) {
    robot_places.insert(r.place);
    EXPECT_GE(r.speed, 0.5);
    EXPECT_LE(r.speed, 2.0);
  }
  EXPECT_EQ(robot_places.size(), 60u);
  for (const auto& o : w.spec().objects) {
    if (o.cls == "box") {
      box_places.insert(o.place);
      EXPECT_FALSE(w.is_stem(*w.find_place(o.place)));
    } else {
      ASSERT_EQ(o.used_from.size(), 1u);
      charger_leaves.insert(o.used_from[0]);
      EXPECT_EQ(w.place(*w.find_place(o.used_from[0])).inside, o.place);  // the charger sits in its leaf's stem
    }
  }
  EXPECT_EQ(box_places.size(), 30u);
  EXPECT_EQ(charger_leaves.size(), 4u);
  std::set<double> speeds;
  for (const auto& r : w.spec().robots) speeds.insert(r.speed);
  EXPECT_GT(speeds.size(), 5u);
}

TEST(GridGenerator, EveryLeafTakenByARobot) {
  GridParams p;
  p.stems_x = 2;
  p.stems_y = 2;
  p.leaves_per_stem = 1;
  p.robots = 4;
  const World w(grid_world(p));
  EXPECT_EQ(w.robot_count(), 4u);
}

TEST(GridGenerator, ScalesToFiftyByFiftyWithAThousandRobots) {
  GridParams p;
  p.stems_x = p.stems_y = 50;
  p.robots = 1000;
  p.objects = 200;
  p.chargers = 20;
  p.dead_end_ratio = 0.2;
  const World w(grid_world(p));
  EXPECT_EQ(w.stems().size(), 2500u);
  EXPECT_EQ(w.leaves().size(), 12500u);
  EXPECT_EQ(w.robot_count(), 1000u);
  EXPECT_TRUE(connected(w));
}

TEST(GridGenerator, RejectsBadParameters) {
  auto bad = [](auto change) {
    GridParams p;
    change(p);
    EXPECT_THROW((void)grid_world(p), std::invalid_argument);
  };
  bad([](GridParams& p) { p.stems_x = 0; });
  bad([](GridParams& p) { p.leaves_per_stem = 0; });
  bad([](GridParams& p) { p.leaves_per_stem = 100; });
  bad([](GridParams& p) { p.robots = 6 * 6 * 5 + 1; });
  bad([](GridParams& p) { p.objects = -1; });
  bad([](GridParams& p) { p.dead_end_ratio = 1.5; });
  bad([](GridParams& p) { p.speed_min = 0; });
  bad([](GridParams& p) { p.speed_max = 0.5; });
  bad([](GridParams& p) { p.restricted_robots = 3; });
}

}  // namespace
}  // namespace fleetd::core

TEST(GridGenerator, RandomQualityParamsAreSeededAndInRange) {
  for (std::uint64_t seed = 1; seed <= 50; ++seed) {
    const auto a = fleetd::core::random_grid_params(seed, 3, 12, 30, 30);
    const auto b = fleetd::core::random_grid_params(seed, 3, 12, 30, 30);
    EXPECT_EQ(a.stems_x, b.stems_x);
    EXPECT_EQ(a.robots, b.robots);
    EXPECT_EQ(a.seed, b.seed);
    EXPECT_GE(a.stems_x, 3);
    EXPECT_LE(a.stems_y, 12);
    EXPECT_GE(a.robots, 1);
    EXPECT_LE(a.robots, 30);
    EXPECT_GE(a.objects, 1);
    EXPECT_NO_THROW((void)fleetd::core::grid_world(a));
  }
}
